"""The compiled BDF integrator (uwsnake.sim.stiff) against SciPy's BDF / LSODA on the same fused rhs.

The template is appended to a fused module the way fuse.py appends its Dormand-Prince integrator
(``FusedLoop(loop).source + bdf_source()``, loaded with ``compile_source``), and driven with the
segments, sample table and output grid that ``FusedLoop.simulate`` builds for ``integrate``.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

pytest.importorskip("numba")

from scipy.integrate import solve_ivp  # noqa: E402
from scipy.linalg import expm  # noqa: E402

from uwsnake.sim import ClosedLoop, SolverOptions, simulate  # noqa: E402
from uwsnake.sim._testblocks import (Blowup, Constant, DomainEdge, LinearSystem, PositiveDecay,  # noqa: E402
                                     SampledCommand, StiffLag, VanDerPol)
from uwsnake.sim.fuse import FusedLoop, unfusable_reason  # noqa: E402
from uwsnake.sim.kernel import compile_source  # noqa: E402
from uwsnake.sim.simulate import output_grid  # noqa: E402
from uwsnake.sim.stiff import BDF_INTEGRATOR, bdf_source  # noqa: E402

TOL = 1e-5


def bdf_module(loop, *, keep_jacobian: bool = True):
    """The fused module of ``loop`` (fuse.py appends the BDF template), or a variant of it with
    the Jacobian rebuilt at every segment start."""
    fl = FusedLoop(loop)
    if keep_jacobian:
        return fl, fl.module
    return fl, compile_source(fl.source.replace(bdf_source(), bdf_source(keep_jacobian=False)), prefix="loop")


def run_bdf(fl, mod, t_final, *, output_step, t_start=0.0, rtol=TOL, atol=TOL, max_step=math.inf,
            max_rhs=10_000_000, fn="integrate_bdf"):
    """Call ``mod.<fn>`` with the arguments FusedLoop.simulate passes to ``integrate``."""
    loop = fl.loop
    x = np.array(loop.initial_state(), dtype=np.float64)
    z = np.array(loop.initial_discrete_state(), dtype=np.float64)
    t_grid = output_grid(t_start, t_final, output_step)
    X = np.full((len(t_grid), x.size), np.nan)
    Z = np.full((len(t_grid), z.size), np.nan)
    X[0] = x
    Z[0] = z
    samples = loop.sample_times(t_start, t_final) if loop.sampled else []
    bps = sorted({float(t_start), float(t_final), *map(float, loop.breakpoints(t_start, t_final)), *samples})
    seg_t = np.asarray(bps, dtype=np.float64)
    sample_set = {s: i for i, s in enumerate(samples)}
    due_table = np.zeros((max(len(samples), 1), max(len(loop.sampled_blocks), 1)), dtype=np.bool_)
    for s, i in sample_set.items():
        due_table[i, :len(loop.sampled_blocks)] = loop.due(s, t_start)
    seg_due = np.array([sample_set.get(a, -1) for a in bps[:-1]], dtype=np.int64)
    info = np.zeros(4)
    y_last = np.zeros(x.size)
    t0 = time.perf_counter()
    code = getattr(mod, fn)(x, z, fl.params, fl._ext, seg_t, seg_due, due_table, t_grid, X, Z, rtol, atol,
                            max_step, max_rhs, info, y_last, np.zeros(2), np.zeros((0, 4)))
    wall = time.perf_counter() - t0
    return {"code": int(code), "info": info, "t": t_grid, "X": X, "Z": Z, "y_last": y_last, "wall": wall,
            "x0": x}


def scipy_rhs(fl):
    f, z = fl.rhs_function(), np.zeros(len(fl.loop.discrete_state_names))
    count = [0]

    def fun(t, y):
        count[0] += 1
        return f(t, y, z)
    return fun, count


def test_bdf_source_is_the_template():
    assert bdf_source() is BDF_INTEGRATOR
    assert "\nKEEP_JACOBIAN = True\n" in BDF_INTEGRATOR
    fresh = bdf_source(keep_jacobian=False)
    assert "\nKEEP_JACOBIAN = False\n" in fresh and fresh.replace("False", "True", 1) == BDF_INTEGRATOR
    assert "def integrate_bdf(x0, z, p, ext, seg_t, seg_due, due_table, t_grid, X, Z, rtol, atol, max_step, " \
           "max_rhs, info, y_last, ctl, guard)" in " ".join(BDF_INTEGRATOR.split())


# ----------------------------------------------------------------------------- accuracy
def test_linear_stiff_system_matches_exact_solution():
    """x' = A x with eigenvalues -1 and -4500 (non-normal A): exact solution by expm."""
    V = np.array([[1.0, 1.0], [1.0, -0.5]])
    A = V @ np.diag([-1.0, -4500.0]) @ np.linalg.inv(V)
    x0 = np.array([1.0, 2.0])
    fl, mod = bdf_module(ClosedLoop([LinearSystem(A, x0)]))
    r = run_bdf(fl, mod, 5.0, output_step=0.05)
    assert r["code"] == 0
    n_out = len(r["t"])
    assert r["info"][0] == n_out and r["info"][1] == 5.0 and r["info"][3] == 0 and r["info"][2] > 0
    exact = np.array([expm(A * t) @ x0 for t in r["t"]])
    fun, count = scipy_rhs(fl)
    ref = solve_ivp(fun, (0.0, 5.0), x0, method="BDF", rtol=1e-9, atol=1e-12, t_eval=r["t"])
    same_tol = solve_ivp(fun, (0.0, 5.0), x0, method="BDF", rtol=TOL, atol=TOL, t_eval=r["t"])
    np.testing.assert_allclose(ref.y.T, exact, rtol=1e-6, atol=1e-9)
    err = np.abs(r["X"] - exact).max()
    err_scipy = np.abs(same_tol.y.T - exact).max()
    print(f"\nlinear: n_rhs {int(r['info'][2])} (SciPy BDF {same_tol.nfev}), max error {err:.3g} "
          f"(SciPy BDF at the same tolerance {err_scipy:.3g})")
    np.testing.assert_allclose(r["X"], ref.y.T, rtol=1e-3, atol=1e-4)
    assert err <= 1.5 * err_scipy + 1e-7
    assert r["info"][2] <= 1.3 * same_tol.nfev


def test_van_der_pol_mu_1000():
    """Van der Pol, mu = 1000: the slow phase against a tight SciPy reference; a whole
    relaxation cycle (with its jumps) of the keep_jacobian=False variant against SciPy's BDF at
    the same tolerance (same algorithm), and the jumps of the default integrator (8 Newton
    iterations with a kept Jacobian: another step sequence) at SciPy's times within the grid."""
    fl, mod = bdf_module(ClosedLoop([VanDerPol(1000.0, (2.0, 0.0))]))
    fun, count = scipy_rhs(fl)
    r = run_bdf(fl, mod, 700.0, output_step=10.0)
    assert r["code"] == 0
    ref = solve_ivp(fun, (0.0, 700.0), [2.0, 0.0], method="BDF", rtol=1e-9, atol=1e-12, t_eval=r["t"])
    np.testing.assert_allclose(r["X"][:, 0], ref.y[0], rtol=2e-3, atol=1e-5)
    np.testing.assert_allclose(r["X"][:, 1], ref.y[1], rtol=5e-3, atol=1e-6)   # v ~ 1e-3 in the slow phase

    fl2, mod2 = bdf_module(fl.loop, keep_jacobian=False)
    r2 = run_bdf(fl2, mod2, 3000.0, output_step=10.0)
    assert r2["code"] == 0
    count[0] = 0
    sp = solve_ivp(fun, (0.0, 3000.0), [2.0, 0.0], method="BDF", rtol=TOL, atol=TOL, t_eval=r2["t"])
    print(f"\nVan der Pol on [0, 3000]: n_rhs {int(r2['info'][2])} (SciPy BDF {count[0]}), "
          f"wall {r2['wall'] * 1e3:.2f} ms, max |x - x_scipy| {np.abs(r2['X'] - sp.y.T).max():.3g}")
    np.testing.assert_allclose(r2["X"], sp.y.T, rtol=1e-5, atol=1e-6)
    assert abs(r2["info"][2] - count[0]) <= 0.02 * count[0]

    r = run_bdf(fl, mod, 3000.0, output_step=0.5)
    sp = solve_ivp(fun, (0.0, 3000.0), [2.0, 0.0], method="BDF", rtol=TOL, atol=TOL, t_eval=r["t"])
    assert r["code"] == 0

    def jumps(t, x):
        return t[np.flatnonzero(np.sign(x[1:]) != np.sign(x[:-1]))]
    mine, scipys = jumps(r["t"], r["X"][:, 0]), jumps(sp.t, sp.y[0])
    assert len(mine) == len(scipys) == 3                   # a period of (3 - 2 ln 2) mu = 1614 s
    np.testing.assert_allclose(mine, scipys, atol=1.0)     # two grid steps of 1614 s


def sampled_lag_loop():
    return ClosedLoop([SampledCommand(0.1, amplitude=1.0, omega=3.0, gain=0.5), StiffLag(4500.0, (0.5, 0.2))])


def test_sampled_stiff_loop_matches_scipy_path():
    """Restarts and discrete updates every 0.1 s (the update reads the state): X and Z against
    SciPy's BDF on the block-by-block path (``backend = "python"``) at tight and at the same
    tolerance; the compiled BDF keeps its Jacobian across the restarts, so it needs fewer
    evaluations."""
    loop = sampled_lag_loop()
    fl, mod = bdf_module(loop)
    r = run_bdf(fl, mod, 3.0, output_step=0.01)
    assert r["code"] == 0 and r["info"][0] == len(r["t"]) and r["info"][1] == 3.0
    ref = simulate(loop, 3.0, output_step=0.01, solver=SolverOptions(method="BDF", rtol=1e-10, atol=1e-10,
                                                                      backend="python"))
    same = simulate(loop, 3.0, output_step=0.01, solver=SolverOptions(method="BDF", rtol=TOL, atol=TOL,
                                                                       backend="python"))
    assert ref.ok and same.ok
    # Z[0] is the value after the first update: a sin(0) - c y(0) = -0.1
    assert r["Z"][0, 0] == pytest.approx(-0.1) and ref.discrete[0, 0] == pytest.approx(-0.1)
    np.testing.assert_allclose(r["X"], ref.states, rtol=1e-3, atol=3e-4)
    np.testing.assert_allclose(r["Z"], ref.discrete, rtol=1e-3, atol=3e-4)
    err, err_scipy = np.abs(r["X"] - ref.states).max(), np.abs(same.states - ref.states).max()
    print(f"\nsampled lag: n_rhs {int(r['info'][2])} (SciPy-path BDF {same.n_rhs}), error {err:.3g} "
          f"(SciPy BDF {err_scipy:.3g})")
    assert err <= 1.5 * err_scipy + 1e-7
    assert r["info"][2] < same.n_rhs

    # without carrying the Jacobian over restarts the step sequence is SciPy's
    fl2, mod2 = bdf_module(loop, keep_jacobian=False)
    r2 = run_bdf(fl2, mod2, 3.0, output_step=0.01)
    assert r2["code"] == 0
    np.testing.assert_allclose(r2["X"], same.states, rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(r2["Z"], same.discrete, rtol=1e-7, atol=1e-9)


# ----------------------------------------------------------------------------- real stiff loops
def _real_loop(name: str, duration: float):
    from uwsnake.scenarios import RunScenario, build_loop, load_scenario_data
    n, d = load_scenario_data(name, [f"duration={duration}"])
    return build_loop(RunScenario.from_dict(d, name=n))


@pytest.mark.parametrize("name, duration", [("vhc-straight-line", 20.0), ("heading-experiment", 10.0)])
def test_real_stiff_loop_matches_lsoda(name, duration):
    """A stiff closed loop of the package (PD body-shape law / position servos) against SciPy's
    LSODA fed by the same fused rhs: the final states agree within the global error of 1e-5."""
    loop = _real_loop(name, duration)
    reason = unfusable_reason(loop)
    if reason is not None:
        pytest.skip(f"{name} does not fuse yet: {reason}")
    fl, mod = bdf_module(loop)
    run_bdf(fl, mod, min(duration, 0.2), output_step=0.01)          # compile (or load the cache)
    r = run_bdf(fl, mod, duration, output_step=0.01)
    assert r["code"] == 0, r["info"]
    simulate(loop, min(duration, 0.2), output_step=0.01, solver=SolverOptions(method="LSODA"))   # compile
    t0 = time.perf_counter()
    ls = simulate(loop, duration, output_step=0.01, solver=SolverOptions(method="LSODA"))
    wall_lsoda = time.perf_counter() - t0
    t0 = time.perf_counter()
    bd = simulate(loop, duration, output_step=0.01, solver=SolverOptions(method="BDF"))
    wall_bdf = time.perf_counter() - t0
    assert ls.ok and bd.ok
    x_b, x_l = r["X"][-1], ls.states[-1]
    ratio = np.max(np.abs(x_b - x_l) / (TOL + TOL * np.abs(x_l)))
    print(f"\n{name} ({duration:g} s, {x_b.size} states): compiled BDF n_rhs {int(r['info'][2])}, "
          f"wall {r['wall']:.3f} s | SciPy LSODA n_rhs {ls.n_rhs}, wall {wall_lsoda:.3f} s | "
          f"SciPy BDF n_rhs {bd.n_rhs}, wall {wall_bdf:.3f} s | final |x_bdf - x_lsoda| max "
          f"{np.abs(x_b - x_l).max():.3g} = {ratio:.3g} x (atol + rtol |x|)")
    np.testing.assert_allclose(x_b, x_l, rtol=1e-3, atol=1e-3)
    assert ratio < 100.0
    if r["Z"].size:
        np.testing.assert_allclose(r["Z"][-1], ls.discrete[-1], rtol=1e-3, atol=1e-3)


# ----------------------------------------------------------------------------- status codes
def test_non_finite_derivative_is_status_3():
    """x' = -1 while x > 0, NaN beyond: the first step across t = 1 evaluates a NaN derivative."""
    fl, mod = bdf_module(ClosedLoop([DomainEdge(rate=1.0, k=4500.0, x0=(1.0, 1.0))]))
    r = run_bdf(fl, mod, 2.0, output_step=0.1)
    info = r["info"]
    assert r["code"] == 3 and info[3] == 3
    t_reached, filled = info[1], int(info[0])
    assert 0.5 < t_reached <= 1.0
    assert filled == int(np.sum(r["t"] <= t_reached + 1e-12))
    assert 0 < info[2] < 1000
    X = r["X"]
    np.testing.assert_allclose(X[:filled, 0], 1.0 - r["t"][:filled], atol=1e-6)
    assert np.all(np.isnan(X[filled:]))                 # rows after the failure are left alone
    assert np.all(r["y_last"] == 0.0)                    # y_last is for status 2 only
    # the RK45 integrate of the same module fails the same way
    rk = run_bdf(fl, mod, 2.0, output_step=0.1, fn="integrate")
    assert rk["code"] == 3 and 0.5 < rk["info"][1] <= 1.0


def _stopping_at_non_finite_iterates(source: str) -> str:
    """The compiled BDF as it was before issue 15: a non-finite derivative at a Newton iterate or
    at the predictor (where the Jacobian is refreshed) ends the run with status 3."""
    stop = "return _stop(info, filled, t, n_rhs, 3)"
    a = "if code == -1:\n                        nonfinite = True"
    b = "if not _finite(fk):\n                            nonfinite = True\n                            break"
    i = source.index("\ndef integrate_bdf(")            # only the BDF (the Radau source has the same lines)
    j = source.find("\ndef ", i + 1)
    j = len(source) if j < 0 else j
    bdf = source[i:j]
    assert bdf.count(a) == 1 and bdf.count(b) == 1
    bdf = (bdf.replace(a, "if code == -1:\n                        " + stop)
           .replace(b, "if not _finite(fk):\n                            " + stop))
    return source[:i] + bdf + source[j:]


def test_non_finite_newton_iterate_reduces_the_step_instead_of_ending_the_run():
    """x' = -50 x, NaN for x <= 0: the solution e^{-50 t} never leaves the domain, but once x is
    below atol the steps grow and the extrapolated predictor (the first Newton iterate) lands
    below 0. As in SciPy, such an iterate is a failed iteration and the step is reduced: the run
    completes, within the tolerances of the exact solution. The integrator of before, which
    stopped at the first non-finite iterate, ends there with status 3."""
    loop = ClosedLoop([PositiveDecay(k=50.0, x0=1.0)])
    fl, mod = bdf_module(loop)
    r = run_bdf(fl, mod, 4.0, output_step=0.05)
    assert r["code"] == 0 and r["info"][0] == len(r["t"])
    x = r["X"][:, 0]
    np.testing.assert_allclose(x, np.exp(-50.0 * r["t"]), rtol=0, atol=10 * TOL)
    old = compile_source(_stopping_at_non_finite_iterates(fl.source), prefix="loop")
    o = run_bdf(fl, old, 4.0, output_step=0.05)
    assert o["code"] == 3 and o["info"][1] < 4.0
    # through the public API: a finished run
    res = simulate(loop, 4.0, output_step=0.05, solver=SolverOptions(method="BDF"))
    assert res.ok, res.message


def test_budget_is_status_4():
    fl, mod = bdf_module(ClosedLoop([DomainEdge(rate=1.0, k=4500.0, x0=(1.0, 1.0))]))
    r = run_bdf(fl, mod, 2.0, output_step=0.1, max_rhs=20)
    assert r["code"] == 4 and r["info"][3] == 4
    assert 20 < r["info"][2] < 60 and r["info"][1] < 1.0


def test_collapsing_step_is_status_1():
    """x' = x² from x = 1 blows up at t = 1: the step falls below the spacing of the numbers
    (where SciPy's BDF gives up too)."""
    fl, mod = bdf_module(ClosedLoop([Blowup(1.0, 1.0)]))
    r = run_bdf(fl, mod, 2.0, output_step=0.1)
    assert r["code"] == 1 and r["info"][3] == 1
    t_reached = r["info"][1]
    sp = simulate(fl.loop, 2.0, output_step=0.1, solver=SolverOptions(method="BDF"))
    assert not sp.ok and "Required step size" in sp.message
    assert 0.999 < t_reached < 1.0
    filled = int(r["info"][0])
    assert filled == 10                                  # t = 0, ..., 0.9
    np.testing.assert_allclose(r["X"][:filled, 0], 1.0 / (1.0 - r["t"][:filled]), rtol=5e-3)


def test_loop_without_continuous_states():
    """Only discrete updates: Z filled as integrate fills it."""
    loop = ClosedLoop([SampledCommand(0.25, amplitude=1.0, omega=2.0, gain=0.5), Constant("lag_y", 0.4)])
    fl, mod = bdf_module(loop)
    r = run_bdf(fl, mod, 2.0, output_step=0.1)
    rk = run_bdf(fl, mod, 2.0, output_step=0.1, fn="integrate")
    assert r["code"] == 0 and r["info"][0] == len(r["t"]) and r["info"][2] == 0
    np.testing.assert_array_equal(r["Z"], rk["Z"])
    np.testing.assert_array_equal(r["info"], rk["info"])
    assert r["Z"][0, 0] == pytest.approx(-0.2)
