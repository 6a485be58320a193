"""Every built-in scenario against the regression baseline recorded before the compiled-loop redesign.

``baseline.json`` holds the metrics of every built-in scenario (and the tables of the two studies)
as the code gave them before the redesign of issue 11; ``baseline_tight.json`` the same runs
with the solver tolerances divided by ten (see ``record_baseline.py``). Their difference
estimates the solver error of each metric. A metric passes when it is within ten times that
estimate, and never tighter than the solver's own tolerances (rtol = atol = 1e-5: 1e-5 of the
value plus 1e-5): what a correct reimplementation at the same tolerances — another step sequence,
another method for the stiff loops — can be held to. A change that moves a result by more shows
here at once. Scenarios added after the redesign (``los-straight-line``) were recorded when they
were added.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from .record_baseline import BASELINE, NUDGED, TIGHT, run_one

BASE = json.loads(BASELINE.read_text())
TIGHT_BASE = json.loads(TIGHT.read_text()) if TIGHT.exists() else {}
NUDGED_BASE = json.loads(NUDGED.read_text()) if NUDGED.exists() else {}
SAFETY = 10.0
RTOL = 1e-5
ATOL = 1e-5


def _pairs(a, b):
    if isinstance(a, list):
        for i, (x, y) in enumerate(zip(a, b)):
            yield i, x, y
    else:
        yield None, a, b


def _estimate(table: dict, name: str, key: str, index, value: float) -> float:
    """|other run − baseline| of one metric, 0 when that run gives no estimate."""
    entry = table.get(name, {})
    # a run that did not finish gives no error estimate (setbased-vhc's tight run did, until the fix in docs/reliability.md)
    other = entry.get("metrics", {}).get(key) if entry.get("status", "ok") == "ok" else None
    if other is not None and (index is None or index < len(other)):
        t = other[index] if index is not None else other
        if isinstance(t, (int, float)) and math.isfinite(t) and math.isfinite(value):
            return abs(t - value)
    return 0.0


def tolerance(name: str, key: str, index, value: float) -> float:
    err = max(_estimate(TIGHT_BASE, name, key, index, value), _estimate(NUDGED_BASE, name, key, index, value))
    return max(SAFETY * err, RTOL * abs(value) + ATOL)


def compare(name: str, got: dict) -> list[str]:
    ref = BASE[name]
    problems = []
    if got.get("status") != ref.get("status"):
        problems.append(f"status {got.get('status')} != {ref.get('status')}")
    for key, want in ref["metrics"].items():
        if key not in got["metrics"]:
            problems.append(f"{key}: missing")
            continue
        have = got["metrics"][key]
        if isinstance(want, list) and (not isinstance(have, list) or len(have) != len(want)):
            problems.append(f"{key}: {have!r} != {want!r}")
            continue
        for i, w, h in _pairs(want, have):
            label = key if i is None else f"{key}[{i}]"
            if isinstance(w, bool) or isinstance(h, bool):
                if w != h:
                    problems.append(f"{label}: {h} != {w}")
                continue
            if isinstance(w, float) and math.isnan(w):
                if not (isinstance(h, float) and math.isnan(h)):
                    problems.append(f"{label}: {h} != nan")
                continue
            tol = tolerance(name, key, i, w)
            if not abs(h - w) <= tol:
                problems.append(f"{label}: {h!r} != {w!r} (|diff| {abs(h - w):.3g} > tol {tol:.3g})")
    return problems


@pytest.mark.parametrize("name", sorted(BASE))
def test_builtin_scenario_matches_baseline(name):
    _, got = run_one(name)
    problems = compare(name, got)
    assert not problems, f"{name}: " + "; ".join(problems[:12])
