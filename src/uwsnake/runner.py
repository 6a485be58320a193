"""Run a validated scenario end to end: simulate, log, compute metrics, write files and plots."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from .io import write_summary, write_timeseries
from .metrics import path_following_metrics, run_metrics, set_based_metrics, vhc_metrics
from .scenarios.run import RunScenario, build_loop
from .sim.logging import log_signals
from .sim.simulate import Result, simulate

__all__ = ["RunOutcome", "simulate_scenario", "execute_run"]


@dataclass
class RunOutcome:
    """A finished run: the result, its metrics and the files written."""

    result: Result
    metrics: dict[str, Any]
    files: list[Path] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return self.result.ok


def simulate_scenario(sc: RunScenario, *, progress: Callable[[float], None] | None = None,
                      block_outputs: bool = True) -> RunOutcome:
    """Simulate ``sc`` and compute its metrics (no files)."""
    loop = build_loop(sc)
    t0 = time.perf_counter()
    result = simulate(loop, sc.duration, output_step=sc.output_step, solver=sc.solver, progress=progress)
    wall = time.perf_counter() - t0
    log_signals(loop, result, block_outputs=block_outputs)
    result.config = sc.config()
    try:
        metrics = _metrics(sc, result)
    except (KeyError, ValueError, ArithmeticError) as exc:      # never lose the run over a metric
        metrics = {"metrics_error": f"{type(exc).__name__}: {exc}"}
    metrics["wall_time_s"] = wall
    return RunOutcome(result=result, metrics=metrics)


def _metrics(sc: RunScenario, result: Result) -> dict[str, Any]:
    """Run metrics plus those of the scenario's guidance layer."""
    metrics = run_metrics(result, average_from=sc.average_from, n_joints=sc.robot.n_links - 1)
    if sc.adaptive:
        from .control.adaptive_diagnostics import adaptive_metrics
        extra = adaptive_metrics(result)
        message = extra.pop("saturation_message", "")
        if message:
            metrics["warnings"] = [message]
        metrics.update(extra)
    elif sc.path_following:
        import numpy as np
        path = sc.guidance.path
        result.signals["path_error"] = np.array([path.distance((x, y)) for x, y in zip(result["p_x"], result["p_y"])])
        result.units["path_error"] = "m"
        metrics.update(vhc_metrics(result, current=sc.current))
    elif sc.vhc:
        metrics.update(vhc_metrics(result, current=sc.current, path=False))
    elif sc.set_based:
        metrics.update(set_based_metrics(result))
    elif sc.guidance is not None:
        # the forward speed through the water, as the model defines it (the crab angle (3.15) needs it)
        speed = "v_t_rel" if sc.model == "control_oriented" else "speed_rel"
        metrics.update(path_following_metrics(result, path_angle=sc.guidance.direction, current=sc.current,
                                              speed_signal=speed))
    return metrics


def execute_run(sc: RunScenario, out_dir: Path, *, progress: Callable[[float], None] | None = None,
                plots: bool = True, animation: bool = False) -> RunOutcome:
    """Simulate ``sc`` and write ``summary.json``, ``timeseries.csv`` and figures into ``out_dir``.

    Files are written also when the simulation fails; they hold what was computed.
    """
    out = simulate_scenario(sc, progress=progress)
    out_dir = Path(out_dir)
    res = out.result
    out.files.append(write_timeseries(out_dir, res))
    if plots and len(res.t) > 1:
        from . import plotting
        fig = plotting.overview_figure(res)
        out.files.append(plotting.save_figure(fig, out_dir / "overview.png"))
        if sc.adaptive:
            fig = plotting.adaptive_figure(res)
            out.files.append(plotting.save_figure(fig, out_dir / "adaptive.png"))
        elif sc.vhc:
            fig = plotting.manoeuvring_figure(res, sc.guidance.path if sc.path_following else None)
            out.files.append(plotting.save_figure(fig, out_dir / "manoeuvring.png"))
        elif sc.set_based:
            fig = plotting.obstacle_figure(res, sc.guidance, out.metrics)
            out.files.append(plotting.save_figure(fig, out_dir / "obstacle_avoidance.png"))
        elif sc.guidance is not None:
            fig = plotting.path_following_figure(res, out.metrics)
            out.files.append(plotting.save_figure(fig, out_dir / "path_following.png"))
    if animation and len(res.t) > 1:
        from . import plotting
        out.files.append(plotting.animate(res, out_dir / "animation.gif"))
    extra = {"units": {k: v for k, v in res.units.items()},
             "warnings": list(sc.warnings) + list(out.metrics.pop("warnings", []))}
    out.files.insert(0, write_summary(out_dir, scenario=sc.name, status=res.status, message=res.message,
                                      metrics=out.metrics, config=res.config, extra=extra))
    return out
