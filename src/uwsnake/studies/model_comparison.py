"""The model-comparison study of thesis Section 2.4.4 (Tables 2.4–2.6, Figs. 2.6–2.13).

Every case of Table 2.4, lateral undulation and eel-like motion, the complex and the
control-oriented model: 200 s with φ0 = +α/6 on [40 s, 70 s) and −α/6 on [130 s, 160 s)
(α in each model's own joint units), first in still water, then in a current of
0.7 × the complex model's still-water speed for that case and gait.

Decisions where the text is silent (documented in docs/model-comparison.md):

* The current direction: "angle of attack 30°, opposing the motion" is read as the
  current vector at 150° from the x axis, ``v_c = V (−cos 30°, sin 30°)`` (V_x < 0, V_y > 0).
  ``current_direction_deg`` changes it.
* The average speed v̄ is the time mean of |ṗ| over [10 s, 40 s] (trapezoidal rule on the
  uniform output grid); with current we report it for ṗ and for ṗ − v_c.
* The amplitude mapping (Prop. 2.1 / 2.2) is used for both gaits, as Table 2.4 does.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from ..io import write_summary
from ..scenarios.reader import ScenarioError, TableReader
from ..scenarios.run import RunScenario

__all__ = ["TABLE_2_4", "ComparisonStudy", "run_model_comparison"]

#: Table 2.4: case -> (θ_max deg, ω deg/s, δ deg).
TABLE_2_4: dict[int, tuple[float, float, float]] = {
    1: (10, 120, 40), 2: (20, 120, 40), 3: (30, 120, 40), 4: (20, 80, 40),
    5: (20, 100, 40), 6: (20, 120, 30), 7: (20, 120, 50),
}
MODELS = ("complex", "control_oriented")
GAITS = ("lateral_undulation", "eel_like")
_PASS_THROUGH = ("robot", "joint_control", "solver", "fluid")


@dataclass(frozen=True)
class ComparisonStudy:
    """Validated options of the study."""

    name: str
    description: str
    duration: float
    output_step: float
    cases: tuple[int, ...]
    gaits: tuple[str, ...]
    current_ratio: float
    current_direction: float
    average_window: tuple[float, float]
    offset_fraction: float
    offset_windows: tuple[tuple[float, float], ...]
    figures: bool
    base: dict[str, Any]          # robot / joint_control / solver / fluid tables passed to every run

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> "ComparisonStudy":
        top = TableReader(data)
        top.choice("study", ("model_comparison",))
        name = top.string("name", "model-comparison")
        description = top.string("description", "")
        duration = top.number("duration", 200.0, gt=0)
        output_step = top.number("output_step", 0.01, gt=0)
        opt = top.table("comparison")
        cases_raw = opt.raw("cases", list(TABLE_2_4))
        if not (isinstance(cases_raw, list) and cases_raw and all(c in TABLE_2_4 for c in cases_raw)):
            raise ScenarioError(f"comparison.cases = {cases_raw!r}: must be a non-empty list of case numbers 1-7 "
                                "(Table 2.4)")
        gaits_raw = opt.raw("gaits", list(GAITS))
        if not (isinstance(gaits_raw, list) and gaits_raw and all(g in GAITS for g in gaits_raw)):
            raise ScenarioError(f"comparison.gaits = {gaits_raw!r}: must be a non-empty list of "
                                f"{', '.join(repr(g) for g in GAITS)}")
        ratio = opt.number("current_ratio", 0.7, ge=0)
        direction = opt.angle("current_direction", math.radians(150.0))
        window = opt.vector("average_window", 2, [10.0, 40.0])
        if not (0 <= window[0] < window[1] <= duration):
            raise ScenarioError(f"comparison.average_window = {window}: must be [t0, t1] with 0 <= t0 < t1 <= "
                                f"duration = {duration:g}")
        frac = opt.number("offset_fraction", 1.0 / 6.0)
        windows_raw = opt.raw("offset_windows", [[40.0, 70.0], [130.0, 160.0]])
        if not (isinstance(windows_raw, list) and all(isinstance(w, list) and len(w) == 2 and w[0] < w[1]
                                                       for w in windows_raw)):
            raise ScenarioError(f"comparison.offset_windows = {windows_raw!r}: must be a list of [start, end] "
                                "pairs (the first gets +offset, the second -offset, alternating)")
        figures = opt.boolean("figures", True)
        opt.finish()
        base = {k: top.raw(k) for k in _PASS_THROUGH if top.has(k)}
        for k in _PASS_THROUGH:
            top.known.append(k)
        top.finish()
        study = cls(name=name, description=description, duration=duration, output_step=output_step,
                    cases=tuple(int(c) for c in cases_raw), gaits=tuple(gaits_raw), current_ratio=ratio,
                    current_direction=direction, average_window=(window[0], window[1]), offset_fraction=frac,
                    offset_windows=tuple((float(a), float(b)) for a, b in windows_raw), figures=figures, base=base)
        study.run_dict(study.cases[0], study.gaits[0], "complex", (0.0, 0.0))  # validates the shared tables
        return study

    def run_dict(self, case: int, gait: str, model: str, current: tuple[float, float]) -> RunScenario:
        """The single-run scenario for one cell of the study."""
        th, w, d = TABLE_2_4[case]
        data = {
            "name": f"case{case}-{gait}-{model}", "model": model, "duration": self.duration,
            "output_step": self.output_step,
            "current": {"velocity": list(current)},
            "gait": {"scaling": gait, "max_link_angle_deg": th, "frequency_deg_s": w, "phase_shift_deg": d,
                     "offset_schedule": [{"start": a, "end": b,
                                          "amplitude_fraction": self.offset_fraction * (1 if i % 2 == 0 else -1)}
                                         for i, (a, b) in enumerate(self.offset_windows)]},
            "metrics": {"average_from": self.average_window[0]},
        }
        data.update({k: v for k, v in self.base.items()})
        return RunScenario.from_dict(data)

    def config(self) -> dict[str, Any]:
        return {"study": "model_comparison", "name": self.name, "duration": self.duration,
                "output_step": self.output_step, "cases": list(self.cases), "gaits": list(self.gaits),
                "current_ratio": self.current_ratio, "current_direction": self.current_direction,
                "average_window": list(self.average_window), "offset_fraction": self.offset_fraction,
                "offset_windows": [list(w) for w in self.offset_windows], **self.base,
                "table_2_4": {str(k): {"max_link_angle": math.radians(v[0]), "frequency": math.radians(v[1]),
                                       "phase_shift": math.radians(v[2])} for k, v in TABLE_2_4.items()
                              if k in self.cases}}


#: the signals a row of the study needs
_ROW_SIGNALS = ("speed", "speed_rel", "v_t_rel", "p_x", "p_y", "theta")


def _row(args, sc, ds, r: int) -> dict[str, Any]:
    """The table row of simulation ``r`` of the study's batch Dataset ``ds``."""
    from ..metrics import time_average
    study, case, gait, model, current = args
    t_all = ds["time"].values
    t_end = float(ds["t_end"].values[r])
    t = t_all[:int(np.searchsorted(t_all, t_end, side="right"))] if np.isfinite(t_end) else t_all[:0]
    sig = {k: ds[k].values[r, :len(t)] for k in _ROW_SIGNALS}
    t0, t1 = study.average_window
    full = len(t) > 0 and t[-1] >= t1
    stride = max(1, int(round(0.1 / study.output_step)))
    wall = float(ds["wall_time_s"].values[r]) if "wall_time_s" in ds else float("nan")
    return {
        "case": case, "gait": gait, "model": model, "current": list(current),
        "amplitude": sc.gait.amplitude, "status": str(ds["status"].values[r]), "message": str(ds["message"].values[r]),
        "mean_speed": time_average(t, sig["speed"], t0, t1) if full else float("nan"),
        "mean_speed_rel": time_average(t, sig["speed_rel"], t0, t1) if full else float("nan"),
        "mean_v_t_rel": time_average(t, sig["v_t_rel"], t0, t1) if full else float("nan"),
        "wall_time_s": wall,
        "trajectory": {k: sig[k][::stride].tolist() for k in ("p_x", "p_y", "theta", "speed")} | {
            "t": t[::stride].tolist()},
    }


def _map(jobs: int, tasks: list, report: Callable[[dict], None], *, store: Path | None = None, bar=None,
         kept: list | None = None) -> list[dict]:
    """Every run of ``tasks`` in batched compiled calls on the scheduler in force
    (:func:`uwsnake.engine.run_dataset`: all cores busy locally, or chunks on a Dask cluster), as
    one chunk; ``store`` receives the runs that finished when Ctrl-C interrupts (a re-run
    resumes after them); the Dataset is appended to ``kept``. ``jobs`` is kept for the command
    line."""
    from ..engine import current, run_dataset
    scenarios = [t[0].run_dict(*t[1:]) for t in tasks]
    # --chunk-size N: chunks of N runs, each written as it finishes (as a sweep's)
    ds = run_dataset(scenarios, signals=list(_ROW_SIGNALS), block_outputs=False, desc=f"{tasks[0][0].name}",
                     store=store, bar=bar, default_chunk=len(scenarios),
                     write_chunks="each" if current().chunk_size else "interrupted")
    if kept is not None:
        kept.append(ds)
    rows = []
    for r, (task, sc) in enumerate(zip(tasks, scenarios)):
        rows.append(_row(task, sc, ds, r))
        report(rows[-1])
    return rows


def run_model_comparison(data: Mapping[str, Any], out_dir: Path, *, jobs: int = 1, verbose: bool | None = None) -> int:
    """Run the study and write summary.json, speeds.csv, speeds.md and figures/.

    Ctrl-C writes the runs that had finished to ``out_dir/chunks`` and a summary "interrupted";
    running the same command again resumes after them. (A finished phase is not written: its
    27 MB of signals would cost more time than they save; with ``--chunk-size`` every chunk is
    written as it finishes.) Returns the
    exit status: 0 when every run succeeded, 1 otherwise (files are written anyway).
    """
    from ..engine import clear_batch_outputs, interrupted_summary
    from ..progress import enabled, progress
    study = ComparisonStudy.from_dict(data)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    clear_batch_outputs(out_dir, ["speeds.csv", "speeds.md", "report.html",
                                  *(f"figures/case{c}-{g.replace('_', '-')}.png" for c in TABLE_2_4 for g in GAITS)])
    verbose = enabled() if verbose is None else verbose
    total = len(study.cases) * len(study.gaits) * len(MODELS) * 2
    done = [0]
    store = out_dir / "chunks"

    with progress(total=total, desc=study.name) as bar, \
            interrupted_summary(out_dir, scenario=study.name, total=total, store=store, config=study.config(),
                                what="runs"):
        def report(row):
            done[0] += 1
            if verbose:
                cur = "current" if any(row["current"]) else "still water"
                bar.write(f"[{done[0]:>2}/{total}] case {row['case']} {row['gait']:<18} {row['model']:<16} "
                          f"{cur:<11} v = {100 * row['mean_speed']:.3f} cm/s {row['status']}")

        phases: list = []
        still = _map(jobs, [(study, c, g, m, (0.0, 0.0)) for c in study.cases for g in study.gaits
                            for m in MODELS], report, store=store, bar=bar, kept=phases)
        comp_speed = {(r["case"], r["gait"]): r["mean_speed"] for r in still if r["model"] == "complex"}
        cd = study.current_direction
        currents = {}
        for key, v in comp_speed.items():
            mag = study.current_ratio * (v if math.isfinite(v) else 0.0)
            currents[key] = (mag * math.cos(cd), mag * math.sin(cd))
        try:
            moving = _map(jobs, [(study, c, g, m, currents[(c, g)]) for c in study.cases for g in study.gaits
                                 for m in MODELS], report, store=store, bar=bar)
        except KeyboardInterrupt:                   # the still-water phase is kept too
            from ..engine import write_chunk
            from ..runner import _sigint_deferred
            with _sigint_deferred():
                write_chunk(store, phases[0])
            raise
    rows = still + moving
    failed = [r for r in rows if r["status"] != "ok"]
    _write_tables(out_dir, study, rows)
    files = ["speeds.csv", "speeds.md"]
    if study.figures:
        files += _write_figures(out_dir, study, moving, jobs=jobs)
    status = "failed" if failed else "ok"
    message = "; ".join(f"case {r['case']} {r['gait']} {r['model']}: {r['message']}" for r in failed)
    metrics = {"runs": [{k: v for k, v in r.items() if k != "trajectory"} for r in rows],
               "n_runs": len(rows), "n_failed": len(failed)}
    write_summary(out_dir, scenario=study.name, status=status, message=message, metrics=metrics,
                  config=study.config(), extra={"files": files})
    return 1 if failed else 0


def _write_tables(out_dir: Path, study: ComparisonStudy, rows: list[dict]) -> None:
    import csv
    with open(out_dir / "speeds.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["case", "gait", "model", "current_x", "current_y", "amplitude", "mean_speed",
                    "mean_speed_rel", "status"])
        for r in rows:
            w.writerow([r["case"], r["gait"], r["model"], f"{r['current'][0]:.8g}", f"{r['current'][1]:.8g}",
                        f"{r['amplitude']:.8g}", f"{r['mean_speed']:.8g}", f"{r['mean_speed_rel']:.8g}", r["status"]])
    idx = {(r["case"], r["gait"], r["model"], bool(any(r["current"]))): r for r in rows}
    t0, t1 = study.average_window
    lines = ["# Model comparison (thesis Section 2.4.4)", "",
             f"Average speed v̄ = time mean of |ṗ| over t ∈ [{t0:g} s, {t1:g} s], cm/s. "
             f"Current: {study.current_ratio:g} × the complex model's still-water v̄ of the case, "
             f"direction {math.degrees(study.current_direction):g}° from the x axis. "
             "`rel` is the speed relative to the water, |ṗ − v_c|.", ""]
    for gait in study.gaits:
        lines += [f"## {gait.replace('_', ' ')}", "",
                  "| case | θ_max [deg] | ω [deg/s] | δ [deg] | α_comp [deg] | α_simp [cm] | v̄_comp | v̄_simp | "
                  "simp/comp | V_c | v̄_comp (current) | v̄_comp rel | v̄_simp (current) | v̄_simp rel |",
                  "|" + "---|" * 14]
        for c in study.cases:
            th, w, d = TABLE_2_4[c]
            sc, ss = idx[(c, gait, "complex", False)], idx[(c, gait, "control_oriented", False)]
            mc = idx.get((c, gait, "complex", True))
            ms = idx.get((c, gait, "control_oriented", True))
            vc = math.hypot(*mc["current"]) if mc else float("nan")
            f = lambda v: f"{100 * v:.2f}" if math.isfinite(v) else "failed"  # noqa: E731
            lines.append(
                f"| {c} | {th:g} | {w:g} | {d:g} | {math.degrees(sc['amplitude']):.2f} | {100 * ss['amplitude']:.2f} "
                f"| {f(sc['mean_speed'])} | {f(ss['mean_speed'])} | {ss['mean_speed'] / sc['mean_speed']:.3f} "
                f"| {100 * vc:.2f} | {f(mc['mean_speed'])} | {f(mc['mean_speed_rel'])} "
                f"| {f(ms['mean_speed'])} | {f(ms['mean_speed_rel'])} |")
        lines.append("")
    (out_dir / "speeds.md").write_text("\n".join(lines) + "\n")


def _figure_jobs(out_dir: Path, study: ComparisonStudy, rows: list[dict]) -> list[tuple[str, str, dict]]:
    """(file name, title, {model label: trajectory}) of every figure of the study."""
    jobs = []
    for c in study.cases:
        for gait in study.gaits:
            runs = {r["model"].replace("_", "-"): r["trajectory"] for r in rows
                    if r["case"] == c and r["gait"] == gait and len(r["trajectory"]["t"]) > 1}
            if runs:
                jobs.append((f"figures/case{c}-{gait.replace('_', '-')}.png",
                             f"Case {c}, {gait.replace('_', ' ')}, with current", runs))
    return jobs


def _draw_figures(out_dir: Path, jobs: list[tuple[str, str, dict]]) -> list[str]:
    """Draw and save the figures of ``jobs`` (in this process)."""
    from .. import plotting
    from ..sim.simulate import Result
    names = []
    for name, title, runs in jobs:
        results = {}
        for label, tr in runs.items():
            res = Result(t=np.asarray(tr["t"]), states=np.zeros((len(tr["t"]), 0)), state_names=())
            res.signals = {k: np.asarray(v) for k, v in tr.items() if k != "t"}
            res.units = {"p_x": "m", "p_y": "m", "theta": "rad", "speed": "m/s"}
            results[label] = res
        plotting.save_figure(plotting.comparison_figure(results, title=title), out_dir / name)
        names.append(name)
    return names


def _write_figures(out_dir: Path, study: ComparisonStudy, rows: list[dict], *, jobs: int = 1) -> list[str]:
    """The comparison figure of every case and gait (with current), Figs. 2.6–2.13.

    Rendering them (Matplotlib, ~0.3 s each) takes longer than the 56 simulations, so with
    ``jobs`` > 1 they are split over ``jobs`` processes forked from this one (which has Matplotlib
    loaded already: no start-up cost); every file is the one this process would draw. They are
    drawn here where ``fork`` is not available, and when the machine has no idle core (1-minute
    load average above the number of cores − 0.5): measured side by side on this 2-core machine
    at a load of 6, two drawing processes took 1.1–1.3 × as long as one (docs/batch.md)."""
    import multiprocessing as mp
    todo = _figure_jobs(out_dir, study, rows)
    cpus = os.cpu_count() or 1
    n = max(1, min(jobs, len(todo), cpus))
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else 0.0
    if n == 1 or load > cpus - 0.5 or "fork" not in mp.get_all_start_methods():
        return _draw_figures(out_dir, todo)
    from concurrent.futures import ProcessPoolExecutor
    from .. import plotting  # noqa: F401  (imported before the fork: the workers inherit it)
    parts = [todo[k::n] for k in range(n)]
    with ProcessPoolExecutor(n - 1, mp_context=mp.get_context("fork")) as pool:
        futs = [pool.submit(_draw_figures, out_dir, part) for part in parts[1:]]
        _draw_figures(out_dir, parts[0])                       # this process draws its share meanwhile
        for f in futs:
            f.result()
    return [name for name, _, _ in todo]
