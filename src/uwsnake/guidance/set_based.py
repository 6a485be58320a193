"""Set-based path following with obstacle avoidance, thesis Chapter 6 (Algorithm 1, (6.4)–(6.7)).

Decisions (see docs/thesis-decisions.md):

* The tangent matrix in (6.3)/(6.4) is ``J = [[0, 1], [−1, 0]]`` as in (4.7) (the printed
  ``[[0, 1], [1, 0]]`` is not a rotation); (6.5) and (6.6) use ``atan2`` and angle differences
  are wrapped to (−π, π] before they are compared with π/2.
* Mode 1 follows any straight path (h1 = signed cross-track distance); ν = −1 in Mode 2 when the
  obstacle centre lies left of the path (p_o,y > 0 for the x axis): the shorter way round.
* Algorithm 1 runs as a sampled block (10 Hz by default, as in Section 6.4): the mode, the active
  obstacle, the time of the last switch and the reference at that switch are its discrete
  states, held between sample instants and changed only by the compiled ``update`` kernel.
  Whether Mode 1 is safe is decided from the Mode-1 reference, not from the blended output.
* The smoothing (6.7) blends from the reference output at the last switch (frozen) to the
  reference of the active mode, so the output is nearly continuous at every switch (it jumps by
  f_s(t_switch) = ½(1 − tanh(gain·delay)), ≈ 3.9 % of the change of reference with the thesis's
  0.8 1/s and 2 s); the angle difference is wrapped, so the blend takes the shorter way round.
* With ``current_compensation`` (beyond the thesis), μ of (6.4) is read as the desired direction
  of travel over ground, and the heading is the crab heading that produces it with the
  measured speed through the water V_r = |v_rel| and the estimated current v̂_c:
  ``w = λ μ̂ − v̂_c`` with ``|w| = V_r``, i.e. ``λ = μ̂·v̂_c + √((μ̂·v̂_c)² − |v̂_c|² + V_r²)``, and
  θ_ref = atan2(w). (Subtracting v̂_c from μ as in (4.13) presumes a speed controller that
  makes |w| = |μ|; Chapter 6 has none.) Where the current is too strong for that, λ = μ̂·v̂_c
  cancels the cross component only. The safety test of Algorithm 1 still uses μ: it is the
  direction the robot is meant to move in.

Compiled layout (:meth:`SetBasedGuidance.kernel`)
--------------------------------------------------
Inputs ``u = [p_x, p_y, θ_N]`` (m, m, rad), with compensation followed by
``[v̂_c,x, v̂_c,y, v_r,x, v_r,y]`` (m/s). Outputs ``y = [θ_ref, mode, cross_track_error,
clearance, θ_ref,path]``. Discrete states ``z = [mode, obstacle, t_switch, θ_switch, switches]``.
Parameters ``p``::

    p[0]            K, the number of obstacles
    p[1], p[2]      a point of the straight path (m)
    p[3], p[4]      cos γ, sin γ of the path direction γ
    p[5], p[6]      k_tran and v of Mode 1 (1/s, m/s)
    p[7], p[8]      k_tran and v of Mode 2 (1/s, m/s)
    p[9], p[10]     smoothing gain (1/s) and delay (s) of (6.7)
    p[11]           1 with current compensation, else 0
    p[12 + 5 j ..]  obstacle j: centre x, centre y, r_s, r_m (m), ν of (6.4)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..control.vhc import wrap_angle_k
from ..sim.kernel import Kernel, KernelBlock, njit
from .paths import StraightLine

__all__ = ["Obstacle", "SetBasedGuidance", "smoothing", "check_layout", "MODE_PATH", "MODE_AVOID",
           "set_based_outputs", "set_based_update"]

MODE_PATH, MODE_AVOID = 1, 2
_NEVER = -1.0e9          # "time of the last switch" before any switch (a finite state value)

# parameter vector layout (see the module docstring)
_P_K, _P_POINT, _P_COS, _P_SIN = 0, 1, 3, 4
_P_PATH_GAIN, _P_PATH_SPEED, _P_CIRCLE_GAIN, _P_CIRCLE_SPEED = 5, 6, 7, 8
_P_SMOOTH_GAIN, _P_SMOOTH_DELAY, _P_COMP, _P_OBS = 9, 10, 11, 12
_OBS_STRIDE = 5          # centre x, centre y, r_s, r_m, ν
# discrete state layout
_Z_MODE, _Z_OBSTACLE, _Z_T_SWITCH, _Z_THETA_SWITCH, _Z_SWITCHES = 0, 1, 2, 3, 4


@dataclass(frozen=True)
class Obstacle:
    """A circular obstacle: centre (m), safe radius r_s and mode change radius r_m > r_s (m)."""

    centre: tuple[float, float]
    safe_radius: float
    mode_change_radius: float


# ============================================================================ compiled equations
@njit
def smoothing_factor(t, t_switch, gain, delay):  # pragma: no cover - compiled
    """(6.7): ``f_s = ½ tanh(gain (t − t_switch − delay)) + ½`` (t, t_switch, delay in s; gain 1/s)."""
    return 0.5 * math.tanh(gain * (t - t_switch - delay)) + 0.5


@njit
def cross_track(p, px, py):  # pragma: no cover - compiled
    """h1 of Mode 1: the signed distance of (px, py) from the path, left positive (m)."""
    c = p[_P_COS]
    s = p[_P_SIN]
    return -s * (px - p[_P_POINT]) + c * (py - p[_P_POINT + 1])


@njit
def guidance_vector(p, px, py, mode, j):  # pragma: no cover - compiled
    """μ of (6.4) at the CM position (px, py) (m) for ``mode`` and obstacle ``j``: (μ_x, μ_y), m/s.

    ``μ = −∇h/|∇h|² k_tran h + ν J ∇h v/|∇h|`` with ``J = [[0, 1], [−1, 0]]``. Mode 1:
    h1 = cross-track distance, ∇h1 = (−sin γ, cos γ) (|∇h1| = 1), ν = 1. Mode 2:
    h2 = |p − p_o|² − r_s², ∇h2 = 2 (p − p_o), ν of obstacle j.
    """
    if mode == MODE_PATH:
        h = cross_track(p, px, py)
        g0 = -p[_P_SIN]
        g1 = p[_P_COS]
        k = p[_P_PATH_GAIN]
        v = p[_P_PATH_SPEED]
        return -g0 * k * h + g1 * v, -g1 * k * h + (-g0) * v
    o = _P_OBS + _OBS_STRIDE * j
    d0 = px - p[o]
    d1 = py - p[o + 1]
    r_s = p[o + 2]
    nu = p[o + 4]
    h = (d0 * d0 + d1 * d1) - r_s ** 2
    g0 = 2.0 * d0
    g1 = 2.0 * d1
    n2 = g0 * g0 + g1 * g1
    k = p[_P_CIRCLE_GAIN]
    v = p[_P_CIRCLE_SPEED]
    rn = math.sqrt(n2)
    return (-g0 / n2 * k * h + nu * g1 * v / rn,
            -g1 / n2 * k * h + nu * (-g0) * v / rn)


@njit
def crab_heading_angle(mux, muy, vcx, vcy, v_rel_speed):  # pragma: no cover - compiled
    """Heading (rad) whose velocity through the water (speed ``v_rel_speed``, m/s) plus the
    estimated current (vcx, vcy) (m/s) points along μ: ``w = λ μ̂ − v̂_c``, ``|w| = V_r``
    (``λ = μ̂·v̂_c`` where no such λ exists). Beyond the thesis (module docstring)."""
    n = math.hypot(mux, muy)
    hx = mux / n
    hy = muy / n
    a = hx * vcx + hy * vcy
    disc = a * a - (vcx * vcx + vcy * vcy) + v_rel_speed * v_rel_speed
    lam = a + math.sqrt(disc) if disc > 0 else a
    return math.atan2(lam * hy - vcy, lam * hx - vcx)


@njit
def mode_references(p, px, py, mode, j, compensate, vcx, vcy, v_rel_speed):  # pragma: no cover - compiled
    """(θ_ref of ``mode`` by (6.5) — the crab heading when ``compensate`` —, direction of the
    Mode-1 field μ1 by (6.5)), rad."""
    mux, muy = guidance_vector(p, px, py, mode, j)
    if compensate:
        ref = crab_heading_angle(mux, muy, vcx, vcy, v_rel_speed)
    else:
        ref = math.atan2(muy, mux)
    if mode != MODE_PATH:
        mux, muy = guidance_vector(p, px, py, MODE_PATH, 0)
    return ref, math.atan2(muy, mux)


@njit
def decide_mode(p, px, py):  # pragma: no cover - compiled
    """Algorithm 1 for the position (px, py) (m): ``(mode, obstacle index)``.

    For each obstacle in turn: inside its mode change radius (σ_o < r_m), Mode 1 is unsafe when
    ``|θ_ref,1 − θ_o| > π/2`` with θ_ref,1 the direction of μ of Mode 1 (6.5) and θ_o of (6.6);
    the first obstacle for which Mode 1 is unsafe gives Mode 2. Kinematic test, no dynamics.
    """
    mux, muy = guidance_vector(p, px, py, MODE_PATH, 0)
    ref1 = math.atan2(muy, mux)
    for j in range(int(p[_P_K])):
        o = _P_OBS + _OBS_STRIDE * j
        dx = px - p[o]
        dy = py - p[o + 1]
        sigma = math.hypot(dx, dy)
        if sigma >= p[o + 3]:
            continue
        theta_o = math.atan2(dy, dx)                                           # (6.6)
        if abs(wrap_angle_k(ref1 - theta_o)) > math.pi / 2:                     # Mode 1 unsafe
            return MODE_AVOID, j
    return MODE_PATH, 0


@njit
def _held_mode(z, p):  # pragma: no cover - compiled
    mode = int(z[_Z_MODE])
    j = int(z[_Z_OBSTACLE])
    if mode != MODE_PATH and mode != MODE_AVOID:
        raise ValueError("set-based guidance: discrete state 'mode' must be 1 or 2")
    if mode == MODE_AVOID and not (0 <= j < int(p[_P_K])):
        raise ValueError("set-based guidance: discrete state 'obstacle' is not an obstacle index")
    return mode, j


@njit
def _smoothed_reference(t, z, u, p):  # pragma: no cover - compiled
    """(θ_ref output, θ_ref,path): the reference of the held mode blended by (6.7) from the
    reference frozen at the last switch, as the representative nearest θ_N = u[2]."""
    mode, j = _held_mode(z, p)
    px = u[0]
    py = u[1]
    if p[_P_COMP] != 0.0:
        ref, ref1 = mode_references(p, px, py, mode, j, True, u[3], u[4], math.hypot(u[5], u[6]))
    else:
        ref, ref1 = mode_references(p, px, py, mode, j, False, 0.0, 0.0, 0.0)
    fs = smoothing_factor(t, z[_Z_T_SWITCH], p[_P_SMOOTH_GAIN], p[_P_SMOOTH_DELAY])
    out = ref + (1.0 - fs) * wrap_angle_k(z[_Z_THETA_SWITCH] - ref)
    th_n = u[2]
    return th_n - wrap_angle_k(th_n - out), ref1


@njit
def set_based_outputs(t, x, z, u, p, y):  # pragma: no cover - compiled
    """Outputs: θ_ref (rad), mode, cross-track error (m), clearance min_j(σ_j − r_s,j) (m, +inf
    without obstacles), θ_ref,path (rad)."""
    near, ref1 = _smoothed_reference(t, z, u, p)
    px = u[0]
    py = u[1]
    clearance = np.inf
    for j in range(int(p[_P_K])):
        o = _P_OBS + _OBS_STRIDE * j
        c = math.hypot(px - p[o], py - p[o + 1]) - p[o + 2]
        if c < clearance:
            clearance = c
    y[0] = near
    y[1] = z[_Z_MODE]
    y[2] = cross_track(p, px, py)
    y[3] = clearance
    y[4] = ref1


@njit
def set_based_update(t, x, z, u, p, z_new):  # pragma: no cover - compiled
    """Sample instant: Algorithm 1 at the measured position. On a change of mode (or of the
    avoided obstacle) the switch time t, the output θ_ref just before the switch (the start of
    the blend (6.7)) and the switch count are stored; otherwise z is kept."""
    mode, j = decide_mode(p, u[0], u[1])
    held, held_j = _held_mode(z, p)
    if mode == held and (mode == MODE_PATH or j == held_j):
        return
    before, _ = _smoothed_reference(t, z, u, p)            # continuous output across the switch
    z_new[_Z_MODE] = mode
    z_new[_Z_OBSTACLE] = j
    z_new[_Z_T_SWITCH] = t
    z_new[_Z_THETA_SWITCH] = before
    z_new[_Z_SWITCHES] = z[_Z_SWITCHES] + 1.0


# ============================================================================ Python API
def smoothing(t: float, t_switch: float, *, gain: float = 0.8, delay: float = 2.0) -> float:
    """(6.7): ``f_s = ½ tanh(gain (t − t_switch − delay)) + ½`` (1 long after a switch)."""
    return float(smoothing_factor(float(t), float(t_switch), float(gain), float(delay)))


def check_layout(obstacles: Sequence[Obstacle], start) -> None:
    """Reject layouts that break the method's assumptions, naming the obstacles involved.

    Overlapping safe circles (Assumption 13), r_m <= r_s, and a start inside a safe circle.
    """
    for i, o in enumerate(obstacles):
        if not o.mode_change_radius > o.safe_radius:
            raise ValueError(f"guidance.obstacles[{i}].mode_change_radius = {o.mode_change_radius:g}: must be > the "
                             f"safe radius {o.safe_radius:g} m")
        d0 = math.hypot(start[0] - o.centre[0], start[1] - o.centre[1])
        if d0 < o.safe_radius:
            raise ValueError(f"initial.position = {list(start)}: inside the safe circle of guidance.obstacles[{i}] "
                             f"(distance {d0:.3g} m < r_s = {o.safe_radius:g} m)")
    for i, a in enumerate(obstacles):
        for j in range(i + 1, len(obstacles)):
            b = obstacles[j]
            d = math.hypot(a.centre[0] - b.centre[0], a.centre[1] - b.centre[1])
            if d < a.safe_radius + b.safe_radius:
                raise ValueError(f"guidance.obstacles[{i}] and guidance.obstacles[{j}]: safe circles overlap "
                                 f"(centres {d:.3g} m apart < r_s sum {a.safe_radius + b.safe_radius:g} m); "
                                 "Assumption 13 needs well separated obstacles")


class SetBasedGuidance(KernelBlock):
    """Algorithm 1 with the guidance law (6.4)–(6.5) and the smoothing (6.7), sampled.

    Inputs ``position`` (CM, m), ``theta_head`` (θ_N, rad); with compensation also
    ``current_estimate`` and ``v_rel`` (m/s).
    Outputs ``theta_ref`` (smoothed, the representative nearest θ_N, rad), ``mode`` (1 path
    following, 2 obstacle avoidance), ``cross_track_error`` (m), ``clearance`` (distance to the
    nearest obstacle centre minus its safe radius, m), ``theta_ref_path`` (direction of the
    Mode-1 field, which the safety test uses, rad).
    Discrete states ``mode``, ``obstacle`` (index of the avoided obstacle), ``t_switch`` (s),
    ``theta_switch`` (output just before the last switch, rad), ``switches`` (count); no
    continuous states. Every ``sample_period`` seconds ``update`` runs Algorithm 1.
    """

    name = "guidance"
    state_names = ()
    discrete_state_names = ("mode", "obstacle", "t_switch", "theta_switch", "switches")
    output_names = ("theta_ref", "mode", "cross_track_error", "clearance", "theta_ref_path")
    output_shapes = {"theta_ref": (), "mode": (), "cross_track_error": (), "clearance": (), "theta_ref_path": ()}
    feedthrough = True

    def __init__(self, path: StraightLine, obstacles: Sequence[Obstacle], *, path_gain: float = 0.02,
                 circle_gain: float = 0.012, path_speed: float = 0.05, circle_speed: float = 0.05,
                 smoothing_gain: float = 0.8, smoothing_delay: float = 2.0, sample_period: float = 0.1,
                 current_compensation: bool = False) -> None:
        for key, v in (("guidance.path_gain", path_gain), ("guidance.circle_gain", circle_gain),
                       ("guidance.path_speed", path_speed), ("guidance.circle_speed", circle_speed),
                       ("guidance.smoothing_gain", smoothing_gain), ("guidance.sample_period", sample_period)):
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{key} = {v!r}: must be a finite number > 0")
        self.path = path
        self.obstacles = tuple(obstacles)
        self.path_gain, self.circle_gain = float(path_gain), float(circle_gain)
        self.path_speed, self.circle_speed = float(path_speed), float(circle_speed)
        self.smoothing_gain, self.smoothing_delay = float(smoothing_gain), float(smoothing_delay)
        self.sample_period = float(sample_period)
        self.current_compensation = bool(current_compensation)
        self.input_names = ("position", "theta_head") + (("current_estimate", "v_rel") if current_compensation else ())
        # ν of (6.4) per obstacle: −1 when the centre is left of the path (counter-clockwise round it)
        self._nu = tuple(-1.0 if path.cross_track(o.centre) > 0 else 1.0 for o in self.obstacles)
        self._params = self._parameter_vector()

    def _parameter_vector(self) -> np.ndarray:
        head = [float(len(self.obstacles)), float(self.path.point[0]), float(self.path.point[1]),
                math.cos(self.path.angle), math.sin(self.path.angle),
                self.path_gain, self.path_speed, self.circle_gain, self.circle_speed,
                self.smoothing_gain, self.smoothing_delay, 1.0 if self.current_compensation else 0.0]
        assert len(head) == _P_OBS
        obs = [v for o, nu in zip(self.obstacles, self._nu)
               for v in (o.centre[0], o.centre[1], o.safe_radius, o.mode_change_radius, nu)]
        return np.array(head + obs, dtype=np.float64)

    def kernel(self) -> Kernel:
        return Kernel(params=self._params, outputs=set_based_outputs, update=set_based_update)

    def initial_discrete_state(self) -> np.ndarray:
        return np.array([MODE_PATH, 0.0, _NEVER, 0.0, 0.0])

    # ------------------------------------------------------------------ the equations, from Python
    @staticmethod
    def _xy(p) -> tuple[float, float]:
        return float(p[0]), float(p[1])

    def _mu(self, p, mode: int, j: int) -> np.ndarray:
        """μ of (6.4) at the position ``p`` for ``mode`` and obstacle ``j`` (m/s)."""
        return np.array(guidance_vector(self._params, *self._xy(p), int(mode), int(j)))

    @staticmethod
    def crab_heading(mu: np.ndarray, vc_hat, v_rel_speed: float) -> float:
        """Heading whose velocity through the water (speed ``v_rel_speed``) plus ``vc_hat`` points along μ."""
        return float(crab_heading_angle(float(mu[0]), float(mu[1]), float(vc_hat[0]), float(vc_hat[1]),
                                        float(v_rel_speed)))

    def references(self, p, mode: int, j: int, vc_hat=None, v_rel_speed: float = 0.0) -> tuple[float, float]:
        """(θ_ref of the given mode (6.5) — the crab heading with compensation —, direction of the
        Mode-1 field μ1), rad."""
        comp = vc_hat is not None
        vcx, vcy = (float(vc_hat[0]), float(vc_hat[1])) if comp else (0.0, 0.0)
        ref, ref1 = mode_references(self._params, *self._xy(p), int(mode), int(j), comp, vcx, vcy,
                                    float(v_rel_speed))
        return float(ref), float(ref1)

    def decide(self, p) -> tuple[int, int]:
        """Algorithm 1: (mode, obstacle index) for the position ``p`` (kinematic test, no dynamics)."""
        mode, j = decide_mode(self._params, *self._xy(p))
        return int(mode), int(j)
