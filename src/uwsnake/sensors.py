"""Measurement blocks: what controllers see of the plant.

:class:`IdealSensors` gives exact, continuous measurements; sampled and noisy sensors replace
it without touching the controllers.
"""

from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np

from .models.base import AbstractRobotModel
from .sim.blocks import AbstractBlock

__all__ = ["IdealSensors", "SPEED_MEASUREMENTS"]

#: How the forward speed through the water is measured.
SPEED_MEASUREMENTS = ("v_t_rel", "relative_speed")


class IdealSensors(AbstractBlock):
    """Exact measurements of a robot model.

    Outputs

    ``theta``
        θ̄ (complex model, Def. 3) or θ (control-oriented model), rad;
    ``guidance_position``
        the controlled point ``p + ε [cos θ, sin θ]`` (3.2), m (ε = 0: the CM);
    ``speed_forward_rel``
        the forward speed through the water: ``v_t_rel`` = ``[cos θ, sin θ]·(ṗ − v_c)`` (2.20),
        or ``relative_speed`` = ``|ṗ − v_c|``, the approximation Sections 2.5.3 and 3.6.2 use for the
        complex model. The current is known to the sensor (as in Section 3.6.2, where the known
        flume current was subtracted from the measured absolute velocity);
    ``theta_head``, ``theta_head_dot``
        θ_N and its rate;
    ``position``
        the CM, m;
    ``v_rel``
        ``R_θNᵀ(ṗ − v_c)`` (4.4): the velocity through the water in the head frame, m/s — what
        relative velocity sensors measure.

    Parameters
    ----------
    model : AbstractRobotModel
    epsilon : float
        Shift ε of the controlled point along the body, m.
    speed : str
        One of ``SPEED_MEASUREMENTS``.
    """

    name = "sensors"
    input_names = ("plant_state",)
    output_names = ("theta", "guidance_position", "speed_forward_rel", "theta_head", "theta_head_dot", "position",
                    "v_rel")
    output_columns = {"v_rel": ("v_rel_t", "v_rel_n"), "position": ("position_x", "position_y"),
                      "guidance_position": ("guidance_position_x", "guidance_position_y")}
    feedthrough = True

    def __init__(self, model: AbstractRobotModel, *, epsilon: float = 0.0, speed: str = "v_t_rel") -> None:
        if speed not in SPEED_MEASUREMENTS:
            raise ValueError(f"control.speed_measurement = {speed!r}: must be one of {', '.join(SPEED_MEASUREMENTS)}")
        if not math.isfinite(epsilon):
            raise ValueError(f"control.epsilon = {epsilon!r}: must be finite (m)")
        self.model = model
        self.epsilon = float(epsilon)
        self.speed = speed

    def outputs(self, t: float, x: np.ndarray, u: Mapping[str, Any]) -> dict[str, Any]:
        x = u["plant_state"]
        m = self.model
        th = m.orientation(x)
        c, s = math.cos(th), math.sin(th)
        p = m.cm_position(x)
        vr = m.cm_velocity(x) - m.current
        if self.speed == "v_t_rel":
            v = c * vr[0] + s * vr[1]
        else:
            v = math.hypot(vr[0], vr[1])
        thn = m.heading(x)
        cn, sn = math.cos(thn), math.sin(thn)
        return {"theta": th, "guidance_position": (p[0] + self.epsilon * c, p[1] + self.epsilon * s),
                "speed_forward_rel": v, "theta_head": thn, "theta_head_dot": m.heading_rate(x), "position": p,
                "v_rel": np.array([cn * vr[0] + sn * vr[1], -sn * vr[0] + cn * vr[1]])}
