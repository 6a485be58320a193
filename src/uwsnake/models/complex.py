"""The complex (first-principles) model of an underwater snake robot, thesis (2.18).

State ``x = [theta_1..theta_N, p_x, p_y, theta_dot_1..theta_dot_N, p_x_dot, p_y_dot]``
(link angles in rad, CM position in m, and their rates). Input: joint torques
``u`` (N m, N-1 values). Link N is the head.
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from ..params import RobotParameters
from .base import AbstractRobotModel
from .hydrodynamics import FluidModel, drag_forces, fluid_torques

__all__ = ["ComplexModel"]


class ComplexModel(AbstractRobotModel):
    """N-link model with anisotropic linear and quadratic drag and fluid torques, (2.18).

    .. math::
        M_θ θ̈ + W_θ θ̇² − τ_R − l S_θ K f_{D,x} + l C_θ K f_{D,y} = −Dᵀu,   N m p̈ = Eᵀ f_D

    with the drag (2.13) evaluated on the link velocities (2.6) relative to the constant
    current, the fluid torques (2.16), and no added mass (Assumption 3).

    Parameters
    ----------
    params, current, position, heading
        See :class:`~uwsnake.models.base.AbstractRobotModel`.
    fluid : FluidModel
        Which fluid effects act (all of them by default).
    """

    kind = "complex"
    joint_unit = "rad"

    def __init__(self, params: RobotParameters, *, current=(0.0, 0.0), position=(0.0, 0.0),
                 heading: float = 0.0, fluid: FluidModel = FluidModel()) -> None:
        super().__init__(params, current=current, position=position, heading=heading)
        self.fluid = fluid
        n = self.n
        self.state_names = (tuple(f"theta_{i}" for i in range(1, n + 1)) + ("p_x", "p_y")
                            + tuple(f"theta_dot_{i}" for i in range(1, n + 1)) + ("p_x_dot", "p_y_dot"))
        p = params
        self._ml2 = p.link_mass * p.l ** 2
        self._lKT = p.l * self.mats.K.T
        self._lK = p.l * self.mats.K
        self._JI = p.link_inertia * np.eye(n)

    # ----------------------------------------------------------------- state layout
    def split(self, x: np.ndarray):
        """``(theta, p, theta_dot, p_dot)`` views of a state (or of a stack of states, last axis)."""
        n = self.n
        return x[..., :n], x[..., n:n + 2], x[..., n + 2:2 * n + 2], x[..., 2 * n + 2:]

    def initial_state(self) -> np.ndarray:
        x = np.zeros(2 * self.n + 4)
        x[:self.n] = self.heading0
        x[self.n:self.n + 2] = self.position0
        return x

    # ----------------------------------------------------------------- dynamics
    def link_velocities(self, s, c, dtheta, pdot):
        """Link CM velocities (2.6): ``Ẋ = l Kᵀ S_θ θ̇ + e ṗ_x``, ``Ẏ = −l Kᵀ C_θ θ̇ + e ṗ_y``."""
        return self._lKT @ (s * dtheta) + pdot[0], -(self._lKT @ (c * dtheta)) + pdot[1]

    def dynamics_terms(self, x: np.ndarray):
        """The terms of (2.18) that do not depend on the joint torques.

        Returns
        -------
        M : ndarray (N, N)
            Rotational inertia ``M_θ = J I + m l² (S V S + C V C) = J I + m l² V∘cos(θ_i − θ_j)``.
        F : ndarray (N,)
            ``−W_θ θ̇² + τ_R + l S_θ K f_{D,x} − l C_θ K f_{D,y}``, with
            ``W_θ = m l² (S V C − C V S) = m l² V∘sin(θ_i − θ_j)``, so that ``M θ̈ = F − Dᵀu``.
        f_x, f_y : ndarray (N,)
            Drag forces on the links (2.13), N.
        """
        n = self.n
        theta = x[:n]
        dtheta = x[n + 2:2 * n + 2]
        pdot = x[2 * n + 2:]
        s, c = np.sin(theta), np.cos(theta)
        xd, yd = self.link_velocities(s, c, dtheta, pdot)
        p = self.params
        f_x, f_y = drag_forces(s, c, xd - self.current[0], yd - self.current[1], p.c_t, p.c_n, self.fluid)
        diff = theta[:, None] - theta[None, :]
        V = self.mats.V
        M = self._JI + self._ml2 * (V * np.cos(diff))
        W = self._ml2 * (V * np.sin(diff))
        F = (-(W @ (dtheta * dtheta)) + fluid_torques(dtheta, p.c_theta_1, p.c_theta_2, self.fluid)
             + s * (self._lK @ f_x) - c * (self._lK @ f_y))
        return M, F, f_x, f_y

    def accelerations(self, x: np.ndarray, u: np.ndarray):
        """``(θ̈, p̈)`` from (2.18a) and (2.18b) for joint torques ``u``."""
        M, F, f_x, f_y = self.dynamics_terms(x)
        ddtheta = np.linalg.solve(M, F - self.mats.D.T @ u)
        ddp = np.array([f_x.sum(), f_y.sum()]) / self.params.total_mass
        return ddtheta, ddp

    def derivatives(self, t: float, x: np.ndarray, u: Mapping[str, Any]) -> np.ndarray:
        ddtheta, ddp = self.accelerations(x, u["u"])
        n = self.n
        out = np.empty_like(x)
        out[:n + 2] = x[n + 2:]
        out[n + 2:2 * n + 2] = ddtheta
        out[2 * n + 2:] = ddp
        return out

    # ----------------------------------------------------------------- signals
    def joint_coordinates(self, x: np.ndarray):
        """Joint angles (2.1) ``φ_i = θ_{i+1} − θ_i`` and their rates, rad and rad/s."""
        theta, _, dtheta, _ = self.split(x)
        return np.diff(theta, axis=-1), np.diff(dtheta, axis=-1)

    def kinetic_energy(self, x: np.ndarray) -> float:
        """``½ Σ m (ẋ_i² + ẏ_i²) + ½ Σ J θ̇_i²``, J."""
        theta, _, dtheta, pdot = self.split(x)
        xd, yd = self.link_velocities(np.sin(theta), np.cos(theta), dtheta, pdot)
        p = self.params
        return 0.5 * p.link_mass * float(xd @ xd + yd @ yd) + 0.5 * p.link_inertia * float(dtheta @ dtheta)

    def kinematic_signals(self, X: np.ndarray) -> dict[str, np.ndarray]:
        """CM position and velocity, θ̄ (2.3), θ_N (Def. 4), v_t, v_n (2.5) and relative (2.7).

        ``theta`` is the average orientation θ̄ (Def. 3); ``theta_head`` the head-link angle θ_N;
        v_t, v_n are with respect to the heading θ_N, as in (2.5).
        """
        theta, p, dtheta, pdot = self.split(np.atleast_2d(X))
        sig = {"p_x": p[:, 0], "p_y": p[:, 1], "theta": theta.mean(axis=1),
               "theta_head": theta[:, -1], "theta_dot": dtheta.mean(axis=1)}
        sig.update(self._velocity_signals(pdot, theta[:, -1]))
        for i in range(self.n):
            sig[f"theta_{i + 1}"] = theta[:, i]
        return sig

    def link_positions(self, x: np.ndarray) -> np.ndarray:
        """Link CMs ``X = −l Kᵀ cos θ + e p_x``, ``Y = −l Kᵀ sin θ + e p_y``, shape (N, 2), m."""
        theta, p, _, _ = self.split(x)
        return np.column_stack([-self._lKT @ np.cos(theta) + p[0], -self._lKT @ np.sin(theta) + p[1]])

    def orientation(self, x: np.ndarray) -> float:
        """Average orientation θ̄ (2.3), rad."""
        return float(np.mean(x[:self.n]))

    def heading(self, x: np.ndarray) -> float:
        """Heading θ_N (Def. 4), rad."""
        return float(x[self.n - 1])

    def heading_rate(self, x: np.ndarray) -> float:
        """θ̇_N, rad/s."""
        return float(x[2 * self.n + 1])

    def cm_position(self, x: np.ndarray) -> np.ndarray:
        """CM position p (2.2), m."""
        return x[self.n:self.n + 2]

    def cm_velocity(self, x: np.ndarray) -> np.ndarray:
        """CM velocity ṗ, m/s."""
        return x[2 * self.n + 2:]

    def link_angles(self, x: np.ndarray) -> np.ndarray:
        """Link angles θ, rad."""
        return self.split(x)[0]
