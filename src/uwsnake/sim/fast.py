"""Optional compiled backend for the standard joint-control loop (needs numba).

The loop ``SinusoidalGait`` (with a piecewise-constant :class:`~uwsnake.gaits.OffsetSchedule`)
+ :class:`~uwsnake.control.joint.FeedbackLinearizingJointController` + :class:`ComplexModel` or
:class:`ControlOrientedModel` is what most studies of Chapter 2 simulate. :func:`simulate_fast`
integrates exactly that loop with numba-compiled kernels and returns the same
:class:`~uwsnake.sim.simulate.Result` as :func:`~uwsnake.sim.simulate.simulate`; :func:`supports`
tells whether a loop is that loop. The NumPy blocks stay the reference; this module is a
second implementation of the same equations, checked against them in ``tests/sim/test_fast.py``.

Right-hand sides (closed loop, gait + controller + plant in one function)
------------------------------------------------------------------------
* Complex model (2.18) with the drag (2.13) (linear / quadratic terms and the fluid torques
  (2.16) switched by :class:`~uwsnake.models.hydrodynamics.FluidModel`), under (2.46) + (2.47).
  The controller makes ``D θ̈ = −ū`` exactly (``φ = −Dθ``), and premultiplying (2.18a),
  ``M θ̈ = F − Dᵀu``, by ``eᵀ`` removes the torques (``D e = 0``): ``eᵀ M θ̈ = eᵀ F``. The two
  conditions fix θ̈ uniquely (M is positive definite), so

  ``θ̈ = −D̄ ū + e α``,  ``α = (eᵀF + (M e)ᵀ D̄ ū) / (eᵀ M e)``,

  which is (2.46) substituted into (2.18a) without any linear solve. Only the row sums of
  ``M = J I + m l² V∘cos(θ_i − θ_j)`` and the sum of F are needed; both are formed with the
  ``S V C`` products of (2.18), O(N²) per call.
* Control-oriented model (2.33) with the current (2.20) under (2.45) + (2.47): the
  controller cancels (2.33e) exactly, so ``v̇_φ = ū`` and the other rows are (2.33a–d, f–h).

Both substitutions require the controller to act on the plant it is wired to (same
parameters, current and fluid model); :func:`supports` checks that.

Integrator
----------
Dormand–Prince 5(4) with the tableau, error estimate, error norm (RMS of
``err / (atol + rtol max(|y|, |y_new|))``), step-size control (safety 0.9, factors in
[0.2, 10], no growth right after a rejection), initial-step heuristic, minimum step
(10 ulp of t) and free 4th-order dense output (the ``P`` matrix) of SciPy's ``RK45``, i.e. the
same step sequence as the reference path up to floating-point rounding. Like
:func:`~uwsnake.sim.simulate.simulate` it restarts at every breakpoint of the loop (the offset
switches) and fills the uniform output grid from the dense output of each accepted step.

One deliberate difference: on each solver segment ``[a, b]`` the offset φ0 is held at its
value on ``[a, b)``. The reference evaluates ``OffsetSchedule(t)``, which is right-continuous,
so the last stage of the step that ends at ``b`` sees the *next* segment's offset; the error
control absorbs that at the level of the tolerances. Both integrate the same ODE; they
differ by O(rtol) around switches.

Failures end the run as in ``simulate``: a non-finite state after an accepted step, a
step size below 10 ulp of t, or a non-finite derivative where a segment starts give
``status = "failed"`` and a message with the time.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.integrate import RK45

from ..control.joint import FeedbackLinearizingJointController, JointGains
from ..gaits import OffsetSchedule, SinusoidalGait
from ..models.complex import ComplexModel
from ..models.control_oriented import ControlOrientedModel
from ..models.hydrodynamics import FluidModel
from .blocks import ClosedLoop
from .simulate import Result, SolverOptions, _bad, _too_many

try:  # numba is optional: without it the module imports, supports() is False
    from numba import njit
    NUMBA_AVAILABLE = True
except ImportError:  # pragma: no cover - exercised only without numba
    NUMBA_AVAILABLE = False

    def njit(*args, **kwargs):
        if args and callable(args[0]):
            return args[0]
        return lambda f: f

__all__ = ["NUMBA_AVAILABLE", "supports", "unsupported_reason", "simulate_fast",
           "STATUS_OK", "STATUS_STEP_TOO_SMALL", "STATUS_NONFINITE_STATE", "STATUS_NONFINITE_RHS",
           "STATUS_TOO_MANY_EVALUATIONS"]

#: Kernel status codes.
STATUS_OK = 0
STATUS_STEP_TOO_SMALL = 1
STATUS_NONFINITE_STATE = 2
STATUS_NONFINITE_RHS = 3
STATUS_TOO_MANY_EVALUATIONS = 4

_KIND_COMPLEX = 0
_KIND_CONTROL_ORIENTED = 1

# Dormand–Prince 5(4) as in SciPy's RK45 (same arrays, so the same rounding of the coefficients).
_C = np.ascontiguousarray(RK45.C, dtype=np.float64)
_A = np.ascontiguousarray(RK45.A, dtype=np.float64)
_B = np.ascontiguousarray(RK45.B, dtype=np.float64)
_E = np.ascontiguousarray(RK45.E, dtype=np.float64)
_P = np.ascontiguousarray(RK45.P, dtype=np.float64)
_SAFETY = 0.9
_MIN_FACTOR = 0.2
_MAX_FACTOR = 10.0
_ERROR_EXPONENT = -1.0 / (RK45.error_estimator_order + 1)
_INIT_EXPONENT = 1.0 / (RK45.error_estimator_order + 1)
_TOO_SMALL_STEP = "Required step size is less than spacing between numbers."

# Layout of the scalar parameter vector ``par``.
# common:            0 kp, 1 kd, 2 omega, 3 V_x, 4 V_y
# complex:           5 m l², 6 J, 7 c_t, 8 c_n, 9 c_θ1, 10 c_θ2, 11 linear, 12 quadratic,
#                    13 torque (flags 1.0 / 0.0), 14 N m
# control-oriented:  5 m, 6 c_t, 7 c_n, 8 c_p, 9 λ1, 10 λ2
_N_PAR = 15


# ============================================================================ kernels
@njit(cache=True, error_model="numpy")
def _rhs_complex(t, y, phi0, par, V, lK, Dbar, amp, phase, work, out):  # pragma: no cover - compiled
    """Closed-loop derivative of the complex model: (2.13), (2.16), (2.18) under (2.46) + (2.47)."""
    n = V.shape[0]
    k = n - 1
    kp = par[0]
    kd = par[1]
    w = par[2]
    vcx = par[3]
    vcy = par[4]
    ml2 = par[5]
    J = par[6]
    c_t = par[7]
    c_n = par[8]
    c_th1 = par[9]
    c_th2 = par[10]
    lin = par[11] != 0.0
    quad = par[12] != 0.0
    torque = par[13] != 0.0
    m_tot = par[14]
    s = work[0]
    c = work[1]
    sd = work[2]
    cd = work[3]
    sq = work[4]
    cq = work[5]
    fx = work[6]
    fy = work[7]
    r = work[8]
    wv = work[9]
    ub = work[10]
    for i in range(n):
        si = math.sin(y[i])
        ci = math.cos(y[i])
        d = y[n + 2 + i]
        s[i] = si
        c[i] = ci
        sd[i] = si * d
        cd[i] = ci * d
        sq[i] = si * d * d
        cq[i] = ci * d * d
    pdx = y[2 * n + 2]
    pdy = y[2 * n + 3]
    # Link velocities (2.6) relative to the current, drag (2.13) in the link frames, back to inertial.
    sum_fx = 0.0
    sum_fy = 0.0
    for i in range(n):
        ax = 0.0
        ay = 0.0
        for j in range(n):
            lkji = lK[j, i]
            ax += lkji * sd[j]
            ay += lkji * cd[j]
        vx = ax + pdx - vcx
        vy = -ay + pdy - vcy
        si = s[i]
        ci = c[i]
        vt = ci * vx + si * vy
        vn = ci * vy - si * vx
        ft = 0.0
        fn = 0.0
        if lin:
            ft -= c_t * vt
            fn -= c_n * vn
        if quad:
            ft -= c_t * vt * abs(vt)
            fn -= c_n * vn * abs(vn)
        fxi = ci * ft - si * fn
        fyi = si * ft + ci * fn
        fx[i] = fxi
        fy[i] = fyi
        sum_fx += fxi
        sum_fy += fyi
    # Row sums of M_θ and the sum of F = −W_θ θ̇² + τ_R + l S K f_x − l C K f_y.
    sum_F = 0.0
    sum_r = 0.0
    for i in range(n):
        vc = 0.0
        vs = 0.0
        vcq = 0.0
        vsq = 0.0
        kx = 0.0
        ky = 0.0
        for j in range(n):
            vij = V[i, j]
            vc += vij * c[j]
            vs += vij * s[j]
            vcq += vij * cq[j]
            vsq += vij * sq[j]
            lkij = lK[i, j]
            kx += lkij * fx[j]
            ky += lkij * fy[j]
        si = s[i]
        ci = c[i]
        ri = J + ml2 * (ci * vc + si * vs)
        r[i] = ri
        sum_r += ri
        Fi = -ml2 * (si * vcq - ci * vsq) + si * kx - ci * ky
        if torque:
            d = y[n + 2 + i]
            Fi += -c_th1 * d - c_th2 * d * abs(d)
        sum_F += Fi
    # ū of (2.47) with the gait (1.3), (2.49); φ_i = θ_{i+1} − θ_i.
    for i in range(k):
        arg = w * t + phase[i]
        sn = amp[i] * math.sin(arg)
        phi = y[i + 1] - y[i]
        dphi = y[n + 3 + i] - y[n + 2 + i]
        ub[i] = -(w * w) * sn - kd * (dphi - amp[i] * w * math.cos(arg)) - kp * (phi - (sn + phi0))
    # θ̈ = −D̄ū + e α,  α = (eᵀF + rᵀD̄ū) / eᵀr.
    rw = 0.0
    for i in range(n):
        acc = 0.0
        for j in range(k):
            acc += Dbar[i, j] * ub[j]
        wv[i] = acc
        rw += r[i] * acc
    alpha = (sum_F + rw) / sum_r
    for i in range(n + 2):
        out[i] = y[n + 2 + i]
    for i in range(n):
        out[n + 2 + i] = alpha - wv[i]
    out[2 * n + 2] = sum_fx / m_tot
    out[2 * n + 3] = sum_fy / m_tot


@njit(cache=True, error_model="numpy")
def _rhs_control_oriented(t, y, phi0, par, ADbar, unused1, unused2, amp, phase, work, out):  # pragma: no cover
    """Closed-loop derivative of the control-oriented model: (2.33), (2.20) under (2.45) + (2.47)."""
    k = amp.shape[0]
    n = k + 1
    kp = par[0]
    kd = par[1]
    w = par[2]
    vcx = par[3]
    vcy = par[4]
    m = par[5]
    c_t = par[6]
    c_n = par[7]
    c_p = par[8]
    lam1 = par[9]
    lam2 = par[10]
    theta = y[k]
    v_theta = y[2 * k + 3]
    v_t = y[2 * k + 4]
    v_n = y[2 * k + 5]
    c = math.cos(theta)
    s = math.sin(theta)
    vt_rel = v_t - (c * vcx + s * vcy)                 # (2.20)
    vn_rel = v_n - (-s * vcx + c * vcy)
    sum_phi = 0.0
    phi_adv = 0.0
    for i in range(k):
        phi = y[i]
        sum_phi += phi
        acc = 0.0
        for j in range(k):
            acc += ADbar[i, j] * y[k + 3 + j]
        phi_adv += phi * acc
        out[i] = y[k + 3 + i]                          # (2.33a)
        arg = w * t + phase[i]
        sn = amp[i] * math.sin(arg)
        # (2.33e) under (2.45): v̇_φ = ū of (2.47)
        out[k + 3 + i] = (-(w * w) * sn - kd * (y[k + 3 + i] - amp[i] * w * math.cos(arg))
                          - kp * (phi - (sn + phi0)))
    out[k] = v_theta                                   # (2.33b)
    out[k + 1] = v_t * c - v_n * s                     # (2.33c)
    out[k + 2] = v_t * s + v_n * c                     # (2.33d)
    out[2 * k + 3] = -lam1 * v_theta + lam2 / k * vt_rel * sum_phi                        # (2.33f)
    out[2 * k + 4] = (-c_t / m * vt_rel + 2.0 * c_p / (n * m) * sum_phi * vn_rel
                      - c_p / (n * m) * phi_adv)                                          # (2.33g)
    out[2 * k + 5] = -c_n / m * vn_rel + 2.0 * c_p / (n * m) * sum_phi * vt_rel         # (2.33h)


@njit(cache=True, error_model="numpy")
def _rhs(kind, t, y, phi0, par, mat1, mat2, mat3, amp, phase, work, out):  # pragma: no cover
    if kind == 0:
        _rhs_complex(t, y, phi0, par, mat1, mat2, mat3, amp, phase, work, out)
    else:
        _rhs_control_oriented(t, y, phi0, par, mat1, mat2, mat3, amp, phase, work, out)


@njit(cache=True, error_model="numpy")
def _rms_scaled(v, scale):  # pragma: no cover
    acc = 0.0
    for i in range(v.shape[0]):
        q = v[i] / scale[i]
        acc += q * q
    return math.sqrt(acc) / math.sqrt(v.shape[0])


@njit(cache=True, error_model="numpy")
def _py_min(a, b):  # pragma: no cover
    """Python's ``min(a, b)``: a NaN in ``a`` wins, a NaN in ``b`` is ignored."""
    return b if b < a else a


@njit(cache=True, error_model="numpy")
def _py_max(a, b):  # pragma: no cover
    """Python's ``max(a, b)``."""
    return b if b > a else a


@njit(cache=True, error_model="numpy")
def _all_finite(v):  # pragma: no cover
    for i in range(v.shape[0]):
        if not math.isfinite(v[i]):
            return False
    return True


@njit(cache=True, error_model="numpy")
def _integrate(kind, y0, seg_t, seg_phi0, t_grid, X, rtol, atol, max_step,
               par, mat1, mat2, mat3, amp, phase, y_last, max_rhs):  # pragma: no cover - compiled
    """Dormand–Prince 5(4) over the segments ``[seg_t[i], seg_t[i+1]]``, SciPy-RK45 step control.

    Fills ``X[1:]`` on ``t_grid`` (``X[0]`` is the initial state) and leaves the last state
    reached in ``y_last``. Returns ``(status, filled, t_reached, n_rhs)``: ``filled`` rows of
    ``X`` are valid; ``t_reached`` is the time of the last accepted step (for failures, the
    time at which the solver stopped).
    """
    n = y0.shape[0]
    n_out = t_grid.shape[0]
    K = np.empty((7, n))
    y = y0.copy()
    y_new = np.empty(n)
    f = np.empty(n)
    ytmp = np.empty(n)
    scale = np.empty(n)
    err = np.empty(n)
    Q = np.empty((n, 4))
    work = np.zeros((12, max(n, 2)))
    n_rhs = 0
    filled = 1
    t = seg_t[0]
    for seg in range(seg_t.shape[0] - 1):
        a = seg_t[seg]
        b = seg_t[seg + 1]
        phi0 = seg_phi0[seg]
        t = a
        _rhs(kind, t, y, phi0, par, mat1, mat2, mat3, amp, phase, work, f)
        n_rhs += 1
        if not _all_finite(f):      # SciPy would get a NaN initial step and never return
            y_last[:] = y
            return 3, filled, t, n_rhs
        # Initial step: scipy.integrate._ivp.common.select_initial_step (Hairer et al. II.4).
        interval = abs(b - a)
        for i in range(n):
            scale[i] = atol + abs(y[i]) * rtol
        d0 = _rms_scaled(y, scale)
        d1 = _rms_scaled(f, scale)
        if d0 < 1e-5 or d1 < 1e-5:
            h0 = 1e-6
        else:
            h0 = 0.01 * d0 / d1
        h0 = _py_min(h0, interval)
        for i in range(n):
            ytmp[i] = y[i] + h0 * f[i]
        _rhs(kind, t + h0, ytmp, phi0, par, mat1, mat2, mat3, amp, phase, work, y_new)
        n_rhs += 1
        for i in range(n):
            err[i] = y_new[i] - f[i]
        d2 = _rms_scaled(err, scale) / h0
        if d1 <= 1e-15 and d2 <= 1e-15:
            h1 = max(1e-6, h0 * 1e-3)
        else:
            h1 = (0.01 / _py_max(d1, d2)) ** _INIT_EXPONENT
        h_abs = _py_min(_py_min(_py_min(100.0 * h0, h1), interval), max_step)
        if not math.isfinite(h_abs):
            y_last[:] = y
            return 3, filled, t, n_rhs
        while t != b:
            # scipy.integrate._ivp.rk.RungeKutta._step_impl
            min_step = 10.0 * abs(np.nextafter(t, np.inf) - t)
            if h_abs > max_step:
                h_abs = max_step
            elif h_abs < min_step:
                h_abs = min_step
            step_accepted = False
            step_rejected = False
            t_new = t
            h = 0.0
            while not step_accepted:
                if not (h_abs >= min_step):
                    y_last[:] = y
                    return 1, filled, t, n_rhs
                if n_rhs > max_rhs:
                    y_last[:] = y
                    return 4, filled, t, n_rhs
                h = h_abs
                t_new = t + h
                if t_new - b > 0.0:
                    t_new = b
                h = t_new - t
                h_abs = abs(h)
                # rk_step
                for i in range(n):
                    K[0, i] = f[i]
                for st in range(1, 6):
                    for i in range(n):
                        acc = 0.0
                        for j in range(st):
                            acc += K[j, i] * _A[st, j]
                        ytmp[i] = y[i] + acc * h
                    _rhs(kind, t + _C[st] * h, ytmp, phi0, par, mat1, mat2, mat3, amp, phase, work, K[st])
                for i in range(n):
                    acc = 0.0
                    for j in range(6):
                        acc += K[j, i] * _B[j]
                    y_new[i] = y[i] + h * acc
                _rhs(kind, t + h, y_new, phi0, par, mat1, mat2, mat3, amp, phase, work, K[6])
                n_rhs += 6
                # error norm
                acc2 = 0.0
                for i in range(n):
                    e = 0.0
                    for j in range(7):
                        e += K[j, i] * _E[j]
                    sc = atol + max(abs(y[i]), abs(y_new[i])) * rtol
                    q = e * h / sc
                    acc2 += q * q
                error_norm = math.sqrt(acc2) / math.sqrt(n)
                if not math.isfinite(error_norm):      # a non-finite derivative inside the step
                    y_last[:] = y
                    return 3, filled, t, n_rhs
                if error_norm < 1.0:
                    if error_norm == 0.0:
                        factor = _MAX_FACTOR
                    else:
                        factor = min(_MAX_FACTOR, _SAFETY * error_norm ** _ERROR_EXPONENT)
                    if step_rejected:
                        factor = min(1.0, factor)
                    h_abs *= factor
                    step_accepted = True
                else:
                    factor = _SAFETY * error_norm ** _ERROR_EXPONENT
                    if not (factor > _MIN_FACTOR):    # also NaN, as Python's max(0.2, nan)
                        factor = _MIN_FACTOR
                    h_abs *= factor
                    step_rejected = True
            if not _all_finite(y_new):
                y_last[:] = y_new
                return 2, filled, t_new, n_rhs
            # Dense output on the grid points in (t, t_new] (and within 1e-12 s past it).
            hi = filled
            while hi < n_out and t_grid[hi] <= t_new + 1e-12:
                hi += 1
            if hi > filled:
                for i in range(n):
                    for c in range(4):
                        acc = 0.0
                        for j in range(7):
                            acc += K[j, i] * _P[j, c]
                        Q[i, c] = acc
                for g in range(filled, hi):
                    x = (t_grid[g] - t) / h
                    x2 = x * x
                    x3 = x2 * x
                    x4 = x3 * x
                    for i in range(n):
                        X[g, i] = y[i] + h * (Q[i, 0] * x + Q[i, 1] * x2 + Q[i, 2] * x3 + Q[i, 3] * x4)
                filled = hi
            for i in range(n):
                y[i] = y_new[i]
                f[i] = K[6, i]
            t = t_new
    for g in range(filled, n_out):    # grid point within rounding of t_final
        for i in range(n):
            X[g, i] = y[i]
    filled = n_out
    y_last[:] = y
    return 0, filled, t, n_rhs


# ============================================================================ Python side
def unsupported_reason(loop) -> str | None:
    """Why :func:`simulate_fast` cannot run ``loop`` (``None`` when it can)."""
    if not NUMBA_AVAILABLE:
        return "numba is not installed"
    if type(loop) is not ClosedLoop:
        return f"not a ClosedLoop but {type(loop).__name__}"
    gaits = [b for b in loop.blocks if type(b) is SinusoidalGait]
    ctrls = [b for b in loop.blocks if type(b) is FeedbackLinearizingJointController]
    plants = [b for b in loop.blocks if type(b) in (ComplexModel, ControlOrientedModel)]
    if not (len(loop.blocks) == 3 and len(gaits) == len(ctrls) == len(plants) == 1):
        return ("the loop must consist of exactly one SinusoidalGait, one "
                "FeedbackLinearizingJointController and one ComplexModel or ControlOrientedModel; "
                f"got {', '.join(type(b).__name__ for b in loop.blocks)}")
    gait, ctrl, plant = gaits[0], ctrls[0], plants[0]
    if (gait.input_names, gait.output_names, gait.state_names) != ((), ("phi_ref", "dphi_ref", "ddphi_ref"), ()):
        return "the gait's signals differ from SinusoidalGait's"
    if (ctrl.input_names, ctrl.output_names, ctrl.state_names) != (
            ("plant_state", "phi_ref", "dphi_ref", "ddphi_ref"), ("u",), ()):
        return "the joint controller's signals differ from FeedbackLinearizingJointController's"
    if (plant.input_names, plant.output_names) != (("u",), ("plant_state",)):
        return "the plant's signals differ from the model's"
    if type(gait.offset) is not OffsetSchedule:
        return f"the gait offset is a {type(gait.offset).__name__}, not an OffsetSchedule"
    if type(ctrl.gains) is not JointGains:
        return "the controller gains are not JointGains"
    cm = ctrl.model
    if cm is not plant:
        same = (type(cm) is type(plant) and cm.params == plant.params
                and np.array_equal(cm.current, plant.current)
                and getattr(cm, "fluid", None) == getattr(plant, "fluid", None))
        if not same:
            return "the joint controller is built on a different model than the plant it drives"
    if type(plant) is ComplexModel and type(plant.fluid) is not FluidModel:
        return "the fluid model is not a FluidModel"
    if np.shape(gait.profile) != (plant.n - 1,):
        return f"the gait profile has shape {np.shape(gait.profile)}, the plant has {plant.n - 1} joints"
    return None


def supports(loop) -> bool:
    """Whether ``loop`` is the standard gait + feedback-linearising joint control + model loop.

    Exact block types are required (subclasses may change the equations); any number of
    links, any :class:`FluidModel` flags, any current and offset schedule are fine. False
    when numba is not installed.
    """
    return unsupported_reason(loop) is None


def _owned(a) -> np.ndarray:
    """A writable C-contiguous float64 copy (read-only arrays would give numba a second signature)."""
    return np.array(a, dtype=np.float64, order="C", copy=True)


def _kernel_arguments(loop):
    """``(kind, par, mat1, mat2, mat3, amp, phase, gait)`` for the kernels."""
    gait = next(b for b in loop.blocks if type(b) is SinusoidalGait)
    ctrl = next(b for b in loop.blocks if type(b) is FeedbackLinearizingJointController)
    plant = next(b for b in loop.blocks if type(b) in (ComplexModel, ControlOrientedModel))
    p = plant.params
    mats = plant.mats
    k = plant.n - 1
    par = np.zeros(_N_PAR)
    par[0] = ctrl.gains.kp
    par[1] = ctrl.gains.kd
    par[2] = gait.frequency
    par[3:5] = plant.current
    # As SinusoidalGait.__post_init__ computes them.
    amp = _owned(gait.amplitude * np.asarray(gait.profile, dtype=float))
    phase = _owned(np.arange(k) * gait.phase_shift)
    if type(plant) is ComplexModel:
        f = plant.fluid
        par[5:15] = (p.link_mass * p.l ** 2, p.link_inertia, p.c_t, p.c_n, p.c_theta_1, p.c_theta_2,
                     float(f.linear_drag), float(f.quadratic_drag), float(f.fluid_torque), p.total_mass)
        return (_KIND_COMPLEX, par, _owned(mats.V),
                _owned(p.l * mats.K),
                _owned(mats.D_bar), amp, phase, gait)
    par[5:11] = (p.link_mass, p.c_t, p.c_n, p.c_p, p.lambda_1, p.lambda_2)
    dummy = np.zeros((1, 1))
    return (_KIND_CONTROL_ORIENTED, par, _owned(mats.AD_bar),
            dummy, dummy, amp, phase, gait)


def _compiled_derivatives(loop, t: float, x, phi0: float | None = None) -> np.ndarray:
    """The compiled closed-loop derivative at ``(t, x)`` (φ0 = the schedule's value at t by default)."""
    kind, par, m1, m2, m3, amp, phase, gait = _kernel_arguments(loop)
    x = np.ascontiguousarray(x, dtype=np.float64)
    out = np.empty_like(x)
    work = np.zeros((12, max(x.size, 2)))
    _rhs(kind, float(t), x, float(gait.offset(t) if phi0 is None else phi0), par, m1, m2, m3,
         amp, phase, work, out)
    return out


def simulate_fast(loop: ClosedLoop, t_final: float, *, t_start: float = 0.0, output_step: float = 0.01,
                  solver: SolverOptions = SolverOptions(method="RK45"),
                  x0: np.ndarray | None = None) -> Result:
    """Integrate the standard loop with the compiled backend; same contract as :func:`simulate`.

    Parameters
    ----------
    loop : ClosedLoop
        Must satisfy :func:`supports`.
    t_final, t_start : float
        End and start time, s.
    output_step : float
        Spacing of the uniform output grid, s.
    solver : SolverOptions
        ``method`` must be ``"RK45"`` (compiled Dormand–Prince 5(4)); ``rtol``, ``atol`` and
        ``max_step`` are honoured.
    x0 : ndarray, optional
        Initial loop state (default: ``loop.initial_state()``).

    Returns
    -------
    Result
        Same grid, state layout, status/message conventions and ``n_rhs`` count (one per
        closed-loop derivative evaluation) as :func:`simulate`.

    Raises
    ------
    ValueError
        For an unsupported loop or solver method, or a bad duration / output step.
    ImportError
        When numba is not installed.
    """
    if not NUMBA_AVAILABLE:
        raise ImportError("simulate_fast needs numba (pip install numba); use uwsnake.sim.simulate")
    if solver.method != "RK45":
        raise ValueError(f"solver.method = {solver.method!r}: simulate_fast implements only 'RK45'")
    reason = unsupported_reason(loop)
    if reason is not None:
        raise ValueError(f"simulate_fast cannot run this loop: {reason}; use uwsnake.sim.simulate")
    if not (t_final > t_start):
        raise ValueError(f"duration = {t_final - t_start!r}: must be > 0")
    if not (0 < output_step <= t_final - t_start):
        raise ValueError(f"output_step = {output_step!r}: must be > 0 and <= the duration")
    x = np.array(loop.initial_state() if x0 is None else x0, dtype=np.float64)
    names = loop.state_names
    if x.shape != (len(names),):
        raise ValueError(f"x0 has shape {x.shape}: must be ({len(names)},)")
    n_out = int(math.floor((t_final - t_start) / output_step + 1e-9)) + 1
    t_grid = t_start + output_step * np.arange(n_out)
    X = np.empty((n_out, x.size))
    X[0] = x
    if not np.all(np.isfinite(x)):
        return Result(t=t_grid[:1].copy(), states=X[:1].copy(), state_names=names, status="failed",
                      message=f"initial state {_bad(names, x)} is not finite", n_rhs=0)
    kind, par, m1, m2, m3, amp, phase, gait = _kernel_arguments(loop)
    bps = [float(t_start)] + [float(b) for b in loop.breakpoints(t_start, t_final)] + [float(t_final)]
    seg_t = np.asarray(bps, dtype=np.float64)
    seg_phi0 = np.array([gait.offset(0.5 * (a + b)) for a, b in zip(bps[:-1], bps[1:])], dtype=np.float64)
    eps = np.finfo(float).eps
    rtol = max(float(solver.rtol), 100 * eps)       # as scipy's validate_tol
    y_last = np.empty_like(x)
    status, filled, t_reached, n_rhs = _integrate(
        kind, x, seg_t, seg_phi0, t_grid, X, rtol, float(solver.atol), float(solver.max_step),
        par, m1, m2, m3, amp, phase, y_last, int(solver.max_evaluations))
    message = ""
    if status == STATUS_STEP_TOO_SMALL:
        message = f"solver RK45 failed at t = {t_reached:.6g} s: {_TOO_SMALL_STEP}"
    elif status == STATUS_NONFINITE_STATE:
        message = f"state {_bad(names, y_last)} became non-finite at t = {t_reached:.6g} s"
    elif status == STATUS_TOO_MANY_EVALUATIONS:
        message = _too_many(solver, t_reached)
    elif status == STATUS_NONFINITE_RHS:
        message = (f"solver RK45 failed at t = {t_reached:.6g} s: the derivative became non-finite "
                   "(the state left the model's domain or overflowed)")
    return Result(t=t_grid[:filled].copy(), states=X[:filled].copy(), state_names=names,
                  status="ok" if status == STATUS_OK else "failed", message=message, n_rhs=int(n_rhs))
