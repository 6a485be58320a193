"""Record every built-in scenario's metrics as the regression baseline (``baseline.json``).

Run once before a redesign, with the code whose results are the reference::

    .venv/bin/python tests/regression/record_baseline.py [--jobs 2] [NAME ...]

``tests/regression/test_baseline.py`` re-runs the scenarios and compares every numeric metric
with this file, so a change that moves a result shows at once. Single-run scenarios record the
metrics of ``summary.json``; the two studies record their tables (the model-comparison speeds,
the averaging-study fits).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

HERE = Path(__file__).resolve().parent
BASELINE = HERE / "baseline.json"
#: the same runs with the solver tolerances divided by ten: their difference from the baseline
#: estimates each metric's solver error, from which the regression test takes its tolerance
TIGHT = HERE / "baseline_tight.json"
TIGHT_FACTOR = 0.1
#: the same runs with the tolerances multiplied by 1 + 1e-3: the same accuracy, another step
#: sequence; their difference from the baseline shows how much a metric moves with the step
#: sequence alone (a metric read at a threshold crossing, say), which the tight run can miss
NUDGED = HERE / "baseline_nudged.json"
NUDGE_FACTOR = 1.0 + 1e-3

#: metrics that measure the computer, not the physics
VOLATILE = {"wall_time_s", "rhs_evaluations"}


def numeric_metrics(metrics: dict) -> dict:
    """The metrics that are numbers or lists of numbers (finite or not), without volatile ones."""
    out = {}
    for k, v in metrics.items():
        if k in VOLATILE:
            continue
        if isinstance(v, bool):
            out[k] = v
        elif isinstance(v, (int, float)):
            out[k] = float(v)
        elif isinstance(v, (list, tuple)) and v and all(isinstance(e, (int, float)) and not isinstance(e, bool)
                                                        for e in v):
            out[k] = [float(e) for e in v]
    return out


def run_one(name: str, tight: bool = False, factor: float | None = None) -> tuple[str, dict]:
    from uwsnake.scenarios import RunScenario, load_scenario_data
    _, data = load_scenario_data(name)
    if tight or factor is not None:
        tighten(data, TIGHT_FACTOR if factor is None else factor)
    if "study" in data:
        return name, run_study(name, data)
    from uwsnake.runner import simulate_scenario
    sc = RunScenario.from_dict(data, name=name)
    out = simulate_scenario(sc)
    return name, {"kind": "run", "status": out.result.status, "t_end": float(out.result.t[-1]),
                  "metrics": numeric_metrics(out.metrics)}


def flatten(obj, prefix: str = "") -> dict:
    """Nested dicts and lists of a study summary as ``{"a.b.0": number}``."""
    out = {}
    if isinstance(obj, dict):
        for k, v in obj.items():
            out.update(flatten(v, f"{prefix}{k}."))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            out.update(flatten(v, f"{prefix}{i}."))
    elif isinstance(obj, (int, float)) and not isinstance(obj, bool):
        key = prefix[:-1]
        if not any(part in VOLATILE for part in key.split(".")):
            out[key] = float(obj)
    return out


def run_study(name: str, data: dict) -> dict:
    import tempfile
    from uwsnake.studies import run_study as _run
    with tempfile.TemporaryDirectory() as d:
        status = _run(data, Path(d), jobs=1)
        summary = json.loads((Path(d) / "summary.json").read_text())
    summary.pop("config", None)
    return {"kind": "study", "status": "ok" if status == 0 else "failed", "metrics": flatten(summary)}


def tighten(data: dict, factor: float = TIGHT_FACTOR) -> None:
    """Multiply the solver tolerances of a scenario (or of every run of a study) by ``factor``
    (by default divide them by ten)."""
    sol = data.setdefault("solver", {})
    for key in ("rtol", "atol"):
        sol[key] = float(sol.get(key, 1e-5)) * factor


def _run_tight(name: str) -> tuple[str, dict]:
    return run_one(name, tight=True)


def _run_nudged(name: str) -> tuple[str, dict]:
    return run_one(name, factor=NUDGE_FACTOR)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("names", nargs="*")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--tight", action="store_true", help="record baseline_tight.json (tolerances / 10)")
    ap.add_argument("--nudged", action="store_true",
                    help="record baseline_nudged.json (tolerances x (1 + 1e-3): another step sequence)")
    args = ap.parse_args(argv)
    from uwsnake.scenarios import builtin_scenarios
    names = args.names or list(builtin_scenarios())
    target = TIGHT if args.tight else NUDGED if args.nudged else BASELINE
    work = _run_tight if args.tight else _run_nudged if args.nudged else run_one
    base = json.loads(target.read_text()) if target.exists() else {}
    with ProcessPoolExecutor(args.jobs) as pool:
        for name, rec in pool.map(work, names):
            base[name] = rec
            print(name, rec.get("status", "study"), flush=True)
            target.write_text(json.dumps(base, indent=1, sort_keys=True, allow_nan=True) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
