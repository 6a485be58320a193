"""The control-oriented model with prismatic joints, thesis (2.33) with the current (2.20).

State ``x = [phi_1..phi_{N-1}, theta, p_x, p_y, v_phi_1..v_phi_{N-1}, v_theta, v_t, v_n]``:
joint coordinates (normal distances between adjacent links, m), orientation (rad), CM
position (m) and the rates; ``v_t``, ``v_n`` are the CM velocity in the body frame.
Input: joint forces ``u`` (N, N-1 values).

Erratum: the joint damping printed ``c_d`` in (2.33e) is ``c_n``, as derived in (2.30).
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from ..params import RobotParameters
from .base import AbstractRobotModel

__all__ = ["ControlOrientedModel"]


class ControlOrientedModel(AbstractRobotModel):
    """Control-oriented model (2.33).

    .. math::
        \\dot v_φ = −(c_n/m) v_φ + (c_p/m) v_{t,rel} A Dᵀ φ + (1/m) D Dᵀ u
        \\dot v_θ = −λ_1 v_θ + λ_2/(N−1) v_{t,rel} ēᵀφ
        \\dot v_t = −(c_t/m) v_{t,rel} + 2c_p/(Nm) ēᵀφ v_{n,rel} − c_p/(Nm) φᵀ A D̄ v_φ
        \\dot v_n = −(c_n/m) v_{n,rel} + 2c_p/(Nm) ēᵀφ v_{t,rel}

    with ``[v_t,rel, v_n,rel] = [v_t, v_n] − R_θᵀ v_c`` (2.20).
    """

    kind = "control_oriented"
    joint_unit = "m"

    def __init__(self, params: RobotParameters, *, current=(0.0, 0.0), position=(0.0, 0.0),
                 heading: float = 0.0) -> None:
        super().__init__(params, current=current, position=position, heading=heading)
        n = self.n
        joints = tuple(f"phi_{i}" for i in range(1, n))
        self.state_names = (joints + ("theta", "p_x", "p_y") + tuple(f"v_{j}" for j in joints)
                            + ("v_theta", "v_t", "v_n"))
        self._ADT = self.mats.ADT
        self._AD_bar = self.mats.AD_bar
        self._DDT = self.mats.DDT

    def split(self, x: np.ndarray):
        """``(phi, theta, p, v_phi, v_theta, v_t, v_n)`` views (last axis)."""
        k = self.n - 1
        return (x[..., :k], x[..., k], x[..., k + 1:k + 3], x[..., k + 3:2 * k + 3],
                x[..., 2 * k + 3], x[..., 2 * k + 4], x[..., 2 * k + 5])

    def initial_state(self) -> np.ndarray:
        x = np.zeros(2 * self.n + 4)
        k = self.n - 1
        x[k] = self.heading0
        x[k + 1:k + 3] = self.position0
        return x

    def relative_velocity(self, theta, v_t, v_n):
        """``(v_t,rel, v_n,rel)`` of (2.20)."""
        c, s = np.cos(theta), np.sin(theta)
        vcx, vcy = self.current
        return v_t - (c * vcx + s * vcy), v_n - (-s * vcx + c * vcy)

    def derivatives(self, t: float, x: np.ndarray, u: Mapping[str, Any]) -> np.ndarray:
        n, k = self.n, self.n - 1
        p = self.params
        m = p.link_mass
        phi = x[:k]
        theta = x[k]
        v_phi = x[k + 3:2 * k + 3]
        v_theta, v_t, v_n = x[2 * k + 3], x[2 * k + 4], x[2 * k + 5]
        c, s = np.cos(theta), np.sin(theta)
        vcx, vcy = self.current
        vt_rel = v_t - (c * vcx + s * vcy)
        vn_rel = v_n - (-s * vcx + c * vcy)
        sum_phi = phi.sum()
        out = np.empty_like(x)
        out[:k] = v_phi                                                    # (2.33a)
        out[k] = v_theta                                                   # (2.33b)
        out[k + 1] = v_t * c - v_n * s                                     # (2.33c)
        out[k + 2] = v_t * s + v_n * c                                     # (2.33d)
        out[k + 3:2 * k + 3] = (-p.c_n * v_phi + p.c_p * vt_rel * (self._ADT @ phi)
                                + self._DDT @ u["u"]) / m                  # (2.33e), c_d -> c_n
        out[2 * k + 3] = -p.lambda_1 * v_theta + p.lambda_2 / k * vt_rel * sum_phi   # (2.33f)
        out[2 * k + 4] = (-p.c_t / m * vt_rel + 2 * p.c_p / (n * m) * sum_phi * vn_rel
                          - p.c_p / (n * m) * (phi @ (self._AD_bar @ v_phi)))        # (2.33g)
        out[2 * k + 5] = -p.c_n / m * vn_rel + 2 * p.c_p / (n * m) * sum_phi * vt_rel  # (2.33h)
        return out

    # ----------------------------------------------------------------- signals
    def orientation(self, x: np.ndarray) -> float:
        """Orientation θ (Def. 6), rad; also the heading."""
        return float(x[self.n - 1])

    heading = orientation

    def heading_rate(self, x: np.ndarray) -> float:
        """θ̇ = v_θ, rad/s."""
        return float(x[2 * self.n + 1])

    def cm_position(self, x: np.ndarray) -> np.ndarray:
        """CM position, m."""
        k = self.n - 1
        return x[k + 1:k + 3]

    def cm_velocity(self, x: np.ndarray) -> np.ndarray:
        """CM velocity in the inertial frame (2.33c, d), m/s."""
        k = self.n - 1
        th, vt, vn = x[k], x[2 * k + 4], x[2 * k + 5]
        c, s = np.cos(th), np.sin(th)
        return np.array([vt * c - vn * s, vt * s + vn * c])

    def joint_coordinates(self, x: np.ndarray):
        """Joint coordinates φ (m) and rates v_φ (m/s)."""
        phi, _, _, v_phi, _, _, _ = self.split(x)
        return phi, v_phi

    def kinematic_signals(self, X: np.ndarray) -> dict[str, np.ndarray]:
        """CM position, inertial velocity (2.21), θ (heading and orientation coincide), v_t, v_n, relative."""
        phi, theta, p, v_phi, v_theta, v_t, v_n = self.split(np.atleast_2d(X))
        c, s = np.cos(theta), np.sin(theta)
        pdot = np.column_stack([v_t * c - v_n * s, v_t * s + v_n * c])
        sig = {"p_x": p[:, 0], "p_y": p[:, 1], "theta": theta, "theta_head": theta, "theta_dot": v_theta}
        sig.update(self._velocity_signals(pdot, theta))
        return sig

    def link_positions(self, x: np.ndarray) -> np.ndarray:
        """Link CMs from (2.22) with ``t = −L D̄ ē`` (erratum: L, not l) and ``n = −D̄ φ``, rotated by θ."""
        phi, theta, p, *_ = self.split(x)
        t_rel = -self.params.link_length * (self.mats.D_bar @ self.mats.e_bar)
        n_rel = -(self.mats.D_bar @ phi)
        c, s = np.cos(theta), np.sin(theta)
        return np.column_stack([p[0] + c * t_rel - s * n_rel, p[1] + s * t_rel + c * n_rel])
