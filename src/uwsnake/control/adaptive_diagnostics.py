"""Diagnostics of the Chapter 5 adaptive loop, computed after a run from logged signals.

* :func:`persistence_of_excitation` — why an estimate converges for one gait and not another
  (Remarks 5.3, 5.4): the smallest eigenvalue of the regressor's Gramian over sliding windows.
* :func:`saturation_diagnostic` — how close the saturating offset g2(φ0) of (5.1) came to
  saturation, where u_φ of (5.24) ∝ 1/g2' grows without bound.
* :func:`lyapunov_functions` — V of (5.5) and V2 of (5.18) with their derived derivatives.
* :func:`adaptive_metrics` — all scalars for ``summary.json``.

Every function takes a :class:`uwsnake.sim.Result` filled by :func:`uwsnake.sim.logging.log_signals`
for a loop built with :func:`uwsnake.control.adaptive.adaptive_blocks`.
"""

from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

from ..sim.simulate import Result

__all__ = ["regressor_gramians", "persistence_of_excitation", "saturation_diagnostic", "lyapunov_functions",
           "adaptive_metrics", "SATURATION_WARN_SLOPE"]

#: g2'(φ0) below this counts as "near saturation" (g2 beyond 87 % of ±φ0,max; the gain of (5.24) ×4).
SATURATION_WARN_SLOPE = 0.25


def _trapz_windows(t: np.ndarray, y: np.ndarray, window: float) -> tuple[np.ndarray, np.ndarray]:
    """Mean of ``y`` (T, ...) over the windows [t_k − window, t_k] (trapezoidal rule), for t_k ≥ t_0 + window."""
    dt = np.diff(t)
    inc = 0.5 * (y[1:] + y[:-1]) * dt.reshape((-1,) + (1,) * (y.ndim - 1))
    cum = np.concatenate([np.zeros((1,) + y.shape[1:]), np.cumsum(inc, axis=0)])
    ends = np.flatnonzero(t >= t[0] + window - 1e-9)
    starts = np.searchsorted(t, t[ends] - window - 1e-9)
    span = (t[ends] - t[starts]).reshape((-1,) + (1,) * (y.ndim - 1))
    return t[ends], (cum[ends] - cum[starts]) / span


def _regressor_outer(result: Result, which: str) -> np.ndarray:
    """Φ Φᵀ at each sample (T, 2, 2) for the velocity regressor [β_λ,1, β_λ,2] or the joint regressor β."""
    if which == "velocity":
        b1 = np.column_stack([result["regressor_beta1_x"], result["regressor_beta1_y"]])
        b2 = np.column_stack([result["regressor_beta2_x"], result["regressor_beta2_y"]])
        return np.einsum("ti,tj->tij", b1, b1) + np.einsum("ti,tj->tij", b2, b2)
    if which == "joint":
        th = result["theta"]
        d = np.column_stack([np.cos(th), np.sin(th)])
        return (result["joint_regressor_norm"] ** 2)[:, None, None] * np.einsum("ti,tj->tij", d, d)
    raise ValueError(f"which = {which!r}: must be 'velocity' or 'joint'")


def regressor_gramians(result: Result, *, which: str = "velocity", window: float = 20.0):
    """Sliding-window Gramians ``G(t) = (1/T_w) ∫_{t−T_w}^{t} Φ Φᵀ dτ`` of a regressor.

    ``which = "velocity"``: Φ = [β_λ,1, β_λ,2] of (5.17) (2×2); ``"joint"``: Φ = β of (5.2)
    (β βᵀ = |X_t|² d dᵀ with d = [cos θ, sin θ]). The estimate error obeys a linear time-varying
    system driven by Φ; it converges in every direction only if ``λ_min(G)`` stays bounded away
    from zero (persistence of excitation).

    Returns ``(t, eigenvalues (K, 2) ascending, eigenvectors (K, 2, 2))`` at the window ends ``t``.
    """
    if not (window > 0):
        raise ValueError(f"window = {window!r}: must be > 0 (s)")
    t = np.asarray(result.t, dtype=float)
    if t[-1] - t[0] < window:
        raise ValueError(f"window = {window:g} s: longer than the run ({t[-1] - t[0]:g} s)")
    te, G = _trapz_windows(t, _regressor_outer(result, which), window)
    w, v = np.linalg.eigh(G)
    return te, w, v


def persistence_of_excitation(result: Result, *, window: float = 20.0, start: float | None = None) -> dict[str, float]:
    """Persistence-of-excitation scalars of both regressors.

    For each regressor (``velocity``: [β_λ,1, β_λ,2] of (5.17); ``joint``: β of (5.2)), over the
    windows ending after ``start`` (default: the second half of the run):

    ``pe_<which>_min_eig``
        smallest λ_min(G) over the windows (units of Φ²): 0 means one direction of the current
        is never seen, and that component of the estimate does not converge;
    ``pe_<which>_final_min_eig`` / ``pe_<which>_final_max_eig``
        eigenvalues of the last window's Gramian;
    ``pe_<which>_ratio``
        final λ_min/λ_max (0: rank-deficient, 1: isotropic excitation);
    ``pe_<which>_weak_direction_deg``
        direction (inertial frame, degrees in (−90, 90]) of the least excited current component;
    ``pe_<which>_best_min_eig`` / ``pe_<which>_best_time``
        the largest λ_min(G) of any window of the whole run and where that window ends (turning
        excites during the transient only: compare with ``pe_<which>_min_eig``);
    ``pe_<which>_run_min_eig``
        λ_min of the Gramian of the whole run (0: that direction was never excited at all).

    For N = 10 and δ = 40° the sum ēᵀΦ(λ) vanishes identically, so X_n ≡ 0 without turning: the
    velocity regressor only sees the current along the heading and ``pe_velocity_ratio`` ≈ 0;
    δ = 50° or turning (φ0 ≠ 0, θ changing) excite the other direction (Section 5.4.2).
    """
    t = np.asarray(result.t, dtype=float)
    t0 = t[0] + 0.5 * (t[-1] - t[0]) if start is None else float(start)
    out: dict[str, float] = {"pe_window": float(window)}
    for which in ("velocity", "joint"):
        te, w, v = regressor_gramians(result, which=which, window=window)
        sel = te >= t0 - 1e-9
        if not np.any(sel):
            sel = np.zeros_like(te, dtype=bool)
            sel[-1] = True
        kb = int(np.argmax(w[:, 0]))
        _, whole = _trapz_windows(np.asarray(result.t, dtype=float), _regressor_outer(result, which),
                                  float(result.t[-1] - result.t[0]))
        run_lo = float(np.linalg.eigvalsh(whole[-1])[0])
        lo, hi = w[-1]
        weak = v[-1][:, 0]
        ang = math.degrees(math.atan2(weak[1], weak[0]))
        ang = ang - 180.0 if ang > 90.0 else (ang + 180.0 if ang <= -90.0 else ang)
        out.update({f"pe_{which}_min_eig": float(w[sel, 0].min()), f"pe_{which}_final_min_eig": float(lo),
                    f"pe_{which}_final_max_eig": float(hi),
                    f"pe_{which}_ratio": float(lo / hi) if hi > 0 else 0.0,
                    f"pe_{which}_weak_direction_deg": ang, f"pe_{which}_best_min_eig": float(w[kb, 0]),
                    f"pe_{which}_best_time": float(te[kb]), f"pe_{which}_run_min_eig": run_lo})
    return out


def saturation_diagnostic(result: Result, *, phi0_max: float | None = None,
                          warn_slope: float = SATURATION_WARN_SLOPE) -> dict[str, Any]:
    """How close g2(φ0) = φ0,max tanh(φ0/φ0,max) of (5.1) came to saturation.

    Returns ``offset_slope_min`` (min of g2'(φ0) = ``offset_slope``), ``offset_slope_min_time``,
    ``phi0_max_abs`` (max |φ0|, m), ``phi0_max_ratio`` (max |φ0|/φ0,max if ``phi0_max`` is given or
    in ``result.config["control"]``), ``u_phi0_max_abs`` (max |u_φ|, m/s²), ``offset_gain_min_abs``
    (min |divisor of u_φ|), ``offset_saturated`` (bool: g2' fell below ``warn_slope``, or the run
    was stopped by :class:`uwsnake.control.adaptive.OffsetSaturationError`) and ``message``
    (a one-line explanation, empty when nothing happened) for the run's warnings.
    """
    slope = np.asarray(result["offset_slope"], dtype=float)
    phi0 = np.asarray(result["phi0"], dtype=float)
    k = int(np.argmin(slope))
    if phi0_max is None:
        phi0_max = (result.config.get("control") or {}).get("phi0_max")
    out: dict[str, Any] = {
        "offset_slope_min": float(slope[k]), "offset_slope_min_time": float(result.t[k]),
        "phi0_max_abs": float(np.max(np.abs(phi0))),
        "phi0_max_ratio": float(np.max(np.abs(phi0)) / phi0_max) if phi0_max else None,
        "u_phi0_max_abs": float(np.max(np.abs(result["u_phi0"]))),
        "offset_gain_min_abs": float(np.min(np.abs(result["offset_gain"]))),
    }
    stopped = (not result.ok) and "OffsetSaturationError" in result.message
    out["offset_saturated"] = bool(stopped or slope[k] < warn_slope)
    if stopped:
        out["message"] = f"offset saturation stopped the run: {result.message}"
    elif slope[k] < warn_slope:
        out["message"] = (f"joint offset near saturation: g2'(phi0) fell to {slope[k]:.3g} at t = {result.t[k]:.4g} s "
                          f"(phi0 = {phi0[k]:.4g} m"
                          + (f" = {phi0[k] / phi0_max:.3g} phi0_max" if phi0_max else "")
                          + f"), where u_phi of (5.24) ~ 1/g2' is amplified x{1 / max(slope[k], 1e-300):.3g}; "
                          "consider control.compensate_lambda_ddot = true or a larger control.phi0_max")
    else:
        out["message"] = ""
    return out


def lyapunov_functions(result: Result, *, current: Sequence[float], n_links: int, gains,
                       robot=None) -> dict[str, np.ndarray]:
    """V of (5.5) and V2 of (5.18) along a run, with the derivatives the design gives them.

    ``V = |ξ1|²/2 + |ξ2|²/2 + |v_c − θ̂|²/(2γ_1)``, ``V̇ = −k_1|ξ1|² − k_2|ξ2|²`` (ξ1 = φ̃, ξ2 = φ̃̇ + k_1 φ̃);
    ``V2 = z1²/2 + z2²/2 + |v_c − θ̂_λ|²/(2γ_2)``, ``V̇2 = −(c_t/m + k_λ,1) z1² − k_λ,2 z2²`` — the latter
    only on Γ3 (φ = φ_ref, v_φ = φ̇_ref). ``current`` is the true v_c (the controllers never see it);
    ``gains`` an :class:`~uwsnake.control.adaptive.AdaptiveGains`; c_t/m from ``robot``
    (:class:`~uwsnake.params.RobotParameters`) or else ``result.config["robot"]``.
    Returns arrays ``V_joint``, ``dV_joint``, ``V_velocity``, ``dV_velocity``.
    """
    vc = np.asarray(current, dtype=float)
    k = n_links - 1
    phi = np.column_stack([result[f"phi_{i}"] for i in range(1, k + 1)])
    dphi = np.column_stack([result[f"phi_dot_{i}"] for i in range(1, k + 1)])
    ref = np.column_stack([result[f"phi_ref_{i}"] for i in range(1, k + 1)])
    dref = np.column_stack([result[f"dphi_ref_{i}"] for i in range(1, k + 1)])
    xi1 = phi - ref
    xi2 = (dphi - dref) + gains.k_1 * xi1
    ej = vc[None, :] - np.column_stack([result["current_estimate_joint_x"], result["current_estimate_joint_y"]])
    a, b = np.sum(xi1 * xi1, axis=1), np.sum(xi2 * xi2, axis=1)
    V = 0.5 * a + 0.5 * b + np.sum(ej * ej, axis=1) / (2 * gains.gamma_1)
    dV = -gains.k_1 * a - gains.k_2 * b
    if robot is not None:
        ct_m = robot.c_t / robot.link_mass
    else:
        cfg = (result.config or {}).get("robot")
        if not cfg:
            raise ValueError("lyapunov_functions: give robot= or a result whose config has the robot parameters")
        ct_m = cfg["c_t"] / cfg["link_mass"]
    z1, z2 = np.asarray(result["velocity_error"]), np.asarray(result["lambda_dot_error"])
    ev = vc[None, :] - np.column_stack([result["current_estimate_velocity_x"], result["current_estimate_velocity_y"]])
    V2 = 0.5 * z1 ** 2 + 0.5 * z2 ** 2 + np.sum(ev * ev, axis=1) / (2 * gains.gamma_2)
    dV2 = -(ct_m + gains.k_lambda_1) * z1 ** 2 - gains.k_lambda_2 * z2 ** 2
    return {"V_joint": V, "dV_joint": dV, "V_velocity": V2, "dV_velocity": dV2}


def _tail(result: Result, frac: float) -> np.ndarray:
    t = result.t
    return t >= t[0] + (1.0 - frac) * (t[-1] - t[0]) - 1e-9


def adaptive_metrics(result: Result, *, current: Sequence[float] | None = None, window: float = 20.0,
                     tail: float = 0.1, phi0_max: float | None = None) -> dict[str, Any]:
    """Scalars for ``summary.json`` of a Chapter 5 run.

    Over the last ``tail`` fraction of the run: ``speed_error_final`` (|v_t − v_ref| at the end),
    ``speed_error_tail_max``, ``joint_error_norm_final`` / ``_tail_max``, ``orientation_error_final_deg`` /
    ``_tail_max_deg`` (|θ − θ_ref|), the final estimates ``current_estimate_velocity_final`` and
    ``current_estimate_joint_final`` and — with the true ``current`` (default:
    ``result.config["current"]["velocity"]``) — their errors ``*_error`` (|v_c − θ̂|, m/s). Plus
    :func:`persistence_of_excitation` and :func:`saturation_diagnostic` (``message`` as
    ``saturation_message``). The run's status is not changed; a non-empty ``saturation_message``
    belongs in its warnings.
    """
    if current is None:
        current = ((result.config or {}).get("current") or {}).get("velocity")
    sel = _tail(result, tail)
    z1 = np.abs(np.asarray(result["velocity_error"]))
    je = np.asarray(result["joint_error_norm"])
    oe = np.degrees(np.abs(np.asarray(result["orientation_error"])))
    est_v = np.array([result["current_estimate_velocity_x"][-1], result["current_estimate_velocity_y"][-1]])
    est_j = np.array([result["current_estimate_joint_x"][-1], result["current_estimate_joint_y"][-1]])
    out: dict[str, Any] = {
        "speed_error_final": float(z1[-1]), "speed_error_tail_max": float(z1[sel].max()),
        "joint_error_norm_final": float(je[-1]), "joint_error_norm_tail_max": float(je[sel].max()),
        "orientation_error_final_deg": float(oe[-1]), "orientation_error_tail_max_deg": float(oe[sel].max()),
        "lambda_dot_final": float(result["lambda_dot"][-1]),
        "current_estimate_velocity_final": est_v.tolist(), "current_estimate_joint_final": est_j.tolist(),
    }
    if current is not None:
        vc = np.asarray(current, dtype=float)
        out["current_estimate_velocity_error"] = float(np.linalg.norm(vc - est_v))
        out["current_estimate_joint_error"] = float(np.linalg.norm(vc - est_j))
    if result.t[-1] - result.t[0] >= window:
        out.update(persistence_of_excitation(result, window=window))
    sat = saturation_diagnostic(result, phi0_max=phi0_max)
    out["saturation_message"] = sat.pop("message")
    out.update(sat)
    return out
