"""Robot-seconds simulated per wall second: batched compiled simulation vs one by one (issue 13).

The Chapter 2 loop on both models (Case 2 of Table 2.4, lateral undulation: the complex model and
the control-oriented one, 20 s per robot, phase shifts spread over 30–60° so every robot takes its
own steps), an ILOS loop (ilos-straight-line, control-oriented)
and a VHC loop (vhc-straight-line, complex model, compiled BDF), measured side by side in this
process after a warm-up:

* ``batch B``  — :meth:`FusedLoop.simulate_batch` on B robots (one thread per robot, all cores);
* ``serial``   — the same B robots one after another through :func:`uwsnake.sim.simulate`
  (compiled, one core), and, for the Chapter 2 loop, the process pool of ``--jobs`` workers
  that re-imports, rebuilds and simulates each robot (the pre-batch path of sweeps and studies).

Same work on both sides: each ``batch`` and each ``serial`` measurement gets loops of its own,
built (not fused) outside the timing, so both pay the fusing of fresh loops (``batch`` once per
batch, ``serial`` once per robot, as a user's one-by-one runs do) and neither logs or computes
metrics. A batch of a few robots takes milliseconds, so each size is timed over several rounds
(batch and serial alternately, the median printed), after the process pool of that row: a
single timing after the pool measured the caches the pool had cooled, and, before, the serial
robots reused the loops the batch had just fused (docs/batch.md, "Fixed costs of a batch").

Run:  python benchmarks/bench_batch.py [--sizes 1 10 100 1000] [--jobs 2] [--loops NAME ...]
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

from uwsnake.scenarios import RunScenario, build_loop, load_scenario_data
from uwsnake.sim import simulate
from uwsnake.sim.fuse import fuse

try:
    from uwsnake.sim.fuse import parameter_vector          # each robot's p without generating its source
except ImportError:                                        # an older checkout (bench_shared_terms.py --base)
    def parameter_vector(loop):
        return fuse(loop).params

DURATION = {"case2-complex-lateral-undulation": 20.0, "case2-control-oriented-lateral-undulation": 20.0,
            "ilos-straight-line": 20.0, "vhc-straight-line": 20.0}
#: the Chapter 2 loops, measured up to B = 1,000 and against the process pool
CHAPTER2 = ("case2-complex-lateral-undulation", "case2-control-oriented-lateral-undulation")


def loops(name: str, n: int):
    out = []
    for d in np.linspace(30.0, 60.0, n):
        _, data = load_scenario_data(name, [f"duration={DURATION[name]}", "output_step=0.05",
                                            f"gait.phase_shift_deg={d:.6f}"])
        sc = RunScenario.from_dict(data, name=name)
        out.append((sc, build_loop(sc)))
    return out


def batch_run(cells):
    sc0, l0 = cells[0]
    f = fuse(l0)
    P = np.stack([parameter_vector(l) for _, l in cells])
    X0 = np.stack([l.initial_state() for _, l in cells])
    Z0 = np.stack([l.initial_discrete_state() for _, l in cells]).reshape(len(cells), -1)
    return f.simulate_batch(P, X0, Z0, sc0.duration, output_step=sc0.output_step, solver=sc0.solver)


def serial_run(cells):
    return [simulate(l, sc.duration, output_step=sc.output_step, solver=sc.solver) for sc, l in cells]


def _pool_task(args):
    name, d = args
    from uwsnake.runner import simulate_scenario
    _, data = load_scenario_data(name, [f"duration={DURATION[name]}", "output_step=0.05",
                                        f"gait.phase_shift_deg={d:.6f}"])
    return simulate_scenario(RunScenario.from_dict(data, name=name), block_outputs=False).result.status


def pool_run(name: str, n: int, jobs: int) -> float:
    from concurrent.futures import ProcessPoolExecutor
    t0 = time.perf_counter()
    with ProcessPoolExecutor(jobs) as ex:
        list(ex.map(_pool_task, [(name, d) for d in np.linspace(30.0, 60.0, n)]))
    return time.perf_counter() - t0


def bare_run(f, sc, cells):
    """The compiled integrator alone on each robot, everything it needs prepared beforehand: the
    floor that batch and serial both stand on (what remains above it is their fixed cost)."""
    from uwsnake.sim.fuse import INTEGRATOR_FUNCTIONS, integrator_args, solver_settings
    from uwsnake.sim.guards import guard_array, loop_guards
    from uwsnake.sim.simulate import output_grid
    seg_t, seg_due, due_table = f.segments(0.0, sc.duration)
    garr = guard_array(loop_guards(f.loop, sc.solver.divergence_speed))
    t_grid = output_grid(0.0, sc.duration, sc.output_step)
    integrate = getattr(f.module, INTEGRATOR_FUNCTIONS[sc.solver.method])
    prepared = []
    for _, l in cells:
        x = np.array(l.initial_state(), dtype=float)
        z = np.array(l.initial_discrete_state(), dtype=float)
        prepared.append(integrator_args(
            x0=x, z=z, p=parameter_vector(l), ext=np.zeros(1), seg_t=seg_t, seg_due=seg_due, due_table=due_table,
            t_grid=t_grid, X=np.empty((len(t_grid), x.size)), Z=np.empty((len(t_grid), z.size)), max_rhs=10**9,
            info=np.zeros(4), y_last=np.zeros(x.size), ctl=np.zeros(2), guard=garr, **solver_settings(sc.solver)))
    t0 = time.perf_counter()
    for args in prepared:
        integrate(*args)
    return time.perf_counter() - t0


def overhead(names, rounds: int) -> None:
    """The fixed cost of one call: B = 1 robot as a batch, as a serial run, and the bare compiled
    integrator (median ms over ``rounds`` interleaved rounds, each on fresh loops)."""
    print(f"\nfixed cost per call, B = 1 (median of {rounds} interleaved rounds, fresh loops each):")
    print(f"{'loop':41s} {'bare ms':>8s} {'batch ms':>9s} {'serial ms':>10s} {'batch-bare':>11s} "
          f"{'serial-bare':>12s} {'batch/serial':>13s}")
    for name in names:
        warm = loops(name, 2)
        batch_run(warm)
        serial_run(warm[:1])
        f0 = fuse(warm[0][1])
        tb, ts, t0s = [], [], []
        for _ in range(rounds):
            cells = loops(name, 1)
            t0s.append(bare_run(f0, cells[0][0], cells))
            t0 = time.perf_counter()
            batch_run(cells)
            tb.append(time.perf_counter() - t0)
            cells = loops(name, 1)
            t0 = time.perf_counter()
            serial_run(cells)
            ts.append(time.perf_counter() - t0)
        b, s_, z = (1e3 * float(np.median(v)) for v in (tb, ts, t0s))
        print(f"{name:41s} {z:8.3f} {b:9.3f} {s_:10.3f} {b - z:11.3f} {s_ - z:12.3f} {s_ / b:13.2f}", flush=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1, 10, 100, 1000])
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--loops", nargs="+", choices=list(DURATION), default=list(DURATION),
                    help="measure only these loops (default: all four)")
    ap.add_argument("--rounds", type=int, default=0,
                    help="timed rounds per size (default: about 50 robots' worth, 1 to 7; median printed)")
    ap.add_argument("--overhead", type=int, default=0, metavar="ROUNDS",
                    help="only the fixed cost of one call (B = 1) against the bare integrator, over ROUNDS rounds")
    args = ap.parse_args(argv)
    if args.overhead:
        overhead(args.loops, args.overhead)
        return 0
    print(f"{os.cpu_count()} CPUs; robot-s per wall s (higher is better)")
    print(f"{'loop':41s} {'B':>5s} {'batch':>10s} {'serial':>10s} {'pool':>10s} {'batch/serial':>13s}")
    for name in args.loops:
        warm = loops(name, 2)
        batch_run(warm)
        serial_run(warm[:1])
        for n in args.sizes:
            if name not in CHAPTER2 and n > 100:
                continue
            robot_s = n * DURATION[name]
            tp = pool_run(name, n, args.jobs) if (name in CHAPTER2 and n <= 100) else float("nan")
            batch_run(warm)                                # the caches the pool cooled, warm again for both
            rounds = args.rounds or max(1, min(7, -(-50 // n)))
            tb, ts = [], []
            for _ in range(rounds):
                cells = loops(name, n)
                t0 = time.perf_counter()
                res = batch_run(cells)
                tb.append(time.perf_counter() - t0)
                assert all(r.ok for r in res), [r.message for r in res if not r.ok][:1]
                if n <= 100:
                    cells = loops(name, n)
                    t0 = time.perf_counter()
                    serial_run(cells)
                    ts.append(time.perf_counter() - t0)
            tb_m = float(np.median(tb))
            ts_m = float(np.median(ts)) if ts else float("nan")
            print(f"{name:41s} {n:5d} {robot_s / tb_m:10.0f} {robot_s / ts_m:10.0f} {robot_s / tp:10.0f} "
                  f"{ts_m / tb_m:13.2f}   ({rounds} rounds)", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
