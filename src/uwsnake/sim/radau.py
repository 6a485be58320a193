"""A compiled Radau IIA integrator (order 5, three stages) for stiff sampled loops (docs/stiff.md).

The sampled loops restart their integrator at every sample instant (10 Hz), where the zero-order
hold changes the right-hand side. The compiled BDF of :mod:`uwsnake.sim.stiff` restarts at
order 1 with small steps there; a one-step method loses nothing at a restart. Radau IIA is
one-step, L-stable, stiffly accurate and of order 5, so it takes few, long steps on the smooth
stretches between sample instants, and its simplified Newton iteration works with a Jacobian
that is kept across steps and across sample instants.

:data:`RADAU_INTEGRATOR` is Python source appended to a fused module after
:mod:`uwsnake.sim.fuse`'s ``_INTEGRATOR`` and :mod:`uwsnake.sim.stiff`'s ``BDF_INTEGRATOR``
(it uses ``_f``, ``_start``, ``_stop``, ``_guard``, ``_finish``, ``_segment_open``,
``_initial_step``, ``_finite`` of the first and ``_bdf_jac``, ``_bdf_lu``, ``_bdf_lu_solve`` of
the second; the LU routines serve the complex matrix as well); it defines

``integrate_radau(x0, z, p, ext, seg_t, seg_due, due_table, t_grid, X, Z, rtol, atol, max_step,
max_rhs, info, y_last, ctl, guard)``

with the contract of the other compiled integrators: segments ``[seg_t[i], seg_t[i+1]]``, the
discrete updates of row ``seg_due[i]`` of ``due_table`` at segment starts that are sample
instants, time clamped to ``nextafter(b, -inf)`` inside a segment, the output grid filled as
steps pass grid points, ``info = [filled, t reached, n_rhs, status]``, status 0 ok, 1 step too
small, 2 non-finite state (``y_last`` holds it), 3 non-finite derivative (at an accepted state,
or when the step halves down to nothing because stage derivatives are not finite), 4 more than
``max_rhs`` evaluations, 5 stop requested through ``ctl``, 6 a guarded quantity out of its range.
Its method name is ``"RADAU5"`` (the name of Hairer's code), so that SciPy's ``"Radau"``, fed by
the fused right-hand side, stays selectable.

The method (Hairer & Wanner, *Solving Ordinary Differential Equations II*, 2nd ed., 1996,
Sect. IV.8): the collocation method at the Radau points ``c = ((4 − √6)/10, (4 + √6)/10, 1)``.
The stage increments ``Z_k = Y_k − y`` solve ``Z = h (A ⊗ I) F(Z)`` (IV.8 (8.2b)); with
``T⁻¹ A⁻¹ T = diag(γ, [[α, β], [−β, α]])`` (one real eigenvalue and a complex pair of ``A⁻¹``,
(8.16)) and ``W = (T⁻¹ ⊗ I) Z`` the simplified Newton iteration (8.17)–(8.18) needs one real
``n × n`` LU of ``(γ/h) I − J`` and one complex LU of ``((α − iβ)/h) I − J``. Its stopping rule
is that of Hairer's RADAU5 (8.10)–(8.11): converged when ``θ/(1 − θ) ‖ΔW‖ ≤ κ`` with the
contraction rate ``θ`` of successive corrections (for the first correction the previous step's
``θ/(1 − θ)``, to the power 0.8: a step can converge after one iteration, three evaluations),
``κ = max(10 eps / rtol, min(0.03, sqrt(rtol)))``; failed when ``θ ≥ 0.99`` (the step is halved)
or when the iterations left (at most ``RAD_NEWTON_MAXITER``) cannot reach ``κ`` (the step
shrinks by ``0.8 q^(−1/(4 + k_left))``, ``q`` the predicted shortfall). The error estimate is that
of (8.19)–(8.20), ``err = ((γ/h) I − J)⁻¹ (f(t, y) + Σ_k e_k Z_k / h)`` with the embedded order-3
solution; on a rejected step (and the first step of a segment) an estimate above 1 is replaced by
the filtered ``((γ/h) I − J)⁻¹ (f(t, y + err) + Σ e_k Z_k / h)`` (IV.8, after (8.20)). Error norm: RMS of
``err / (atol + rtol max(|y|, |y_new|))``. Step control: Gustafsson's predictive controller
(IV.8 (8.25)) with the safety factor ``0.9 (2 k_max + 1) / (2 k_max + k)`` of the Newton
iteration count ``k``, factors within ``[0.2, 10]``, and the step kept (with its LU) when the
proposal grows it by less than 1.2, no growth after a rejection. Dense output: the collocation polynomial; it also gives the
starting guess of the next step's Newton iteration (its extrapolation, (8.13)), across sample
instants too (the continuous state does not jump there). The coefficients are derived below from
the collocation conditions (nothing tabulated) and checked in ``tests/sim/test_radau.py``.

Jacobian (forward differences of the fused right-hand side: ``_bdf_jac``, SciPy's ``num_jac`` with
the adaptive per-column step factor capped at 0.1; every evaluation counted in ``n_rhs``): built at
the first step and kept, across steps and across segments, as Hairer's code does. It is rebuilt

1. after an accepted step whose Newton iteration converged at a rate ``θ > RAD_JAC_THETA``
   (Hairer's ``THET``; his default 0.001 assumes a cheap Jacobian, and he advises 0.1 for costly
   ones; ours costs ``n + 1`` evaluations, the work of about ten steps, and 0.3 measured best on
   ``setbased-vhc``, docs/stiff.md); when that step ended a segment, the rebuild waits for the next
   segment start (after the discrete updates, at the state the next steps start from);
2. when Newton fails with a Jacobian that is not current (then at the current point, before the
   retry, with the same step, as SciPy's ``Radau``); a failure with a current Jacobian shrinks
   the step as above.

A segment starts from the step proposed before its end (the first segment: SciPy's initial step
for an error estimator of order 3), and the step is shortened so that it divides the rest of the
segment evenly (``(b − t) / ceil((b − t) / h)``), which keeps one step size, hence one pair of
LU factors, through a segment and from one segment to the next.
"""

from __future__ import annotations

import numpy as np
from numpy.polynomial import polynomial as _P

__all__ = ["RADAU_INTEGRATOR", "radau_source", "RAD_C", "RAD_A", "RAD_T", "RAD_TI", "RAD_MU_REAL",
           "RAD_MU_COMPLEX", "RAD_E", "RAD_P"]


def _lagrange(nodes, j):
    """Coefficients (ascending powers) of the Lagrange polynomial of node j."""
    others = [x for k, x in enumerate(nodes) if k != j]
    return _P.polyfromroots(others) / np.prod([nodes[j] - x for x in others])


_S6 = np.sqrt(6.0)
#: the Radau IIA nodes (zeros of d^2/dx^2 (x^3 (x - 1)^2), IV.5)
RAD_C = np.array([(4.0 - _S6) / 10.0, (4.0 + _S6) / 10.0, 1.0])
#: a_ij = integral of the Lagrange polynomial l_j from 0 to c_i (collocation, IV.5 (5.3))
RAD_A = np.array([[_P.polyval(ci, _P.polyint(_lagrange(RAD_C, j))) for j in range(3)] for ci in RAD_C])
_AI = np.linalg.inv(RAD_A)
_w, _v = np.linalg.eig(_AI)
_ir = int(np.argmin(np.abs(_w.imag)))
_ic = int(np.argmax(_w.imag))
#: gamma: the real eigenvalue of A^-1; the complex pair alpha +- i beta
RAD_MU_REAL = float(_w[_ir].real)
# T = [u, Re v, Im v] with A^-1 u = gamma u, A^-1 v = (alpha + i beta) v: T^-1 A^-1 T = diag(gamma,
# [[alpha, beta], [-beta, alpha]]), which acts on W_1 + i W_2 as multiplication by alpha - i beta
_u = _v[:, _ir].real / _v[2, _ir].real
_vc = _v[:, _ic] / _v[2, _ic]
RAD_T = np.ascontiguousarray(np.column_stack([_u, _vc.real, _vc.imag]))
RAD_TI = np.ascontiguousarray(np.linalg.inv(RAD_T))
RAD_MU_COMPLEX = complex(_w[_ic].real, -_w[_ic].imag)
# the embedded order-3 solution y^ = y + h (gamma0 f(t, y) + sum b^_j f(Y_j)), gamma0 = 1 / gamma
# (IV.8 (8.19)): sum_j b^_j c_j^(k-1) = 1/k - gamma0 [k = 1], k = 1, 2, 3; y^ - y_1 = gamma0 h f0 +
# sum_k e_k Z_k with e = (b^ - b) A^-1; RAD_E = e / gamma0 (the estimate is solved with (gamma/h) I - J)
_g0 = 1.0 / RAD_MU_REAL
_bhat = np.linalg.solve(np.vstack([RAD_C ** k for k in range(3)]), np.array([1.0 - _g0, 0.5, 1.0 / 3.0]))
RAD_E = np.ascontiguousarray(RAD_MU_REAL * (_bhat - RAD_A[2]) @ _AI)
#: dense output: y(t + x h) = y + sum_k Z_k sum_j P[k, j] x^(j+1) (the collocation polynomial through
#: (0, 0) and (c_k, Z_k))
RAD_P = np.ascontiguousarray(np.array([_lagrange(np.concatenate([[0.0], RAD_C]), k + 1)[1:] for k in range(3)]))

RADAU_INTEGRATOR = '''

# ---------------------------------------------------------------------------- compiled Radau IIA (5)
# (uwsnake.sim.radau; uses _f, _finite, _start, _stop, _guard, _finish, _segment_open, _initial_step
# of the Dormand-Prince part and _bdf_jac, _bdf_lu, _bdf_lu_solve of the BDF part)
from uwsnake.sim.radau import RAD_C, RAD_T, RAD_TI, RAD_MU_REAL, RAD_MU_COMPLEX, RAD_E, RAD_P
RAD_NEWTON_MAXITER = 6     # simplified Newton iterations at most
RAD_JAC_THETA = 0.3        # rebuild the Jacobian after a step that converged slower than this (Hairer's THET)
RAD_FAC_MAX = 10.0
RAD_FAC_MIN = 0.2
RAD_KEEP_STEP = 1.2        # a proposed growth below this keeps the step and its LU factors
RAD_EXTRAPOLATE = 1.0      # 1: Newton starts from the previous collocation polynomial (0: from Z = 0)


@njit
def _rad_newton(t, bm, h, y, Z, W, F, LUr, pivr, LUc, pivc, scale, tol, faccon, z, p, ext, s, g, ytmp, dr, dc):
    """Simplified Newton iteration for the stage increments Z (3, n) in the transformed variables
    W = T^-1 Z (Hairer & Wanner IV.8 (8.17)-(8.18)) with the factors of (gamma/h) I - J and
    ((alpha - i beta)/h) I - J. Z holds the starting guess and receives the iterate.

    Stopping as Hairer's RADAU5 (IV.8 (8.10)-(8.11)): converged when theta / (1 - theta) times the
    correction is below tol, theta the contraction rate (for the first correction the previous
    step's ``faccon`` = theta / (1 - theta), raised to 0.8); failed when theta >= 0.99 (the step is
    then halved) or when the remaining iterations cannot reach tol (the step then shrinks by
    0.8 q^(-1 / (4 + k_left)), q the predicted shortfall).

    Returns (code, evaluations, iterations, theta, faccon, step factor on failure): code 1
    converged, 0 not, -1 a stage derivative or a correction was not finite. theta is 0 when one
    iteration sufficed."""
    n = y.shape[0]
    for k in range(3):
        for i in range(n):
            W[k, i] = RAD_TI[k, 0] * Z[0, i] + RAD_TI[k, 1] * Z[1, i] + RAD_TI[k, 2] * Z[2, i]
    mr = RAD_MU_REAL / h
    mc = RAD_MU_COMPLEX / h
    norm_old = 0.0
    rate = 0.0
    faccon = max(faccon, 2.220446049250313e-16) ** 0.8
    evals = 0
    for it in range(RAD_NEWTON_MAXITER):
        for k in range(3):
            for i in range(n):
                ytmp[i] = y[i] + Z[k, i]
            _f(t + RAD_C[k] * h, bm, ytmp, z, p, ext, s, g, F[k])
            evals += 1
            if not _finite(F[k]):
                return -1, evals, it + 1, rate, faccon, 0.5
        for i in range(n):
            f0 = F[0, i]
            f1 = F[1, i]
            f2 = F[2, i]
            dr[i] = RAD_TI[0, 0] * f0 + RAD_TI[0, 1] * f1 + RAD_TI[0, 2] * f2 - mr * W[0, i]
            dc[i] = (complex(RAD_TI[1, 0] * f0 + RAD_TI[1, 1] * f1 + RAD_TI[1, 2] * f2,
                             RAD_TI[2, 0] * f0 + RAD_TI[2, 1] * f1 + RAD_TI[2, 2] * f2)
                     - mc * complex(W[1, i], W[2, i]))
        _bdf_lu_solve(LUr, pivr, dr)
        _bdf_lu_solve(LUc, pivc, dc)
        acc = 0.0
        for i in range(n):
            q = dr[i] / scale[i]
            c = dc[i]
            acc += q * q + (c.real * c.real + c.imag * c.imag) / (scale[i] * scale[i])
        norm = math.sqrt(acc / (2 * n))
        if not math.isfinite(norm):
            return -1, evals, it + 1, rate, faccon, 0.5
        if it > 0:
            rate = norm / norm_old
            if rate >= 0.99:
                return 0, evals, it + 1, rate, faccon, 0.5
            faccon = rate / (1.0 - rate)
            left = RAD_NEWTON_MAXITER - 1 - it
            dyth = faccon * norm * rate ** left / tol
            if dyth >= 1.0:
                qn = max(1e-4, min(20.0, dyth))
                return 0, evals, it + 1, rate, faccon, 0.8 * qn ** (-1.0 / (4.0 + left))
        for i in range(n):
            W[0, i] += dr[i]
            W[1, i] += dc[i].real
            W[2, i] += dc[i].imag
            for k in range(3):
                Z[k, i] = RAD_T[k, 0] * W[0, i] + RAD_T[k, 1] * W[1, i] + RAD_T[k, 2] * W[2, i]
        if faccon * norm <= tol:
            return 1, evals, it + 1, rate, faccon, 1.0
        norm_old = max(norm, 2.220446049250313e-16)
    return 0, evals, RAD_NEWTON_MAXITER, rate, faccon, 0.5


@njit
def _rad_factor(h, J, LUr, pivr, LUc, pivc):
    """LU factors of (gamma/h) I - J and ((alpha - i beta)/h) I - J."""
    n = J.shape[0]
    mr = RAD_MU_REAL / h
    mc = RAD_MU_COMPLEX / h
    for i in range(n):
        for j in range(n):
            LUr[i, j] = -J[i, j]
            LUc[i, j] = -J[i, j]
        LUr[i, i] += mr
        LUc[i, i] += mc
    _bdf_lu(LUr, pivr)
    _bdf_lu(LUc, pivc)


@njit
def _rad_err_norm(e, y, y_new, rtol, atol):
    acc = 0.0
    for i in range(y.shape[0]):
        sc = atol + max(abs(y[i]), abs(y_new[i])) * rtol
        q = e[i] / sc
        acc += q * q
    return math.sqrt(acc / y.shape[0])


@njit
def _rad_predict(h, h_old, err, err_old):
    """Gustafsson's predictive factor (Hairer & Wanner IV.8 (8.25)) without the safety factor."""
    if err == 0.0:
        return np.inf
    mult = 1.0
    if h_old > 0.0 and err_old > 0.0:
        mult = h / h_old * (err_old / err) ** 0.25
    return min(1.0, mult) * err ** -0.25


@njit(nogil=True)
def integrate_radau(x0, z, p, ext, seg_t, seg_due, due_table, t_grid, X, Z, rtol, atol, max_step, max_rhs, info,
                    y_last, ctl, guard):
    """Radau IIA of order 5 (uwsnake.sim.radau) over the segments [seg_t[i], seg_t[i+1]].

    Same contract as integrate: discrete updates (row seg_due[i] of due_table) at segment starts
    that are sample instants; fills X, Z on t_grid; info = [filled, t reached, n_rhs, status].
    Returns the status: 0 ok, 1 step too small, 2 non-finite state, 3 non-finite derivative,
    4 too many evaluations, 5 stop requested through ctl, 6 a guarded quantity left its range.
    """
    n = x0.shape[0]
    n_out = t_grid.shape[0]
    s = np.empty(NS)
    g = np.empty(NG)
    y = x0.copy()
    y_new = np.empty(n)
    f = np.empty(n)
    fc = np.empty(n)
    fc2 = np.empty(n)
    ytmp = np.empty(n)
    scale = np.empty(n)
    err = np.empty(n)
    ze = np.empty(n)
    dr = np.empty(n)
    dc = np.empty(n, dtype=np.complex128)
    ZS = np.zeros((3, n))
    WS = np.empty((3, n))
    F = np.empty((3, n))
    Q = np.zeros((3, n))
    J = np.empty((n, n))
    LUr = np.empty((n, n))
    LUc = np.empty((n, n), dtype=np.complex128)
    pivr = np.zeros(n, dtype=np.int64)
    pivc = np.zeros(n, dtype=np.int64)
    jfac = np.empty(n)
    for i in range(n):
        jfac[i] = 1.4901161193847656e-08
    newton_tol = max(10.0 * 2.220446049250313e-16 / rtol, min(0.03, rtol ** 0.5))
    faccon = 1.0                # theta / (1 - theta) of the last Newton iteration (Hairer's FACCON)
    have_jac = False
    jac_due = False
    lu_h = -1.0
    have_sol = False            # Q, h_sol: the collocation polynomial of the last accepted step
    h_sol = 0.0
    h_old = -1.0                # the last accepted step and its error (predictive controller)
    err_old = -1.0
    h_carry = 0.0
    n_rhs = 0
    filled = 1
    t = seg_t[0]
    _start(t, info, ctl)
    for seg in range(seg_t.shape[0] - 1):
        a, b, bm, filled, opened, spent_open = _segment_open(seg, seg_t, y, z, p, ext, s, g, seg_due, due_table,
                                                             t_grid, Z, filled, info, ctl, f)
        t = a
        n_rhs += spent_open
        if opened > 0:                 # stop requested (5) or a non-finite derivative at a (3)
            return _stop(info, filled, t, n_rhs, opened)
        if opened < 0:                 # no continuous state
            continue
        if h_carry > 0.0:
            h_abs = h_carry
        else:
            h_abs = _initial_step(t, bm, y, f, z, p, ext, s, g, ytmp, fc, scale, rtol, atol, abs(b - a),
                                  max_step, 3)
            n_rhs += 1
        if not math.isfinite(h_abs):
            return _stop(info, filled, t, n_rhs, 3)
        current_jac = False
        if not have_jac or jac_due:
            cnt, ok = _bdf_jac(t, bm, y, f, z, p, ext, s, g, atol, jfac, J, ytmp, fc, fc2)
            n_rhs += cnt
            if not ok:
                return _stop(info, filled, t, n_rhs, 3)
            have_jac = True
            jac_due = False
            current_jac = True
            lu_h = -1.0
        first = True
        while t != b:
            min_step = 10.0 * abs(np.nextafter(t, np.inf) - t)
            if h_abs > max_step:
                h_abs = max_step
            elif h_abs < min_step:
                h_abs = min_step
            rejected = False
            nonfinite = False
            accepted = False
            t_new = t
            h = 0.0
            n_iter = 1
            rate = 0.0
            error_norm = 0.0
            while not accepted:
                if not (h_abs >= min_step):
                    return _stop(info, filled, t, n_rhs, 3 if nonfinite else 1)
                if n_rhs > max_rhs:
                    return _stop(info, filled, t, n_rhs, 4)
                # a step that divides the rest of the segment evenly (one step size, one LU, per segment)
                rest = b - t
                if h_abs >= rest:
                    t_new = b
                else:
                    m = math.ceil(rest / h_abs - 1e-9)
                    t_new = b if m <= 1 else t + rest / m
                h = t_new - t
                if abs(h - lu_h) > 1e-10 * h:
                    _rad_factor(h, J, LUr, pivr, LUc, pivc)
                    lu_h = h
                converged = False
                while True:
                    if have_sol and RAD_EXTRAPOLATE != 0.0:
                        # the last step's collocation polynomial, continued (IV.8 (8.13))
                        for k in range(3):
                            x = 1.0 + RAD_C[k] * h / h_sol
                            x1 = x - 1.0
                            x2 = x * x - 1.0
                            x3 = x * x * x - 1.0
                            for i in range(n):
                                ZS[k, i] = Q[0, i] * x1 + Q[1, i] * x2 + Q[2, i] * x3
                    else:
                        for k in range(3):
                            for i in range(n):
                                ZS[k, i] = 0.0
                    for i in range(n):
                        scale[i] = atol + abs(y[i]) * rtol
                    code, cnt, n_iter, rate, fcn, hfac = _rad_newton(t, bm, h, y, ZS, WS, F, LUr, pivr, LUc, pivc,
                                                                     scale, newton_tol, faccon, z, p, ext, s, g, ytmp,
                                                                     dr, dc)
                    faccon = fcn
                    n_rhs += cnt
                    if code == -1:
                        nonfinite = True
                    converged = code == 1
                    if converged or current_jac:
                        break
                    # not converged with a Jacobian of an earlier point: a fresh one here, and retry
                    cnt, ok = _bdf_jac(t, bm, y, f, z, p, ext, s, g, atol, jfac, J, ytmp, fc, fc2)
                    n_rhs += cnt
                    if not ok:
                        return _stop(info, filled, t, n_rhs, 3)
                    current_jac = True
                    _rad_factor(h, J, LUr, pivr, LUc, pivc)
                    lu_h = h
                if not converged:
                    h_abs = hfac * h
                    rejected = True
                    continue
                # error estimate (IV.8 (8.19)-(8.20))
                for i in range(n):
                    y_new[i] = y[i] + ZS[2, i]
                    ze[i] = (RAD_E[0] * ZS[0, i] + RAD_E[1] * ZS[1, i] + RAD_E[2] * ZS[2, i]) / h
                    err[i] = f[i] + ze[i]
                _bdf_lu_solve(LUr, pivr, err)
                error_norm = _rad_err_norm(err, y, y_new, rtol, atol)
                if error_norm > 1.0 and (rejected or first):
                    for i in range(n):
                        ytmp[i] = y[i] + err[i]
                    _f(t, bm, ytmp, z, p, ext, s, g, fc)
                    n_rhs += 1
                    if _finite(fc):
                        for i in range(n):
                            err[i] = fc[i] + ze[i]
                        _bdf_lu_solve(LUr, pivr, err)
                        error_norm = _rad_err_norm(err, y, y_new, rtol, atol)
                if not math.isfinite(error_norm):
                    nonfinite = True
                    h_abs = 0.5 * h
                    rejected = True
                    continue
                safety = 0.9 * (2 * RAD_NEWTON_MAXITER + 1) / (2 * RAD_NEWTON_MAXITER + n_iter)
                if error_norm > 1.0:
                    h_abs = h * max(RAD_FAC_MIN, safety * _rad_predict(h, h_old, error_norm, err_old))
                    rejected = True
                else:
                    accepted = True
            if not _finite(y_new):
                for i in range(n):
                    y_last[i] = y_new[i]
                return _stop(info, filled, t_new, n_rhs, 2)
            recompute_jac = rate > RAD_JAC_THETA
            factor = min(RAD_FAC_MAX, safety * _rad_predict(h, h_old, error_norm, err_old))
            if rejected:
                factor = min(1.0, factor)
            if not recompute_jac and 1.0 <= factor < RAD_KEEP_STEP:
                factor = 1.0
            h_old = h
            err_old = error_norm
            h_abs = h * factor
            # the collocation polynomial of this step: dense output and the next starting guess
            for j in range(3):
                for i in range(n):
                    Q[j, i] = ZS[0, i] * RAD_P[0, j] + ZS[1, i] * RAD_P[1, j] + ZS[2, i] * RAD_P[2, j]
            have_sol = True
            h_sol = h
            hi = filled
            while hi < n_out and t_grid[hi] <= t_new + 1e-12:
                hi += 1
            for gi in range(filled, hi):
                x = (t_grid[gi] - t) / h
                if x >= 1.0:
                    for i in range(n):
                        X[gi, i] = y_new[i]
                else:
                    for i in range(n):
                        X[gi, i] = y[i] + x * (Q[0, i] + x * (Q[1, i] + x * Q[2, i]))
                for i in range(z.shape[0]):
                    Z[gi, i] = z[i]
            filled = hi
            for i in range(n):
                y[i] = y_new[i]
            t = t_new
            first = False
            current_jac = False
            if t != b:
                # f at the new point (the next step's error estimate); at a segment end the next
                # segment evaluates it after its discrete updates, and builds a due Jacobian there
                _f(t, bm, y, z, p, ext, s, g, f)
                n_rhs += 1
                if not _finite(f):
                    return _stop(info, filled, t, n_rhs, 3)
                if recompute_jac:
                    cnt, ok = _bdf_jac(t, bm, y, f, z, p, ext, s, g, atol, jfac, J, ytmp, fc, fc2)
                    n_rhs += cnt
                    if not ok:
                        return _stop(info, filled, t, n_rhs, 3)
                    current_jac = True
                    lu_h = -1.0
            elif recompute_jac:
                jac_due = True
            info[0] = filled
            info[1] = t
            info[2] = n_rhs
            code = _guard(y, ctl, guard, y_last)
            if code != 0:
                return _stop(info, filled, t, n_rhs, code)
        h_carry = h_abs
    return _finish(filled, t, n_rhs, y, z, X, Z, info)
'''


def radau_source(**constants) -> str:
    """The compiled Radau IIA integrator's source, to append to a fused module after the BDF's.

    ``constants`` override the module constants of the Newton, Jacobian and step strategy
    (``newton_maxiter``, ``jac_theta``, ``fac_max``, ``fac_min``, ``keep_step``, ``extrapolate``
    for ``RAD_NEWTON_MAXITER`` ...), for experiments and tests."""
    src = RADAU_INTEGRATOR
    allowed = ("newton_maxiter", "jac_theta", "fac_max", "fac_min", "keep_step", "extrapolate")
    for key, value in constants.items():
        name = "RAD_" + key.upper()
        idx = src.find(f"\n{name} = ")
        if key not in allowed or idx < 0:
            raise ValueError(f"radau_source: unknown constant {key!r}; allowed: {', '.join(allowed)}")
        end = src.find("\n", idx + 1)
        val = int(value) if key == "newton_maxiter" else float(value)
        src = src[:idx] + f"\n{name} = {val!r}" + src[end:]
    return src
