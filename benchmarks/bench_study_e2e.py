"""The model-comparison study end to end (issue 13: target <= 10 s including start-up), old against
new, side by side.

Each round runs, alternately, the command of the *base* checkout (``--base``: the ``src`` directory
of another checkout, first on ``PYTHONPATH``, with a fused-loop cache of its own) and of this
checkout, as a user would: ``python -m uwsnake.cli --quiet run model-comparison --out NEW_DIR --jobs 2``,
a fresh process and a fresh output directory every time, timed from the start of the process to
its end (start-up, imports, cache loading, the 56 simulations, tables, figures, summary). The first
round of each only warms the caches (not counted). Printed: every timing, the best and the median
of each, and the ratio old / new (> 1: the new one is faster). On a loaded machine only the ratio
means something.

Run:  python benchmarks/bench_study_e2e.py --base /path/to/main/src [--rounds 4] [--study model-comparison]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def _run(src: str | None, cache: str, study: str, out: Path, jobs: int) -> float:
    env = dict(os.environ, UWSNAKE_CACHE_DIR=cache)
    if src is not None:
        env["PYTHONPATH"] = src + os.pathsep + env.get("PYTHONPATH", "")
    cmd = [sys.executable, "-c", "import sys; from uwsnake.cli import main; sys.exit(main())", "--quiet", "run",
           study, "--out", str(out), "--jobs", str(jobs)]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed ({proc.returncode}): {proc.stderr.strip()[-500:]}")
    return wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", required=True, help="src directory of the old checkout")
    ap.add_argument("--rounds", type=int, default=4, help="timed rounds (after one warm-up round)")
    ap.add_argument("--study", default="model-comparison")
    ap.add_argument("--jobs", type=int, default=2)
    args = ap.parse_args()
    here = Path(__file__).resolve().parents[1]
    base_cache = os.environ.get("UWSNAKE_BASE_CACHE_DIR", str(here / ".uwcache-base"))
    new_cache = os.environ.get("UWSNAKE_CACHE_DIR", str(here / ".uwcache"))
    times: dict[str, list[float]] = {"old": [], "new": []}
    with tempfile.TemporaryDirectory(prefix="uwsnake-e2e-") as tmp:
        for r in range(args.rounds + 1):
            for label, src, cache in (("old", args.base, base_cache), ("new", None, new_cache)):
                wall = _run(src, cache, args.study, Path(tmp) / f"{label}-{r}", args.jobs)
                if r > 0:
                    times[label].append(wall)
                print(f"round {r}{' (warm-up)' if r == 0 else ''}: {label} {wall:.2f} s", flush=True)
    load = os.getloadavg()[0]
    for label in ("old", "new"):
        t = times[label]
        print(f"{label}: best {min(t):.2f} s, median {statistics.median(t):.2f} s over {len(t)} rounds")
    ratios = [o / n for o, n in zip(times["old"], times["new"])]
    print(f"ratio old/new per round: {', '.join(f'{x:.2f}' for x in ratios)}; best-to-best "
          f"{min(times['old']) / min(times['new']):.2f}, median {statistics.median(ratios):.2f} "
          f"(load average {load:.1f} on {os.cpu_count()} cores)")


if __name__ == "__main__":
    main()
