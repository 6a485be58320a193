"""Writing results to disk: ``summary.json`` and ``timeseries.csv``."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from .sim.simulate import Result

__all__ = ["write_summary", "write_timeseries", "timeseries_columns", "jsonable"]

#: Signals left out of timeseries.csv by default (they stay in the Result).
_SKIP_PREFIXES = ("link_x_", "link_y_", "dphi_ref_", "ddphi_ref_", "phi_dot_")


def jsonable(obj: Any) -> Any:
    """Plain JSON types; non-finite floats become None."""
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj


def write_summary(out_dir: Path, *, scenario: str, status: str, message: str, metrics: dict[str, Any],
                  config: dict[str, Any], extra: dict[str, Any] | None = None) -> Path:
    """``summary.json``: scenario, status ("ok"/"failed"), message, metrics, resolved config (SI)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    doc = {"scenario": scenario, "status": status, "message": message, "metrics": metrics, "config": config}
    if extra:
        doc.update(extra)
    path = out_dir / "summary.json"
    path.write_text(json.dumps(jsonable(doc), indent=2) + "\n")
    return path


def timeseries_columns(result: Result) -> list[str]:
    """Column order of timeseries.csv: t first, then the signals (SI units)."""
    return ["t"] + [k for k in result.signals if not k.startswith(_SKIP_PREFIXES)]


def write_timeseries(out_dir: Path, result: Result, columns: Iterable[str] | None = None) -> Path:
    """``timeseries.csv`` with a header row; units are SI (listed in summary.json)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    cols = list(columns) if columns is not None else timeseries_columns(result)
    data = np.column_stack([result[c] for c in cols]) if len(result.t) else np.zeros((0, len(cols)))
    path = out_dir / "timeseries.csv"
    np.savetxt(path, data, delimiter=",", header=",".join(cols), comments="", fmt="%.10g")
    return path
