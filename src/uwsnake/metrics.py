"""Scalar figures of merit computed from a Result (time-weighted, DESIGN.md §4)."""

from __future__ import annotations

import numpy as np
from scipy.integrate import trapezoid

from .sim.simulate import Result

__all__ = ["time_average", "run_metrics", "path_following_metrics", "vhc_metrics", "set_based_metrics"]


def time_average(t: np.ndarray, y: np.ndarray, t0: float, t1: float | None = None) -> float:
    """Time mean of ``y`` over ``[t0, t1]`` by the trapezoidal rule on the samples inside.

    Returns NaN when fewer than two samples fall in the window.
    """
    t = np.asarray(t)
    t1 = t[-1] if t1 is None else t1
    mask = (t >= t0 - 1e-9) & (t <= t1 + 1e-9)
    if mask.sum() < 2:
        return float("nan")
    tm = t[mask]
    return float(trapezoid(np.asarray(y)[mask], tm) / (tm[-1] - tm[0]))


def run_metrics(result: Result, *, average_from: float, n_joints: int) -> dict[str, float | list[float]]:
    """Metrics of a gait run: average speeds over ``[average_from, end]``, distance, final pose, tracking.

    ``mean_speed`` is the thesis's v̄, the time mean of |ṗ| (Section 2.4.4); ``mean_speed_rel``
    the same for the velocity relative to the water.
    """
    t = result.t
    if len(t) < 2:
        return {}
    m: dict[str, float | list[float]] = {"t_end": float(t[-1]), "average_from": average_from}
    for key, sig in (("mean_speed", "speed"), ("mean_speed_rel", "speed_rel"), ("mean_v_t", "v_t"),
                     ("mean_v_n", "v_n"), ("mean_v_t_rel", "v_t_rel")):
        m[key] = time_average(t, result[sig], average_from)
    m["distance"] = float(trapezoid(result["speed"], t))
    m["final_position"] = [float(result["p_x"][-1]), float(result["p_y"][-1])]
    m["final_theta"] = float(result["theta"][-1])
    m["final_theta_head"] = float(result["theta_head"][-1])
    if "phi_ref_1" in result.signals:
        err = np.column_stack([result[f"phi_{i}"] - result[f"phi_ref_{i}"] for i in range(1, n_joints + 1)])
        mask = t >= average_from
        m["joint_error_rms"] = float(np.sqrt(np.mean(err[mask] ** 2))) if mask.any() else float("nan")
    m["rhs_evaluations"] = result.n_rhs
    return m


def path_following_metrics(result: Result, *, path_angle: float, current, settle_fraction: float = 0.25,
                           speed_signal: str = "v_t_rel") -> dict[str, float]:
    """Cross-track statistics and crab angles over the last ``settle_fraction`` of the run.

    ``crab_angle_achieved`` is the time mean of θ − γ (γ the path angle); ``crab_angle_predicted``
    is (3.15) with the mean forward speed through the water (``speed_signal``) over the same
    window and the current component across the path.
    """
    import math

    from .guidance.ilos import crab_angle
    t = result.t
    if len(t) < 2 or "cross_track_error" not in result.signals:
        return {}
    t0 = t[-1] - settle_fraction * (t[-1] - t[0])
    mask = t >= t0
    e = result["cross_track_error"][mask]
    c, s = math.cos(path_angle), math.sin(path_angle)
    v_cross = -s * current[0] + c * current[1]
    v_rel = time_average(t, result[speed_signal], t0)
    out = {"settle_window_start": float(t0),
           "cross_track_error_mean": time_average(t, result["cross_track_error"], t0),
           "cross_track_error_rms": float(np.sqrt(time_average(t, result["cross_track_error"] ** 2, t0))),
           "cross_track_error_max_abs": float(np.max(np.abs(e))),
           "cross_track_error_final": float(result["cross_track_error"][-1]),
           "crab_angle_achieved": time_average(t, result["theta"] - path_angle, t0),
           "forward_speed_rel_mean": v_rel}
    try:
        out["crab_angle_predicted"] = crab_angle(v_rel, v_cross)
    except ValueError:
        out["crab_angle_predicted"] = float("nan")
    return out


def vhc_metrics(result: Result, *, current, settle_fraction: float = 0.25, path: bool = True) -> dict[str, float]:
    """Path error, speed offset, heading error and current-estimate error over the last
    ``settle_fraction`` of a run (``path=False``: Stage 2 alone, no path error)."""
    t = result.t
    if len(t) < 2 or (path and "path_error" not in result.signals):
        return {}
    t0 = t[-1] - settle_fraction * (t[-1] - t[0])
    mask = t >= t0
    out = {"settle_window_start": float(t0),
           "v_t_rel_mean": time_average(t, result["v_t_rel"], t0),
           "v_ref_mean": time_average(t, result["v_ref"], t0),
           "speed_mean": time_average(t, result["speed"], t0),
           "lambda_dot_mean": time_average(t, result["lambda_dot"], t0)}
    if "heading_error" in result.signals:
        out["heading_error_mean"] = time_average(t, result["heading_error"], t0)
    if path:
        e = result["path_error"]
        out.update({"path_error_mean": time_average(t, e, t0),
                    "path_error_rms": float(np.sqrt(time_average(t, e ** 2, t0))),
                    "path_error_max_abs": float(np.nanmax(np.abs(e[mask]))),
                    "path_error_final": float(e[-1])})
    out["speed_offset"] = out["v_ref_mean"] - out["v_t_rel_mean"]
    if "current_estimate_x" in result.signals:
        ex = result["current_estimate_x"] - current[0]
        ey = result["current_estimate_y"] - current[1]
        out["current_estimate_final"] = [float(result["current_estimate_x"][-1]),
                                         float(result["current_estimate_y"][-1])]
        out["current_estimate_error_final"] = float(np.hypot(ex[-1], ey[-1]))
    return out


def set_based_metrics(result: Result, *, settle_fraction: float = 0.1) -> dict[str, float | list[float]]:
    """Minimum clearance, switches (count and times, from the guidance's held states) and the
    cross-track error over the last ``settle_fraction`` of the run."""
    t = result.t
    if len(t) < 2 or "clearance" not in result.signals:
        return {}
    n_sw = result["switches"]
    idx = np.flatnonzero(np.diff(n_sw) > 0) + 1
    times = sorted({float(v) for v in result["t_switch"][idx]})
    t0 = t[-1] - settle_fraction * (t[-1] - t[0])
    i_min = int(np.argmin(result["clearance"]))
    return {"min_clearance": float(result["clearance"][i_min]), "min_clearance_time": float(t[i_min]),
            "n_switches": int(n_sw[-1]), "switch_times": times,
            "time_in_avoidance": float(np.sum(np.diff(t) * (result["mode"][:-1] == 2))),
            "cross_track_error_final": float(result["cross_track_error"][-1]),
            "cross_track_error_rms_end": float(np.sqrt(time_average(t, result["cross_track_error"] ** 2, t0)))}
