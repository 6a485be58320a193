"""``uwsnake sweep``: run a scenario over a grid of one or two scenario keys and tabulate metrics.

Each grid point is the scenario with ``--set KEY=VALUE`` overrides, validated like any run, so
every key of a scenario file can be swept (``gait.frequency_deg_s``, ``current.velocity`` is not
a scalar and cannot, ``guidance.lookahead``, ``robot.n_links``, …).
"""

from __future__ import annotations

import copy
import csv
import math
from pathlib import Path
from typing import Any, Mapping


from .io import write_summary
from .parallel import counter, parallel_map
from .scenarios.reader import ScenarioError, apply_override, parse_grid
from .scenarios.run import RunScenario

__all__ = ["parse_sweep", "run_sweep"]


def parse_sweep(text: str) -> tuple[str, list[Any]]:
    """``KEY=START:STOP:N`` (N evenly spaced numbers) or ``KEY=v1,v2,...`` (TOML values)."""
    import tomllib
    if "=" not in text:
        raise ScenarioError(f"--param {text!r}: must look like KEY=START:STOP:N or KEY=v1,v2,...")
    key, spec = (s.strip() for s in text.split("=", 1))
    if not key:
        raise ScenarioError(f"--param {text!r}: the key must be a dotted scenario key such as gait.frequency_deg_s")
    try:
        values = parse_grid(spec, lambda v: tomllib.loads(f"v = {v}")["v"])
    except (ValueError, tomllib.TOMLDecodeError):
        raise ScenarioError(f"--param {text!r}: values must be START:STOP:N (N >= 2) or a comma list of TOML "
                            "values") from None
    return key, values


def _point(data: Mapping[str, Any], name: str, sets: list[tuple[str, Any]]) -> RunScenario:
    d = copy.deepcopy(dict(data))
    for key, value in sets:
        apply_override(d, key.split("."), value)
    return RunScenario.from_dict(d, name=name)


def _run(args) -> dict[str, Any]:
    from .runner import simulate_scenario
    sc, sets = args
    out = simulate_scenario(sc, block_outputs=True)
    row = {k: v for k, v in sets}
    row["status"] = out.result.status
    row.update({k: v for k, v in out.metrics.items() if isinstance(v, (int, float)) and not isinstance(v, bool)})
    return row


def run_sweep(data: Mapping[str, Any], name: str, params: list[tuple[str, list[Any]]], out_dir: Path, *,
              metric: str = "mean_speed", jobs: int = 1) -> int:
    """Run the grid, write sweep.csv, sweep.png and summary.json. Returns the exit status."""
    if not 1 <= len(params) <= 2:
        raise ScenarioError("--param: give one or two parameters to sweep")
    grid = [[(params[0][0], v)] for v in params[0][1]]
    if len(params) == 2:
        grid = [g + [(params[1][0], w)] for g in grid for w in params[1][1]]
    scenarios = [(_point(data, name, g), g) for g in grid]            # validates every point first
    rows = parallel_map(_run, scenarios, jobs=jobs, on_result=counter("sweep"))
    if metric not in rows[0]:
        raise ScenarioError(f"--metric {metric!r}: not a metric of this scenario; available: "
                            f"{', '.join(k for k in rows[0] if k not in dict(grid[0]) and k != 'status')}")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    keys = list(dict.fromkeys(k for r in rows for k in r))
    with open(out_dir / "sweep.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        for r in rows:
            w.writerow(r)
    _figure(out_dir / "sweep.png", params, rows, metric, name)
    failed = [r for r in rows if r["status"] != "ok"]
    write_summary(out_dir, scenario=name, status="failed" if failed else "ok",
                  message="; ".join(f"{[(k, r[k]) for k, _ in params]}: failed" for r in failed),
                  metrics={"metric": metric, "rows": rows},
                  config={"parameters": [{"key": k, "values": v} for k, v in params]},
                  extra={"files": ["sweep.csv", "sweep.png"]})
    return 1 if failed else 0


def _figure(path: Path, params, rows, metric: str, name: str) -> None:
    from matplotlib.figure import Figure

    from .plotting import save_figure
    fig = Figure(figsize=(6.4, 4.4), layout="constrained")
    ax = fig.add_subplot()
    k0 = params[0][0]
    numeric = all(isinstance(v, (int, float)) for v in params[0][1])
    if len(params) == 1:
        xs = [r[k0] for r in rows] if numeric else list(range(len(rows)))
        ax.plot(xs, [r.get(metric, math.nan) for r in rows], "o-")
        if not numeric:
            ax.set_xticks(xs, [str(r[k0]) for r in rows])
        ax.set_xlabel(k0)
    else:
        k1 = params[1][0]
        for v1 in params[1][1]:
            sel = [r for r in rows if r[k1] == v1]
            ax.plot([r[k0] for r in sel], [r.get(metric, math.nan) for r in sel], "o-", label=f"{k1} = {v1}")
        ax.legend(fontsize=8)
        ax.set_xlabel(k0)
    ax.set_ylabel(metric)
    ax.grid(alpha=0.3)
    ax.set_title(f"{name}: {metric}")
    save_figure(fig, path)
