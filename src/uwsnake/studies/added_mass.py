"""The added-mass study: how much added mass (2.9), (2.11) changes the mean speed of the Table 2.4
gaits, a quantitative check of the thesis's Property 1 and Assumption 3.

For every case of Table 2.4 and each gait (lateral undulation, eel-like motion) the complex model
(2.18) runs twice with the same joint references (2.48) and the same exact feedback-linearising
joint law (2.46) — once without added mass (the thesis), once with ``fluid.added_mass = true`` and
the robot's ``mu_n``, ``mu_theta`` (defaults: a neutrally buoyant circular cylinder, ``μ_n = m``,
``μ_θ = μ_n L²/12``; see :class:`uwsnake.params.RobotParameters`). Because (2.46) linearises
whichever model it acts on, the joint angles follow the same trajectory in both runs: the speed
difference is the hydrodynamic effect of added mass alone. ``mu_scale`` repeats the runs with
added mass multiplied by each factor.

The mean speed v̄ is the thesis's (Section 2.4.4): the time mean of |ṗ| over the
``average_window`` (trapezoidal rule on the uniform output grid). All runs go through
:func:`uwsnake.batch.run_cells` (batched compiled calls).

Property 1 is taken to hold for a case when ``|v̄_am − v̄| / v̄ <= tolerance`` (default 5 %, about
the model error the thesis accepts between the complex and control-oriented models).
"""

from __future__ import annotations

import csv
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

from ..io import atomic_path, write_summary
from ..scenarios.reader import ScenarioError, TableReader
from ..scenarios.run import RunScenario
from .model_comparison import GAITS, TABLE_2_4

__all__ = ["AddedMassStudy", "run_added_mass_study"]

_PASS_THROUGH = ("robot", "joint_control", "solver")


@dataclass(frozen=True)
class AddedMassStudy:
    """Validated options of the study."""

    name: str
    description: str
    duration: float
    output_step: float
    cases: tuple[int, ...]
    gaits: tuple[str, ...]
    mu_scales: tuple[float, ...]
    average_window: tuple[float, float]
    tolerance: float
    current: tuple[float, float]
    figures: bool
    base: dict[str, Any]

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> "AddedMassStudy":
        top = TableReader(data)
        top.choice("study", ("added_mass",))
        name = top.string("name", "added-mass-study")
        description = top.string("description", "")
        duration = top.number("duration", 40.0, gt=0)
        output_step = top.number("output_step", 0.01, gt=0)
        opt = top.table("added_mass")
        cases_raw = opt.raw("cases", list(TABLE_2_4))
        if not (isinstance(cases_raw, list) and cases_raw and all(c in TABLE_2_4 for c in cases_raw)):
            raise ScenarioError(f"added_mass.cases = {cases_raw!r}: must be a non-empty list of case numbers 1-7 "
                                "(Table 2.4)")
        gaits_raw = opt.raw("gaits", list(GAITS))
        if not (isinstance(gaits_raw, list) and gaits_raw and all(g in GAITS for g in gaits_raw)):
            raise ScenarioError(f"added_mass.gaits = {gaits_raw!r}: must be a non-empty list of "
                                f"{', '.join(repr(g) for g in GAITS)}")
        scales = opt.raw("mu_scale", [1.0])
        if not (isinstance(scales, list) and scales and all(isinstance(s, (int, float)) and not isinstance(s, bool)
                                                           and math.isfinite(s) and s > 0 for s in scales)):
            raise ScenarioError(f"added_mass.mu_scale = {scales!r}: must be a non-empty list of numbers > 0 "
                                "(factors on robot.mu_n and robot.mu_theta)")
        window = opt.vector("average_window", 2, [10.0, 40.0])
        if not (0 <= window[0] < window[1] <= duration):
            raise ScenarioError(f"added_mass.average_window = {window}: must be [t0, t1] with 0 <= t0 < t1 <= "
                                f"duration = {duration:g}")
        tol = opt.number("tolerance", 0.05, gt=0)
        current = tuple(opt.vector("current", 2, [0.0, 0.0]))
        figures = opt.boolean("figures", True)
        opt.finish()
        base = {k: top.raw(k) for k in _PASS_THROUGH if top.has(k)}
        top.finish()
        study = cls(name=name, description=description, duration=duration, output_step=output_step,
                    cases=tuple(int(c) for c in cases_raw), gaits=tuple(gaits_raw),
                    mu_scales=tuple(float(s) for s in scales), average_window=(window[0], window[1]),
                    tolerance=tol, current=current, figures=figures, base=base)
        study.run_dict(study.cases[0], study.gaits[0], study.mu_scales[0])      # validates the shared tables
        return study

    def run_dict(self, case: int, gait: str, scale: float | None) -> RunScenario:
        """One cell: ``scale`` None is the thesis's model (no added mass)."""
        th, w, d = TABLE_2_4[case]
        robot = dict(self.base.get("robot", {}))
        # one name for every cell: the fused loop's source carries the loop name, and run_cells groups
        # cells by source, so distinct names would compile one module per cell
        data: dict[str, Any] = {
            "name": self.name,
            "model": "complex", "duration": self.duration, "output_step": self.output_step,
            "current": {"velocity": list(self.current)},
            "gait": {"scaling": gait, "max_link_angle_deg": th, "frequency_deg_s": w, "phase_shift_deg": d},
            "metrics": {"average_from": self.average_window[0]},
            "fluid": {"added_mass": scale is not None},
        }
        data.update({k: v for k, v in self.base.items() if k != "robot"})
        if scale is not None:
            from ..params import robot_from_mapping
            try:
                rp = robot_from_mapping(robot)
            except ValueError as exc:
                raise ScenarioError(str(exc)) from None
            robot = {**robot, "mu_n": scale * rp.mu_n, "mu_theta": scale * rp.mu_theta}
        data["robot"] = robot
        return RunScenario.from_dict(data)

    def config(self) -> dict[str, Any]:
        return {"study": "added_mass", "name": self.name, "duration": self.duration,
                "output_step": self.output_step, "cases": list(self.cases), "gaits": list(self.gaits),
                "mu_scale": list(self.mu_scales), "average_window": list(self.average_window),
                "tolerance": self.tolerance, "current": list(self.current), **self.base}


def run_added_mass_study(data: Mapping[str, Any], out_dir: Path, *, jobs: int = 1,
                         verbose: bool | None = None) -> int:
    """Run the study; write summary.json, added_mass.csv, added_mass.md and added_mass.png.

    Returns 0 when every run succeeded, 1 otherwise (files are written anyway).
    """
    from ..batch import run_cells
    from ..metrics import time_average
    study = AddedMassStudy.from_dict(data)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    from ..progress import enabled, progress
    verbose = enabled() if verbose is None else verbose
    cells = [(c, g, s) for c in study.cases for g in study.gaits for s in (None,) + study.mu_scales]
    scenarios = [study.run_dict(*cell) for cell in cells]
    t0, t1 = study.average_window
    rows = []
    with progress(total=len(scenarios), desc=study.name) as bar:       # rate and ETA on a terminal
        outcomes = run_cells(scenarios, block_outputs=False, on_done=bar.update)
    for (case, gait, scale), sc, out in zip(cells, scenarios, outcomes):
        r = out.result
        ok = r.status == "ok" and r.t[-1] >= t1
        rows.append({"case": case, "gait": gait, "mu_scale": 0.0 if scale is None else scale,
                     "mu_n": 0.0 if scale is None else sc.robot.mu_n,
                     "mu_theta": 0.0 if scale is None else sc.robot.mu_theta,
                     "mean_speed": time_average(r.t, r["speed"], t0, t1) if ok else float("nan"),
                     "joint_error_rms": out.metrics.get("joint_error_rms", float("nan")),
                     "status": r.status, "message": r.message})
        if verbose:
            print(f"case {case} {gait:<18} mu x{rows[-1]['mu_scale']:<4g} v = {100 * rows[-1]['mean_speed']:.3f} "
                  f"cm/s {r.status}", file=sys.stderr, flush=True)
    base = {(r["case"], r["gait"]): r["mean_speed"] for r in rows if r["mu_scale"] == 0.0}
    for r in rows:
        v0 = base[(r["case"], r["gait"])]
        r["relative_change"] = (r["mean_speed"] - v0) / v0 if v0 and math.isfinite(v0) else float("nan")
        r["property_1_holds"] = bool(abs(r["relative_change"]) <= study.tolerance) if r["mu_scale"] else True
    failed = [r for r in rows if r["status"] != "ok"]
    _write_tables(out_dir, study, rows)
    files = ["added_mass.csv", "added_mass.md"]
    if study.figures:
        _write_figure(out_dir / "added_mass.png", study, rows)
        files.append("added_mass.png")
    am = [r for r in rows if r["mu_scale"] == 1.0]
    metrics = {"runs": rows, "n_runs": len(rows), "n_failed": len(failed)}
    if am:
        metrics["max_abs_relative_change"] = max(abs(r["relative_change"]) for r in am)
        metrics["cases_property_1_holds"] = sum(r["property_1_holds"] for r in am)
    write_summary(out_dir, scenario=study.name, status="failed" if failed else "ok",
                  message="; ".join(f"case {r['case']} {r['gait']}: {r['message']}" for r in failed),
                  metrics=metrics, config=study.config(), extra={"files": files})
    if verbose:
        print((out_dir / "added_mass.md").read_text(), file=sys.stderr)
    return 1 if failed else 0


def _write_tables(out_dir: Path, study: AddedMassStudy, rows: list[dict]) -> None:
    with atomic_path(out_dir / "added_mass.csv") as tmp:
        with open(tmp, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["case", "gait", "mu_scale", "mu_n", "mu_theta", "mean_speed", "relative_change",
                        "property_1_holds", "joint_error_rms", "status"])
            for r in rows:
                w.writerow([r["case"], r["gait"], f"{r['mu_scale']:g}", f"{r['mu_n']:.8g}", f"{r['mu_theta']:.8g}",
                            f"{r['mean_speed']:.8g}", f"{r['relative_change']:.6g}", r["property_1_holds"],
                            f"{r['joint_error_rms']:.3g}", r["status"]])
    t0, t1 = study.average_window
    scales = study.mu_scales
    lines = ["# Added mass and the mean speed (thesis Property 1, Assumption 3)", "",
             f"Complex model (2.18), Table 2.4 gaits, still water unless a current is set "
             f"(v_c = {list(study.current)} m/s). v̄ = time mean of |ṗ| over t ∈ [{t0:g} s, {t1:g} s], cm/s. "
             "Added mass (2.9), (2.11) with μ_n, μ_θ times the factor in the header; the same exact "
             "feedback-linearising joint law (2.46) in every run, so the joints follow the same references. "
             f"Property 1 (neglect of added mass) is marked as holding when |Δv̄|/v̄ <= {100 * study.tolerance:g} %.",
             ""]
    for gait in study.gaits:
        head = "| case | θ_max [deg] | ω [deg/s] | δ [deg] | v̄ no added mass |"
        sep = "|---|---|---|---|---|"
        for s in scales:
            head += f" v̄ μ×{s:g} | Δ μ×{s:g} [%] | holds |"
            sep += "---|---|---|"
        lines += [f"## {gait.replace('_', ' ')}", "", head, sep]
        for c in study.cases:
            th, w, d = TABLE_2_4[c]
            sel = {r["mu_scale"]: r for r in rows if r["case"] == c and r["gait"] == gait}
            f = lambda v: f"{100 * v:.3f}" if math.isfinite(v) else "failed"  # noqa: E731
            line = f"| {c} | {th:g} | {w:g} | {d:g} | {f(sel[0.0]['mean_speed'])} |"
            for s in scales:
                r = sel[s]
                line += (f" {f(r['mean_speed'])} | {100 * r['relative_change']:+.2f} | "
                         f"{'yes' if r['property_1_holds'] else 'no'} |")
            lines.append(line)
        lines.append("")
    text = "\n".join(lines) + "\n"
    with atomic_path(out_dir / "added_mass.md") as tmp:
        Path(tmp).write_text(text)


def _write_figure(path: Path, study: AddedMassStudy, rows: list[dict]) -> None:
    """Mean speed without added mass (left) and its relative change with added mass (right), per gait."""
    from matplotlib.figure import Figure
    from .. import plotting
    fig = Figure(figsize=(11.0, 3.4 * len(study.gaits)), layout="constrained")
    axes = fig.subplots(len(study.gaits), 2, squeeze=False)
    x = list(range(len(study.cases)))
    width = 0.8 / len(study.mu_scales)
    for (ax0, ax1), gait in zip(axes, study.gaits):
        sel = lambda c, s: next(r for r in rows if r["case"] == c and r["gait"] == gait and r["mu_scale"] == s)  # noqa: E731
        ax0.bar(x, [100 * sel(c, 0.0)["mean_speed"] for c in study.cases], 0.6, color="0.5")
        ax0.set_ylabel("v̄ without added mass [cm/s]")
        for k, s in enumerate(study.mu_scales):
            ax1.bar([i + (k - 0.5 * (len(study.mu_scales) - 1)) * width for i in x],
                    [100 * sel(c, s)["relative_change"] for c in study.cases], width, label=f"μ × {s:g}")
        ax1.axhspan(-100 * study.tolerance, 100 * study.tolerance, color="g", alpha=0.12,
                    label=f"±{100 * study.tolerance:g} % (Property 1 holds)")
        ax1.axhline(0.0, color="k", lw=0.6)
        ax1.set_ylabel("Δv̄ / v̄ with added mass [%]")
        ax1.legend(fontsize="small")
        for ax, what in ((ax0, "mean speed, thesis model"), (ax1, "change with added mass (2.9), (2.11)")):
            ax.set_xticks(x, [f"case {c}" for c in study.cases])
            ax.set_title(f"{gait.replace('_', ' ')}: {what}", loc="left")
            ax.grid(axis="y", alpha=0.3)
    plotting.save_figure(fig, path)
