"""Set-based path following with obstacle avoidance, thesis Chapter 6 (Algorithm 1, (6.4)–(6.7)).

Decisions (see docs/thesis-decisions.md):

* The tangent matrix in (6.3)/(6.4) is ``J = [[0, 1], [−1, 0]]`` as in (4.7) (the printed
  ``[[0, 1], [1, 0]]`` is not a rotation); (6.5) and (6.6) use ``atan2`` and angle differences
  are wrapped to (−π, π] before they are compared with π/2.
* Mode 1 follows any straight path (h1 = signed cross-track distance); ν = −1 in Mode 2 when the
  obstacle centre lies left of the path (p_o,y > 0 for the x axis): the shorter way round.
* Algorithm 1 runs as a sampled block (10 Hz by default, as in Section 6.4): the mode, the active
  obstacle, the time of the last switch and the reference at that switch are its declared,
  held states. Whether Mode 1 is safe is decided from the Mode-1 reference, not from the
  blended output.
* The smoothing (6.7) blends from the reference output at the last switch (frozen) to the
  reference of the active mode, so the output is continuous at every switch; the angle
  difference is wrapped.
* With ``current_compensation`` (beyond the thesis), μ of (6.4) is read as the desired direction
  of travel over ground, and the heading is the crab heading that produces it with the
  measured speed through the water V_r = |v_rel| and the estimated current v̂_c:
  ``w = λ μ̂ − v̂_c`` with ``|w| = V_r``, i.e. ``λ = μ̂·v̂_c + √((μ̂·v̂_c)² − |v̂_c|² + V_r²)``, and
  θ_ref = atan2(w). (Subtracting v̂_c from μ as in (4.13) presumes a speed controller that
  makes |w| = |μ|; Chapter 6 has none.) Where the current is too strong for that, λ = μ̂·v̂_c
  cancels the cross component only. The safety test of Algorithm 1 still uses μ: it is the
  direction the robot is meant to move in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np

from ..control.vhc import wrap_angle
from ..sim.blocks import AbstractBlock
from .paths import StraightLine

__all__ = ["Obstacle", "SetBasedGuidance", "smoothing", "check_layout", "MODE_PATH", "MODE_AVOID"]

MODE_PATH, MODE_AVOID = 1, 2
_NEVER = -1.0e9          # "time of the last switch" before any switch (a finite state value)
_J = np.array([[0.0, 1.0], [-1.0, 0.0]])


@dataclass(frozen=True)
class Obstacle:
    """A circular obstacle: centre (m), safe radius r_s and mode change radius r_m > r_s (m)."""

    centre: tuple[float, float]
    safe_radius: float
    mode_change_radius: float


def smoothing(t: float, t_switch: float, *, gain: float = 0.8, delay: float = 2.0) -> float:
    """(6.7): ``f_s = ½ tanh(gain (t − t_switch − delay)) + ½`` (1 long after a switch)."""
    return 0.5 * math.tanh(gain * (t - t_switch - delay)) + 0.5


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


class SetBasedGuidance(AbstractBlock):
    """Algorithm 1 with the guidance law (6.4)–(6.5) and the smoothing (6.7).

    Inputs ``position`` (CM), ``theta_head``; with compensation also ``current_estimate`` and
    ``v_rel``.
    Outputs ``theta_ref`` (smoothed, the representative nearest θ_N), ``mode``,
    ``cross_track_error``, ``clearance`` (distance to the nearest obstacle centre minus its safe
    radius), ``theta_ref_path`` (direction of the Mode-1 field, which the safety test uses). Held states ``mode``, ``obstacle``,
    ``t_switch``, ``theta_switch``, ``switches``.
    """

    name = "guidance"
    state_names = ("mode", "obstacle", "t_switch", "theta_switch", "switches")
    output_names = ("theta_ref", "mode", "cross_track_error", "clearance", "theta_ref_path")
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
        c, s = math.cos(path.angle), math.sin(path.angle)
        self._grad1 = np.array([-s, c])       # ∇h1 for h1 = cross-track distance (|∇h1| = 1)
        # ν of (6.4) per obstacle: −1 when the centre is left of the path (counter-clockwise round it)
        self._nu = tuple(-1.0 if path.cross_track(o.centre) > 0 else 1.0 for o in self.obstacles)

    # ------------------------------------------------------------------ the guidance law (6.4)
    def _mu(self, p, mode: int, j: int) -> np.ndarray:
        if mode == MODE_PATH:
            h = self.path.cross_track(p)
            g = self._grad1
            mu = -g * self.path_gain * h + (_J @ g) * self.path_speed
        else:
            o = self.obstacles[j]
            d = np.array([p[0] - o.centre[0], p[1] - o.centre[1]])
            h = float(d @ d) - o.safe_radius ** 2
            g = 2.0 * d
            n2 = float(g @ g)
            mu = -g / n2 * self.circle_gain * h + self._nu[j] * (_J @ g) * self.circle_speed / math.sqrt(n2)
        return mu

    @staticmethod
    def crab_heading(mu: np.ndarray, vc_hat, v_rel_speed: float) -> float:
        """Heading whose velocity through the water (speed ``v_rel_speed``) plus ``vc_hat`` points along μ."""
        mu_hat = mu / math.hypot(mu[0], mu[1])
        vc = np.asarray(vc_hat, dtype=float)
        a = float(mu_hat @ vc)
        disc = a * a - float(vc @ vc) + v_rel_speed * v_rel_speed
        lam = a + math.sqrt(disc) if disc > 0 else a
        w = lam * mu_hat - vc
        return math.atan2(w[1], w[0])

    def references(self, p, mode: int, j: int, vc_hat=None, v_rel_speed: float = 0.0) -> tuple[float, float]:
        """(θ_ref of the given mode (6.5) — the crab heading with compensation —, direction of the
        Mode-1 field μ1), rad."""
        mu = self._mu(p, mode, j)
        ref = math.atan2(mu[1], mu[0]) if vc_hat is None else self.crab_heading(mu, vc_hat, v_rel_speed)
        mu1 = mu if mode == MODE_PATH else self._mu(p, MODE_PATH, 0)
        return ref, math.atan2(mu1[1], mu1[0])

    def decide(self, p) -> tuple[int, int]:
        """Algorithm 1: (mode, obstacle index) for the position ``p`` (kinematic test, no dynamics)."""
        mu1 = self._mu(p, MODE_PATH, 0)
        ref1 = math.atan2(mu1[1], mu1[0])
        for j, o in enumerate(self.obstacles):
            sigma = math.hypot(p[0] - o.centre[0], p[1] - o.centre[1])
            if sigma >= o.mode_change_radius:
                continue
            theta_o = math.atan2(p[1] - o.centre[1], p[0] - o.centre[0])          # (6.6)
            if abs(wrap_angle(ref1 - theta_o)) > math.pi / 2:                     # Mode 1 unsafe
                return MODE_AVOID, j
        return MODE_PATH, 0

    # ------------------------------------------------------------------ block interface
    def initial_state(self) -> np.ndarray:
        return np.array([MODE_PATH, 0.0, _NEVER, 0.0, 0.0])

    def derivatives(self, t: float, x: np.ndarray, u: Mapping[str, Any]) -> np.ndarray:
        return np.zeros(5)

    def _output(self, t, x, u) -> dict[str, Any]:
        p = u["position"]
        mode, j = int(x[0]), int(x[1])
        if self.current_compensation:
            ref, ref1 = self.references(p, mode, j, u["current_estimate"], float(np.hypot(*u["v_rel"])))
        else:
            ref, ref1 = self.references(p, mode, j)
        fs = smoothing(t, x[2], gain=self.smoothing_gain, delay=self.smoothing_delay)
        out = ref + (1.0 - fs) * wrap_angle(x[3] - ref)
        th_n = u["theta_head"]
        near = th_n - wrap_angle(th_n - out)
        clearance = min((math.hypot(p[0] - o.centre[0], p[1] - o.centre[1]) - o.safe_radius
                         for o in self.obstacles), default=math.inf)
        return {"theta_ref": near, "mode": float(mode), "cross_track_error": self.path.cross_track(p),
                "clearance": clearance, "theta_ref_path": ref1}

    def outputs(self, t: float, x: np.ndarray, u: Mapping[str, Any]) -> dict[str, Any]:
        return self._output(t, x, u)

    def update(self, t: float, x: np.ndarray, u: Mapping[str, Any]) -> np.ndarray:
        mode, j = self.decide(u["position"])
        if mode == int(x[0]) and (mode == MODE_PATH or j == int(x[1])):
            return x
        before = self._output(t, x, u)["theta_ref"]           # continuous output across the switch
        return np.array([mode, j, t, before, x[4] + 1.0])
