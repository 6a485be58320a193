"""The complex (first-principles) model of an underwater snake robot, thesis (2.18).

State ``x = [theta_1..theta_N, p_x, p_y, theta_dot_1..theta_dot_N, p_x_dot, p_y_dot]``
(link angles in rad, CM position in m, and their rates). Input: joint torques
``u`` (N m, N-1 values). Link N is the head.
"""

from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np

from ..params import RobotParameters
from ..sim.kernel import Kernel, KernelBlock, njit
from .base import PLANT_HEADER, AbstractRobotModel, plant_header
from ..currents import CURRENT_SIZE, AbstractCurrent, current_at
from .hydrodynamics import FluidModel, link_drag, link_fluid_torque

__all__ = ["ComplexModel", "complex_dynamics_terms", "complex_dynamics_terms_scratch", "complex_derivatives", "cholesky_solve", "COMPLEX_PARAM_HEAD"]

# Parameter vector of the complex model (after the plant header [kind, N, V_x, V_y]):
#   4 m l², 5 J, 6 c_t, 7 c_n, 8 c_θ1, 9 c_θ2, 10 linear, 11 quadratic, 12 torque (flags 1/0),
#   13 N m, 14 added mass (flag 1/0), 15 μ_n, 16 μ_θ, 17 m (displaced fluid mass of a neutrally
#   buoyant link, for the pressure-gradient force of a non-constant current), 18… the packed
#   current field (uwsnake.currents, CURRENT_SIZE floats), then V (N×N), l K (N×N), row-major.
_P_CURRENT = PLANT_HEADER + 14
_P_SCALARS = _P_CURRENT + CURRENT_SIZE
#: Length of the complex model's parameter vector before its matrices (other kernels that append
#: to it, like the feedback-linearising joint law, find their part at ``COMPLEX_PARAM_HEAD + 2 N²``).
COMPLEX_PARAM_HEAD = _P_SCALARS


# ============================================================================ kernels
@njit
def complex_dynamics_terms(t, x, p, M, F, fx, fy, G):  # pragma: no cover - compiled
    """:func:`complex_dynamics_terms_scratch` with its scratch (2N floats) allocated here."""
    return complex_dynamics_terms_scratch(t, x, p, M, F, fx, fy, G, np.empty(2 * int(p[1])))


@njit
def complex_dynamics_terms_scratch(t, x, p, M, F, fx, fy, G, s):  # pragma: no cover - compiled
    """The torque-free terms of (2.18) at time ``t`` and state ``x``, with the fluid forces of the
    current field and, when switched on, added mass (2.9), (2.11), (2.14), (2.15), (2.17).

    Fills ``M`` (N×N, flat row-major: ``M[i N + j]``), ``F`` (N), the link forces ``fx``, ``fy`` (N)
    and ``G`` (2×N, flat: ``G[j]``, ``G[N + j]``) such that

        ``M θ̈ = F − Dᵀu``   and   ``p̈ = r − G θ̈``,   with ``r`` returned as ``(r_x, r_y)``.

    Without added mass (Assumption 3): ``M = M_θ = J I + m l² V∘cos(θ_i − θ_j)``,
    ``F = −W_θ θ̇² + τ_R + l S_θ K f_x − l C_θ K f_y`` with ``W_θ = m l² V∘sin(θ_i − θ_j)``,
    ``G = 0`` and ``r = Σ f / (N m)`` — exactly (2.18). ``f`` is the drag (2.13) on the link
    velocities (2.6) relative to the current at each link's position ``v_c(X_i, Y_i, t)``, plus, for a
    non-constant current, the pressure-gradient (Froude–Krylov) force ``m Dv_c/Dt`` of the fluid
    that the neutrally buoyant link displaces (zero for Assumption 2's constant current).

    With added mass the link force (2.9) is ``f_A,i = −μ_n n_i (d/dt v_n,rel,i)`` with
    ``n_i = [−sin θ_i, cos θ_i]``, and (2.15) gives ``d/dt v_n,rel,i = n_iᵀ(a_i − v̇_c,i) − θ̇_i v_t,rel,i``
    (``v̇_c,i`` the rate of the current along the link's path). The link acceleration is linear in
    the generalised accelerations, ``n_iᵀ a_i = B_i [θ̈; p̈] + b_i`` with ``B_i = [−l K_ji cos(θ_i −
    θ_j)]_j, −sin θ_i, cos θ_i]`` and ``b_i = −l Σ_j K_ji sin(θ_i − θ_j) θ̇_j²`` (from (2.6)). The
    acceleration part enters the mass matrix of the coordinates (θ, p) as ``μ_n Σ_i B_iᵀ B_i``
    (projected through the same ``∂(X_i, Y_i)/∂(θ, p)`` that turns f_D into ``l S K f_x − l C K
    f_y`` and ``Σ f``), the rest is a link force added to ``f``; (2.11)/(2.17) add ``μ_θ`` to the
    diagonal. p̈ no longer decouples from θ̈: the 2×2 CM block ``M_pp = N m I + μ_n Σ n_i n_iᵀ`` is
    eliminated (Schur complement), ``M = M_θθ − M_θp M_pp⁻¹ M_pθ`` (symmetric positive definite),
    ``F = F_θ − M_θp M_pp⁻¹ Σ f``, ``G = M_pp⁻¹ M_pθ``, ``r = M_pp⁻¹ Σ f``.

    ``s`` (2N floats) is scratch for sin θ and cos θ (the caller's buffer: no allocation here).
    """
    n = int(p[1])
    ml2 = p[4]
    J = p[5]
    c_t = p[6]
    c_n = p[7]
    c_th1 = p[8]
    c_th2 = p[9]
    lin = p[10] != 0.0
    quad = p[11] != 0.0
    torque = p[12] != 0.0
    nm = p[13]
    am = p[14] != 0.0
    mu_n = p[15]
    mu_th = p[16]
    m_f = p[17]
    ckind = int(p[_P_CURRENT])
    vo = _P_SCALARS                                     # p[vo + i * n + j] = p[vo + i n + j] (no reshaped views:
    ko = _P_SCALARS + n * n                             # each costs ~20 ns); l K[i, j] = p[ko + i n + j]
    c = s[n:]                                            # s: sin θ, then cos θ
    for i in range(n):
        s[i] = math.sin(x[i])
        c[i] = math.cos(x[i])
    px = x[n]
    py = x[n + 1]
    pdx = x[2 * n + 2]
    pdy = x[2 * n + 3]
    sum_fx = 0.0
    sum_fy = 0.0
    # (2.6) summed row by row of l K (contiguous, no reduction chain; each sum over j in the same
    # order as Σ_j, so the same bits): fx, fy hold l Kᵀ S θ̇ and l Kᵀ C θ̇ until the drag replaces them
    for i in range(n):
        fx[i] = 0.0
        fy[i] = 0.0
    for j in range(n):
        d = x[n + 2 + j]
        sj = s[j]
        cj = c[j]
        for i in range(n):
            fx[i] += p[ko + j * n + i] * sj * d
            fy[i] += p[ko + j * n + i] * cj * d
    for i in range(n):
        # (2.6): Ẋ = l Kᵀ S θ̇ + e ṗ_x, Ẏ = −l Kᵀ C θ̇ + e ṗ_y, relative to the current
        ax = fx[i]
        ay = fy[i]
        xi = px
        yi = py
        if ckind >= 2:                                  # fields that vary in space: the link CM (2.4)
            for j in range(n):
                xi -= p[ko + j * n + i] * c[j]
                yi -= p[ko + j * n + i] * s[j]
        vcx, vcy, ut, vt, ux, uy, vx, vy = current_at(p, _P_CURRENT, xi, yi, t)
        xd = ax + pdx
        yd = -ay + pdy
        rx = xd - vcx
        ry = yd - vcy
        fx[i], fy[i] = link_drag(s[i], c[i], rx, ry, c_t, c_n, lin, quad)
        if ckind != 0:                                  # pressure gradient of the fluid: m Dv_c/Dt
            fx[i] += m_f * (ut + ux * vcx + uy * vcy)
            fy[i] += m_f * (vt + vx * vcx + vy * vcy)
        if am:                                          # (2.9)/(2.15): the velocity-dependent part
            bi = 0.0
            for j in range(n):
                d = x[n + 2 + j]
                bi -= p[ko + j * n + i] * (s[i] * c[j] - c[i] * s[j]) * d * d
            dvx = ut + ux * xd + uy * yd                # v̇_c along the link's path
            dvy = vt + vx * xd + vy * yd
            q = bi - (-s[i] * dvx + c[i] * dvy) - x[n + 2 + i] * (c[i] * rx + s[i] * ry)
            fx[i] += mu_n * s[i] * q                    # −μ_n n_i q
            fy[i] -= mu_n * c[i] * q
        sum_fx += fx[i]
        sum_fy += fy[i]
    # M_θ, W_θ θ̇² and l K f column by column (the sums over j in order, as above); F, G[:n], G[n:]
    # hold Σ_j l K_ij f_x,j, Σ_j l K_ij f_y,j and Σ_j V_ij sin(θ_i − θ_j) θ̇_j² until F is formed
    wq = G[n:]
    ky = G[:n]
    for i in range(n):
        F[i] = 0.0
        ky[i] = 0.0
        wq[i] = 0.0
    for j in range(n):
        d = x[n + 2 + j]
        sj = s[j]
        cj = c[j]
        fxj = fx[j]
        fyj = fy[j]
        for i in range(n):
            cij = c[i] * cj + s[i] * sj                 # cos(θ_i − θ_j)
            sij = s[i] * cj - c[i] * sj                 # sin(θ_i − θ_j)
            M[i * n + j] = ml2 * p[vo + i * n + j] * cij
            wq[i] += p[vo + i * n + j] * sij * d * d
            F[i] += p[ko + i * n + j] * fxj
            ky[i] += p[ko + i * n + j] * fyj
    for i in range(n):
        M[i * n + i] += J
        Fi = -ml2 * wq[i] + s[i] * F[i] - c[i] * ky[i]
        if torque:                                      # (2.16)
            Fi += link_fluid_torque(x[n + 2 + i], c_th1, c_th2)
        F[i] = Fi
    if not am:
        for j in range(n):
            G[j] = 0.0
            G[n + j] = 0.0
        return sum_fx / nm, sum_fy / nm
    # added mass: μ_n Σ_i B_iᵀ B_i on (θ, p), μ_θ I on θ (2.17), then eliminate p̈
    B = np.empty((n, n))                                # B[i, j] = −l K_ji cos(θ_i − θ_j)
    for i in range(n):
        for j in range(n):
            B[i, j] = -p[ko + j * n + i] * (c[i] * c[j] + s[i] * s[j])
    mxx = nm
    mxy = 0.0
    myy = nm
    for i in range(n):
        mxx += mu_n * s[i] * s[i]
        mxy -= mu_n * s[i] * c[i]
        myy += mu_n * c[i] * c[i]
    Mtp = np.empty((n, 2))                              # M_θp
    for j in range(n):
        a0 = 0.0
        a1 = 0.0
        for i in range(n):
            a0 -= B[i, j] * s[i]
            a1 += B[i, j] * c[i]
        Mtp[j, 0] = mu_n * a0
        Mtp[j, 1] = mu_n * a1
        for k in range(n):
            acc = 0.0
            for i in range(n):
                acc += B[i, j] * B[i, k]
            M[j * n + k] += mu_n * acc
        M[j * n + j] += mu_th
    det = mxx * myy - mxy * mxy
    ixx = myy / det
    ixy = -mxy / det
    iyy = mxx / det
    rx_ = ixx * sum_fx + ixy * sum_fy
    ry_ = ixy * sum_fx + iyy * sum_fy
    for j in range(n):
        G[j] = ixx * Mtp[j, 0] + ixy * Mtp[j, 1]
        G[n + j] = ixy * Mtp[j, 0] + iyy * Mtp[j, 1]
    for j in range(n):
        F[j] -= Mtp[j, 0] * rx_ + Mtp[j, 1] * ry_
        for k in range(n):
            M[j * n + k] -= Mtp[j, 0] * G[k] + Mtp[j, 1] * G[n + k]
    return rx_, ry_


@njit
def cholesky_solve(A, b, n):  # pragma: no cover - compiled
    """Solve ``A v = b`` in place (``b`` becomes v) for symmetric positive definite ``A`` (N×N, flat
    row-major: ``A[i n + j]``; its lower triangle is read and overwritten by the Cholesky factor)."""
    for j in range(n):
        d = A[j * n + j]
        for k in range(j):
            d -= A[j * n + k] * A[j * n + k]
        d = math.sqrt(d)
        A[j * n + j] = d
        for i in range(j + 1, n):
            acc = A[i * n + j]
            for k in range(j):
                acc -= A[i * n + k] * A[j * n + k]
            A[i * n + j] = acc / d
    for i in range(n):
        acc = b[i]
        for k in range(i):
            acc -= A[i * n + k] * b[k]
        b[i] = acc / A[i * n + i]
    for i in range(n - 1, -1, -1):
        acc = b[i]
        for k in range(i + 1, n):
            acc -= A[k * n + i] * b[k]
        b[i] = acc / A[i * n + i]


@njit
def complex_outputs(t, x, z, u, p, y):  # pragma: no cover - compiled
    """``plant_state``: the whole state."""
    for i in range(x.shape[0]):
        y[i] = x[i]


@njit
def complex_derivatives(t, x, z, u, p, dx):  # pragma: no cover - compiled
    """(2.18): ``M θ̈ = F − Dᵀu`` (solved by Cholesky, M is positive definite) and ``p̈ = r − G θ̈``
    (``N m p̈ = Σ f_D`` without added mass); see :func:`complex_dynamics_terms`."""
    n = int(p[1])
    buf = np.empty(n * n + 7 * n)                      # one allocation for M, F, f_x, f_y, G, sin/cos (flat)
    M = buf[:n * n]
    F = buf[n * n:n * n + n]
    fx = buf[n * n + n:n * n + 2 * n]
    fy = buf[n * n + 2 * n:n * n + 3 * n]
    G = buf[n * n + 3 * n:n * n + 5 * n]
    rx, ry = complex_dynamics_terms_scratch(t, x, p, M, F, fx, fy, G, buf[n * n + 5 * n:])
    for i in range(n):                                 # F − Dᵀu, (Dᵀu)_i = u_i − u_{i−1}
        if i < n - 1:
            F[i] -= u[i]
        if i > 0:
            F[i] += u[i - 1]
    cholesky_solve(M, F, n)
    for i in range(n + 2):
        dx[i] = x[n + 2 + i]
    for i in range(n):
        dx[n + 2 + i] = F[i]
    if p[14] != 0.0:
        for i in range(n):
            rx -= G[i] * F[i]
            ry -= G[n + i] * F[i]
    dx[2 * n + 2] = rx
    dx[2 * n + 3] = ry


class ComplexModel(KernelBlock, AbstractRobotModel):
    """N-link model with anisotropic linear and quadratic drag and fluid torques, (2.18).

    .. math::
        M_θ θ̈ + W_θ θ̇² − τ_R − l S_θ K f_{D,x} + l C_θ K f_{D,y} = −Dᵀu,   N m p̈ = Eᵀ f_D

    with the drag (2.13) evaluated on the link velocities (2.6) relative to the current at each
    link (constant by default, Assumption 2; any :mod:`uwsnake.currents` field), the fluid torques
    (2.16), and no added mass (Assumption 3) unless ``fluid.added_mass`` is on: then (2.9), (2.11)
    with the robot's ``mu_n``, ``mu_theta`` (see :func:`complex_dynamics_terms`).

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
        if not isinstance(fluid, FluidModel):
            raise TypeError(f"ComplexModel: fluid must be a FluidModel, got {type(fluid).__name__}")
        self.fluid = fluid
        n = self.n
        self.state_names = (tuple(f"theta_{i}" for i in range(1, n + 1)) + ("p_x", "p_y")
                            + tuple(f"theta_dot_{i}" for i in range(1, n + 1)) + ("p_x_dot", "p_y_dot"))
        p = params
        self._lKT = p.l * self.mats.K.T
        self.output_shapes = {"plant_state": (2 * n + 4,)}

    def kernel(self) -> Kernel:
        p, f = self.params, self.fluid
        am = bool(f.added_mass)
        par = np.concatenate([plant_header(self),
                              [p.link_mass * p.l ** 2, p.link_inertia, p.c_t, p.c_n, p.c_theta_1, p.c_theta_2,
                               float(f.linear_drag), float(f.quadratic_drag), float(f.fluid_torque), p.total_mass,
                               float(am), p.mu_n if am else 0.0, p.mu_theta if am else 0.0, p.link_mass],
                              self.current_field.packed(),
                              self.mats.V.ravel(), (p.l * self.mats.K).ravel()])
        return Kernel(par, complex_outputs, complex_derivatives)

    def outputs(self, t: float, x: np.ndarray, u: Mapping[str, Any]) -> dict[str, Any]:
        return {"plant_state": x}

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

    def dynamics_terms(self, x: np.ndarray, t: float = 0.0):
        """The terms of (2.18) that do not depend on the joint torques (the compiled
        :func:`complex_dynamics_terms`) at state ``x`` and time ``t`` (s; the current may vary).

        Returns
        -------
        M : ndarray (N, N)
            Rotational inertia ``M_θ = J I + m l² (S V S + C V C) = J I + m l² V∘cos(θ_i − θ_j)``
            (with added mass: the Schur complement described in :func:`complex_dynamics_terms`).
        F : ndarray (N,)
            ``−W_θ θ̇² + τ_R + l S_θ K f_{D,x} − l C_θ K f_{D,y}``, with
            ``W_θ = m l² (S V C − C V S) = m l² V∘sin(θ_i − θ_j)``, so that ``M θ̈ = F − Dᵀu``.
        f_x, f_y : ndarray (N,)
            Fluid forces on the links (drag (2.13), plus the current's pressure gradient and the
            velocity-dependent added-mass terms where they act), N.
        """
        n = self.n
        M, F, f_x, f_y, G = np.empty(n * n), np.empty(n), np.empty(n), np.empty(n), np.empty(2 * n)
        complex_dynamics_terms(float(t), np.ascontiguousarray(x, dtype=float), self.compiled().params, M, F, f_x,
                               f_y, G)
        return M.reshape((n, n)), F, f_x, f_y

    def fluid_kinetic_energy(self, x: np.ndarray) -> float:
        """Kinetic energy of the added mass, ``½ Σ μ_n v_n,rel,i² + ½ Σ μ_θ θ̇_i²`` (J; zero when
        ``fluid.added_mass`` is off). With a constant current, relative to it; at rest water, the
        work of (2.9) and (2.11) is minus its rate."""
        if not self.fluid.added_mass:
            return 0.0
        theta, _, dtheta, pdot = self.split(x)
        s, c = np.sin(theta), np.cos(theta)
        xd, yd = self.link_velocities(s, c, dtheta, pdot)
        vn = -s * (xd - self.current[0]) + c * (yd - self.current[1])
        p = self.params
        return 0.5 * p.mu_n * float(vn @ vn) + 0.5 * p.mu_theta * float(dtheta @ dtheta)

    def _guards(self, vmax: float, wmax: float) -> list:
        """Joint angles (2.1) within ±π (beyond, adjacent links pass through each other), link
        rates within ``wmax``, CM velocity within ``vmax`` (see ``divergence_guards``)."""
        from ..sim.guards import Guard
        n = self.n
        unstable = "the loop is unstable for these parameters (gains, rates, offsets or current far out of range)"
        out = [Guard(f"theta_{i + 1}", -math.pi, math.pi, f"joint angle phi_{i} = theta_{i + 1} - theta_{i}", "rad",
                     "the links fold through each other: the joint control cannot hold the gait "
                     "(gains, amplitude or offset far out of range)", minus=f"theta_{i}") for i in range(1, n)]
        out += [Guard(f"theta_dot_{i}", -wmax, wmax, f"link angular rate theta_dot_{i}", "rad/s", unstable)
                for i in range(1, n + 1)]
        out += [Guard(s, -vmax, vmax, f"CM velocity {s}", "m/s", unstable) for s in ("p_x_dot", "p_y_dot")]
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

    def kinematic_signals(self, X: np.ndarray, t=None) -> dict[str, np.ndarray]:
        """CM position and velocity, θ̄ (2.3), θ_N (Def. 4), v_t, v_n (2.5) and relative (2.7).

        With a non-constant current and the times ``t`` given, the relative velocities are taken to
        the current at the CM, which is logged as ``current_x``, ``current_y``.

        ``theta`` is the average orientation θ̄ (Def. 3); ``theta_head`` the head-link angle θ_N;
        v_t, v_n are with respect to the heading θ_N, as in (2.5).
        """
        theta, p, dtheta, pdot = self.split(np.atleast_2d(X))
        sig = {"p_x": p[:, 0], "p_y": p[:, 1], "theta": theta.mean(axis=1),
               "theta_head": theta[:, -1], "theta_dot": dtheta.mean(axis=1)}
        cur = None if t is None or self.current_field.is_constant else self.current_along(p, t)
        sig.update(self._velocity_signals(pdot, theta[:, -1], cur))
        for i in range(self.n):
            sig[f"theta_{i + 1}"] = theta[:, i]
        return sig

    def link_positions(self, x: np.ndarray) -> np.ndarray:
        """Link CMs ``X = −l Kᵀ cos θ + e p_x``, ``Y = −l Kᵀ sin θ + e p_y``, shape (N, 2) — or
        (T, N, 2) for states of shape (T, n_states) — m."""
        theta, p, _, _ = self.split(np.asarray(x))
        lK = self._lKT.T
        return np.stack([-(np.cos(theta) @ lK) + p[..., :1], -(np.sin(theta) @ lK) + p[..., 1:]], axis=-1)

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
