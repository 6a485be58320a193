"""A 20 x 20 gait map with simulation (issue 13: target <= 15 s), robot-seconds per wall second.

``uwsnake gait-map SCENARIO --x amplitude=0.02:0.09:N --y phase_shift_deg=20:80:N --simulate``
simulates every grid point with both models (2 N^2 robots of ``duration`` seconds each) in
batched compiled calls. Measured side by side in one run, after a warm-up that compiles both
models' loops:

* ``in-process`` — :func:`uwsnake.analysis.gait_map.run_gait_map` (batch, prediction, CSV, NetCDF,
  figure), a fresh chunk store each time;
* ``command``    — the same as a ``uwsnake --quiet gait-map ... --fresh`` process, start-up included;
* ``one by one`` — what the map costs without the batch: ``--serial`` cells spread evenly over the
  whole grid (both models), each built and run one after another as a single run is
  (:func:`uwsnake.runner.simulate_scenario`: scenario, loop, compiled simulation on one core, the
  logging and metrics the map reads), scaled to the map, plus the map's other work (prediction,
  CSV, NetCDF, figure: ``run_gait_map`` without ``--simulate``), timed here. (Before, it timed the
  simulation alone of the first cells of the first row: no scenario building, no metrics, no
  outputs, which the batch pays: docs/batch.md, "Fixed costs of a batch".)

Run:  python benchmarks/bench_gait_map.py [--n 20] [--scenario showcase] [--duration 60]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from uwsnake.analysis.gait_map import _scenario_for, parse_axis, run_gait_map
from uwsnake.progress import set_quiet
from uwsnake.runner import simulate_scenario
from uwsnake.scenarios import RunScenario, build_loop, load_scenario_data
from uwsnake.sim import simulate


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=20)
    ap.add_argument("--scenario", default="showcase")
    ap.add_argument("--duration", type=float, default=None, help="override the scenario's duration (s)")
    ap.add_argument("--serial", type=int, default=40, help="cells timed one by one for the comparison")
    args = ap.parse_args(argv)
    set_quiet(True)
    sets = [f"duration={args.duration}"] if args.duration else []
    name, data = load_scenario_data(args.scenario, sets)
    x = parse_axis(f"amplitude=0.02:0.09:{args.n}", "--x")
    y = parse_axis(f"phase_shift_deg=20:80:{args.n}", "--y")
    duration = RunScenario.from_dict(data, name=name).duration
    robot_s = 2 * args.n * args.n * duration
    with tempfile.TemporaryDirectory() as tmp:
        warm_x, warm_y = parse_axis("amplitude=0.03,0.05", "--x"), parse_axis("phase_shift_deg=30,50", "--y")
        run_gait_map(data, name, warm_x, warm_y, Path(tmp) / "warm", simulate=True)
        t0 = time.perf_counter()
        status = run_gait_map(data, name, x, y, Path(tmp) / "map", simulate=True)
        t_in = time.perf_counter() - t0
        cmd = [sys.executable, "-m", "uwsnake.cli", "--quiet", "gait-map", args.scenario, "--x", f"amplitude=0.02:0.09:"
               f"{args.n}", "--y", f"phase_shift_deg=20:80:{args.n}", "--simulate", "--fresh", "--out",
               str(Path(tmp) / "cli"), *[a for s in sets for a in ("--set", s)]]
        t0 = time.perf_counter()
        rc = subprocess.run(cmd, capture_output=True, text=True).returncode
        t_cli = time.perf_counter() - t0
        t0 = time.perf_counter()
        run_gait_map(data, name, x, y, Path(tmp) / "rest", simulate=False)
        t_rest = time.perf_counter() - t0
    base = RunScenario.from_dict(data, name=name)
    points = [(m, xv, yv) for m in ("control_oriented", "complex") for yv in y.values for xv in x.values]
    sample = points[::max(1, len(points) // max(1, args.serial))]
    t0 = time.perf_counter()
    for m, xv, yv in sample:
        simulate_scenario(_scenario_for(data, base, {x.name: xv, y.name: yv}, m), block_outputs=False)
    t_one = (time.perf_counter() - t0) / len(sample) * len(points) + t_rest
    cells = [_scenario_for(data, base, {x.name: xv, y.name: yv}, m) for m, xv, yv in sample]
    t0 = time.perf_counter()
    for sc in cells:
        simulate(build_loop(sc), sc.duration, output_step=sc.output_step, solver=sc.solver)
    t_sim = (time.perf_counter() - t0) / len(cells) * len(points)
    print(f"{os.cpu_count()} CPUs; {args.scenario}, {args.n} x {args.n} gait map with simulation, both models: "
          f"{2 * args.n * args.n} robots x {duration:g} s = {robot_s:g} robot-s (target <= 15 s)")
    print(f"{'path':12s} {'wall s':>9s} {'robot-s/s':>11s}")
    print(f"{'in-process':12s} {t_in:9.2f} {robot_s / t_in:11.0f}   (status {status})")
    print(f"{'command':12s} {t_cli:9.2f} {robot_s / t_cli:11.0f}   (exit {rc}; start-up included)")
    print(f"{'one by one':12s} {t_one:9.2f} {robot_s / t_one:11.0f}   (from {len(sample)} cells; "
          f"batch speed-up {t_one / t_in:.2f}x)")
    print(f"{'(simulation':12s} {t_sim:9.2f} {robot_s / t_sim:11.0f}   alone, one core, the same cells: no scenario, "
          f"metrics or outputs; {t_sim / t_in:.2f}x)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
