"""Old against new, side by side: what sharing the torque-free terms of (2.18) between the complex
plant and the joint law (2.46) gains (docs/kernels.md, "Shared terms"; issues 11, 13).

For each round, a fresh process of the *base* checkout (``--base``: the ``src`` directory of
another checkout, first on ``PYTHONPATH``, with a cache directory of its own) and one of this
checkout alternate; the best over the rounds is kept. Printed:

* per loop (``case2-complex-lateral-undulation``, ``showcase``, ``ilos-complex-lateral``,
  ``adaptive-ilos-complex``): the fused ``rhs`` in thread CPU time per call (called 50,000 times
  from compiled code at a mid-run state, best of 5), the real-time factor of ``simulate``
  (simulated s per wall s, and per CPU s of the process, best of ``--repeat``; under load the wall
  figure mostly measures the other processes), the process CPU time of ``simulate`` per evaluation,
  and the evaluation counts (equal counts: the same step sequence);
* the complex Chapter 2 rows of ``bench_batch.py`` (B robots of 20 s, phase shifts 30-60°,
  ``FusedLoop.simulate_batch`` on all cores, the parameter vectors built inside the timing as
  ``bench_batch.py`` does): robot-s per wall s, and robot-s per CPU s of the process (less
  sensitive to other processes on a shared machine).

Run:  python benchmarks/bench_shared_terms.py --base /work/main/src [--rounds 3] [--sizes 10 100 1000]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

LOOPS = ["case2-complex-lateral-undulation", "showcase", "ilos-complex-lateral", "adaptive-ilos-complex"]
BATCH = "case2-complex-lateral-undulation"


def worker_loop(name: str, repeat: int) -> dict:
    import numpy as np
    from uwsnake.scenarios import RunScenario, build_loop, load_scenario_data
    from uwsnake.sim import simulate
    from uwsnake.sim.fuse import fuse
    from uwsnake.sim.kernel import njit

    @njit(cache=False)          # it takes a function argument: not cached across processes
    def rep_rhs(rhs, n, t, x, z, p, ext, s, g, dx):
        acc = 0.0
        for k in range(n):
            rhs(t + 1e-6 * k, x, z, p, ext, s, g, dx)
            acc += dx[0]
        return acc

    sc = RunScenario.from_dict(load_scenario_data(name)[1], name=name)
    loop = build_loop(sc)
    f = fuse(loop)
    res = simulate(loop, sc.duration, output_step=sc.output_step, solver=sc.solver)          # warm-up
    i = len(res.t) // 2
    x = np.ascontiguousarray(res.states[i])
    z = np.ascontiguousarray(res.discrete[i]) if res.discrete is not None and res.discrete.size else \
        np.array(loop.initial_discrete_state(), dtype=float)
    dx = np.empty(x.size)
    m = f.module
    rep_rhs(m.rhs, 10, float(res.t[i]), x, z, f.params, f._ext, f._s, f._g, dx)
    n_calls = 50_000
    cpu = float("inf")
    for _ in range(5):
        t0 = time.thread_time()
        rep_rhs(m.rhs, n_calls, float(res.t[i]), x, z, f.params, f._ext, f._s, f._g, dx)
        cpu = min(cpu, time.thread_time() - t0)
    wall = sim_cpu = float("inf")
    for _ in range(repeat):
        c0, t0 = time.process_time(), time.perf_counter()
        res = simulate(loop, sc.duration, output_step=sc.output_step, solver=sc.solver)
        wall = min(wall, time.perf_counter() - t0)
        sim_cpu = min(sim_cpu, time.process_time() - c0)
    return {"rhs_us": 1e6 * cpu / n_calls, "wall": wall, "cpu": sim_cpu, "duration": sc.duration,
            "n_rhs": res.n_rhs, "status": res.status}


def worker_batch(sizes) -> dict:
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    import bench_batch as bb                       # its cells and its timed call, in this version
    out = {}
    bb.batch_run(bb.loops(BATCH, 2))               # warm-up (compile or load the cache)
    import numpy as np
    from uwsnake.sim.fuse import fuse
    for n in sizes:
        cells = bb.loops(BATCH, n)
        c0, t0 = time.process_time(), time.perf_counter()
        res = bb.batch_run(cells)                  # as bench_batch.py times it (p of every robot included)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        assert all(r.ok for r in res), [r.message for r in res if not r.ok][:1]
        t1 = time.perf_counter()
        P = np.stack([fuse(l).params for _, l in cells])       # the old way of building p: fuse every loop
        t_fuse_all = time.perf_counter() - t1
        t1 = time.perf_counter()
        P = np.stack([bb.parameter_vector(l) for _, l in cells])
        t_pv = time.perf_counter() - t1
        f = fuse(cells[0][1])
        sc0 = cells[0][0]
        X0 = np.stack([l.initial_state() for _, l in cells])
        Z0 = np.stack([l.initial_discrete_state() for _, l in cells]).reshape(n, -1)
        c1, t1 = time.process_time(), time.perf_counter()
        f.simulate_batch(P, X0, Z0, sc0.duration, output_step=sc0.output_step, solver=sc0.solver)
        wall_sim, cpu_sim = time.perf_counter() - t1, time.process_time() - c1
        robot_s = n * bb.DURATION[BATCH]
        out[str(n)] = {"wall_rate": robot_s / wall, "cpu_rate": robot_s / cpu, "n_rhs": sum(r.n_rhs for r in res),
                       "sim_wall_rate": robot_s / wall_sim, "sim_cpu_rate": robot_s / cpu_sim,
                       "fuse_ms": 1e3 * t_fuse_all / n, "p_ms": 1e3 * t_pv / n}
    return out


def run(env: dict, args: list[str]) -> dict:
    out = subprocess.run([sys.executable, __file__, *args], env=env, check=True, capture_output=True, text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", help="src directory of the base checkout")
    ap.add_argument("--base-cache", default=None, help="UWSNAKE_CACHE_DIR of the base (default: <base>/../.uwcache)")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--sizes", type=int, nargs="*", default=[10, 100, 1000])
    ap.add_argument("--loops", nargs="*", default=LOOPS)
    ap.add_argument("--worker-loop", help=argparse.SUPPRESS)
    ap.add_argument("--worker-batch", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker_loop:
        import uwsnake
        print(json.dumps({**worker_loop(args.worker_loop, args.repeat), "package": os.path.dirname(uwsnake.__file__)}))
        return 0
    if args.worker_batch:
        print(json.dumps(worker_batch(args.sizes)))
        return 0
    if not args.base:
        ap.error("--base is required")
    from bench_side_by_side import process_envs
    base_env, new_env = process_envs(args.base, args.base_cache)
    envs = (("old", base_env), ("new", new_env))
    print(f"{os.cpu_count()} CPUs, load {os.getloadavg()[0]:.1f}; best of {args.rounds} interleaved rounds")
    print("rhs us: the fused rhs, thread CPU us per call; RTF: simulated s per wall s of simulate(); per CPU-s: per")
    print("process CPU s (the run's thread and the watcher); us/rhs: process CPU us of simulate() per evaluation")
    print(f"{'loop':34s} {'rhs us old':>10s} {'new':>7s} {'ratio':>6s} {'RTF old':>8s} {'new':>7s} {'ratio':>6s} "
          f"{'CPU-s old':>8s} {'new':>7s} {'ratio':>6s} {'us/rhs old':>10s} {'new':>6s} {'rhs old':>8s} {'new':>8s}")
    for name in args.loops:
        best: dict[str, dict] = {}
        for _ in range(args.rounds):
            for key, env in envs:
                r = run(env, ["--worker-loop", name, "--repeat", str(args.repeat)])
                b = best.setdefault(key, dict(r))
                b["rhs_us"] = min(b["rhs_us"], r["rhs_us"])
                b["wall"] = min(b["wall"], r["wall"])
                b["cpu"] = min(b["cpu"], r["cpu"])
        o, n = best["old"], best["new"]
        rtf_o, rtf_n = o["duration"] / o["wall"], n["duration"] / n["wall"]
        cpu_o, cpu_n = o["duration"] / o["cpu"], n["duration"] / n["cpu"]
        print(f"{name:34s} {o['rhs_us']:10.3f} {n['rhs_us']:7.3f} {o['rhs_us'] / n['rhs_us']:6.2f} "
              f"{rtf_o:8.0f} {rtf_n:7.0f} {rtf_n / rtf_o:6.2f} {cpu_o:8.0f} {cpu_n:7.0f} {cpu_n / cpu_o:6.2f} "
              f"{1e6 * o['cpu'] / o['n_rhs']:10.2f} {1e6 * n['cpu'] / n['n_rhs']:6.2f} {o['n_rhs']:8d} "
              f"{n['n_rhs']:8d}", flush=True)
    if args.sizes:
        best_b: dict[str, dict] = {}
        for _ in range(args.rounds):
            for key, env in envs:
                r = run(env, ["--worker-batch", "--sizes", *map(str, args.sizes)])
                for size, v in r.items():
                    b = best_b.setdefault(key, {}).setdefault(size, dict(v))
                    for q in ("wall_rate", "cpu_rate", "sim_wall_rate", "sim_cpu_rate"):
                        b[q] = max(b[q], v[q])
                    for q in ("fuse_ms", "p_ms"):
                        b[q] = min(b[q], v[q])
        print(f"\n{BATCH}, batched (robot-s per s; higher is better). 'bench_batch': its batch_run (the")
        print("robots' p built inside the timing: old fuse(loop).params, new parameter_vector(loop)); 'simulate_batch':")
        print("the compiled batch alone; 'p ms': per robot, fuse(loop).params / parameter_vector(loop) (new only)")
        print(f"{'B':>5s} {'bench_batch wall old':>20s} {'new':>7s} {'ratio':>6s} {'per CPU-s old':>13s} {'new':>7s} "
              f"{'ratio':>6s} {'simulate_batch wall old':>23s} {'new':>7s} {'ratio':>6s} {'per CPU-s old':>13s} "
              f"{'new':>7s} {'ratio':>6s} {'p ms fuse':>9s} {'p_vector':>8s} {'rhs old':>9s} {'new':>9s}")
        for size in map(str, args.sizes):
            o, n = best_b["old"][size], best_b["new"][size]
            print(f"{size:>5s} {o['wall_rate']:20.0f} {n['wall_rate']:7.0f} {n['wall_rate'] / o['wall_rate']:6.2f} "
                  f"{o['cpu_rate']:13.0f} {n['cpu_rate']:7.0f} {n['cpu_rate'] / o['cpu_rate']:6.2f} "
                  f"{o['sim_wall_rate']:23.0f} {n['sim_wall_rate']:7.0f} {n['sim_wall_rate'] / o['sim_wall_rate']:6.2f} "
                  f"{o['sim_cpu_rate']:13.0f} {n['sim_cpu_rate']:7.0f} {n['sim_cpu_rate'] / o['sim_cpu_rate']:6.2f} "
                  f"{n['fuse_ms']:9.3f} {n['p_ms']:8.3f} {o['n_rhs']:9d} {n['n_rhs']:9d}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
