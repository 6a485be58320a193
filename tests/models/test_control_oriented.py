"""The control-oriented model (2.33): kinematics, drift in a current, invariances, swimming direction."""

from __future__ import annotations

import math

import numpy as np
import pytest

from uwsnake.models import ControlOrientedModel
from uwsnake.sim import ClosedLoop, SolverOptions, simulate


def idx(m: ControlOrientedModel):
    """Indices of the state (2.33): phi, theta, p, v_phi, v_theta, v_t, v_n."""
    k = m.n - 1
    return dict(phi=slice(0, k), theta=k, p=slice(k + 1, k + 3), v_phi=slice(k + 3, 2 * k + 3),
                v_theta=2 * k + 3, v=slice(2 * k + 4, 2 * k + 6))


def test_kinematics_2_33_a_to_d(small_robot, rot):
    """φ̇ = v_φ, θ̇ = v_θ and ṗ = R_θ [v_t, v_n] (2.33a–d), at random states, inputs and currents."""
    rng = np.random.default_rng(10)
    for _ in range(5):
        m = ControlOrientedModel(small_robot, current=rng.normal(0, 0.1, 2))
        i = idx(m)
        x = rng.normal(0.0, 0.1, 2 * m.n + 4)
        x[i["theta"]] = rng.uniform(-math.pi, math.pi)
        xdot = m.derivatives(0.0, x, {"u": rng.normal(0, 1, m.n - 1)})
        np.testing.assert_array_equal(xdot[i["phi"]], x[i["v_phi"]])
        assert xdot[i["theta"]] == x[i["v_theta"]]
        np.testing.assert_allclose(xdot[i["p"]], rot(x[i["theta"]]) @ x[i["v"]], atol=1e-15)


@pytest.mark.parametrize("current", [(0.0, 0.0), (0.08, -0.05)])
def test_straight_robot_relaxes_to_drifting_with_the_current(small_robot, constant_actuation, tight_solver,
                                                             rot, current):
    """φ ≡ 0 (u = 0, φ(0) = v_φ(0) = 0) and v_θ(0) = 0: (2.33e,f) keep φ = 0 and θ = θ0 (nothing
    rotates, whatever the current), and (2.33g,h) become v̇_t = −(c_t/m)(v_t − V_t),
    v̇_n = −(c_n/m)(v_n − V_n) with [V_t, V_n] = R_θᵀ v_c. Closed form:
    v(t) = V + e^{−c t/m}(v0 − V) per component and p(t) = p0 + v_c t + R_θ[(m/c)(1 − e^{−c t/m})(v0 − V)].
    Tolerance 1e-9: the tight solver's global error on this linear, decaying system is ~1e-11."""
    vc = np.asarray(current)
    m = ControlOrientedModel(small_robot, current=vc)
    i = idx(m)
    theta0, p0, v0 = 0.7, np.array([1.0, -2.0]), np.array([0.3, -0.2])
    x0 = m.initial_state()
    x0[i["theta"]], x0[i["p"]], x0[i["v"]] = theta0, p0, v0
    r = simulate(ClosedLoop([constant_actuation(m.n - 1), m]), 2.0, output_step=0.01, x0=x0,
                 solver=tight_solver)
    assert r.ok, r.message
    t = r.t[:, None]
    R = rot(theta0)
    V = R.T @ vc
    rates = np.array([small_robot.c_t, small_robot.c_n]) / small_robot.link_mass
    decay = np.exp(-rates * t)
    v_expected = V + decay * (v0 - V)
    p_expected = p0 + t * vc + ((1 - decay) / rates * (v0 - V)) @ R.T
    S = r.states
    np.testing.assert_array_equal(S[:, i["phi"]], 0.0)
    np.testing.assert_array_equal(S[:, i["v_phi"]], 0.0)
    np.testing.assert_allclose(S[:, i["theta"]], theta0, atol=1e-14)
    np.testing.assert_allclose(S[:, i["v_theta"]], 0.0, atol=1e-14)
    np.testing.assert_allclose(S[:, i["v"]], v_expected, atol=1e-9)
    np.testing.assert_allclose(S[:, i["p"]], p_expected, atol=1e-9)
    # after 2 s the normal velocity has relaxed (c_n/m ≈ 11 1/s) and the tangential is relaxing (2.9 1/s)
    assert abs(S[-1, i["v"]][1] - V[1]) < 1e-8
    sig = m.kinematic_signals(S)
    np.testing.assert_allclose(sig["v_n_rel"], (decay * (v0 - V))[:, 1], atol=1e-9)


def test_rotation_alone_decays_with_lambda_1(small_robot, constant_actuation, tight_solver):
    """φ ≡ 0, no current: v_θ = v_θ0 e^{−λ1 t}, θ = θ0 + v_θ0 (1 − e^{−λ1 t})/λ1 (2.33f), and the
    body-frame velocities decay independently at c_t/m and c_n/m (2.33g,h)."""
    m = ControlOrientedModel(small_robot)
    i = idx(m)
    x0 = m.initial_state()
    x0[i["theta"]], x0[i["v_theta"]], x0[i["v"]] = -0.3, 1.5, [0.2, 0.1]
    r = simulate(ClosedLoop([constant_actuation(m.n - 1), m]), 1.5, output_step=0.01, x0=x0,
                 solver=tight_solver)
    lam = small_robot.lambda_1
    e = np.exp(-lam * r.t)
    np.testing.assert_allclose(r.states[:, i["v_theta"]], 1.5 * e, atol=1e-9)
    np.testing.assert_allclose(r.states[:, i["theta"]], -0.3 + 1.5 * (1 - e) / lam, atol=1e-9)
    rates = np.array([small_robot.c_t, small_robot.c_n]) / small_robot.link_mass
    np.testing.assert_allclose(r.states[:, i["v"]], np.exp(-rates * r.t[:, None]) * [0.2, 0.1], atol=1e-9)


def test_constant_joint_offset_gives_linear_turning_dynamics(mamba, tight_solver):
    """Hold φ ≡ φ0 ē (FL control, zero amplitude, offset φ0, zero initial error) in still water: then
    ēᵀφ = (N−1)φ0, v_φ = 0 and (2.33f–h) reduce to the linear system
        v̇_t = −(c_t/m) v_t + κ v_n,  v̇_n = −(c_n/m) v_n + κ v_t,  κ = 2 c_p (N−1) φ0 / (N m),
        v̇_θ = −λ1 v_θ + λ2 φ0 v_t,  θ̇ = v_θ,
    solved in closed form with a matrix exponential (agreement to the solver error, ~1e-10)."""
    from scipy.linalg import expm

    from uwsnake.control.joint import joint_controller_for
    from uwsnake.gaits import OffsetSchedule, SinusoidalGait

    phi0 = 0.01
    m = ControlOrientedModel(mamba)
    i = idx(m)
    p, n = mamba, mamba.n_links
    gait = SinusoidalGait(0.0, np.ones(n - 1), 1.0, 0.5, offset=OffsetSchedule(phi0))
    x0 = m.initial_state()
    x0[i["phi"]] = phi0
    x0[i["v"]] = [0.1, -0.03]
    x0[i["theta"]] = 0.2
    r = simulate(ClosedLoop([gait, joint_controller_for(m), m]), 2.0, output_step=0.01, x0=x0,
                 solver=tight_solver)
    assert r.ok, r.message
    np.testing.assert_allclose(r.states[:, i["phi"]], phi0, atol=1e-12)
    kappa = 2 * p.c_p * (n - 1) * phi0 / (n * p.link_mass)
    A = np.array([[-p.c_t / p.link_mass, kappa, 0.0, 0.0],
                  [kappa, -p.c_n / p.link_mass, 0.0, 0.0],
                  [p.lambda_2 * phi0, 0.0, -p.lambda_1, 0.0],
                  [0.0, 0.0, 1.0, 0.0]])
    z0 = np.array([0.1, -0.03, 0.0, 0.2])
    Z = np.stack([expm(A * t) @ z0 for t in r.t])
    S = r.states
    np.testing.assert_allclose(S[:, i["v"]], Z[:, :2], atol=1e-9)
    np.testing.assert_allclose(S[:, i["v_theta"]], Z[:, 2], atol=1e-9)
    np.testing.assert_allclose(S[:, i["theta"]], Z[:, 3], atol=1e-9)
    assert S[-1, i["theta"]] - 0.2 > 1e-3  # a positive offset turns the robot counter-clockwise


def test_position_is_the_integral_of_the_body_velocity(mamba):
    """Along a turning swim in a current (eel-like, with an offset so that θ changes), p(t) − p(0)
    equals ∫ R_θ [v_t, v_n] dτ. Trapezoid rule on a 2 ms grid: error ≈ h²/12·|p̈|·T ≈ 1e-7 m."""
    from scipy.integrate import cumulative_trapezoid

    from uwsnake.control.joint import joint_controller_for
    from uwsnake.gaits import OffsetSchedule, SinusoidalGait, amplitude_profile

    m = ControlOrientedModel(mamba, current=(0.02, 0.03))
    i = idx(m)
    gait = SinusoidalGait(0.05, amplitude_profile("eel_like", m.n), math.radians(120), math.radians(40),
                          offset=OffsetSchedule(0.02))
    x0 = m.initial_state()
    x0[i["theta"]], x0[i["v"]] = 2.0, [0.1, 0.02]   # far from the x axis: R_θ is no near-identity
    r = simulate(ClosedLoop([gait, joint_controller_for(m), m]), 3.0, output_step=0.002, x0=x0,
                 solver=SolverOptions("DOP853", rtol=1e-10, atol=1e-12, backend="python"))
    assert r.ok, r.message
    S = r.states
    theta = S[:, i["theta"]]
    assert np.ptp(theta) > 0.005  # it turns
    v = S[:, i["v"]]
    pdot = np.column_stack([np.cos(theta) * v[:, 0] - np.sin(theta) * v[:, 1],
                            np.sin(theta) * v[:, 0] + np.cos(theta) * v[:, 1]])
    disp = cumulative_trapezoid(pdot, r.t, axis=0, initial=0.0)
    np.testing.assert_allclose(S[:, i["p"]] - S[0, i["p"]], disp, atol=1e-6)
    sig = m.kinematic_signals(S)
    np.testing.assert_allclose(np.column_stack([sig["v_x"], sig["v_y"]]), pdot, atol=1e-15)


def test_rotating_the_initial_state_and_current_rotates_the_trajectory(mamba, gait_loop, rot, tight_solver):
    """(2.33) is written in the body frame, so rotating θ0, p0 and v_c by β gives θ + β, R_β p and the
    same body-frame velocities. Two runs at the tight tolerance agree to ~1e-9; checked at 1e-7."""
    beta = -1.1
    R = rot(beta)
    vc = np.array([0.03, 0.04])
    m0 = ControlOrientedModel(mamba, current=vc)
    m1 = ControlOrientedModel(mamba, current=R @ vc)
    i = idx(m0)
    x0 = m0.initial_state()
    x0[i["theta"]], x0[i["p"]], x0[i["v"]] = 0.2, [0.5, 0.1], [0.02, -0.01]
    x1 = x0.copy()
    x1[i["theta"]] += beta
    x1[i["p"]] = R @ x0[i["p"]]
    r0 = simulate(gait_loop(m0, "eel_like"), 3.0, output_step=0.01, x0=x0, solver=tight_solver)
    r1 = simulate(gait_loop(m1, "eel_like"), 3.0, output_step=0.01, x0=x1, solver=tight_solver)
    S0, S1 = r0.states, r1.states
    np.testing.assert_allclose(S1[:, i["theta"]], S0[:, i["theta"]] + beta, atol=1e-7)
    np.testing.assert_allclose(S1[:, i["p"]], S0[:, i["p"]] @ R.T, atol=1e-7)
    rest = np.ones(S0.shape[1], bool)
    rest[[i["theta"], i["p"].start, i["p"].start + 1]] = False
    np.testing.assert_allclose(S1[:, rest], S0[:, rest], atol=1e-7)


def test_current_is_a_galilean_boost_while_the_robot_does_not_turn(mamba, gait_loop, rot, tight_solver):
    """(2.33) depends on the velocity only through v_rel = v − R_θᵀ v_c, but it has no rotating-frame
    terms, so a current is an exact Galilean boost only while θ is constant. Lateral undulation with
    δ = 2π/(N−1) (Assumption 4, Case 2 for N = 10) has ēᵀφ ≡ 0, hence v_θ ≡ 0 by (2.33f): then with
    v(0) = R_θᵀ v_c the motion is the still-water motion plus v_c·t (to the solver error, ~1e-11)."""
    vc = np.array([0.04, -0.03])
    still = ControlOrientedModel(mamba)
    moving = ControlOrientedModel(mamba, current=vc)
    i = idx(still)
    delta = 2 * math.pi / (mamba.n_links - 1)
    x0 = still.initial_state()
    x1 = x0.copy()
    x1[i["v"]] = rot(x0[i["theta"]]).T @ vc
    r0 = simulate(gait_loop(still, delta=delta), 4.0, output_step=0.01, x0=x0, solver=tight_solver)
    r1 = simulate(gait_loop(moving, delta=delta), 4.0, output_step=0.01, x0=x1, solver=tight_solver)
    S0, S1 = r0.states, r1.states
    np.testing.assert_allclose(S0[:, i["theta"]], 0.0, atol=1e-12)
    np.testing.assert_allclose(S1[:, i["p"]], S0[:, i["p"]] + r0.t[:, None] * vc, atol=1e-9)
    np.testing.assert_allclose(S1[:, i["v"]], S0[:, i["v"]] + vc, atol=1e-9)
    np.testing.assert_allclose(S1[:, i["phi"]], S0[:, i["phi"]], atol=1e-9)
    assert S0[-1, i["p"]][0] > 0.1


@pytest.mark.parametrize("profile", ["lateral_undulation", "eel_like"])
def test_robot_swims_head_first_towards_plus_x(mamba, gait_loop, profile, swim_solver):
    """+ phase convention (1.3), Case 2 of Table 2.4 with a = α_simp (Prop. 2.2): forward along +x."""
    m = ControlOrientedModel(mamba)
    r = simulate(gait_loop(m, profile), 9.0, output_step=0.01,
                 solver=swim_solver)
    assert r.ok, r.message
    sig = m.kinematic_signals(r.states)
    k0 = np.searchsorted(r.t, 3.0)
    dx = sig["p_x"][-1] - sig["p_x"][k0]
    dy = sig["p_y"][-1] - sig["p_y"][k0]
    assert dx / (r.t[-1] - r.t[k0]) > 0.01   # > 1 cm/s (LU ≈ 6.3, eel ≈ 1.6 cm/s)
    assert abs(dy) < 0.2 * dx
    assert np.mean(sig["v_t"][k0:]) > 0.01   # along the robot's own axis
    links = m.link_positions(r.states[-1])
    assert links[-1, 0] > links[0, 0]        # head (link N) in front


def test_reversed_wave_swims_backwards(mamba, gait_loop, swim_solver):
    m = ControlOrientedModel(mamba)
    r = simulate(gait_loop(m, delta=-math.radians(40.0)), 6.0, output_step=0.01,
                 solver=swim_solver)
    assert m.kinematic_signals(r.states)["p_x"][-1] < -0.1


def test_link_positions_2_22(small_robot):
    """(2.22) with the erratum t = −L D̄ ē: links L apart along the body axis, offsets −D̄φ across it,
    their mean is the CM and adjacent normal offsets differ by φ_i."""
    m = ControlOrientedModel(small_robot)
    i = idx(m)
    x = m.initial_state()
    x[i["phi"]] = [0.01, -0.02, 0.03, 0.005]
    x[i["theta"]], x[i["p"]] = 0.0, [1.0, 2.0]
    P = m.link_positions(x)
    np.testing.assert_allclose(P.mean(axis=0), [1.0, 2.0], atol=1e-14)
    np.testing.assert_allclose(np.diff(P[:, 0]), small_robot.link_length, atol=1e-14)
    # n = −D̄φ gives D n = −φ, i.e. n_{i+1} − n_i = φ_i = y_{i+1} − y_i as in (2.38)
    np.testing.assert_allclose(np.diff(P[:, 1]), x[i["phi"]], atol=1e-14)
