"""Integral line-of-sight guidance for straight paths, thesis (3.10), with the crab angle (3.15)."""

from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np

from ..sim.blocks import AbstractBlock
from .paths import StraightLine

__all__ = ["IntegralLOSGuidance", "crab_angle", "ilos_equilibrium"]


class IntegralLOSGuidance(AbstractBlock):
    """Integral LOS (3.10) in the path frame of a :class:`StraightLine`.

    .. math::
        θ_{ref} = γ − \\arctan((ȳ + σ y_{int}) / Δ),\\qquad
        \\dot y_{int} = Δ ȳ / ((ȳ + σ y_{int})² + Δ²)

    with ȳ the cross-track error of the controlled point and γ the path angle. Erratum: the
    numerator of (3.10b) is ``Δ ȳ`` (as in (3.16) and the integral LOS law of [11]), not its time
    derivative; the denominator makes ẏ_int vanish for large errors (anti-wind-up).

    Input ``guidance_position`` (the controlled point, m). Outputs ``theta_ref_cmd`` (rad) and
    ``cross_track_error`` (m). State ``y_int`` (m).

    Parameters
    ----------
    path : StraightLine
    lookahead : float
        Δ > 0, m.
    integral_gain : float
        σ > 0, m/s.
    """

    name = "guidance"
    state_names = ("y_int",)
    input_names = ("guidance_position",)
    output_names = ("theta_ref_cmd", "cross_track_error")
    feedthrough = True

    def __init__(self, path: StraightLine, *, lookahead: float, integral_gain: float, y_int0: float = 0.0) -> None:
        if not (math.isfinite(lookahead) and lookahead > 0):
            raise ValueError(f"guidance.lookahead = {lookahead!r}: must be a finite number > 0 (m)")
        if not (math.isfinite(integral_gain) and integral_gain > 0):
            raise ValueError(f"guidance.integral_gain = {integral_gain!r}: must be a finite number > 0 (m/s)")
        self.path = path
        self.lookahead = float(lookahead)
        self.integral_gain = float(integral_gain)
        self.y_int0 = float(y_int0)

    def initial_state(self) -> np.ndarray:
        return np.array([self.y_int0])

    def derivatives(self, t: float, x: np.ndarray, u: Mapping[str, Any]) -> np.ndarray:
        e = self.path.cross_track(u["guidance_position"])
        d = self.lookahead
        return np.array([d * e / ((e + self.integral_gain * x[0]) ** 2 + d * d)])

    def outputs(self, t: float, x: np.ndarray, u: Mapping[str, Any]) -> dict[str, Any]:
        e = self.path.cross_track(u["guidance_position"])
        return {"theta_ref_cmd": self.path.angle - math.atan((e + self.integral_gain * x[0]) / self.lookahead),
                "cross_track_error": e}


def crab_angle(v_t_rel: float, current_cross: float) -> float:
    """Equilibrium orientation relative to the path, (3.15): ``−arctan(V_y / √(v_t,rel² − V_y²))``, rad.

    ``current_cross`` is the current component across the path (V_y for the x-axis path).
    Raises ``ValueError`` when |V_y| >= v_t,rel (the robot cannot hold the path).
    """
    if abs(current_cross) >= v_t_rel:
        raise ValueError(f"current across the path |V_y| = {abs(current_cross):.4g} m/s: must be below the relative "
                         f"forward speed {v_t_rel:.4g} m/s for an equilibrium (3.15) to exist")
    return -math.atan(current_cross / math.sqrt(v_t_rel ** 2 - current_cross ** 2))


def ilos_equilibrium(v_t_rel: float, current_cross: float, *, lookahead: float, integral_gain: float) -> float:
    """Equilibrium of the integral state (3.17): ``y_int = (Δ/σ) V_y / √(v_t,rel² − V_y²)``, m."""
    return lookahead / integral_gain * current_cross / math.sqrt(v_t_rel ** 2 - current_cross ** 2)
