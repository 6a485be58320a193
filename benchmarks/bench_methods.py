"""The compiled integrators side by side on built-in scenarios: RK45, BDF, ROS34PW2 and RADAU5 (docs/stiff.md).

For each scenario, the loop is built once and every method is timed interleaved, round after round
(``--rounds``), in this one process, after a warm-up run of each (compilation or cache load); the
best wall time of each is kept. Printed per scenario and method: right-hand-side evaluations, the
real-time factor (simulated s per wall s, simulation alone), the speed relative to the scenario's
own method (> 1 is faster) and the largest state difference on the output grid against a
reference run (RK45 at rtol = atol = 1e-9), in units of the scenario's tolerance
``atol + rtol |x|``. On a loaded machine only the ratios mean something.

Run:  python benchmarks/bench_methods.py [--duration 40] [--rounds 2] [--methods RK45,BDF,...] [NAME ...]
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

from uwsnake.scenarios import RunScenario, build_loop, load_scenario_data
from uwsnake.sim import simulate

DEFAULT = ["obstacle-experiment-left", "ilos-vhc-complex", "setbased-vhc", "vhc-straight-line"]
METHODS = ("RK45", "BDF", "ROS34PW2", "RADAU5")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("names", nargs="*")
    ap.add_argument("--duration", type=float, default=None, help="override the scenario's duration (s)")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--methods", default=",".join(METHODS), help="comma-separated (the scenario's own is always run)")
    args = ap.parse_args(argv)
    chosen = tuple(m for m in METHODS if m in args.methods.split(","))
    print(f"{'scenario':26s} {'T':>5s} {'method':>9s} {'n_rhs':>9s} {'RTF':>7s} {'vs own':>7s} {'err/tol':>8s}")
    for name in args.names or DEFAULT:
        over = [] if args.duration is None else [f"duration={args.duration}"]
        n, data = load_scenario_data(name, over)
        sc = RunScenario.from_dict(data, name=n)
        loop = build_loop(sc)
        T, dt, own = sc.duration, sc.output_step, sc.solver
        ref = simulate(loop, T, output_step=dt, solver=dataclasses.replace(own, method="RK45", rtol=1e-9, atol=1e-9))
        methods = tuple(m for m in METHODS if m in chosen or m == own.method)
        solvers = {m: dataclasses.replace(own, method=m) for m in methods}
        for s in solvers.values():
            simulate(loop, min(T, 1.0), output_step=min(dt, 0.5), solver=s)          # warm-up
        best = {m: (float("inf"), None) for m in methods}
        for _ in range(args.rounds):
            for m, s in solvers.items():
                t0 = time.perf_counter()
                res = simulate(loop, T, output_step=dt, solver=s)
                wall = time.perf_counter() - t0
                if wall < best[m][0]:
                    best[m] = (wall, res)
        for m in methods:
            wall, res = best[m]
            if res.ok and ref.ok and len(res.t) == len(ref.t):
                err = float(np.max(np.abs(res.states - ref.states) / (own.atol + own.rtol * np.abs(ref.states))))
            else:
                err = float("nan")
            mark = "*" if m == own.method else " "
            print(f"{name:26s} {T:5.0f} {m + mark:>9s} {res.n_rhs:9d} {T / wall:7.0f} {best[own.method][0] / wall:7.2f} "
                  f"{err:8.3g}  {res.status if not res.ok else ''}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
