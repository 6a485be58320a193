"""Ocean current observers (thesis (4.10)–(4.11))."""

from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np

from .sim.blocks import AbstractBlock

__all__ = ["CurrentObserver"]


class CurrentObserver(AbstractBlock):
    """Reduced-order current observer (4.10)–(4.11) from position and relative velocity.

    .. math::
        \\dot z = −k_o z − k_o² p − k_o R_{θ_N} v_{rel},\\qquad \\hat v_c = z + k_o p

    With ``ṗ = R_θN v_rel + v_c`` (4.8) the error ``v_c − v̂_c`` obeys ``ė = −k_o e``: it decays as
    ``e^{−k_o t}`` along any trajectory.

    Inputs ``position`` (m), ``theta_head`` (rad), ``v_rel`` (head-frame relative velocity (4.4)).
    Output ``current_estimate``. State ``z`` (2). Initial state ``z0`` (as in Section 4.3.2, where
    z(0) is given; the initial estimate is then ``z(0) + k_o p(0)``).
    """

    name = "observer"
    state_names = ("z_x", "z_y")
    input_names = ("position", "theta_head", "v_rel")
    output_names = ("current_estimate",)
    output_columns = {"current_estimate": ("current_estimate_x", "current_estimate_y")}
    feedthrough = True

    def __init__(self, *, gain: float, z0=(0.0, 0.0)) -> None:
        if not (math.isfinite(gain) and gain > 0):
            raise ValueError(f"observer.gain = {gain!r}: must be a finite number > 0 (1/s)")
        self.gain = float(gain)
        self.z0 = np.asarray(z0, dtype=float).reshape(2)

    def initial_state(self) -> np.ndarray:
        return self.z0.copy()

    def derivatives(self, t: float, x: np.ndarray, u: Mapping[str, Any]) -> np.ndarray:
        k = self.gain
        th = u["theta_head"]
        c, s = math.cos(th), math.sin(th)
        vt, vn = u["v_rel"]
        p = u["position"]
        return np.array([-k * x[0] - k * k * p[0] - k * (c * vt - s * vn),
                         -k * x[1] - k * k * p[1] - k * (s * vt + c * vn)])

    def outputs(self, t: float, x: np.ndarray, u: Mapping[str, Any]) -> dict[str, Any]:
        p = u["position"]
        return {"current_estimate": np.array([x[0] + self.gain * p[0], x[1] + self.gain * p[1]])}
