"""Speed of every built-in single-run scenario on the fused compiled loop (issue 11).

For each scenario, after a warm-up run (compilation or cache load), best of ``--repeat``:

* ``us/rhs``   — simulation wall time divided by the right-hand-side evaluations (µs; includes
  the integrator's own work and, for sampled loops, the compiled discrete updates);
* ``RTF``      — real-time factor of the simulation alone (simulated s per wall s);
* ``run s``    — ``simulate_scenario``: simulation + logging + metrics, in process (everything
  of ``uwsnake run`` but Python start-up, files and plots);
* ``200 s``    — the same for the scenario run over 200 s at ``output_step = 0.01`` (the form of
  issue 11's target: everything but start-up and plotting <= 0.2 s; a hardware-like loop at its
  own target of 500x needs 0.4 s for the simulation alone, so for those the target is read as
  200 s / RTF + 0.1 s);
* ``cli s``    — ``uwsnake run NAME --no-plots`` end to end in a fresh process (start-up, import,
  cache load, simulation, logging, metrics, summary.json and timeseries.csv);
* ``path``     — which integrator ran (compiled RK45, or SciPy's method fed by the fused rhs).

Targets (issue 11, 2-core machine): ideal loops >= 2,000x real time; hardware-like >= 500x.

Run:  python benchmarks/bench_loops.py [--repeat 3] [--no-cli] [NAME ...]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

from uwsnake.runner import simulate_scenario
from uwsnake.scenarios import RunScenario, build_loop, builtin_scenarios, load_scenario_data
from uwsnake.sim import simulate
from uwsnake.sim.fuse import unfusable_reason


def scenario(name: str) -> RunScenario | None:
    _, data = load_scenario_data(name)
    if "study" in data:
        return None
    return RunScenario.from_dict(data, name=name)


def best(fn, repeat: int):
    out, wall = None, float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        wall = min(wall, time.perf_counter() - t0)
    return wall, out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("names", nargs="*")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--no-cli", action="store_true", help="skip the end-to-end subprocess timing")
    args = ap.parse_args(argv)
    names = args.names or list(builtin_scenarios())
    exe = os.path.join(os.path.dirname(sys.executable), "uwsnake")
    print(f"{'scenario':38s} {'T [s]':>6s} {'path':>13s} {'us/rhs':>7s} {'RTF':>9s} {'run s':>7s} {'200 s':>6s} "
          f"{'cli s':>6s}")
    for name in names:
        sc = scenario(name)
        if sc is None:
            continue
        loop = build_loop(sc)
        reason = unfusable_reason(loop)
        path = ("compiled " if reason is None else "python ") + sc.solver.method
        simulate(loop, sc.duration, output_step=sc.output_step, solver=sc.solver)       # warm-up
        wall, res = best(lambda: simulate(loop, sc.duration, output_step=sc.output_step, solver=sc.solver),
                         args.repeat)
        run_wall, _ = best(lambda: simulate_scenario(sc), max(1, args.repeat - 1))
        _, data = load_scenario_data(name)
        sc200 = RunScenario.from_dict({**data, "duration": 200.0, "output_step": 0.01}, name=name)
        simulate_scenario(sc200)                                                         # warm-up
        run200, _ = best(lambda: simulate_scenario(sc200), max(1, args.repeat - 1))
        cli = float("nan")
        if not args.no_cli and os.path.exists(exe):
            with tempfile.TemporaryDirectory() as d:
                t0 = time.perf_counter()
                subprocess.run([exe, "run", name, "--out", d, "--no-plots"], check=True, capture_output=True)
                cli = time.perf_counter() - t0
        us = 1e6 * wall / max(res.n_rhs, 1)
        print(f"{name:38s} {sc.duration:6.0f} {path:>13s} {us:7.2f} {sc.duration / wall:9.0f} {run_wall:7.3f} "
              f"{run200:6.3f} {cli:6.2f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
