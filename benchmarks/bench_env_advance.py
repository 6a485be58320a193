"""BatchStepper.advance, side by side in one run (issue 14): the old dispatch (four chunks per worker
thread through ``ThreadPoolExecutor.map``) against the current one (cost-balanced shares, the calling
thread runs one), and one thread, on the same 64 robots from the same states, interleaved.

Run:  python benchmarks/bench_env_advance.py [--env uwsnake/Swim-v0] [--action torque] [--reps 300]
"""

from __future__ import annotations

import argparse
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--env", default="uwsnake/Swim-v0")
    ap.add_argument("--action", default="torque")
    ap.add_argument("--robots", type=int, default=64)
    ap.add_argument("--reps", type=int, default=300)
    args = ap.parse_args()
    import uwsnake.envs  # noqa: F401
    from uwsnake.envs.vector import UWSnakeVectorEnv
    vec = UWSnakeVectorEnv(args.env, args.robots, workers=2, action=args.action)
    b = vec.batch
    rng = np.random.default_rng(0)
    vec.reset(seed=0)
    for _ in range(30):
        vec.step(0.3 * rng.uniform(-1, 1, vec.action_space.shape))
    b.skip[:] = False
    snap = [a.copy() for a in (b.x, b.z, b.t, b._info)]

    def restore():
        for a, s in zip((b.x, b.z, b.t, b._info), snap):
            a[:] = s

    pool = ThreadPoolExecutor(2)         # the old dispatch
    bounds = np.linspace(0, b.B, 9).astype(int)
    chunks = [(int(lo), int(hi)) for lo, hi in zip(bounds[:-1], bounds[1:])]

    def old():
        list(pool.map(lambda c: b._run(*c), chunks))

    def one():
        b._run(0, b.B)

    ways = {"old (8 chunks, pool.map)": old, "new (cost pieces, both ends, caller works)": b.advance,
            "one thread": one}
    tw = {k: 0.0 for k in ways}
    tc = {k: 0.0 for k in ways}
    ref = None
    for i in range(args.reps):
        for k, f in ways.items():
            restore()
            t0, c0 = time.perf_counter(), time.process_time()
            f()
            tw[k] += time.perf_counter() - t0
            tc[k] += time.process_time() - c0
            if i == 0:
                out = (b.x.copy(), b.codes.copy())
                if ref is None:
                    ref = out
                assert np.array_equal(out[0], ref[0]) and np.array_equal(out[1], ref[1]), "results differ"
    base = tw["one thread"]
    print(f"{args.env} action={args.action}, {b.B} robots, mean rhs/robot-period {b._info[:, 2].mean():.1f}; "
          f"per advance (wall ms, CPU ms, speed-up over one thread):")
    for k in ways:
        print(f"  {k:42s} {tw[k] / args.reps * 1e3:7.3f} {tc[k] / args.reps * 1e3:7.3f}   x{base / tw[k]:.2f}")
    print("results bit-identical across the three")
    vec.close()


if __name__ == "__main__":
    main()
