"""FusedLoop.simulate_batch on several threads, and the one packing of the integrators' arguments."""

from __future__ import annotations

import numpy as np
import pytest

from uwsnake.scenarios import RunScenario, build_loop, load_scenario_data
from uwsnake.sim import simulate
from uwsnake.sim.fuse import INTEGRATOR_ARGS, fuse, integrator_args, integrator_call_source

NAME = "case2-control-oriented-lateral-undulation"


def _cells(deltas):
    out = []
    for d in deltas:
        _, data = load_scenario_data(NAME, ["duration=2.0", "output_step=0.05", f"gait.phase_shift_deg={d}"])
        sc = RunScenario.from_dict(data, name=NAME)
        out.append((sc, build_loop(sc)))
    return out


def test_threaded_batch_equals_one_by_one_and_a_failing_robot_stays_alone():
    cells = _cells([30.0, 45.0, 60.0, 50.0])
    sc0, l0 = cells[0]
    P = np.stack([fuse(l).params for _, l in cells])
    X0 = np.stack([l.initial_state() for _, l in cells])
    Z0 = np.zeros((len(cells), 0))
    X0[2, 0] = np.nan                                  # robot 2 cannot start
    res = fuse(l0).simulate_batch(P, X0, Z0, sc0.duration, output_step=sc0.output_step, solver=sc0.solver,
                                  workers=2)
    assert res[2].status == "failed" and "not finite" in res[2].message
    for r in (0, 1, 3):
        sc, loop = cells[r]
        one = simulate(loop, sc.duration, output_step=sc.output_step, solver=sc.solver)
        assert res[r].ok and one.ok
        assert res[r].n_rhs == one.n_rhs                # the same steps ...
        np.testing.assert_array_equal(res[r].states, one.states)   # ... and the same bits
    assert not np.array_equal(res[0].states, res[1].states)        # the robots did differ


def test_integrator_arguments_are_packed_in_one_order():
    kw = {k: k for k in INTEGRATOR_ARGS}
    assert integrator_args(**kw) == INTEGRATOR_ARGS
    assert integrator_call_source("integrate", **kw) == f"integrate({', '.join(INTEGRATOR_ARGS)})"
    del kw["guard"]
    with pytest.raises(TypeError, match="missing \\['guard'\\]"):
        integrator_args(**kw, stop=1)


def test_one_thread_batch_equals_one_by_one_and_hands_each_robot_on_as_it_finishes():
    cells = _cells([35.0, 55.0])
    sc0, l0 = cells[0]
    P = np.stack([fuse(l).params for _, l in cells])
    X0 = np.stack([l.initial_state() for _, l in cells])
    seen = []
    res = fuse(l0).simulate_batch(P, X0, np.zeros((2, 0)), sc0.duration, output_step=sc0.output_step,
                                  solver=sc0.solver, workers=1, on_result=lambda r, res: seen.append((r, res)))
    assert [r for r, _ in seen] == [0, 1] and all(a is b for (_, a), b in zip(seen, res))
    for r, (sc, loop) in enumerate(cells):
        one = simulate(loop, sc.duration, output_step=sc.output_step, solver=sc.solver)
        assert res[r].ok and res[r].n_rhs == one.n_rhs
        np.testing.assert_array_equal(res[r].states, one.states)
