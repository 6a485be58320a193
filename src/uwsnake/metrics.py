"""Scalar figures of merit computed from a Result (time-weighted, DESIGN.md §4)."""

from __future__ import annotations

import numpy as np
from scipy.integrate import trapezoid

from .sim.simulate import Result

__all__ = ["time_average", "run_metrics"]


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
