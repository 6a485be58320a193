"""Added mass (2.9), (2.11) in the complex model and current fields read per link (issue 16, items 5-6)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from uwsnake.currents import ShearCurrent, TidalCurrent, VortexCurrent, current_at
from uwsnake.models import ComplexModel, ControlOrientedModel, FluidModel
from uwsnake.models.hydrodynamics import drag_forces
from uwsnake.observers import CurrentObserver
from uwsnake.scenarios.reader import ScenarioError
from uwsnake.scenarios.run import RunScenario
from uwsnake.sensors import IdealSensors
from uwsnake.sim import ClosedLoop, SolverOptions, simulate

ADDED_MASS_ONLY = FluidModel(False, False, False, True)


def random_state(model, rng, *, speed=0.2):
    n = model.n
    return np.concatenate([rng.normal(0.0, 0.3, n), [0.3, -0.1], rng.normal(0.0, 1.0, n),
                           rng.uniform(-speed, speed, 2)])


def derivatives(model, x, t=0.0, u=None):
    u = np.zeros(model.n - 1) if u is None else u
    return model.derivatives(t, x, {"u": u})      # the kernel with its shared term (M, F, ... at x)


# --------------------------------------------------------------------------- added mass
def test_added_mass_with_zero_coefficients_is_the_thesis_model(small_robot):
    """fluid.added_mass on with μ_n = μ_θ = 0 gives (2.18) to rounding; with the switch off the defaults
    (μ_n = m) change nothing either."""
    rng = np.random.default_rng(11)
    off = ComplexModel(small_robot, current=(0.03, -0.02))
    zero = ComplexModel(small_robot.with_(mu_n=0.0, mu_theta=0.0), current=(0.03, -0.02),
                        fluid=FluidModel(added_mass=True))
    on = ComplexModel(small_robot, current=(0.03, -0.02), fluid=FluidModel(added_mass=True))
    for _ in range(4):
        x = random_state(off, rng)
        u = rng.normal(0.0, 0.5, off.n - 1)
        np.testing.assert_allclose(derivatives(zero, x, u=u), derivatives(off, x, u=u), rtol=1e-12, atol=1e-13)
        assert not np.allclose(derivatives(on, x, u=u), derivatives(off, x, u=u), rtol=1e-3)


def test_translating_straight_robot_has_effective_normal_mass_m_plus_mu_n(small_robot, constant_actuation,
                                                                         tight_solver):
    """A straight, unactuated robot with linear drag only, moving with ṗ(0) = (w0, v0) across its axis:
    each link obeys (m + μ_n) v̇_n = −c_n v_n and m v̇_t = −c_t v_t, so ṗ_y = v0 e^{−c_n t/(m+μ_n)} and
    ṗ_x = w0 e^{−c_t t/m} (no tangential added mass in (2.9)). Solver error ~1e-9."""
    p = small_robot
    m = ComplexModel(p, fluid=FluidModel(True, False, False, True))
    x0 = m.initial_state()
    x0[-2:] = (0.1, 0.2)
    r = simulate(ClosedLoop([constant_actuation(m.n - 1), m]), 1.0, output_step=0.05, x0=x0, solver=tight_solver)
    assert r.ok, r.message
    t = r.t
    np.testing.assert_allclose(r.states[:, -1], 0.2 * np.exp(-p.c_n * t / (p.link_mass + p.mu_n)), rtol=1e-7)
    np.testing.assert_allclose(r.states[:, -2], 0.1 * np.exp(-p.c_t * t / p.link_mass), rtol=1e-7)
    np.testing.assert_allclose(r.states[:, :m.n], 0.0, atol=1e-12)


def test_added_mass_free_motion_conserves_energy(small_robot, constant_actuation, tight_solver):
    """No drag, no fluid torque, no current, u = 0, added mass on: (2.9) and (2.11) only exchange energy
    with the fluid (f_A·v = −d/dt ½ μ_n v_n²), so T + ½ Σ μ_n v_n,i² + ½ Σ μ_θ θ̇_i² is constant while
    the body's own T is not."""
    m = ComplexModel(small_robot, fluid=ADDED_MASS_ONLY)
    x0 = random_state(m, np.random.default_rng(5))
    r = simulate(ClosedLoop([constant_actuation(m.n - 1), m]), 2.0, output_step=0.02, x0=x0, solver=tight_solver)
    assert r.ok, r.message
    T = np.array([m.kinetic_energy(x) for x in r.states])
    E = T + np.array([m.fluid_kinetic_energy(x) for x in r.states])
    np.testing.assert_allclose(E, E[0], rtol=1e-7)
    assert np.ptp(T) > 1e-3 * T[0]


def test_added_mass_cm_acceleration_balances_the_link_forces(small_robot):
    """The coupled solution (Schur complement) against the link-level balance N m p̈ = Σ f_A,i with (2.9):
    f_A,i = −μ_n n_i (n_iᵀ a_i − θ̇_i v_t,i), a_i from differentiating (2.6) with the computed θ̈, p̈.
    (2.9) omits the ω×(M_A v) term of Kirchhoff's equations, so the fluid impulse
    N m ṗ + Σ μ_n n_i v_n,i is not conserved; its rate is Σ μ_n ṅ_i v_n,i, checked too."""
    m = ComplexModel(small_robot, fluid=ADDED_MASS_ONLY)
    rng = np.random.default_rng(13)
    n, lK = m.n, small_robot.l * m.mats.K
    mu = small_robot.mu_n
    for _ in range(3):
        x = random_state(m, rng)
        u = rng.normal(0.0, 0.3, n - 1)
        dx = derivatives(m, x, u=u)
        theta, _, w, pdot = m.split(x)
        ddth, ddp = dx[n + 2:2 * n + 2], dx[-2:]
        s, c = np.sin(theta), np.cos(theta)
        ax = lK.T @ (c * w ** 2 + s * ddth) + ddp[0]           # d/dt of (2.6)
        ay = lK.T @ (s * w ** 2 - c * ddth) + ddp[1]
        xd, yd = m.link_velocities(s, c, w, pdot)
        vn, vt = -s * xd + c * yd, c * xd + s * yd
        dvn = -s * ax + c * ay - w * vt
        force = -mu * np.array([np.sum(-s * dvn), np.sum(c * dvn)])
        np.testing.assert_allclose(small_robot.total_mass * ddp, force, rtol=1e-10, atol=1e-12)
        impulse_rate = small_robot.total_mass * ddp + mu * np.array([np.sum(-s * dvn - c * w * vn),
                                                                     np.sum(c * dvn - s * w * vn)])
        np.testing.assert_allclose(impulse_rate, mu * np.array([np.sum(-c * w * vn), np.sum(-s * w * vn)]),
                                   atol=1e-12)


def test_added_mass_reduced_inertia_is_symmetric_positive_definite_and_larger(small_robot):
    """The reduced M (Schur complement of the (θ, p) mass matrix) stays SPD and only grows with μ."""
    rng = np.random.default_rng(3)
    off = ComplexModel(small_robot)
    on = ComplexModel(small_robot, fluid=FluidModel(added_mass=True))
    for _ in range(3):
        x = random_state(off, rng)
        M0, *_ = off.dynamics_terms(x)
        M1, *_ = on.dynamics_terms(x)
        np.testing.assert_allclose(M1, M1.T, atol=1e-14)
        assert np.linalg.eigvalsh(M1 - M0).min() > -1e-14
        assert np.linalg.eigvalsh(M1).min() > 0


# --------------------------------------------------------------------------- current fields
def test_tidal_current_with_zero_amplitude_is_the_constant_current_bit_for_bit(small_robot):
    """A 'varying' current with zero amplitude takes the constant path: identical derivatives (both
    models, with and without added mass) and identical relative-velocity measurements."""
    rng = np.random.default_rng(7)
    still = TidalCurrent((0.04, -0.03), amplitude=(0.0, 0.0), period=30.0)
    for cls, kw in ((ComplexModel, {}), (ComplexModel, {"fluid": FluidModel(added_mass=True)}),
                    (ControlOrientedModel, {})):
        a, b = cls(small_robot, current=(0.04, -0.03), **kw), cls(small_robot, current=still, **kw)
        for t in (0.0, 7.3):
            x = random_state(a, rng)
            assert np.array_equal(derivatives(a, x, t), derivatives(b, x, t))
            ya, yb = (IdealSensors(mm).outputs(t, None, {"plant_state": x}) for mm in (a, b))
            assert all(np.array_equal(ya[k], yb[k]) for k in ya)


@pytest.mark.parametrize("field", [(0.05, -0.02), TidalCurrent((0.02, 0.01), amplitude=(0.03, -0.02), period=20.0,
                                                                 phase=0.4)])
@pytest.mark.parametrize("fluid", [FluidModel(), FluidModel(added_mass=True)])
def test_robot_drifting_with_a_uniform_current_feels_no_drag(small_robot, field, fluid):
    """Galilean invariance: a rigid (θ̇ = 0), bent robot moving with a uniform current has zero relative
    velocity on every link, so no drag acts; it keeps its shape and its CM accelerates with the water,
    p̈ = ∂v_c/∂t (the pressure-gradient force m Dv_c/Dt of a time-varying current; zero for a constant one)."""
    m = ComplexModel(small_robot, current=field, fluid=fluid)
    x = random_state(m, np.random.default_rng(2))
    t = 3.1
    n = m.n
    x[n + 2:2 * n + 2] = 0.0
    cur = current_at(m.current_field.packed(), 0, 0.0, 0.0, t)
    x[-2:] = cur[:2]
    dx = derivatives(m, x, t)
    np.testing.assert_allclose(dx[n + 2:2 * n + 2], 0.0, atol=1e-12)
    np.testing.assert_allclose(dx[-2:], cur[2:4], atol=1e-12)
    if not fluid.added_mass:                                  # the link forces: only the pressure gradient
        _, _, fx, fy = m.dynamics_terms(x, t)
        np.testing.assert_allclose(fx, small_robot.link_mass * cur[2], atol=1e-12)
        np.testing.assert_allclose(fy, small_robot.link_mass * cur[3], atol=1e-12)


@pytest.mark.parametrize("field", [ShearCurrent((0.01, 0.0), gradient=((0.0, 0.05), (0.0, 0.0)), origin=(0.2, 0.0)),
                                   VortexCurrent((0.0, 0.01), center=(0.0, 0.4), circulation=0.2, core_radius=0.15)])
def test_spatial_fields_are_read_at_each_link_and_have_the_stated_gradient(small_robot, field):
    """The drag of the complex model uses v_c at each link's CM (2.4), not at the CM of the robot (plus
    the pressure-gradient force m (∇v_c) v_c of the steady field); the returned gradient is the field's
    (central differences); both fields are divergence-free, the vortex irrotational outside its core."""
    m = ComplexModel(small_robot, current=field, fluid=FluidModel(True, True, False))
    rng = np.random.default_rng(9)
    x = random_state(m, rng)
    theta, _, dtheta, pdot = m.split(x)
    P = m.link_positions(x)
    vc = field.at(P[:, 0], P[:, 1], 0.0)
    xd, yd = m.link_velocities(np.sin(theta), np.cos(theta), dtheta, pdot)
    fx, fy = drag_forces(np.sin(theta), np.cos(theta), xd - vc[:, 0], yd - vc[:, 1], small_robot.c_t,
                         small_robot.c_n)
    cp = field.packed()
    for i, (px, py) in enumerate(P):                          # + m (∇v_c) v_c, the steady fluid acceleration
        u, v, _, _, ux, uy, vx, vy = current_at(cp, 0, px, py, 0.0)
        fx[i] += small_robot.link_mass * (ux * u + uy * v)
        fy[i] += small_robot.link_mass * (vx * u + vy * v)
    _, _, gx, gy = m.dynamics_terms(x)
    np.testing.assert_allclose(gx, fx, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(gy, fy, rtol=1e-12, atol=1e-15)
    assert np.ptp(vc[:, 0]) + np.ptp(vc[:, 1]) > 1e-3        # the links really see different currents
    h = 1e-6
    for (px, py) in ((0.31, -0.2), (0.05, 0.45), (-0.6, 1.1)):
        r = current_at(cp, 0, px, py, 0.0)
        fd = [(np.array(current_at(cp, 0, px + dx_, py + dy_, 0.0)[:2]) -
               np.array(current_at(cp, 0, px - dx_, py - dy_, 0.0)[:2])) / (2 * h) for dx_, dy_ in ((h, 0), (0, h))]
        np.testing.assert_allclose([r[4], r[6], r[5], r[7]], [fd[0][0], fd[0][1], fd[1][0], fd[1][1]], atol=1e-6)
        assert abs(r[4] + r[7]) < 1e-12                     # divergence
        if isinstance(field, VortexCurrent) and math.hypot(px - 0.0, py - 0.4) > field.core_radius:
            assert abs(r[6] - r[5]) < 1e-12                 # vorticity outside the core


def test_observer_tracks_a_slow_tidal_current_within_the_gain_bound(small_robot, constant_actuation):
    """With a varying current the observer error of (4.10)-(4.11) obeys ė = v̇_c − k_o e, so
    |e(t)| <= |e(0)| e^{−k_o t} + max|v̇_c|/k_o, and for a sinusoid it settles to the first-order lag
    |A| ω / sqrt(k_o² + ω²). Checked on a drifting control-oriented robot with exact sensors."""
    k_o = 0.2
    field = TidalCurrent((-0.01, 0.01), amplitude=(0.02, -0.01), period=40.0)
    m = ControlOrientedModel(small_robot, current=field)
    obs = CurrentObserver(gain=k_o, z0=(0.03, 0.0))
    loop = ClosedLoop([constant_actuation(m.n - 1), IdealSensors(m), obs, m])
    r = simulate(loop, 120.0, output_step=0.1,
                 solver=SolverOptions(method="RK45", rtol=1e-9, atol=1e-11, backend="python"))
    assert r.ok, r.message
    sl = loop.state_slice("plant")
    k = m.n - 1
    pos = r.states[:, sl][:, k + 1:k + 3]
    z = r.states[:, loop.state_slice("observer")]
    est = z + k_o * pos
    true = field.at(pos[:, 0], pos[:, 1], r.t)
    err = np.linalg.norm(true - est, axis=1)
    bound = err[0] * np.exp(-k_o * r.t) + field.max_rate() / k_o
    assert np.all(err <= bound + 1e-7)
    w = field.omega
    lag = math.hypot(*field.amplitude) * w / math.hypot(k_o, w)
    late = r.t > 60.0
    assert err[late].max() == pytest.approx(lag, rel=0.02)


# --------------------------------------------------------------------------- scenario input
BASE = {"duration": 1.0, "model": "complex", "gait": {"max_link_angle_deg": 20.0}}


def test_current_table_kinds_and_warnings():
    """[current] kind chooses the field; `current = [V_x, V_y]` still means a constant current; a field
    that breaks Assumption 2 puts one warning naming the theorems into the run."""
    plain = RunScenario.from_dict({**BASE, "current": [0.02, -0.01]})
    assert plain.current == (0.02, -0.01) and plain.current_field is None
    assert not any("Assumption 2" in w for w in plain.warnings)
    tidal = RunScenario.from_dict({**BASE, "current": {"kind": "tidal", "velocity": [0.0, 0.01],
                                                        "amplitude": [0.02, 0.0], "period": 300.0}})
    assert isinstance(tidal.current_field, TidalCurrent)
    assert [w for w in tidal.warnings if "Assumption 2" in w and "Theorem 3.1" in w and "(4.10)-(4.11)" in w]
    am = RunScenario.from_dict({**BASE, "fluid": {"added_mass": True}, "robot": {"mu_n": 0.8}})
    assert am.fluid.added_mass and am.robot.mu_n == 0.8
    assert am.robot.mu_theta == pytest.approx(0.8 * 0.18 ** 2 / 12)


@pytest.mark.parametrize("current, match", [
    ({"kind": "whirlpool"}, r"current.kind = 'whirlpool': must be one of 'constant', 'tidal', 'shear', 'vortex'"),
    ({"kind": "tidal", "amplitude": [0.01, 0.0]}, r"current.period: missing"),
    ({"kind": "tidal", "amplitude": [0.01, 0.0], "period": -3}, r"current.period = -3: must be"),
    ({"kind": "shear", "gradient": [[0.1, 0.0], [0.0, 0.0]]}, r"current.gradient = .*trace .* must be 0"),
    ({"kind": "shear", "gradient": [0.1, 0.0]}, r"current.gradient = \[0.1, 0.0\]: must be a 2x2 list"),
    ({"kind": "vortex", "circulation": 0.1, "core_radius": 0}, r"current.core_radius = 0: must be"),
    ({"kind": "constant", "amplitude": [0.1, 0.0]}, r"current.amplitude: unknown key"),
])
def test_bad_current_tables_give_one_line_errors(current, match):
    with pytest.raises(ScenarioError, match=match):
        RunScenario.from_dict({**BASE, "current": current})


def test_added_mass_is_refused_on_the_control_oriented_model():
    with pytest.raises(ScenarioError, match="only the complex model"):
        RunScenario.from_dict({**BASE, "model": "control_oriented", "fluid": {"added_mass": True}})


def test_control_oriented_robot_drifting_with_a_tidal_current_is_carried(small_robot):
    """The same invariance for (2.33): straight (φ = 0), not turning, moving with the current at the CM
    → zero relative velocity, and (v̇_t, v̇_n) = R_θᵀ ∂v_c/∂t."""
    field = TidalCurrent((0.02, 0.01), amplitude=(0.03, -0.02), period=20.0, phase=0.4)
    m = ControlOrientedModel(small_robot, current=field)
    k, t, th = m.n - 1, 2.3, 0.7
    x = np.zeros(2 * m.n + 4)
    x[k], x[k + 1:k + 3] = th, (0.4, -0.2)
    u, v, ut, vt = current_at(field.packed(), 0, 0.4, -0.2, t)[:4]
    c, s = math.cos(th), math.sin(th)
    x[2 * k + 4], x[2 * k + 5] = c * u + s * v, -s * u + c * v
    dx = derivatives(m, x, t)
    np.testing.assert_allclose(dx[k + 1:k + 3], (u, v), atol=1e-15)
    np.testing.assert_allclose(dx[2 * k + 4:], (c * ut + s * vt, -s * ut + c * vt), atol=1e-15)
    np.testing.assert_allclose(dx[2 * k + 3], 0.0, atol=1e-15)
