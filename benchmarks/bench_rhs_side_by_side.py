"""Old against new, side by side: the fused right-hand side and the compiled integrator's cost per
evaluation (issues 13, 14; docs/kernels.md, "Performance notes").

For each round, a fresh process of the *base* checkout (``--base``: the ``src`` directory of
another checkout, first on ``PYTHONPATH``, with numba and fused-loop caches of its own) and one of
this checkout each measure, in thread CPU time (best of 7, so time taken by other processes on a
shared machine does not count):

* ``rhs``        — the fused ``rhs`` called 100,000 times from compiled code at a mid-run state;
* ``integrate``  — the compiled RK45 ``integrate`` over 20 s, divided by its evaluations (stages,
  error norm, dense output, guards and stop flag included).

Loops: the Chapter 2 loops of both models, ``showcase``, and the two ``uwsnake/Swim-v0`` loops
(``env-torque``, ``env-offsets``). The evaluation counts of both versions are printed: equal counts
mean equal step sequences.

Run:  python benchmarks/bench_rhs_side_by_side.py --base /work/main/src [--rounds 3] [LOOP ...]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

DEFAULT = ["case2-complex-lateral-undulation", "case2-control-oriented-lateral-undulation", "showcase",
           "env-torque", "env-offsets"]


def measure_loops(names, integrate: bool = True) -> dict:
    """``{name: {"rhs": µs per fused rhs, "integrate": µs per evaluation, "n_rhs": evaluations}}``
    for the named loops in this process (``integrate=False``: the fused rhs alone)."""
    import numpy as np
    from uwsnake.scenarios import RunScenario, build_loop, load_scenario_data
    from uwsnake.sim.fuse import fuse
    from uwsnake.sim.guards import guard_array, loop_guards
    from uwsnake.sim.kernel import njit
    from uwsnake.sim.simulate import output_grid

    @njit
    def rep_rhs(rhs, n, t, x, z, p, ext, s, g, dx):
        acc = 0.0
        for k in range(n):
            rhs(t + 1e-6 * k, x, z, p, ext, s, g, dx)
            acc += dx[0]
        return acc

    def best(fn, k=7):
        b = float("inf")
        for _ in range(k):
            t0 = time.thread_time()
            fn()
            b = min(b, time.thread_time() - t0)
        return b

    out = {}
    for name in names:
        if name.startswith("env-"):
            import gymnasium as gym
            import uwsnake.envs  # noqa: F401
            env = gym.make("uwsnake/Swim-v0", action=name[4:]).unwrapped
            loop, f = env.stepper.loop, env.stepper.fused
            sc = RunScenario.from_dict(load_scenario_data("case2-complex-lateral-undulation")[1], name="solver")
        else:
            sc = RunScenario.from_dict(load_scenario_data(name)[1], name=name)
            loop = build_loop(sc)
            f = fuse(loop)
        m = f.module
        x0 = np.array(loop.initial_state(), float)
        z0 = np.array(loop.initial_discrete_state(), float)
        tg = output_grid(0.0, 20.0, 0.05)
        X, Z = np.empty((len(tg), x0.size)), np.empty((len(tg), z0.size))
        seg_t, seg_due, due_table = f.segments(0.0, 20.0)
        garr = guard_array(loop_guards(loop, sc.solver.divergence_speed))
        info, y_last, ctl = np.zeros(4), np.zeros(x0.size), np.zeros(2)
        # positional: the integrators' argument order is the same in both versions (INTEGRATOR_ARGS)
        go = lambda: m.integrate(x0, z0.copy(), f.params, f._ext, seg_t, seg_due, due_table, tg, X, Z,  # noqa: E731
                                 sc.solver.rtol, sc.solver.atol, float(sc.solver.max_step), 10 ** 8, info, y_last,
                                 ctl, garr)
        go()
        t_int = best(go) if integrate else float("nan")
        xs, dx, n = X[len(tg) // 2].copy(), np.empty(x0.size), 100_000
        rep_rhs(m.rhs, 10, 1.0, xs, z0, f.params, f._ext, f._s, f._g, dx)
        t_rhs = best(lambda: rep_rhs(m.rhs, n, 1.0, xs, z0, f.params, f._ext, f._s, f._g, dx))
        out[name] = {"rhs": 1e6 * t_rhs / n, "integrate": 1e6 * t_int / info[2], "n_rhs": int(info[2])}
    return out


def worker(names) -> None:
    print(json.dumps(measure_loops(names)))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("names", nargs="*")
    ap.add_argument("--base", required=True, help="src directory of the base checkout")
    ap.add_argument("--base-cache", default=None, help="cache directory of the base (default: <base>/../.uwcache-base)")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    names = args.names or DEFAULT
    if args.worker:
        worker(names)
        return 0
    cache = args.base_cache or os.path.join(os.path.dirname(os.path.abspath(args.base)), ".uwcache-base")
    base_env = {**os.environ, "PYTHONPATH": args.base, "UWSNAKE_CACHE_DIR": cache,
                "NUMBA_CACHE_DIR": os.path.join(cache, "numba")}
    runs: dict[str, list] = {"old": [], "new": []}
    for _ in range(args.rounds):
        for v, env in (("old", base_env), ("new", dict(os.environ))):
            out = subprocess.run([sys.executable, __file__, "--worker", "--base", args.base, *names], env=env,
                                 check=True, capture_output=True, text=True)
            runs[v].append(json.loads(out.stdout.strip().splitlines()[-1]))
    print(f"{'loop':42s} {'rhs µs old':>10s} {'new':>7s} {'ratio':>6s}   {'integrate µs/rhs old':>20s} {'new':>7s} "
          f"{'ratio':>6s}   n_rhs old/new")
    for n in names:
        ro, rn = (min(r[n]["rhs"] for r in runs[v]) for v in ("old", "new"))
        io, inew = (min(r[n]["integrate"] for r in runs[v]) for v in ("old", "new"))
        print(f"{n:42s} {ro:10.3f} {rn:7.3f} {ro / rn:6.2f}   {io:20.3f} {inew:7.3f} {io / inew:6.2f}   "
              f"{runs['old'][0][n]['n_rhs']}/{runs['new'][0][n]['n_rhs']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
