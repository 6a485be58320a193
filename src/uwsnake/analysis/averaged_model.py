"""The averaged velocity dynamics (2.57) as a plant block, for comparison with (2.33) (Fig. 2.14)."""

from __future__ import annotations

from typing import Any, Mapping, Sequence

import numpy as np

from ..gaits import OffsetSchedule
from ..params import RobotParameters
from ..sim.blocks import AbstractBlock
from .averaging import averaged_matrices

__all__ = ["AveragedVelocityModel"]


class AveragedVelocityModel(AbstractBlock):
    """``v̇_av = 𝒜(φ0) v_av + ℬ(φ0)`` (2.57) with the pose integrated alongside.

    States ``[v_t, v_n, v_theta, theta, p_x, p_y]``. The thesis takes the current constant in the
    body frame; here it is rotated into the body frame with the current θ at every instant,
    ``[V_t, V_n] = R_θᵀ v_c``, which is (2.57) exactly while θ is constant and stays meaningful
    while the robot turns. φ0 follows an :class:`~uwsnake.gaits.OffsetSchedule` (m).
    """

    name = "averaged"
    state_names = ("v_t", "v_n", "v_theta", "theta", "p_x", "p_y")
    input_names = ()
    output_names = ("averaged_state",)
    feedthrough = False

    def __init__(self, params: RobotParameters, *, amplitude: float, frequency: float, profile: Sequence[float],
                 phase_shift: float, offset: OffsetSchedule = OffsetSchedule(), current=(0.0, 0.0),
                 position=(0.0, 0.0), heading: float = 0.0) -> None:
        self.params = params
        self.amplitude, self.frequency = float(amplitude), float(frequency)
        self.profile = np.asarray(profile, dtype=float)
        self.phase_shift = float(phase_shift)
        self.offset = offset
        self.current = np.asarray(current, dtype=float)
        self.position0 = np.asarray(position, dtype=float)
        self.heading0 = float(heading)

    def initial_state(self) -> np.ndarray:
        return np.array([0.0, 0.0, 0.0, self.heading0, *self.position0])

    def outputs(self, t: float, x: np.ndarray, u: Mapping[str, Any]) -> dict[str, Any]:
        return {"averaged_state": x}

    def derivatives(self, t: float, x: np.ndarray, u: Mapping[str, Any]) -> np.ndarray:
        v = x[:3]
        th = x[3]
        c, s = np.cos(th), np.sin(th)
        vc = self.current
        body = (c * vc[0] + s * vc[1], -s * vc[0] + c * vc[1])
        A, B = averaged_matrices(self.params, self.offset(t), amplitude=self.amplitude, frequency=self.frequency,
                                 profile=self.profile, phase_shift=self.phase_shift, current_body=body)
        out = np.empty(6)
        out[:3] = A @ v + B
        out[3] = v[2]
        out[4] = v[0] * c - v[1] * s
        out[5] = v[0] * s + v[1] * c
        return out

    def breakpoints(self, t0: float, t1: float) -> list[float]:
        return [s for s in self.offset.switch_times() if t0 < s < t1]
