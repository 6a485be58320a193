"""Stage 2 of the VHC manoeuvring controller (thesis Ch. 4): heading (4.5) and speed (4.6) control."""

from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np

from ..sim.blocks import AbstractBlock
from .vhc import wrap_angle

__all__ = ["HeadingController", "SpeedController"]


class HeadingController(AbstractBlock):
    """Heading controller (4.5): ``u_φ0 = −(1/ε)(θ̃̇_N + k_n θ̃_N) − k_1 φ0 − k_2 φ̇0``, θ̃_N = θ_N − θ_ref.

    The heading error is wrapped to (−π, π] (θ_ref comes from a four-quadrant ``atan2``).
    Inputs ``theta_head``, ``theta_head_dot``, ``theta_ref``, ``dtheta_ref``, ``phi0``, ``phi0_dot``.
    """

    name = "heading_control"
    input_names = ("theta_head", "theta_head_dot", "theta_ref", "dtheta_ref", "phi0", "phi0_dot")
    output_names = ("u_phi0", "heading_error")
    feedthrough = True

    def __init__(self, *, epsilon: float = 0.01, k_n: float = 10.0, k_1: float = 0.1, k_2: float = 0.1) -> None:
        for key, v in (("control.epsilon", epsilon), ("control.k_n", k_n), ("control.k_1", k_1),
                       ("control.k_2", k_2)):
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{key} = {v!r}: must be a finite number > 0")
        self.epsilon, self.k_n, self.k_1, self.k_2 = float(epsilon), float(k_n), float(k_1), float(k_2)

    def outputs(self, t: float, x: np.ndarray, u: Mapping[str, Any]) -> dict[str, Any]:
        e = wrap_angle(u["theta_head"] - u["theta_ref"])
        de = u["theta_head_dot"] - u["dtheta_ref"]
        return {"u_phi0": -(de + self.k_n * e) / self.epsilon - self.k_1 * u["phi0"] - self.k_2 * u["phi0_dot"],
                "heading_error": e}


class SpeedController(AbstractBlock):
    """Speed controller (4.6): ``u_λ = −k_z(λ̇ + k_λ Δv)``, Δv = v_t,rel − v_ref (4.4).

    With the + phase convention the robot swims forwards for λ̇ > 0, and (4.6) settles where
    ``λ̇ = k_λ (v_ref − v_t,rel)``: a steady speed offset (Remark 4.3). The optional integral
    action (the improvement Section 4.5 proposes) adds ``k_i ∫Δv`` inside the bracket,
    ``u_λ = −k_z(λ̇ + k_λ Δv + k_i q)``, ``q̇ = Δv``, whose equilibrium has Δv = 0.

    Inputs ``v_rel`` (head-frame relative velocity, first component v_t,rel), ``v_ref``,
    ``lambda_dot``. State ``speed_integral`` (only with ``k_i > 0``). Before ``start_time`` the
    output is 0 (λ̇ holds its initial value). ``speed_scale`` multiplies Δv: 100 reads it in cm/s,
    the unit in which the experimental gains of Tables 4.3 and 4.4 work (k_λ = 0.6: λ̇ settles at
    0.6 rad/s per cm/s of speed deficit; in m/s it would stay near zero and the robot would stop).
    """

    def breakpoints(self, t0: float, t1: float) -> list[float]:
        return [self.start_time] if t0 < self.start_time < t1 else []

    name = "speed_control"
    input_names = ("v_rel", "v_ref", "lambda_dot")
    output_names = ("u_lambda",)
    feedthrough = True

    def __init__(self, *, k_z: float = 1.0, k_lambda: float = 22.5, k_i: float = 0.0, start_time: float = 0.0,
                 speed_scale: float = 1.0) -> None:
        for key, v in (("control.k_z", k_z), ("control.k_lambda", k_lambda)):
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{key} = {v!r}: must be a finite number > 0")
        if not (math.isfinite(k_i) and k_i >= 0):
            raise ValueError(f"control.k_speed_integral = {k_i!r}: must be a finite number >= 0")
        self.k_z, self.k_lambda, self.k_i = float(k_z), float(k_lambda), float(k_i)
        self.start_time = float(start_time)
        if not (math.isfinite(speed_scale) and speed_scale > 0):
            raise ValueError(f"control.speed_scale = {speed_scale!r}: must be a finite number > 0")
        self.speed_scale = float(speed_scale)
        self.state_names = ("speed_integral",) if self.k_i > 0 else ()

    def derivatives(self, t: float, x: np.ndarray, u: Mapping[str, Any]) -> np.ndarray:
        if not self.state_names:
            return np.zeros(0)
        return np.array([self.speed_scale * (u["v_rel"][0] - u["v_ref"]) if t >= self.start_time else 0.0])

    def outputs(self, t: float, x: np.ndarray, u: Mapping[str, Any]) -> dict[str, Any]:
        if t < self.start_time:                   # Section 4.4.3: the controller starts after a delay
            return {"u_lambda": 0.0}
        dv = self.speed_scale * (u["v_rel"][0] - u["v_ref"])
        q = x[0] if self.state_names else 0.0
        return {"u_lambda": -self.k_z * (u["lambda_dot"] + self.k_lambda * dv + self.k_i * q)}


class HeadingPD(AbstractBlock):
    """PD heading controller (6.8): ``φ0 = −k_p (θ_N − θ_ref) − k_d (θ̇_N − θ̇_ref)``, saturated at ±φ0,max.

    The angle difference is wrapped to (−π, π]. Inputs ``theta_head``, ``theta_head_dot``,
    ``theta_ref``, ``dtheta_ref``; outputs ``phi0``, ``dphi0``, ``ddphi0`` (the derivatives are 0:
    the offset goes to the joint references as it is, as in Section 6.4.1).
    """

    name = "heading_control"
    input_names = ("theta_head", "theta_head_dot", "theta_ref", "dtheta_ref")
    output_names = ("phi0", "dphi0", "ddphi0", "phi0_unsaturated")
    feedthrough = True

    def __init__(self, *, k_p: float = 0.56, k_d: float = 0.03, limit: float = math.radians(20.0)) -> None:
        for key, v in (("control.k_p", k_p), ("control.k_d", k_d)):
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{key} = {v!r}: must be a finite number >= 0")
        if not limit > 0:
            raise ValueError(f"control.offset_limit = {limit!r}: must be > 0")
        self.k_p, self.k_d, self.limit = float(k_p), float(k_d), float(limit)

    def outputs(self, t: float, x: np.ndarray, u: Mapping[str, Any]) -> dict[str, Any]:
        raw = (-self.k_p * wrap_angle(u["theta_head"] - u["theta_ref"])
               - self.k_d * (u["theta_head_dot"] - u["dtheta_ref"]))
        return {"phi0": min(max(raw, -self.limit), self.limit), "dphi0": 0.0, "ddphi0": 0.0,
                "phi0_unsaturated": raw}


class ConstantReferences(AbstractBlock):
    """Constant heading and speed references for Stage 2 tested alone (Section 4.4.2, 4.4.3)."""

    name = "guidance"
    output_names = ("theta_ref", "dtheta_ref", "v_ref")
    feedthrough = False

    def __init__(self, *, heading: float = 0.0, speed: float = 0.05) -> None:
        self.heading, self.speed = float(heading), float(speed)

    def outputs(self, t: float, x: np.ndarray, u: Mapping[str, Any]) -> dict[str, Any]:
        return {"theta_ref": self.heading, "dtheta_ref": 0.0, "v_ref": self.speed}


class Disabled(AbstractBlock):
    """A controller switched off: outputs zeros under the given names (e.g. ``u_phi0`` = 0)."""

    feedthrough = False

    def __init__(self, name: str, outputs: tuple[str, ...]) -> None:
        self.name = name
        self.output_names = tuple(outputs)

    def outputs(self, t: float, x: np.ndarray, u: Mapping[str, Any]) -> dict[str, Any]:
        return {k: 0.0 for k in self.output_names}
