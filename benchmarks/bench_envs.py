"""Environment steps per wall second and per CPU second: every uwsnake environment (Swim-v0 with
both action modes, PathFollowing-v0 with both action modes, ObstacleAvoidance-v0; complex model,
0.1 s control period) alone and as a 64-robot vector env, beside Gymnasium's MuJoCo Swimmer-v5
measured in the same run (issue 14).

Targets (2-core machine): single env >= 5,000 steps/s, vector env with 64 robots >= 50,000 steps/s.
Wall times on a shared machine are noisy; the ratios to Swimmer-v5 are measured side by side.
Swimmer-v5 is measured only if ``mujoco`` is installed (``pip install mujoco imageio``).

Run:  python benchmarks/bench_envs.py [--steps 2000] [--robots 64]
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np


def _rate(step, reset, n: int) -> tuple[float, float]:
    """Steps per wall second, and per CPU second of this process (all its threads): on a shared
    machine the second is what one idle core would do."""
    reset()
    for _ in range(20):                     # warm-up
        step()
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(n):
        step()
    return n / (time.perf_counter() - t0), n / max(time.process_time() - c0, 1e-9)


def single(env_id: str, n: int, **kw) -> tuple[float, float]:
    import gymnasium as gym
    env = gym.make(env_id, **kw)
    rng = np.random.default_rng(0)
    state = {"done": False}

    def step():
        _, _, term, trunc, _ = env.step(0.3 * rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))
        if term or trunc:
            env.reset()
    return _rate(step, lambda: env.reset(seed=0), n)


def vector(env_id: str, robots: int, n: int, mode: str, **kw) -> tuple[float, float]:
    import gymnasium as gym
    vec = gym.make_vec(env_id, num_envs=robots, vectorization_mode=mode, **kw)
    rng = np.random.default_rng(0)

    def step():
        vec.step(0.3 * rng.uniform(-1, 1, vec.action_space.shape).astype(np.float32))
    wall, cpu = _rate(step, lambda: vec.reset(seed=0), n)
    vec.close()
    return wall * robots, cpu * robots


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=2000, help="single-env steps measured")
    ap.add_argument("--robots", type=int, default=64)
    args = ap.parse_args()
    import uwsnake.envs  # noqa: F401
    print(f"machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f}")
    rows = []
    configs = [("uwsnake/Swim-v0", {"action": "torque"}), ("uwsnake/Swim-v0", {"action": "offsets"}),
               ("uwsnake/PathFollowing-v0", {"action": "offset_frequency"}),
               ("uwsnake/PathFollowing-v0", {"action": "heading_speed"}),
               ("uwsnake/ObstacleAvoidance-v0", {"action": "offset_frequency"})]
    for env_id, kw in configs:
        s = single(env_id, args.steps, **kw)
        v = vector(env_id, args.robots, max(20, args.steps // args.robots), "vector_entry_point", **kw)
        rows.append((f"{env_id.removeprefix('uwsnake/')} complex, action={kw['action']}, dt 0.1 s", s, v))
    n_ours = len(rows)
    try:
        import mujoco  # noqa: F401
        s = single("Swimmer-v5", args.steps)
        v = vector("Swimmer-v5", args.robots, max(20, args.steps // args.robots), "sync")
        rows.append(("Swimmer-v5 (MuJoCo, dt 0.04 s, SyncVectorEnv)", s, v))
        anchor = rows[-1]
    except Exception as exc:               # not installed here
        anchor = None
        print(f"MuJoCo Swimmer-v5 not measured: {type(exc).__name__}: {exc}")
    cores = os.cpu_count() or 1
    print(f"{'environment':64s} {'single steps/s':>15s} {'(per CPU s)':>12s} {f'vector x{args.robots}':>12s} "
          f"{'(per CPU s)':>12s}")
    for name, s, v in rows:
        print(f"{name:64s} {s[0]:15,.0f} {s[1]:12,.0f} {v[0]:12,.0f} {v[1]:12,.0f}")
    print(f"(per CPU s: steps per CPU second of this process, i.e. what one idle core does; the vector env "
          f"runs one thread per core, so an idle {cores}-core machine does about {cores}x that)")
    for name, s, v in rows[:n_ours]:
        line = (f"{name}: single {s[0]:,.0f}/s wall ({'meets' if s[0] >= 5000 else 'misses'} 5,000), "
                f"{s[1]:,.0f}/CPU s ({'meets' if s[1] >= 5000 else 'misses'} 5,000 per core); "
                f"vector {v[0]:,.0f}/s wall, ~{cores * v[1]:,.0f}/s on {cores} idle cores "
                f"({'meets' if cores * v[1] >= 50000 else 'misses'} 50,000)")
        if anchor is not None:
            line += f"; vs Swimmer-v5 in this run: single x{s[0] / anchor[1][0]:.2f}, vector x{v[0] / anchor[2][0]:.2f}"
        print(line)


if __name__ == "__main__":
    main()
