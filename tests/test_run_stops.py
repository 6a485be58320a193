"""What stops a run before its end (issue 15, docs/reliability.md): Ctrl-C inside a compiled run,
divergence guards, ``solver.max_wall_time``, the evaluation budget that scales with the problem."""

from __future__ import annotations

import csv
import json
import math
import re
import subprocess
import sys
import time

import numpy as np
import pytest

from uwsnake.analysis.averaging import offset_bound
from uwsnake.cli import main
from uwsnake.io import RUN_MARKER
from uwsnake.scenarios.run import RunScenario, build_loop
from uwsnake.sim import simulate
from uwsnake.sim._testblocks import LinearSystem
from uwsnake.sim.blocks import ClosedLoop
from uwsnake.sim.guards import Guard, evaluation_budget
from uwsnake.sim.simulate import SolverOptions

# the scenario of tests/test_reliability.py (one compiled structure for both files)
BASE = {"model": "control_oriented", "duration": 2.0, "output_step": 0.05,
        "gait": {"scaling": "eel_like", "max_link_angle_deg": 20}}
SMALL = """
model = "control_oriented"
duration = 2.0
output_step = 0.05
[gait]
scaling = "eel_like"
max_link_angle_deg = 20
"""


def _loop(**top):
    data = {**BASE, **top}
    sc = RunScenario.from_dict(data)
    return sc, build_loop(sc)


# ---------------------------------------------------------------- divergence guards
def test_offset_beyond_2_60_is_stopped_as_diverged_naming_the_velocity():
    """|φ0| beyond (2.60): an eigenvalue (2.59) of the averaged velocity dynamics is positive and
    v_t, v_n grow exponentially; both integrator families stop at the same step, naming it."""
    bound = offset_bound(RunScenario.from_dict(BASE).robot)
    sc, loop = _loop(duration=60.0, gait={**BASE["gait"], "offset": 3.0 * bound})
    got = {}
    for backend in ("compiled", "python"):
        res = simulate(loop, sc.duration, output_step=sc.output_step, solver=SolverOptions(backend=backend))
        assert res.status == "failed", res.message
        m = re.match(r"diverged at t = (\S+) s: velocity (v_t|v_n) = (\S+) m/s left its range \|\.\| <= (\S+) m/s; "
                     r".*\(2\.60\)", res.message)
        assert m, res.message
        t_stop, value, limit = float(m[1]), float(m[3]), float(m[4])
        assert abs(value) > limit
        assert res.t[-1] <= t_stop < res.t[-1] + sc.output_step     # the grid up to the stop is kept
        assert np.all(np.isfinite(res.states))
        got[backend] = (m[2], t_stop)
    assert got["compiled"][0] == got["python"][0]
    assert got["compiled"][1] == pytest.approx(got["python"][1], rel=1e-4)


class _GuardedLinear(LinearSystem):
    """x' = diag(1, 2) x from (1, 1): x1 − x0 = e^{2t} − e^t reaches 2 at t = ln 2."""

    def divergence_guards(self, speed_limit_bl):
        return [Guard("x1", -2.0, 2.0, "difference x1 - x0", "m", "a test guard", minus="x0")]


@pytest.mark.parametrize("method, backend", [("RK45", "compiled"), ("BDF", "compiled"), ("RK45", "python")])
def test_difference_guard_stops_just_after_it_is_crossed(method, backend):
    loop = ClosedLoop([_GuardedLinear(np.diag([1.0, 2.0]), [1.0, 1.0])])
    res = simulate(loop, 5.0, output_step=0.01, solver=SolverOptions(method=method, backend=backend))
    m = re.match(r"diverged at t = (\S+) s: difference x1 - x0 = (\S+) m left its range \|\.\| <= 2 m; a test guard",
                 res.message)
    assert res.status == "failed" and m, res.message
    t_stop, value = float(m[1]), float(m[2])
    assert value > 2.0 and t_stop >= math.log(2.0)
    assert np.exp(2 * t_stop) - np.exp(t_stop) == pytest.approx(value, rel=1e-3)
    free = simulate(loop, 5.0, output_step=0.01, solver=SolverOptions(method=method, backend=backend,
                                                                       divergence_speed=math.inf))
    assert free.ok                                                     # inf turns the guards off
    n = len(res.t)
    np.testing.assert_array_equal(free.states[:n], res.states)         # the guards do not change the steps


# ---------------------------------------------------------------- wall-clock and evaluation budgets
@pytest.mark.parametrize("backend", ["compiled", "python"])
def test_max_wall_time_stops_a_run_with_what_it_computed(backend):
    sc, loop = _loop()
    res = simulate(loop, 1e6, output_step=10.0, solver=SolverOptions(backend=backend, max_wall_time=0.3))
    assert res.status == "failed"
    assert "solver.max_wall_time = 0.3 s" in res.message
    t_stop = float(re.search(r"at t = (\S+) s", res.message)[1])
    assert 0.0 < t_stop < 1e6 and len(res.t) >= 2 and res.t[-1] <= t_stop


def test_evaluation_budget_scales_with_the_horizon():
    """A stiff joint loop (k_d = 10^6: a mode near −10^6 1/s) makes RK45 crawl: the run stops
    within the budget of its horizon, which grows with the duration (at the budget, or earlier,
    once its pace shows it cannot finish: sim/guards.py ``pace_exceeded``, polled by the waiting
    thread, so the exact count varies); a fixed budget is named."""
    budgets = []
    for duration in (1.0, 10.0):
        sc, loop = _loop(duration=duration, joint_control={"kd": 1e6})
        res = simulate(loop, duration, output_step=0.05, solver=sc.solver)
        budget = evaluation_budget(sc.solver, duration=duration, n_segments=1, n_states=len(loop.state_names))
        assert res.status == "failed", res.message
        assert (f"after {budget} evaluations (the budget scaled" in res.message
                or f"times its budget of {budget} (the budget scaled" in res.message), res.message
        assert res.n_rhs <= budget + 7
        assert float(re.search(r"at t = (\S+) s", res.message)[1]) < duration
        budgets.append(budget)
    assert budgets[0] < budgets[1]
    sc, loop = _loop(joint_control={"kd": 1e6}, solver={"max_evaluations": 5000})
    res = simulate(loop, sc.duration, output_step=0.05, solver=sc.solver)
    assert "solver.max_evaluations" in res.message and "5000" in res.message and res.n_rhs <= 5007


def test_solver_limits_are_read_and_checked(capsys):
    sc = RunScenario.from_dict({**BASE, "solver": {"max_wall_time": math.inf, "divergence_speed": 20}})
    assert sc.solver.max_wall_time == math.inf and sc.solver.divergence_speed == 20.0
    from uwsnake.scenarios import ScenarioError
    with pytest.raises(ScenarioError, match=r"solver.max_wall_time = -1: must be a finite number > 0"):
        RunScenario.from_dict({**BASE, "solver": {"max_wall_time": -1}})
    with pytest.raises(ValueError, match="solver.divergence_speed = 0"):
        SolverOptions(divergence_speed=0)


# ---------------------------------------------------------------- Ctrl-C inside a compiled run
def test_sigint_stops_a_compiled_run_promptly_and_keeps_what_it_computed(tmp_path, interrupt, sigint_default):
    scen = tmp_path / "s.toml"
    scen.write_text(SMALL)
    assert main(["run", str(scen), "--out", str(tmp_path / "warm"), "--no-plots"]) == 0   # compiled and cached
    duration = 1e7                                 # hours of compiled integration if not stopped
    scen.write_text(SMALL.replace("duration = 2.0", f"duration = {duration}").replace("output_step = 0.05",
                                                                                       "output_step = 200.0"))
    out = tmp_path / "o"
    cmd = [sys.executable, "-c", "import sys; from uwsnake.cli import main; sys.exit(main())",
           "run", str(scen), "--out", str(out), "--no-plots", "--set", "solver.backend='compiled'"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=sigint_default)
    t0 = time.time()
    while not (out / RUN_MARKER).exists() and proc.poll() is None and time.time() - t0 < 60:
        time.sleep(0.05)
    time.sleep(4.0)                                # the module is loaded from the cache; the integrator runs
    assert proc.poll() is None, proc.communicate()
    err = interrupt(proc)                          # an integrator that ignored the flag would run for hours
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    doc = json.loads((out / "summary.json").read_text())
    assert doc["status"] == "interrupted", doc["message"]
    t_stop = float(re.search(r"interrupted \(Ctrl-C\) at t = (\S+) s", doc["message"])[1])
    with open(out / "timeseries.csv") as fh:
        rows = list(csv.reader(fh))
    assert len({len(r) for r in rows}) == 1 and len(rows) > 2
    assert float(rows[-1][0]) <= t_stop < duration


# ---------------------------------------------------------------- progress of a compiled run
def test_progress_of_a_compiled_run_grows_to_one():
    """The waiting thread reads the time the compiled integrator has reached: the fractions
    reported are within [0, 1], never decrease, and end at 1 (the per-run progress bar)."""
    sc, loop = _loop(duration=2000.0, output_step=0.5)
    seen = []
    res = simulate(loop, sc.duration, output_step=sc.output_step, solver=SolverOptions(backend="compiled"),
                   progress=seen.append)
    assert res.status == "ok", res.message
    assert seen and seen[-1] == 1.0
    assert all(0.0 <= f <= 1.0 for f in seen)
    assert all(b >= a for a, b in zip(seen, seen[1:]))


def test_run_progress_draws_a_bar_only_on_a_terminal(monkeypatch):
    """The per-run bar (uwsnake.progress.run_progress): drawn to a terminal up to 100 %, absent
    (None) when stderr is not one."""
    import io

    from uwsnake.progress import run_progress

    class Terminal(io.StringIO):
        def isatty(self):
            return True

    monkeypatch.delenv("UWSNAKE_QUIET", raising=False)
    term = Terminal()
    monkeypatch.setattr(sys, "stderr", term)
    show = run_progress("a run")
    assert show is not None
    for frac in (0.1, 0.5, 0.5, 1.0):
        show(frac)
    assert "100%" in term.getvalue() and "a run" in term.getvalue()
    monkeypatch.setattr(sys, "stderr", io.StringIO())
    assert run_progress("a run") is None
