"""Feedback-linearising joint controllers (2.45), (2.46) with the PD law (2.47)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import expm

from uwsnake.control.joint import FeedbackLinearizingJointController, JointGains, joint_controller_for
from uwsnake.gaits import SinusoidalGait, amplitude_profile
from uwsnake.models import ComplexModel, ControlOrientedModel, FluidModel
from uwsnake.sim import ClosedLoop, simulate

MODELS = {"complex": ComplexModel, "control_oriented": ControlOrientedModel}


def random_plant_state(model, rng):
    """A generic state away from the straight robot at rest: joint errors, rates and body velocity."""
    x = model.initial_state()
    n = model.n
    if isinstance(model, ComplexModel):
        x[:n] = rng.normal(0.0, 0.25, n) + 0.4
        x[n:n + 2] = [0.2, -0.3]
        x[n + 2:2 * n + 2] = rng.normal(0.0, 0.5, n)
        x[2 * n + 2:] = [0.05, -0.02]
    else:
        k = n - 1
        x[:k] = rng.normal(0.0, 0.02, k)
        x[k] = 0.4
        x[k + 3:2 * k + 3] = rng.normal(0.0, 0.05, k)
        x[2 * k + 3:] = [0.1, 0.04, -0.02]
    return x


@pytest.mark.parametrize("kind", MODELS)
@pytest.mark.parametrize("current", [(0.0, 0.0), (0.07, 0.05)])
def test_controller_makes_joint_acceleration_equal_new_input(small_robot, kind, current):
    """Algebraic core of (2.45)/(2.46): plugging the controller's u into the model gives φ̈ = ū exactly
    (up to the conditioning of the solves, ~1e-12 here), at random states and references."""
    rng = np.random.default_rng(20)
    model = MODELS[kind](small_robot, current=current)
    ctrl = joint_controller_for(model, JointGains(20.0, 5.0))
    k = model.n - 1
    for _ in range(4):
        x = random_plant_state(model, rng)
        refs = {"phi_ref": rng.normal(0, 0.1, k), "dphi_ref": rng.normal(0, 0.1, k),
                "ddphi_ref": rng.normal(0, 0.1, k)}
        u = ctrl.outputs(0.0, np.zeros(0), {"plant_state": x, **refs})["u"]
        assert u.shape == (k,)
        xdot = model.derivatives(0.0, x, {"u": u})
        if kind == "complex":
            phi_dd = np.diff(xdot[model.n + 2:2 * model.n + 2])
        else:
            phi_dd = xdot[k + 3:2 * k + 3]
        phi, dphi = model.joint_coordinates(x)
        ubar = refs["ddphi_ref"] - 5.0 * (dphi - refs["dphi_ref"]) - 20.0 * (phi - refs["phi_ref"])
        np.testing.assert_allclose(phi_dd, ubar, atol=1e-10)


def closed_form_error(kp, kd, e0, de0, t):
    """Solution of ë + k_d ė + k_p e = 0 from (e0, ė0), column per joint: shape (T, N−1)."""
    A = np.array([[0.0, 1.0], [-kp, -kd]])
    z0 = np.vstack([e0, de0])
    return np.stack([(expm(A * tk) @ z0)[0] for tk in t])


@pytest.mark.parametrize("kind", MODELS)
@pytest.mark.parametrize("current", [(0.0, 0.0), (0.06, -0.04)], ids=["still", "current"])
@pytest.mark.parametrize("gains", [(20.0, 5.0), (4.0, 5.0)], ids=["underdamped", "overdamped"])
def test_joint_error_follows_the_linear_error_dynamics(mamba, kind, current, gains, tight_solver):
    """With (2.45)/(2.46) + (2.47), φ̃ = φ − φ_ref obeys φ̃̈ + k_d φ̃̇ + k_p φ̃ = 0 whatever the
    hydrodynamics: each joint's simulated error equals the closed form from its initial error.
    Initial errors are O(0.1–1) (random shape, rates and body motion); the tight solver's global
    error is ~1e-9, so agreement is required to 1e-7 (absolute, in rad or m)."""
    kp, kd = gains
    model = MODELS[kind](mamba, current=current)
    rng = np.random.default_rng(21)
    x0 = random_plant_state(model, rng)
    amp = 0.24 if kind == "complex" else 0.058          # Case 2 amplitudes (Prop. 2.1 / 2.2)
    gait = SinusoidalGait(amp, amplitude_profile("eel_like", model.n), math.radians(120.0), math.radians(40.0))
    loop = ClosedLoop([gait, joint_controller_for(model, JointGains(kp, kd)), model])
    r = simulate(loop, 3.0, output_step=0.01, x0=x0, solver=tight_solver)
    assert r.ok, r.message
    phi, dphi = model.joint_coordinates(r.states)
    t = r.t
    ref, dref = references(gait, t)
    err, derr = phi - ref, dphi - dref
    expected = closed_form_error(kp, kd, err[0], derr[0], t)
    assert np.abs(err[0]).max() > (0.1 if kind == "complex" else 0.01)  # a real initial error
    np.testing.assert_allclose(err, expected, atol=1e-7)
    assert np.abs(err[-1]).max() < 0.2 * np.abs(err[0]).max()          # and it has decayed


def references(gait, t):
    """φ_ref and φ̇_ref of (1.3)/(2.49) (no offset), written out from the gait's public parameters."""
    k = len(gait.profile)
    arg = gait.frequency * t[:, None] + np.arange(k)[None, :] * gait.phase_shift
    amp = gait.amplitude * np.asarray(gait.profile)
    return amp * np.sin(arg), amp * gait.frequency * np.cos(arg)


def test_complex_controller_works_without_fluid(small_robot, tight_solver):
    """The linearisation uses the model's own F: it still holds when the fluid effects are switched off."""
    model = ComplexModel(small_robot, fluid=FluidModel(False, False, False))
    x0 = random_plant_state(model, np.random.default_rng(22))
    gait = SinusoidalGait(0.3, amplitude_profile("lateral_undulation", model.n), 2.0, 0.7)
    r = simulate(ClosedLoop([gait, joint_controller_for(model), model]), 2.0, output_step=0.01, x0=x0,
                 solver=tight_solver)
    phi, dphi = model.joint_coordinates(r.states)
    ref, dref = references(gait, r.t)
    expected = closed_form_error(20.0, 5.0, phi[0] - ref[0], dphi[0] - dref[0], r.t)
    np.testing.assert_allclose(phi - ref, expected, atol=1e-7)


@pytest.mark.parametrize("kp, kd, key", [(0.0, 5.0, "kp"), (20.0, -1.0, "kd"), (math.nan, 5.0, "kp"),
                                         (20.0, math.inf, "kd"), (True, 5.0, "kp"), ("20", 5.0, "kp")])
def test_gains_must_be_finite_and_positive(kp, kd, key):
    with pytest.raises(ValueError, match=rf"joint_control\.{key} = .*must be a finite number > 0"):
        JointGains(kp, kd)


def test_controller_refuses_unknown_plants():
    with pytest.raises(TypeError, match="no feedback-linearising controller for object"):
        FeedbackLinearizingJointController(object())


def test_controller_for_picks_the_model(small_robot):
    for cls in MODELS.values():
        c = joint_controller_for(cls(small_robot), JointGains(3.0, 2.0))
        assert isinstance(c, FeedbackLinearizingJointController)
        assert (c.gains.kp, c.gains.kd) == (3.0, 2.0)
