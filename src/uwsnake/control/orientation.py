"""Model-based orientation controller for straight-line path following, thesis (3.11)."""

from __future__ import annotations

import math
from typing import Any, Mapping, Sequence

import numpy as np

from ..sim.blocks import AbstractBlock

__all__ = ["ModelBasedOrientationController"]


class ModelBasedOrientationController(AbstractBlock):
    """The joint offset φ0 that makes θ track θ_ref, (3.11):

    .. math::
        φ_0 = \\frac{1}{λ_2 v_{t,rel}}[\\ddot θ_{ref} + λ_1 \\dot θ_{ref} − k_θ (θ − θ_{ref})]
              − \\frac{1}{N−1}\\sum_i α g(i) \\sin(ωt + (i−1)δ)

    which gives the orientation error dynamics (3.12) on the control-oriented model.

    Remark 3.4 (singularity at v_t,rel = 0): the output is 0 before ``start_time``, and the
    measured speed is floored at ``min_speed`` in the division. Both are declared in the
    scenario. ``speed_scale`` multiplies the speed before it enters (3.11): 1 for SI; 100 reads
    it in cm/s, which is the unit in which Table 3.1's gains work on the complex model (see
    docs/thesis-decisions.md).

    Inputs: ``theta``, ``speed_forward_rel``, ``theta_ref``, ``dtheta_ref``, ``ddtheta_ref``.
    Output: ``phi0_cmd`` (joint units: m on the control-oriented model, rad on the complex one).
    """

    name = "orientation_control"
    input_names = ("theta", "speed_forward_rel", "theta_ref", "dtheta_ref", "ddtheta_ref")
    output_names = ("phi0_cmd",)
    feedthrough = True

    def __init__(self, *, k_theta: float, lambda_1: float, lambda_2: float, amplitude: float,
                 profile: Sequence[float], frequency: float, phase_shift: float, start_time: float = 2.0,
                 min_speed: float = 0.005, speed_scale: float = 1.0) -> None:
        for key, v, lo in (("control.k_theta", k_theta, 0.0), ("control.lambda_2", lambda_2, 0.0),
                           ("control.min_speed", min_speed, 0.0), ("control.speed_scale", speed_scale, 0.0)):
            if not (math.isfinite(v) and v > lo):
                raise ValueError(f"{key} = {v!r}: must be a finite number > {lo:g}")
        if not (math.isfinite(lambda_1) and lambda_1 >= 0):
            raise ValueError(f"control.lambda_1 = {lambda_1!r}: must be a finite number >= 0")
        if not (math.isfinite(start_time) and start_time >= 0):
            raise ValueError(f"control.start_time = {start_time!r}: must be a finite number >= 0 (s)")
        self.k_theta, self.lambda_1, self.lambda_2 = float(k_theta), float(lambda_1), float(lambda_2)
        self._amp = float(amplitude) * np.asarray(profile, dtype=float)
        self._phase = np.arange(len(self._amp)) * float(phase_shift)
        self.frequency = float(frequency)
        self.start_time = float(start_time)
        self.min_speed = float(min_speed)
        self.speed_scale = float(speed_scale)

    def outputs(self, t: float, x: np.ndarray, u: Mapping[str, Any]) -> dict[str, Any]:
        if t < self.start_time:
            return {"phi0_cmd": 0.0}
        v = max(u["speed_forward_rel"], self.min_speed) * self.speed_scale
        err = u["theta"] - u["theta_ref"]
        wave = float(np.mean(self._amp * np.sin(self.frequency * t + self._phase)))
        phi0 = (u["ddtheta_ref"] + self.lambda_1 * u["dtheta_ref"] - self.k_theta * err) / (self.lambda_2 * v) - wave
        return {"phi0_cmd": phi0}

    def breakpoints(self, t0: float, t1: float) -> list[float]:
        return [self.start_time] if t0 < self.start_time < t1 else []
