"""A compiled Rosenbrock-W integrator (ROS34PW2) for stiff sampled loops (docs/stiff.md).

Hardware-like loops (position servos on the light end links, sampled sensors and controller at
10 Hz) have a real eigenvalue near −676 1/s and lightly damped joint modes that every
zero-order-hold jump excites. Dormand–Prince is held near its stability limit there
(h |λ| ≲ 3.3), and the BDF of :mod:`uwsnake.sim.stiff` restarts at order 1 at every sample
instant. A one-step, linearly implicit, L-stable method restarts for free, and a W-method keeps
its order with *any* matrix in place of the Jacobian, so the Jacobian can be kept across steps
and across sample instants (a jump of the held command changes ``f`` but hardly ``∂f/∂x``).

:data:`ROS_INTEGRATOR` is Python source appended to a fused module after
:mod:`uwsnake.sim.fuse`'s ``_INTEGRATOR`` and :mod:`uwsnake.sim.stiff`'s ``BDF_INTEGRATOR``
(it uses ``_f``, ``_start``, ``_stop``, ``_guard``, ``_finish``, ``_segment_open``,
``_initial_step``, ``_finite``, ``_rms`` of the first and ``_bdf_jac``, ``_bdf_lu``,
``_bdf_lu_solve`` of the second); it defines

``integrate_ros(x0, z, p, ext, seg_t, seg_due, due_table, t_grid, X, Z, rtol, atol, max_step,
max_rhs, info, y_last, ctl, guard)``

with the contract of the other compiled integrators: segments ``[seg_t[i], seg_t[i+1]]``, the
discrete updates of row ``seg_due[i]`` of ``due_table`` at segment starts that are sample
instants, time clamped to ``nextafter(b, -inf)`` inside a segment, the output grid filled as
steps pass grid points, ``info = [filled, t reached, n_rhs, status]``, status 0 ok, 1 step too
small, 2 non-finite state (``y_last`` holds it), 3 non-finite derivative (any evaluation,
Jacobian columns included), 4 more than ``max_rhs`` evaluations, 5 stop requested through
``ctl``, 6 a guarded quantity out of its range.

The method (Rang & Angermann 2005, BIT 45, "New Rosenbrock W-methods of order 3 for partial
differential algebraic equations of index 1"): 4 stages, order 3 for an arbitrary matrix ``W``
(a W-method), an embedded solution of order 2 for the error estimate, L-stable and stiffly
accurate. In the transformed form of Hairer & Wanner (1996, Sect. IV.7, (7.4)) each stage is

    (I/(h γ) − J) u_i = f(t + α_i h, y + Σ_j a_ij u_j) + Σ_j (c_ij / h) u_j + γ_i h f_t,
    y_1 = y + Σ m_i u_i,   error = Σ (m_i − m̂_i) u_i,

one LU factorisation of ``I/(hγ) − J`` per step size, four evaluations per step (three stages
and the derivative at the step end, which is the next step's first stage and the slope of the
cubic Hermite dense output). ``J`` and ``f_t`` are forward differences of the fused right-hand
side (``_bdf_jac``: SciPy's ``num_jac`` with its adaptive per-column step; ``f_t`` one more
evaluation), every evaluation counted in ``n_rhs``.

Jacobian strategy (the constants ``ROS_*`` of the generated module): the Jacobian is built at
the first step and kept, across steps and across segments, until it is ``ROS_JAC_AGE`` s of
simulated time old, or a step is rejected twice in a row with a Jacobian that is not fresh
(then it is rebuilt at the current point before the retry). A rejection with a fresh Jacobian
only shrinks the step. Step control: the standard controller for an order-2 error estimate,
``h_new = h min(ROS_FAC_MAX, max(ROS_FAC_MIN, 0.9 err^(−1/3)))``, not growing after a
rejection; a restart at a segment boundary starts from the step proposed before the boundary
(at most half the segment), the first segment from SciPy's initial-step selection.
"""

from __future__ import annotations

import numpy as np

__all__ = ["ROS_INTEGRATOR", "ros_source", "ros_carry_size", "ROS_CARRY_BASE", "ROS_GAMMA", "ROS_ALPHA", "ROS_GAMMA_MATRIX", "ROS_B", "ROS_BHAT",
           "ROS_A", "ROS_C", "ROS_M", "ROS_E", "ROS_CI", "ROS_GI"]

# ROS34PW2 (Rang & Angermann 2005, Table 4.1): alpha_ij, gamma_ij, b_i, b^_i in the form
# (I - h gamma J) k_i = h f(t + alpha_i h, y + sum alpha_ij k_j) + h J sum gamma_ij k_j + gamma_i h^2 f_t
ROS_GAMMA = 4.3586652150845900e-01
ROS_ALPHA = np.array([
    [0.0, 0.0, 0.0, 0.0],
    [8.7173304301691801e-01, 0.0, 0.0, 0.0],
    [8.4457060015369423e-01, -1.1299064236484185e-01, 0.0, 0.0],
    [0.0, 0.0, 1.0, 0.0]])
ROS_GAMMA_MATRIX = np.array([
    [ROS_GAMMA, 0.0, 0.0, 0.0],
    [-8.7173304301691801e-01, ROS_GAMMA, 0.0, 0.0],
    [-9.0338057013044082e-01, 5.4180672388095326e-02, ROS_GAMMA, 0.0],
    [2.4212380706095346e-01, -1.2232505839045147e+00, 5.4526025533510214e-01, ROS_GAMMA]])
ROS_B = np.array([2.4212380706095346e-01, -1.2232505839045147e+00, 1.5452602553351020e+00, 4.3586652150845900e-01])
ROS_BHAT = np.array([3.7810903145819369e-01, -9.6042292212423178e-02, 0.5, 2.1793326075422950e-01])

# the transformed coefficients (Hairer & Wanner IV.7 (7.4)): u = Gamma k
_GINV = np.linalg.inv(ROS_GAMMA_MATRIX)
ROS_A = np.ascontiguousarray(ROS_ALPHA @ _GINV)                       # a_ij (strictly lower)
ROS_C = np.ascontiguousarray(np.diag(np.full(4, 1.0 / ROS_GAMMA)) - _GINV)   # c_ij (strictly lower)
ROS_M = np.ascontiguousarray(ROS_B @ _GINV)                            # y_1 = y + sum m_i u_i
ROS_E = np.ascontiguousarray((ROS_B - ROS_BHAT) @ _GINV)               # error = sum e_i u_i
ROS_CI = np.ascontiguousarray(ROS_ALPHA.sum(axis=1))                   # alpha_i: stage times
ROS_GI = np.ascontiguousarray(ROS_GAMMA_MATRIX.sum(axis=1))            # gamma_i: f_t weights

ROS_INTEGRATOR = '''

# ---------------------------------------------------------------------------- compiled ROS34PW2
# (uwsnake.sim.rosenbrock; uses _f, _finite, _rms, _start, _stop, _guard, _finish, _segment_open,
# _initial_step of the Dormand-Prince part and _bdf_jac, _bdf_lu, _bdf_lu_solve of the BDF part)
from uwsnake.sim.rosenbrock import ROS_GAMMA, ROS_A, ROS_C, ROS_M, ROS_E, ROS_CI, ROS_GI, ROS_CARRY_BASE
ROS_JAC_AGE = 10.0         # s of simulated time a Jacobian is kept at most
ROS_JAC_RULE = 1.0         # 1: rebuild when the marginal cost rate exceeds the average one (0: age only)
ROS_NAN_TRIES = 8          # non-finite stages in a row (each shrinking the step) before status 3
ROS_FAC_MAX = 5.0
ROS_FAC_MIN = 0.2
ROS_SAFETY = 0.9


@njit
def _ros_jac(t, bm, y, f, z, p, ext, s, g, atol, jfac, J, ft, ytmp, fc, fc2):
    """J = df/dy (forward differences, _bdf_jac) and ft = df/dt at (t, y), f = f(t, y).
    Returns (evaluations, ok)."""
    cnt, ok = _bdf_jac(t, bm, y, f, z, p, ext, s, g, atol, jfac, J, ytmp, fc, fc2)   # step factor capped there
    if not ok:
        return cnt, False
    dt = 1.4901161193847656e-08 * max(1.0, abs(t))
    tt = t + dt
    if tt >= bm:
        tt = t - dt
    _f(tt, bm, y, z, p, ext, s, g, fc)
    cnt += 1
    if not _finite(fc):
        return cnt, False
    inv = 1.0 / (tt - t)
    for i in range(y.shape[0]):
        ft[i] = (fc[i] - f[i]) * inv
    return cnt, True


@njit
def _ros_carry(info, n, jfac, ft, J, store, h, have_jac, jac_t, spent):
    """The state integrate_ros carries from call to call in info[ROS_CARRY_BASE - 4:]: [h, have_jac,
    jac_t, spent, jfac (n), ft (n), J (n x n)]. store: write it; else read it (returns h, have_jac,
    jac_t, spent)."""
    o = ROS_CARRY_BASE
    if store:
        info[4] = h
        info[5] = 1.0 if have_jac else 0.0
        info[6] = jac_t
        info[7] = spent
        for i in range(n):
            info[o + i] = jfac[i]
            info[o + n + i] = ft[i]
            for j in range(n):
                info[o + 2 * n + i * n + j] = J[i, j]
        return h, have_jac, jac_t, spent
    if info[5] != 0.0:
        for i in range(n):
            jfac[i] = info[o + i]
            ft[i] = info[o + n + i]
            for j in range(n):
                J[i, j] = info[o + 2 * n + i * n + j]
    return info[4], info[5] != 0.0, info[6], int(info[7])


@njit(nogil=True)
def integrate_ros(x0, z, p, ext, seg_t, seg_due, due_table, t_grid, X, Z, rtol, atol, max_step, max_rhs, info,
                  y_last, ctl, guard):
    """ROS34PW2 (Rosenbrock-W, order 3(2), L-stable) over the segments [seg_t[i], seg_t[i+1]].

    Same contract as integrate: discrete updates (row seg_due[i] of due_table) at segment starts
    that are sample instants; fills X, Z on t_grid; info = [filled, t reached, n_rhs, status].
    Returns the status: 0 ok, 1 step too small, 2 non-finite state, 3 non-finite derivative,
    4 too many evaluations, 5 stop requested through ctl, 6 a guarded quantity left its range.
    With info of ros_carry_size(n) entries the method's state is carried from one call to the
    next (a caller advancing period by period, uwsnake.envs): info[4:] holds the proposed step,
    the kept Jacobian, f_t, num_jac's factors and the cost rule's counters (all zero: start afresh).
    """
    n = x0.shape[0]
    n_out = t_grid.shape[0]
    s = np.empty(NS)
    g = np.empty(NG)
    y = x0.copy()
    y_new = np.empty(n)
    f = np.empty(n)
    f_new = np.empty(n)
    ft = np.zeros(n)
    fc = np.empty(n)
    fc2 = np.empty(n)
    ytmp = np.empty(n)
    scale = np.empty(n)
    U = np.empty((4, n))
    J = np.empty((n, n))
    W = np.empty((n, n))
    piv = np.zeros(n, dtype=np.int64)
    jfac = np.empty(n)
    for i in range(n):
        jfac[i] = 1.4901161193847656e-08
    have_jac = False
    jac_t = 0.0
    spent = 0
    lu_h = -1.0
    n_rhs = 0
    filled = 1
    t = seg_t[0]
    h_carry = 0.0
    carry = info.shape[0] == ROS_CARRY_BASE + n * (n + 2)
    if carry:
        h_carry, have_jac, jac_t, spent = _ros_carry(info, n, jfac, ft, J, False, 0.0, False, 0.0, 0)
    h_out = h_carry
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
        if h_carry > 0.0:             # at most half the segment; carried in by the caller: the whole segment
            h_abs = min(h_carry, (1.0 if carry and seg == 0 else 0.5) * abs(b - a))
        else:
            h_abs = _initial_step(t, bm, y, f, z, p, ext, s, g, ytmp, f_new, scale, rtol, atol, abs(b - a),
                                  max_step, 2)
            n_rhs += 1
        if not math.isfinite(h_abs):
            return _stop(info, filled, t, n_rhs, 3)
        while t != b:
            min_step = 10.0 * abs(np.nextafter(t, np.inf) - t)
            if h_abs > max_step:
                h_abs = max_step
            elif h_abs < min_step:
                h_abs = min_step
            rejected = 0
            nan_tries = 0
            accepted = False
            t_new = t
            h = 0.0
            clipped = False
            while not accepted:
                if not (h_abs >= min_step):
                    return _stop(info, filled, t, n_rhs, 1)
                if n_rhs > max_rhs:
                    return _stop(info, filled, t, n_rhs, 4)
                # the evaluations per simulated second at the proposed step against their mean since
                # the Jacobian was built (its own cost included): when the first exceeds the second, a
                # new Jacobian is cheaper in the long run than small steps with the old one
                costly = ROS_JAC_RULE != 0.0 and t > jac_t and 4.0 * (t - jac_t) > spent * h_abs
                if not have_jac or costly or (t - jac_t > ROS_JAC_AGE) or (rejected >= 2 and jac_t != t):
                    cnt, ok = _ros_jac(t, bm, y, f, z, p, ext, s, g, atol, jfac, J, ft, ytmp, fc, fc2)
                    n_rhs += cnt
                    if not ok:
                        return _stop(info, filled, t, n_rhs, 3)
                    have_jac = True
                    jac_t = t
                    spent = cnt
                    lu_h = -1.0
                t_new = t + h_abs
                clipped = False
                if t_new - b > 0.0:
                    t_new = b
                    h_carry = h_abs
                    clipped = True
                h = t_new - t
                h_abs = abs(h)
                if h != lu_h:
                    d = 1.0 / (h * ROS_GAMMA)
                    for i in range(n):
                        for j in range(n):
                            W[i, j] = -J[i, j]
                        W[i, i] += d
                    _bdf_lu(W, piv)
                    lu_h = h
                for st in range(4):
                    if st == 0:
                        for i in range(n):
                            fc[i] = f[i]
                    else:
                        for i in range(n):
                            acc = y[i]
                            for j in range(st):
                                acc += ROS_A[st, j] * U[j, i]
                            ytmp[i] = acc
                        _f(t + ROS_CI[st] * h, bm, ytmp, z, p, ext, s, g, fc)
                    gh = ROS_GI[st] * h
                    for i in range(n):
                        acc = fc[i] + gh * ft[i]
                        for j in range(st):
                            acc += (ROS_C[st, j] / h) * U[j, i]
                        U[st, i] = acc
                    _bdf_lu_solve(W, piv, U[st])
                n_rhs += 3
                spent += 3
                acc2 = 0.0
                for i in range(n):
                    yn = y[i]
                    e = 0.0
                    for j in range(4):
                        yn += ROS_M[j] * U[j, i]
                        e += ROS_E[j] * U[j, i]
                    y_new[i] = yn
                    sc = atol + max(abs(y[i]), abs(yn)) * rtol
                    q = e / sc
                    acc2 += q * q
                error_norm = math.sqrt(acc2 / n)
                if not math.isfinite(error_norm):
                    # a stage left the model's domain: a rejected step (a smaller one, with a fresh
                    # Jacobian), as the compiled BDF treats a non-finite Newton iterate
                    nan_tries += 1
                    if nan_tries > ROS_NAN_TRIES:
                        return _stop(info, filled, t, n_rhs, 3)
                    rejected += 1
                    h_abs *= ROS_FAC_MIN
                    if jac_t != t:
                        jac_t = -np.inf
                    continue
                nan_tries = 0
                if error_norm <= 1.0:
                    if error_norm == 0.0:
                        factor = ROS_FAC_MAX
                    else:
                        factor = min(ROS_FAC_MAX, ROS_SAFETY * error_norm ** (-1.0 / 3.0))
                    if rejected > 0:
                        factor = min(1.0, factor)
                    accepted = True
                else:
                    factor = max(ROS_FAC_MIN, ROS_SAFETY * error_norm ** (-1.0 / 3.0))
                    rejected += 1
                h_abs *= factor
            if not _finite(y_new):
                for i in range(n):
                    y_last[i] = y_new[i]
                return _stop(info, filled, t_new, n_rhs, 2)
            h_out = h_carry if clipped else h_abs     # the proposal for a step after this one
            _f(t_new, bm, y_new, z, p, ext, s, g, f_new)
            n_rhs += 1
            spent += 1
            if not _finite(f_new):
                return _stop(info, filled, t, n_rhs, 3)
            hi = filled
            while hi < n_out and t_grid[hi] <= t_new + 1e-12:
                hi += 1
            for gi in range(filled, hi):
                th = (t_grid[gi] - t) / h
                if th >= 1.0:
                    for i in range(n):
                        X[gi, i] = y_new[i]
                else:
                    t2 = th * th
                    t3 = t2 * th
                    h00 = 2.0 * t3 - 3.0 * t2 + 1.0
                    h10 = (t3 - 2.0 * t2 + th) * h
                    h01 = 3.0 * t2 - 2.0 * t3
                    h11 = (t3 - t2) * h
                    for i in range(n):
                        X[gi, i] = h00 * y[i] + h10 * f[i] + h01 * y_new[i] + h11 * f_new[i]
                for i in range(z.shape[0]):
                    Z[gi, i] = z[i]
            filled = hi
            for i in range(n):
                y[i] = y_new[i]
                f[i] = f_new[i]
            t = t_new
            info[0] = filled
            info[1] = t
            info[2] = n_rhs
            code = _guard(y, ctl, guard, y_last)
            if code != 0:
                return _stop(info, filled, t, n_rhs, code)
    if carry:
        _ros_carry(info, n, jfac, ft, J, True, h_out, have_jac, jac_t, spent)
    return _finish(filled, t, n_rhs, y, z, X, Z, info)
'''


#: info[4:8] of a carried state are [h, have_jac, jac_t, spent]; then jfac (n), f_t (n), J (n x n)
ROS_CARRY_BASE = 8


def ros_carry_size(n: int) -> int:
    """The length of an ``info`` array with which ``integrate_ros`` carries its state (step, Jacobian,
    f_t, difference factors, cost counters) from one call to the next, for a loop of ``n`` states."""
    return ROS_CARRY_BASE + n * (n + 2)


def ros_source(**constants) -> str:
    """The compiled ROS34PW2 integrator's source, to append to a fused module after the BDF's.

    ``constants`` override the module constants of the Jacobian and step strategy (``jac_age``,
    ``fac_max``, ``fac_min``, ``safety`` for ``ROS_JAC_AGE`` ...), for experiments and tests."""
    src = ROS_INTEGRATOR
    for key, value in constants.items():
        name = "ROS_" + key.upper()
        idx = src.find(f"\n{name} = ")
        if idx < 0:
            raise ValueError(f"ros_source: unknown constant {key!r}; allowed: jac_age, jac_rule, nan_tries, fac_max, fac_min, safety")
        end = src.find("\n", idx + 1)
        src = src[:idx] + f"\n{name} = {float(value)!r}" + src[end:]
    return src
