"""The compiled Radau IIA integrator RADAU5 (uwsnake.sim.radau).

Driven like the compiled BDF (tests/sim/test_stiff.py ``run_bdf``, with ``fn="integrate_radau"``):
the collocation coefficients against their defining conditions and Hairer's closed forms, the
convergence order 5 on a linear stiff system against the matrix exponential, agreement with a
tight Dormand-Prince on a sampled stiff loop (discrete updates mid-run) and a hardware-like
loop, and the failure semantics of the other compiled integrators.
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
from uwsnake.sim.radau import RAD_A, RAD_C, RAD_E, RAD_MU_COMPLEX, RAD_MU_REAL, RAD_P, RAD_T, RAD_TI  # noqa: E402
from uwsnake.sim.simulate import COMPILED_METHODS, METHODS, output_grid  # noqa: E402

from test_stiff import run_bdf  # noqa: E402  (tests/sim is on sys.path: rootdir-relative import mode)

A_STIFF = np.array([[-1000.0, 1.0, 0.0], [0.0, -2.0, 5.0], [0.0, -5.0, -0.5]])
X0 = np.array([1.0, 1.0, 0.5])


def test_coefficients():
    """Radau IIA: B(5) for b = last row of A, C(3) for A (Hairer & Wanner IV.5); the transformation
    to one real and one complex system (IV.8 (8.16)); the error weights of (8.20) in closed form;
    the dense output passes through the stages."""
    c, b = RAD_C, RAD_A[2]
    for k in range(1, 6):
        assert b @ c ** (k - 1) == pytest.approx(1.0 / k, abs=1e-14)
    for k in range(1, 4):
        np.testing.assert_allclose(RAD_A @ c ** (k - 1), c ** k / k, atol=1e-14)
    lam = RAD_TI @ np.linalg.inv(RAD_A) @ RAD_T
    al, be = RAD_MU_COMPLEX.real, -RAD_MU_COMPLEX.imag
    np.testing.assert_allclose(lam, [[RAD_MU_REAL, 0, 0], [0, al, be], [0, -be, al]], atol=1e-12)
    s6 = math.sqrt(6.0)
    np.testing.assert_allclose(RAD_E, np.array([-13 - 7 * s6, -13 + 7 * s6, -1]) / 3, rtol=1e-12)
    powers = np.array([[ck ** (j + 1) for j in range(3)] for ck in c])       # x^1..x^3 at the nodes
    np.testing.assert_allclose(RAD_P @ powers.T, np.eye(3), atol=1e-12)


def test_linear_stiff_system_order_five():
    """x' = A x (eigenvalues -1000 and -1.25 +- 4.98i) with fixed steps (max_step, loose
    tolerance): the error at t = 2 against the matrix exponential falls as h^5; a step 300 x
    beyond Dormand-Prince's stability limit is stable (L-stability). At rtol = 1e-5 and 1e-7 the
    error on the whole grid (dense output included) is of the tolerance and falls with it."""
    fl = FusedLoop(ClosedLoop([LinearSystem(A_STIFF, X0)]))
    T = 2.0
    exact_T = expm(A_STIFF * T) @ X0
    errs = []
    for h in (0.1, 0.05, 0.025):
        r = run_bdf(fl, fl.module, T, output_step=0.1, rtol=0.5, atol=0.5, max_step=h, fn="integrate_radau")
        assert r["code"] == 0
        errs.append(np.abs(r["X"][-1] - exact_T).max())
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(orders > 4.5) and np.all(orders < 5.8), (errs, orders)
    r5 = run_bdf(fl, fl.module, T, output_step=0.05, rtol=1e-5, atol=1e-5, fn="integrate_radau")
    r7 = run_bdf(fl, fl.module, T, output_step=0.05, rtol=1e-7, atol=1e-7, fn="integrate_radau")
    exact = np.array([expm(A_STIFF * t) @ X0 for t in r5["t"]])
    e5, e7 = np.abs(r5["X"] - exact).max(), np.abs(r7["X"] - exact).max()
    assert r5["code"] == 0 and r7["code"] == 0
    assert e5 < 2e-4 and e7 < 2e-6 and e7 < e5 / 20, (e5, e7)


def test_sampled_stiff_loop_matches_dormand_prince():
    """Zero-order hold at 10 Hz on a lag with eigenvalue -4500 (a discrete update at every 0.1 s,
    mid-run): the Jacobian and the step are kept across the sample instants and the grid agrees
    with a tight RK45 run, the held samples too."""
    loop = ClosedLoop([SampledCommand(0.1, amplitude=1.0, omega=3.0, gain=0.5), StiffLag(4500.0)])
    ref = simulate(loop, 2.0, output_step=0.01, solver=SolverOptions(method="RK45", rtol=1e-9, atol=1e-9))
    res = simulate(loop, 2.0, output_step=0.01, solver=SolverOptions(method="RADAU5"))
    assert ref.ok and res.ok, res.message
    assert np.abs(res.states - ref.states).max() < 1e-4
    np.testing.assert_allclose(res.discrete, ref.discrete, atol=1e-5)
    assert len(np.unique(res.discrete[:, 0])) > 10                       # the held command did jump
    rk = simulate(loop, 2.0, output_step=0.01, solver=SolverOptions(method="RK45"))
    assert res.n_rhs < rk.n_rhs / 5                    # stiff: Dormand-Prince is held at h |lambda| < 3.3


def test_hardware_like_loop_agrees_with_tight_dormand_prince():
    """A hardware-like loop (position servos, sampled sensors and controller at 10 Hz), 2 s: the
    grid agrees with RK45 at 1e-9 within the global error of rtol = atol = 1e-5."""
    from uwsnake.scenarios import RunScenario, build_loop, load_scenario_data
    n, d = load_scenario_data("heading-experiment", ["duration=2.0"])
    loop = build_loop(RunScenario.from_dict(d, name=n))
    ref = simulate(loop, 2.0, output_step=0.01, solver=SolverOptions(method="RK45", rtol=1e-9, atol=1e-9))
    res = simulate(loop, 2.0, output_step=0.01, solver=SolverOptions(method="RADAU5"))
    assert ref.ok and res.ok, res.message
    err = np.abs(res.states - ref.states) / (1e-5 + 1e-5 * np.abs(ref.states))
    assert err.max() < 100.0, err.max()
    np.testing.assert_allclose(res.discrete, ref.discrete, rtol=1e-3, atol=1e-4)


# ----------------------------------------------------------------------------- failure semantics
def test_non_finite_derivative_budget_and_step_collapse():
    """x' = -1 while x > 0, NaN beyond: stages past t = 1 fail, the step halves down to nothing and
    the run ends with status 3, keeping the grid it computed; a budget of 30 evaluations ends it
    with status 4; x' = x^2 (pole at t = 1) ends with status 1 at the pole."""
    fl = FusedLoop(ClosedLoop([DomainEdge(rate=1.0, k=4500.0, x0=(1.0, 1.0))]))
    r = run_bdf(fl, fl.module, 2.0, output_step=0.1, fn="integrate_radau")
    info = r["info"]
    assert r["code"] == 3 and info[3] == 3
    assert 0.5 < info[1] <= 1.0
    filled = int(info[0])
    assert filled == int(np.sum(r["t"] <= info[1] + 1e-12))
    np.testing.assert_allclose(r["X"][:filled, 0], 1.0 - r["t"][:filled], atol=1e-6)
    assert np.all(np.isnan(r["X"][filled:]))
    res = simulate(fl.loop, 2.0, output_step=0.1, solver=SolverOptions(method="RADAU5"))
    assert res.status == "failed" and "RADAU5" in res.message and "non-finite" in res.message
    assert len(res.t) == filled
    rb = run_bdf(fl, fl.module, 2.0, output_step=0.1, max_rhs=30, fn="integrate_radau")
    assert rb["code"] == 4 and 30 < rb["info"][2] < 80 and rb["info"][1] < 1.0
    fp = FusedLoop(ClosedLoop([Blowup(1.0, 1.0)]))
    rp = run_bdf(fp, fp.module, 2.0, output_step=0.1, fn="integrate_radau")
    assert rp["code"] == 1 and 0.999 < rp["info"][1] < 1.001
    np.testing.assert_allclose(rp["X"][:10, 0], 1.0 / (1.0 - rp["t"][:10]), rtol=1e-4)


def test_stop_flag_and_method_names():
    """A stop requested through ctl ends the run at once (status 5); RADAU5 is compiled only, and
    SciPy's Radau stays selectable (fed by the fused right-hand side) under its own name."""
    fl = FusedLoop(ClosedLoop([LinearSystem(A_STIFF, X0)]))
    t_grid = output_grid(0.0, 1.0, 0.1)
    X = np.full((len(t_grid), 3), np.nan)
    X[0] = X0
    info, ctl = np.zeros(4), np.array([1.0, 0.0])
    code = fl.module.integrate_radau(X0.copy(), np.zeros(0), fl.params, fl._ext, np.array([0.0, 1.0]),
                                     np.array([-1]), np.zeros((1, 1), dtype=np.bool_), t_grid, X,
                                     np.zeros((len(t_grid), 0)), 1e-5, 1e-5, math.inf, 10**6, info, np.zeros(3),
                                     ctl, np.zeros((0, 4)))
    assert code == 5 and info[1] == 0.0 and ctl[1] == 1.0
    assert "RADAU5" in COMPILED_METHODS and "RADAU5" in fl.COMPILED_METHODS
    assert "Radau" in METHODS and "Radau" not in COMPILED_METHODS
    ours = simulate(fl.loop, 1.0, output_step=0.1, solver=SolverOptions(method="RADAU5", rtol=1e-8, atol=1e-8))
    scipy = simulate(fl.loop, 1.0, output_step=0.1, solver=SolverOptions(method="Radau", rtol=1e-8, atol=1e-8))
    assert ours.ok and scipy.ok
    np.testing.assert_allclose(ours.states, scipy.states, atol=1e-6)
    with pytest.raises(ValueError, match="solver.method = 'RADAU5': needs the fused compiled loop"):
        simulate(fl.loop, 1.0, solver=SolverOptions(method="RADAU5", backend="python"))
