"""Ocean current observers (thesis (4.10)–(4.11)) and the known current in place of an estimate.

The equations live once, in the compiled kernels of this module (signature
``(t, x, z, u, p, y|dx)``, see :mod:`uwsnake.sim.kernel`); the blocks' Python methods call them.
"""

from __future__ import annotations

import math

import numpy as np

from .sim.kernel import Kernel, KernelBlock, njit

__all__ = ["CurrentObserver", "KnownCurrent"]


@njit
def current_observer_outputs(t, x, z, u, p, y):  # pragma: no cover - compiled
    """(4.11) ``v̂_c = z + k_o p``. ``x = z`` (2), ``u = [p (2), θ_N, v_rel (2)]``, ``p = [k_o]``."""
    k = p[0]
    y[0] = x[0] + k * u[0]
    y[1] = x[1] + k * u[1]


@njit
def current_observer_derivatives(t, x, z, u, p, dx):  # pragma: no cover - compiled
    """(4.10) ``ż = −k_o z − k_o² p − k_o R_θN v_rel``."""
    k = p[0]
    th = u[2]
    c = math.cos(th)
    s = math.sin(th)
    vt = u[3]
    vn = u[4]
    dx[0] = -k * x[0] - k * k * u[0] - k * (c * vt - s * vn)
    dx[1] = -k * x[1] - k * k * u[1] - k * (s * vt + c * vn)


class CurrentObserver(KernelBlock):
    """Reduced-order current observer (4.10)–(4.11) from position and relative velocity.

    .. math::
        \\dot z = −k_o z − k_o² p − k_o R_{θ_N} v_{rel},\\qquad \\hat v_c = z + k_o p

    With ``ṗ = R_θN v_rel + v_c`` (4.8) the error ``v_c − v̂_c`` obeys ``ė = −k_o e``: it decays as
    ``e^{−k_o t}`` along any trajectory.

    Inputs ``position`` (m), ``theta_head`` (rad), ``v_rel`` (head-frame relative velocity (4.4),
    m/s). Output ``current_estimate`` (m/s). State ``z`` (2, m/s). Initial state ``z0`` (as in
    Section 4.3.2, where z(0) is given; the initial estimate is then ``z(0) + k_o p(0)``).
    Kernels :func:`current_observer_outputs`, :func:`current_observer_derivatives`,
    ``p = [k_o]`` (1/s).
    """

    name = "observer"
    state_names = ("z_x", "z_y")
    input_names = ("position", "theta_head", "v_rel")
    output_names = ("current_estimate",)
    output_shapes = {"current_estimate": (2,)}
    output_columns = {"current_estimate": ("current_estimate_x", "current_estimate_y")}
    feedthrough = True

    def __init__(self, *, gain: float, z0=(0.0, 0.0)) -> None:
        if not (math.isfinite(gain) and gain > 0):
            raise ValueError(f"observer.gain = {gain!r}: must be a finite number > 0 (1/s)")
        self.gain = float(gain)
        self.z0 = np.asarray(z0, dtype=float).reshape(2)

    def initial_state(self) -> np.ndarray:
        return self.z0.copy()

    def kernel(self) -> Kernel:
        return Kernel(params=[self.gain], outputs=current_observer_outputs,
                      derivatives=current_observer_derivatives)


@njit
def known_current_outputs(t, x, z, u, p, y):  # pragma: no cover - compiled
    """``y = p = [V_x, V_y]`` (m/s)."""
    y[0] = p[0]
    y[1] = p[1]


class KnownCurrent(KernelBlock):
    """The known current in place of an estimate (``[observer] enabled = false``, as Section 4.4.5).

    Block name ``observer`` (it stands where :class:`CurrentObserver` would), output
    ``current_estimate`` = the given current (2, m/s). Kernel :func:`known_current_outputs`,
    ``p = [V_x, V_y]``.
    """

    name = "observer"
    output_names = ("current_estimate",)
    output_shapes = {"current_estimate": (2,)}
    output_columns = {"current_estimate": ("current_estimate_x", "current_estimate_y")}
    feedthrough = False

    def __init__(self, value) -> None:
        self.value = np.asarray(value, dtype=float).reshape(2)

    def kernel(self) -> Kernel:
        return Kernel(params=self.value, outputs=known_current_outputs)
