"""``uwsnake sweep``: run a scenario over a grid of one or two scenario keys and tabulate metrics.

Each grid point is the scenario with ``--set KEY=VALUE`` overrides, validated like any run, so
every key of a scenario file can be swept (``gait.frequency_deg_s``, ``current.velocity`` is not
a scalar and cannot, ``guidance.lookahead``, ``robot.n_links``, …).
"""

from __future__ import annotations

import copy
import csv
from pathlib import Path
from typing import Any, Mapping


import numpy as np

from .io import atomic_path, write_summary
from .scenarios.reader import ScenarioError, apply_override, parse_grid
from .scenarios.run import RunScenario

__all__ = ["parse_sweep", "run_sweep", "grid_dataset", "plot_sweep", "check_metric_name", "sweep_points"]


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


def check_metric_name(metric: str, signals=None) -> str:
    """``metric`` if it names a metric a run can report: a name of :data:`~uwsnake.metrics.METRIC_UNITS`,
    or a summary (``mean_X``, ``X_rms``, ``X_final``, …) of a signal ``X`` of ``signals`` (the
    scenario's logged names; without them, of a signal with a known unit). Else
    :class:`ScenarioError` listing the common metrics. Checked before the sweep runs, so a typo
    costs no simulation."""
    from .metrics import _METRIC_SUFFIXES, METRIC_UNITS, metric_unit
    if metric in METRIC_UNITS:
        return metric
    if signals is None:
        if metric_unit(metric):
            return metric
    else:
        stems = [metric[5:]] if metric.startswith("mean_") else []
        stem = metric
        for _ in range(3):
            for suf in _METRIC_SUFFIXES:
                if stem.endswith(suf) and len(stem) > len(suf):
                    stem = stem[: -len(suf)]
                    stems.append(stem)
                    break
        if metric.endswith(("_deg", "_time", "_times", "_ratio", "_fraction")) or any(s in signals for s in stems):
            return metric
    import difflib
    hint = difflib.get_close_matches(metric, list(METRIC_UNITS), n=1)
    extra = f" (did you mean {hint[0]!r}?)" if hint else ""
    raise ScenarioError(f"--metric {metric!r}: not a metric{extra}; metrics: {', '.join(METRIC_UNITS)}, and "
                        "summaries of logged signals such as path_error_rms or cross_track_error_rms")


def sweep_points(params: list[tuple[str, list[Any]]]) -> list[list[tuple[str, Any]]]:
    """The grid of one or two swept keys, as lists of (key, value), first key outermost."""
    grid = [[(params[0][0], v)] for v in params[0][1]]
    if len(params) == 2:
        grid = [g + [(params[1][0], w)] for g in grid for w in params[1][1]]
    return grid


def _point(data: Mapping[str, Any], name: str, sets: list[tuple[str, Any]]) -> RunScenario:
    d = copy.deepcopy(dict(data))
    for key, value in sets:
        apply_override(d, key.split("."), value)
    return RunScenario.from_dict(d, name=name)


def run_sweep(data: Mapping[str, Any], name: str, params: list[tuple[str, list[Any]]], out_dir: Path, *,
              metric: str = "mean_speed", jobs: int = 1) -> int:
    """Run the grid in batched compiled calls by chunks (:func:`uwsnake.engine.run_dataset`: the
    scheduler in force; every finished chunk is kept in ``out_dir/chunks`` so that running the
    same command again resumes), then write sweep.csv, sweep.nc (every metric on the grid of the
    swept keys), sweep.png and summary.json. Returns the exit status. ``jobs`` is kept for the
    command line; the batch uses every core."""
    from .engine import RESULT_VARS, run_dataset
    if not 1 <= len(params) <= 2:
        raise ScenarioError("--param: give one or two parameters to sweep")
    grid = sweep_points(params)
    scenarios = [_point(data, name, g) for g in grid]                   # validates every point first
    from .engine import clear_batch_outputs, interrupted_summary
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    clear_batch_outputs(out_dir, ["sweep.csv", "sweep.nc", "sweep.png"])
    with interrupted_summary(out_dir, scenario=name, total=len(scenarios), store=out_dir / "chunks",
                             config={"parameters": [{"key": k, "values": v} for k, v in params]}):
        ds = run_dataset(scenarios, store=out_dir / "chunks", signals=[], labels=[dict(g) for g in grid],
                         desc=f"{name}: sweep")
    metric_names = [v for v in ds.data_vars if ds[v].dims == ("run",) and v not in RESULT_VARS]
    rows = []
    for r, g in enumerate(grid):
        row = {k: v for k, v in g}
        row["status"] = str(ds["status"].values[r])
        row.update({m: float(ds[m].values[r]) for m in metric_names if np.isfinite(ds[m].values[r])})
        rows.append(row)
    warnings = []
    if metric not in metric_names:            # the runs are kept: plot mean_speed instead, and say so
        warnings.append(f"--metric {metric!r}: not a metric of this scenario, mean_speed plotted instead; "
                        f"available: {', '.join(metric_names)}")
        metric = "mean_speed"
    keys = list(dict.fromkeys(k for r in rows for k in r))
    with atomic_path(out_dir / "sweep.csv") as tmp, open(tmp, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        for r in rows:
            w.writerow(r)
    grid_ds = grid_dataset(ds.drop_vars(["cell_hash"] + [v for v in ds.data_vars if "time" in ds[v].dims]), params)
    with atomic_path(out_dir / "sweep.nc") as tmp:
        grid_ds.to_netcdf(tmp, engine="scipy")
    _figure(out_dir / "sweep.png", grid_ds, metric, name)
    failed = [r for r in rows if r["status"] != "ok"]
    write_summary(out_dir, scenario=name, status="failed" if failed else "ok",
                  message="; ".join(f"{[(k, r[k]) for k, _ in params]}: failed" for r in failed),
                  metrics={"metric": metric, "rows": rows, "reused_cells": int(ds.attrs.get("reused_cells", 0))},
                  config={"parameters": [{"key": k, "values": v} for k, v in params],
                          "scheduler": ds.attrs.get("scheduler", "threads")},
                  extra={"files": ["sweep.csv", "sweep.nc", "sweep.png"], "warnings": warnings})
    return 1 if failed else 0


def grid_dataset(ds, params: list[tuple[str, list[Any]]]):
    """A batch Dataset (dimension ``run``) reshaped onto the grid of the swept keys: one dimension
    per key (named by the dotted key, its values as coordinate), every metric a variable on it."""
    import numpy as np
    keep = [v for v in ds.data_vars if ds[v].dims == ("run",) and v != "cell_hash"]
    shape = tuple(len(v) for _, v in params)
    coords = {}
    for k, values in params:
        numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values)
        coords[k] = np.asarray(values, dtype=float) if numeric else np.asarray([repr(v) if not isinstance(v, str)
                                                                                 else v for v in values], dtype=object)
    import xarray as xr
    out = xr.Dataset({v: (tuple(k for k, _ in params), ds[v].values.reshape(shape), ds[v].attrs) for v in keep},
                     coords=coords)
    out.attrs.update(ds.attrs)
    return out


def plot_sweep(path: Path, metric: str, out: Path | None = None) -> Path:
    """Plot ``metric`` from a sweep.nc (or gait_map.nc) written earlier, without re-running: ``out``
    (default beside the file, ``<metric>.png``)."""
    import xarray as xr
    path = Path(path)
    if not path.is_file():
        raise ScenarioError(f"file = {str(path)!r}: no such sweep file")
    try:
        with xr.open_dataset(path, engine="scipy", decode_times=False, decode_timedelta=False) as f:
            ds = f.load()
    except (OSError, ValueError, TypeError) as exc:
        raise ScenarioError(f"file = {str(path)!r}: not a sweep file written by uwsnake ({exc})") from None
    if metric not in ds.data_vars:
        raise ScenarioError(f"--metric {metric!r}: not in {path.name}; available: {', '.join(map(str, ds.data_vars))}")
    out = Path(out) if out is not None else path.with_name(f"{metric}.png")
    _figure(out, ds, metric, str(ds.attrs.get("scenario", path.stem)))
    return out


def _figure(path: Path, ds, metric: str, name: str) -> None:
    """``metric`` over the first swept key (one line per value of the second, if any)."""
    import numpy as np
    from matplotlib.figure import Figure

    from .plotting import save_figure
    fig = Figure(figsize=(6.4, 4.4), layout="constrained")
    ax = fig.add_subplot()
    dims = list(ds[metric].dims)
    k0 = dims[0]
    x = ds[k0].values
    numeric = np.issubdtype(x.dtype, np.number)
    xs = x if numeric else np.arange(len(x))
    if len(dims) == 1:
        ax.plot(xs, ds[metric].values, "o-")
    else:
        k1 = dims[1]
        for j, v1 in enumerate(ds[k1].values):
            ax.plot(xs, ds[metric].values[:, j], "o-", label=f"{k1} = {v1}")
        ax.legend(fontsize=8)
    if not numeric:
        ax.set_xticks(xs, [str(v) for v in x])
    ax.set_xlabel(k0)
    unit = ds[metric].attrs.get("units", "")
    ax.set_ylabel(f"{metric} [{unit}]" if unit else metric)
    ax.grid(alpha=0.3)
    ax.set_title(f"{name}: {metric}")
    save_figure(fig, path)
