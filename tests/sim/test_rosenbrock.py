"""The compiled Rosenbrock-W integrator ROS34PW2 (uwsnake.sim.rosenbrock).

Driven like the compiled BDF (tests/sim/test_stiff.py ``run_bdf``, with ``fn="integrate_ros"``):
closed forms of linear stiff systems (matrix exponential), the convergence order with the exact
and with a wrong Jacobian (the W-property), agreement with the compiled Dormand-Prince on a
sampled stiff loop and a short VHC loop, and the failure semantics of the other integrators.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("numba")

from scipy.linalg import expm  # noqa: E402

from uwsnake.sim import ClosedLoop, SolverOptions, simulate  # noqa: E402
from uwsnake.sim._testblocks import Blowup, DomainEdge, LinearSystem, SampledCommand, StiffLag  # noqa: E402
from uwsnake.sim.fuse import FusedLoop  # noqa: E402
from uwsnake.sim.kernel import compile_source  # noqa: E402
from uwsnake.sim.rosenbrock import (ROS_ALPHA, ROS_B, ROS_BHAT, ROS_GAMMA_MATRIX, ROS_INTEGRATOR,  # noqa: E402
                                    ros_source)

from test_stiff import run_bdf  # noqa: E402  (tests/sim is on sys.path: rootdir-relative import mode)

A_STIFF = np.array([[-1000.0, 1.0, 0.0], [0.0, -2.0, 5.0], [0.0, -5.0, -0.5]])
X0 = np.array([1.0, 1.0, 0.5])


def ros(loop, **const):
    fl = FusedLoop(loop)
    if not const:
        return fl, fl.module
    return fl, compile_source(fl.source.replace(ROS_INTEGRATOR, ros_source(**const)), prefix="loop")


def test_order_conditions():
    """Rosenbrock conditions up to order 3 (Hairer & Wanner IV.7, Table 7.1) for b, order 2 for b^."""
    beta = ROS_ALPHA + ROS_GAMMA_MATRIX - np.diag(np.diag(ROS_GAMMA_MATRIX))
    g = ROS_GAMMA_MATRIX[0, 0]
    a = ROS_ALPHA.sum(axis=1)
    bp = beta.sum(axis=1)
    for b, order in ((ROS_B, 3), (ROS_BHAT, 2)):
        assert b.sum() == pytest.approx(1.0, abs=1e-14)
        assert b @ bp == pytest.approx(0.5 - g, abs=1e-14)
        if order == 3:
            assert b @ a ** 2 == pytest.approx(1.0 / 3.0, abs=1e-14)
            assert b @ beta @ bp == pytest.approx(1.0 / 6.0 - g + g * g, abs=1e-14)


def test_linear_stiff_system_matches_matrix_exponential():
    """x' = A x with eigenvalues -1000 and -1.25 +- 4.98i: the error on the grid is of the tolerance."""
    fl, mod = ros(ClosedLoop([LinearSystem(A_STIFF, X0)]))
    T = 2.0
    r5 = run_bdf(fl, mod, T, output_step=0.1, rtol=1e-5, atol=1e-5, fn="integrate_ros")
    r7 = run_bdf(fl, mod, T, output_step=0.1, rtol=1e-7, atol=1e-7, fn="integrate_ros")
    exact = np.array([expm(A_STIFF * t) @ X0 for t in r5["t"]])
    e5, e7 = np.abs(r5["X"] - exact).max(), np.abs(r7["X"] - exact).max()
    assert r5["code"] == 0 and r7["code"] == 0
    assert e5 < 2e-4 and e7 < 2e-6                     # global error within ~20 x the tolerance
    assert e7 < e5 / 20                                # and it falls with the tolerance
    # L-stability: a step 100 x beyond Dormand-Prince's stability limit (|h lambda| = 3.3) is fine
    big = run_bdf(fl, mod, T, output_step=0.1, rtol=0.5, atol=0.5, max_step=0.1, fn="integrate_ros")
    assert big["code"] == 0 and np.abs(big["X"][-1] - exact[-1]).max() < 0.05


@pytest.mark.parametrize("jac_age", [0.0, 1e9])
def test_convergence_order_three(jac_age):
    """x' = x^2, x(0) = 1 (x = 1 / (1 - t)) with fixed steps (max_step, loose tolerance): the
    error at t = 0.5 falls as h^3 with a Jacobian rebuilt at every step (jac_age = 0) and with the
    one of t = 0 kept throughout (jac_age = inf: df/dx = 2 there, 4 at the end). A W-method keeps
    its order with any matrix; a classical Rosenbrock method would drop to order 2."""
    fl, mod = ros(ClosedLoop([Blowup(1.0, 1.0)]), jac_rule=0, jac_age=jac_age)
    errs = []
    for h in (0.05, 0.025, 0.0125):
        r = run_bdf(fl, mod, 0.5, output_step=0.05, rtol=0.5, atol=0.5, max_step=h, fn="integrate_ros")
        assert r["code"] == 0
        errs.append(abs(r["X"][-1, 0] - 2.0))
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(orders > 2.7) and np.all(orders < 3.6), orders


def test_sampled_stiff_loop_matches_dormand_prince():
    """Zero-order hold at 10 Hz on a lag with eigenvalue -4500: the Jacobian is kept across the
    sample instants (the jumps change f, not df/dx) and the grid agrees with a tight RK45 run."""
    loop = ClosedLoop([SampledCommand(0.1, amplitude=1.0, omega=3.0, gain=0.5), StiffLag(4500.0)])
    fl = FusedLoop(loop)
    ref = simulate(loop, 2.0, output_step=0.01, solver=SolverOptions(method="RK45", rtol=1e-9, atol=1e-9))
    res = simulate(loop, 2.0, output_step=0.01, solver=SolverOptions(method="ROS34PW2"))
    assert ref.ok and res.ok, res.message
    assert np.abs(res.states - ref.states).max() < 2e-4
    np.testing.assert_allclose(res.discrete, ref.discrete, atol=1e-5)      # the held samples of the state
    rk = simulate(loop, 2.0, output_step=0.01, solver=SolverOptions(method="RK45"))
    assert res.n_rhs < rk.n_rhs / 5                    # stiff: Dormand-Prince is held at h |lambda| < 3.3
    assert "ROS34PW2" in fl.COMPILED_METHODS


@pytest.mark.parametrize("name", ["heading-experiment", "vhc-straight-line"])
def test_real_loop_agrees_with_tight_dormand_prince(name):
    """A hardware-like loop (servos, sampled sensors and controller) and a VHC loop (PD
    body-shape law, eigenvalues near -4500 1/s), 2 s: the grid agrees with RK45 at 1e-9 within
    the global error of rtol = atol = 1e-5."""
    from uwsnake.scenarios import RunScenario, build_loop, load_scenario_data
    n, d = load_scenario_data(name, ["duration=2.0"])
    loop = build_loop(RunScenario.from_dict(d, name=n))
    ref = simulate(loop, 2.0, output_step=0.01, solver=SolverOptions(method="RK45", rtol=1e-9, atol=1e-9))
    res = simulate(loop, 2.0, output_step=0.01, solver=SolverOptions(method="ROS34PW2"))
    assert ref.ok and res.ok, res.message
    err = np.abs(res.states - ref.states) / (1e-5 + 1e-5 * np.abs(ref.states))
    assert err.max() < 100.0, err.max()
    np.testing.assert_allclose(res.discrete, ref.discrete, rtol=1e-3, atol=1e-4)


# ----------------------------------------------------------------------------- failure semantics
def test_non_finite_derivative_is_status_3():
    """x' = -1 while x > 0, NaN beyond: stages past t = 1 are rejected (smaller steps) until the
    retries run out; the run says so and keeps the grid it computed."""
    fl, mod = ros(ClosedLoop([DomainEdge(rate=1.0, k=4500.0, x0=(1.0, 1.0))]))
    r = run_bdf(fl, mod, 2.0, output_step=0.1, fn="integrate_ros")
    info = r["info"]
    assert r["code"] == 3 and info[3] == 3
    assert 0.5 < info[1] <= 1.0
    filled = int(info[0])
    assert filled == int(np.sum(r["t"] <= info[1] + 1e-12))
    np.testing.assert_allclose(r["X"][:filled, 0], 1.0 - r["t"][:filled], atol=1e-6)
    assert np.all(np.isnan(r["X"][filled:]))
    res = simulate(fl.loop, 2.0, output_step=0.1, solver=SolverOptions(method="ROS34PW2"))
    assert res.status == "failed" and "ROS34PW2" in res.message and "non-finite" in res.message
    assert len(res.t) == filled


def test_budget_and_step_collapse():
    fl, mod = ros(ClosedLoop([DomainEdge(rate=1.0, k=4500.0, x0=(1.0, 1.0))]))
    r = run_bdf(fl, mod, 2.0, output_step=0.1, max_rhs=30, fn="integrate_ros")
    assert r["code"] == 4 and 30 < r["info"][2] < 80 and r["info"][1] < 1.0
    fb, mb = ros(ClosedLoop([Blowup(1.0, 1.0)]))
    rb = run_bdf(fb, mb, 2.0, output_step=0.1, fn="integrate_ros")
    assert rb["code"] == 1 and 0.999 < rb["info"][1] < 1.001          # at the pole t = 1
    np.testing.assert_allclose(rb["X"][:10, 0], 1.0 / (1.0 - rb["t"][:10]), rtol=1e-3)


def test_stop_flag_and_method_validation():
    """A stop requested through ctl ends the run at its next accepted step (status 5); the
    method is listed in SolverOptions' one-line error and needs the fused loop."""
    fl, mod = ros(ClosedLoop([LinearSystem(A_STIFF, X0)]))
    loop = fl.loop
    from uwsnake.sim.simulate import output_grid
    t_grid = output_grid(0.0, 1.0, 0.1)
    X = np.full((len(t_grid), 3), np.nan)
    X[0] = X0
    Z = np.zeros((len(t_grid), 0))
    info, ctl = np.zeros(4), np.array([1.0, 0.0])
    code = mod.integrate_ros(X0.copy(), np.zeros(0), fl.params, fl._ext, np.array([0.0, 1.0]),
                             np.array([-1]), np.zeros((1, 1), dtype=np.bool_), t_grid, X, Z, 1e-5, 1e-5,
                             math.inf, 10**6, info, np.zeros(3), ctl, np.zeros((0, 4)))
    assert code == 5 and info[1] == 0.0 and ctl[1] == 1.0
    with pytest.raises(ValueError, match="ROS34PW2"):
        SolverOptions(method="ROS3")
    with pytest.raises(ValueError, match="solver.method = 'ROS34PW2': needs the fused compiled loop"):
        simulate(loop, 1.0, solver=SolverOptions(method="ROS34PW2", backend="python"))
