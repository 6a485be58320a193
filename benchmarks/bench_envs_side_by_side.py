"""Old against new, side by side: environment steps per second of two checkouts of uwsnake in one run.

For each environment configuration, in each of ``--rounds`` rounds, a fresh process of the *base*
checkout (``--base``: the ``src`` directory of another checkout, put first on ``PYTHONPATH``, with a
cache directory of its own, ``--base-cache``) and one of this checkout each warm up and time the
same seeded random actions (×0.3, as ``bench_envs.py``): a single environment and a ``--robots``
vector environment. The best of the rounds is kept. Printed per configuration: steps per wall
second and per CPU second of both, their ratio (new / old, wall; > 1 is faster) and the
right-hand-side evaluations per robot-step of both (a change of the step sequence shows there).

Run:  python benchmarks/bench_envs_side_by_side.py --base /path/to/main/src [--rounds 2] [--steps 2000]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

CONFIGS = {"swim-torque": ("uwsnake/Swim-v0", {"action": "torque"}),
           "swim-offsets": ("uwsnake/Swim-v0", {"action": "offsets"}),
           "path-offset_frequency": ("uwsnake/PathFollowing-v0", {"action": "offset_frequency"}),
           "path-heading_speed": ("uwsnake/PathFollowing-v0", {"action": "heading_speed"}),
           "obstacle-offset_frequency": ("uwsnake/ObstacleAvoidance-v0", {"action": "offset_frequency"})}


def worker(name: str, steps: int, robots: int, options: str) -> None:
    import time
    import gymnasium as gym
    import numpy as np
    import uwsnake
    import uwsnake.envs  # noqa: F401
    env_id, kw = CONFIGS[name]
    kw = {**kw, **json.loads(options)}
    out = {"package": os.path.dirname(uwsnake.__file__)}
    env = gym.make(env_id, **kw).unwrapped
    rng = np.random.default_rng(0)
    acts = 0.3 * rng.uniform(-1, 1, (steps + 20,) + env.action_space.shape).astype(np.float32)
    env.reset(seed=0)
    n_rhs = 0
    for k in range(steps + 20):
        if k == 20:
            t0, c0, n_rhs = time.perf_counter(), time.process_time(), 0
        _, _, term, trunc, _ = env.step(acts[k])
        n_rhs += env.stepper._info[2]
        if term or trunc:
            env.reset()
    out["single"] = (steps / (time.perf_counter() - t0), steps / (time.process_time() - c0), n_rhs / steps)
    vec = gym.make_vec(env_id, num_envs=robots, vectorization_mode="vector_entry_point", **kw)
    n_vec = max(20, steps // robots)
    acts = 0.3 * rng.uniform(-1, 1, (n_vec + 20,) + vec.action_space.shape).astype(np.float32)
    vec.reset(seed=0)
    b = vec.unwrapped.batch if hasattr(vec.unwrapped, "batch") else vec.batch
    for k in range(n_vec + 20):
        if k == 20:
            t0, c0, n_rhs = time.perf_counter(), time.process_time(), 0
        vec.step(acts[k])
        n_rhs += b._info[:, 2].sum()
    n = n_vec * robots
    out["vector"] = (n / (time.perf_counter() - t0), n / (time.process_time() - c0), n_rhs / n)
    vec.close()
    print(json.dumps(out))


def run(env: dict, name: str, steps: int, robots: int, options: str) -> dict:
    out = subprocess.run([sys.executable, __file__, "--worker", name, "--steps", str(steps), "--robots", str(robots),
                          "--options", options], env=env, check=True, capture_output=True, text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("names", nargs="*", help=f"configurations (default all): {', '.join(CONFIGS)}")
    ap.add_argument("--base", help="src directory of the base checkout")
    ap.add_argument("--base-cache", default=None, help="UWSNAKE_CACHE_DIR of the base (default: .uwcache-base here)")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--robots", type=int, default=64)
    ap.add_argument("--options", default="{}", help="JSON of extra environment options for both (e.g. a solver)")
    ap.add_argument("--worker", help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.worker:
        worker(a.worker, a.steps, a.robots, a.options)
        return 0
    if not a.base:
        ap.error("--base is required")
    here = os.path.dirname(os.path.abspath(__file__))
    new_env = dict(os.environ)
    base_env = dict(os.environ, PYTHONPATH=os.path.abspath(a.base) + os.pathsep + os.environ.get("PYTHONPATH", ""),
                    UWSNAKE_CACHE_DIR=a.base_cache or os.path.join(here, "..", ".uwcache-base"))
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f}; base {a.base}")
    print(f"{'configuration':28s} {'':7s} {'old /s':>9s} {'new /s':>9s} {'new/old':>8s} {'old /CPU s':>11s} "
          f"{'new /CPU s':>11s} {'rhs old':>8s} {'rhs new':>8s}")
    for name in a.names or list(CONFIGS):
        best = {"old": None, "new": None}
        for _ in range(a.rounds):
            for tag, env in (("old", base_env), ("new", new_env)):
                r = run(env, name, a.steps, a.robots, a.options)
                if tag == "old" and os.path.abspath(a.base) not in r["package"] + os.sep:
                    pass
                b = best[tag]
                if b is None:
                    best[tag] = r
                else:
                    for k in ("single", "vector"):
                        if r[k][0] > b[k][0]:
                            b[k] = r[k]
        for k in ("single", "vector"):
            o, n = best["old"][k], best["new"][k]
            label = k if k == "single" else f"x{a.robots}"
            print(f"{name:28s} {label:7s} {o[0]:9,.0f} {n[0]:9,.0f} {n[0] / o[0]:8.2f} {o[1]:11,.0f} {n[1]:11,.0f} "
                  f"{o[2]:8.1f} {n[2]:8.1f}")
        sys.stdout.flush()
    print("(packages: old " + best["old"]["package"] + ", new " + best["new"]["package"] + ")")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
