"""Old against new, side by side: the simulation speed of two checkouts of uwsnake in one run.

On a shared, loaded machine absolute wall times drift by factors of two within minutes; a ratio
measured by alternating the two versions is what can be compared. For each scenario, in each of
``--rounds`` rounds, a fresh process of the *base* checkout (``--base``: the ``src`` directory of
another checkout, put first on ``PYTHONPATH``, with a cache directory of its own) and one of the
checkout this script belongs to (the installed package) each warm up (compile or load the cache)
and time ``--repeat`` simulations; the best over all rounds is kept.

Printed per scenario: the real-time factor (simulated s per wall s, simulation alone, as
``bench_loops.py``) of both, their ratio (new / old: > 1 is faster), and the right-hand-side
evaluations of both (a change of the step sequence shows there).

Run:  python benchmarks/bench_side_by_side.py --base /path/to/main/src [--rounds 3] [--clock cpu] [NAME ...]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

DEFAULT = ["heading-experiment", "ilos-experiment-eel", "ilos-experiment-lateral", "obstacle-experiment-left",
           "obstacle-experiment-on-path", "obstacle-experiment-right", "speed-experiment", "vhc-experiment-eel",
           "vhc-experiment-lateral", "obstacle-on-path", "obstacle-left", "obstacle-right", "obstacles-several"]


def process_envs(base: str, base_cache: str | None) -> tuple[dict, dict]:
    """The environments of a worker process of the *base* checkout (its ``src`` first on
    ``PYTHONPATH``, a fused-loop cache of its own) and of this checkout (the installed package)."""
    base_env = dict(os.environ, PYTHONPATH=os.path.abspath(base),
                    UWSNAKE_CACHE_DIR=base_cache or os.path.join(os.path.dirname(os.path.abspath(base)), ".uwcache"))
    new_env = dict(os.environ)
    new_env.pop("PYTHONPATH", None)
    return base_env, new_env


def worker(name: str, repeat: int, clock: str = "wall") -> None:
    import time
    import uwsnake
    from uwsnake.scenarios import RunScenario, build_loop, load_scenario_data
    from uwsnake.sim import simulate
    _, data = load_scenario_data(name)
    sc = RunScenario.from_dict(data, name=name)
    loop = build_loop(sc)
    simulate(loop, sc.duration, output_step=sc.output_step, solver=sc.solver)          # warm-up
    now = time.process_time if clock == "cpu" else time.perf_counter
    wall, res = float("inf"), None
    for _ in range(repeat):
        t0 = now()
        res = simulate(loop, sc.duration, output_step=sc.output_step, solver=sc.solver)
        wall = min(wall, now() - t0)
    print(json.dumps({"wall": wall, "n_rhs": res.n_rhs, "duration": sc.duration, "status": res.status,
                      "package": os.path.dirname(uwsnake.__file__)}))


def run(variant_env: dict, name: str, repeat: int, clock: str = "wall") -> dict:
    out = subprocess.run([sys.executable, __file__, "--worker", name, "--repeat", str(repeat), "--clock", clock],
                         env=variant_env,
                         check=True, capture_output=True, text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("names", nargs="*")
    ap.add_argument("--base", help="src directory of the base checkout (e.g. a worktree of main)")
    ap.add_argument("--base-cache", default=None, help="UWSNAKE_CACHE_DIR of the base (default: <base>/../.uwcache)")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--clock", choices=("wall", "cpu"), default="wall",
                    help="time the simulations by the wall clock or by the process's CPU time (a loaded "
                         "machine: other processes' time does not count)")
    ap.add_argument("--worker", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        worker(args.worker, args.repeat, args.clock)
        return 0
    if not args.base:
        ap.error("--base is required")
    base_env, new_env = process_envs(args.base, args.base_cache)
    print(f"{'scenario':30s} {'RTF old':>8s} {'RTF new':>8s} {'new/old':>8s} {'rhs old':>9s} {'rhs new':>9s}")
    for name in args.names or DEFAULT:
        best = {"old": None, "new": None}
        for _ in range(args.rounds):
            for key, env in (("old", base_env), ("new", new_env)):
                r = run(env, name, args.repeat, args.clock)
                if best[key] is None or r["wall"] < best[key]["wall"]:
                    best[key] = r
        o, n = best["old"], best["new"]
        print(f"{name:30s} {o['duration'] / o['wall']:8.0f} {n['duration'] / n['wall']:8.0f} "
              f"{o['wall'] / n['wall']:8.2f} {o['n_rhs']:9d} {n['n_rhs']:9d}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
