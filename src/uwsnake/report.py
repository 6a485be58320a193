"""``report.html``: one self-contained page per run (``uwsnake run`` writes it; ``uwsnake report DIR``
rebuilds it from ``DIR/summary.json`` and the PNG/GIF files in DIR).

The page holds the run's status and provenance, its warnings, the scenario as resolved (SI units,
with the unit of every value), the metrics with their units and — where the thesis gives one —
the thesis's reference beside them (shown only; nothing is computed from it), and every figure,
embedded as a base64 ``data:`` URI, so the file can be mailed or archived alone. Angles are shown in
degrees beside the SI value. A small inline script checks that every image decoded and records
the result in ``document.title`` and ``<body data-images-ok>`` (what the browser test reads).
"""

from __future__ import annotations

import base64
import html
import json
import math
from pathlib import Path
from typing import Any, Mapping

__all__ = ["write_report", "render_report", "CONFIG_UNITS", "THESIS_REFERENCES"]

#: Units of resolved-scenario values (``RunScenario.config()``, SI), by ``table.key`` or by key;
#: ``{j}`` is the joint coordinate's unit (rad, or m for the control-oriented model).
CONFIG_UNITS: dict[str, str] = {
    "duration": "s", "output_step": "s",
    "robot.link_length": "m", "robot.link_mass": "kg", "robot.link_inertia": "kg m^2",
    "robot.c_t": "kg/s", "robot.c_n": "kg/s", "robot.c_theta_1": "kg m^2/s", "robot.c_theta_2": "kg m^2",
    "robot.c_p": "kg/(s m)", "robot.lambda_1": "1/s", "robot.lambda_2": "m/s", "robot.n_links": "1",
    "current.velocity": "m/s",
    "gait.amplitude": "{j}", "gait.max_link_angle": "rad", "gait.frequency": "rad/s", "gait.phase_shift": "rad",
    "gait.offset": "{j}", "gait.profile": "1",
    "joint_control.kp": "1/s^2", "joint_control.kd": "1/s",
    "initial.position": "m", "initial.heading": "rad",
    "metrics.average_from": "s",
    "guidance.point": "m", "guidance.direction": "rad", "guidance.lookahead": "m", "guidance.integral_gain": "m/s",
    "guidance.v_min": "m/s", "guidance.v_max": "m/s", "guidance.v_c_max": "m/s", "guidance.speed": "m/s",
    "guidance.path_speed": "m/s", "guidance.circle_speed": "m/s", "guidance.sample_period": "s",
    "guidance.mode_change_margin": "m", "guidance.mode_change_radius": "m", "guidance.centre": "m",
    "guidance.safe_radius": "m", "guidance.radius": "m",
    "control.epsilon": "m", "control.start_time": "s", "control.min_speed": "m/s",
    "control.reference_omega": "rad/s", "control.offset_omega": "rad/s", "control.offset_cutoff_hz": "Hz",
    "control.offset_limit": "{j}", "control.phi0_limit": "{j}", "control.heading_ref": "rad",
    "control.speed_ref": "m/s", "control.speed_start_time": "s", "control.lambda_dot0": "rad/s",
    "control.velocity_ref": "m/s", "control.orientation_ref": "rad", "control.phi0_max": "m",
    "control.offset_limit_deg": "deg", "control.lambda_1": "1/s", "control.lambda_2": "m/s",
    "observer.gain": "1/s", "observer.z0": "m/s", "observer.initial_estimate": "m/s",
    "hardware.control_period": "s", "hardware.sensor_period": "s", "hardware.difference_interval": "s",
    "hardware.cutoff_hz": "Hz", "hardware.position_noise": "m", "hardware.angle_noise": "rad",
    "hardware.servo_gain": "1/s", "hardware.torque_limit": "N m",
    "solver.max_step": "s", "solver.rtol": "1", "solver.atol": "1",
}

#: What the thesis reports for a built-in scenario's metric: scenario -> metric -> text (shown
#: beside the value; never used in a computation). The numerical entries of Tables 2.5 and 2.6 are
#: withheld in the copy of the thesis in this repository, so their cells name the table only.
THESIS_REFERENCES: dict[str, dict[str, str]] = {
    "case2-complex-lateral-undulation": {"mean_speed": "Table 2.5, Case 2, v̄_comp (t ∈ [10, 40] s)"},
    "case2-control-oriented-lateral-undulation": {"mean_speed": "Table 2.5, Case 2, v̄_simp (t ∈ [10, 40] s)"},
    "case2-complex-eel-like": {"mean_speed": "Table 2.6, Case 2, v̄_comp (t ∈ [10, 40] s)"},
    "case2-control-oriented-eel-like": {"mean_speed": "Table 2.6, Case 2, v̄_simp (t ∈ [10, 40] s)"},
    "ilos-straight-line": {"crab_angle_achieved": "θ converges to θ_eq of (3.15) (Fig. 3.4(c))",
                           "cross_track_error_final": "→ 0 (Fig. 3.4(a), Theorem 3.1)"},
    "vhc-straight-line": {"speed_offset": "a constant offset remains (Fig. 4.5(c), Remark 4.3)"},
    "vhc-circle": {"speed_offset": "a small offset remains (Fig. 4.6(c))"},
    "vhc-sinusoid": {"speed_offset": "a constant offset remains (Fig. 4.7(c))"},
}

_ANGLE = {"rad": (180.0 / math.pi, "deg"), "rad/s": (180.0 / math.pi, "deg/s"),
          "rad/s^2": (180.0 / math.pi, "deg/s^2")}

_CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",sans-serif;margin:2em auto;max-width:72em;color:#222;padding:0 1em}
h1{font-size:1.6em}h2{border-bottom:1px solid #ccc;padding-bottom:.2em;margin-top:1.6em}
table{border-collapse:collapse;margin:.5em 0}td,th{border:1px solid #ddd;padding:.2em .6em;text-align:left;
vertical-align:top}th{background:#f4f4f4}td.num{text-align:right;font-variant-numeric:tabular-nums}
.ok{color:#176f2c}.failed,.interrupted{color:#b00020}ul.warnings li{color:#8a5300;margin:.3em 0}
figure{margin:1em 0}figure img{max-width:100%;border:1px solid #eee}figcaption{color:#555}
code{background:#f6f6f6;padding:0 .2em}
"""

_SCRIPT = """
(function(){
  function check(){
    var imgs = Array.prototype.slice.call(document.images);
    var bad = imgs.filter(function(i){ return !(i.complete && i.naturalWidth > 0); });
    var ok = bad.length === 0;
    document.body.setAttribute('data-images', String(imgs.length));
    document.body.setAttribute('data-images-ok', ok ? 'true' : 'false');
    document.title = document.title.replace(/ \\[images: .*\\]$/, '') +
      ' [images: ' + (ok ? 'ok' : bad.length + ' broken') + ']';
  }
  if (document.readyState === 'complete') { check(); } else { window.addEventListener('load', check); }
})();
"""


def _esc(v: Any) -> str:
    return html.escape(str(v), quote=True)


def _fmt_number(v: float) -> str:
    return f"{v:.6g}"


def _fmt_value(v: Any, unit: str) -> tuple[str, str]:
    """(value text, unit text); angles also in degrees."""
    def one(x):
        if isinstance(x, bool) or not isinstance(x, (int, float)):
            return "null" if x is None else str(x)
        return _fmt_number(float(x))

    if isinstance(v, Mapping):
        return json.dumps(v, ensure_ascii=False), unit or str(v.get("unit", ""))
    if isinstance(v, (list, tuple)):
        if v and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v):
            text = "[" + ", ".join(one(x) for x in v) + "]"
            if unit in _ANGLE:
                s, du = _ANGLE[unit]
                text += " = [" + ", ".join(_fmt_number(s * float(x)) for x in v) + f"] {du}"
            return text, unit
        return json.dumps(v), unit
    text = one(v)
    if unit in _ANGLE and isinstance(v, (int, float)) and not isinstance(v, bool):
        s, du = _ANGLE[unit]
        text += f" ({_fmt_number(s * float(v))} {du})"
    return text, unit


def _config_unit(path: list[str], joint_unit: str) -> str:
    leaf = path[-1]
    if leaf.endswith("_deg"):
        return "deg"
    if leaf.endswith("_deg_s"):
        return "deg/s"
    keys = [".".join(path), f"{path[0]}.{leaf}" if len(path) > 1 else leaf, leaf]
    for k in keys:
        if k in CONFIG_UNITS:
            return CONFIG_UNITS[k].format(j=joint_unit)
    return ""


def _config_rows(cfg: Any, path: list[str], joint_unit: str, rows: list[tuple[str, str, str]]) -> None:
    if isinstance(cfg, Mapping):
        for k, v in cfg.items():
            _config_rows(v, path + [str(k)], joint_unit, rows)
        return
    if isinstance(cfg, list) and cfg and all(isinstance(x, Mapping) for x in cfg):
        for i, item in enumerate(cfg):
            _config_rows(item, path[:-1] + [f"{path[-1]}[{i}]"] if path else [f"[{i}]"], joint_unit, rows)
        return
    if not path:
        return
    clean = [p.split("[", 1)[0] for p in path]
    unit = _config_unit(clean, joint_unit)
    text, unit = _fmt_value(cfg, unit)
    if isinstance(cfg, str) or isinstance(cfg, bool) or cfg is None:
        unit = ""
    rows.append((".".join(path), text, unit))


def _table(header: list[str], rows: list[list[str]], numeric: set[int] = frozenset()) -> str:
    out = ["<table>", "<tr>" + "".join(f"<th>{_esc(h)}</th>" for h in header) + "</tr>"]
    for r in rows:
        out.append("<tr>" + "".join(f"<td class=\"num\">{_esc(c)}</td>" if i in numeric else f"<td>{_esc(c)}</td>"
                                    for i, c in enumerate(r)) + "</tr>")
    out.append("</table>")
    return "\n".join(out)


def _image_uri(path: Path) -> str:
    mime = {".png": "image/png", ".gif": "image/gif", ".jpg": "image/jpeg", ".jpeg": "image/jpeg",
            ".svg": "image/svg+xml"}[path.suffix.lower()]
    return f"data:{mime};base64," + base64.b64encode(path.read_bytes()).decode("ascii")


def _figures(out_dir: Path) -> list[Path]:
    """PNG figures (overview first) and the animation, in a stable order."""
    files = sorted(p for p in list(out_dir.iterdir()) + list((out_dir / "figures").glob("*"))
                   if p.is_file() and p.suffix.lower() in (".png", ".gif"))
    return sorted(files, key=lambda p: (p.suffix.lower() == ".gif", p.name != "overview.png", p.parent != out_dir,
                                        p.name))


def render_report(summary: Mapping[str, Any], figures: list[Path] = (), *, title: str | None = None) -> str:
    """The HTML text of a run's report from its ``summary.json`` content and figure files."""
    from .metrics import metric_unit
    name = str(summary.get("scenario", "run"))
    status = str(summary.get("status", ""))
    cfg = summary.get("config") or {}
    units = summary.get("units") or {}
    joint_unit = units.get("phi_1", "m" if isinstance(cfg, Mapping) and cfg.get("model") == "control_oriented"
                           else "rad")
    metric_units = summary.get("metric_units") or {}
    refs = THESIS_REFERENCES.get(name, {})
    title = title or f"uwsnake report: {name}"
    parts = ["<!DOCTYPE html>", "<html lang=\"en\"><head><meta charset=\"utf-8\">",
             "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">",
             f"<title>{_esc(title)}</title><style>{_CSS}</style></head><body>",
             f"<h1>{_esc(name)}</h1>"]
    desc = cfg.get("description") if isinstance(cfg, Mapping) else None
    if desc:
        parts.append(f"<p>{_esc(desc)}</p>")
    status_line = f"<p>Status: <strong class=\"{_esc(status)}\">{_esc(status or 'unknown')}</strong>"
    if summary.get("message"):
        status_line += f" — {_esc(summary['message'])}"
    parts.append(status_line + "</p>")
    prov = [("uwsnake version", summary.get("uwsnake_version")), ("git revision", summary.get("git_revision")),
            ("created (UTC)", summary.get("created_utc"))]
    parts.append(_table(["", ""], [[k, "null" if v is None else str(v)] for k, v in prov]))

    warnings = list(summary.get("warnings") or [])
    parts.append("<h2 id=\"warnings\">Warnings</h2>")
    if warnings:
        parts.append("<ul class=\"warnings\">" + "".join(f"<li>{_esc(w)}</li>" for w in warnings) + "</ul>")
    else:
        parts.append("<p>None.</p>")

    parts.append("<h2 id=\"metrics\">Metrics</h2>")
    metrics = summary.get("metrics") or {}
    rows = []
    for k, v in metrics.items():
        unit = metric_units.get(k) or metric_unit(k, units, joint_unit=joint_unit)
        text, unit = _fmt_value(v, unit)
        if isinstance(v, (str, bool)) or v is None:
            unit = unit if v is None else ""
        rows.append([k, text, unit] + ([refs.get(k, "")] if refs else []))
    header = ["metric", "value", "unit"] + (["thesis"] if refs else [])
    parts.append(_table(header, rows, numeric={1}) if rows else "<p>No metrics.</p>")
    if refs:
        parts.append("<p>The thesis column quotes the thesis; nothing in the report is computed from it.</p>")

    figs = list(figures)
    parts.append("<h2 id=\"figures\">Figures</h2>")
    if figs:
        for f in figs:
            parts.append(f"<figure><img src=\"{_image_uri(f)}\" alt=\"{_esc(f.name)}\">"
                         f"<figcaption>{_esc(f.name)}</figcaption></figure>")
    else:
        parts.append("<p>No figures (run without <code>--no-plots</code> to draw them).</p>")

    parts.append("<h2 id=\"scenario\">Scenario as resolved (SI units)</h2>")
    crow: list[tuple[str, str, str]] = []
    _config_rows(cfg, [], joint_unit, crow)
    parts.append(_table(["key", "value", "unit"], [list(r) for r in crow]))
    if units:
        parts.append("<h2 id=\"signals\">Signals in timeseries.csv</h2>")
        parts.append(_table(["column", "unit (SI)"], [[k, u] for k, u in units.items()]))
    parts.append(f"<script>{_SCRIPT}</script>")
    parts.append("</body></html>")
    return "\n".join(parts) + "\n"


def write_report(out_dir: Path, summary: Mapping[str, Any] | None = None,
                 figures: list[Path] | None = None) -> Path:
    """Write ``out_dir/report.html`` from ``summary`` (default: ``out_dir/summary.json``) and
    ``figures`` (default: the PNG and GIF files in ``out_dir``). Returns the path.

    Raises
    ------
    FileNotFoundError
        If ``summary`` is not given and ``out_dir/summary.json`` does not exist.
    ValueError
        If ``summary.json`` is not valid JSON.
    """
    out_dir = Path(out_dir)
    if summary is None:
        path = out_dir / "summary.json"
        if not path.is_file():
            raise FileNotFoundError(f"{path}: no such file (is {out_dir} the output directory of a run?)")
        try:
            summary = json.loads(path.read_text(encoding="utf-8"))
        except json.JSONDecodeError as exc:
            raise ValueError(f"{path}: not valid JSON ({exc.msg} at line {exc.lineno})") from None
    text = render_report(summary, _figures(out_dir) if figures is None else [Path(f) for f in figures])
    out_dir.mkdir(parents=True, exist_ok=True)
    target = out_dir / "report.html"
    from .io import atomic_path
    with atomic_path(target) as tmp:
        Path(tmp).write_text(text, encoding="utf-8")
    return target
