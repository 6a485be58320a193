"""Reference filters and signal shaping blocks (thesis (3.13), Section 3.6.2)."""

from __future__ import annotations

import math
import numpy as np

from ..sim.kernel import Kernel, KernelBlock, njit

__all__ = ["ThirdOrderReferenceFilter", "SaturatedLowPass", "third_order_filter_outputs",
           "third_order_filter_derivatives", "saturated_low_pass_outputs", "saturated_low_pass_derivatives"]


# ============================================================================ (3.13)
# Parameter vector: [ω_f³, (2ζ_f + 1) ω_f², (2ζ_f + 1) ω_f] (s⁻³, s⁻², s⁻¹).

@njit
def third_order_filter_outputs(t, x, z, u, p, y):  # pragma: no cover - compiled
    """The filter states are its outputs: ``y = [x, ẋ, ẍ]`` (no feedthrough of r)."""
    y[0] = x[0]
    y[1] = x[1]
    y[2] = x[2]


@njit
def third_order_filter_derivatives(t, x, z, u, p, dx):  # pragma: no cover - compiled
    """(3.13) in state form, ``x = [x, ẋ, ẍ]``, ``u = [r]``:
    ``d/dt [x, ẋ, ẍ] = [ẋ, ẍ, ω_f³ (r − x) − (2ζ_f + 1) ω_f² ẋ − (2ζ_f + 1) ω_f ẍ]``."""
    dx[0] = x[1]
    dx[1] = x[2]
    dx[2] = p[0] * (u[0] - x[0]) - p[1] * x[1] - p[2] * x[2]


class ThirdOrderReferenceFilter(KernelBlock):
    """Third-order low-pass reference model (3.13) that supplies a smooth signal and two derivatives.

    .. math::
        \\dddot x = −ω_f³ x − (2ζ_f + 1) ω_f² \\dot x − (2ζ_f + 1) ω_f \\ddot x + ω_f³ r

    i.e. the cascade of a first-order and a second-order filter, ``x → r`` with unit gain;
    its transfer function is ``ω_f³ / ((s + ω_f)(s² + 2ζ_f ω_f s + ω_f²))``.

    Compiled kernels: :func:`third_order_filter_outputs`, :func:`third_order_filter_derivatives`,
    parameter vector ``[ω_f³, (2ζ_f + 1) ω_f², (2ζ_f + 1) ω_f]``.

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
        if len(self.output_names) != 3:
            raise ValueError(f"{name}.outputs = {outputs!r}: must name x, its rate and its second derivative")
        self.output_shapes = {s: () for s in self.output_names}
        w, z = float(omega), float(zeta)
        self.omega, self.zeta = w, z
        self.x0 = float(x0)

    def initial_state(self) -> np.ndarray:
        return np.array([self.x0, 0.0, 0.0])

    def kernel(self) -> Kernel:
        w, z = self.omega, self.zeta
        return Kernel(params=[w ** 3, (2 * z + 1) * w ** 2, (2 * z + 1) * w],
                      outputs=third_order_filter_outputs, derivatives=third_order_filter_derivatives)


# ============================================================================ Section 3.6.2
# Parameter vector: [limit (input units), τ (s)].

@njit
def _saturated_rate(x0, r, limit, tau):  # pragma: no cover - compiled
    """``(sat(r) − x)/τ`` with ``sat(r) = min(max(r, −limit), limit)`` (NaN passes through)."""
    if -limit > r:
        r = -limit
    if limit < r:
        r = limit
    return (r - x0) / tau


@njit
def saturated_low_pass_outputs(t, x, z, u, p, y):  # pragma: no cover - compiled
    """``y = [x, ẋ, 0]`` with ẋ the filter rate (this output reads the input: feedthrough)."""
    y[0] = x[0]
    y[1] = _saturated_rate(x[0], u[0], p[0], p[1])
    y[2] = 0.0


@njit
def saturated_low_pass_derivatives(t, x, z, u, p, dx):  # pragma: no cover - compiled
    """``ẋ = (sat(r) − x)/τ``, ``u = [r]``."""
    dx[0] = _saturated_rate(x[0], u[0], p[0], p[1])


class SaturatedLowPass(KernelBlock):
    """Saturation followed by a first-order low-pass filter, as used for φ0 in Section 3.6.2.

    ``ẋ = (sat(r) − x)/τ`` with ``τ = 1/(2π f_c)``; outputs x, ẋ and ẍ = 0 (the second derivative
    would need the derivative of the command; the references then carry only x and ẋ, which is
    what a position-servoed joint sees as well).

    Compiled kernels: :func:`saturated_low_pass_outputs`, :func:`saturated_low_pass_derivatives`,
    parameter vector ``[limit, τ]`` (``limit = inf`` for no saturation).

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
        if len(self.output_names) != 3:
            raise ValueError(f"{name}.outputs = {outputs!r}: must name x, its rate and its second derivative")
        self.output_shapes = {s: () for s in self.output_names}
        self.limit = float(limit)
        self.tau = 1.0 / (2.0 * math.pi * cutoff_hz)
        self.x0 = float(x0)

    def initial_state(self) -> np.ndarray:
        return np.array([self.x0])

    def kernel(self) -> Kernel:
        return Kernel(params=[self.limit, self.tau], outputs=saturated_low_pass_outputs,
                      derivatives=saturated_low_pass_derivatives)
