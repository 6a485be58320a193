"""Reference filters and signal shaping blocks (thesis (3.13), Section 3.6.2)."""

from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np

from ..sim.blocks import AbstractBlock

__all__ = ["ThirdOrderReferenceFilter", "SaturatedLowPass"]


class ThirdOrderReferenceFilter(AbstractBlock):
    """Third-order low-pass reference model (3.13) that supplies a smooth signal and two derivatives.

    .. math::
        \\dddot x = −ω_f³ x − (2ζ_f + 1) ω_f² \\dot x − (2ζ_f + 1) ω_f \\ddot x + ω_f³ r

    i.e. the cascade of a first-order and a second-order filter, ``x → r`` with unit gain.

    Parameters
    ----------
    name : str
        Block name (two filters in one loop need different names).
    input : str
        The commanded signal r.
    outputs : (str, str, str)
        Names for x, ẋ, ẍ.
    omega : float
        ω_f > 0, rad/s.
    zeta : float
        ζ_f > 0.
    x0 : float
        Initial value of x (ẋ = ẍ = 0 initially).
    """

    feedthrough = False

    def __init__(self, name: str, *, input: str, outputs: tuple[str, str, str], omega: float, zeta: float = 1.0,
                 x0: float = 0.0) -> None:
        if not (math.isfinite(omega) and omega > 0):
            raise ValueError(f"{name}.omega = {omega!r}: must be a finite number > 0 (rad/s)")
        if not (math.isfinite(zeta) and zeta > 0):
            raise ValueError(f"{name}.zeta = {zeta!r}: must be a finite number > 0")
        self.name = name
        self.state_names = (name, f"{name}_dot", f"{name}_ddot")     # x, ẋ, ẍ, named after the filter
        self.input_names = (input,)
        self.output_names = tuple(outputs)
        w, z = float(omega), float(zeta)
        self.omega, self.zeta = w, z
        self._a = np.array([w ** 3, (2 * z + 1) * w ** 2, (2 * z + 1) * w])
        self.x0 = float(x0)

    def initial_state(self) -> np.ndarray:
        return np.array([self.x0, 0.0, 0.0])

    def derivatives(self, t: float, x: np.ndarray, u: Mapping[str, Any]) -> np.ndarray:
        r = u[self.input_names[0]]
        a = self._a
        return np.array([x[1], x[2], a[0] * (r - x[0]) - a[1] * x[1] - a[2] * x[2]])

    def outputs(self, t: float, x: np.ndarray, u: Mapping[str, Any]) -> dict[str, Any]:
        o = self.output_names
        return {o[0]: x[0], o[1]: x[1], o[2]: x[2]}


class SaturatedLowPass(AbstractBlock):
    """Saturation followed by a first-order low-pass filter, as used for φ0 in Section 3.6.2.

    ``ẋ = (sat(r) − x)/τ`` with ``τ = 1/(2π f_c)``; outputs x, ẋ and ẍ = 0 (the second derivative
    would need the derivative of the command; the references then carry only x and ẋ, which is
    what a position-servoed joint sees as well).

    Parameters
    ----------
    limit : float
        Saturation |r| <= limit (``math.inf`` for none).
    cutoff_hz : float
        f_c > 0, Hz.
    """

    feedthrough = True

    def __init__(self, name: str, *, input: str, outputs: tuple[str, str, str], limit: float, cutoff_hz: float,
                 x0: float = 0.0) -> None:
        if not (limit > 0):
            raise ValueError(f"{name}.limit = {limit!r}: must be > 0")
        if not (math.isfinite(cutoff_hz) and cutoff_hz > 0):
            raise ValueError(f"{name}.cutoff_hz = {cutoff_hz!r}: must be a finite number > 0 (Hz)")
        self.name = name
        self.state_names = (name,)
        self.input_names = (input,)
        self.output_names = tuple(outputs)
        self.limit = float(limit)
        self.tau = 1.0 / (2.0 * math.pi * cutoff_hz)
        self.x0 = float(x0)

    def initial_state(self) -> np.ndarray:
        return np.array([self.x0])

    def _rate(self, x, u) -> float:
        r = min(max(u[self.input_names[0]], -self.limit), self.limit)
        return (r - x[0]) / self.tau

    def derivatives(self, t: float, x: np.ndarray, u: Mapping[str, Any]) -> np.ndarray:
        return np.array([self._rate(x, u)])

    def outputs(self, t: float, x: np.ndarray, u: Mapping[str, Any]) -> dict[str, Any]:
        o = self.output_names
        return {o[0]: x[0], o[1]: self._rate(x, u), o[2]: 0.0}
