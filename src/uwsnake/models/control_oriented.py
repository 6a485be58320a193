"""The control-oriented model with prismatic joints, thesis (2.33) with the current (2.20).

State ``x = [phi_1..phi_{N-1}, theta, p_x, p_y, v_phi_1..v_phi_{N-1}, v_theta, v_t, v_n]``:
joint coordinates (normal distances between adjacent links, m), orientation (rad), CM
position (m) and the rates; ``v_t``, ``v_n`` are the CM velocity in the body frame.
Input: joint forces ``u`` (N, N-1 values).

Erratum: the joint damping printed ``c_d`` in (2.33e) is ``c_n``, as derived in (2.30).
"""

from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np

from ..params import RobotParameters
from ..sim.kernel import Kernel, KernelBlock, njit
from ..currents import CURRENT_SIZE, current_at
from .base import PLANT_HEADER, AbstractRobotModel, plant_header

__all__ = ["ControlOrientedModel", "control_oriented_derivatives", "control_oriented_commanded_derivatives",
           "relative_velocity_k", "control_oriented_current", "CO_P_CURRENT"]

# Parameter vector (after the plant header [kind, N, V_x, V_y]):
#   4 m, 5 c_t, 6 c_n, 7 c_p, 8 λ1, 9 λ2, 10… the packed current field (uwsnake.currents,
#   CURRENT_SIZE floats), then A Dᵀ, D Dᵀ, A D̄, (D Dᵀ)⁻¹ ((N−1)×(N−1) each, row-major).
CO_P_CURRENT = PLANT_HEADER + 6
_P_SCALARS = CO_P_CURRENT + CURRENT_SIZE


@njit(inline="always")
def relative_velocity_k(theta, v_t, v_n, vcx, vcy):  # pragma: no cover - compiled
    """``(v_t,rel, v_n,rel) = (v_t, v_n) − R_θᵀ v_c`` (2.20), m/s."""
    c = math.cos(theta)
    s = math.sin(theta)
    return v_t - (c * vcx + s * vcy), v_n - (-s * vcx + c * vcy)


@njit
def control_oriented_current(t, x, p):  # pragma: no cover - compiled
    """The current at the CM ``(x[N], x[N+1])`` at time t: ``(u, v, u_t, v_t, u_x, u_y, v_x, v_y)``
    (:func:`uwsnake.currents.current_at`). The model (2.33) has one relative velocity for the
    whole body, so a spatially varying field is read at the CM."""
    k = int(p[1]) - 1
    return current_at(p, CO_P_CURRENT, x[k + 1], x[k + 2], t)


@njit
def control_oriented_matrix(p, which):  # pragma: no cover - compiled
    """One of the (N−1)×(N−1) matrices of the parameter vector: 0 A Dᵀ, 1 D Dᵀ, 2 A D̄, 3 (D Dᵀ)⁻¹."""
    k = int(p[1]) - 1
    a = _P_SCALARS + which * k * k
    return p[a:a + k * k].reshape((k, k))


@njit
def control_oriented_outputs(t, x, z, u, p, y):  # pragma: no cover - compiled
    """``plant_state``: the whole state."""
    for i in range(x.shape[0]):
        y[i] = x[i]


@njit
def control_oriented_derivatives(t, x, z, u, p, dx):  # pragma: no cover - compiled
    """(2.33a–h) with the current (2.20); the joint damping of (2.33e) is c_n (erratum).

    With a non-constant current (beyond Assumption 2) the current is the field at the CM, and the
    pressure-gradient force of the displaced fluid, ``N m Dv_c/Dt`` (neutral buoyancy), adds
    ``R_θᵀ Dv_c/Dt`` to (v̇_t, v̇_n); it is zero for a constant current.
    """
    _control_oriented_derivatives(t, x, u, p, dx, False)


@njit
def control_oriented_commanded_derivatives(t, x, z, u, p, dx):  # pragma: no cover - compiled
    """(2.33) driven by the joint law (2.45) of this very model, with ``u = ū`` (N−1), the joint
    accelerations (2.47) that the law's forces realise: (2.33e) is ``v̇_φ = ū`` and the rest of
    (2.33) as in :func:`control_oriented_derivatives` (no joint force enters it), without the
    forces (see :class:`uwsnake.sim.kernel.Command`)."""
    _control_oriented_derivatives(t, x, u, p, dx, True)


@njit
def _control_oriented_derivatives(t, x, u, p, dx, commanded):  # pragma: no cover - compiled
    """(2.33a–h); ``commanded``: ``u`` holds the joint accelerations v̇_φ instead of the forces."""
    n = int(p[1])
    k = n - 1
    m = p[4]
    c_t = p[5]
    c_n = p[6]
    c_p = p[7]
    lam1 = p[8]
    lam2 = p[9]
    o = _P_SCALARS                         # A Dᵀ, D Dᵀ, A D̄ at p[o + w k² + i k + j], w = 0, 1, 2
    kk = k * k                             # (flat indices: a reshaped view costs ~20 ns a call)
    theta = x[k]
    v_theta = x[2 * k + 3]
    v_t = x[2 * k + 4]
    v_n = x[2 * k + 5]
    c = math.cos(theta)
    s = math.sin(theta)
    vcx, vcy, ut, vt_, ux, uy, vx_, vy_ = control_oriented_current(t, x, p)
    vt_rel, vn_rel = relative_velocity_k(theta, v_t, v_n, vcx, vcy)
    sum_phi = 0.0
    phi_adv = 0.0
    for i in range(k):
        sum_phi += x[i]
        a1 = 0.0
        a2 = 0.0
        a3 = 0.0
        if commanded:
            for j in range(k):
                a1 += p[o + 2 * kk + i * k + j] * x[k + 3 + j]
            dx[k + 3 + i] = u[i]                                                 # (2.33e) under (2.45)
        else:
            for j in range(k):
                a1 += p[o + 2 * kk + i * k + j] * x[k + 3 + j]
                a2 += p[o + i * k + j] * x[j]
                a3 += p[o + kk + i * k + j] * u[j]
            dx[k + 3 + i] = (-c_n * x[k + 3 + i] + c_p * vt_rel * a2 + a3) / m   # (2.33e)
        phi_adv += x[i] * a1
        dx[i] = x[k + 3 + i]                                                     # (2.33a)
    dx[k] = v_theta                                                              # (2.33b)
    dx[k + 1] = v_t * c - v_n * s                                                # (2.33c)
    dx[k + 2] = v_t * s + v_n * c                                                # (2.33d)
    dx[2 * k + 3] = -lam1 * v_theta + lam2 / k * vt_rel * sum_phi               # (2.33f)
    dx[2 * k + 4] = (-c_t / m * vt_rel + 2.0 * c_p / (n * m) * sum_phi * vn_rel
                     - c_p / (n * m) * phi_adv)                                  # (2.33g)
    dx[2 * k + 5] = -c_n / m * vn_rel + 2.0 * c_p / (n * m) * sum_phi * vt_rel  # (2.33h)
    if int(p[CO_P_CURRENT]) != 0:                                                # m Dv_c/Dt per unit mass
        ax = ut + ux * vcx + uy * vcy
        ay = vt_ + vx_ * vcx + vy_ * vcy
        dx[2 * k + 4] += c * ax + s * ay
        dx[2 * k + 5] += -s * ax + c * ay


class ControlOrientedModel(KernelBlock, AbstractRobotModel):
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
        self.output_shapes = {"plant_state": (2 * n + 4,)}

    def kernel(self) -> Kernel:
        p, mats = self.params, self.mats
        par = np.concatenate([plant_header(self), [p.link_mass, p.c_t, p.c_n, p.c_p, p.lambda_1, p.lambda_2],
                              self.current_field.packed(), mats.ADT.ravel(), mats.DDT.ravel(), mats.AD_bar.ravel(), mats.DDT_inv.ravel()])
        return Kernel(par, control_oriented_outputs, control_oriented_derivatives,
                      commanded_derivatives=control_oriented_commanded_derivatives)

    def outputs(self, t: float, x: np.ndarray, u: Mapping[str, Any]) -> dict[str, Any]:
        return {"plant_state": x}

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

    def _guards(self, vmax: float, wmax: float) -> list:
        """Joint coordinates (lateral displacements, m) within one body length, their rates and
        v_t, v_n within ``vmax``, v_θ within ``wmax`` (see ``divergence_guards``). The velocity
        dynamics (2.33) are linear in the velocities with a matrix that loses stability when the
        joint offset leaves (2.60) (eigenvalues (2.59)): then v_t, v_n grow exponentially."""
        from ..analysis.averaging import offset_bound
        from ..sim.guards import Guard
        p = self.params
        unstable = "the loop is unstable for these parameters (gains, rates or current far out of range)"
        offset = (f"the velocity dynamics are unstable: most likely the joint offset phi0 left the stability bound "
                  f"(2.60) |phi0| < {offset_bound(p):.4g} m of the averaged model")
        joints = [f"phi_{i}" for i in range(1, self.n)]
        out = [Guard(j, -p.body_length, p.body_length, f"joint coordinate {j}", "m",
                     "a joint displacement beyond a body length: " + unstable) for j in joints]
        out += [Guard(f"v_{j}", -vmax, vmax, f"joint velocity v_{j}", "m/s", unstable) for j in joints]
        out += [Guard("v_theta", -wmax, wmax, "angular velocity v_theta", "rad/s", offset)]
        out += [Guard(s, -vmax, vmax, f"velocity {s}", "m/s", offset) for s in ("v_t", "v_n")]
        return out

    def relative_velocity(self, theta, v_t, v_n):
        """``(v_t,rel, v_n,rel)`` of (2.20) (vectorised form of :func:`relative_velocity_k`)."""
        c, s = np.cos(theta), np.sin(theta)
        vcx, vcy = self.current
        return v_t - (c * vcx + s * vcy), v_n - (-s * vcx + c * vcy)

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

    def kinematic_signals(self, X: np.ndarray, t=None) -> dict[str, np.ndarray]:
        """CM position, inertial velocity (2.21), θ (heading and orientation coincide), v_t, v_n, relative
        (to the current at the CM, logged as ``current_x``, ``current_y`` when it is not constant and
        the times ``t`` are given)."""
        phi, theta, p, v_phi, v_theta, v_t, v_n = self.split(np.atleast_2d(X))
        c, s = np.cos(theta), np.sin(theta)
        pdot = np.column_stack([v_t * c - v_n * s, v_t * s + v_n * c])
        sig = {"p_x": p[:, 0], "p_y": p[:, 1], "theta": theta, "theta_head": theta, "theta_dot": v_theta}
        cur = None if t is None or self.current_field.is_constant else self.current_along(p, t)
        sig.update(self._velocity_signals(pdot, theta, cur))
        return sig

    def link_positions(self, x: np.ndarray) -> np.ndarray:
        """Link CMs from (2.22) with ``t = −L D̄ ē`` (erratum: L, not l) and ``n = −D̄ φ``, rotated by θ;
        shape (N, 2), or (T, N, 2) for states of shape (T, n_states), m."""
        phi, theta, p, *_ = self.split(np.asarray(x))
        t_rel = -self.params.link_length * (self.mats.D_bar @ self.mats.e_bar)
        n_rel = -(phi @ self.mats.D_bar.T)
        c, s = np.cos(theta)[..., None], np.sin(theta)[..., None]
        return np.stack([p[..., :1] + c * t_rel - s * n_rel, p[..., 1:] + s * t_rel + c * n_rel], axis=-1)
