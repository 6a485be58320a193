"""GENERATED FILE — do not edit. Produced by ``.venv/bin/python derivations/chapter5_adaptive.py``
(sympy 1.14.0) from the control-oriented model (2.33); see derivations/README.md.

Compiled kernels: every function is a module-level ``@njit`` function (:func:`uwsnake.sim.kernel.njit`)
on floats and flat float64 arrays, callable from other kernels and from Python; the block kernels
of :mod:`uwsnake.control.adaptive` call them. Results are returned as tuples of floats (the joint
law fills the arrays it is given).

Symbols: the parameter vector ``P`` (a flat float64 array, or a tuple) holds, in order,
``c_t, c_n, c_p, m, N, lambda_1, lambda_2, s_a, s_b, q_aa, q_ab, q_ae, q_ba, q_bb, q_be, q_ea, q_eb, q_ee, k_l1, k_l2, gamma_l, k_p0, k_p1, k_p2, k_p3``
(model (2.33)/(2.32), the gait invariants s_a = ēᵀa, s_b = ēᵀb, q_xy = xᵀ A D̄ y of
Φ(λ) = a cos λ + b sin λ, and the gains of Table 5.1). ``G0, G1, G2`` are g2(φ0), g2'(φ0), g2''(φ0).
Angles in rad, lengths in m, velocities in m/s.
"""

from math import cos, cosh, sin, tanh

import numpy as np

from ..sim.kernel import njit

__all__ = ["PARAMS", "g2_tanh", "reduced_dynamics", "velocity_law", "x_lambda", "velocity_zeta_dot",
           "orientation_law", "lyapunov_velocity", "joint_law", "lyapunov_joint"]

#: Order of the parameter vector ``P``.
PARAMS = ('c_t', 'c_n', 'c_p', 'm', 'N', 'lambda_1', 'lambda_2', 's_a', 's_b', 'q_aa', 'q_ab', 'q_ae', 'q_ba', 'q_bb', 'q_be', 'q_ea', 'q_eb', 'q_ee', 'k_l1', 'k_l2', 'gamma_l', 'k_p0', 'k_p1', 'k_p2', 'k_p3')


@njit
def g2_tanh(phi0, phi0_max):  # pragma: no cover - compiled
    """g2 = φ0,max tanh(φ0/φ0,max) of Section 5.4.1 and its first two derivatives.

    ``phi0``, ``phi0_max`` in m; returns ``(g2 (m), g2' (1), g2'' (1/m))``; g2' = g2'' = 0 beyond
    |φ0| = 350 φ0,max (where 1/cosh² underflows).
    """
    x = phi0 / phi0_max
    t = tanh(x)
    d = 1.0 / cosh(x) ** 2 if abs(x) < 350.0 else 0.0
    return (phi0_max * t, d, -2.0 * t * d / phi0_max)


@njit
def reduced_dynamics(lam, lam_dot, phi0, phi0_dot, theta, v_theta, v_t, v_n, vc_x, vc_y, G0, G1, G2, P):  # pragma: no cover - compiled
    """(v̇_t, v̇_n, v̇_θ) of (2.33g, h, f) on Γ3 (5.3), with the true current (for checks)."""
    c_t = P[0]
    c_n = P[1]
    c_p = P[2]
    m = P[3]
    N = P[4]
    lambda_1 = P[5]
    lambda_2 = P[6]
    s_a = P[7]
    s_b = P[8]
    q_aa = P[9]
    q_ab = P[10]
    q_ae = P[11]
    q_ba = P[12]
    q_bb = P[13]
    q_be = P[14]
    q_ea = P[15]
    q_eb = P[16]
    q_ee = P[17]
    t0 = 1/m
    t1 = cos(theta)
    t2 = sin(theta)
    t3 = t1*vc_x + t2*vc_y - v_t
    t4 = -t1*vc_y + t2*vc_x + v_n
    t5 = cos(lam)
    t6 = sin(lam)
    t7 = N - 1
    t8 = G0*t7 + s_a*t5 + s_b*t6
    t9 = c_p/N
    t10 = 2*t9
    t11 = G1*phi0_dot
    t12 = lam_dot*t5
    t13 = t12*t6
    t14 = t3*t8
    dv_t = t0*(c_t*t3 + t10*t4*t8 - t9*(-G0*lam_dot*q_ea*t6 + G0*q_eb*t12 + G0*q_ee*t11 + lam_dot*q_ab*t5**2 - lam_dot*q_ba*t6**2 - q_aa*t13 + q_ae*t11*t5 + q_bb*t13 + q_be*t11*t6))
    dv_n = -t0*(c_n*t4 + t10*t14)
    dv_theta = -lambda_1*v_theta - lambda_2*t14/t7
    return (dv_t, dv_n, dv_theta,)


@njit
def velocity_law(lam, lam_dot, phi0, phi0_dot, theta, v_theta, v_t, v_n, est_x, est_y, v_ref, G0, G1, G2, P):  # pragma: no cover - compiled
    """Adaptive velocity controller (5.8), (5.13), (5.14), (5.17).

    Returns z1, z2, ζ, X_n, X_λ, β_λ,1 (2), β_λ,2 (2), θ̂̇_λ (2), u_λ0 and b with u_λ = u_λ0 + b u_φ."""
    c_t = P[0]
    c_n = P[1]
    c_p = P[2]
    m = P[3]
    N = P[4]
    s_a = P[7]
    s_b = P[8]
    q_aa = P[9]
    q_ab = P[10]
    q_ae = P[11]
    q_ba = P[12]
    q_bb = P[13]
    q_be = P[14]
    q_ea = P[15]
    q_eb = P[16]
    q_ee = P[17]
    k_l1 = P[18]
    k_l2 = P[19]
    gamma_l = P[20]
    t0 = -v_t
    t1 = t0 + v_ref
    t2 = 1/c_p
    t3 = sin(lam)
    t4 = q_ea*t3
    t5 = G0*t4
    t6 = t3**2
    t7 = q_ba*t6
    t8 = cos(lam)
    t9 = q_eb*t8
    t10 = G0*t9
    t11 = t3*t8
    t12 = q_aa*t11
    t13 = t8**2
    t14 = q_ab*t13
    t15 = q_bb*t11
    t16 = -t10 + t12 - t14 - t15 + t5 + t7
    t17 = 1/t16
    t18 = N*t17
    t19 = t18*t2
    t20 = 1/m
    t21 = G0*c_p
    t22 = 2*v_n
    t23 = t20*t22
    t24 = cos(theta)
    t25 = c_t*t24
    t26 = sin(theta)
    t27 = c_t*t26
    t28 = est_x*t26
    t29 = 2*t20
    t30 = t21*t29
    t31 = est_y*t24
    t32 = 1/N
    t33 = G0*t32
    t34 = c_p*t33
    t35 = G1*phi0_dot
    t36 = t29*t34
    t37 = s_a*t8
    t38 = t32*t37
    t39 = c_p*t23
    t40 = s_b*t3
    t41 = t32*t40
    t42 = c_p*t32
    t43 = t20*t42
    t44 = q_ae*t8
    t45 = t35*t44
    t46 = q_be*t3
    t47 = t35*t46
    t48 = c_p*t29
    t49 = t28*t48
    t50 = t31*t48
    t51 = c_t*t20*v_ref - est_x*t20*t25 - est_y*t20*t27 + k_l1*v_ref - k_l1*v_t + q_ee*t20*t34*t35 - t21*t23 + t23*t34 - t28*t30 + t28*t36 + t30*t31 - t31*t36 - t38*t39 - t38*t49 + t38*t50 - t39*t41 - t41*t49 + t41*t50 + t43*t45 + t43*t47
    t52 = m*t19*t51
    t53 = -lam_dot + t52
    t54 = G0*(N - 1) + t37 + t40
    t55 = 2*t54
    t56 = 2*t26
    t57 = t42*t54
    t58 = t56*t57
    t59 = t25 + t58
    t60 = t20*t59
    t61 = -2*c_p*t24*t32*t54 + t27
    t62 = k_l1*t2
    t63 = 2*t24
    t64 = t29*(G0 - t33 + t38 + t41)
    t65 = -t59*t62 + t64*(c_n*t26 + t57*t63)
    t66 = t18*(t61*t62 + t64*(c_n*t24 - t58))
    t67 = gamma_l*(t1*t60 - t18*t53*t65)
    t68 = t1*t20
    t69 = gamma_l*(t53*t66 + t61*t68)
    t70 = t28 - t31 + v_n
    t71 = est_x*t24
    t72 = est_y*t26
    t73 = t0 + t71 + t72
    t74 = t42*t55
    t75 = 2*t21
    t76 = 2*t34
    t77 = 2*c_p
    t78 = t71*t77
    t79 = t72*t77
    t80 = G0*q_ee
    t81 = 2*G1
    t82 = phi0_dot*q_ee
    t83 = G2*phi0_dot*t32
    t84 = s_a*t3
    t85 = s_b*t8
    t86 = 2*t28
    t87 = 2*t31
    t88 = 2*t11
    t89 = c_p*t56
    t90 = c_p*t63
    z1 = -t1
    z2 = -t53
    zeta = t52
    X_n = t43*t55
    X_lambda = -t16*t43
    beta1_x = -t60
    beta1_y = -t20*t61
    beta2_x = t18*t65
    beta2_y = -t66
    est_dot_x = -t67
    est_dot_y = -t69
    u_lambda0 = k_l2*t53 - lam_dot*t17*(q_ae*t3*t35 - q_be*t35*t8 - t22*t84 + t22*t85 + t52*(G0*q_ea*t8 + G0*q_eb*t3 + q_aa*t13 - q_aa*t6 + q_ab*t88 + q_ba*t88 - q_bb*t13 + q_bb*t6) - t84*t86 + t84*t87 + t85*t86 - t85*t87) - phi0_dot*t18*(-G1**2*t32*t82 + 2*G1*est_x*t26 + 2*G1*est_y*t24*t32 + G1*m*t17*t2*t51*(t4 - t9) - G1*t22*t32 + 2*G1*v_n - G2*t33*t82 - t28*t32*t81 - t31*t81 - t44*t83 - t46*t83) + t16*t42*t68 + t18*t62*(c_p*t32*(lam_dot*t10 - lam_dot*t12 + lam_dot*t14 + lam_dot*t15 - lam_dot*t5 - lam_dot*t7 + t35*t80 + t45 + t47) - c_t*t73 - t70*t74) + t18*t64*(c_n*t70 + t73*t74) + t19*t67*(t21*t56 + t25 - t34*t56 + t38*t89 + t41*t89) - t19*t69*(t21*t63 - t27 - t34*t63 + t38*t90 + t41*t90) - t19*v_theta*(-est_x*t27 + est_y*t25 + t38*t78 + t38*t79 + t41*t78 + t41*t79 + t71*t75 - t71*t76 + t72*t75 - t72*t76)
    u_lambda_b = G1*t17*(t44 + t46 + t80)
    return (z1, z2, zeta, X_n, X_lambda, beta1_x, beta1_y, beta2_x, beta2_y, est_dot_x, est_dot_y, u_lambda0, u_lambda_b,)


@njit
def x_lambda(lam, G0, P):  # pragma: no cover - compiled
    """X_λ(λ, φ0) after (5.7), the coefficient of −λ̇ in v̇_t on Γ3, which (5.8a) divides by.

    ``lam`` in rad, ``G0`` = g2(φ0) in m; X_λ in m/(s·rad) (v̇_t in m/s² per rad/s of λ̇)."""
    c_p = P[2]
    m = P[3]
    N = P[4]
    q_aa = P[9]
    q_ab = P[10]
    q_ba = P[12]
    q_bb = P[13]
    q_ea = P[15]
    q_eb = P[16]
    t0 = sin(lam)
    t1 = cos(lam)
    t2 = t0*t1
    X_lambda = -c_p*(G0*q_ea*t0 - G0*q_eb*t1 + q_aa*t2 - q_ab*t1**2 + q_ba*t0**2 - q_bb*t2)/(N*m)
    return (X_lambda,)


@njit
def velocity_zeta_dot(lam, lam_dot, phi0, phi0_dot, theta, v_theta, v_t, v_n, est_x, est_y, v_ref, vc_x, vc_y, u_phi, est_dot_x, est_dot_y, G0, G1, G2, P):  # pragma: no cover - compiled
    """ζ of (5.8) and its time derivative ζ̇ (5.11)–(5.12) along the reduced dynamics with the true
    current, and X_λ with Ẋ_λ (for finite-difference checks)."""
    c_t = P[0]
    c_n = P[1]
    c_p = P[2]
    m = P[3]
    N = P[4]
    s_a = P[7]
    s_b = P[8]
    q_aa = P[9]
    q_ab = P[10]
    q_ae = P[11]
    q_ba = P[12]
    q_bb = P[13]
    q_be = P[14]
    q_ea = P[15]
    q_eb = P[16]
    q_ee = P[17]
    k_l1 = P[18]
    t0 = 1/c_p
    t1 = N*t0
    t2 = sin(lam)
    t3 = q_ea*t2
    t4 = G0*t3
    t5 = t2**2
    t6 = q_ba*t5
    t7 = cos(lam)
    t8 = q_eb*t7
    t9 = G0*t8
    t10 = t2*t7
    t11 = q_aa*t10
    t12 = t7**2
    t13 = q_ab*t12
    t14 = q_bb*t10
    t15 = t11 - t13 - t14 + t4 + t6 - t9
    t16 = 1/t15
    t17 = 1/m
    t18 = G0*c_p
    t19 = 2*v_n
    t20 = t17*t19
    t21 = cos(theta)
    t22 = c_t*t21
    t23 = est_x*t17
    t24 = sin(theta)
    t25 = c_t*t24
    t26 = est_y*t17
    t27 = 2*t24
    t28 = t18*t27
    t29 = 2*t21
    t30 = t18*t29
    t31 = 1/N
    t32 = G0*t31
    t33 = c_p*t32
    t34 = G0*q_ee
    t35 = G1*phi0_dot
    t36 = t34*t35
    t37 = c_p*t31
    t38 = t17*t37
    t39 = t27*t33
    t40 = t29*t33
    t41 = s_a*t7
    t42 = t19*t38
    t43 = s_b*t2
    t44 = q_ae*t7
    t45 = t35*t44
    t46 = q_be*t2
    t47 = t35*t46
    t48 = t27*t37
    t49 = t41*t48
    t50 = t43*t48
    t51 = t29*t37
    t52 = t41*t51
    t53 = t43*t51
    t54 = c_t*t17*v_ref + k_l1*v_ref - k_l1*v_t - t18*t20 + t20*t33 - t22*t23 - t23*t28 + t23*t39 - t23*t49 - t23*t50 - t25*t26 + t26*t30 - t26*t40 + t26*t52 + t26*t53 + t36*t38 + t38*t45 + t38*t47 - t41*t42 - t42*t43
    t55 = m*t1*t16*t54
    t56 = -t21*vc_y + t24*vc_x + v_n
    t57 = t21*vc_x + t24*vc_y - v_t
    t58 = 2*t37*(G0*(N - 1) + t41 + t43)
    t59 = 2*G1
    t60 = est_y*t21
    t61 = phi0_dot*t31
    t62 = G2*t61
    t63 = est_x*t24
    t64 = t3 - t8
    t65 = s_a*t2
    t66 = s_b*t7
    t67 = 2*t63
    t68 = 2*t60
    t69 = 2*t10
    t70 = G0*q_ea*t7 + G0*q_eb*t2 + q_aa*t12 - q_aa*t5 + q_ab*t69 + q_ba*t69 - q_bb*t12 + q_bb*t5
    zeta = t55
    zeta_dot = t16*(G1*u_phi*(t34 + t44 + t46) - N*phi0_dot*(-G1**2*q_ee*t61 + 2*G1*est_x*t24 + 2*G1*est_y*t21*t31 + G1*m*t0*t16*t54*t64 - G1*t19*t31 + 2*G1*v_n - t31*t59*t63 - t34*t62 - t44*t62 - t46*t62 - t59*t60) + 2*N*t17*(c_n*t56 + t57*t58)*(G0 + t31*t41 + t31*t43 - t32) - est_dot_x*t1*(t22 + t28 - t39 + t49 + t50) + est_dot_y*t1*(-t25 + t30 - t40 + t52 + t53) + k_l1*t1*(c_p*t31*(-lam_dot*t11 + lam_dot*t13 + lam_dot*t14 - lam_dot*t4 - lam_dot*t6 + lam_dot*t9 + t36 + t45 + t47) - c_t*t57 - t56*t58) - lam_dot*(q_ae*t2*t35 - q_be*t35*t7 - t19*t65 + t19*t66 + t55*t70 - t65*t67 + t65*t68 + t66*t67 - t66*t68) - t1*v_theta*(-est_x*t25 + est_x*t30 - est_x*t40 + est_x*t52 + est_x*t53 + est_y*t22 + est_y*t28 - est_y*t39 + est_y*t49 + est_y*t50))
    X_lambda = -t15*t38
    dX_lambda = -t38*(lam_dot*t70 + t35*t64)
    return (zeta, zeta_dot, X_lambda, dX_lambda,)


@njit
def orientation_law(lam, lam_dot, phi0, phi0_dot, theta, v_theta, est_x, est_y, v_ref, theta_err, u_lambda0, u_lambda_b, G0, G1, G2, P):  # pragma: no cover - compiled
    """Orientation controller (5.20)–(5.24) with the current estimate θ̂_λ (Assumption 10).

    Returns θ̈, θ⁽³⁾ (from the model, with the estimate), θ⁽⁴⁾ at u = 0, the coefficients ψ1 g2' of u_φ
    and ψ3 of λ̈ in (5.21), ν (pole placement), u_φ of (5.24) (ψ3 λ̈ uncompensated) and u_φ with
    ψ3 λ̈ compensated through u_λ = u_λ0 + b u_φ."""
    N = P[4]
    lambda_1 = P[5]
    lambda_2 = P[6]
    s_a = P[7]
    s_b = P[8]
    k_p0 = P[21]
    k_p1 = P[22]
    k_p2 = P[23]
    k_p3 = P[24]
    t0 = lambda_1*v_theta
    t1 = cos(theta)
    t2 = sin(theta)
    t3 = est_x*t1 + est_y*t2
    t4 = t3 - v_ref
    t5 = lambda_2*t4
    t6 = N - 1
    t7 = 1/t6
    t8 = cos(lam)
    t9 = sin(lam)
    t10 = s_a*t8 + s_b*t9
    t11 = t7*(G0*t6 + t10)
    t12 = t0 + t11*t5
    t13 = phi0_dot*t4
    t14 = lam_dot*t4
    t15 = s_a*t9 - s_b*t8
    t16 = t15*t7
    t17 = lambda_2*v_theta
    t18 = est_x*t2 - est_y*t1
    t19 = t11*t18
    t20 = -G1*lambda_2*t13 + lambda_2*t14*t16 + t17*t19
    t21 = G1*t18
    t22 = lambda_1*t4
    t23 = G1*t22 - G2*t13 + t21*v_theta
    t24 = lambda_1**2 + lambda_2*t19
    t25 = t15*t18
    t26 = -t10*t14 + t15*t22 + t25*v_theta
    t27 = lam_dot*t7
    t28 = lambda_2*t27
    t29 = -lambda_1*t19 + phi0_dot*t21 + t11*t3*v_theta - t25*t27
    t30 = t16*t5
    t31 = lambda_2*t11*t4 + t0
    t32 = k_p0*theta_err + k_p1*v_theta - k_p2*t31 + k_p3*(lambda_1*t31 + t20)
    t33 = lambda_2*phi0_dot*t23 + t17*t29 - t24*t31 - t26*t28 + t32
    t34 = 1/(lambda_2*t4)
    theta_dd = -t12
    theta_ddd = lambda_1*t12 + t20
    theta4_0 = lambda_2*phi0_dot*t23 + lambda_2*t29*v_theta - t12*t24 - t26*t28
    theta4_uphi = -G1*t5
    psi3 = t30
    nu = -t32
    u_phi_thesis = t33*t34/G1
    u_phi_compensated = t34*(t30*u_lambda0 + t33)/(G1 - t16*u_lambda_b)
    return (theta_dd, theta_ddd, theta4_0, theta4_uphi, psi3, nu, u_phi_thesis, u_phi_compensated,)


@njit
def lyapunov_velocity(z1, z2, err_x, err_y, P):  # pragma: no cover - compiled
    """V2 = z1²/2 + z2²/2 + |θ̃_λ|²/(2γ_λ) of Section 5.2.2 and its derivative (5.18) along the closed loop
    (θ̃_λ = v_c − θ̂_λ)."""
    c_t = P[0]
    m = P[3]
    k_l1 = P[18]
    k_l2 = P[19]
    gamma_l = P[20]
    t0 = z1**2
    t1 = z2**2
    V2 = (1/2)*t0 + (1/2)*t1 + (1/2)*(err_x**2 + err_y**2)/gamma_l
    dV2 = -k_l2*t1 - t0*(c_t/m + k_l1)
    return (V2, dV2,)


@njit
def joint_law(phi, v_phi, theta, v_t, phi_ref, dphi_ref, ddphi_ref, est_x, est_y, k_1, k_2, gamma, c_n, c_p, m,
              ADT, DDT_inv, u, e1, xi2, X_t):  # pragma: no cover - compiled
    """Adaptive joint controller (5.2) (errata: X_t = (c_p/m) A Dᵀ φ, βᵀ = X_t [cos θ, sin θ]).

    u = m (D Dᵀ)⁻¹ [(c_n/m) v_φ − X_t v_t + βᵀ θ̂ + φ̈_ref − (k1 + k2) φ̃̇ − (1 + k1 k2) φ̃],
    θ̂̇ = −γ β ξ2 with ξ1 = φ̃, ξ2 = φ̃̇ + k1 φ̃.

    ``phi``, ``v_phi`` (m, m/s), ``phi_ref``, ``dphi_ref``, ``ddphi_ref``: K = N − 1 values each;
    ``theta`` (rad), ``v_t`` (m/s), ``est_x``, ``est_y`` = θ̂ (m/s); ``ADT`` = A Dᵀ and
    ``DDT_inv`` = (D Dᵀ)⁻¹ as flat row-major K×K arrays. Fills ``u`` (joint forces, N), ``e1`` = ξ1 = φ̃ (m),
    ``xi2`` = ξ2 (m/s) and ``X_t`` (1/s), K values each; returns ``(est_dot_x, est_dot_y)`` = θ̂̇.
    """
    k = phi.shape[0]
    cm = c_p / m
    c = cos(theta)
    s = sin(theta)
    w_est = c * est_x + s * est_y
    rhs = np.empty(k)
    for i in range(k):
        acc = 0.0
        for j in range(k):
            acc += ADT[i * k + j] * phi[j]
        X_t[i] = cm * acc
    w = 0.0
    for i in range(k):
        e1[i] = phi[i] - phi_ref[i]
        e2 = v_phi[i] - dphi_ref[i]
        xi2[i] = e2 + k_1 * e1[i]
        rhs[i] = ((c_n / m) * v_phi[i] - X_t[i] * v_t + X_t[i] * w_est + ddphi_ref[i] - (k_1 + k_2) * e2
                  - (1.0 + k_1 * k_2) * e1[i])
        w += X_t[i] * xi2[i]
    for i in range(k):
        acc = 0.0
        for j in range(k):
            acc += DDT_inv[i * k + j] * rhs[j]
        u[i] = m * acc
    return (-gamma * c * w, -gamma * s * w)


@njit
def lyapunov_joint(xi1, xi2, err_x, err_y, k_1, k_2, gamma):  # pragma: no cover - compiled
    """V of (5.5), ξ1ᵀξ1/2 + ξ2ᵀξ2/2 + |θ̃|²/(2γ), and V̇ = −k1 ξ1ᵀξ1 − k2 ξ2ᵀξ2 along the closed loop.

    ``xi1``, ``xi2``: K = N − 1 values each; ``err_x``, ``err_y`` = θ̃ = v_c − θ̂ (m/s).
    """
    a = 0.0
    b = 0.0
    for i in range(xi1.shape[0]):
        a += xi1[i] * xi1[i]
        b += xi2[i] * xi2[i]
    return (0.5 * a + 0.5 * b + (err_x * err_x + err_y * err_y) / (2.0 * gamma), -k_1 * a - k_2 * b)
