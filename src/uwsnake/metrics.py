"""Scalar figures of merit computed from a Result (time-weighted, DESIGN.md §4)."""

from __future__ import annotations

import math

import numpy as np
from scipy.integrate import trapezoid

from .sim.simulate import Result

__all__ = ["time_average", "run_metrics", "path_following_metrics", "vhc_metrics", "set_based_metrics",
           "detection_metrics", "power_metrics", "METRIC_UNITS", "metric_unit"]

#: SI unit of the metrics that are not named after a logged signal (``{j}``: the joint coordinate's
#: unit, rad or m). Other metrics take the unit of the signal they summarise (:func:`metric_unit`).
METRIC_UNITS: dict[str, str] = {
    "t_end": "s", "average_from": "s", "wall_time_s": "s", "rhs_evaluations": "1",
    "mean_speed": "m/s", "mean_speed_rel": "m/s", "distance": "m", "final_position": "m",
    "final_theta": "rad", "final_theta_head": "rad", "joint_error_rms": "{j}",
    "settle_window_start": "s", "crab_angle_achieved": "rad", "crab_angle_predicted": "rad",
    "crab_angle_equilibrium": "rad", "forward_speed_rel_mean": "m/s", "speed_offset": "m/s",
    "speed_mean": "m/s", "min_clearance": "m", "min_clearance_time": "s", "n_switches": "1",
    "switch_times": "s", "time_in_avoidance": "s", "speed_error_final": "m/s", "speed_error_tail_max": "m/s",
    "current_estimate_final": "m/s", "current_estimate_error_final": "m/s",
    "detections": "1", "track_error_at_min_clearance": "m", "track_error_final": "m",
    # the cost of the gait (run_metrics): joint power and distance through the water per energy
    "mean_joint_power": "W", "speed_per_power": "m/J",
    # a varying current (uwsnake.currents.current_tracking_metrics)
    "current_rate_max": "m/s^2", "current_estimate_bound": "m/s", "current_tracking_from": "s",
}

_METRIC_SUFFIXES = ("_end", "_mean", "_rms", "_max_abs", "_min_abs", "_final", "_tail_max", "_error", "_max", "_min")


def metric_unit(name: str, signal_units: dict[str, str] | None = None, *, joint_unit: str = "rad") -> str:
    """The unit of metric ``name`` ("" when unknown).

    From :data:`METRIC_UNITS`; a name ending in ``_deg`` is in degrees; otherwise the unit of the
    signal it summarises (``mean_v_t`` → ``v_t``, ``path_error_rms`` → ``path_error``), looked up in
    ``signal_units`` (a run's ``result.units``) and :func:`uwsnake.sim.logging.signal_unit`.
    """
    from .sim.logging import signal_unit
    if name in METRIC_UNITS:
        return METRIC_UNITS[name].format(j=joint_unit)
    if name.endswith("_deg"):
        return "deg"
    if name.endswith(("_time", "_times")):
        return "s"
    if name.endswith(("_ratio", "_fraction")):
        return "1"
    units = signal_units or {}
    candidates = [name]
    if name.startswith("mean_"):
        candidates.append(name[5:])
    stem = name
    for _ in range(3):
        for suf in _METRIC_SUFFIXES:
            if stem.endswith(suf) and len(stem) > len(suf):
                stem = stem[: -len(suf)]
                candidates.append(stem)
                break
    for c in candidates:
        if units.get(c):
            return units[c]
        u = signal_unit(c, joint_unit=joint_unit)
        if u:
            return u
    return ""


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
    if "u_1" in result.signals and "phi_dot_1" in result.signals:
        m.update(power_metrics(result, average_from=average_from, n_joints=n_joints,
                               mean_speed_rel=m["mean_speed_rel"]))
    m["rhs_evaluations"] = result.n_rhs
    return m


def power_metrics(result: Result, *, average_from: float, n_joints: int, mean_speed_rel: float) -> dict[str, float]:
    """The cost of a gait: ``mean_joint_power`` (W), the time mean over ``[average_from, end]`` of
    the power the joint actuators deliver, ``P = Σ_i |u_i φ̇_i|`` — the joint-torque term ``uᵀφ̇``
    of the power balance dT/dt = uᵀφ̇ + Σ f_D,i·v_i + τ_Rᵀθ̇ of (2.18) (joint torque N·m times
    joint rate rad/s; on the control-oriented model (2.33) joint force N times joint velocity m/s),
    each joint counted positive whichever its sign, since a joint motor does not recover energy
    (the same cost as the environments' reward, docs/envs.md) — and ``speed_per_power`` (m/J),
    ``mean_speed_rel / mean_joint_power``: the distance swum through the water per joule."""
    P = np.zeros_like(result.t, dtype=float)
    for i in range(1, n_joints + 1):
        P += np.abs(np.asarray(result[f"u_{i}"], dtype=float) * np.asarray(result[f"phi_dot_{i}"], dtype=float))
    power = time_average(result.t, P, average_from)
    return {"mean_joint_power": power,
            "speed_per_power": mean_speed_rel / power if power > 0 and math.isfinite(power) else float("nan")}


def path_following_metrics(result: Result, *, path_angle: float, current, settle_fraction: float = 0.25,
                           speed_signal: str = "v_t_rel") -> dict[str, float]:
    """Cross-track statistics and crab angles over the last ``settle_fraction`` of the run.

    ``crab_angle_achieved`` is the time mean of θ − γ (γ the path angle); ``crab_angle_predicted``
    is (3.15) with the mean forward speed through the water the run reached (``speed_signal``) over
    the same window and the current component across the path. (``uwsnake check-ilos`` evaluates
    (3.15) before any run, at the design speed (V_min + V_max)/2, so the two differ when the run's
    speed differs from the design speed.)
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
    out = {"min_clearance": float(result["clearance"][i_min]), "min_clearance_time": float(t[i_min]),
           "n_switches": int(n_sw[-1]), "switch_times": times,
           "time_in_avoidance": float(np.sum(np.diff(t) * (result["mode"][:-1] == 2))),
           "cross_track_error_final": float(result["cross_track_error"][-1]),
           "cross_track_error_rms_end": float(np.sqrt(time_average(t, result["cross_track_error"] ** 2, t0)))}
    if "detections" in result.signals:
        out.update(detection_metrics(result, i_min))
    return out


def detection_metrics(result: Result, i_min: int) -> dict[str, float | list[float]]:
    """Of a run with the obstacle range sensor: detections per obstacle (sensor samples with a
    detection), the time of each obstacle's first detection (s; NaN if never seen), the track
    error (m) at the time of minimum clearance and at the end."""
    counts, first = [], []
    j = 1
    while f"track_{j}_status" in result.signals:
        status = result[f"track_{j}_status"]
        seen = np.flatnonzero(status > 0)
        first.append(float(result[f"track_{j}_time"][seen[0]]) if seen.size else math.nan)
        counts.append(int(result[f"track_{j}_detections"][-1]) if f"track_{j}_detections" in result.signals else 0)
        j += 1
    err = result["track_error"]
    return {"detections": counts, "first_detection_times": first,
            "track_error_at_min_clearance": float(err[i_min]), "track_error_final": float(err[-1])}
