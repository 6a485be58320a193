"""The compiled kernels of the Chapter 5 blocks (:mod:`uwsnake.control.adaptive`).

Every block is a :class:`~uwsnake.sim.kernel.KernelBlock`; here its kernel is checked against the
thesis's equations evaluated by hand in the test (with the errata of the module docstring), and
against the plant (2.33) where the design makes a closed-loop claim:

* sensors, VHC (5.1) with g2 = φ0,max tanh(φ0/φ0,max), the compensators λ̈ = u_λ, φ̈0 = u_φ and
  their saturation stop, the estimator integrating (5.17);
* the joint law (5.2) with explicit A, D, and V̇ of (5.5) along the plant;
* the velocity law (5.6)–(5.8), (5.14), (5.17) term by term, and (5.9), (5.15), (5.18) along the
  plant on Γ3 (ζ̇ by finite differences of the block's own ζ);
* the orientation law (5.24): θ̃⁽⁴⁾ = ν + ψ3 λ̈ (5.27), with θ⁽³⁾, θ⁽⁴⁾ obtained by nested finite
  differences of θ̈ of (5.20b) — and = ν exactly with ``compensate_lambda_ddot``.
"""

from __future__ import annotations

import importlib
import math

import numpy as np
import pytest

from uwsnake.control import _adaptive_generated as gen
from uwsnake.control.adaptive import (AbsoluteVelocitySensors, AdaptiveGains, AdaptiveJointController,
                                      AdaptiveOrientationController, AdaptiveVelocityController, OffsetCompensators,
                                      OffsetSaturationError, SaturatedVHCGait, VelocityCurrentEstimator,
                                      adaptive_blocks, gait_invariants, offset_compensators_derivatives,
                                      velocity_sensors_outputs, x_lambda_range)
from uwsnake.gaits import amplitude_profile
from uwsnake.models import ControlOrientedModel
from uwsnake.models.base import KIND_COMPLEX
from uwsnake.params import PRESETS
from uwsnake.scenarios.adaptive import read_adaptive_control
from uwsnake.scenarios.reader import TableReader
from uwsnake.sim import ClosedLoop
from uwsnake.sim.kernel import KernelBlock, function_reference, shape_size

ROBOT = PRESETS["mamba"]
ALPHA = 0.07
PHI0_MAX = ALPHA
V_REF = 0.08
GAINS = AdaptiveGains()
ADAPTIVE_CLASSES = (AbsoluteVelocitySensors, AdaptiveJointController, AdaptiveOrientationController,
                    AdaptiveVelocityController, OffsetCompensators, SaturatedVHCGait, VelocityCurrentEstimator)


# ------------------------------------------------------------------ the thesis by hand
def _chain(n):
    """A and D of the chain (Chapter 2): (N−1)×N, A adds and D subtracts adjacent links."""
    A = np.zeros((n - 1, n))
    D = np.zeros((n - 1, n))
    for i in range(n - 1):
        A[i, i] = A[i, i + 1] = 1.0
        D[i, i], D[i, i + 1] = 1.0, -1.0
    return A, D


def _AD_bar(n):
    A, D = _chain(n)
    return A @ D.T @ np.linalg.inv(D @ D.T)       # A D̄, D̄ = Dᵀ (D Dᵀ)⁻¹


def _g2(phi0, pm=PHI0_MAX):
    """g2 = φ0,max tanh(φ0/φ0,max) (Section 5.4.1) and its derivatives, by hand."""
    th = math.tanh(phi0 / pm)
    return pm * th, 1.0 - th * th, -2.0 * th * (1.0 - th * th) / pm


def _vhc(lam, phi0, profile, delta, alpha=ALPHA):
    """Φ(λ), Φ'(λ) of (5.1) (phase λ + (i−1)δ) and φ_ref = Φ + g2(φ0) ē."""
    i = np.arange(len(profile))
    Phi = alpha * np.asarray(profile) * np.sin(lam + i * delta)
    dPhi = alpha * np.asarray(profile) * np.cos(lam + i * delta)
    return Phi, dPhi, Phi + _g2(phi0)[0]


def _R_T(theta):
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, s], [-s, c]])


def _spec(delta_deg=50.0, profile="lateral_undulation", **control):
    tab = {"kind": "adaptive_backstepping", "velocity_ref": V_REF, "orientation_ref_deg": 45.0, **control}
    return read_adaptive_control(TableReader(tab, "control"), robot=ROBOT, current=(-0.04, -0.01),
                                 gait_amplitude=ALPHA, gait_phase_shift=math.radians(delta_deg),
                                 gait_profile=amplitude_profile(profile, ROBOT.n_links))


def _point(rng):
    return dict(lam=rng.uniform(0, 2 * np.pi), lam_dot=rng.uniform(1, 4), phi0=rng.uniform(-0.06, 0.06),
                phi0_dot=rng.uniform(-0.05, 0.05), theta=rng.uniform(-np.pi, np.pi), v_theta=rng.uniform(-0.3, 0.3),
                v_t=rng.uniform(0.0, 0.12), v_n=rng.uniform(-0.05, 0.05), est=rng.uniform(-0.06, 0.06, 2),
                vc=rng.uniform(-0.05, 0.05, 2), u_phi=rng.uniform(-0.5, 0.5))


def _velocity_inputs(s, u_phi=None):
    return {"lambda": s["lam"], "lambda_dot": s["lam_dot"], "phi0": s["phi0"], "phi0_dot": s["phi0_dot"],
            "theta": s["theta"], "theta_rate": s["v_theta"], "body_velocity": np.array([s["v_t"], s["v_n"]]),
            "current_estimate_velocity": np.asarray(s["est"]), "u_phi0": s["u_phi"] if u_phi is None else u_phi}


def _central(f, s, rates, h):
    """Fourth-order central difference of f along the straight line s + τ·rates (the directional
    derivative d/dt f at s when ``rates`` are the time derivatives there)."""
    def at(tau):
        q = dict(s)
        for k, r in rates.items():
            q[k] = s[k] + tau * r
        return np.asarray(f(q), dtype=float)
    return (at(-2 * h) - 8 * at(-h) + 8 * at(h) - at(2 * h)) / (12 * h)


def _close(a, b, what, rtol=1e-9, atol=1e-13):
    a, b = np.atleast_1d(np.asarray(a, dtype=float)), np.atleast_1d(np.asarray(b, dtype=float))
    assert np.all(np.abs(a - b) <= atol + rtol * np.maximum(1.0, np.abs(b))), f"{what}: {a} vs {b}"


# ------------------------------------------------------------------ the blocks are kernel blocks
def test_every_block_is_a_kernel_block_with_importable_kernels():
    """Each Chapter 5 block declares its output shapes and has module-level compiled kernels (what the
    fused loop imports by module and name); continuous states have a derivatives kernel, none is sampled."""
    model = ControlOrientedModel(ROBOT, current=(-0.04, -0.01))
    blocks = [b for b in adaptive_blocks(model, _spec(compensate_lambda_ddot=True)) if isinstance(b, ADAPTIVE_CLASSES)]
    assert {type(b) for b in blocks} == set(ADAPTIVE_CLASSES)
    loop = ClosedLoop(adaptive_blocks(model, _spec()) + [model])
    sig = loop.signals(0.2, loop.initial_state() + 0.01)
    for b in blocks:
        assert isinstance(b, KernelBlock), b.name
        assert set(b.output_shapes) == set(b.output_names), b.name
        assert not b.discrete_state_names and b.sample_period is None
        k = b.compiled()
        assert k.params.dtype == np.float64 and k.params.ndim == 1
        for fn in (k.outputs, k.derivatives):
            if fn is not None:
                mod, name = function_reference(fn)
                assert getattr(importlib.import_module(mod), name) is fn
        assert (k.derivatives is not None) == bool(b.state_names), b.name
        inputs = {s: sig.get(s, np.zeros(2)) for s in b.input_names}
        out = b.outputs(0.2, b.initial_state(), inputs)
        for name, shape in b.output_shapes.items():
            assert np.asarray(out[name]).size == shape_size(shape), (b.name, name)


# ------------------------------------------------------------------ sensors, gait, compensators, estimator
def test_velocity_sensors_read_v_t_v_n_v_theta_of_2_33():
    model = ControlOrientedModel(ROBOT, current=(0.01, 0.02))
    x = np.random.default_rng(1).normal(0, 0.1, 2 * model.n + 4)
    k = model.n - 1
    out = AbsoluteVelocitySensors(model).outputs(0.0, np.zeros(0), {"plant_state": x})
    assert out["body_velocity"].tolist() == [x[2 * k + 4], x[2 * k + 5]]
    assert out["theta_rate"] == x[2 * k + 3]
    with pytest.raises(ValueError, match="control-oriented model"):
        velocity_sensors_outputs(0.0, np.zeros(0), np.zeros(0), x, np.array([KIND_COMPLEX, model.n, 0.0, 0.0]),
                                 np.zeros(3))


def test_g2_tanh_closed_forms():
    assert gen.g2_tanh(0.0, PHI0_MAX) == (0.0, 1.0, 0.0)
    for phi0 in np.linspace(-0.3, 0.3, 13):
        _close(gen.g2_tanh(phi0, PHI0_MAX), _g2(phi0), f"g2 at {phi0}", rtol=1e-13, atol=1e-15)
        g0, g1, g2 = gen.g2_tanh(phi0, PHI0_MAX)
        assert gen.g2_tanh(-phi0, PHI0_MAX) == (-g0, g1, -g2)     # g2 odd, g2' even, g2'' odd
    for far in (400 * PHI0_MAX, -1e6):                           # deep saturation: no overflow, no NaN
        g0, g1, g2 = gen.g2_tanh(far, PHI0_MAX)
        assert g0 == math.copysign(PHI0_MAX, far) and g1 == 0.0 and g2 == 0.0


@pytest.mark.parametrize("profile", ["lateral_undulation", "eel_like"])
def test_gait_kernel_is_the_vhc_5_1(profile):
    """φ_ref = Φ(λ) + g2 ē, φ̇_ref = Φ' λ̇ + g2' φ̇0 ē, φ̈_ref = −Φ λ̇² + Φ' u_λ + (g2'' φ̇0² + g2' u_φ) ē."""
    g1 = amplitude_profile(profile, ROBOT.n_links)
    delta = math.radians(50)
    gait = SaturatedVHCGait(ALPHA, g1, delta, phi0_max=PHI0_MAX)
    rng = np.random.default_rng(2)
    for _ in range(4):
        lam, ld, phi0, p0d, ul, up = rng.uniform(-1, 1, 6) * [6, 3, 0.12, 0.1, 2, 0.5]
        out = gait.outputs(0.0, np.zeros(0), {"lambda": lam, "lambda_dot": ld, "phi0": phi0, "phi0_dot": p0d,
                                              "u_lambda": ul, "u_phi0": up})
        Phi, dPhi, ref = _vhc(lam, phi0, g1, delta)
        G0, G1, G2 = _g2(phi0)
        _close(out["phi_ref"], ref, "phi_ref", rtol=1e-12)
        _close(out["dphi_ref"], dPhi * ld + G1 * p0d, "dphi_ref", rtol=1e-12)
        _close(out["ddphi_ref"], -Phi * ld ** 2 + dPhi * ul + G2 * p0d ** 2 + G1 * up, "ddphi_ref", rtol=1e-12)
        _close([out["joint_offset"], out["offset_slope"]], [G0, G1], "g2, g2'", rtol=1e-12)
        assert np.all(np.abs(out["phi_ref"]) <= ALPHA * g1 + PHI0_MAX)          # the bound below (5.1)


def test_compensator_kernel_and_its_saturation_stop():
    comp = OffsetCompensators(phi0_max=PHI0_MAX, lambda_dot0=1.5, stop_slope=1e-2)
    x = np.array([0.3, 1.5, 0.01, -0.02])
    assert comp.derivatives(0.0, x, {"u_lambda": 0.7, "u_phi0": -0.2}).tolist() == [1.5, 0.7, -0.02, -0.2]
    assert comp.outputs(0.0, x, {}) == {"lambda": 0.3, "lambda_dot": 1.5, "phi0": 0.01, "phi0_dot": -0.02}
    assert comp.initial_state().tolist() == [0.0, 1.5, 0.0, 0.0]
    # the stop sits where g2'(φ0) = 1/cosh²(φ0/φ0,max) = stop_slope
    edge = PHI0_MAX * math.acosh(10.0)
    assert _g2(edge)[1] == pytest.approx(1e-2, rel=1e-12)
    u = {"u_lambda": 0.0, "u_phi0": 3.0}
    assert np.all(np.isfinite(comp.derivatives(0.0, np.array([0, 1, edge * (1 - 1e-9), 0]), u)))
    with pytest.raises(OffsetSaturationError, match=r"at t = 2\.5 s: phi0 = -0\.2095 m .* g2'\(phi0\) = 0\.01 < 0\.01"):
        comp.derivatives(2.5, np.array([0, 1, -edge * (1 + 1e-9), 0]), u)
    # the compiled kernel raises by itself (what a fused loop reports), with a constant message
    with pytest.raises(OffsetSaturationError, match=r"joint offset saturated: g2'\(phi0\) .* control\.phi0_max"):
        offset_compensators_derivatives(0.0, np.array([0, 1, 2 * edge, 0]), np.zeros(0), np.zeros(2),
                                        comp.compiled().params, np.zeros(4))
    assert isinstance(OffsetSaturationError("x"), ArithmeticError)   # the simulator ends the run on it


def test_velocity_estimator_integrates_its_input():
    est = VelocityCurrentEstimator(estimate0=(0.01, -0.02))
    assert est.initial_state().tolist() == [0.01, -0.02]
    assert est.derivatives(0.0, np.zeros(2), {"current_estimate_velocity_rate": np.array([3.0, -4.0])}).tolist() \
        == [3.0, -4.0]
    assert est.outputs(0.0, np.array([5.0, 6.0]), {})["current_estimate_velocity"].tolist() == [5.0, 6.0]


# ------------------------------------------------------------------ joint controller (5.2)
@pytest.mark.parametrize("n_links", [3, 10])
def test_joint_kernel_is_5_2_by_hand(n_links):
    """u = m (D Dᵀ)⁻¹[(c_n/m) v_φ − X_t v_t + βᵀθ̂ + φ̈_ref − (k1 + k2) φ̃̇ − (1 + k1 k2) φ̃],
    θ̂̇ = −γ β (φ̃̇ + k1 φ̃), X_t = (c_p/m) A Dᵀ φ, βᵀ = X_t [cos θ, sin θ]."""
    robot = ROBOT.with_(n_links=n_links)
    model = ControlOrientedModel(robot, current=(0.03, -0.01))
    g = AdaptiveGains(k_1=2.5, k_2=4.0, gamma_1=0.7)
    ctrl = AdaptiveJointController(model, g, estimate0=(0.02, 0.01))
    rng = np.random.default_rng(n_links)
    k = n_links - 1
    x = rng.normal(0, 0.05, 2 * n_links + 4)
    est = rng.uniform(-0.05, 0.05, 2)
    ref, dref, ddref = (rng.normal(0, 0.05, k) for _ in range(3))
    u = {"plant_state": x, "theta": x[k], "body_velocity": x[2 * k + 4:2 * k + 6], "phi_ref": ref, "dphi_ref": dref,
         "ddphi_ref": ddref}
    out = ctrl.outputs(0.0, est, u)
    A, D = _chain(n_links)
    m, c_n, c_p = robot.link_mass, robot.c_n, robot.c_p
    phi, v_phi, theta, v_t = x[:k], x[k + 3:2 * k + 3], x[k], x[2 * k + 4]
    X_t = c_p / m * A @ D.T @ phi
    betaT = np.outer(X_t, [math.cos(theta), math.sin(theta)])
    e, de = phi - ref, v_phi - dref
    u_hand = m * np.linalg.solve(D @ D.T, c_n / m * v_phi - X_t * v_t + betaT @ est + ddref - (g.k_1 + g.k_2) * de
                                 - (1 + g.k_1 * g.k_2) * e)
    _close(out["u"], u_hand, "u (5.2)", rtol=1e-9, atol=1e-12)
    _close(ctrl.derivatives(0.0, est, u), -g.gamma_1 * betaT.T @ (de + g.k_1 * e), "update law (5.2)", atol=1e-15)
    assert out["current_estimate_joint"].tolist() == est.tolist()
    assert out["joint_error_norm"] == pytest.approx(np.linalg.norm(e), rel=1e-12)
    assert out["joint_regressor_norm"] == pytest.approx(np.linalg.norm(X_t), rel=1e-12)
    # on the manifold φ = φ_ref, v_φ = φ̇_ref nothing is learnt: θ̂̇ = 0
    on = dict(u, phi_ref=phi.copy(), dphi_ref=v_phi.copy())
    assert np.all(ctrl.derivatives(0.0, est, on) == 0.0)


@pytest.mark.parametrize("seed", range(2))
def test_joint_lyapunov_5_5_along_the_plant(seed):
    """V = |ξ1|²/2 + |ξ2|²/2 + |v_c − θ̂|²/(2γ): with the plant (2.33) driven by u of (5.2),
    V̇ = ξ1·ξ̇1 + ξ2·ξ̇2 − θ̃·θ̂̇/γ = −k1|ξ1|² − k2|ξ2|², as gen.lyapunov_joint says."""
    rng = np.random.default_rng(40 + seed)
    vc = rng.uniform(-0.05, 0.05, 2)
    model = ControlOrientedModel(ROBOT, current=vc)
    ctrl = AdaptiveJointController(model, GAINS)
    k = model.n - 1
    x = rng.normal(0, 0.03, 2 * model.n + 4)
    est = rng.uniform(-0.05, 0.05, 2)
    ref, dref, ddref = (rng.normal(0, 0.05, k) for _ in range(3))
    u = {"plant_state": x, "theta": x[k], "body_velocity": x[2 * k + 4:2 * k + 6], "phi_ref": ref, "dphi_ref": dref,
         "ddphi_ref": ddref}
    dx = model.derivatives(0.0, x, {"u": ctrl.outputs(0.0, est, u)["u"]})
    dest = ctrl.derivatives(0.0, est, u)
    xi1 = x[:k] - ref
    dxi1 = x[k + 3:2 * k + 3] - dref
    xi2 = dxi1 + GAINS.k_1 * xi1
    dxi2 = dx[k + 3:2 * k + 3] - ddref + GAINS.k_1 * dxi1
    err = vc - est
    dV = xi1 @ dxi1 + xi2 @ dxi2 - err @ dest / GAINS.gamma_1
    V_gen, dV_gen = gen.lyapunov_joint(xi1, xi2, err[0], err[1], GAINS.k_1, GAINS.k_2, GAINS.gamma_1)
    assert V_gen == pytest.approx(0.5 * xi1 @ xi1 + 0.5 * xi2 @ xi2 + err @ err / (2 * GAINS.gamma_1), rel=1e-12)
    assert dV == pytest.approx(-GAINS.k_1 * xi1 @ xi1 - GAINS.k_2 * xi2 @ xi2, rel=1e-8)
    assert dV_gen == pytest.approx(dV, rel=1e-8)


# ------------------------------------------------------------------ velocity controller (5.6)–(5.18)
@pytest.mark.parametrize("profile, delta_deg", [("lateral_undulation", 50.0), ("eel_like", 40.0)])
@pytest.mark.parametrize("seed", range(2))
def test_velocity_kernel_term_by_term(profile, delta_deg, seed):
    """X_n, X_φ (5.6), X_λ, β_λ,1 (5.7), ζ*, ζ (5.8), z1, z2, β_λ,2 (5.14), θ̂̇_λ (5.17) by hand;
    u_λ is affine in u_φ."""
    g1 = amplitude_profile(profile, ROBOT.n_links)
    delta = math.radians(delta_deg)
    model = ControlOrientedModel(ROBOT)
    ctrl = AdaptiveVelocityController(model, gait_invariants(ROBOT.n_links, ALPHA, g1, delta), GAINS, v_ref=V_REF,
                                      phi0_max=PHI0_MAX)
    s = _point(np.random.default_rng(10 + seed))
    out = ctrl.outputs(0.0, np.zeros(0), _velocity_inputs(s))
    N, m, c_t, c_n, c_p = ROBOT.n_links, ROBOT.link_mass, ROBOT.c_t, ROBOT.c_n, ROBOT.c_p
    e = np.ones(N - 1)
    Phi, dPhi, ref = _vhc(s["lam"], s["phi0"], g1, delta)
    G1 = _g2(s["phi0"])[1]
    X_n = 2 * c_p / (N * m) * e @ ref
    X_phi = c_p / (N * m) * ref @ _AD_bar(N)
    X_l = X_phi @ dPhi
    beta1 = np.array([-c_t / m, X_n]) @ _R_T(s["theta"])
    z1 = s["v_t"] - V_REF
    zeta_star = (-c_t / m * V_REF + X_n * s["v_n"] - X_phi @ e * G1 * s["phi0_dot"] - beta1 @ s["est"]
                 + GAINS.k_lambda_1 * z1)
    zeta = zeta_star / X_l
    z2 = s["lam_dot"] - zeta
    beta2 = np.array([GAINS.k_lambda_1 * c_t / m - X_n ** 2, -GAINS.k_lambda_1 * X_n + X_n * c_n / m]) \
        @ _R_T(s["theta"]) / X_l
    assert X_l < 0                                                  # the + phase convention (module docstring)
    _close(out["x_lambda"], X_l, "X_lambda")
    _close([out["v_ref"], out["velocity_error"]], [V_REF, z1], "v_ref, z1", rtol=0, atol=0)
    _close([out["lambda_dot_ref"], out["lambda_dot_error"]], [zeta, z2], "zeta (5.8), z2", rtol=1e-8)
    _close(out["velocity_regressor"], np.concatenate([beta1, beta2]), "beta_1, beta_2 (5.14)", rtol=1e-8)
    _close(out["current_estimate_velocity_rate"], -GAINS.gamma_2 * (beta1 * z1 + beta2 * z2), "(5.17)", rtol=1e-8)
    # u_λ = u_λ0 + b u_φ: the φ̈0 term of (5.12)
    ul = [ctrl.outputs(0.0, np.zeros(0), _velocity_inputs(s, u_phi=v))["u_lambda"] for v in (0.0, 1.0, -2.5)]
    assert ul[2] == pytest.approx(ul[0] - 2.5 * (ul[1] - ul[0]), rel=1e-9, abs=1e-12)
    # the generated X_λ kernel and the reader's range check use the same X_λ
    P = ctrl.P
    assert gen.x_lambda(s["lam"], _g2(s["phi0"])[0], P)[0] == pytest.approx(X_l, rel=1e-10)


def _gamma3_plant(model, s, g1, delta):
    """Plant state on Γ3 (5.3): φ = φ_ref(λ, φ0), v_φ = φ̇_ref, by hand."""
    k = model.n - 1
    _, dPhi, ref = _vhc(s["lam"], s["phi0"], g1, delta)
    x = np.zeros(2 * model.n + 4)
    x[:k] = ref
    x[k] = s["theta"]
    x[k + 3:2 * k + 3] = dPhi * s["lam_dot"] + _g2(s["phi0"])[1] * s["phi0_dot"]
    x[2 * k + 3:2 * k + 6] = (s["v_theta"], s["v_t"], s["v_n"])
    return x


@pytest.mark.parametrize("seed", range(3))
def test_velocity_loop_along_the_plant_5_9_5_15_5_18(seed):
    """On Γ3 the real plant (2.33) and the block give ż1 (5.9), ż2 (5.15) (ζ̇ by finite differences of the
    block's own ζ along the closed loop) and V̇2 = −(c_t/m + k_λ,1) z1² − k_λ,2 z2² (5.18)."""
    g1 = amplitude_profile("lateral_undulation", ROBOT.n_links)
    delta = math.radians(50)
    s = _point(np.random.default_rng(20 + seed))
    model = ControlOrientedModel(ROBOT, current=s["vc"])
    k = model.n - 1
    ctrl = AdaptiveVelocityController(model, gait_invariants(ROBOT.n_links, ALPHA, g1, delta), GAINS, v_ref=V_REF,
                                      phi0_max=PHI0_MAX)
    out = ctrl.outputs(0.0, np.zeros(0), _velocity_inputs(s))
    dx = model.derivatives(0.0, _gamma3_plant(model, s, g1, delta), {"u": np.zeros(k)})
    dv_theta, dv_t, dv_n = dx[2 * k + 3], dx[2 * k + 4], dx[2 * k + 5]
    z1, z2, X_l, u_l = out["velocity_error"], out["lambda_dot_error"], out["x_lambda"], out["u_lambda"]
    b1, b2 = out["velocity_regressor"][:2], out["velocity_regressor"][2:]
    dest = out["current_estimate_velocity_rate"]
    err = s["vc"] - s["est"]
    ct_m = ROBOT.c_t / ROBOT.link_mass
    assert dv_t == pytest.approx(-(ct_m + GAINS.k_lambda_1) * z1 - X_l * z2 - b1 @ err, rel=1e-9, abs=1e-13)

    def zeta(q):
        q = dict(q, est=np.array([q["est_x"], q["est_y"]]))
        return ctrl.outputs(0.0, np.zeros(0), _velocity_inputs(q))["lambda_dot_ref"]

    sq = dict(s, est_x=s["est"][0], est_y=s["est"][1])
    rates = {"lam": s["lam_dot"], "lam_dot": u_l, "phi0": s["phi0_dot"], "phi0_dot": s["u_phi"], "theta": s["v_theta"],
             "v_theta": dv_theta, "v_t": dv_t, "v_n": dv_n, "est_x": dest[0], "est_y": dest[1]}
    dz2 = u_l - float(_central(zeta, sq, rates, 1e-4))
    assert dz2 == pytest.approx(X_l * z1 - GAINS.k_lambda_2 * z2 - b2 @ err, rel=1e-6, abs=1e-9)
    dV2 = z1 * dv_t + z2 * dz2 - err @ dest / GAINS.gamma_2
    V2, dV2_gen = gen.lyapunov_velocity(z1, z2, err[0], err[1], ctrl.P)
    assert V2 == pytest.approx(0.5 * z1 ** 2 + 0.5 * z2 ** 2 + err @ err / (2 * GAINS.gamma_2), rel=1e-12)
    assert dV2_gen == pytest.approx(-(ct_m + GAINS.k_lambda_1) * z1 ** 2 - GAINS.k_lambda_2 * z2 ** 2, rel=1e-12)
    assert dV2 == pytest.approx(dV2_gen, rel=1e-6, abs=1e-9)


def test_x_lambda_range_is_the_range_of_the_thesis_x_lambda():
    """min/max over λ and g2 ∈ {−φ0,max, 0, φ0,max} of X_λ = (c_p/(N m)) φ_refᵀ A D̄ Φ'(λ) (after (5.7))."""
    for profile, delta_deg in (("lateral_undulation", 40.0), ("eel_like", 50.0), ("lateral_undulation", 170.0)):
        g1 = amplitude_profile(profile, ROBOT.n_links)
        delta = math.radians(delta_deg)
        N, M = ROBOT.n_links, _AD_bar(ROBOT.n_links)
        vals = []
        for g2 in (-PHI0_MAX, 0.0, PHI0_MAX):
            for lam in np.linspace(0, 2 * np.pi, 181, endpoint=False):
                Phi, dPhi, _ = _vhc(lam, 0.0, g1, delta)
                vals.append(ROBOT.c_p / (N * ROBOT.link_mass) * (Phi + g2) @ M @ dPhi)
        lo, hi = x_lambda_range(ControlOrientedModel(ROBOT), ALPHA, g1, delta, PHI0_MAX)
        assert lo == pytest.approx(min(vals), rel=1e-10, abs=1e-15)
        assert hi == pytest.approx(max(vals), rel=1e-10, abs=1e-15)


# ------------------------------------------------------------------ orientation controller (5.24)
_STENCIL = ((-2, 1 / 12), (-1, -8 / 12), (1, 8 / 12), (2, -1 / 12))
_ORIENT = ("theta", "v_theta", "lam", "lam_dot", "phi0", "phi0_dot")


def _orientation_flow(s, g1, delta, est):
    """θ̈ of (5.20b) on Γ2 with θ̂_λ for v_c (Assumption 10), by hand, and d/dt of the finite-differenced
    derivatives: θ⁽³⁾ = D θ̈, θ⁽⁴⁾ = D θ⁽³⁾ along θ̇ = v_θ, v̇_θ = θ̈, λ̈ = u_λ, φ̈0 = u_φ."""
    N = ROBOT.n_links

    def th2(q):
        psi1 = ROBOT.lambda_2 * (V_REF - math.cos(q["theta"]) * est[0] - math.sin(q["theta"]) * est[1])
        return -ROBOT.lambda_1 * q["v_theta"] + psi1 / (N - 1) * _vhc(q["lam"], q["phi0"], g1, delta)[2].sum()

    def ddt(f, q, u_lam, u_phi, h):
        r = dict(zip(_ORIENT, (q["v_theta"], th2(q), q["lam_dot"], u_lam, q["phi0_dot"], u_phi)))
        return sum(c * f({key: q[key] + j * h * r[key] for key in _ORIENT}) for j, c in _STENCIL) / h

    def th3(q):
        return ddt(th2, q, 0.0, 0.0, 1e-3)        # θ̈ does not depend on λ̇, φ̇0: u does not enter

    def th4(u_lam, u_phi):
        return ddt(th3, s, u_lam, u_phi, 1e-3)

    return th2(s), th3(s), th4


@pytest.mark.parametrize("compensate", [False, True])
@pytest.mark.parametrize("seed", range(2))
def test_orientation_kernel_gives_5_27(compensate, seed):
    """θ̃⁽⁴⁾ = ν + ψ3 λ̈ with u_φ of (5.24) (ν = −k3 θ̃⁽³⁾ − k2 θ̃̈ − k1 θ̃̇ − k0 θ̃), and θ̃⁽⁴⁾ = ν with
    compensate_lambda_ddot and λ̈ = u_λ of the velocity block; ψ3 (5.23, phase +) and ψ1 g2' by hand."""
    g1 = amplitude_profile("lateral_undulation", ROBOT.n_links)
    delta = math.radians(50)
    s = _point(np.random.default_rng(30 + seed))
    s["phi0"] *= 0.5
    model = ControlOrientedModel(ROBOT)
    inv = gait_invariants(ROBOT.n_links, ALPHA, g1, delta)
    theta_ref = 0.4
    ori = AdaptiveOrientationController(model, inv, GAINS, theta_ref=theta_ref, v_ref=V_REF, phi0_max=PHI0_MAX,
                                        compensate_lambda_ddot=compensate)
    vel = AdaptiveVelocityController(model, inv, GAINS, v_ref=V_REF, phi0_max=PHI0_MAX)
    u = _velocity_inputs(s)
    out = ori.outputs(0.0, np.zeros(0), {key: u[key] for key in ori.input_names})
    u_phi = out["u_phi0"]
    th2, th3, th4 = _orientation_flow(s, g1, delta, s["est"])
    err = math.remainder(s["theta"] - theta_ref, 2 * math.pi)
    nu = -GAINS.k_phi_3 * th3 - GAINS.k_phi_2 * th2 - GAINS.k_phi_1 * s["v_theta"] - GAINS.k_phi_0 * err
    psi1 = ROBOT.lambda_2 * (V_REF - math.cos(s["theta"]) * s["est"][0] - math.sin(s["theta"]) * s["est"][1])
    psi3 = psi1 / (ROBOT.n_links - 1) * _vhc(s["lam"], s["phi0"], g1, delta)[1].sum()
    assert out["orientation_error"] == pytest.approx(err, abs=1e-15) and out["theta_ref"] == theta_ref
    assert out["psi3"] == pytest.approx(psi3, rel=1e-9, abs=1e-14)
    ul0 = vel.outputs(0.0, np.zeros(0), _velocity_inputs(s, u_phi=0.0))["u_lambda"]
    b = vel.outputs(0.0, np.zeros(0), _velocity_inputs(s, u_phi=1.0))["u_lambda"] - ul0
    gain = psi1 * _g2(s["phi0"])[1] + (psi3 * b if compensate else 0.0)
    assert out["offset_gain"] == pytest.approx(gain, rel=1e-8)
    scale = max(1.0, abs(nu))
    if compensate:
        u_lam = vel.outputs(0.0, np.zeros(0), _velocity_inputs(s, u_phi=u_phi))["u_lambda"]
        assert th4(u_lam, u_phi) == pytest.approx(nu, abs=1e-8 * scale)
    else:
        for u_lam in (0.0, 1.3):
            assert th4(u_lam, u_phi) == pytest.approx(nu + psi3 * u_lam, abs=1e-8 * scale)
    # disabled (Section 5.4.1, first runs): u_φ = 0, everything else unchanged
    off = AdaptiveOrientationController(model, inv, GAINS, theta_ref=theta_ref, v_ref=V_REF, phi0_max=PHI0_MAX,
                                        enabled=False, compensate_lambda_ddot=compensate)
    o2 = off.outputs(0.0, np.zeros(0), {key: u[key] for key in off.input_names})
    assert o2["u_phi0"] == 0.0 and {k: v for k, v in o2.items() if k != "u_phi0"} == \
        {k: v for k, v in out.items() if k != "u_phi0"}


def test_orientation_error_is_wrapped():
    model = ControlOrientedModel(ROBOT)
    g1 = amplitude_profile("lateral_undulation", ROBOT.n_links)
    ori = AdaptiveOrientationController(model, gait_invariants(ROBOT.n_links, ALPHA, g1, 0.8), GAINS, theta_ref=-3.0,
                                        v_ref=V_REF, phi0_max=PHI0_MAX)
    u = {"theta": 3.0, "theta_rate": 0.0, "lambda": 0.0, "lambda_dot": 2.0, "phi0": 0.0, "phi0_dot": 0.0,
         "current_estimate_velocity": np.zeros(2)}
    assert ori.outputs(0.0, np.zeros(0), u)["orientation_error"] == pytest.approx(6.0 - 2 * math.pi, abs=1e-15)
    u["theta"] = -3.0 + math.pi              # exactly π stays π: (−π, π]
    assert ori.outputs(0.0, np.zeros(0), u)["orientation_error"] == pytest.approx(math.pi, abs=1e-15)
