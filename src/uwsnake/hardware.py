"""Controllers as they run on a real robot (thesis Sections 3.6.2, 4.4, 6.4.1, Appendix B).

Three pieces replace the ideal, continuous parts of a loop:

* :class:`ServoJoints` — position-controlled servos: each joint tracks its commanded angle through
  a proportional servo (with optional damping) and a torque limit, instead of the torque-level
  feedback-linearising or PD controller.
* :class:`SampledSensors` — positions and angles sampled at a fixed rate (motion capture at
  10 Hz, or 20 Hz for the speed tests) with optional seeded noise; velocities estimated by finite
  differences over an interval (Section 3.6.2: the CM displacement over 2 s) or by a first-order
  low-pass filter and differentiation (Section 4.4.3: 20 Hz, 0.2 Hz cut-off); θ̇_N by
  differencing successive head angles; the velocity through the water from the known current
  (Section 3.6.2, (4.17)).
* :class:`SampledController` — any stack of controller blocks run at a fixed sample period with
  zero-order hold on its commands; its continuous states (filters, integrators, compensators) are
  advanced over each period with the measurement held. :meth:`SampledController.step` is the
  same computation as a pure function, and :class:`RealTimeController` wraps it for a robot's
  real-time loop (see docs/hardware.md).

Noise is reproducible without hidden state: the noise of sample k is a pure function of
``(seed, k, component)`` — a counter-based generator (SplitMix64 hashing, Box–Muller), see
:func:`counter_normal` — so the Python path and compiled loops draw the same numbers.
"""

from __future__ import annotations

import math
from typing import Any, Mapping, Sequence

import numpy as np

from .control.vhc import wrap_angle_k
from .models.base import (AbstractRobotModel, PLANT_HEADER, plant_header, plant_heading, plant_joint,
                          plant_orientation, plant_position)
from .sim.blocks import AbstractBlock, ClosedLoop
from .registry import SENSORS, register_component
from .sim.kernel import Kernel, KernelBlock, njit, shape_size

__all__ = ["ServoJoints", "SampledSensors", "SampledController", "RealTimeController", "VELOCITY_ESTIMATORS",
           "splitmix64", "counter_uniform", "counter_normal", "py_hypot"]

VELOCITY_ESTIMATORS = ("finite_difference", "low_pass")
#: ``hardware.speed``: what the sampled sensors report as the forward speed (code 1: v_t,rel).
HARDWARE_SPEEDS = ("relative_speed", "v_t_rel")

# the sampled-sensor kinds, registered in uwsnake.registry.SENSORS with the code the kernel branches on
for _code, (_kind, _doc) in enumerate(zip(VELOCITY_ESTIMATORS, (
        "finite difference of the sampled positions over hardware.difference_interval",
        "first-order low-pass of the sampled finite differences at hardware.cutoff_hz"))):
    register_component(SENSORS, kind=_kind, role="velocity_estimator", code=_code, description=_doc,
                       module=__name__)
for _code, (_kind, _doc) in enumerate(zip(HARDWARE_SPEEDS, (
        "the estimated speed through the water |v_rel|", "the estimated relative forward velocity v_t,rel"))):
    register_component(SENSORS, kind=_kind, role="hardware_speed", code=_code, description=_doc, module=__name__)


# ============================================================================ compiled kernels
# -------------------------------------------------------------- counter-based noise (SplitMix64)
# SplitMix64 (Steele, Lea & Flood 2014; Vigna's reference splitmix64.c): the n-th output (n ≥ 1) of
# the generator seeded with s is mix(s + n·γ). Used here as a hash: no state is kept anywhere.
_GAMMA = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)
_S30 = np.uint64(30)
_S27 = np.uint64(27)
_S31 = np.uint64(31)
_S11 = np.uint64(11)
_S32 = np.uint64(32)
_ONE = np.uint64(1)
_TWO_M53 = 1.0 / 9007199254740992.0          # 2**-53
_TWO_PI = 2.0 * math.pi


@njit
def splitmix64(state, n):  # pragma: no cover - compiled
    """The ``n``-th output (``n`` ≥ 1) of SplitMix64 seeded with ``state`` (uint64 arithmetic mod 2⁶⁴)."""
    z = np.uint64(state) + np.uint64(n) * _GAMMA
    z = (z ^ (z >> _S30)) * _MIX1
    z = (z ^ (z >> _S27)) * _MIX2
    return z ^ (z >> _S31)


@njit
def counter_uniform(seed, k, j):  # pragma: no cover - compiled
    """Uniform number in (0, 1) for ``(seed, k, j)`` (k, j ≥ 0; from Python pass the seed as
    ``np.uint64``, a Python int above 2⁶³ does not convert).

    ``h = splitmix64(splitmix64(splitmix64(seed, 1), k + 1), j + 1)`` — the (j+1)-th output of
    SplitMix64 seeded with the (k+1)-th output of SplitMix64 seeded with the first output for
    ``seed`` — and ``u = (⌊h / 2¹¹⌋ + ½) · 2⁻⁵³``: 53 random bits, never 0 or 1.
    """
    h = splitmix64(splitmix64(splitmix64(seed, _ONE), np.uint64(k) + _ONE), np.uint64(j) + _ONE)
    return (float(h >> _S11) + 0.5) * _TWO_M53


@njit
def counter_normal(seed, k, j):  # pragma: no cover - compiled
    """Standard normal number ``j`` of sample ``k`` (Box–Muller on uniforms 2⌊j/2⌋ and 2⌊j/2⌋ + 1).

    Normals 2i and 2i + 1 are the two (independent) outputs of one Box–Muller pair
    ``r cos(2π u₂)``, ``r sin(2π u₂)`` with ``r = √(−2 ln u₁)``.
    """
    i = j // 2
    u1 = counter_uniform(seed, k, 2 * i)
    u2 = counter_uniform(seed, k, 2 * i + 1)
    r = math.sqrt(-2.0 * math.log(u1))
    if j % 2 == 0:
        return r * math.cos(_TWO_PI * u2)
    return r * math.sin(_TWO_PI * u2)


@njit
def _seed_u64(lo, hi):  # pragma: no cover - compiled
    """The seed from its two 32-bit halves (stored as floats in a parameter vector)."""
    return (np.uint64(hi) << _S32) | np.uint64(lo)


def _seed_halves(seed: int) -> tuple[float, float]:
    s = int(seed) % (1 << 64)
    return float(s & 0xFFFFFFFF), float(s >> 32)


# -------------------------------------------------------------- shared scalar helpers
_T27 = 134217729.0                              # 2**27 + 1, Veltkamp splitter


@njit
def py_hypot(a, b):  # pragma: no cover - compiled
    """``math.hypot(a, b)`` bit for bit (CPython 3.11 ``vector_norm``: lossless scaling, Veltkamp
    split, compensated sums, one differential correction of the square root). numba's
    ``math.hypot`` is libm's, which differs from CPython's in the last bit for ~0.3 % of inputs."""
    ax = abs(a)
    ay = abs(b)
    mx = 0.0                                    # CPython's max: NaN never wins, inf does
    if ax > mx:
        mx = ax
    if ay > mx:
        mx = ay
    if math.isinf(mx):
        return mx
    if math.isnan(ax) or math.isnan(ay):
        return math.nan
    if mx == 0.0:
        return mx
    max_e = math.frexp(mx)[1]
    csum = 1.0
    frac1 = 0.0
    if max_e < -1023:                           # subnormal largest component: divide by it
        for v in (ax, ay):
            x = v / mx
            x = x * x
            old = csum
            csum += x
            frac1 += (old - csum) + x
        return mx * math.sqrt(csum - 1.0 + frac1)
    scale = math.ldexp(1.0, -max_e)
    frac2 = 0.0
    frac3 = 0.0
    for v in (ax, ay):
        x = v * scale
        t = x * _T27
        hi = t - (t - x)
        lo = x - hi
        x = hi * hi
        old = csum
        csum += x
        frac1 += (old - csum) + x
        x = 2.0 * hi * lo
        old = csum
        csum += x
        frac2 += (old - csum) + x
        frac3 += lo * lo
    h = math.sqrt(csum - 1.0 + (frac1 + frac2 + frac3))
    t = h * _T27
    hi = t - (t - h)
    lo = h - hi
    x = -hi * hi
    old = csum
    csum += x
    frac1 += (old - csum) + x
    x = -2.0 * hi * lo
    old = csum
    csum += x
    frac2 += (old - csum) + x
    x = -lo * lo
    old = csum
    csum += x
    frac3 += (old - csum) + x
    x = csum - 1.0 + (frac1 + frac2 + frac3)
    return (h + x / (2.0 * h)) / scale


# -------------------------------------------------------------- ServoJoints
# p = [kind, N, V_x, V_y, k_s, d_s, u_max];  u = [plant_state (2N+4), phi_ref (N-1)];  y = [u (N-1)]
_SV_GAIN, _SV_DAMP, _SV_LIM = PLANT_HEADER, PLANT_HEADER + 1, PLANT_HEADER + 2


@njit
def servo_outputs(t, x, z, u, p, y):  # pragma: no cover - compiled
    """``u_i = sat(k_s (φ_i,cmd − φ_i) − d_s φ̇_i, ±u_max)``, i = 1 … N−1 (NaN passes through)."""
    kind = int(p[0])
    n = int(p[1])
    gain = p[_SV_GAIN]
    damping = p[_SV_DAMP]
    lim = p[_SV_LIM]
    nx = 2 * n + 4
    for i in range(n - 1):                             # no scratch array (an allocation costs ~20 ns)
        phi, dphi = plant_joint(kind, n, u, i)
        raw = gain * (u[nx + i] - phi) - damping * dphi
        if raw > lim:
            raw = lim
        elif raw < -lim:
            raw = -lim
        y[i] = raw


# -------------------------------------------------------------- SampledSensors
# p = [kind, N, V_x, V_y,                       plant header
#      T, low_pass (0/1), m, α,                 sample period (s), estimator, FD interval in samples, LP gain
#      v_t_rel (0/1), head_frame_speed (0/1),   speed definitions
#      c_x, c_y, ε,                             known current (m/s), shift (3.2) (m)
#      σ_p, σ_θ, seed_lo, seed_hi]              noise std (m, rad), seed mod 2**64 as two 32-bit halves
# z = [k, θ_m, θ_N,m, θ̇_N,e, p_x,m, p_y,m, ṗ_x,e, ṗ_y,e, p_x,lp, p_y,lp, buf_0_x, buf_0_y, …, buf_{m-1}_y]
# u = plant_state (2N+4)
# y = [theta, guidance_position (2), speed_forward_rel, theta_head, theta_head_dot, position (2), v_rel (2)]
(_SS_T, _SS_LOWPASS, _SS_M, _SS_ALPHA, _SS_VTREL, _SS_HEADFRAME, _SS_CX, _SS_CY, _SS_EPS, _SS_SP, _SS_SA,
 _SS_SEED_LO, _SS_SEED_HI) = range(PLANT_HEADER, PLANT_HEADER + 13)
_Z_K, _Z_TH, _Z_THN, _Z_THN_DOT, _Z_PX, _Z_PY, _Z_VX, _Z_VY, _Z_LX, _Z_LY = range(10)
_Z_BUF = 10


@njit
def sensors_update(t, x, z, u, p, z_new):  # pragma: no cover - compiled
    """Sample k = z[0]: measure θ, θ_N, p (+ noise), estimate θ̇_N and ṗ, advance k."""
    kind = int(p[0])
    n = int(p[1])
    T = p[_SS_T]
    low_pass = p[_SS_LOWPASS] != 0.0
    m = int(p[_SS_M])
    k = int(round(z[_Z_K]))
    th = plant_orientation(kind, n, u)
    thn = plant_heading(kind, n, u)
    px, py = plant_position(kind, n, u)
    sp = p[_SS_SP]
    sa = p[_SS_SA]
    if sp > 0.0 or sa > 0.0:
        seed = _seed_u64(p[_SS_SEED_LO], p[_SS_SEED_HI])
        px = px + sp * counter_normal(seed, k, 0)
        py = py + sp * counter_normal(seed, k, 1)
        th = th + sa * counter_normal(seed, k, 2)
        thn = thn + sa * counter_normal(seed, k, 3)
    if k == 0:
        for i in range(m):
            z_new[_Z_BUF + 2 * i] = px
            z_new[_Z_BUF + 2 * i + 1] = py
        z_new[_Z_LX] = px
        z_new[_Z_LY] = py
        z_new[_Z_THN_DOT] = 0.0
        z_new[_Z_VX] = 0.0
        z_new[_Z_VY] = 0.0
    else:
        z_new[_Z_THN_DOT] = wrap_angle_k(thn - z[_Z_THN]) / T
        if not low_pass:
            # displacement over the last m samples (over all k samples until there are m)
            if k >= m:
                j = _Z_BUF + 2 * (k % m)
                span = m * T
            else:
                j = _Z_BUF
                span = k * T
            z_new[_Z_VX] = (px - z[j]) / span
            z_new[_Z_VY] = (py - z[j + 1]) / span
        else:
            lx = z[_Z_LX]
            ly = z[_Z_LY]
            nlx = lx + p[_SS_ALPHA] * (px - lx)
            nly = ly + p[_SS_ALPHA] * (py - ly)
            z_new[_Z_LX] = nlx
            z_new[_Z_LY] = nly
            z_new[_Z_VX] = (nlx - lx) / T
            z_new[_Z_VY] = (nly - ly) / T
    if k >= 1 or low_pass:
        j = _Z_BUF + 2 * (k % m)
        z_new[j] = px
        z_new[j + 1] = py
    z_new[_Z_K] = k + 1
    z_new[_Z_TH] = th
    z_new[_Z_THN] = thn
    z_new[_Z_PX] = px
    z_new[_Z_PY] = py


@njit
def sensors_outputs(t, x, z, u, p, y):  # pragma: no cover - compiled
    """The held measurements and estimates, the velocity relative to the known current (4.17)."""
    th = z[_Z_TH]
    thn = z[_Z_THN]
    px = z[_Z_PX]
    py = z[_Z_PY]
    vx = z[_Z_VX] - p[_SS_CX]
    vy = z[_Z_VY] - p[_SS_CY]
    c = math.cos(th)
    s = math.sin(th)
    mag = py_hypot(vx, vy)
    eps = p[_SS_EPS]
    y[0] = th
    y[1] = px + eps * c
    y[2] = py + eps * s
    y[3] = mag if p[_SS_VTREL] == 0.0 else c * vx + s * vy
    y[4] = thn
    y[5] = z[_Z_THN_DOT]
    y[6] = px
    y[7] = py
    if p[_SS_HEADFRAME] != 0.0:
        y[8] = mag
        y[9] = 0.0
    else:
        cn = math.cos(thn)
        sn = math.sin(thn)
        y[8] = cn * vx + sn * vy
        y[9] = -sn * vx + cn * vy


# ============================================================================ blocks
class ServoJoints(KernelBlock):
    """Position servos: ``u_i = sat(k_s (φ_i,cmd − φ_i) − d_s φ̇_i, ±u_max)``.

    The joint command is ``phi_ref`` (from the gait, held by a sampled controller). Mamba's servos
    have internal proportional controllers (Appendix B) whose gains the thesis does not give; the
    defaults (30 N m/rad, 0.8 N m s/rad, 5 N m) are our choice: the softest servos with which the
    Table 3.1 lateral-undulation experiment (α = 30° at 110°/s, the most demanding gait of the
    experiments) still converges to the path; softer ones (15 N m/rad) lag by ~13° and the robot
    cannot hold its heading. With these servos the 10 Hz PD heading loop (6.8) of the obstacle
    experiments, whose θ̇_N is a difference of 10 Hz samples, makes φ0 chatter sample to sample
    (a sampled-data oscillation near the Nyquist frequency, visible in the φ0 panel) while the
    clearance is kept; softer servos filter it out. The damping term
    models the servo's own friction and back-EMF.

    φ_i, φ̇_i are the joint angles (2.1) ``θ_{i+1} − θ_i`` and their rates on the complex model, the
    prismatic joint coordinates (m, m/s) on the control-oriented one. Compiled kernel
    :func:`servo_outputs`, parameters ``[kind, N, V_x, V_y, k_s, d_s, u_max]``.

    Parameters
    ----------
    gain : float
        k_s, N m/rad (N/m on the control-oriented model).
    damping : float
        d_s, N m s/rad.
    torque_limit : float
        u_max, N m.
    """

    name = "joint_control"
    input_names = ("plant_state", "phi_ref")
    output_names = ("u",)
    feedthrough = True

    def __init__(self, model: AbstractRobotModel, *, gain: float = 30.0, damping: float = 0.8,
                 torque_limit: float = 5.0) -> None:
        for key, v, strict in (("hardware.servo_gain", gain, True), ("hardware.servo_damping", damping, False),
                               ("hardware.torque_limit", torque_limit, True)):
            if not (v > 0 if strict else v >= 0) or not math.isfinite(v):
                raise ValueError(f"{key} = {v!r}: must be a finite number {'>' if strict else '>='} 0")
        self.model = model
        self.gain, self.damping, self.torque_limit = float(gain), float(damping), float(torque_limit)
        self.output_shapes = {"u": (model.n - 1,)}

    def kernel(self) -> Kernel:
        return Kernel(params=plant_header(self.model) + [self.gain, self.damping, self.torque_limit],
                      outputs=servo_outputs)


#: Most sensor periods the finite-difference velocity estimator spans (each is a discrete state).
MAX_DIFFERENCE_SAMPLES = 10_000


class SampledSensors(KernelBlock):
    """Motion-capture-like measurements at a fixed rate, with estimated velocities.

    Outputs have the names :class:`~uwsnake.sensors.IdealSensors` gives (so controllers do not
    change); in the logs they appear as ``measured_*`` (what was measured) and ``estimated_*``
    (what was computed from measurements).

    At sample k (t_k = t0 + kT) the block measures θ (θ̄ (2.3) on the complex model, θ (Def. 6) on
    the control-oriented one), θ_N (Def. 4) and the CM position p, each plus optional noise, and
    estimates

    * ``θ̇_N ≈ wrap(θ_N,k − θ_N,k−1) / T`` (0 at k = 0);
    * ``ṗ``: finite differences ``(p_k − p_{k−m}) / (mT)`` with m = interval/T (Section 3.6.2:
      the CM displacement over 2 s; ``(p_k − p_0) / (kT)`` while k < m), or low pass then backward
      difference ``p̄_k = p̄_{k−1} + α (p_k − p̄_{k−1})``, ``α = 1 − e^{−2π f_c T}``,
      ``ṗ ≈ (p̄_k − p̄_{k−1}) / T`` (Section 4.4.3); 0 at k = 0.

    From ṗ and the known current v_c: ``speed_forward_rel`` is ``|ṗ − v_c|`` ((4.17), Section
    3.6.2) or ``[cos θ, sin θ]·(ṗ − v_c)``; ``v_rel`` is ``R_θNᵀ(ṗ − v_c)`` or, with
    ``head_frame_speed``, ``(|ṗ − v_c|, 0)`` ((4.16)/(4.17)); ``guidance_position`` is
    ``p + ε [cos θ, sin θ]`` (3.2).

    The block has no continuous states. Its discrete states (``discrete_state_names``: the counter
    k, the held measurements and estimates, the low-pass state and a ring buffer of the last m
    positions) are changed only by the compiled :func:`sensors_update` at the sample instants;
    :func:`sensors_outputs` reads them (held between samples). The parameter layout is
    documented above those kernels.

    Noise: ``p_x += σ_p n₀``, ``p_y += σ_p n₁``, ``θ += σ_θ n₂``, ``θ_N += σ_θ n₃`` with
    ``n_j = counter_normal(seed, k, j)``, a counter-based generator (SplitMix64 hash of
    ``(seed, k, j)``, Box–Muller): reproducible, no hidden state, the same numbers in Python
    and compiled code. (Before the port to compiled kernels the noise came from
    ``numpy.random.default_rng([seed, k])``, which compiled code cannot reproduce: runs with
    nonzero noise now draw different, equally distributed numbers; noise-free runs are
    unchanged.) The seed is taken modulo 2⁶⁴ (negative seeds are allowed).

    Parameters
    ----------
    model : AbstractRobotModel
    period : float
        Sample period, s (0.1 for 10 Hz).
    velocity : str
        ``"finite_difference"`` (displacement over ``interval``) or ``"low_pass"`` (first-order
        low-pass of the position with ``cutoff_hz``, then a backward difference).
    interval : float
        Finite-difference interval, s (a multiple of the period; 2 s in Section 3.6.2).
    cutoff_hz : float
        Low-pass cut-off, Hz (0.2 Hz in Section 4.4.3).
    speed : str
        ``"v_t_rel"``: the forward component ``[cos θ, sin θ]·(ṗ̂ − v_c)``; ``"relative_speed"``:
        ``|ṗ̂ − v_c|`` as in (4.17) and Section 3.6.2.
    head_frame_speed : bool
        If true, ``v_rel`` is reported as ``(|ṗ̂ − v_c|, 0)`` — the approximation (4.16)/(4.17) the
        experiments used for the head-frame forward speed — instead of ``R_θNᵀ(ṗ̂ − v_c)``.
    current : (2,)
        The known current used to turn absolute into relative velocity, m/s.
    epsilon : float
        Shift of the controlled point (3.2), m.
    position_noise, angle_noise : float
        Standard deviations of the position (m) and angle (rad) noise.
    seed : int
    """

    name = "sensors"
    input_names = ("plant_state",)
    output_names = ("theta", "guidance_position", "speed_forward_rel", "theta_head", "theta_head_dot", "position",
                    "v_rel")
    output_shapes = {"theta": (), "guidance_position": (2,), "speed_forward_rel": (), "theta_head": (),
                     "theta_head_dot": (), "position": (2,), "v_rel": (2,)}
    output_columns = {"theta": ("measured_theta",), "theta_head": ("measured_theta_head",),
                      "position": ("measured_position_x", "measured_position_y"),
                      "guidance_position": ("measured_guidance_position_x", "measured_guidance_position_y"),
                      "theta_head_dot": ("estimated_theta_head_dot",),
                      "speed_forward_rel": ("estimated_speed_forward_rel",),
                      "v_rel": ("estimated_v_rel_t", "estimated_v_rel_n")}
    feedthrough = False
    state_names = ()
    log_states = ()                             # raw buffers; the outputs are logged instead

    # discrete-state layout
    _K, _TH, _THN, _THN_DOT, _PX, _PY, _VX, _VY, _LX, _LY = range(10)

    def __init__(self, model: AbstractRobotModel, *, period: float = 0.1, velocity: str = "finite_difference",
                 interval: float = 2.0, cutoff_hz: float = 0.2, speed: str = "relative_speed",
                 head_frame_speed: bool = False, current=(0.0, 0.0), epsilon: float = 0.0,
                 position_noise: float = 0.0, angle_noise: float = 0.0, seed: int = 0) -> None:
        if not (math.isfinite(period) and period > 0):
            raise ValueError(f"hardware.sensor_period = {period!r}: must be a finite number > 0 (s)")
        if velocity not in VELOCITY_ESTIMATORS:
            raise ValueError(f"hardware.velocity_estimator = {velocity!r}: must be one of {', '.join(VELOCITY_ESTIMATORS)}")
        m = int(round(interval / period)) if math.isfinite(interval) and interval > 0 else 0
        if velocity == "finite_difference" and m > MAX_DIFFERENCE_SAMPLES:
            raise ValueError(f"hardware.difference_interval = {interval!r}: spans {m:.3g} sensor periods of "
                             f"{period:g} s, more than {MAX_DIFFERENCE_SAMPLES} (the estimator keeps one sample "
                             "per period)")
        if velocity == "finite_difference" and (m < 1 or abs(m * period - interval) > 1e-9 * max(1.0, interval)):
            raise ValueError(f"hardware.difference_interval = {interval!r}: must be a positive multiple of the sensor "
                             f"period {period:g} s")
        if not (math.isfinite(cutoff_hz) and cutoff_hz > 0):
            raise ValueError(f"hardware.cutoff_hz = {cutoff_hz!r}: must be a finite number > 0 (Hz)")
        if speed not in ("v_t_rel", "relative_speed"):
            raise ValueError(f"hardware.speed = {speed!r}: must be 'v_t_rel' or 'relative_speed'")
        for key, v in (("hardware.position_noise", position_noise), ("hardware.angle_noise", angle_noise)):
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{key} = {v!r}: must be a finite number >= 0")
        self.model = model
        self.sample_period = float(period)
        self.velocity, self.m = velocity, max(m, 1)
        self.alpha = 1.0 - math.exp(-2.0 * math.pi * cutoff_hz * period)
        self.speed, self.head_frame_speed = speed, bool(head_frame_speed)
        self.current = np.asarray(current, dtype=float)
        self.epsilon = float(epsilon)
        self.position_noise, self.angle_noise, self.seed = float(position_noise), float(angle_noise), int(seed)
        self.discrete_state_names = ("k", "theta_m", "theta_head_m", "theta_head_dot_e", "p_x_m", "p_y_m", "v_x_e",
                                     "v_y_e", "p_x_lp", "p_y_lp") + tuple(f"buf_{i}_{c}" for i in range(self.m)
                                                                          for c in "xy")

    def initial_discrete_state(self) -> np.ndarray:
        return np.zeros(len(self.discrete_state_names))

    def kernel(self) -> Kernel:
        lo, hi = _seed_halves(self.seed)
        params = plant_header(self.model) + [
            self.sample_period, float(self.velocity == "low_pass"), float(self.m), self.alpha,
            float(self.speed == "v_t_rel"), float(self.head_frame_speed),
            float(self.current[0]), float(self.current[1]), self.epsilon,
            self.position_noise, self.angle_noise, lo, hi]
        return Kernel(params=params, outputs=sensors_outputs, update=sensors_update)


_CONTROLLER_SOURCE = """

@njit
def controller_outputs(t, x, z, u, p, y):
    \"\"\"The held commands: the last NH discrete states.\"\"\"
    for i in range(NH):
        y[i] = z[NX + NZ + i]


@njit
def controller_update(t, x, z, u, p, z_new):
    \"\"\"One sample: inner discrete updates, commands h(x_k, y_k) held, RK4 over the period with y_k held.

    z = [inner continuous state (NX), inner discrete state (NZ), held commands (NH)];
    u = the measurement; p = [period, substeps, inner sample periods (NSAMP), inner parameters].
    \"\"\"
    period = p[0]
    m = int(p[1])
    pin = p[2 + NSAMP:]
    s = np.empty(NS)
    g = np.empty(NG)
    xi = z[0:NX].copy()
    zi = z[NX:NX + NZ].copy()
    if NSAMP > 0:
        due = np.zeros(NSAMP, dtype=np.bool_)
        for j in range(NSAMP):
            q = t / p[2 + j]
            due[j] = abs(q - math.floor(q + 0.5)) < 1e-7
        c_update(t, xi, zi, pin, u, s, g, due)
    c_signals(t, xi, zi, pin, u, s, g)
    for i in range(NH):
        z_new[NX + NZ + i] = s[EXPORT[i]]
    if NX > 0:
        h = period / m
        k1 = np.empty(NX)
        k2 = np.empty(NX)
        k3 = np.empty(NX)
        k4 = np.empty(NX)
        tmp = np.empty(NX)
        tau = t
        for _ in range(m):
            c_rhs(tau, xi, zi, pin, u, s, g, k1)
            for i in range(NX):
                tmp[i] = xi[i] + h / 2 * k1[i]
            c_rhs(tau + h / 2, tmp, zi, pin, u, s, g, k2)
            for i in range(NX):
                tmp[i] = xi[i] + h / 2 * k2[i]
            c_rhs(tau + h / 2, tmp, zi, pin, u, s, g, k3)
            for i in range(NX):
                tmp[i] = xi[i] + h * k3[i]
            c_rhs(tau + h, tmp, zi, pin, u, s, g, k4)
            for i in range(NX):
                xi[i] = xi[i] + h / 6 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i])
            tau += h
    for i in range(NX):
        z_new[i] = xi[i]
    for i in range(NZ):
        z_new[NX + i] = zi[i]
"""


class SampledController(KernelBlock):
    """A stack of controller blocks run at a fixed sample period with zero-order hold.

    At each sample instant t_k the measurement y_k (the stack's external inputs) is read, the
    stack's own sampled blocks (e.g. Algorithm 1) are updated, the commands ``h(x_k, y_k)`` are
    computed and held until t_{k+1}, and the stack's continuous states are advanced over the
    period with y_k held (classical RK4 with ``substeps`` steps).

    Everything of the controller is a discrete state of this block — the stack's continuous
    states (advanced only at the sample instants), its discrete states, and the held commands — so
    the loop stays restartable and the solver never sees them. Every signal of the stack is
    exported (held), so the logs show what the controller computed.

    When every block of the stack has a compiled kernel, the sample update is one compiled
    function generated from the stack's fused diagram (:func:`uwsnake.sim.fuse.diagram_source`);
    :meth:`step` calls it too. A stack with Python-only blocks runs block by block (and the
    outer loop then cannot be fused).

    Parameters
    ----------
    blocks : sequence of AbstractBlock
        The controller (guidance, filters, heading/speed/orientation control, gait, …).
    period : float
        Sample period, s.
    probe : mapping
        Example values of the external inputs (their shapes size the stack), e.g. the ideal
        sensor outputs at the initial state.
    substeps : int
        RK4 steps per period.
    connect, aliases : mapping, optional
        The stack's explicit wiring (see :class:`~uwsnake.sim.blocks.ClosedLoop`); a source outside
        the stack is a measurement (an input of this block).
    """

    name = "controller"
    feedthrough = False

    def __init__(self, blocks: Sequence[AbstractBlock], *, period: float, probe: Mapping[str, Any],
                 substeps: int = 4, name: str = "controller", connect: Mapping[str, str] | None = None,
                 aliases: Mapping[str, str] | None = None) -> None:
        if not (math.isfinite(period) and period > 0):
            raise ValueError(f"hardware.control_period = {period!r}: must be a finite number > 0 (s)")
        if not (isinstance(substeps, int) and substeps >= 1):
            raise ValueError(f"hardware.substeps = {substeps!r}: must be an integer >= 1")
        connect, aliases = dict(connect or {}), dict(aliases or {})
        produced = {aliases.get(f"{b.name}.{s}", s) for b in blocks for s in b.output_names}
        produced |= {f"{b.name}.{s}" for b in blocks for s in b.output_names}
        external = []
        for b in blocks:
            for s in b.input_names:
                src = connect.get(f"{b.name}.{s}", s)     # explicit wiring (ClosedLoop's connect)
                if src not in produced and src not in external:
                    external.append(src)
        missing = [s for s in external if s not in probe]
        if missing:
            raise ValueError(f"the sampled controller needs measurements {missing} that the sensors do not provide")
        self.name = name
        shapes = {k: np.shape(np.asarray(probe[k], dtype=float)) for k in external}
        self.inner = ClosedLoop(blocks, name=name, external_inputs=external, external_shapes=shapes,
                                connect=connect, aliases=aliases)
        self.input_names = tuple(external)
        self.sample_period = float(period)
        self.substeps = substeps
        inner_shapes = self.inner.output_shapes
        if inner_shapes is None:                     # a Python-only block: size the exports from the probe
            sig = self.inner.signals(0.0, self.inner.initial_state(), {k: probe[k] for k in external})
            inner_shapes = {k: np.shape(np.asarray(sig[k], dtype=float)) for k in sig if k not in external}
        self._exports = tuple(k for k in self.inner.output_names)
        self.output_shapes = {k: tuple(inner_shapes[k]) for k in self._exports}
        self._sizes = tuple(shape_size(self.output_shapes[k]) for k in self._exports)
        self.output_names = self._exports
        self.output_columns = {k: getattr(b, "output_columns", {})[s] for b in blocks
                               for s, k in zip(b.output_names, self.inner.output_signals(b.name))
                               if s in getattr(b, "output_columns", {})}
        self._nx = len(self.inner.state_names)
        self._nz = len(self.inner.discrete_state_names)
        names = self.inner.state_names + self.inner.discrete_state_names
        bare = [s.split(".", 1)[1] for s in names]
        inner_names = [b if bare.count(b) == 1 else s.replace(".", "_") for b, s in zip(bare, names)]
        self.discrete_state_names = (tuple(inner_names)
                                     + tuple(f"held.{k}" + (f"_{i + 1}" if n > 1 else "")
                                             for k, n in zip(self._exports, self._sizes) for i in range(n)))
        self.log_states = tuple(inner_names)       # the held commands are logged as outputs

    def initial_discrete_state(self) -> np.ndarray:
        return np.concatenate([self.initial_inner_state(), np.zeros(sum(self._sizes))])

    def initial_inner_state(self) -> np.ndarray:
        """The controller's own state at start: ``[stack continuous states, stack discrete states]``."""
        return np.concatenate([self.inner.initial_state(), self.inner.initial_discrete_state()])

    # ------------------------------------------------------------------ kernel
    def unfusable_reason(self) -> str | None:
        if self.inner.output_shapes is None:
            return "a block of the controller stack does not declare its output shapes"
        for b in self.inner.blocks:
            r = unfusable_reason_block(b)
            if r is not None:
                return r
        return None

    def kernel(self) -> Kernel:
        from .sim.fuse import diagram_source
        imports: list[str] = []
        body, layout, pin = diagram_source(self.inner, "c_", imports=imports, inline_rhs=False)   # run per sample only
        export = [layout.signals[k][0] + i for k in self._exports for i in range(layout.signals[k][1])]
        sampled = self.inner.sampled_blocks
        consts = [f"NX = {self._nx}", f"NZ = {self._nz}", f"NH = {sum(self._sizes)}", f"NSAMP = {len(sampled)}",
                  f"NS = {max(layout.n_signals, 1)}", f"NG = {max(layout.n_gather, 1)}",
                  f"EXPORT = np.array({export or [0]}, dtype=np.int64)"]
        source = "\n".join(["import math", "import numpy as np", "from uwsnake.sim.kernel import njit, cached_module",
                            *dict.fromkeys(imports), "", *consts, "", "", *body, _CONTROLLER_SOURCE])
        params = np.concatenate([[self.sample_period, self.substeps], [b.sample_period for b in sampled], pin])
        return Kernel(params, "controller_outputs", update="controller_update", source=source)

    def outputs(self, t: float, x: np.ndarray, u: Mapping[str, Any], z: np.ndarray | None = None) -> dict[str, Any]:
        z = self._zarr(z)
        out, i = {}, self._nx + self._nz
        for k, n in zip(self._exports, self._sizes):
            out[k] = z[i:i + n].reshape(self.output_shapes[k]).copy() if self.output_shapes[k] else float(z[i])
            i += n
        return out

    def update(self, t: float, x: np.ndarray, u: Mapping[str, Any], z: np.ndarray | None = None) -> np.ndarray:
        if self.unfusable_reason() is None:
            return super().update(t, x, u, z)
        z = self._zarr(z)
        nxz = self._nx + self._nz
        state, cmd = self._python_step(t, z[:nxz], u)
        held = np.concatenate([np.atleast_1d(np.asarray(cmd[k], dtype=float)).ravel() for k in self._exports]) \
            if self._exports else np.zeros(0)
        return np.concatenate([state, held])

    def step(self, t: float, state: np.ndarray, measurement: Mapping[str, Any]) -> tuple[np.ndarray, dict[str, Any]]:
        """One sample of the controller as a pure function.

        Parameters
        ----------
        t : float
            Sample time, s.
        state : ndarray
            The controller's state (:meth:`initial_inner_state` at start).
        measurement : mapping
            Values of every name in ``input_names``.

        Returns
        -------
        next_state : ndarray
            The state at t + period.
        command : dict
            Every signal of the stack at t (e.g. ``phi_ref`` for the joint servos).
        """
        nxz = self._nx + self._nz
        if self.unfusable_reason() is not None:
            return self._python_step(t, np.asarray(state, dtype=float), measurement)
        z = np.concatenate([np.asarray(state, dtype=float).ravel(), np.zeros(sum(self._sizes))])
        z_new = super().update(t, None, measurement, z)
        return z_new[:nxz], self.outputs(t, None, {}, z_new)

    def _python_step(self, t: float, state: np.ndarray, measurement: Mapping[str, Any]):
        """:meth:`step` evaluated block by block (stacks with Python-only blocks)."""
        meas = {k: measurement[k] for k in self.input_names}
        xk, zi = np.array(state[:self._nx], dtype=float), np.array(state[self._nx:], dtype=float)
        if self.inner.sampled:
            zi = self.inner.update(t, xk, meas, zi)
        command = self.inner.signals(t, xk, meas, zi)
        h = self.sample_period / self.substeps
        tau = t

        def f(tt, xx):
            return self.inner.derivatives(tt, xx, meas, zi)
        for _ in range(self.substeps):                       # RK4 with the measurement held
            k1 = f(tau, xk)
            k2 = f(tau + h / 2, xk + h / 2 * k1)
            k3 = f(tau + h / 2, xk + h / 2 * k2)
            k4 = f(tau + h, xk + h * k3)
            xk = xk + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            tau += h
        return np.concatenate([xk, zi]), {k: command[k] for k in self._exports}


def unfusable_reason_block(b) -> str | None:
    """Why block ``b`` cannot run in compiled code (``None`` if it can)."""
    if not isinstance(b, KernelBlock):
        return f"block {b.name!r} ({type(b).__name__}) has no compiled kernel"
    return b.unfusable_reason()


class RealTimeController:
    """A :class:`SampledController` for a robot's real-time loop: call :meth:`step` once per period.

    This is the one object in uwsnake that keeps state between calls (it is what a loop on a robot
    needs); the state is ``self.state`` and :meth:`reset` restores the initial one.

    Example
    -------
    >>> ctrl = RealTimeController(sampled_controller)          # doctest: +SKIP
    >>> while running:                                          # doctest: +SKIP
    ...     cmd = ctrl.step(clock(), read_sensors())            # dict of commands
    ...     send_joint_references(cmd["phi_ref"])
    """

    def __init__(self, controller: SampledController) -> None:
        self.controller = controller
        self.reset()

    @property
    def period(self) -> float:
        return self.controller.sample_period

    @property
    def measurement_names(self) -> tuple[str, ...]:
        return self.controller.input_names

    def reset(self) -> None:
        self.state = self.controller.initial_inner_state()

    def step(self, t: float, measurement: Mapping[str, Any]) -> dict[str, Any]:
        self.state, cmd = self.controller.step(t, self.state, measurement)
        return cmd
