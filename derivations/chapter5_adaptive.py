"""Symbolic derivation of the Chapter 5 adaptive controllers and generation of their code.

Run from the repository root::

    .venv/bin/python derivations/chapter5_adaptive.py            # derive, check, write the module
    .venv/bin/python derivations/chapter5_adaptive.py --check    # derive, check, compare with the module

It writes ``src/uwsnake/control/_adaptive_generated.py``: compiled kernels, i.e. module-level
``@njit`` functions (:func:`uwsnake.sim.kernel.njit`) on floats and flat float64 arrays, which the
block kernels of :mod:`uwsnake.control.adaptive` call (sympy is only needed here). Before writing,
the generated source is executed as plain Python and compared, at random points, with the derived
expressions it was printed from (and the joint law with the solution of its matching condition).

Every step below starts from the control-oriented model (2.33) with the current
(2.20) and asserts the identities the backstepping design relies on; where the thesis prints a
formula, the printed form (with the errata of DESIGN.md §6) is compared with the derived one, and a
mismatch that is a misprint is recorded in ``FINDINGS`` (printed at the end).

How the gait enters with a general number of links
--------------------------------------------------
The virtual holonomic constraints (5.1) are

    φ_ref(λ, φ0) = Φ(λ) + g2(φ0) ē,     Φ_i(λ) = α g1(i) sin(λ + (i−1)δ),

so ``Φ(λ) = a cos λ + b sin λ`` with the constant vectors ``a_i = α g1(i) sin((i−1)δ)``,
``b_i = α g1(i) cos((i−1)δ)``. Every vector the velocity and orientation controllers need
(φ_ref, v_φ on Γ3 and their λ-, φ0-derivatives) lies in span{a, b, ē}, and the model only needs
``ēᵀx`` and ``xᵀ (A D̄) y`` of such vectors. The derivation therefore runs with the 11 numbers
``s_a = ēᵀa, s_b = ēᵀb, q_xy = xᵀ A D̄ y (x, y ∈ {a, b, e})`` as symbols, which makes it exact for
every N, g1 and δ; the generated code takes them as parameters (computed once per block).
The saturation g2 is an undefined function while deriving (any smooth, strictly increasing g2
works); the code receives g2, g2', g2'' as numbers, and ``g2_tanh`` gives them for
``g2 = φ0,max tanh(φ0/φ0,max)`` of Section 5.4.1.
"""

from __future__ import annotations

import argparse
import random
import pathlib
import sys
import textwrap

import mpmath
import sympy as sp
from sympy.printing.pycode import PythonCodePrinter

ROOT = pathlib.Path(__file__).resolve().parents[1]
TARGET = ROOT / "src" / "uwsnake" / "control" / "_adaptive_generated.py"
COMMAND = ".venv/bin/python derivations/chapter5_adaptive.py"

FINDINGS: list[str] = []


def zero(expr, *, points: int = 3, digits: int = 60) -> bool:
    """``expr`` (a scalar or a matrix) vanishes identically.

    Tested by exact expansion when that is cheap, else by evaluating it with ``digits``
    significant digits at ``points`` random points of all its symbols (g2 and its derivatives
    are replaced by independent numbers first, which is stricter than needed). A nonzero
    rational-trigonometric expression vanishes at a random point with probability zero, so a
    residual below 10^-(digits-20) at every point is an identity for all practical purposes.
    """
    if isinstance(expr, sp.MatrixBase):
        return all(zero(e, points=points, digits=digits) for e in expr)
    expr = to_numbers(sp.sympify(expr))
    if expr == 0:
        return True
    if sp.count_ops(expr) < 400 and sp.expand(expr) == 0:
        return True
    syms = sorted(expr.free_symbols, key=lambda x: x.name)
    f = sp.lambdify(syms, expr, modules="mpmath")
    rng = random.Random(12345)
    with mpmath.workdps(digits):
        for _ in range(points):
            vals = [mpmath.mpf(rng.randint(50, 150)) / 100 * (1 if x.is_positive else rng.choice((1, -1)))
                    for x in syms]
            r = f(*vals)
            if not abs(r) < mpmath.mpf(10) ** (20 - digits):
                return False
    return True


def check(expr, what: str) -> None:
    if not zero(expr):
        raise AssertionError(f"derivation check failed: {what}")
    print(f"  ok  {what}")


def compare_with_thesis(derived, printed, what: str, misprint: str | None = None) -> bool:
    """Compare a derived expression with the thesis's printed one; record a misprint if they differ."""
    same = zero(derived - printed)
    if same:
        print(f"  ok  {what}: the printed form agrees with the derivation")
    else:
        note = f"{what}: the printed form differs from the derivation" + (f" ({misprint})" if misprint else "")
        print(f"  !!  {note}")
        FINDINGS.append(note)
    return same


# --------------------------------------------------------------------------------------------
# symbols

# model (2.33) and (2.32)
c_t, c_n, c_p, m, N, lambda_1, lambda_2 = sp.symbols("c_t c_n c_p m N lambda_1 lambda_2", positive=True)
# gait invariants
s_a, s_b = sp.symbols("s_a s_b", real=True)
Q = {(x, y): sp.Symbol(f"q_{x}{y}", real=True) for x in "abe" for y in "abe"}
# gains: Table 5.1 (velocity and orientation)
k_l1, k_l2, gamma_l = sp.symbols("k_l1 k_l2 gamma_l", positive=True)
k_p0, k_p1, k_p2, k_p3 = sp.symbols("k_p0 k_p1 k_p2 k_p3", positive=True)
# states and signals
lam, lam_d, phi0, phi0_d = sp.symbols("lam lam_dot phi0 phi0_dot", real=True)
theta, v_theta, v_t, v_n = sp.symbols("theta v_theta v_t v_n", real=True)
est_x, est_y = sp.symbols("est_x est_y", real=True)              # θ̂_λ, velocity controller's estimate
vc_x, vc_y = sp.symbols("vc_x vc_y", real=True)                  # the true (unknown) current
u_lam, u_phi = sp.symbols("u_lambda u_phi", real=True)           # λ̈ = u_λ, φ̈0 = u_φ (erratum: not φ̇0)
est_dx, est_dy = sp.symbols("est_dot_x est_dot_y", real=True)    # θ̂̇_λ before the update law is chosen
v_ref, theta_err = sp.symbols("v_ref theta_err", real=True)
G0, G1, G2 = sp.symbols("G0 G1 G2", real=True)                   # g2, g2', g2'' at φ0

g2 = sp.Function("g2")
c, s = sp.cos(theta), sp.sin(theta)
R_T = sp.Matrix([[c, s], [-s, c]])                              # R_θᵀ
est = sp.Matrix([est_x, est_y])
vc = sp.Matrix([vc_x, vc_y])


class GaitVector:
    """A vector in span{a, b, ē} (coefficients are sympy expressions)."""

    def __init__(self, a=0, b=0, e=0):
        self.c = {"a": sp.sympify(a), "b": sp.sympify(b), "e": sp.sympify(e)}

    def __add__(self, o):
        return GaitVector(*(self.c[k] + o.c[k] for k in "abe"))

    def scale(self, f):
        return GaitVector(*(f * self.c[k] for k in "abe"))

    def sum(self):
        """ēᵀx."""
        return self.c["a"] * s_a + self.c["b"] * s_b + self.c["e"] * (N - 1)

    def form(self, o):
        """xᵀ (A D̄) y."""
        return sum(self.c[x] * o.c[y] * Q[(x, y)] for x in "abe" for y in "abe")


e_vec = GaitVector(e=1)
Phi = GaitVector(a=sp.cos(lam), b=sp.sin(lam))                   # Φ(λ)
dPhi = GaitVector(a=-sp.sin(lam), b=sp.cos(lam))                 # Φ'(λ)
phi_ref = Phi + e_vec.scale(g2(phi0))                            # (5.1)
v_phi_G3 = dPhi.scale(lam_d) + e_vec.scale(sp.diff(g2(phi0), phi0) * phi0_d)   # v_φ on Γ3 (5.3)


def ddt(expr, rates):
    """Total time derivative of ``expr`` along ``rates`` (symbol -> its time derivative)."""
    return sum(sp.diff(expr, x) * r for x, r in rates.items())


def to_numbers(expr):
    """g2 and its derivatives -> the symbols G0, G1, G2 (the code receives them as numbers)."""
    expr = expr.subs(sp.Derivative(g2(phi0), (phi0, 2)), G2)
    expr = expr.subs(sp.Derivative(g2(phi0), phi0), G1)
    return expr.subs(g2(phi0), G0)


# --------------------------------------------------------------------------------------------
# the model on Γ3

def reduced_model():
    """(2.33f–h) on the constraint manifold Γ3 (5.3): φ = φ_ref(λ, φ0), v_φ = φ̇_ref."""
    print("model (2.33) on Γ3")
    vt_rel = v_t - (c * vc_x + s * vc_y)                         # (2.20)
    vn_rel = v_n - (-s * vc_x + c * vc_y)
    sum_phi = phi_ref.sum()
    dv_t = (-c_t / m * vt_rel + 2 * c_p / (N * m) * sum_phi * vn_rel
            - c_p / (N * m) * phi_ref.form(v_phi_G3))            # (2.33g)
    dv_n = -c_n / m * vn_rel + 2 * c_p / (N * m) * sum_phi * vt_rel   # (2.33h)
    dv_theta = -lambda_1 * v_theta + lambda_2 / (N - 1) * vt_rel * sum_phi   # (2.33f)
    return dv_t, dv_n, dv_theta


# --------------------------------------------------------------------------------------------
# Section 5.2.2: adaptive backstepping velocity controller

def velocity_controller(dv_t, dv_n, dv_theta):
    print("velocity controller (5.6)–(5.18)")
    X_n = 2 * c_p / (N * m) * phi_ref.sum()                      # after (5.6)
    # (5.7a): v̇_t is affine in λ̇ and in v_c
    check(sp.diff(dv_t, lam_d, 2), "v̇_t on Γ3 is affine in λ̇")
    X_lambda = -sp.diff(dv_t, lam_d)
    beta1 = -sp.Matrix([sp.diff(dv_t, vc_x), sp.diff(dv_t, vc_y)])
    check(sp.diff(dv_t, vc_x, 2) + sp.diff(dv_t, vc_y, 2), "v̇_t is affine in v_c")
    # compare X_λ = X_φ Φ'(λ) and β_λ,1ᵀ = [−c_t/m, X_n] R_θᵀ (after (5.7))
    X_phi_dPhi = c_p / (N * m) * phi_ref.form(dPhi)
    compare_with_thesis(X_lambda, X_phi_dPhi, "X_λ = X_φ [α g1(i) cos(λ + (i−1)δ)] after (5.7)")
    compare_with_thesis(beta1.T, sp.Matrix([[-c_t / m, X_n]]) * R_T, "β_λ,1ᵀ = [−c_t/m, X_n] R_θᵀ after (5.7)")
    printed_57a = (-c_t / m * v_t + X_n * v_n - c_p / (N * m) * phi_ref.form(e_vec) * sp.diff(g2(phi0), phi0)
                   * phi0_d - (beta1.T * vc)[0] - X_lambda * lam_d)
    compare_with_thesis(dv_t, printed_57a, "(5.7a)")

    # step 1: z1 = v_t − v_ref, virtual control ζ for λ̇ with the estimate θ̂_λ in place of v_c
    z1 = v_t - v_ref
    dv_t_est = dv_t.subs({vc_x: est_x, vc_y: est_y})
    zeta_star = sp.expand(dv_t_est.subs(lam_d, 0) + (c_t / m + k_l1) * z1)
    zeta = zeta_star / X_lambda                                   # (5.8a)
    printed_58b = (-c_t / m * v_ref + X_n * v_n - c_p / (N * m) * phi_ref.form(e_vec)
                   * sp.diff(g2(phi0), phi0) * phi0_d - (beta1.T * est)[0] + k_l1 * z1)
    compare_with_thesis(zeta_star, printed_58b, "ζ* (5.8b)")
    z2 = lam_d - zeta
    check(dv_t - (-(c_t / m + k_l1) * z1 - X_lambda * z2 - (beta1.T * (vc - est))[0]), "ż1 (5.9)")

    # step 2: ζ̇ along the reduced dynamics, with the unknown current where the model puts it
    rates = {lam: lam_d, lam_d: u_lam, phi0: phi0_d, phi0_d: u_phi, theta: v_theta, v_theta: dv_theta,
             v_t: dv_t, v_n: dv_n, est_x: est_dx, est_y: est_dy}
    zeta_dot = ddt(zeta, rates)
    check(sp.diff(zeta_dot, u_lam), "ζ̇ does not contain u_λ (so u_λ can cancel it)")
    beta2 = sp.Matrix([sp.diff(zeta_dot, vc_x), sp.diff(zeta_dot, vc_y)])
    check(sp.diff(zeta_dot, vc_x, 2) + sp.diff(zeta_dot, vc_y, 2), "ζ̇ is affine in v_c")
    printed_514 = (sp.Matrix([[k_l1 * c_t / m - X_n ** 2, -k_l1 * X_n + X_n * c_n / m]]) * R_T) / X_lambda
    compare_with_thesis(beta2.T, printed_514, "β_λ,2 (5.14)")
    # (5.13): u_λ = ζ̇ with v_c -> θ̂_λ, plus X_λ z1 (cancels the cross term of V̇1) − k_λ,2 z2
    zeta_dot_est = zeta_dot.subs({vc_x: est_x, vc_y: est_y})
    u_lambda = zeta_dot_est + X_lambda * z1 - k_l2 * z2
    dz2 = u_lambda - zeta_dot                                    # ż2 = u_λ − ζ̇ with the true current
    check(dz2 - (X_lambda * z1 - k_l2 * z2 - (beta2.T * (vc - est))[0]), "ż2 (5.15)")
    # (5.16) -> update law (5.17) (erratum: it updates θ̂_λ, the estimate)
    est_dot = -gamma_l * (beta1 * z1 + beta2 * z2)
    err = vc - est
    V2 = z1 ** 2 / 2 + z2 ** 2 / 2 + (err.T * err)[0] / (2 * gamma_l)
    dV2 = ddt(V2, {**rates, vc_x: 0, vc_y: 0})                   # constant current (Assumption 2)
    dV2 = dV2.subs(u_lam, u_lambda).subs({est_dx: est_dot[0], est_dy: est_dot[1]})   # closed loop
    check(dV2 - (-(c_t / m + k_l1) * z1 ** 2 - k_l2 * z2 ** 2), "V̇2 = −(c_t/m + k_λ,1) z1² − k_λ,2 z2² (5.18)")

    # compare (5.13) as printed (known signals written out; θ̂̇ left as a symbol)
    dX_lambda = ddt(X_lambda, rates)
    Xphi_e = c_p / (N * m) * phi_ref.form(e_vec)
    gp = sp.diff(g2(phi0), phi0)
    b1T = beta1.T
    printed_513 = (-(k_l2 + k_l1) * z2 + (X_lambda + X_n ** 2 / X_lambda - k_l1 / X_lambda * (c_t / m + k_l1)) * z1
                   + X_n ** 2 / X_lambda * v_ref - zeta_star * dX_lambda / X_lambda ** 2
                   + (sp.diff(X_n, lam) * lam_d + sp.diff(X_n, phi0) * phi0_d - X_n * c_n / m) * v_n / X_lambda
                   - (sp.diff(Xphi_e, lam) * lam_d * gp * phi0_d + sp.diff(Xphi_e, phi0) * gp * phi0_d ** 2
                      + Xphi_e * sp.diff(gp, phi0) * phi0_d ** 2 + Xphi_e * gp * u_phi) / X_lambda
                   - ((sp.diff(b1T, lam) * lam_d + sp.diff(b1T, phi0) * phi0_d + sp.diff(b1T, theta) * v_theta
                       - k_l1 * b1T) * est)[0] / X_lambda
                   - (b1T * sp.Matrix([est_dx, est_dy]))[0] / X_lambda + (beta2.T * est)[0])
    compare_with_thesis(u_lambda, printed_513, "u_λ (5.13)")

    u_lambda_law = u_lambda.subs({est_dx: est_dot[0], est_dy: est_dot[1]})
    check(sp.diff(u_lambda_law, u_phi, 2), "u_λ is affine in u_φ (the φ̈0 term of (5.12))")
    u_lambda_b = sp.diff(u_lambda_law, u_phi)
    u_lambda_0 = u_lambda_law.subs(u_phi, 0)
    return {
        "X_n": X_n, "X_lambda": X_lambda, "beta1": beta1, "beta2": beta2, "z1": z1, "z2": z2, "zeta": zeta,
        "zeta_dot": zeta_dot, "est_dot": est_dot, "u_lambda0": u_lambda_0, "u_lambda_b": u_lambda_b,
        "dX_lambda": dX_lambda,
    }


# --------------------------------------------------------------------------------------------
# Section 5.2.3: orientation controller

def orientation_controller():
    print("orientation controller (5.20)–(5.27)")
    # (5.20) on Γ2 (v_t = v_ref) with Assumption 10: the current is the (constant) estimate θ̂_λ
    psi1 = lambda_2 * (v_ref - (c * est_x + s * est_y))
    sum_phi = phi_ref.sum()
    th2 = -lambda_1 * v_theta + psi1 / (N - 1) * sum_phi         # θ̈ = v̇_θ (5.20b)
    rates = {theta: v_theta, v_theta: th2, lam: lam_d, phi0: phi0_d}
    th3 = ddt(th2, rates)
    check(sp.diff(th3, u_phi) + sp.diff(th3, u_lam), "θ⁽³⁾ is free of the inputs u_φ, u_λ")
    rates4 = {**rates, lam_d: u_lam, phi0_d: u_phi}
    th4 = ddt(th3, rates4)                                       # (5.21)
    check(sp.diff(th4, u_phi, 2) + sp.diff(th4, u_lam, 2), "θ⁽⁴⁾ is affine in u_φ and u_λ")
    th4_uphi = sp.diff(th4, u_phi)
    th4_ulam = sp.diff(th4, u_lam)
    th4_0 = th4.subs({u_phi: 0, u_lam: 0})
    check(th4 - (th4_0 + th4_uphi * u_phi + th4_ulam * u_lam), "split of θ⁽⁴⁾")
    gp = sp.diff(g2(phi0), phi0)
    compare_with_thesis(th4_uphi, psi1 * gp, "coefficient ψ1 ∂g2/∂φ0 of u_φ in (5.21)")
    # (5.23) with the phase λ + (i−1)δ and ē (erratum): ψ3 = λ2/(N−1) (v_ref − …) ēᵀΦ'(λ)
    compare_with_thesis(th4_ulam, psi1 / (N - 1) * dPhi.sum(), "ψ3 (5.23), phase λ + (i−1)δ")
    # (5.22) as corrected in DESIGN.md §6 (ē, ēᵀφ_ref on the second line, phase +)
    vc_hat_n = -s * est_x + c * est_y                             # [−sin θ, cos θ] v̂_c
    vc_hat_t = c * est_x + s * est_y
    psi2 = (-2 * lambda_2 / (N - 1) * vc_hat_n * v_theta * ddt(sum_phi, {lam: lam_d, phi0: phi0_d})
            - lambda_2 / (N - 1) * (vc_hat_n * th2 - vc_hat_t * v_theta ** 2) * sum_phi
            - psi1 / (N - 1) * Phi.sum() * lam_d ** 2
            + psi1 * sp.diff(gp, phi0) * phi0_d ** 2)
    compare_with_thesis(th4_0 + lambda_1 * th3, psi2, "ψ2 (5.22) with the errata of DESIGN.md §6")
    # … and as printed: phase λ − (i−1)δ, and ēᵀφ̇_ref on the second line
    Phi_minus = GaitVector(a=-sp.cos(lam), b=sp.sin(lam))        # [α g1(i) sin(λ − (i−1)δ)]
    dPhi_minus = GaitVector(a=sp.sin(lam), b=sp.cos(lam))        # [α g1(i) cos(λ − (i−1)δ)]
    psi2_printed = (psi2 + lambda_2 / (N - 1) * (vc_hat_n * th2 - vc_hat_t * v_theta ** 2)
                    * (sum_phi - ddt(sum_phi, {lam: lam_d, phi0: phi0_d}))
                    + psi1 / (N - 1) * (Phi.sum() - Phi_minus.sum()) * lam_d ** 2)
    compare_with_thesis(th4_0 + lambda_1 * th3, psi2_printed, "ψ2 (5.22) as printed",
                        "its second line multiplies by ēᵀφ̇_ref instead of ēᵀφ_ref, and its third line has the phase "
                        "λ − (i−1)δ instead of λ + (i−1)δ of (5.1)")
    compare_with_thesis(th4_ulam, psi1 / (N - 1) * dPhi_minus.sum(), "ψ3 (5.23) as printed",
                        "phase λ − (i−1)δ instead of λ + (i−1)δ of (5.1)")
    # (5.24): place the poles of s⁴ + k3 s³ + k2 s² + k1 s + k0 (the last row of H in (5.27))
    nu = -k_p3 * th3 - k_p2 * th2 - k_p1 * v_theta - k_p0 * theta_err
    u_phi_thesis = (nu - th4_0) / th4_uphi                       # ψ3 λ̈ left as a disturbance
    # closed loop of (5.27): θ̃⁽⁴⁾ = ν + ψ3 λ̈ (erratum: the first three rows of H carry +1)
    check((th4.subs(u_phi, u_phi_thesis) - nu - th4_ulam * u_lam), "θ̃⁽⁴⁾ = −k3θ̃⁽³⁾ − … − k0θ̃ + ψ3 λ̈ (5.27)")
    # (5.27) in state form: Θ = [θ̃, θ̃̇, θ̃̈, θ̃⁽³⁾], Θ̇ = H Θ + b λ̈
    Th = sp.Matrix([theta_err, v_theta, th2, th3])
    dTh = sp.Matrix([v_theta, th2, th3, nu + th4_ulam * u_lam])
    H_derived = sp.Matrix([[0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1], [-k_p0, -k_p1, -k_p2, -k_p3]])
    H_printed = sp.Matrix([[0, -1, 0, 0], [0, 0, -1, 0], [0, 0, 0, -1], [-k_p0, -k_p1, -k_p2, -k_p3]])
    b_vec = sp.Matrix([0, 0, 0, th4_ulam])
    check(dTh - (H_derived * Th + b_vec * u_lam), "(5.27) with H = [[0,1,0,0],[0,0,1,0],[0,0,0,1],[−k0,−k1,−k2,−k3]]")
    compare_with_thesis(dTh, H_printed * Th + b_vec * u_lam, "H of (5.27) as printed",
                        "its first three rows carry −1; the chain of integrators needs +1")
    # robustness option: also compensate ψ3 λ̈ with the velocity law u_λ = u_λ0 + b u_φ
    ul0, ulb = sp.symbols("u_lambda0 u_lambda_b", real=True)
    u_phi_comp = (nu - th4_0 - th4_ulam * ul0) / (th4_uphi + th4_ulam * ulb)
    check(th4.subs({u_phi: u_phi_comp, u_lam: ul0 + ulb * u_phi_comp}) - nu,
          "compensated: θ̃⁽⁴⁾ = −k3θ̃⁽³⁾ − … − k0θ̃ exactly")
    return {"theta_dd": th2, "theta_ddd": th3, "theta4_0": th4_0, "theta4_uphi": th4_uphi, "psi3": th4_ulam,
            "psi1": psi1, "nu": nu, "u_phi_thesis": u_phi_thesis, "u_phi_comp": u_phi_comp}


# --------------------------------------------------------------------------------------------
# Section 5.2.1: adaptive joint controller (matrix form, verified for small N)

def joint_controller(n: int):
    print(f"joint controller (5.2)–(5.5), N = {n}")
    k = n - 1
    k1, k2, gam = sp.symbols("k_1 k_2 gamma", positive=True)
    A = sp.Matrix(k, n, lambda i, j: 1 if j in (i, i + 1) else 0)
    D = sp.Matrix(k, n, lambda i, j: 1 if j == i else (-1 if j == i + 1 else 0))
    ph = sp.Matrix(sp.symbols(f"phi1:{n}", real=True))
    vph = sp.Matrix(sp.symbols(f"vphi1:{n}", real=True))
    r0 = sp.Matrix(sp.symbols(f"r0_1:{n}", real=True))           # φ_ref, φ̇_ref, φ̈_ref
    r1 = sp.Matrix(sp.symbols(f"r1_1:{n}", real=True))
    r2 = sp.Matrix(sp.symbols(f"r2_1:{n}", real=True))
    u = sp.Matrix(sp.symbols(f"u1:{n}", real=True))
    jx, jy = sp.symbols("jest_x jest_y", real=True)
    jest = sp.Matrix([jx, jy])
    vt_rel = v_t - (c * vc_x + s * vc_y)
    dvph = (-c_n * vph + c_p * vt_rel * (A * D.T * ph) + D * D.T * u) / m   # (2.33e), c_d -> c_n
    X_t = c_p / m * (A * D.T * ph)                               # erratum: c_p/m, not c_n/m
    betaT = X_t * sp.Matrix([[c, s]])                            # erratum: X_t [cos θ, sin θ], (N−1)×2
    check(sum((dvph - (-c_n / m * vph + X_t * v_t - betaT * vc + D * D.T * u / m)).applyfunc(sp.expand)),
          "v̇_φ = −(c_n/m) v_φ + X_t v_t − βᵀ v_c + (1/m) D Dᵀ u")
    e1 = ph - r0
    e2 = vph - r1
    target = r2 - (k1 + k2) * e2 - (1 + k1 * k2) * e1            # desired v̇_φ with v_c -> θ̂
    sol = sp.solve(list(dvph.subs({vc_x: jx, vc_y: jy}) - target), list(u), dict=True)[0]
    u_sol = sp.Matrix([sol[x] for x in u])
    u_printed = m * (D * D.T).inv() * (c_n / m * vph - X_t * v_t + betaT * jest + target)   # (5.2)
    check(sum((u_sol - u_printed).applyfunc(sp.simplify)), "u of (5.2) (with X_t = (c_p/m) A Dᵀ φ)")
    xi1, xi2 = e1, e2 + k1 * e1
    # closed loop (5.4): ξ̇2 = −ξ1 − k2 ξ2 − βᵀ θ̃  (θ̃ = v_c − θ̂; the printed +βᵀθ̃ pairs with θ̃̇ = −γβξ2,
    # i.e. it uses θ̃ = θ̂ − v_c; the update law of (5.2) is the same either way)
    dvph_cl = dvph.subs({x: u_sol[i] for i, x in enumerate(u)})
    dxi2 = dvph_cl - r2 + k1 * e2          # ξ̇2 = φ̃̈ + k1 φ̃̇ (r1' = r2)
    check(sum((dxi2 - (-xi1 - k2 * xi2 - betaT * (vc - jest))).applyfunc(sp.expand)), "ξ̇2 of (5.4)")
    if n == 3:
        compare_with_thesis(dxi2, -xi1 - k2 * xi2 + betaT * (vc - jest), "ξ̇2 of (5.4) as printed",
                            "with θ̃ = v_c − θ̂ as defined in the proof the term is −βᵀθ̃ and θ̃̇ = +γβξ2; the "
                            "printed signs belong to θ̃ = θ̂ − v_c; the update law of (5.2) is right either way")
    est_dot = -gam * betaT.T * xi2                               # (5.2)
    err = vc - jest
    # V̇ of (5.5): ξ̇1 = ξ2 − k1 ξ1 (φ̃̇ = e2)
    dV = (xi1.T * (xi2 - k1 * xi1))[0] + (xi2.T * dxi2)[0] - (err.T * est_dot)[0] / gam
    check(dV - (-k1 * (xi1.T * xi1)[0] - k2 * (xi2.T * xi2)[0]), "V̇ = −k1 ξ1ᵀξ1 − k2 ξ2ᵀξ2 (5.5)")
    if n == 3:
        u_as_printed = m * (D * D.T).inv() * (c_n / m * vph - c_n / m * (A * D.T * ph) * v_t
                                              + (c_n / m * (A * D.T * ph)) * sp.Matrix([[c, s]]) * jest + target)
        compare_with_thesis(u_sol, u_as_printed, "u of (5.2) as printed, X_t = (c_n/m) A Dᵀ φ",
                            "X_t must be (c_p/m) A Dᵀ φ to cancel the propulsion term of (2.33e); βᵀ = X_t [cos θ, sin θ] "
                            "((N−1)×2), not X_t R_θᵀ")
    return {"n": n, "phi": list(ph), "v_phi": list(vph), "phi_ref": list(r0), "dphi_ref": list(r1),
            "ddphi_ref": list(r2), "est": (jx, jy), "gains": (k1, k2, gam), "A": A, "D": D,
            "u": u_sol, "est_dot": est_dot}


# --------------------------------------------------------------------------------------------
# code generation

#: The joint law in N-generic matrix form; ``joint_controller`` above proves, for N = 3 and 4, that
#: this formula is the solution of the matching condition and gives the closed loop (5.4), (5.5),
#: and ``check_generated`` evaluates this code against that solution.
JOINT_TEMPLATE = '''@njit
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
    return (0.5 * a + 0.5 * b + (err_x * err_x + err_y * err_y) / (2.0 * gamma), -k_1 * a - k_2 * b)'''

PARAMS = ("c_t", "c_n", "c_p", "m", "N", "lambda_1", "lambda_2", "s_a", "s_b",
          "q_aa", "q_ab", "q_ae", "q_ba", "q_bb", "q_be", "q_ea", "q_eb", "q_ee",
          "k_l1", "k_l2", "gamma_l", "k_p0", "k_p1", "k_p2", "k_p3")


#: How the generated module imports the decorator (``check_generated`` replaces it by the identity).
NJIT_IMPORT = "from ..sim.kernel import njit"


def _code(name: str, args: list[str], doc: str, outputs: list[tuple[str, sp.Expr]]) -> str:
    """A compiled (``@njit``) function returning the tuple ``outputs`` (common subexpressions shared).

    ``P`` is the flat float64 parameter vector in the order of ``PARAMS``; the function reads the
    entries it needs by index, so ``P`` may be a slice of a block's parameter vector (or a tuple).
    """
    exprs = [to_numbers(e) for _, e in outputs]
    repl, reduced = sp.cse(exprs, symbols=sp.numbered_symbols("t"), optimizations="basic")
    used = set().union(*(sp.sympify(e).free_symbols for e in exprs))
    used = {x.name for x in used}
    printer = PythonCodePrinter({"fully_qualified_modules": False, "standard": "python3"})
    lines = ["@njit", f"def {name}({', '.join(args)}, P):  # pragma: no cover - compiled",
             textwrap.indent(f'"""{doc}"""', "    ")]
    for i, key in enumerate(PARAMS):
        if key in used:
            lines.append(f"    {key} = P[{i}]")
    for sym, e in repl:
        lines.append(f"    {sym} = {printer.doprint(e)}")
    for (oname, _), e in zip(outputs, reduced):
        lines.append(f"    {oname} = {printer.doprint(e)}")
    lines.append(f"    return ({', '.join(o for o, _ in outputs)},)")
    return "\n".join(lines).replace("math.", "")


def generated_functions(red, vel, ori) -> list[tuple[str, list[str], str, list[tuple[str, sp.Expr]]]]:
    """The functions printed by :func:`_code`: ``(name, arguments, docstring, [(output, expression)])``."""
    dv_t, dv_n, dv_theta = red
    st = ["lam", "lam_dot", "phi0", "phi0_dot", "theta", "v_theta"]
    g = ["G0", "G1", "G2"]
    z1, z2, ex, ey = sp.symbols("z1 z2 err_x err_y", real=True)
    return [
        ("reduced_dynamics", st + ["v_t", "v_n", "vc_x", "vc_y"] + g,
         "(v̇_t, v̇_n, v̇_θ) of (2.33g, h, f) on Γ3 (5.3), with the true current (for checks).",
         [("dv_t", dv_t), ("dv_n", dv_n), ("dv_theta", dv_theta)]),
        ("velocity_law", st + ["v_t", "v_n", "est_x", "est_y", "v_ref"] + g,
         "Adaptive velocity controller (5.8), (5.13), (5.14), (5.17).\n\n"
         "Returns z1, z2, ζ, X_n, X_λ, β_λ,1 (2), β_λ,2 (2), θ̂̇_λ (2), u_λ0 and b with u_λ = u_λ0 + b u_φ.",
         [("z1", vel["z1"]), ("z2", vel["z2"]), ("zeta", vel["zeta"]), ("X_n", vel["X_n"]),
          ("X_lambda", vel["X_lambda"]), ("beta1_x", vel["beta1"][0]), ("beta1_y", vel["beta1"][1]),
          ("beta2_x", vel["beta2"][0]), ("beta2_y", vel["beta2"][1]), ("est_dot_x", vel["est_dot"][0]),
          ("est_dot_y", vel["est_dot"][1]), ("u_lambda0", vel["u_lambda0"]), ("u_lambda_b", vel["u_lambda_b"])]),
        ("x_lambda", ["lam", "G0"],
         "X_λ(λ, φ0) after (5.7), the coefficient of −λ̇ in v̇_t on Γ3, which (5.8a) divides by.\n\n"
         "``lam`` in rad, ``G0`` = g2(φ0) in m; X_λ in m/(s·rad) (v̇_t in m/s² per rad/s of λ̇).",
         [("X_lambda", vel["X_lambda"])]),
        ("velocity_zeta_dot", st + ["v_t", "v_n", "est_x", "est_y", "v_ref", "vc_x", "vc_y", "u_phi", "est_dot_x",
                                    "est_dot_y"] + g,
         "ζ of (5.8) and its time derivative ζ̇ (5.11)–(5.12) along the reduced dynamics with the true\n"
         "current, and X_λ with Ẋ_λ (for finite-difference checks).",
         [("zeta", vel["zeta"]), ("zeta_dot", vel["zeta_dot"]), ("X_lambda", vel["X_lambda"]),
          ("dX_lambda", vel["dX_lambda"])]),
        ("orientation_law", st + ["est_x", "est_y", "v_ref", "theta_err", "u_lambda0", "u_lambda_b"] + g,
         "Orientation controller (5.20)–(5.24) with the current estimate θ̂_λ (Assumption 10).\n\n"
         "Returns θ̈, θ⁽³⁾ (from the model, with the estimate), θ⁽⁴⁾ at u = 0, the coefficients ψ1 g2' of u_φ\n"
         "and ψ3 of λ̈ in (5.21), ν (pole placement), u_φ of (5.24) (ψ3 λ̈ uncompensated) and u_φ with\n"
         "ψ3 λ̈ compensated through u_λ = u_λ0 + b u_φ.",
         [("theta_dd", ori["theta_dd"]), ("theta_ddd", ori["theta_ddd"]), ("theta4_0", ori["theta4_0"]),
          ("theta4_uphi", ori["theta4_uphi"]), ("psi3", ori["psi3"]), ("nu", ori["nu"]),
          ("u_phi_thesis", ori["u_phi_thesis"]),
          ("u_phi_compensated", ori["u_phi_comp"])]),
        # the Lyapunov function of (5.18) and its derivative along the closed loop
        ("lyapunov_velocity", ["z1", "z2", "err_x", "err_y"],
         "V2 = z1²/2 + z2²/2 + |θ̃_λ|²/(2γ_λ) of Section 5.2.2 and its derivative (5.18) along the closed loop\n"
         "(θ̃_λ = v_c − θ̂_λ).",
         [("V2", z1 ** 2 / 2 + z2 ** 2 / 2 + (ex ** 2 + ey ** 2) / (2 * gamma_l)),
          ("dV2", -(c_t / m + k_l1) * z1 ** 2 - k_l2 * z2 ** 2)]),
    ]


HEADER = '''"""GENERATED FILE — do not edit. Produced by ``{command}``
(sympy {sympy_version}) from the control-oriented model (2.33); see derivations/README.md.

Compiled kernels: every function is a module-level ``@njit`` function (:func:`uwsnake.sim.kernel.njit`)
on floats and flat float64 arrays, callable from other kernels and from Python; the block kernels
of :mod:`uwsnake.control.adaptive` call them. Results are returned as tuples of floats (the joint
law fills the arrays it is given).

Symbols: the parameter vector ``P`` (a flat float64 array, or a tuple) holds, in order,
``{params_list}``
(model (2.33)/(2.32), the gait invariants s_a = ēᵀa, s_b = ēᵀb, q_xy = xᵀ A D̄ y of
Φ(λ) = a cos λ + b sin λ, and the gains of Table 5.1). ``G0, G1, G2`` are g2(φ0), g2'(φ0), g2''(φ0).
Angles in rad, lengths in m, velocities in m/s.
"""

from math import cos, cosh, sin, tanh

import numpy as np

{njit_import}

{all_list}

#: Order of the parameter vector ``P``.
PARAMS = {params!r}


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
'''


def generate(functions) -> str:
    parts = [_code(*f) for f in functions]
    parts.append(JOINT_TEMPLATE)
    # g2 = φ0,max tanh(φ0/φ0,max) and its derivatives
    p0m = sp.Symbol("phi0_max", positive=True)
    gt = p0m * sp.tanh(phi0 / p0m)
    gexpr = [sp.simplify(sp.diff(gt, phi0, i)) for i in range(3)]
    names = ["PARAMS", "g2_tanh"] + [f[0] for f in functions] + ["joint_law", "lyapunov_joint"]
    all_list = textwrap.fill(", ".join(f'"{x}"' for x in names), width=110, initial_indent="__all__ = [",
                             subsequent_indent="           ") + "]"
    header = HEADER.format(command=COMMAND, sympy_version=sp.__version__, params_list=", ".join(PARAMS),
                           njit_import=NJIT_IMPORT, all_list=all_list, params=PARAMS)
    # sanity: the hand-written g2_tanh equals the sympy derivatives
    check(gexpr[1] - 1 / sp.cosh(phi0 / p0m) ** 2, "g2' = 1/cosh²(φ0/φ0,max)")
    check(sp.simplify(gexpr[2] - (-2 * sp.tanh(phi0 / p0m) / sp.cosh(phi0 / p0m) ** 2 / p0m)), "g2''")
    return header + "\n\n" + "\n\n\n".join(parts) + "\n"


def _close(a, b, what: str, rtol: float = 1e-8) -> None:
    if not abs(a - b) <= rtol * max(1.0, abs(b)):
        raise AssertionError(f"derivation check failed: {what}: generated code gives {a!r}, the derivation {b!r}")


def check_generated(code: str, functions, joints, *, points: int = 3) -> None:
    """Execute the generated ``code`` as plain Python (``njit`` → identity) and compare every function
    with the expressions it was printed from, and ``joint_law`` with the solution u of the matching
    condition of (5.2) and the update law θ̂̇ = −γ β ξ2 (``joints``: what :func:`joint_controller`
    returned), at random points. This catches printing slips (``1/2``, precedence, a parameter read
    from the wrong entry of ``P``, a wrong index in the joint law's loops) that the symbolic checks
    cannot see."""
    import numpy as np
    print("generated code against the derivation")
    ns: dict = {}
    exec(compile(code.replace(NJIT_IMPORT, "njit = lambda f: f"), "<generated>", "exec"), ns)
    rng = random.Random(2017)
    for name, args, _, outputs in functions:
        fn = ns[name]
        exprs = [to_numbers(e) for _, e in outputs]
        syms = sorted(set().union(*(sp.sympify(e).free_symbols for e in exprs)), key=lambda x: x.name)
        lam_fns = [sp.lambdify(syms, e, modules="math") for e in exprs]
        for _ in range(points):
            vals = {x.name: rng.uniform(0.5, 1.5) for x in syms}
            vals.update({a: rng.uniform(0.5, 1.5) for a in args if a not in vals})
            P = np.array([vals.get(key, rng.uniform(0.5, 1.5)) for key in PARAMS])
            got = fn(*(vals[a] for a in args), P)
            assert len(got) == len(outputs), name
            for (oname, _), f, v in zip(outputs, lam_fns, got):
                _close(v, f(*(vals[x.name] for x in syms)), f"{name}: {oname}")
        print(f"  ok  {name}: generated code = derived expressions")
    for J in joints:
        n, k = J["n"], J["n"] - 1
        for _ in range(points):
            num = {x: rng.uniform(-1, 1) for x in (J["phi"] + J["v_phi"] + J["phi_ref"] + J["dphi_ref"]
                                                   + J["ddphi_ref"] + list(J["est"]))}
            num.update({theta: rng.uniform(-3, 3), v_t: rng.uniform(-1, 1), c_n: rng.uniform(1, 5),
                        c_p: rng.uniform(1, 5), m: rng.uniform(0.5, 2)})
            num.update({x: rng.uniform(0.5, 3) for x in J["gains"]})

            def arr(xs):
                return np.array([float(num[x]) for x in xs])

            ADT = np.array((J["A"] * J["D"].T).tolist(), dtype=float).ravel()
            DDT_inv = np.array((J["D"] * J["D"].T).inv().tolist(), dtype=float).ravel()
            u, e1, xi2, X_t = (np.zeros(k) for _ in range(4))
            est_dot = ns["joint_law"](arr(J["phi"]), arr(J["v_phi"]), float(num[theta]), float(num[v_t]),
                                      arr(J["phi_ref"]), arr(J["dphi_ref"]), arr(J["ddphi_ref"]),
                                      *(float(num[x]) for x in J["est"]), *(float(num[x]) for x in J["gains"]),
                                      float(num[c_n]), float(num[c_p]), float(num[m]), ADT, DDT_inv, u, e1, xi2, X_t)
            for i in range(k):
                _close(u[i], float(J["u"][i].subs(num)), f"joint_law (N = {n}): u_{i + 1}")
            for i in range(2):
                _close(est_dot[i], float(J["est_dot"][i].subs(num)), f"joint_law (N = {n}): est_dot[{i}]")
        print(f"  ok  joint_law, N = {n}: generated code = solution of the matching condition of (5.2)")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="do not write; fail if the generated module is stale")
    ap.add_argument("--output", type=pathlib.Path, default=TARGET)
    args = ap.parse_args(argv)
    red = reduced_model()
    vel = velocity_controller(*red)
    ori = orientation_controller()
    joints = [joint_controller(n) for n in (3, 4)]
    functions = generated_functions(red, vel, ori)
    code = generate(functions)
    check_generated(code, functions, joints)
    print("\nfindings (misprints in Chapter 5 found by the derivation):")
    for f in FINDINGS or ["(none beyond DESIGN.md §6)"]:
        print("  -", f)
    if args.check:
        old = args.output.read_text() if args.output.exists() else ""
        if old != code:
            print(f"\n{args.output} is stale: re-run {COMMAND}")
            return 1
        print(f"\n{args.output} is up to date")
        return 0
    args.output.write_text(code)
    print(f"\nwrote {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
