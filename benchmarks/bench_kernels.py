"""Cost of the complex model's kernels, ns per call, old against new side by side (issues 11, 13, 14;
docs/kernels.md, "Cost of the complex model's rhs").

Measured in thread CPU time (best of 7 repetitions of 20,000 calls from compiled code, so time taken
by other processes on a shared machine does not count), at a fixed mid-swing state:

* ``deriv``  — ``complex_derivatives`` (the plant's whole derivative: (2.18) terms + the solve),
* ``terms``  — ``complex_dynamics_terms`` alone (M, F, f, G),
* ``servo``  — ``servo_outputs`` (hardware-like joint servos),
* ``rhs:NAME`` — one whole fused right-hand side of a built-in scenario (from
  ``bench_rhs_side_by_side.measure_loops``), by default ``obstacle-experiment-left`` (servos +
  complex model) and ``case2-complex-lateral-undulation`` (feedback-linearising law (2.46) + model).

Cases: N = 10 (the Mamba preset that every built-in scenario uses) and N = 5, 18 (the range of the
thesis's robots); constant current (kind 0) and a non-constant one (a shear field); without and
with added mass.

With ``--base PATH`` (the ``src`` directory of another checkout, e.g. /work/main/src), each round
runs a fresh process of the base (first on ``PYTHONPATH``, with caches of its own) and one of this
checkout, alternately, and prints best-of-rounds figures of both and the ratio old / new (> 1:
the new code is faster). Without it, this checkout alone.

Run:  python benchmarks/bench_kernels.py [--base /work/main/src] [--rounds 3] [--no-loops]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

LOOPS = ["obstacle-experiment-left", "case2-complex-lateral-undulation"]
REPS = 20_000


def _state(n: int, am: bool = False):
    """A mid-swing state: a lateral-undulation wave (30°), rates of a 90°/s gait, swimming forward."""
    import numpy as np
    i = np.arange(n)
    x = np.zeros(2 * n + 4)
    x[:n] = 0.1 + 0.5 * np.sin(0.9 * i)
    x[n:n + 2] = (1.3, -0.4)
    x[n + 2:2 * n + 2] = 0.8 * np.cos(0.9 * i + 0.3)
    x[2 * n + 2:] = (0.12, 0.03)
    return x


def measure_kernels() -> dict:
    import numpy as np
    from uwsnake.currents import ShearCurrent
    from uwsnake.hardware import ServoJoints, servo_outputs
    from uwsnake.models.complex import ComplexModel, complex_derivatives, complex_dynamics_terms
    from uwsnake.models.hydrodynamics import FluidModel
    from uwsnake.params import RobotParameters
    from uwsnake.sim.kernel import njit

    @njit
    def rep_deriv(f, reps, x, z, u, p, dx):
        acc = 0.0
        for k in range(reps):
            f(1.0 + 1e-6 * k, x, z, u, p, dx)
            acc += dx[-1]
        return acc

    @njit
    def rep_terms(f, reps, x, p, M, F, fx, fy, G):
        acc = 0.0
        for k in range(reps):
            r = f(1.0 + 1e-6 * k, x, p, M, F, fx, fy, G)
            acc += r[0] + F[0]
        return acc

    def best(fn, k=7):
        b = float("inf")
        for _ in range(k):
            t0 = time.thread_time()
            fn()
            b = min(b, time.thread_time() - t0)
        return 1e9 * b / REPS

    out = {}
    shear = ShearCurrent((0.05, -0.02), gradient=((0.0, 0.02), (0.01, 0.0)))
    for n in (10, 5, 18):
        rp = RobotParameters(n_links=n)
        for cname, cur in (("const", (0.05, -0.02)), ("shear", shear)):
            for am in (False, True):
                if n != 10 and (cname != "const" or am):
                    continue
                model = ComplexModel(rp, current=cur, fluid=FluidModel(added_mass=am))
                p = np.asarray(model.kernel().params, float)
                x = _state(n)
                u = 0.3 * np.sin(np.arange(n - 1.0))
                z, dx = np.zeros(0), np.empty(2 * n + 4)
                M, F, fx, fy, G = np.empty(n * n), np.empty(n), np.empty(n), np.empty(n), np.empty(2 * n)
                rep_deriv(complex_derivatives, 10, x, z, u, p, dx)
                rep_terms(complex_dynamics_terms, 10, x, p, M, F, fx, fy, G)
                tag = f"N={n} {cname}{' am' if am else ''}"
                out[f"deriv {tag}"] = best(lambda: rep_deriv(complex_derivatives, REPS, x, z, u, p, dx))
                out[f"terms {tag}"] = best(lambda: rep_terms(complex_dynamics_terms, REPS, x, p, M, F, fx, fy, G))
        model = ComplexModel(rp)
        sp = np.asarray(ServoJoints(model).kernel().params, float)
        su = np.concatenate([_state(n), 0.2 * np.sin(np.arange(n - 1.0))])
        y = np.empty(n - 1)
        rep_deriv(servo_outputs, 10, np.zeros(0), np.zeros(0), su, sp, y)
        out[f"servo N={n}"] = best(lambda: rep_deriv(servo_outputs, REPS, np.zeros(0), np.zeros(0), su, sp, y))
    return out


def worker(loops) -> None:
    out = measure_kernels()
    if loops:
        sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
        from bench_rhs_side_by_side import measure_loops
        for name, r in measure_loops(loops, integrate=False).items():
            out[f"rhs:{name}"] = 1e3 * r["rhs"]
    print(json.dumps(out))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", default=None, help="src directory of the base checkout")
    ap.add_argument("--base-cache", default=None, help="cache directory of the base (default: <base>/../.uwcache-base)")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--no-loops", action="store_true", help="kernels only, no fused loops")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    loops = [] if args.no_loops else LOOPS
    if args.worker:
        worker(loops)
        return 0
    cmd = [sys.executable, __file__, "--worker"] + (["--no-loops"] if args.no_loops else [])
    variants = [("new", dict(os.environ))]
    if args.base:
        cache = args.base_cache or os.path.join(os.path.dirname(os.path.abspath(args.base)), ".uwcache-base")
        variants.insert(0, ("old", {**os.environ, "PYTHONPATH": os.path.abspath(args.base),
                                    "UWSNAKE_CACHE_DIR": cache, "NUMBA_CACHE_DIR": os.path.join(cache, "numba")}))
    runs: dict[str, list] = {v: [] for v, _ in variants}
    for _ in range(args.rounds):
        for v, env in variants:
            out = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True)
            runs[v].append(json.loads(out.stdout.strip().splitlines()[-1]))
    keys = list(runs["new"][0])
    if args.base:
        print(f"{'ns per call':36s} {'old':>9s} {'new':>9s} {'old/new':>8s}")
        for k in keys:
            o, n = (min(r[k] for r in runs[v]) for v in ("old", "new"))
            print(f"{k:36s} {o:9.0f} {n:9.0f} {o / n:8.2f}")
    else:
        print(f"{'ns per call':36s} {'new':>9s}")
        for k in keys:
            print(f"{k:36s} {min(r[k] for r in runs['new']):9.0f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
