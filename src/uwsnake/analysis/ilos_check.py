"""Theorem 3.1 check: the conditions (3.14) on Δ and σ, and the predicted crab angle (3.15).

The theorem is stated for the control-oriented model (3.5); its X and Y are the model's
``X = ε (c_n/m − λ1)``, ``Y = −c_n/m`` (erratum: the printed c_m is c_n) with ε from (3.3) and the
robot's λ1 — also for complex-model scenarios, whose control-oriented counterpart it describes.
The speed bounds V_min, V_max and the current bound V_c,max come from ``[guidance]``
(``v_min``, ``v_max``, ``v_c_max``) when given; otherwise V_min = V_max = the averaged relative
forward speed (2.63) of the gait and V_c,max = |v_c| of the scenario. With those estimates the
Section 3.5 example gives Δ > 3.9 m, as the thesis states. The theorem is sufficient, not
necessary: that example converges with Δ = 0.9 m.
"""

from __future__ import annotations

import math
from typing import Any

from ..guidance.ilos import crab_angle, ilos_equilibrium
from ..scenarios.guidance import epsilon_3_3
from ..scenarios.reader import ScenarioError
from ..scenarios.run import RunScenario
from .averaging import relative_forward_speed
from .report import control_oriented_gait

__all__ = ["check_ilos", "lookahead_bound"]


def lookahead_bound(X: float, Y: float, v_min: float, v_max: float, v_c_max: float, sigma: float) -> float:
    """Right-hand side of (3.14a), m (infinite when σ violates (3.14b))."""
    den = v_min - v_c_max - sigma
    if den <= 0:
        return math.inf
    return (abs(X) + 2.0 * v_c_max) / abs(Y) * (1.25 * (v_max + v_c_max + sigma) / den + 1.0)


def check_ilos(sc: RunScenario) -> dict[str, Any]:
    """Evaluate (3.14) and (3.15) for an integral-LOS scenario."""
    if sc.stack != "integral_los":
        raise ScenarioError(f"guidance.kind = {sc.stack!r}: check-ilos needs a scenario with [guidance] "
                            "kind = \"integral_los\" (Theorem 3.1)")
    g, p = sc.guidance, sc.robot
    amp, _ = control_oriented_gait(sc)
    v_avg = float(relative_forward_speed(p, amplitude=amp, frequency=sc.gait.frequency, profile=sc.gait.profile,
                                         phase_shift=sc.gait.phase_shift))
    v_min = g.v_min if g.v_min is not None else v_avg
    v_max = g.v_max if g.v_max is not None else max(v_avg, v_min)
    if v_max < v_min:
        raise ScenarioError(f"guidance.v_max = {v_max:g}: must be >= V_min = {v_min:g} m/s")
    v_c_max = g.v_c_max if g.v_c_max is not None else math.hypot(*sc.current)
    eps = epsilon_3_3(p)
    m = p.link_mass
    X = eps * (p.c_n / m - p.lambda_1)
    Y = -p.c_n / m
    sigma_max = v_min - v_c_max
    d_min = lookahead_bound(X, Y, v_min, v_max, v_c_max, g.integral_gain)
    c, s = math.cos(g.direction), math.sin(g.direction)
    v_cross = -s * sc.current[0] + c * sc.current[1]
    v_rel = 0.5 * (v_min + v_max)          # the design speed at which (3.15) is evaluated here
    out: dict[str, Any] = {
        "scenario": sc.name, "v_min": v_min, "v_max": v_max, "v_c_max": v_c_max,
        "speed_source": "scenario" if g.v_min is not None else "averaging (2.63)",
        "v_t_rel_averaged": v_avg, "epsilon": eps, "X": X, "Y": Y,
        "sigma": g.integral_gain, "lookahead": g.lookahead,
        "sigma_max": sigma_max, "sigma_ok": bool(0 < g.integral_gain < sigma_max),
        "delta_min": d_min, "delta_ok": bool(g.lookahead > d_min),
        "assumption_9": bool(v_min > v_c_max),
    }
    out["conditions_hold"] = bool(out["sigma_ok"] and out["delta_ok"] and out["assumption_9"])
    out["crab_angle_speed"] = v_rel
    try:
        out["crab_angle"] = crab_angle(v_rel, v_cross)
        out["y_int_equilibrium"] = ilos_equilibrium(v_rel, v_cross, lookahead=g.lookahead,
                                                   integral_gain=g.integral_gain)
    except ValueError:
        out["crab_angle"] = None
        out["y_int_equilibrium"] = None
    return out
