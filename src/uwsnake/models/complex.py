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

__all__ = ["ComplexModel", "complex_dynamics_terms", "complex_derivatives", "complex_link_forces", "cholesky_solve",
           "chain_solve2", "chain_inertia_solve", "chain_inertia_apply", "CANCELLATION_MAX",
           "complex_terms", "complex_terms_dense", "complex_terms_size", "complex_terms_term", "complex_terms_force",
           "complex_terms_mass_apply", "complex_commanded_acceleration", "complex_commanded_derivatives"]

# Parameter vector of the complex model (after the plant header [kind, N, V_x, V_y]):
#   4 m l², 5 J, 6 c_t, 7 c_n, 8 c_θ1, 9 c_θ2, 10 linear, 11 quadratic, 12 torque (flags 1/0),
#   13 N m, 14 added mass (flag 1/0), 15 μ_n, 16 μ_θ, 17 m (displaced fluid mass of a neutrally
#   buoyant link, for the pressure-gradient force of a non-constant current), 18 l (half the link
#   length), 19… the packed current field (uwsnake.currents, CURRENT_SIZE floats), then V (N×N),
#   l K (N×N), row-major.
_P_L = PLANT_HEADER + 14
_P_CURRENT = PLANT_HEADER + 15
_P_SCALARS = _P_CURRENT + CURRENT_SIZE
#: :func:`complex_derivatives` solves (2.18a) in O(N) while ``N² / κ <= CANCELLATION_MAX`` (κ = J/(m l²)),
#: i.e. while the O(N) form's round-off stays below ~ε·1e6 ≈ 2e-10 relative (see
#: :func:`chain_inertia_solve`); beyond (links with almost no rotational inertia), by Cholesky on the dense M.
CANCELLATION_MAX = 1e6


# ============================================================================ kernels
@njit(inline="always")
def chain_solve2(a, b, m):  # pragma: no cover - compiled
    """Solve ``(D Dᵀ) w = q`` in place for two right-hand sides ``a``, ``b`` (length ``m = N − 1``).

    ``D Dᵀ`` is the constant tridiagonal matrix (2 on the diagonal, −1 beside it) of Section 2.1.
    Since D has full row rank, ``(D Dᵀ)⁻¹ = D̄ᵀ D̄`` with the pseudo-inverse ``D̄ = Dᵀ(D Dᵀ)⁻¹``,
    and ``D̄ q`` is the solution of ``D y = q`` with zero mean: ``y_i = −Σ_{k<i} q_k`` (a running
    sum), minus its mean (``D e = 0``). Likewise ``D̄ᵀ y = Cᵀ P y`` with ``P = I − e eᵀ/N`` and
    ``(Cᵀ g)_k = −Σ_{i>k} g_i``. So the solve is one running sum forward, one mean and one running
    sum backward — O(N), with one division per call (by N) instead of an LDLᵀ sweep with a factor
    per element. With it ``K = Aᵀ (D Dᵀ)⁻¹ D`` and ``V = Aᵀ (D Dᵀ)⁻¹ A`` act on a vector in O(N)
    (A and D are bidiagonal).
    """
    ya = 0.0
    yb = 0.0
    sa = 0.0
    sb = 0.0
    for k in range(m):                                  # y_{k+1} = y_k − q_k (y_0 = 0), in place
        ya -= a[k]
        yb -= b[k]
        a[k] = ya
        b[k] = yb
        sa += ya
        sb += yb
    inv_n = 1.0 / (m + 1.0)
    ma = sa * inv_n                                     # the mean of y_0 … y_m
    mb = sb * inv_n
    za = 0.0
    zb = 0.0
    for k in range(m - 1, -1, -1):                      # w_k = −Σ_{i>k} (y_i − mean)
        za -= a[k] - ma
        zb -= b[k] - mb
        a[k] = za
        b[k] = zb


@njit
def complex_link_forces(t, x, p, s, c, fx, fy, F, w):  # pragma: no cover - compiled
    """The link forces and the torque-free right-hand side ``F_θ`` of (2.18), all O(N).

    Fills ``s``, ``c`` (sin θ, cos θ), the link forces ``fx``, ``fy`` (drag (2.13) on the link
    velocities (2.6) relative to the current at each link, plus the current's pressure gradient and,
    with added mass, the velocity-dependent part of (2.9)/(2.15)) and
    ``F = −W_θ θ̇² + τ_R + l S_θ K f_x − l C_θ K f_y``; ``w`` is scratch (N−1). Returns ``Σ f``.

    The chain operators are never formed: with ``K = Aᵀ(DDᵀ)⁻¹D``, ``V = Aᵀ(DDᵀ)⁻¹A`` (A and D
    bidiagonal) and :func:`chain_solve2`,

    * (2.6) ``Ẋ = l Kᵀ S θ̇ + e ṗ_x = l Dᵀ (DDᵀ)⁻¹ A (S θ̇) + e ṗ_x``, ``Ẏ = −l Dᵀ (DDᵀ)⁻¹ A (C θ̇) + e ṗ_y``;
    * (2.4) ``X = −l Kᵀ cos θ + e p_x``, ``Y = −l Kᵀ sin θ + e p_y`` (fields that vary in space);
    * ``W_θ θ̇² = m l² V∘sin(θ_i − θ_j) θ̇² = m l² (S V C θ̇² − C V S θ̇²)``, so that
      ``F_i = s_i P_x,i − c_i P_y,i + τ_R,i`` with ``P_x = Aᵀ(DDᵀ)⁻¹ (l D f_x − m l² A C θ̇²)`` and
      ``P_y = Aᵀ(DDᵀ)⁻¹ (l D f_y − m l² A S θ̇²)``.

    This equals the dense products with the stored V and l K up to round-off (tests/models/test_complex_kernel.py).
    """
    n = int(p[1])
    m = n - 1
    ml2 = p[4]
    c_t = p[6]
    c_n = p[7]
    c_th1 = p[8]
    c_th2 = p[9]
    lin = p[10] != 0.0
    quad = p[11] != 0.0
    torque = p[12] != 0.0
    am = p[14] != 0.0
    mu_n = p[15]
    m_f = p[17]
    l = p[_P_L]
    ckind = int(p[_P_CURRENT])
    ko = _P_SCALARS + n * n                             # l K[i, j] = p[ko + i n + j] (added mass only)
    for i in range(n):
        s[i] = math.sin(x[i])
        c[i] = math.cos(x[i])
    px = x[n]
    py = x[n + 1]
    pdx = x[2 * n + 2]
    pdy = x[2 * n + 3]
    if ckind >= 2:                                      # link CMs (2.4): (DDᵀ)⁻¹ A cos θ, (DDᵀ)⁻¹ A sin θ in fx, fy
        for k in range(m):
            fx[k] = c[k] + c[k + 1]
            fy[k] = s[k] + s[k + 1]
        chain_solve2(fx, fy, m)
    for k in range(m):                                  # (2.6): (DDᵀ)⁻¹ A S θ̇, (DDᵀ)⁻¹ A C θ̇ in F, w
        F[k] = s[k] * x[n + 2 + k] + s[k + 1] * x[n + 3 + k]
        w[k] = c[k] * x[n + 2 + k] + c[k + 1] * x[n + 3 + k]
    chain_solve2(F, w, m)
    vcx = p[_P_CURRENT + 1]                             # the constant current (kind 0): no call, no gradient
    vcy = p[_P_CURRENT + 2]
    ut = 0.0
    vt = 0.0
    ux = 0.0
    uy = 0.0
    vx = 0.0
    vy = 0.0
    sum_fx = 0.0
    sum_fy = 0.0
    prev_px = 0.0                                       # the previous link's chain values (Dᵀ w)_i = w_i − w_{i−1}
    prev_py = 0.0
    prev_vx = 0.0
    prev_vy = 0.0
    for i in range(n):
        cur_vx = F[i] if i < m else 0.0
        cur_vy = w[i] if i < m else 0.0
        xd = l * (cur_vx - prev_vx) + pdx
        yd = -l * (cur_vy - prev_vy) + pdy
        prev_vx = cur_vx
        prev_vy = cur_vy
        if ckind != 0:
            xi = px
            yi = py
            if ckind >= 2:                              # fields that vary in space: at the link CM (2.4)
                cur_px = fx[i] if i < m else 0.0
                cur_py = fy[i] if i < m else 0.0
                xi -= l * (cur_px - prev_px)
                yi -= l * (cur_py - prev_py)
                prev_px = cur_px
                prev_py = cur_py
            vcx, vcy, ut, vt, ux, uy, vx, vy = current_at(p, _P_CURRENT, xi, yi, t)
        rx = xd - vcx
        ry = yd - vcy
        gx, gy = link_drag(s[i], c[i], rx, ry, c_t, c_n, lin, quad)
        if ckind != 0:                                  # pressure gradient of the fluid: m Dv_c/Dt
            gx += m_f * (ut + ux * vcx + uy * vcy)
            gy += m_f * (vt + vx * vcx + vy * vcy)
        if am:                                          # (2.9)/(2.15): the velocity-dependent part
            bi = 0.0
            for j in range(n):
                d = x[n + 2 + j]
                bi -= p[ko + j * n + i] * (s[i] * c[j] - c[i] * s[j]) * d * d
            dvx = ut + ux * xd + uy * yd                # v̇_c along the link's path
            dvy = vt + vx * xd + vy * yd
            q = bi - (-s[i] * dvx + c[i] * dvy) - x[n + 2 + i] * (c[i] * rx + s[i] * ry)
            gx += mu_n * s[i] * q                       # −μ_n n_i q
            gy -= mu_n * c[i] * q
        fx[i] = gx
        fy[i] = gy
        sum_fx += gx
        sum_fy += gy
    for k in range(m):                                  # l D f − m l² A (C θ̇², S θ̇²), then (DDᵀ)⁻¹
        d0 = x[n + 2 + k]
        d1 = x[n + 3 + k]
        F[k] = l * (fx[k] - fx[k + 1]) - ml2 * (c[k] * d0 * d0 + c[k + 1] * d1 * d1)
        w[k] = l * (fy[k] - fy[k + 1]) - ml2 * (s[k] * d0 * d0 + s[k + 1] * d1 * d1)
    chain_solve2(F, w, m)
    nx = 0.0                                            # Aᵀ: (Aᵀ w)_i = w_{i−1} + w_i, from the last row down
    ny = 0.0
    for i in range(n - 1, -1, -1):
        wx = F[i - 1] if i > 0 else 0.0
        wy = w[i - 1] if i > 0 else 0.0
        Fi = s[i] * (wx + nx) - c[i] * (wy + ny)
        if torque:                                      # (2.16)
            Fi += link_fluid_torque(x[n + 2 + i], c_th1, c_th2)
        F[i] = Fi
        nx = wx
        ny = wy
    return sum_fx, sum_fy


@njit
def complex_dynamics_terms(t, x, p, M, F, fx, fy, G):  # pragma: no cover - compiled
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
    F and f are computed in O(N) (:func:`complex_link_forces`); only M is formed densely.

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
    """
    n = int(p[1])
    ml2 = p[4]
    J = p[5]
    nm = p[13]
    am = p[14] != 0.0
    mu_n = p[15]
    mu_th = p[16]
    vo = _P_SCALARS                                     # V[i, j] = p[vo + i n + j], l K[i, j] = p[ko + i n + j]
    ko = _P_SCALARS + n * n                             # (flat: no reshaped views, each costs ~20 ns)
    s = G[:n]                                           # G holds sin θ, cos θ until it is formed (no allocation)
    c = G[n:]
    sum_fx, sum_fy = complex_link_forces(t, x, p, s, c, fx, fy, F, M[:n])
    # M_θ = J I + m l² V∘cos(θ_i − θ_j), written column by column (V and M are symmetric: contiguous)
    for j in range(n):
        sj = s[j]
        cj = c[j]
        for i in range(n):
            M[j * n + i] = ml2 * p[vo + j * n + i] * (c[i] * cj + s[i] * sj)
        M[j * n + j] += J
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
    for j in range(n):                                  # s, c are not read from here on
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
def chain_inertia_solve(s, c, kappa, J, r, n, E, h):  # pragma: no cover - compiled
    """Solve ``M_θ θ̈ = r`` in place (``r`` becomes θ̈) in O(N), without forming M_θ (no added mass).

    ``M_θ = J I + m l² (S V S + C V C)`` with ``V = Aᵀ W A``, ``W = (D Dᵀ)⁻¹``. With the
    N×2(N−1) matrix ``Uᵀ = [S Aᵀ, C Aᵀ]`` this is ``M_θ = J I + m l² Uᵀ diag(W, W) U``, and the
    Woodbury identity gives, with ``κ = J / (m l²)``,

        ``M_θ⁻¹ = J⁻¹ (I − Uᵀ H⁻¹ U)``,   ``H = κ diag(D Dᵀ, D Dᵀ) + U Uᵀ``.

    H is symmetric positive definite (κ > 0) and, ordered joint by joint (``y_k = (y_x,k, y_y,k)``,
    joint k between links k and k+1), block tridiagonal with 2×2 blocks (``e_i = (sin θ_i, cos θ_i)``):
    ``H_kk = 2κ I + e_k e_kᵀ + e_{k+1} e_{k+1}ᵀ``, ``H_{k,k+1} = H_{k+1,k} = −κ I + e_{k+1} e_{k+1}ᵀ``
    (A S² Aᵀ, A S C Aᵀ, A C² Aᵀ are tridiagonal because A is bidiagonal). ``y`` are (scaled) joint
    constraint forces. So ``θ̈ = (r − Uᵀ y) / J`` with ``H y = U r``,
    ``(U r)_k = (s_k r_k + s_{k+1} r_{k+1}, c_k r_k + c_{k+1} r_{k+1})``,
    ``(Uᵀ y)_i = s_i (y_x,i−1 + y_x,i) + c_i (y_y,i−1 + y_y,i)`` (``y_−1 = y_N−1 = 0``); ``H y = U r``
    is solved by block LDLᵀ (``Σ_0 = H_00``, ``Σ_k = H_kk − B_k Σ_{k−1}⁻¹ B_k``, ``B_k = H_{k−1,k}``;
    stable without pivoting since every Σ_k is a Schur complement of an SPD matrix): O(N) work
    against the O(N²) formation and O(N³) Cholesky of the dense M_θ.

    Round-off: ``r − Uᵀ y`` cancels by up to a factor ``‖M_θ‖ / J ≈ 1 + λ_max(V)/κ``, so the
    relative error is ~ε (1 + λ_max(V)/κ) (λ_max(V) ≈ 4 (N/π)² < N²: ~3e-14 for Mamba, N = 10 and
    κ = 1/3 as for a uniform rod); :func:`complex_derivatives` uses this form only while
    ``N²/κ <= CANCELLATION_MAX``.
    ``E`` (4 (N−1)) and ``h`` (2 (N−1)) are scratch.
    """
    m = n - 1
    # forward: Σ_k, E_k = Σ_{k−1}⁻¹ B_k (stored for the back substitution), h_k = Σ_k⁻¹ g_k
    sa = 2.0 * kappa + s[0] * s[0] + s[1] * s[1]        # Σ_0 = H_00 = [[sa, sb], [sb, sd]]
    sb = s[0] * c[0] + s[1] * c[1]
    sd = 2.0 * kappa + c[0] * c[0] + c[1] * c[1]
    gx = s[0] * r[0] + s[1] * r[1]
    gy = c[0] * r[0] + c[1] * r[1]
    for k in range(m):
        idet = 1.0 / (sa * sd - sb * sb)
        ia = sd * idet                                  # Σ_k⁻¹ = [[ia, ib], [ib, id]]
        ib = -sb * idet
        id_ = sa * idet
        hx = ia * gx + ib * gy
        hy = ib * gx + id_ * gy
        h[2 * k] = hx
        h[2 * k + 1] = hy
        if k == m - 1:
            break
        j = k + 1                                       # link shared by joints k and k+1
        ba = s[j] * s[j] - kappa                        # B_{k+1} = [[ba, bb], [bb, bd]]
        bb = s[j] * c[j]
        bd = c[j] * c[j] - kappa
        e00 = ia * ba + ib * bb                         # E_{k+1} = Σ_k⁻¹ B_{k+1}
        e01 = ia * bb + ib * bd
        e10 = ib * ba + id_ * bb
        e11 = ib * bb + id_ * bd
        E[4 * j] = e00
        E[4 * j + 1] = e01
        E[4 * j + 2] = e10
        E[4 * j + 3] = e11
        j1 = j + 1
        sa = 2.0 * kappa + s[j] * s[j] + s[j1] * s[j1] - (ba * e00 + bb * e10)
        sb = s[j] * c[j] + s[j1] * c[j1] - (ba * e01 + bb * e11)
        sd = 2.0 * kappa + c[j] * c[j] + c[j1] * c[j1] - (bb * e01 + bd * e11)
        qx = s[j] * r[j] + s[j1] * r[j1]
        qy = c[j] * r[j] + c[j1] * r[j1]
        gx = qx - (ba * hx + bb * hy)                   # g_{k+1} = q_{k+1} − B_{k+1} h_k
        gy = qy - (bb * hx + bd * hy)
    # backward: y_k = h_k − E_{k+1} y_{k+1}; then θ̈ = (r − Uᵀ y) / J from the last link down
    yx = h[2 * (m - 1)]
    yy = h[2 * (m - 1) + 1]
    r[n - 1] = (r[n - 1] - s[n - 1] * yx - c[n - 1] * yy) / J
    for k in range(m - 2, -1, -1):
        j = k + 1
        nyx = h[2 * k] - (E[4 * j] * yx + E[4 * j + 1] * yy)
        nyy = h[2 * k + 1] - (E[4 * j + 2] * yx + E[4 * j + 3] * yy)
        r[j] = (r[j] - s[j] * (nyx + yx) - c[j] * (nyy + yy)) / J
        yx = nyx
        yy = nyy
    r[0] = (r[0] - s[0] * yx - c[0] * yy) / J


@njit
def complex_outputs(t, x, z, u, p, y):  # pragma: no cover - compiled
    """``plant_state``: the whole state."""
    for i in range(x.shape[0]):
        y[i] = x[i]


@njit(inline="always")
def chain_inertia_apply(s, c, kappa, J, v, out, a, b, n):  # pragma: no cover - compiled
    """``out = M_θ v`` in O(N), without forming M_θ (no added mass; the forms of
    :func:`chain_inertia_solve`): ``M_θ v = J (v + κ⁻¹ Uᵀ diag(W, W) U v)`` with ``W = (D Dᵀ)⁻¹``
    applied by :func:`chain_solve2`, ``(U v)_k = (s_k v_k + s_{k+1} v_{k+1}, c_k v_k + c_{k+1} v_{k+1})``
    and ``(Uᵀ y)_i = s_i (y_x,i−1 + y_x,i) + c_i (y_y,i−1 + y_y,i)`` (``y_−1 = y_N−1 = 0``) — that is
    ``J v + m l² (S V S + C V C) v`` with ``V = Aᵀ W A``. ``a``, ``b`` (N−1 each) are scratch."""
    m = n - 1
    for k in range(m):
        a[k] = s[k] * v[k] + s[k + 1] * v[k + 1]
        b[k] = c[k] * v[k] + c[k + 1] * v[k + 1]
    chain_solve2(a, b, m)
    ml2 = J / kappa
    for i in range(n):
        ya = (a[i - 1] if i > 0 else 0.0) + (a[i] if i < m else 0.0)
        yb = (b[i - 1] if i > 0 else 0.0) + (b[i] if i < m else 0.0)
        out[i] = J * v[i] + ml2 * (s[i] * ya + c[i] * yb)


@njit(inline="always")
def complex_terms_dense(p):  # pragma: no cover - compiled (callable from Python too)
    """Whether the complex model with parameters ``p`` needs the dense M of (2.18a): with added mass
    (M is then the Schur complement of :func:`complex_dynamics_terms`) or while ``N²/κ`` exceeds
    :data:`CANCELLATION_MAX` (κ = J/(m l²), links with almost no rotational inertia, where the O(N)
    forms of :func:`chain_inertia_solve` lose accuracy)."""
    n = int(p[1])
    return p[14] != 0.0 or n * n > CANCELLATION_MAX * (p[5] / p[4])


@njit
def complex_terms_size(p):  # pragma: no cover - compiled (callable from Python too)
    """Length of the shared term :func:`complex_terms` of the complex model with parameters ``p``:
    ``N² + 3N + 2`` for the dense form, ``3N + 2`` for the O(N) one."""
    n = int(p[1])
    return n * n + 3 * n + 2 if complex_terms_dense(p) else 3 * n + 2


@njit
def complex_terms(t, a, p, out):  # pragma: no cover - compiled
    """The torque-free terms of (2.18) at time ``t`` and plant state ``a`` (a shared term,
    :class:`uwsnake.sim.kernel.Term`; ``p`` the complex model's parameter vector), in one of two
    forms chosen by :func:`complex_terms_dense` from ``p``:

    * O(N) (no added mass): ``out = [F (N), sin θ (N), cos θ (N), r_x, r_y]`` from
      :func:`complex_link_forces` (``G = 0``, ``r = Σ f / (N m)``); M_θ is never formed — the plant
      solves with :func:`chain_inertia_solve`, the joint law (2.46) multiplies with
      :func:`chain_inertia_apply`;
    * dense: ``out = [M (N², flat row-major), F (N), G (2N), r_x, r_y]`` as
      :func:`complex_dynamics_terms` defines them.

    Either way ``M θ̈ = F − Dᵀu`` and ``p̈ = r − G θ̈``."""
    n = int(p[1])
    if complex_terms_dense(p):
        nn = n * n
        buf = np.empty(2 * n)                           # the link forces (not part of the term)
        rx, ry = complex_dynamics_terms(t, a, p, out[:nn], out[nn:nn + n], buf[:n], buf[n:],
                                        out[nn + n:nn + 3 * n])
        out[nn + 3 * n] = rx
        out[nn + 3 * n + 1] = ry
        return
    buf = np.empty(3 * n)                               # link forces and scratch (not part of the term)
    sum_fx, sum_fy = complex_link_forces(t, a, p, out[n:2 * n], out[2 * n:3 * n], buf[:n], buf[n:2 * n],
                                         out[:n], buf[2 * n:])
    out[3 * n] = sum_fx / p[13]
    out[3 * n + 1] = sum_fy / p[13]


@njit(inline="always")
def complex_terms_force(T, p):  # pragma: no cover - compiled
    """The torque-free right-hand side F of ``M θ̈ = F − Dᵀu`` in the shared term ``T`` of
    :func:`complex_terms` (either form) of the complex model with parameters ``p``."""
    n = int(p[1])
    o = n * n if complex_terms_dense(p) else 0
    return T[o:o + n]


@njit(inline="always")
def complex_terms_mass_apply(T, p, v, out, a, b):  # pragma: no cover - compiled
    """``out = M v`` from the shared term ``T`` of :func:`complex_terms`: the stored M (dense form,
    summed column by column) or :func:`chain_inertia_apply` on its sin θ, cos θ (O(N) form, M never
    formed). ``a``, ``b`` (N−1 each) are scratch."""
    n = int(p[1])
    if complex_terms_dense(p):
        for i in range(n):
            out[i] = 0.0
        for j in range(n):
            vj = v[j]
            for i in range(n):
                out[i] += T[i * n + j] * vj
        return
    chain_inertia_apply(T[n:2 * n], T[2 * n:3 * n], p[5] / p[4], p[5], v, out, a, b, n)


def complex_terms_term(params: np.ndarray, at: str = "plant_state"):
    """The shared term of the torque-free terms of (2.18) for the complex model whose parameter
    vector is ``params``, evaluated at the block port ``at`` (a plant state). The plant's
    derivative and the joint law (2.46) both declare it; in a fused loop where the controller
    believes the plant's own parameters it is evaluated once per right-hand side."""
    from ..sim.kernel import Term
    return Term(complex_terms, params, at, int(complex_terms_size(np.asarray(params, dtype=np.float64))))


@njit
def complex_commanded_acceleration(T, p, ubar, thdd, me, scratch):  # pragma: no cover - compiled
    """``θ̈`` of (2.18a) under the joint torques that make the joint accelerations ``φ̈ = ū`` exactly
    (the feedback linearisation (2.46)), from the shared term ``T`` of :func:`complex_terms` (either
    form) and ``ū`` (N−1), without the torques: ``D θ̈ = −ū`` (φ = −Dθ) fixes θ̈ up to a common
    angular acceleration, ``θ̈ = −D̄ū + e α`` with ``D̄ = Dᵀ(DDᵀ)⁻¹``, and ``eᵀ M θ̈ = eᵀ F`` (the
    torques drop out: ``D e = 0``) fixes ``α = (eᵀF + (M e)ᵀ D̄ū)/(eᵀ M e)`` (M symmetric).

    ``thdd`` (N) receives θ̈, ``me`` (N) receives ``M e``; ``scratch`` holds 4(N−1) + N floats.
    The joint law (2.46) (:func:`~uwsnake.control.joint.feedback_linearizing_outputs`) takes its
    torques from this θ̈; a fused loop in which that law drives this very model uses it directly
    (:func:`complex_commanded_derivatives`)."""
    n = int(p[1])
    k = n - 1
    qa = scratch[:k]
    qb = scratch[k:2 * k]
    sa = scratch[2 * k:3 * k]
    sb = scratch[3 * k:4 * k]
    ones = scratch[4 * k:4 * k + n]
    for j in range(k):
        qa[j] = ubar[j]
        qb[j] = 0.0
    chain_solve2(qa, qb, k)                             # (DDᵀ)⁻¹ ū
    for i in range(n):                                  # −D̄ū = −Dᵀ (DDᵀ)⁻¹ ū, (Dᵀq)_i = q_i − q_{i−1}
        acc = qa[i] if i < k else 0.0
        if i > 0:
            acc -= qa[i - 1]
        thdd[i] = -acc
        ones[i] = 1.0
    complex_terms_mass_apply(T, p, ones, me, sa, sb)    # M e
    F = complex_terms_force(T, p)
    num = 0.0
    den = 0.0
    for i in range(n):
        num += F[i] - me[i] * thdd[i]                   # eᵀF + (Me)ᵀ D̄ū
        den += me[i]
    alpha = num / den
    for i in range(n):
        thdd[i] += alpha


@njit(inline="always")
def _complex_state_derivative(x, T, p, thdd, dx):  # pragma: no cover - compiled
    """``dx`` of the complex model from its state, the shared term and ``θ̈``: the rates, θ̈ and
    ``p̈ = r − G θ̈`` (``G = 0`` without added mass)."""
    n = int(p[1])
    for i in range(n + 2):
        dx[i] = x[n + 2 + i]
    for i in range(n):
        dx[n + 2 + i] = thdd[i]
    if not complex_terms_dense(p):
        dx[2 * n + 2] = T[3 * n]
        dx[2 * n + 3] = T[3 * n + 1]
        return
    nn = n * n
    rx = T[nn + 3 * n]
    ry = T[nn + 3 * n + 1]
    if p[14] != 0.0:
        for i in range(n):
            rx -= T[nn + n + i] * thdd[i]
            ry -= T[nn + 2 * n + i] * thdd[i]
    dx[2 * n + 2] = rx
    dx[2 * n + 3] = ry


@njit
def complex_derivatives(t, x, z, u, p, dx):  # pragma: no cover - compiled
    """(2.18): ``M θ̈ = F − Dᵀu`` and ``p̈ = r − G θ̈`` (``N m p̈ = Σ f_D`` without added mass).

    ``u = [u (N−1 torques), the shared term of :func:`complex_terms` at this state]``: the terms
    are computed once per evaluation of the loop (docs/kernels.md, "Shared terms"). In the O(N)
    form (no added mass, ``N²/κ <= CANCELLATION_MAX``, κ = J/(m l²)) M is never formed and θ̈ comes
    from the O(N) solve :func:`chain_inertia_solve`; in the dense form (added mass: M is the Schur
    complement; or a tiny κ) from Cholesky on a copy of M (a kernel never writes its inputs).
    """
    n = int(p[1])
    m = n - 1
    T = u[m:]
    if not complex_terms_dense(p):
        buf = np.empty(n + 6 * m)                       # one allocation: F − Dᵀu, E (4m), h (2m)
        F = buf[:n]
        E = buf[n:n + 4 * m]
        h = buf[n + 4 * m:]
        for i in range(n):                              # F − Dᵀu, (Dᵀu)_i = u_i − u_{i−1}
            acc = T[i]
            if i < m:
                acc -= u[i]
            if i > 0:
                acc += u[i - 1]
            F[i] = acc
        chain_inertia_solve(T[n:2 * n], T[2 * n:3 * n], p[5] / p[4], p[5], F, n, E, h)
        _complex_state_derivative(x, T, p, F, dx)
        return
    nn = n * n
    buf = np.empty(nn + n)                             # one allocation for M and F (overwritten below)
    M = buf[:nn]
    F = buf[nn:]
    for i in range(nn):
        M[i] = T[i]
    for i in range(n):
        acc = T[nn + i]
        if i < m:                                      # F − Dᵀu, (Dᵀu)_i = u_i − u_{i−1}
            acc -= u[i]
        if i > 0:
            acc += u[i - 1]
        F[i] = acc
    cholesky_solve(M, F, n)
    _complex_state_derivative(x, T, p, F, dx)


@njit
def complex_commanded_derivatives(t, x, z, u, p, dx):  # pragma: no cover - compiled
    """(2.18) driven by the joint law (2.46) of this very model, with ``u = [ū (N−1), the shared
    term]``: the commanded joint accelerations in place of the torques that realise them. θ̈ is
    :func:`complex_commanded_acceleration` -- the θ̈ that :func:`complex_derivatives` recovers from
    the law's torques, without computing them or solving (2.18a) (see
    :class:`uwsnake.sim.kernel.Command`)."""
    n = int(p[1])
    m = n - 1
    buf = np.empty(3 * n + 4 * m)                       # θ̈, M e, scratch
    thdd = buf[:n]
    complex_commanded_acceleration(u[m:], p, u[:m], thdd, buf[n:2 * n], buf[2 * n:])
    _complex_state_derivative(x, u[m:], p, thdd, dx)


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
                               float(am), p.mu_n if am else 0.0, p.mu_theta if am else 0.0, p.link_mass, p.l],
                              self.current_field.packed(),
                              self.mats.V.ravel(), (p.l * self.mats.K).ravel()])
        return Kernel(par, complex_outputs, complex_derivatives, terms=(complex_terms_term(par),),
                      commanded_derivatives=complex_commanded_derivatives)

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
