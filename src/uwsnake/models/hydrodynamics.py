"""Fluid forces and torques on the links of the complex model (thesis (2.8)–(2.16)).

Added mass (2.9), (2.11), (2.14), (2.17) is disregarded by default, as in Assumption 3; the switch
``FluidModel.added_mass`` turns it on in the complex model's kernel
(:func:`uwsnake.models.complex.complex_dynamics_terms`), where it changes the mass matrix.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..sim.kernel import njit

__all__ = ["FluidModel", "drag_forces", "fluid_torques", "link_drag", "link_fluid_torque"]


@dataclass(frozen=True)
class FluidModel:
    """Which fluid effects act on the links.

    Parameters
    ----------
    linear_drag : bool
        Linear drag (2.13b).
    quadratic_drag : bool
        Quadratic drag (2.13c). The thesis uses the same coefficients ``c_t``, ``c_n``
        for both; so do we.
    fluid_torque : bool
        Resistive fluid torques (2.16).
    added_mass : bool
        Added mass (2.9)/(2.14) and added inertia (2.11)/(2.17), with the robot's ``mu_n`` and
        ``mu_theta``. Off by default (Assumption 3).
    """

    linear_drag: bool = True
    quadratic_drag: bool = True
    fluid_torque: bool = True
    added_mass: bool = False


@njit(inline="always")
def link_drag(s, c, vx, vy, c_t, c_n, linear, quadratic):  # pragma: no cover - compiled
    """Drag force (2.13) on one link CM in the inertial frame, N.

    ``s``, ``c``: sin and cos of the link angle; ``vx``, ``vy``: the link velocity relative to the
    water, m/s; ``linear``, ``quadratic`` switch (2.13b) and (2.13c). The velocity is turned into
    the link frame (``R_θᵀ``), the tangential/normal drag applied, and the force turned back.
    """
    vt = c * vx + s * vy
    vn = c * vy - s * vx
    ft = 0.0
    fn = 0.0
    if linear:
        ft -= c_t * vt
        fn -= c_n * vn
    if quadratic:
        ft -= c_t * vt * abs(vt)
        fn -= c_n * vn * abs(vn)
    return c * ft - s * fn, s * ft + c * fn


@njit(inline="always")
def link_fluid_torque(dtheta, c_theta_1, c_theta_2):  # pragma: no cover - compiled
    """Resistive fluid torque (2.16) on one link (or element-wise on an array), N m."""
    return -c_theta_1 * dtheta - c_theta_2 * dtheta * np.abs(dtheta)


@njit
def _drag_many(s, c, vx, vy, c_t, c_n, linear, quadratic, fx, fy):  # pragma: no cover - compiled
    for i in range(s.shape[0]):
        fx[i], fy[i] = link_drag(s[i], c[i], vx[i], vy[i], c_t, c_n, linear, quadratic)


def drag_forces(s, c, vx, vy, c_t, c_n, fluid: FluidModel = FluidModel()):
    """Drag forces on the link CMs in the inertial frame, (2.13) (:func:`link_drag` element-wise).

    Parameters
    ----------
    s, c : ndarray, shape (..., N)
        sin and cos of the link angles.
    vx, vy : ndarray, shape (..., N)
        Link CM velocities relative to the water, ``Ẋ - e V_x`` and ``Ẏ - e V_y``, m/s.
    c_t, c_n : float
        Tangential and normal drag parameters.

    Returns
    -------
    f_x, f_y : ndarray, shape (..., N)
        Force components, N.
    """
    s, c, vx, vy = (np.ascontiguousarray(a, dtype=float) for a in np.broadcast_arrays(s, c, vx, vy))
    fx = np.empty(s.size)
    fy = np.empty(s.size)
    _drag_many(s.ravel(), c.ravel(), vx.ravel(), vy.ravel(), float(c_t), float(c_n), bool(fluid.linear_drag),
               bool(fluid.quadratic_drag), fx, fy)
    return fx.reshape(s.shape), fy.reshape(s.shape)


def fluid_torques(dtheta, c_theta_1, c_theta_2, fluid: FluidModel = FluidModel()):
    """Resistive fluid torques on the links, (2.16), N m (:func:`link_fluid_torque` element-wise)."""
    dtheta = np.asarray(dtheta, dtype=float)
    if not fluid.fluid_torque:
        return np.zeros_like(dtheta)
    return link_fluid_torque(dtheta, c_theta_1, c_theta_2)
