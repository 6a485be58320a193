"""Integral line-of-sight guidance for straight paths, thesis (3.10), with the crab angle (3.15)."""

from __future__ import annotations

import math

import numpy as np

from ..sim.kernel import Kernel, KernelBlock, njit
from .paths import StraightLine, straight_line_path_frame

__all__ = ["IntegralLOSGuidance", "crab_angle", "ilos_equilibrium", "ilos_outputs", "ilos_derivatives"]

# Parameter vector of the kernels: [point_x (m), point_y (m), γ (rad), Δ (m), σ (m/s)].


@njit
def ilos_outputs(t, x, z, u, p, y):  # pragma: no cover - compiled
    """(3.10a) in the path frame: ``θ_ref = γ − arctan((ȳ + σ y_int) / Δ)`` (rad), and ȳ (m).

    ``x = [y_int]`` (m), ``u = guidance_position`` (2, m), ``p`` = [point_x, point_y, γ, Δ, σ];
    ``y = [theta_ref_cmd, cross_track_error]``. ȳ is the cross-track error of the controlled
    point (:func:`~uwsnake.guidance.paths.straight_line_path_frame`); γ = 0 is the thesis's x axis.
    """
    e = straight_line_path_frame(u[0], u[1], p[0], p[1], p[2])[1]
    y[0] = p[2] - math.atan((e + p[4] * x[0]) / p[3])
    y[1] = e


@njit
def ilos_derivatives(t, x, z, u, p, dx):  # pragma: no cover - compiled
    """(3.10b), anti-wind-up form: ``ẏ_int = Δ ȳ / ((ȳ + σ y_int)² + Δ²)``, m/s.

    Erratum: the thesis prints the time derivative of ȳ in the numerator; the law of (3.16) and
    of the integral LOS literature it cites has ``Δ ȳ``.
    """
    e = straight_line_path_frame(u[0], u[1], p[0], p[1], p[2])[1]
    d = p[3]
    dx[0] = d * e / ((e + p[4] * x[0]) ** 2 + d * d)


class IntegralLOSGuidance(KernelBlock):
    """Integral LOS (3.10) in the path frame of a :class:`StraightLine`.

    .. math::
        θ_{ref} = γ − \\arctan((ȳ + σ y_{int}) / Δ),\\qquad
        \\dot y_{int} = Δ ȳ / ((ȳ + σ y_{int})² + Δ²)

    with ȳ the cross-track error of the controlled point and γ the path angle. Erratum: the
    numerator of (3.10b) is ``Δ ȳ`` (as in (3.16) and the integral LOS law of [11]), not its time
    derivative; the denominator makes ẏ_int vanish for large errors (anti-wind-up).

    Input ``guidance_position`` (the controlled point, m). Outputs ``theta_ref_cmd`` (rad) and
    ``cross_track_error`` (m). State ``y_int`` (m).

    Compiled kernels: :func:`ilos_outputs`, :func:`ilos_derivatives`, parameter vector
    ``[point_x, point_y, γ, Δ, σ]``.

    Parameters
    ----------
    path : StraightLine
    lookahead : float
        Δ > 0, m.
    integral_gain : float
        σ > 0, m/s.
    y_int0 : float
        Initial integral state, m.
    """

    name = "guidance"
    state_names = ("y_int",)
    input_names = ("guidance_position",)
    output_names = ("theta_ref_cmd", "cross_track_error")
    output_shapes = {"theta_ref_cmd": (), "cross_track_error": ()}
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

    def kernel(self) -> Kernel:
        return Kernel(params=self.path.parameters() + [self.lookahead, self.integral_gain],
                      outputs=ilos_outputs, derivatives=ilos_derivatives)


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
