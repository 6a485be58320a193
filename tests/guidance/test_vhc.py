"""VHC manoeuvring control (thesis Ch. 4): observer, vector field, controllers, closed loop."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from uwsnake.cli import main
from uwsnake.control.manoeuvring import HeadingController, SpeedController
from uwsnake.control.vhc import VHCCompensators, VHCGait, wrap_angle
from uwsnake.guidance.implicit import Circle, ExpressionPath, ImplicitLine, Sinusoid
from uwsnake.guidance.vector_field import PathFollowingGuidance, vector_field
from uwsnake.observers import CurrentObserver
from uwsnake.sim import ClosedLoop, SolverOptions, simulate
from uwsnake.sim.blocks import AbstractBlock

PATHS = [ImplicitLine((0.0, 0.0), 0.3), Circle((4.0, 0.0), 3.0), Sinusoid(2.0, 12.0),
         ExpressionPath("(p_x/3)**2 + (p_y/2)**2 - 1")]


@pytest.mark.parametrize("k_o", [0.05, 0.4])
def test_observer_error_decays_exponentially_along_any_trajectory(k_o):
    """ė = −k_o e for e = v_c − v̂_c, whatever p(t), θ_N(t) do, as long as ṗ = R_θN v_rel + v_c (4.8)."""
    v_c = np.array([-0.02, 0.013])
    p = lambda t: np.array([0.3 * t + np.sin(0.7 * t), 2 * np.cos(0.2 * t) + 0.1 * t ** 1.5])  # noqa: E731
    dp = lambda t: np.array([0.3 + 0.7 * np.cos(0.7 * t), -0.4 * np.sin(0.2 * t) + 0.15 * t ** 0.5])  # noqa: E731
    th = lambda t: 0.5 * np.sin(1.3 * t) + 0.05 * t  # noqa: E731
    obs = CurrentObserver(gain=k_o, z0=(0.025, 0.001))

    def inputs(t):
        c, s = np.cos(th(t)), np.sin(th(t))
        w = dp(t) - v_c
        return {"position": p(t), "theta_head": th(t), "v_rel": np.array([c * w[0] + s * w[1], -s * w[0] + c * w[1]])}

    sol = solve_ivp(lambda t, z: obs.derivatives(t, z, inputs(t)), (0, 60), obs.initial_state(), rtol=1e-10,
                    atol=1e-12, dense_output=True)
    e0 = v_c - obs.outputs(0, obs.initial_state(), inputs(0))["current_estimate"]
    for t in (5.0, 20.0, 60.0):
        est = obs.outputs(t, sol.sol(t), inputs(t))["current_estimate"]
        assert v_c - est == pytest.approx(e0 * math.exp(-k_o * t), abs=1e-8)


@pytest.mark.parametrize("path", PATHS, ids=lambda p: type(p).__name__)
def test_vector_field_is_tangent_on_the_path_and_attracts_off_it(path):
    rng = np.random.default_rng(0)
    k_tran, v = 0.25, 0.08
    pts = rng.uniform([-3, -3], [7, 3], size=(40, 2))
    for p in pts:
        g = path.gradient(p)
        if np.linalg.norm(g) < 1e-3:
            continue
        mu0, *_ = vector_field(path, p, 0.0, speed=v, k_tran=k_tran, k_int=0.002)
        # d h / dt along μ0 is exactly −k_tran h (ξ = 0): the field drives h to zero ...
        assert g @ mu0 == pytest.approx(-k_tran * path.h(p), rel=1e-9, abs=1e-12)
        # ... and moves along the level set at speed v
        tangent = np.array([[0.0, 1.0], [-1.0, 0.0]]) @ g / np.linalg.norm(g)
        assert tangent @ mu0 == pytest.approx(v, rel=1e-12)


@pytest.mark.parametrize("path", PATHS, ids=lambda p: type(p).__name__)
def test_theta_ref_rate_matches_finite_differences(path):
    """Remark 4.4: θ̇_ref along ṗ = R_θN v_rel + v̂_c, from the exact Hessian, vs central differences."""
    guid = PathFollowingGuidance(path, speed=0.08, k_tran=0.25, k_int=0.002)
    vc_hat = np.array([-0.01, 0.012])
    p0, xi0, th_n = np.array([1.3, 0.7]), 0.4, 0.3
    v_rel = np.array([0.06, -0.01])
    c, s = math.cos(th_n), math.sin(th_n)
    p_dot = np.array([c * v_rel[0] - s * v_rel[1], s * v_rel[0] + c * v_rel[1]]) + vc_hat

    def theta_ref(dt):
        p = p0 + dt * p_dot
        xi = xi0 + dt * path.h(p0)            # first order is all a central difference needs
        out = guid.outputs(0.0, np.array([xi]), {"position": p, "current_estimate": vc_hat, "theta_head": th_n,
                                                 "v_rel": v_rel})
        return out

    h = 1e-5
    fd = (theta_ref(h)["theta_ref"] - theta_ref(-h)["theta_ref"]) / (2 * h)
    assert theta_ref(0.0)["dtheta_ref"] == pytest.approx(fd, rel=1e-5, abs=1e-8)


def test_vhc_gait_derivatives_are_consistent():
    gait = VHCGait(0.3, np.linspace(1, 0.2, 6), 0.8)
    comp = VHCCompensators(lambda_dot0=1.2)
    u = {"u_lambda": 0.3, "u_phi0": -0.2}
    sol = solve_ivp(lambda t, x: comp.derivatives(t, x, u), (0, 2), comp.initial_state(), rtol=1e-11, atol=1e-12,
                    dense_output=True)

    def ref(t):
        return gait.outputs(t, None, {**comp.outputs(t, sol.sol(t), u), **u})

    h = 1e-4
    r0 = ref(1.0)
    assert r0["dphi_ref"] == pytest.approx((ref(1 + h)["phi_ref"] - ref(1 - h)["phi_ref"]) / (2 * h), rel=1e-6)
    assert r0["ddphi_ref"] == pytest.approx((ref(1 + h)["dphi_ref"] - ref(1 - h)["dphi_ref"]) / (2 * h), rel=1e-5)


def test_heading_error_is_wrapped():
    hc = HeadingController()
    base = {"theta_head_dot": 0.0, "dtheta_ref": 0.0, "phi0": 0.0, "phi0_dot": 0.0}
    a = hc.outputs(0, None, {**base, "theta_head": math.pi - 0.1, "theta_ref": -math.pi + 0.1})
    assert a["heading_error"] == pytest.approx(-0.2)
    assert wrap_angle(3 * math.pi) == pytest.approx(math.pi) and wrap_angle(-math.pi) == pytest.approx(math.pi)


class _SpeedPlant(AbstractBlock):
    """v_t,rel = c·λ̇ (the averaged speed is proportional to the gait frequency, Corollary 2.4)."""

    name = "plant"
    input_names = ("lambda_dot",)
    output_names = ("v_rel", "v_ref")
    feedthrough = True

    def __init__(self, c, v_ref):
        self.c, self.v_ref = c, v_ref

    def outputs(self, t, x, u):
        return {"v_rel": np.array([self.c * u["lambda_dot"], 0.0]), "v_ref": self.v_ref}


class _NoOffset(AbstractBlock):
    name = "heading"
    output_names = ("u_phi0",)
    feedthrough = False

    def outputs(self, t, x, u):
        return {"u_phi0": 0.0}


@pytest.mark.parametrize("k_i", [0.0, 5.0])   # k_i = 5: slowest mode ≈ −k_i c/(1 + c k_λ) = −0.09 1/s
def test_speed_controller_offset_and_its_integral_cure(k_i):
    """(4.6) settles at λ̇ = k_λ (v_ref − v): v = v_ref c k_λ/(1 + c k_λ); with integral action v = v_ref."""
    c, v_ref, k_lambda = 0.03, 0.08, 22.5
    loop = ClosedLoop([VHCCompensators(lambda_dot0=0.0), SpeedController(k_z=1.0, k_lambda=k_lambda, k_i=k_i),
                       _SpeedPlant(c, v_ref), _NoOffset()])
    r = simulate(loop, 300.0, output_step=1.0, solver=SolverOptions("RK45", rtol=1e-9, atol=1e-12))
    v_end = c * r.states[-1, loop.state_names.index("compensators.lambda_dot")]
    expected = v_ref if k_i > 0 else v_ref * c * k_lambda / (1 + c * k_lambda)
    assert v_end == pytest.approx(expected, rel=1e-6)


def test_bad_vhc_input(capsys):
    for sets, needle in ((["guidance.path={kind='circle',centre=[0,0],radius=-1}"], "guidance.path.radius"),
                         (["gait.frequency_deg_s=90"], "lambda_dot0"),
                         (["observer.gain=0"], "observer.gain = 0"),
                         (["guidance.path={kind='implicit',h='__import__(1)'}"], "guidance.path.h"),
                         (["control.heading_ref_deg=30"], "control.heading_ref")):
        args = ["run", "vhc-circle", "--set", "duration=1"] + [a for s in sets for a in ("--set", s)]
        assert main(args) == 2, sets
        err = capsys.readouterr().err
        assert needle in err and err.count("\n") == 1, err


def test_pd_body_shape_needs_vhc(capsys):
    assert main(["run", "showcase", "--set", "joint_control.kind='pd'", "--set", "duration=1"]) == 2
    assert "joint_control.kind = 'pd'" in capsys.readouterr().err


def test_vhc_circle_converges_and_estimates_the_current(tmp_path):
    out = tmp_path / "c"
    assert main(["run", "vhc-circle", "--out", str(out), "--no-plots"]) == 0
    m = json.loads((out / "summary.json").read_text())["metrics"]
    assert m["path_error_max_abs"] < 0.15                  # on the circle up to the body oscillation
    assert m["current_estimate_error_final"] < 0.002        # observer error e^{-k_o t} from ~2 cm/s
