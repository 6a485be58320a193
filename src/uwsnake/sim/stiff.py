"""A compiled BDF integrator for stiff fused loops (a numba port of SciPy's ``BDF``).

Stiff loops (PD joint laws, position servos: joint modes near −4500 1/s) need an implicit method.
Feeding SciPy's LSODA or BDF with the fused compiled right-hand side hands control back to Python
at every step and at every sample instant; :data:`BDF_INTEGRATOR` is Python source that, appended
to a fused module (after :mod:`uwsnake.sim.fuse`'s ``_INTEGRATOR``, whose helpers ``_f``, ``_start``, ``_stop``, ``_guard``, ``_finish``,
``_segment_open``, ``_initial_step``, ``_finite`` and ``_rms`` it uses, together with the module's ``update``, ``NS`` and ``NG``),
defines

``integrate_bdf(x0, z, p, ext, seg_t, seg_due, due_table, t_grid, X, Z, rtol, atol, max_step,
max_rhs, info, y_last, ctl, guard)``

with the contract of the generated ``integrate`` (Dormand–Prince): segments
``[seg_t[i], seg_t[i+1]]`` with a restart at each, the discrete updates of row ``seg_due[i]`` of
``due_table`` at segment starts that are sample instants (``Z[0]`` refreshed on the first
segment), time clamped to ``nextafter(b, -inf)`` inside a segment, the output grid filled from
the dense output as steps pass grid points (grid points within 1e-12 after a step end included),
``info = [filled, t reached, n_rhs, status]``; the status (also returned) is 0 ok, 1 step too
small, 2 non-finite state (``y_last`` holds it), 3 non-finite derivative (at a segment start: its
first evaluation, initial step or first Jacobian; inside a step it is a failed iteration,
and status 3 is returned when the step then halves below the spacing of the numbers), 4 more than ``max_rhs`` evaluations,
5 a stop requested through ``ctl`` (Ctrl-C, the wall-clock budget), 6 a guarded quantity out of
its range (``_guard``: checked after each accepted step, reading only, so the steps are unchanged).

The method is SciPy's ``scipy.integrate.BDF`` (Shampine & Reichelt's NDF of orders 1–5 with
quasi-constant step size, stored as a differences array ``D`` rescaled by ``change_D`` when the
step changes): the same initial step (``select_initial_step`` with error order 1), Newton tolerance
``max(10 eps / rtol, min(0.03, sqrt(rtol)))``, at most 4 simplified-Newton iterations with the
rate test, step halving on non-convergence, error estimate ``error_const[k] d``, order change
after ``k + 1`` equal steps, and the dense output of ``BdfDenseOutput``. The Jacobian is SciPy's
``num_jac`` (forward differences column by column with the adaptive per-column step factor, the
retry with a 10 times larger step for columns whose difference drowns in round-off), evaluated at
the segment start and recomputed, as SciPy does, only when a Newton iteration with a Jacobian
that is not current fails (then at ``(t_new, y_predict)``); the iteration matrix ``I - c J`` is
LU-factored (partial pivoting, in place, no allocation) when SciPy refactors it: after a new
Jacobian, a step change by order selection, step halving or clipping to the segment end (not
after an error-test rejection, where SciPy keeps the old factors). Every evaluation, the
Jacobian's included, counts in ``n_rhs``. A Newton iterate is evaluated before it can be
accepted, so a state that overflows almost always shows as status 3, rarely as status 2.

Differences from SciPy, none of which changes the method's accuracy:

* a non-finite derivative at a Newton iterate is a failed iteration, as in SciPy (whose norms
  turn NaN there): the Jacobian is refreshed at the predictor or the step halved. Where the
  derivative at the predictor, or a column of the refreshed Jacobian, is not finite (the
  extrapolated predictor left the domain), the old Jacobian is kept and the step halved; SciPy
  would factor the NaN Jacobian, never converge again and fail with a step underflow. Only a
  non-finite derivative at an accepted state (a segment start, its initial step, its first
  Jacobian) ends the run with status 3 (the uwsnake SciPy path stops at any non-finite
  derivative, because its right-hand-side wrapper raises);
* the per-column step factor of ``num_jac`` is capped at ``_JAC_MAX_FACTOR = 0.1`` (MATLAB's
  ``numjac`` caps it the same way, at ``facmax = 0.1``; SciPy's port does not). SciPy's factor
  grows tenfold at every Jacobian for a column on which the right-hand side does not depend
  (the CM position of a loop whose guidance is sampled: nothing continuous reads it); a fresh
  SciPy solver per segment never lets it grow far, but with ``KEEP_JACOBIAN`` it carried over
  hundreds of Jacobians and reached 1.5e159 in ``setbased-vhc`` at rtol = atol = 1e-6, so that
  the difference step of ``p_x`` was 1e159 m once the Mode 2 circle of Algorithm 1 made the
  right-hand side depend on the position again, the derivative there overflowed and the run
  ended at t = 70.27 s. With the cap the perturbation never exceeds a tenth of the state's scale,
  a column without dependence stays exactly zero, and that run finishes;
* the first Jacobian of a segment reuses the derivative already evaluated at the segment start
  (SciPy evaluates it again) — one evaluation fewer per segment;
* with ``KEEP_JACOBIAN`` (a constant of the generated module, default on;
  ``bdf_source(keep_jacobian=False)`` turns it off) the Jacobian and its step factors carry over
  from one segment to the next instead of being rebuilt at every restart: a restart then costs no
  Jacobian (n evaluations for n states) unless a Newton iteration of the new segment fails, which
  recomputes it as above. Loops sampled every 0.1 s restart 10 times a second, so this saves most
  of the Jacobian evaluations; the step sequence differs from SciPy's only through Newton
  convergence. The first segment always builds its Jacobian. With it off, the steps are SciPy's
  up to rounding;
* with ``KEEP_JACOBIAN`` a Newton solve may take up to ``_BDF_NEWTON_ITER_LIMIT = 8`` iterations
  (SciPy: 4), with SciPy's rate test written for that limit (give up when ``rate >= 1`` or when
  ``rate^(8 - k) / (1 - rate) |dy|`` predicts no convergence within the limit). An iteration costs
  one evaluation, a Jacobian ``n + 1`` (32 on the VHC loops); SciPy's limit makes a Jacobian that
  is a few steps old fail at a contraction rate of only 0.2–0.4 (the corrections of an order-4
  step start near the error estimate and must fall below ``newton_tol``, 3e-3 at rtol = 1e-5),
  and on ``vhc-straight-line`` two thirds of all evaluations were such Jacobians. The limit
  changes nothing else: the converged iterate meets the same ``newton_tol``, and the step-size
  safety factor is SciPy's ``0.9 (2·4 + 1) / (2·4 + n_iter)`` with the iterations taken (a slow
  solve still shortens the next step). docs/stiff.md, "Where the evaluations go", has the counts.
"""

from __future__ import annotations

__all__ = ["BDF_INTEGRATOR", "bdf_source"]

BDF_INTEGRATOR = '''

# ---------------------------------------------------------------------------- compiled BDF
# (uwsnake.sim.stiff: a port of scipy.integrate.BDF; uses _f, _finite, _rms, update, NS, NG)
KEEP_JACOBIAN = True
_BDF_EPS = 2.220446049250313e-16
_BDF_NEWTON_MAXITER = 4
# the Newton iteration limit of a run: SciPy's 4, or 8 with the uwsnake extensions (KEEP_JACOBIAN)
_BDF_NEWTON_ITER_LIMIT = 8 if KEEP_JACOBIAN else 4
_BDF_MIN_FACTOR = 0.2
_BDF_MAX_FACTOR = 10.0
_BDF_KAPPA = np.array([0.0, -0.1850, -1.0 / 9.0, -0.0823, -0.0415, 0.0])
_BDF_GAMMA = np.concatenate((np.zeros(1), np.cumsum(1.0 / np.arange(1, 6))))
_BDF_ALPHA = (1.0 - _BDF_KAPPA) * _BDF_GAMMA
_BDF_ERROR_CONST = _BDF_KAPPA * _BDF_GAMMA + 1.0 / np.arange(1, 7)
_JAC_DIFF_REJECT = _BDF_EPS ** 0.875
_JAC_DIFF_SMALL = _BDF_EPS ** 0.75
_JAC_DIFF_BIG = _BDF_EPS ** 0.25
_JAC_MIN_FACTOR = 1e3 * _BDF_EPS
_JAC_MAX_FACTOR = 0.1


@njit
def _bdf_change_D(D, order, factor, R, U, RU, W):
    """SciPy's change_D: D[:order + 1] = (R(order, factor) U(order, 1))^T D[:order + 1]."""
    m = order + 1
    for j in range(m):
        R[0, j] = 1.0
        U[0, j] = 1.0
    for i in range(1, m):
        R[i, 0] = 0.0
        U[i, 0] = 0.0
        for j in range(1, m):
            R[i, j] = R[i - 1, j] * ((i - 1 - factor * j) / i)
            U[i, j] = U[i - 1, j] * ((i - 1 - j) / i)
    for i in range(m):
        for j in range(m):
            acc = 0.0
            for k in range(m):
                acc += R[i, k] * U[k, j]
            RU[i, j] = acc
    n = D.shape[1]
    for i in range(m):
        for c in range(n):
            acc = 0.0
            for k in range(m):
                acc += RU[k, i] * D[k, c]
            W[i, c] = acc
    for i in range(m):
        for c in range(n):
            D[i, c] = W[i, c]


@njit
def _bdf_lu(A, piv):
    """In-place LU factorisation with partial pivoting (as LAPACK getrf; a zero pivot is kept)."""
    n = A.shape[0]
    for k in range(n):
        pk = k
        amax = abs(A[k, k])
        for i in range(k + 1, n):
            v = abs(A[i, k])
            if v > amax:
                amax = v
                pk = i
        piv[k] = pk
        if pk != k:
            for j in range(n):
                tmp = A[k, j]
                A[k, j] = A[pk, j]
                A[pk, j] = tmp
        akk = A[k, k]
        if akk != 0.0:
            for i in range(k + 1, n):
                l = A[i, k] / akk
                A[i, k] = l
                if l != 0.0:
                    for j in range(k + 1, n):
                        A[i, j] -= l * A[k, j]


@njit
def _bdf_lu_solve(A, piv, b):
    """Solve (P L U) x = b in place with the factors of _bdf_lu."""
    n = A.shape[0]
    for k in range(n):
        pk = piv[k]
        if pk != k:
            tmp = b[k]
            b[k] = b[pk]
            b[pk] = tmp
    for i in range(n):
        acc = b[i]
        for j in range(i):
            acc -= A[i, j] * b[j]
        b[i] = acc
    for i in range(n - 1, -1, -1):
        acc = b[i]
        for j in range(i + 1, n):
            acc -= A[i, j] * b[j]
        b[i] = acc / A[i, i]


@njit
def _bdf_scaled_rms(coef, v, scale):
    acc = 0.0
    for i in range(v.shape[0]):
        q = coef * v[i] / scale[i]
        acc += q * q
    return math.sqrt(acc) / math.sqrt(v.shape[0])


@njit
def _bdf_argmax_abs_diff(fc, f):
    mi = 0
    md = -1.0
    for i in range(f.shape[0]):
        dl = abs(fc[i] - f[i])
        if dl > md:
            md = dl
            mi = i
    return mi, md


@njit
def _bdf_jac(t, bm, y, f, z, p, ext, s, g, threshold, factor, J, ytmp, fc, fc2):
    """SciPy's num_jac (dense): J[:, j] by forward differences, factor adapted in place and
    capped at _JAC_MAX_FACTOR (a difference from SciPy; see the module docstring).

    Returns (evaluations, ok); ok is False when an evaluation was not finite."""
    n = y.shape[0]
    cnt = 0
    for i in range(n):
        ytmp[i] = y[i]
    for j in range(n):
        fs = 1.0 if f[j] >= 0.0 else -1.0
        ysc = fs * max(threshold, abs(y[j]))
        h = (y[j] + factor[j] * ysc) - y[j]
        while h == 0.0:
            factor[j] *= 10.0
            h = (y[j] + factor[j] * ysc) - y[j]
        ytmp[j] = y[j] + h
        _f(t, bm, ytmp, z, p, ext, s, g, fc)
        cnt += 1
        if not _finite(fc):
            ytmp[j] = y[j]
            return cnt, False
        mi, md = _bdf_argmax_abs_diff(fc, f)
        sc = max(abs(f[mi]), abs(fc[mi]))
        use2 = False
        nf = min(10.0 * factor[j], _JAC_MAX_FACTOR)
        if md < _JAC_DIFF_REJECT * sc and nf > factor[j]:
            hn = (y[j] + nf * ysc) - y[j]
            ytmp[j] = y[j] + hn
            _f(t, bm, ytmp, z, p, ext, s, g, fc2)
            cnt += 1
            if not _finite(fc2):
                ytmp[j] = y[j]
                return cnt, False
            mi2, md2 = _bdf_argmax_abs_diff(fc2, f)
            sc2 = max(abs(f[mi2]), abs(fc2[mi2]))
            if md * sc2 < md2 * sc:
                factor[j] = nf
                h = hn
                md = md2
                sc = sc2
                use2 = True
        ytmp[j] = y[j]
        if use2:
            for i in range(n):
                J[i, j] = (fc2[i] - f[i]) / h
        else:
            for i in range(n):
                J[i, j] = (fc[i] - f[i]) / h
        if md < _JAC_DIFF_SMALL * sc:
            factor[j] *= 10.0
        elif md > _JAC_DIFF_BIG * sc:
            factor[j] *= 0.1
        if factor[j] < _JAC_MIN_FACTOR:
            factor[j] = _JAC_MIN_FACTOR
        elif factor[j] > _JAC_MAX_FACTOR:
            factor[j] = _JAC_MAX_FACTOR
    return cnt, True


@njit
def _bdf_newton(t_new, bm, y_pred, c, psi, A, piv, scale, tol, z, p, ext, s, g, y, d, fk, dy):
    """SciPy's solve_bdf_system: simplified Newton with the factored I - c J, at most
    _BDF_NEWTON_ITER_LIMIT iterations (SciPy: 4) with SciPy's rate test for that limit.

    y, d receive the iterate and its correction. Returns (code, iterations = evaluations):
    code 1 converged, 0 not converged, -1 a non-finite derivative at an iterate (the caller treats
    it as not converged: a smaller step, as SciPy does)."""
    n = y_pred.shape[0]
    for i in range(n):
        y[i] = y_pred[i]
        d[i] = 0.0
    dy_norm_old = 0.0
    have_old = False
    k = 0
    for k in range(_BDF_NEWTON_ITER_LIMIT):
        _f(t_new, bm, y, z, p, ext, s, g, fk)
        if not _finite(fk):
            return -1, k + 1
        for i in range(n):
            dy[i] = c * fk[i] - psi[i] - d[i]
        _bdf_lu_solve(A, piv, dy)
        dy_norm = _rms(dy, scale)
        rate = 0.0
        if have_old:
            rate = dy_norm / dy_norm_old
            if rate >= 1.0 or rate ** (_BDF_NEWTON_ITER_LIMIT - k) / (1.0 - rate) * dy_norm > tol:
                return 0, k + 1
        for i in range(n):
            y[i] += dy[i]
            d[i] += dy[i]
        if dy_norm == 0.0 or (have_old and rate / (1.0 - rate) * dy_norm < tol):
            return 1, k + 1
        dy_norm_old = dy_norm
        have_old = True
    return 0, k + 1


@njit
def _bdf_order_factor(norm, q):
    """norm ** (-1 / q) with SciPy's conventions (0 -> inf, inf -> 0)."""
    if norm == 0.0:
        return np.inf
    if norm == np.inf:
        return 0.0
    return norm ** (-1.0 / q)


@njit(nogil=True)
def integrate_bdf(x0, z, p, ext, seg_t, seg_due, due_table, t_grid, X, Z, rtol, atol, max_step, max_rhs, info,
                  y_last, ctl, guard):
    """SciPy-BDF (variable-order NDF 1-5) over the segments [seg_t[i], seg_t[i+1]].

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
    f = np.empty(n)
    fk = np.empty(n)
    fc = np.empty(n)
    fc2 = np.empty(n)
    ytmp = np.empty(n)
    y_pred = np.empty(n)
    y_new = np.empty(n)
    psi = np.empty(n)
    d = np.empty(n)
    dy = np.empty(n)
    scale = np.empty(n)
    D = np.zeros((8, n))
    W = np.empty((6, n))
    R = np.empty((6, 6))
    U = np.empty((6, 6))
    RU = np.empty((6, 6))
    J = np.empty((n, n))
    Jn = np.empty((n, n))
    A = np.empty((n, n))
    piv = np.zeros(n, dtype=np.int64)
    jfac = np.empty(n)
    have_jac = False
    newton_tol = max(10.0 * _BDF_EPS / rtol, min(0.03, rtol ** 0.5))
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
        # -------------------------------------------------- a fresh solver on [a, b]
        interval = abs(b - a)
        h_abs = _initial_step(t, bm, y, f, z, p, ext, s, g, ytmp, fk, scale, rtol, atol, interval, max_step, 1)
        n_rhs += 1
        if not math.isfinite(h_abs):
            return _stop(info, filled, t, n_rhs, 3)
        if not (KEEP_JACOBIAN and have_jac):
            for i in range(n):
                jfac[i] = math.sqrt(_BDF_EPS)
            cnt, ok = _bdf_jac(t, bm, y, f, z, p, ext, s, g, atol, jfac, J, ytmp, fc, fc2)
            n_rhs += cnt
            if not ok:
                return _stop(info, filled, t, n_rhs, 3)
            have_jac = True
        for i in range(n):
            D[0, i] = y[i]
            D[1, i] = f[i] * h_abs
        order = 1
        n_equal_steps = 0
        lu_ok = False
        while t != b:
            # ---------------------------------------------- one step of SciPy's BDF._step_impl
            min_step = 10.0 * abs(np.nextafter(t, np.inf) - t)
            if h_abs > max_step:
                _bdf_change_D(D, order, max_step / h_abs, R, U, RU, W)
                h_abs = max_step
                n_equal_steps = 0
                lu_ok = False
            elif h_abs < min_step:
                _bdf_change_D(D, order, min_step / h_abs, R, U, RU, W)
                h_abs = min_step
                n_equal_steps = 0
                lu_ok = False
            current_jac = False
            nonfinite = False
            accepted = False
            t_new = t
            n_iter = 1
            error_norm = 0.0
            while not accepted:
                if not (h_abs >= min_step):
                    # halved down to nothing: because the derivative was not finite ahead (status 3)?
                    return _stop(info, filled, t, n_rhs, 3 if nonfinite else 1)
                if n_rhs > max_rhs:
                    return _stop(info, filled, t, n_rhs, 4)
                t_new = t + h_abs
                if t_new - b > 0.0:
                    t_new = b
                    _bdf_change_D(D, order, abs(t_new - t) / h_abs, R, U, RU, W)
                    n_equal_steps = 0
                    lu_ok = False
                h = t_new - t
                h_abs = abs(h)
                for i in range(n):
                    acc = D[0, i]
                    for k in range(1, order + 1):
                        acc += D[k, i]
                    y_pred[i] = acc
                    scale[i] = atol + rtol * abs(acc)
                for i in range(n):
                    acc = 0.0
                    for k in range(1, order + 1):
                        acc += D[k, i] * _BDF_GAMMA[k]
                    psi[i] = acc / _BDF_ALPHA[order]
                c = h / _BDF_ALPHA[order]
                converged = False
                while not converged:
                    if not lu_ok:
                        for i in range(n):
                            for j in range(n):
                                A[i, j] = -c * J[i, j]
                            A[i, i] += 1.0
                        _bdf_lu(A, piv)
                        lu_ok = True
                    code, n_iter = _bdf_newton(t_new, bm, y_pred, c, psi, A, piv, scale, newton_tol,
                                               z, p, ext, s, g, y_new, d, fk, dy)
                    n_rhs += n_iter
                    # a non-finite derivative at a Newton iterate is a failed iteration, not the end of
                    # the run: SciPy's norms turn NaN there and it reduces the step the same way
                    converged = code == 1
                    if code == -1:
                        nonfinite = True
                    if not converged:
                        if current_jac:
                            break
                        # a fresh Jacobian at the predictor, as SciPy; where the derivative is not
                        # finite there (an extrapolation past the domain), the old Jacobian is kept
                        # and the step halved: SciPy would factor a NaN matrix and fail later
                        current_jac = True
                        _f(t_new, bm, y_pred, z, p, ext, s, g, fk)
                        n_rhs += 1
                        if not _finite(fk):
                            nonfinite = True
                            break
                        cnt, ok = _bdf_jac(t_new, bm, y_pred, fk, z, p, ext, s, g, atol, jfac, Jn, ytmp, fc, fc2)
                        n_rhs += cnt
                        if not ok:
                            nonfinite = True
                            break
                        for i in range(n):
                            f[i] = fk[i]
                            for j in range(n):
                                J[i, j] = Jn[i, j]
                        lu_ok = False
                if not converged:
                    h_abs *= 0.5
                    _bdf_change_D(D, order, 0.5, R, U, RU, W)
                    n_equal_steps = 0
                    lu_ok = False
                    continue
                for i in range(n):
                    scale[i] = atol + rtol * abs(y_new[i])
                error_norm = _bdf_scaled_rms(_BDF_ERROR_CONST[order], d, scale)
                if error_norm > 1.0:
                    safety = 0.9 * (2 * _BDF_NEWTON_MAXITER + 1) / (2 * _BDF_NEWTON_MAXITER + n_iter)
                    factor = max(_BDF_MIN_FACTOR, safety * error_norm ** (-1.0 / (order + 1)))
                    h_abs *= factor
                    _bdf_change_D(D, order, factor, R, U, RU, W)
                    n_equal_steps = 0
                else:
                    accepted = True
            if not _finite(y_new):
                for i in range(n):
                    y_last[i] = y_new[i]
                return _stop(info, filled, t_new, n_rhs, 2)
            safety = 0.9 * (2 * _BDF_NEWTON_MAXITER + 1) / (2 * _BDF_NEWTON_MAXITER + n_iter)
            n_equal_steps += 1
            t = t_new
            for i in range(n):
                y[i] = y_new[i]
            # differences: D^{j+1} y_n = D^j y_n - D^j y_{n-1}, d = D^{k+1} y_n
            for i in range(n):
                D[order + 2, i] = d[i] - D[order + 1, i]
                D[order + 1, i] = d[i]
            for k in range(order, -1, -1):
                for i in range(n):
                    D[k, i] += D[k + 1, i]
            if n_equal_steps >= order + 1:
                if order > 1:
                    em = _bdf_scaled_rms(_BDF_ERROR_CONST[order - 1], D[order], scale)
                else:
                    em = np.inf
                if order < 5:
                    ep = _bdf_scaled_rms(_BDF_ERROR_CONST[order + 1], D[order + 2], scale)
                else:
                    ep = np.inf
                fm = _bdf_order_factor(em, order)
                f0 = _bdf_order_factor(error_norm, order + 1)
                fp = _bdf_order_factor(ep, order + 2)
                best = fm
                delta = -1
                if f0 > best:
                    best = f0
                    delta = 0
                if fp > best:
                    best = fp
                    delta = 1
                order += delta
                factor = min(_BDF_MAX_FACTOR, safety * best)
                h_abs *= factor
                _bdf_change_D(D, order, factor, R, U, RU, W)
                n_equal_steps = 0
                lu_ok = False
            # ---------------------------------------------- dense output (BdfDenseOutput)
            hi = filled
            while hi < n_out and t_grid[hi] <= t + 1e-12:
                hi += 1
            for gi in range(filled, hi):
                tg = t_grid[gi]
                for i in range(n):
                    X[gi, i] = D[0, i]
                pk = 1.0
                for k in range(order):
                    pk *= (tg - (t - h_abs * k)) / (h_abs * (1 + k))
                    for i in range(n):
                        X[gi, i] += D[k + 1, i] * pk
                for i in range(z.shape[0]):
                    Z[gi, i] = z[i]
            filled = hi
            info[0] = filled
            info[1] = t
            info[2] = n_rhs
            code = _guard(y, ctl, guard, y_last)
            if code != 0:
                return _stop(info, filled, t, n_rhs, code)
    return _finish(filled, t, n_rhs, y, z, X, Z, info)
'''


def bdf_source(*, keep_jacobian: bool = True) -> str:
    """The compiled BDF integrator's source, to append to a fused module after ``_INTEGRATOR``.

    ``keep_jacobian=False`` rebuilds the Jacobian at every segment start, as a fresh SciPy
    ``BDF`` would (then the step sequence is SciPy's up to rounding; see the module docstring)."""
    if keep_jacobian:
        return BDF_INTEGRATOR
    return BDF_INTEGRATOR.replace("\nKEEP_JACOBIAN = True\n", "\nKEEP_JACOBIAN = False\n", 1)
