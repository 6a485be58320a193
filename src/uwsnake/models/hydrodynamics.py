"""Fluid forces and torques on the links of the complex model (thesis (2.8)–(2.16)).

Added mass (2.9), (2.14), (2.17) is disregarded, as in Assumption 3.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["FluidModel", "drag_forces", "fluid_torques"]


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
    """

    linear_drag: bool = True
    quadratic_drag: bool = True
    fluid_torque: bool = True


def drag_forces(s, c, vx, vy, c_t, c_n, fluid: FluidModel = FluidModel()):
    """Drag forces on the link CMs in the inertial frame, (2.13).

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
    # Velocity in each link's own frame: R_theta_i^T [vx, vy].
    vt = c * vx + s * vy
    vn = c * vy - s * vx
    ft = np.zeros_like(vt)
    fn = np.zeros_like(vn)
    if fluid.linear_drag:
        ft = ft - c_t * vt
        fn = fn - c_n * vn
    if fluid.quadratic_drag:
        ft = ft - c_t * vt * np.abs(vt)
        fn = fn - c_n * vn * np.abs(vn)
    # Back to the inertial frame with R_theta_i.
    return c * ft - s * fn, s * ft + c * fn


def fluid_torques(dtheta, c_theta_1, c_theta_2, fluid: FluidModel = FluidModel()):
    """Resistive fluid torques on the links, (2.16), N m."""
    if not fluid.fluid_torque:
        return np.zeros_like(dtheta)
    return -c_theta_1 * dtheta - c_theta_2 * dtheta * np.abs(dtheta)
