"""Compiled kernels of the Chapter 4 manoeuvring controller (vhc.py, manoeuvring.py, observers.py).

Every check is against a closed form: the thesis equations (4.1)–(4.6), (4.10)–(4.11), (6.8)
evaluated by hand at chosen points, exact solutions of the compensators (4.2), numerical
differentiation in time, and the exponential decay of the observer error.
"""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from uwsnake.control.manoeuvring import ConstantReferences, Disabled, HeadingController, HeadingPD, SpeedController
from uwsnake.control.vhc import BodyShapeController, VHCCompensators, VHCGait, wrap_angle, wrap_angle_k
from uwsnake.models import ComplexModel, ControlOrientedModel
from uwsnake.observers import CurrentObserver, KnownCurrent
from uwsnake.params import PRESETS
from uwsnake.sim import AbstractBlock, ClosedLoop
from uwsnake.sim.kernel import Kernel, KernelBlock, function_reference, shape_size

SMALL = PRESETS["mamba"].with_(n_links=4)      # N = 4, three joints


# --------------------------------------------------------------------------- wrap_angle
@pytest.mark.parametrize("a, expected", [(0.3, 0.3), (math.pi, math.pi), (-math.pi, math.pi), (3 * math.pi, math.pi),
                                         (-1.5 * math.pi, 0.5 * math.pi), (7.0, 7.0 - 2 * math.pi),
                                         (-7.0, -7.0 + 2 * math.pi), (20.0, 20.0 - 6 * math.pi)])
def test_wrap_angle_points(a, expected):
    assert wrap_angle(a) == pytest.approx(expected, abs=1e-14)
    assert wrap_angle_k(a) == wrap_angle(a)
    assert isinstance(wrap_angle(np.float64(a)), float)


def test_wrap_angle_range_and_period():
    for a in np.random.default_rng(0).uniform(-50, 50, 500):
        w = wrap_angle(a)
        assert -math.pi < w <= math.pi
        k = (a - w) / (2 * math.pi)
        assert k == pytest.approx(round(k), abs=1e-12)


def test_wrap_angle_k_is_callable_from_a_kernel():
    from numba import njit

    @njit
    def twice(a):
        return 2.0 * wrap_angle_k(a)

    assert twice(3 * math.pi) == pytest.approx(2 * math.pi)


# --------------------------------------------------------------------------- the kernel contract
def _blocks():
    co = ControlOrientedModel(SMALL, current=(0.02, -0.01))
    cx = ComplexModel(SMALL, current=(0.02, -0.01))
    return [VHCCompensators(lambda_dot0=1.2), VHCGait(0.3, [1.0, 0.6, 0.2], 0.8, phi0_limit=0.2),
            BodyShapeController(cx), BodyShapeController(co), HeadingController(), SpeedController(),
            SpeedController(k_i=2.0, start_time=1.0), HeadingPD(), ConstantReferences(),
            Disabled("speed_control", ("u_lambda",)), CurrentObserver(gain=0.2), KnownCurrent([0.01, -0.02])]


def _input_value(block, name, rng):
    if name == "plant_state":
        return block.model.initial_state() + rng.normal(0, 0.05, 2 * block.model.n + 4)
    if name in ("position", "v_rel"):
        return rng.normal(0, 0.1, 2)
    if name in ("phi_ref", "dphi_ref", "dphi_ref_dlambda"):
        return rng.normal(0, 0.1, block.model.n - 1)
    return float(rng.normal(0, 0.5))


@pytest.mark.parametrize("i", range(12))
def test_blocks_follow_the_kernel_contract(i):
    block = _blocks()[i]
    rng = np.random.default_rng(i)
    assert isinstance(block, KernelBlock)
    assert set(block.output_shapes) == set(block.output_names)
    k = block.compiled()
    assert isinstance(k, Kernel) and k.params.dtype == np.float64
    for fn in (k.outputs, k.derivatives):
        if fn is not None:                     # module-level, importable by name
            mod, name = function_reference(fn)
            assert getattr(__import__(mod, fromlist=[name]), name) is fn
    assert (k.derivatives is not None) == bool(block.state_names)
    u = {s: _input_value(block, s, rng) for s in block.input_names}
    x = np.asarray(block.initial_state(), dtype=float) + rng.normal(0, 0.1, len(block.state_names))
    u_before, x_before = copy.deepcopy(u), x.copy()
    out = block.outputs(1.5, x, u)
    assert set(out) == set(block.output_names)
    for s, v in out.items():
        assert np.shape(v) == tuple(block.output_shapes[s]) and np.all(np.isfinite(v))
    # the Python method is the kernel on the flat arrays
    y = np.empty(sum(shape_size(block.output_shapes[s]) for s in block.output_names))
    k.outputs(1.5, x, np.zeros(0), block.pack_inputs(u), k.params, y)
    np.testing.assert_array_equal(y, np.concatenate([np.ravel(out[s]) for s in block.output_names]))
    dx = block.derivatives(1.5, x, u)
    assert dx.shape == (len(block.state_names),) and np.all(np.isfinite(dx))
    np.testing.assert_array_equal(x, x_before)
    for s in u:
        np.testing.assert_array_equal(u[s], u_before[s])
    if not block.feedthrough:                  # works without (yet unevaluated) inputs
        for s, v in block.outputs(1.5, x, {}).items():
            np.testing.assert_array_equal(v, out[s])


# --------------------------------------------------------------------------- compensators (4.2)
def _compensator_state(t, x0, u_lambda, u_phi0):
    """Exact solution of (4.2) for constant inputs."""
    lam, ld, p0, pd = x0
    return np.array([lam + ld * t + 0.5 * u_lambda * t * t, ld + u_lambda * t,
                     p0 + pd * t + 0.5 * u_phi0 * t * t, pd + u_phi0 * t])


def test_compensators_are_double_integrators():
    comp = VHCCompensators(lambda_dot0=1.2, lambda0=0.4, phi00=-0.1)
    x0 = comp.initial_state()
    np.testing.assert_array_equal(x0, [0.4, 1.2, -0.1, 0.0])
    u = {"u_lambda": 0.3, "u_phi0": -0.2}
    np.testing.assert_array_equal(comp.derivatives(0.0, np.array([1.0, 2.0, 3.0, 4.0]), u), [2.0, 0.3, 4.0, -0.2])
    sol = solve_ivp(lambda t, x: comp.derivatives(t, x, u), (0, 3), x0, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(sol.y[:, -1], _compensator_state(3.0, x0, 0.3, -0.2), rtol=1e-10)
    out = comp.outputs(3.0, sol.y[:, -1], {})
    np.testing.assert_array_equal([out[s] for s in comp.output_names], sol.y[:, -1])
    assert comp.initial_state() is not comp.x0


# --------------------------------------------------------------------------- the VHC (4.1)
def test_vhc_at_a_hand_computed_point():
    """α = 0.5, g = [1, 1/2, 1/4], δ = π/2, λ = π/6: the sines are 1/2, √3/2, −1/2."""
    gait = VHCGait(0.5, [1.0, 0.5, 0.25], math.pi / 2)
    u = {"lambda": math.pi / 6, "lambda_dot": 2.0, "phi0": 0.1, "phi0_dot": 0.3, "u_lambda": -1.0, "u_phi0": 0.7}
    out = gait.outputs(0.0, None, u)
    r3 = math.sqrt(3) / 2
    Phi = np.array([0.5 * 0.5, 0.25 * r3, 0.125 * -0.5])           # α g(i) sin(λ + (i−1)δ)
    dPhi = np.array([0.5 * r3, 0.25 * -0.5, 0.125 * -r3])          # α g(i) cos(λ + (i−1)δ)
    np.testing.assert_allclose(out["phi_ref"], Phi + 0.1, rtol=1e-14)
    np.testing.assert_allclose(out["dphi_ref_dlambda"], dPhi, rtol=1e-14)
    np.testing.assert_allclose(out["dphi_ref"], dPhi * 2.0 + 0.3, rtol=1e-14)
    np.testing.assert_allclose(out["ddphi_ref"], -Phi * 4.0 + dPhi * -1.0 + 0.7, rtol=1e-14)
    assert out["phi_ref"].shape == (3,)


@pytest.mark.parametrize("phi00, limit", [(0.05, math.inf), (0.3, 0.2), (-0.3, 0.2)])
def test_vhc_derivatives_match_numerical_differentiation_in_time(phi00, limit):
    """Along the exact trajectory of (4.2), φ̇_ref and φ̈_ref are the time derivatives of φ_ref and φ̇_ref.

    With |φ0| > φ0,max throughout (phi00 = ±0.3, φ̇0 small) the offset is the constant ±φ0,max and
    only the sinusoid moves."""
    gait = VHCGait(0.4, [1.0, 0.7, 0.4, 0.1], 0.9, phi0_limit=limit)
    x0, ul, uphi = np.array([0.2, 1.1, phi00, 0.01]), 0.4, -0.02

    def ref(t):
        lam, ld, p0, pd = _compensator_state(t, x0, ul, uphi)
        return gait.outputs(t, None, {"lambda": lam, "lambda_dot": ld, "phi0": p0, "phi0_dot": pd,
                                      "u_lambda": ul, "u_phi0": uphi})

    h = 1e-4
    for t in (0.3, 1.0, 2.5):
        r0, rp, rm = ref(t), ref(t + h), ref(t - h)
        np.testing.assert_allclose(r0["dphi_ref"], (rp["phi_ref"] - rm["phi_ref"]) / (2 * h), rtol=1e-7, atol=1e-9)
        np.testing.assert_allclose(r0["ddphi_ref"], (rp["dphi_ref"] - rm["dphi_ref"]) / (2 * h), rtol=1e-6, atol=1e-8)
        # ∂φ_ref/∂λ by differentiating in λ alone
        lam, ld, p0, pd = _compensator_state(t, x0, ul, uphi)
        base = {"lambda_dot": ld, "phi0": p0, "phi0_dot": pd, "u_lambda": ul, "u_phi0": uphi}
        d = (gait.outputs(t, None, {**base, "lambda": lam + h})["phi_ref"]
             - gait.outputs(t, None, {**base, "lambda": lam - h})["phi_ref"]) / (2 * h)
        np.testing.assert_allclose(r0["dphi_ref_dlambda"], d, rtol=1e-7, atol=1e-9)
        if math.isfinite(limit):
            sin_part = 0.4 * np.array([1.0, 0.7, 0.4, 0.1]) * np.sin(lam + 0.9 * np.arange(4))
            np.testing.assert_allclose(r0["phi_ref"], sin_part + math.copysign(limit, phi00), rtol=1e-13)


def test_vhc_rejects_a_non_positive_limit():
    with pytest.raises(ValueError, match="phi0_limit"):
        VHCGait(0.3, [1.0], 0.5, phi0_limit=0.0)


# --------------------------------------------------------------------------- body-shape control (4.3)
KP, KD, KUL, KUP = 2.0, 0.5, 0.1, 0.2
REFS = {"phi_ref": np.array([0.3, 0.2, 0.0]), "dphi_ref": np.array([0.0, 1.0, 0.0]),
        "dphi_ref_dlambda": np.array([1.0, 0.0, -1.0]), "u_lambda": 2.0, "u_phi0": -1.0}


def test_body_shape_law_on_the_complex_model():
    """θ = [0, 0.1, 0.3, 0.2] → φ = [0.1, 0.2, −0.1]; θ̇ = [0, 1, 1, 3] → φ̇ = [1, 0, 2] (2.1). By hand:
    u_i = 2(φ_ref − φ) + 0.5(φ̇_ref − φ̇) + 0.1 Φ' · 2 + 0.2 · (−1)."""
    m = ComplexModel(SMALL)
    x = np.concatenate([[0.0, 0.1, 0.3, 0.2], [5.0, 6.0], [0.0, 1.0, 1.0, 3.0], [0.7, 0.8]])   # θ, p, θ̇, ṗ
    u = BodyShapeController(m, kp=KP, kd=KD, k_u_lambda=KUL, k_u_phi=KUP).outputs(0.0, None, {"plant_state": x,
                                                                                              **REFS})["u"]
    expected = [2 * 0.2 + 0.5 * -1 + 0.2 - 0.2,             # 0.4 − 0.5 + 0.2 − 0.2
                2 * 0.0 + 0.5 * 1.0 + 0.0 - 0.2,
                2 * 0.1 + 0.5 * -2 - 0.2 - 0.2]
    np.testing.assert_allclose(u, expected, atol=1e-15)


def test_body_shape_law_on_the_control_oriented_model():
    """x = [φ (3), θ, p (2), v_φ (3), v_θ, v_t, v_n]: the joint coordinates are read directly."""
    m = ControlOrientedModel(SMALL)
    x = np.concatenate([[0.1, 0.2, -0.1], [0.4], [5.0, 6.0], [1.0, 0.0, 2.0], [0.3, 0.05, 0.01]])
    u = BodyShapeController(m, kp=KP, kd=KD, k_u_lambda=KUL, k_u_phi=KUP).outputs(0.0, None, {"plant_state": x,
                                                                                              **REFS})["u"]
    np.testing.assert_allclose(u, [-0.1, 0.3, -1.2], atol=1e-15)


def test_body_shape_law_is_the_printed_4_3_with_d_theta():
    """(4.3) as printed, ``k_p(Dθ + Φ + bφ0) + k_d(Dθ̇ + Φ'λ̇ + bφ̇0) + k_uλ Φ'u_λ + k_uφ b u_φ0`` with
    D of (2.1) (Dθ = −φ), fed by the VHC block."""
    rng = np.random.default_rng(4)
    m = ComplexModel(PRESETS["mamba"], current=(0.03, 0.0))
    n = m.n
    D = np.zeros((n - 1, n))
    D[np.arange(n - 1), np.arange(n - 1)] = 1.0
    D[np.arange(n - 1), np.arange(1, n)] = -1.0
    alpha, g, delta = 0.4, np.linspace(1, 0.3, n - 1), 0.7
    gait = VHCGait(alpha, g, delta)
    ctrl = BodyShapeController(m, kp=20.0, kd=5.0, k_u_lambda=0.3, k_u_phi=0.7)
    lam, ld, p0, pd, ul, up = 0.9, 1.3, 0.05, -0.2, 0.4, -0.6
    refs = gait.outputs(0.0, None, {"lambda": lam, "lambda_dot": ld, "phi0": p0, "phi0_dot": pd,
                                    "u_lambda": ul, "u_phi0": up})
    x = m.initial_state() + rng.normal(0, 0.1, 2 * n + 4)
    theta, dtheta = x[:n], x[n + 2:2 * n + 2]
    Phi = alpha * g * np.sin(lam + np.arange(n - 1) * delta)
    dPhi = alpha * g * np.cos(lam + np.arange(n - 1) * delta)
    b = np.ones(n - 1)
    printed = (20.0 * (D @ theta + Phi + b * p0) + 5.0 * (D @ dtheta + dPhi * ld + b * pd)
               + 0.3 * dPhi * ul + 0.7 * b * up)
    u = ctrl.outputs(0.0, None, {"plant_state": x, **refs, "u_lambda": ul, "u_phi0": up})["u"]
    np.testing.assert_allclose(u, printed, rtol=1e-12, atol=1e-12)


def test_body_shape_rejects_negative_gains():
    with pytest.raises(ValueError, match="joint_control.kd"):
        BodyShapeController(ComplexModel(SMALL), kd=-1.0)


# --------------------------------------------------------------------------- heading control (4.5)
def test_heading_law_at_a_hand_computed_point():
    """ε = 0.5, k_n = 2, k_1 = 0.3, k_2 = 0.4; θ̃ = 0.3, θ̃̇ = 0.05, φ0 = 0.1, φ̇0 = −0.2:
    u_φ0 = −(0.05 + 0.6)/0.5 − 0.03 + 0.08 = −1.25."""
    hc = HeadingController(epsilon=0.5, k_n=2.0, k_1=0.3, k_2=0.4)
    out = hc.outputs(0.0, None, {"theta_head": 0.5, "theta_head_dot": 0.1, "theta_ref": 0.2, "dtheta_ref": 0.05,
                                 "phi0": 0.1, "phi0_dot": -0.2})
    assert out["u_phi0"] == pytest.approx(-1.25, abs=1e-14)
    assert out["heading_error"] == pytest.approx(0.3, abs=1e-15)
    # across ±π the error is the short way round
    out = hc.outputs(0.0, None, {"theta_head": math.pi - 0.1, "theta_head_dot": 0.0, "theta_ref": -math.pi + 0.1,
                                 "dtheta_ref": 0.0, "phi0": 0.0, "phi0_dot": 0.0})
    assert out["heading_error"] == pytest.approx(-0.2, abs=1e-14)
    assert out["u_phi0"] == pytest.approx(-(2.0 * -0.2) / 0.5, abs=1e-13)


def test_heading_law_makes_the_error_decay_at_k_n_on_the_constraint_manifold():
    """With θ̃̇ = −k_n θ̃ (the sliding surface of (4.5)) the bracket vanishes: u_φ0 = −k_1 φ0 − k_2 φ̇0."""
    hc = HeadingController(epsilon=0.01, k_n=10.0, k_1=0.1, k_2=0.1)
    out = hc.outputs(0.0, None, {"theta_head": 0.3, "theta_head_dot": -10.0 * 0.1, "theta_ref": 0.2,
                                 "dtheta_ref": 0.0, "phi0": 0.5, "phi0_dot": 2.0})
    assert out["u_phi0"] == pytest.approx(-0.1 * 0.5 - 0.1 * 2.0, abs=1e-12)


# --------------------------------------------------------------------------- speed control (4.6)
def test_speed_law_at_hand_computed_points():
    """k_z = 2, k_λ = 3, s = 100: Δv = 100(0.04 − 0.05) = −1, λ̇ = 1.5 → u_λ = −2(1.5 − 3) = 3."""
    sc = SpeedController(k_z=2.0, k_lambda=3.0, speed_scale=100.0)
    assert sc.state_names == () and sc.derivatives(0.0, np.zeros(0), {}).shape == (0,)
    u = {"v_rel": np.array([0.04, 0.9]), "v_ref": 0.05, "lambda_dot": 1.5}
    assert sc.outputs(0.0, np.zeros(0), u)["u_lambda"] == pytest.approx(3.0, abs=1e-12)


def test_speed_law_with_integral_and_start_time():
    """u_λ = −k_z(λ̇ + k_λ Δv + k_i q), q̇ = Δv from start_time on; 0 and q̇ = 0 before."""
    sc = SpeedController(k_z=2.0, k_lambda=3.0, k_i=0.5, start_time=10.0, speed_scale=100.0)
    assert sc.state_names == ("speed_integral",)
    u = {"v_rel": np.array([0.04, 0.0]), "v_ref": 0.05, "lambda_dot": 1.5}
    q = np.array([4.0])
    assert sc.outputs(9.0, q, u)["u_lambda"] == 0.0
    assert sc.derivatives(9.0, q, u)[0] == 0.0
    assert sc.outputs(10.0, q, u)["u_lambda"] == pytest.approx(-2.0 * (1.5 - 3.0 + 2.0), abs=1e-12)
    assert sc.derivatives(10.0, q, u)[0] == pytest.approx(-1.0, abs=1e-12)
    assert sc.breakpoints(0.0, 20.0) == [10.0] and sc.breakpoints(10.0, 20.0) == []


@pytest.mark.parametrize("kw, needle", [({"k_z": 0.0}, "control.k_z"), ({"k_i": -1.0}, "k_speed_integral"),
                                        ({"speed_scale": 0.0}, "speed_scale")])
def test_speed_controller_validates(kw, needle):
    with pytest.raises(ValueError, match=needle):
        SpeedController(**kw)


# --------------------------------------------------------------------------- PD heading (6.8)
def test_heading_pd_at_hand_computed_points():
    pd = HeadingPD(k_p=0.5, k_d=0.1, limit=0.3)
    u = {"theta_head": 0.2, "theta_head_dot": 0.5, "theta_ref": 0.0, "dtheta_ref": 0.1}
    out = pd.outputs(0.0, None, u)                       # −0.5·0.2 − 0.1·0.4 = −0.14
    assert out["phi0"] == pytest.approx(-0.14, abs=1e-15) and out["phi0_unsaturated"] == out["phi0"]
    assert out["dphi0"] == 0.0 and out["ddphi0"] == 0.0
    out = pd.outputs(0.0, None, {**u, "theta_head": -1.0})   # +0.5 − 0.04 = 0.46 > 0.3
    assert out["phi0"] == 0.3 and out["phi0_unsaturated"] == pytest.approx(0.46, abs=1e-15)
    out = pd.outputs(0.0, None, {**u, "theta_head": 3.0, "theta_ref": -3.0})   # wrap: 6 − 2π
    assert out["phi0_unsaturated"] == pytest.approx(-0.5 * (6.0 - 2 * math.pi) - 0.04, abs=1e-14)


# --------------------------------------------------------------------------- references, switched off
def test_constant_references_and_disabled():
    out = ConstantReferences(heading=0.4, speed=0.07).outputs(3.0, np.zeros(0), {})
    assert out == {"theta_ref": 0.4, "dtheta_ref": 0.0, "v_ref": 0.07}
    d = Disabled("heading_control", ("u_phi0", "other"))
    assert d.name == "heading_control" and d.outputs(1.0, np.zeros(0), {}) == {"u_phi0": 0.0, "other": 0.0}


def test_known_current():
    kc = KnownCurrent(np.array([0.05, -0.01]))
    assert kc.name == "observer" and kc.input_names == () and not kc.feedthrough
    assert kc.output_columns == {"current_estimate": ("current_estimate_x", "current_estimate_y")}
    np.testing.assert_array_equal(kc.outputs(0.0, np.zeros(0), {})["current_estimate"], [0.05, -0.01])


# --------------------------------------------------------------------------- observer (4.10)–(4.11)
@pytest.mark.parametrize("k_o", [0.1, 0.5])
def test_observer_converges_at_rate_k_o_for_a_constant_current(k_o):
    """Robot drifting with the water (v_rel = 0) in a constant current: p = p0 + v_c t, and the
    estimate obeys v̂_c(t) = v_c − (v_c − v̂_c(0)) e^{−k_o t} exactly."""
    v_c, p0 = np.array([0.03, -0.02]), np.array([1.0, -2.0])
    obs = CurrentObserver(gain=k_o, z0=(0.01, 0.04))

    def inputs(t):
        return {"position": p0 + v_c * t, "theta_head": 0.7, "v_rel": np.zeros(2)}

    sol = solve_ivp(lambda t, z: obs.derivatives(t, z, inputs(t)), (0, 30), obs.initial_state(), rtol=1e-11,
                    atol=1e-13, dense_output=True)
    est0 = obs.outputs(0.0, obs.initial_state(), inputs(0.0))["current_estimate"]
    np.testing.assert_allclose(est0, np.array([0.01, 0.04]) + k_o * p0, rtol=1e-15)   # (4.11) at t = 0
    for t in (1.0, 5.0, 30.0):
        est = obs.outputs(t, sol.sol(t), inputs(t))["current_estimate"]
        np.testing.assert_allclose(v_c - est, (v_c - est0) * math.exp(-k_o * t), atol=1e-9)


def test_observer_error_rate_is_minus_k_o_pointwise():
    """d v̂_c/dt = ż + k_o ṗ with ṗ = R_θN v_rel + v_c (4.8) equals −k_o (v̂_c − v_c) at any point."""
    rng = np.random.default_rng(7)
    for _ in range(20):
        k_o = rng.uniform(0.05, 2.0)
        obs = CurrentObserver(gain=k_o)
        z, p, th, v_rel, v_c = rng.normal(0, 1, 2), rng.normal(0, 3, 2), rng.uniform(-4, 4), rng.normal(0, .1, 2), \
            rng.normal(0, .05, 2)
        u = {"position": p, "theta_head": th, "v_rel": v_rel}
        R = np.array([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
        est = obs.outputs(0.0, z, u)["current_estimate"]
        np.testing.assert_allclose(est, z + k_o * p, rtol=1e-14)
        rate = obs.derivatives(0.0, z, u) + k_o * (R @ v_rel + v_c)
        np.testing.assert_allclose(rate, -k_o * (est - v_c), rtol=1e-9, atol=1e-12)


def test_observer_validates_gain():
    with pytest.raises(ValueError, match="observer.gain"):
        CurrentObserver(gain=0.0)


# --------------------------------------------------------------------------- in a loop
def test_loop_with_compensators_evaluated_before_their_inputs():
    """Compensators (no feedthrough) may be evaluated before the controllers that drive them."""
    m = ComplexModel(SMALL)
    loop = ClosedLoop([VHCCompensators(lambda_dot0=1.0), ConstantReferences(heading=0.2, speed=0.05),
                       Disabled("heading_control", ("u_phi0",)), SpeedController(),
                       VHCGait(0.3, [1.0, 0.6, 0.2], 0.8), BodyShapeController(m), _Rel(m), m])
    assert [b.name for b in loop.order].index("compensators") < [b.name for b in loop.order].index("speed_control")
    x = loop.initial_state()
    sig = loop.signals(0.0, x)
    assert sig["lambda_dot"] == 1.0 and sig["u_phi0"] == 0.0 and sig["u"].shape == (3,)
    dx = loop.derivatives(0.0, x)
    sl = loop.state_slice("compensators")
    np.testing.assert_allclose(dx[sl], [1.0, sig["u_lambda"], 0.0, 0.0])
    # (4.6) at the initial state: v_rel = 0, so u_λ = −k_z(λ̇ − k_λ v_ref)
    assert sig["u_lambda"] == pytest.approx(-(1.0 - 22.5 * 0.05))


class _Rel(AbstractBlock):
    """Test helper: v_rel = 0 (the robot at rest in the water); a Python block."""

    name = "sensors"
    input_names = ("plant_state",)
    output_names = ("v_rel",)
    feedthrough = True

    def __init__(self, model):
        self.model = model

    def outputs(self, t, x, u, z=None):
        return {"v_rel": np.zeros(2)}
