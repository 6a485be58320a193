"""The averaged velocity dynamics (2.57) as a plant block, for comparison with (2.33) (Fig. 2.14)."""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from ..gaits import OffsetSchedule, schedule_value
from ..params import RobotParameters
from ..sim.kernel import Kernel, KernelBlock, njit
from .averaging import averaged_matrices_k, propulsion_term

__all__ = ["AveragedVelocityModel", "averaged_model_derivatives"]


@njit
def averaged_model_outputs(t, x, z, u, p, y):  # pragma: no cover - compiled
    for i in range(6):
        y[i] = x[i]


@njit
def averaged_model_derivatives(t, x, z, u, p, dx):  # pragma: no cover - compiled
    """(2.57) with the pose: ``p = [c_t, c_n, c_p, λ1, λ2, m, N, b0, V_x, V_y, φ0 schedule]``."""
    th = x[3]
    c = math.cos(th)
    s = math.sin(th)
    A = np.empty((3, 3))
    B = np.empty(3)
    averaged_matrices_k(p[0], p[1], p[2], p[3], p[4], p[5], p[6], schedule_value(p[10:], t), p[7],
                        c * p[8] + s * p[9], -s * p[8] + c * p[9], A, B)
    for i in range(3):
        dx[i] = A[i, 0] * x[0] + A[i, 1] * x[1] + A[i, 2] * x[2] + B[i]
    dx[3] = x[2]
    dx[4] = x[0] * c - x[1] * s
    dx[5] = x[0] * s + x[1] * c


class AveragedVelocityModel(KernelBlock):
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
        self.output_shapes = {"averaged_state": (6,)}

    def kernel(self) -> Kernel:
        p = self.params
        b0 = propulsion_term(p, amplitude=self.amplitude, frequency=self.frequency, profile=self.profile,
                             phase_shift=self.phase_shift)
        par = np.concatenate([[p.c_t, p.c_n, p.c_p, p.lambda_1, p.lambda_2, p.link_mass, p.n_links, b0],
                              self.current, self.offset.packed()])
        return Kernel(par, averaged_model_outputs, averaged_model_derivatives)

    def initial_state(self) -> np.ndarray:
        return np.array([0.0, 0.0, 0.0, self.heading0, *self.position0])

    def breakpoints(self, t0: float, t1: float) -> list[float]:
        return [s for s in self.offset.switch_times() if t0 < s < t1]
