"""Speed maps over two gait parameters: predicted by (2.63), optionally checked by simulation.

Axes are two of

* ``amplitude`` — the control-oriented joint amplitude α, m; for the complex model it is mapped
  to θ_max by inverting Proposition 2.2 and then to a joint angle by Proposition 2.1;
* ``max_link_angle_deg`` — θ_max, mapped per model by Propositions 2.1 / 2.2 (as in Table 2.4);
* ``frequency_deg_s`` — ω;
* ``phase_shift_deg`` — δ.

Every map is for straight swimming (φ0 = 0; offsets and schedules of the scenario are dropped).
The simulated value is the time mean over ``[metrics.average_from, duration]`` of v_t,rel for the
control-oriented model and, as in Section 2.5.3, of the relative speed |ṗ − v_c| for the complex
model (whose v_t,rel is not the same quantity).
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ..gaits import joint_amplitude_control_oriented
from ..io import write_summary
from ..scenarios.reader import ScenarioError, parse_grid
from ..scenarios.run import RunScenario
from .averaging import relative_forward_speed

__all__ = ["AXES", "Axis", "parse_axis", "predicted_map", "run_gait_map"]

#: axis name -> (unit shown, factor from the given value to SI)
AXES = {"amplitude": ("m", 1.0), "max_link_angle_deg": ("deg", math.pi / 180),
        "frequency_deg_s": ("deg/s", math.pi / 180), "phase_shift_deg": ("deg", math.pi / 180)}
_AMPLITUDE_KEYS = ("amplitude", "amplitude_deg", "max_link_angle", "max_link_angle_deg")


@dataclass(frozen=True)
class Axis:
    """One axis of a gait map: name and the values as given (SI in ``si``)."""

    name: str
    values: tuple[float, ...]

    @property
    def si(self) -> np.ndarray:
        return np.asarray(self.values) * AXES[self.name][1]


def parse_axis(text: str, option: str) -> Axis:
    """``NAME=START:STOP:N`` (N evenly spaced values) or ``NAME=v1,v2,...``."""
    if "=" not in text:
        raise ScenarioError(f"{option} {text!r}: must look like NAME=START:STOP:N with NAME one of {', '.join(AXES)}")
    name, spec = (s.strip() for s in text.split("=", 1))
    if name not in AXES:
        import difflib
        hint = difflib.get_close_matches(name, list(AXES), n=1)
        extra = f" (did you mean {hint[0]!r}?)" if hint else ""
        raise ScenarioError(f"{option} {name!r}: must be one of {', '.join(AXES)}{extra}")
    try:
        vals = np.array(parse_grid(spec))
    except ValueError:
        raise ScenarioError(f"{option} {text!r}: values must be START:STOP:N (N >= 2) or a comma list of numbers") \
            from None
    if not np.all(np.isfinite(vals)) or np.any(vals <= 0):
        raise ScenarioError(f"{option} {text!r}: values must be finite and > 0")
    if name == "phase_shift_deg" and np.any(vals >= 360):
        raise ScenarioError(f"{option} {text!r}: phase shifts must be < 360 deg")
    if name == "max_link_angle_deg" and np.any(vals >= 90):
        raise ScenarioError(f"{option} {text!r}: link angles must be < 90 deg")
    return Axis(name, tuple(float(v) for v in vals))


def _point_gait(base: RunScenario, values: Mapping[str, float]) -> dict[str, float]:
    """Resolved SI gait (theta_max or control-oriented amplitude, ω, δ) at one grid point."""
    g = base.gait
    out = {"frequency": g.frequency, "phase_shift": g.phase_shift, "max_link_angle": g.max_link_angle,
           "amplitude": None}
    if base.model == "control_oriented" and g.max_link_angle is None:
        out["amplitude"] = g.amplitude
    elif g.max_link_angle is None:          # complex scenario with a joint-angle amplitude: Prop. 2.1 inverted
        out["max_link_angle"] = g.amplitude / (2.0 * math.sin(g.phase_shift / 2.0))
    for name, v in values.items():
        si = v * AXES[name][1]
        if name == "amplitude":
            out["amplitude"], out["max_link_angle"] = si, None
        elif name == "max_link_angle_deg":
            out["max_link_angle"], out["amplitude"] = si, None
        elif name == "frequency_deg_s":
            out["frequency"] = si
        else:
            out["phase_shift"] = si
    return out


def _co_amplitude(pg: Mapping[str, Any], link_length: float) -> float:
    if pg["amplitude"] is not None:
        return pg["amplitude"]
    return joint_amplitude_control_oriented(pg["max_link_angle"], pg["phase_shift"], link_length)


def predicted_map(base: RunScenario, x: Axis, y: Axis) -> np.ndarray:
    """(2.63) on the grid, shape (len(y), len(x)), m/s."""
    prof = np.asarray(base.gait.profile)
    z = np.empty((len(y.values), len(x.values)))
    for j, yv in enumerate(y.values):
        for i, xv in enumerate(x.values):
            pg = _point_gait(base, {x.name: xv, y.name: yv})
            z[j, i] = relative_forward_speed(base.robot, amplitude=_co_amplitude(pg, base.robot.link_length),
                                             frequency=pg["frequency"], profile=prof, phase_shift=pg["phase_shift"])
    return z


def _scenario_for(data: Mapping[str, Any], base: RunScenario, values: Mapping[str, float], model: str) -> RunScenario:
    d = copy.deepcopy(dict(data))
    d["model"] = model
    gait = dict(d.get("gait", {}))
    for k in _AMPLITUDE_KEYS + ("frequency", "frequency_deg_s", "phase_shift", "phase_shift_deg", "offset",
                                "offset_deg", "offset_schedule"):
        gait.pop(k, None)
    pg = _point_gait(base, values)
    gait["frequency"] = pg["frequency"]
    gait["phase_shift"] = pg["phase_shift"]
    if pg["max_link_angle"] is not None:
        gait["max_link_angle"] = pg["max_link_angle"]
    elif model == "control_oriented":
        gait["amplitude"] = pg["amplitude"]
    else:                                   # Prop. 2.2 inverted, then Prop. 2.1 by the loader
        ratio = pg["amplitude"] / (base.robot.link_length * math.cos(pg["phase_shift"] / 2.0))
        if not ratio < 1.0:
            raise ScenarioError(f"amplitude = {pg['amplitude']:g} m: too large for the complex model at "
                                f"delta = {math.degrees(pg['phase_shift']):g} deg (Proposition 2.2 needs "
                                f"a < L cos(delta/2) = {base.robot.link_length * math.cos(pg['phase_shift'] / 2):.4g} m)")
        gait["max_link_angle"] = math.asin(ratio)
    d["gait"] = gait
    return RunScenario.from_dict(d, name=f"{base.name}-map")


def run_gait_map(data: Mapping[str, Any], name: str, x: Axis, y: Axis, out_dir: Path, *, simulate: bool = False,
                 jobs: int = 1, verbose: bool | None = None) -> int:
    """Compute the map and write gait_map.csv, gait_map.png and summary.json. Returns the exit status."""
    if x.name == y.name or {x.name, y.name} == {"amplitude", "max_link_angle_deg"}:
        raise ScenarioError(f"--x {x.name} and --y {y.name}: choose two different gait parameters")
    base = RunScenario.from_dict(data, name=name)
    z = predicted_map(base, x, y)
    sims: dict[str, np.ndarray] = {}
    messages: list[str] = []
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    from ..engine import clear_batch_outputs, interrupted_summary
    clear_batch_outputs(out_dir, ["gait_map.csv", "gait_map.nc", "gait_map.png"])
    if simulate:
        from ..engine import run_dataset
        cells, where = [], []
        for model in ("control_oriented", "complex"):
            sims[model] = np.full_like(z, np.nan)
            for j, yv in enumerate(y.values):
                for i, xv in enumerate(x.values):
                    cells.append(_scenario_for(data, base, {x.name: xv, y.name: yv}, model))
                    where.append((i, j, model))
        # batched by chunks on the scheduler in force, finished chunks kept in chunks/ (resume)
        with interrupted_summary(out_dir, scenario=name, total=len(cells), store=out_dir / "chunks",
                                 config={"x": {"name": x.name, "values": list(x.values)},
                                         "y": {"name": y.name, "values": list(y.values)}, "simulate": True}):
            ds = run_dataset(cells, store=out_dir / "chunks", signals=[], block_outputs=False,
                             desc=f"{name}: gait map")
        for r, (i, j, model) in enumerate(where):
            # the time mean over [average_from, duration] of v_t,rel (control-oriented) or of the
            # relative speed |p_dot - v_c| (complex), as in Section 2.5.3
            metric = "mean_v_t_rel" if model == "control_oriented" else "mean_speed_rel"
            ok = str(ds["status"].values[r]) == "ok" and metric in ds
            sims[model][j, i] = float(ds[metric].values[r]) if ok else float("nan")
            msg = str(ds["message"].values[r])
            if msg or not ok:
                messages.append(f"{model} at {x.name}={x.values[i]:g}, {y.name}={y.values[j]:g}: {msg or 'failed'}")
    _write_csv(out_dir / "gait_map.csv", x, y, z, sims)
    _write_netcdf(out_dir / "gait_map.nc", name, x, y, z, sims)
    from .. import plotting
    plotting.save_figure(plotting.gait_map_figure(x.name, np.asarray(x.values), y.name, np.asarray(y.values), z,
                                                  sims, title=f"{name}: relative forward speed"),
                         out_dir / "gait_map.png")
    metrics: dict[str, Any] = {"predicted_max": float(np.nanmax(z)),
                               "predicted_argmax": {x.name: x.values[int(np.nanargmax(z)) % len(x.values)],
                                                    y.name: y.values[int(np.nanargmax(z)) // len(x.values)]}}
    for model, s in sims.items():
        rel = (z - s) / s
        metrics[f"relative_error_{model}"] = {"mean_abs": float(np.nanmean(np.abs(rel))),
                                              "max_abs": float(np.nanmax(np.abs(rel)))}
    status = "failed" if messages else "ok"
    write_summary(out_dir, scenario=name, status=status, message="; ".join(messages), metrics=metrics,
                  config={"scenario": base.config(), "x": {"name": x.name, "values": list(x.values)},
                          "y": {"name": y.name, "values": list(y.values)}, "simulate": simulate},
                  extra={"files": ["gait_map.csv", "gait_map.nc", "gait_map.png"]})
    return 1 if messages else 0


def _write_csv(path: Path, x: Axis, y: Axis, z: np.ndarray, sims: Mapping[str, np.ndarray]) -> None:
    cols = [x.name, y.name, "predicted_v_t_rel"] + [f"simulated_{m}" for m in sims]
    lines = [",".join(cols)]
    for j, yv in enumerate(y.values):
        for i, xv in enumerate(x.values):
            vals = [xv, yv, z[j, i]] + [sims[m][j, i] for m in sims]
            lines.append(",".join(f"{v:.10g}" for v in vals))
    path.write_text("\n".join(lines) + "\n")


def _write_netcdf(path: Path, name: str, x: Axis, y: Axis, z: np.ndarray, sims: Mapping[str, np.ndarray]) -> None:
    """gait_map.nc: the predicted and simulated speeds on the (y, x) grid, the axes as coordinates
    named by the axis names (``uwsnake plot-sweep gait_map.nc --metric simulated_complex``)."""
    import xarray as xr

    from ..io import atomic_path
    coords = {a.name: (a.name, np.asarray(a.values, dtype=float), {"units": AXES[a.name][0]}) for a in (y, x)}
    dims = (y.name, x.name)
    data = {"predicted_v_t_rel": (dims, z, {"units": "m/s", "long_name": "relative forward speed (2.63)"})}
    for model, s in sims.items():
        data[f"simulated_{model}"] = (dims, s, {"units": "m/s", "long_name": f"simulated, {model} model"})
    ds = xr.Dataset(data, coords=coords, attrs={"scenario": name, "swept_keys": f"{y.name},{x.name}"})
    with atomic_path(path) as tmp:
        ds.to_netcdf(tmp, engine="scipy")
