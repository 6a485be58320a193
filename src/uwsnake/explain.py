"""Warnings that explain results which look wrong but follow from the thesis's design.

:func:`run_explanations` is called by the runner after the metrics; its messages go to
``summary.json``'s ``warnings``, to the console at the end of the run and to ``report.html``.
"""

from __future__ import annotations

import math
from typing import Any, Mapping

__all__ = ["run_explanations", "SPEED_OFFSET_WARN_FRACTION"]

#: A settled speed offset beyond this fraction of v_ref is explained (Remark 4.3).
SPEED_OFFSET_WARN_FRACTION = 0.1


def _speed_offset(sc, metrics: Mapping[str, Any]) -> list[str]:
    """Chapter 4: the proportional speed controller (4.6) settles below v_ref (Remark 4.3)."""
    offset, v_ref = metrics.get("speed_offset"), metrics.get("v_ref_mean")
    if not all(isinstance(v, (int, float)) and math.isfinite(v) for v in (offset, v_ref)) or v_ref <= 0:
        return []
    k_i = getattr(sc.control, "k_speed_integral", 0.0) or 0.0
    if offset <= SPEED_OFFSET_WARN_FRACTION * v_ref or k_i > 0:
        return []
    return [f"the speed controller (4.6) is proportional only: v_t,rel settles {100 * offset / v_ref:.0f} % "
            f"({100 * offset:.3g} cm/s) below v_ref = {100 * v_ref:.3g} cm/s, the steady offset of Remark 4.3; "
            "set control.k_speed_integral > 0 (integral action, Section 4.5) to remove it"]


def _ilos_conditions(sc) -> list[str]:
    """Chapter 3: the gains do not satisfy the sufficient conditions (3.14) of Theorem 3.1."""
    from .analysis.ilos_check import check_ilos
    try:
        rep = check_ilos(sc)
    except (ValueError, ArithmeticError):
        return []
    if rep["conditions_hold"]:
        return []
    failed = []
    if not rep["sigma_ok"]:
        failed.append(f"(3.14b) needs 0 < sigma < {100 * rep['sigma_max']:.3g} cm/s, "
                      f"sigma = {100 * rep['sigma']:.3g} cm/s")
    if not rep["delta_ok"]:
        failed.append(f"(3.14a) needs Delta > {rep['delta_min']:.3g} m, Delta = {rep['lookahead']:.3g} m")
    if not rep["assumption_9"]:
        failed.append(f"Assumption 9 needs V_min = {100 * rep['v_min']:.3g} cm/s > V_c,max = "
                      f"{100 * rep['v_c_max']:.3g} cm/s")
    return ["the gains do not satisfy Theorem 3.1: " + "; ".join(failed) + ". The conditions are sufficient, "
            "not necessary, so the run may still converge (the thesis's own Section 3.5 example violates "
            "(3.14a)); `uwsnake check-ilos` gives the details"]


def run_explanations(sc, metrics: Mapping[str, Any]) -> list[str]:
    """Explanations of a finished run of ``sc`` with ``metrics`` (empty when nothing needs one)."""
    out: list[str] = []
    if sc.stack in ("path_following", "vhc"):
        out += _speed_offset(sc, metrics)
    if sc.stack == "integral_los":
        out += _ilos_conditions(sc)
    return out
