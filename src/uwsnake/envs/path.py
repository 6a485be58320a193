"""``uwsnake/PathFollowing-v0`` and ``uwsnake/ObstacleAvoidance-v0`` (docs/envs.md).

The loop (kernel blocks, fused and compiled once): the compensators (4.2) with zero inputs
hold the commanded gait frequency λ̇ = ω and offset φ0 over each control period (λ̈ = 0,
φ̈0 = 0); the VHC gait (4.1) ``φ_i,ref = α g(i) sin(λ + (i−1)δ) + φ0`` turns them into joint
references with a continuous phase λ (a frequency step does not make the references jump);
the joint controller (2.46) and the robot model (2.18)/(2.33); the ideal sensors; optionally the
current observer (4.10)–(4.11).

Two action modes (option ``action``):

``"offset_frequency"`` (default)
    ``[a_φ0, a_ω]`` in [−1, 1]² sets, at each control instant, ``φ0 = a_φ0 · max_offset`` and
    ``ω = ω_min + (a_ω + 1)/2 · (ω_max − ω_min)``: it is written into the compensator states,
    which then hold it.
``"heading_speed"``
    the references of the Chapter 4 cascade: ``[a_θ, a_v]`` sets the head's heading reference
    ``θ_ref = γ(p_k) + π a_θ`` (γ(p_k) the direction of the path's tangent (4.7) at the CM at the
    control instant) and the speed reference ``v_ref = v_min + (a_v + 1)/2 · (v_max − v_min)``
    (``speed_range``), held over the period (θ̇_ref = 0). The heading controller (4.5) and the
    speed controller (4.6) (gains ``vhc_control``, Table 4.1 by default) drive the
    compensators (4.2) continuously, inside the compiled loop, as in the thesis's simulations;
    the offset φ0 is saturated at ``max_offset`` in the gait (Section 4.4.2).

The path and the obstacles only enter the observation and the reward, so a new path per episode
changes nothing compiled.

Observation: the signed distance from the path (m; for a line or circle exact, otherwise
h/|∇h|), the heading θ̄ (Def. 3; θ on the control-oriented model) relative to the path's
tangent direction (4.7) as ``sin, cos``, the velocity through the water in the head frame
``v_rel`` (4.4), θ̇_N, the φ0 and ω in force; optionally the observer's current estimate in the
head frame; for obstacle avoidance also the nearest obstacle's position in the head frame and
its clearance.

Reward per period: the progress along the path ``Δp·T(p̄)/Δt`` (m/s, T the unit tangent (4.7) at
the midpoint of the period's CM displacement) minus ``cross_track_weight · |e|`` (1/s × m) —
and for obstacle avoidance minus ``clearance_weight · max(0, clearance_margin − c)`` with c the
smallest distance from a link's CM to an obstacle's rim; touching an obstacle (c < 0) ends the
episode with ``collision_penalty``.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np

from ..control.joint import joint_controller_for
from ..control.manoeuvring import HeadingController, SpeedController
from ..control.vhc import VHCCompensators, VHCGait
from ..guidance.implicit import Circle, ImplicitLine, path_from_mapping
from ..observers import CurrentObserver
from ..registry import MODELS
from ..scenarios.reader import ScenarioError, TableReader
from ..sensors import IdealSensors
from ..sim.blocks import ClosedLoop
from .base import UWSnakeEnv, check_choice, check_number, check_range
from .blocks import HeldCommand, values_slice
from .core import EnvConfigError
from .pathbatch import (PathRows, apply_heading_speed, apply_offset_frequency, clearance_rows, observe_rows,
                        reward_rows)

__all__ = ["PathFollowingEnv", "ObstacleAvoidanceEnv", "PATH_KINDS", "PATH_ACTIONS"]

#: Path families drawn per episode.
PATH_KINDS = ("line", "circle", "implicit")
#: Action modes: the gait's offset and frequency, or the heading and speed references of the cascade.
PATH_ACTIONS = ("offset_frequency", "heading_speed")


class PathFollowingEnv(UWSnakeEnv):
    """Follow a path drawn per episode, in a current drawn per episode (see the module docstring)."""

    env_id = "uwsnake/PathFollowing-v0"
    defaults: dict[str, Any] = {
        "model": "complex",
        "robot": {},
        # α and δ of the gait; ω and φ0 are the action (Table 3.1, lateral undulation)
        "gait": {"scaling": "lateral_undulation", "amplitude_deg": 30.0, "frequency_deg_s": 110.0,
                 "phase_shift_deg": 40.0},
        "joint_control": {"kp": 20.0, "kd": 5.0},
        "solver": {"rtol": 1e-4, "atol": 1e-4},
        "action": "offset_frequency",
        "max_offset": math.radians(20.0),            # rad (m on the control-oriented model)
        "frequency_range_deg_s": (30.0, 150.0),
        "speed_range": (0.02, 0.15),                 # m/s, v_ref of action = "heading_speed"
        "vhc_control": {},                           # (4.5)-(4.6) gains, [control] kind = "vhc" keys (Table 4.1)
        "paths": ("line", "circle", "implicit"),
        "line_offset": (-1.0, 1.0),                  # m, start off the line
        "line_direction_deg": (-30.0, 30.0),         # path direction relative to the initial heading
        "circle_radius": (3.0, 5.0),                 # m
        "expressions": ("p_y - 0.5*sin(0.4*p_x)",),  # h(p_x, p_y) of implicit paths
        "cross_track_weight": 0.05,                  # 1/s
        "observe_current_estimate": False,
        "observer_gain": 0.05,                       # k_o of (4.10), 1/s
        "control_period": 0.1,
        "episode_steps": 600,
        "current_speed": (0.0, 0.05),
        "current_direction_deg": (0.0, 360.0),
        "render_mode": None,
    }
    n_obstacle_obs = 0

    def __init__(self, render_mode: str | None = None, **options: Any) -> None:
        super().__init__()
        options["render_mode"] = render_mode
        self.opts = o = self._options(options)
        self._check_options(o)
        self.render_mode = render_mode
        self.sc = sc = self._scenario()
        self.k = sc.robot.n_links - 1
        self._make_stepper(self._build)
        st = self.stepper
        self._plant = st.signal_index("plant_state")
        self._pos = st.signal_index("position")
        self._theta = st.signal_index("theta")
        self._vrel = st.signal_index("v_rel")
        self._rate = st.signal_index("theta_head_dot")
        self._head = st.signal_index("theta_head")
        self._est = st.signal_index("current_estimate") if o["observe_current_estimate"] else None
        self._i_ldot = st.state_index("compensators.lambda_dot")
        self._i_phi0 = st.state_index("compensators.phi0")
        self._i_phi0dot = st.state_index("compensators.phi0_dot")
        self._refs = values_slice(st.fused, "references") if o["action"] == "heading_speed" else None
        # the signals of a measurement, in the columns of PathRows.S (pathbatch.S_*): position, θ̄, v_rel,
        # θ̇_N, θ_N, [current estimate], [plant state]
        cols = [self._pos, self._theta, self._vrel, self._rate, self._head]
        if self._est is not None:
            cols.append(self._est)
        self._s_plant = sum(c.stop - c.start for c in cols)
        if self.n_obstacle_obs:
            cols.append(self._plant)
        self.signal_columns = np.concatenate([np.arange(c.start, c.stop) for c in cols]).astype(np.int64)
        self.rows = PathRows(1, len(self.signal_columns), self._max_obstacles())
        self._r = 0
        n_obs = 8 + (2 if self._est is not None else 0) + self.n_obstacle_obs
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(n_obs,), dtype=np.float64)
        self.current = (0.0, 0.0)
        self.path = ImplicitLine()
        self.obstacles: list[tuple[tuple[float, float], float]] = []
        self._steps = 0
        self._expr_paths: dict[str, Any] = {}

    # ------------------------------------------------------------------ options and loop
    def _check_options(self, o) -> None:
        E = self.env_id
        o["action"] = check_choice(E, "action", o["action"], PATH_ACTIONS)
        o["max_offset"] = check_number(E, "max_offset", o["max_offset"], gt=0)
        lo, hi = check_range(E, "speed_range", o["speed_range"], ge=0)
        o["speed_range"] = (lo, hi)
        o["vhc_control"] = self._read_vhc_control(o["vhc_control"])
        lo, hi = check_range(E, "frequency_range_deg_s", o["frequency_range_deg_s"], ge=0)
        if lo <= 0:
            raise EnvConfigError(f"{E}: option frequency_range_deg_s = {o['frequency_range_deg_s']!r}: "
                                 "the frequencies must be > 0")
        o["frequency_range_deg_s"] = (lo, hi)
        paths = o["paths"]
        if (isinstance(paths, str) or not isinstance(paths, (list, tuple)) or not paths
                or any(p not in PATH_KINDS for p in paths)):
            raise EnvConfigError(f"{E}: option paths = {paths!r}: must be a non-empty list of "
                                 f"{', '.join(map(repr, PATH_KINDS))}")
        o["paths"] = tuple(paths)
        o["line_offset"] = check_range(E, "line_offset", o["line_offset"])
        o["line_direction_deg"] = check_range(E, "line_direction_deg", o["line_direction_deg"])
        o["circle_radius"] = check_range(E, "circle_radius", o["circle_radius"])
        if o["circle_radius"][0] <= 0:
            raise EnvConfigError(f"{E}: option circle_radius = {o['circle_radius']!r}: radii must be > 0 (m)")
        if "implicit" in o["paths"]:
            ex = o["expressions"]
            if isinstance(ex, str) or not isinstance(ex, (list, tuple)) or not ex:
                raise EnvConfigError(f"{E}: option expressions = {ex!r}: must be a non-empty list of "
                                     "expressions h(p_x, p_y)")
            for i, text in enumerate(ex):
                try:
                    path_from_mapping(TableReader({"kind": "implicit", "h": text}, f"expressions[{i}]"))
                except (ScenarioError, ValueError) as exc:
                    raise EnvConfigError(f"{E}: option {exc}") from None
        o["cross_track_weight"] = check_number(E, "cross_track_weight", o["cross_track_weight"], ge=0)
        o["observer_gain"] = check_number(E, "observer_gain", o["observer_gain"], gt=0)
        if not isinstance(o["observe_current_estimate"], bool):
            raise EnvConfigError(f"{E}: option observe_current_estimate = {o['observe_current_estimate']!r}: "
                                 "must be true or false")

    def _read_vhc_control(self, table):
        """The ``vhc_control`` option: keys of a ``[control] kind = "vhc"`` table (scenario reader)."""
        from ..registry import read_parameters
        from ..scenarios.guidance import VHCControlSpec
        if not isinstance(table, dict):
            raise EnvConfigError(f"{self.env_id}: option vhc_control = {table!r}: must be a table (dict) of "
                                 "[control] kind = \"vhc\" keys (epsilon, k_n, k_1, k_2, k_z, k_lambda, ...)")
        data = {"kind": "vhc", **table}
        try:
            spec = read_parameters(VHCControlSpec, TableReader(data, "vhc_control"))
        except (ScenarioError, ValueError) as exc:
            raise EnvConfigError(f"{self.env_id}: option {exc}") from None
        for key in ("heading_ref", "speed_ref", "lambda_dot0", "heading_control", "speed_control"):
            if key in table or f"{key}_deg" in table or f"{key}_deg_s" in table:
                raise EnvConfigError(f"{self.env_id}: option vhc_control.{key}: not an option here (the action "
                                     "gives the references; the gait's frequency_deg_s gives λ̇(0))")
        return spec

    def _build(self, current) -> ClosedLoop:
        sc = self._scenario(current)
        model = MODELS[sc.model].build(sc)
        self.model = model
        g = sc.gait
        o = self.opts
        if o["action"] == "heading_speed":
            cs = o["vhc_control"]
            command = [HeldCommand(["theta_ref", "dtheta_ref", "v_ref"], [0, 0, 0], name="references"),
                       HeadingController(epsilon=cs.epsilon, k_n=cs.k_n, k_1=cs.k_1, k_2=cs.k_2),
                       SpeedController(k_z=cs.k_z, k_lambda=cs.k_lambda, k_i=cs.k_speed_integral,
                                       start_time=cs.speed_start_time, speed_scale=cs.speed_scale)]
            limit = cs.phi0_limit
        else:
            command = [HeldCommand(["u_lambda", "u_phi0"], [0, 0])]
            limit = math.inf
        blocks = [*command,
                  VHCCompensators(lambda_dot0=g.frequency),
                  VHCGait(g.amplitude, g.profile, g.phase_shift, phi0_limit=limit),
                  joint_controller_for(model, sc.gains),
                  IdealSensors(model, speed="v_t_rel"), model]
        if self.opts["observe_current_estimate"]:
            blocks.insert(-1, CurrentObserver(gain=self.opts["observer_gain"], z0=(0.0, 0.0)))
        return ClosedLoop(blocks, name="path_following")

    # ------------------------------------------------------------------ episode draws
    def _uniform(self, rng) -> float:
        lo, hi = rng
        return float(self.np_random.uniform(lo, hi)) if hi > lo else float(lo)

    def _draw_path(self):
        o = self.opts
        kind = o["paths"][int(self.np_random.integers(len(o["paths"])))]
        if kind == "line":
            gam = math.radians(self._uniform(o["line_direction_deg"]))
            d = self._uniform(o["line_offset"])       # the robot starts d to the left of the line
            return ImplicitLine((d * math.sin(gam), -d * math.cos(gam)), gam)
        if kind == "circle":
            r = self._uniform(o["circle_radius"])
            d = self._uniform(o["line_offset"])
            return Circle((0.0, -(r + d)), r)        # robot near the top, the tangent (4.7) runs towards +x
        text = o["expressions"][int(self.np_random.integers(len(o["expressions"])))]
        if text not in self._expr_paths:
            self._expr_paths[text] = path_from_mapping(TableReader({"kind": "implicit", "h": text}, "expressions"))
        return self._expr_paths[text]

    def _draw_obstacles(self) -> list:
        return []

    def _max_obstacles(self) -> int:
        return 0

    # ------------------------------------------------------------------ path geometry
    def path_geometry(self, p) -> tuple[float, np.ndarray]:
        """Signed distance from the path (m) and the unit tangent (4.7) at ``p``."""
        path = self.path
        f = np.asarray(path.gradient(p), dtype=float)
        norm = math.hypot(f[0], f[1])
        if not (norm > 0 and math.isfinite(norm)):
            return math.nan, np.array([math.nan, math.nan])
        if isinstance(path, (ImplicitLine, Circle)):
            dist = path.distance(p)
        else:
            dist = path.h(p) / norm
        return float(dist), np.array([f[1] / norm, -f[0] / norm])

    # ------------------------------------------------------------------ gymnasium API
    # Observation, reward and action act on rows of a PathRows (pathbatch.py), one here, one per robot in
    # a vector env (batch_step): the same compiled code, so the two agree bit for bit.
    @property
    def _measured(self):
        """(signals, position p, distance e, tangent (4.7)) at the last control instant (copies)."""
        rows, r = self.rows, self._r
        return rows.S[r].copy(), rows.S[r, :2].copy(), float(rows.dist[r]), rows.tan[r].copy()

    def _measure_rows(self, rows, lo: int, hi: int) -> None:
        """Distance and tangent of rows lo..hi-1 at their measured positions."""
        _rows_view(rows, slice(lo, hi)).geometry(rows.S[lo:hi, :2], rows.dist[lo:hi], rows.tan[lo:hi])

    def _clearance_rows(self, rows, sl):
        """Clearance and nearest obstacle of the rows ``sl`` (obstacle avoidance; here none)."""
        n = len(range(*sl.indices(rows.B)))
        return np.full(n, math.inf), np.full(n, -1, dtype=np.int64)

    def _observe_rows(self, rows, X, out, sl, c=None, j=None) -> None:
        if c is None:
            c, j = self._clearance_rows(rows, sl)
        observe_rows(rows.dist[sl], rows.tan[sl], rows.S[sl], X, self._i_phi0, self._i_ldot, self._est is not None,
                     c, j, rows.obst[sl], out)

    def _apply_rows(self, A, X, Pm, rows, sl) -> None:
        """Write the actions ``A`` (B, 2) of the rows ``sl`` into their states X or parameters Pm."""
        A = np.ascontiguousarray(A, dtype=np.float64)
        o = self.opts
        if self._refs is not None:
            lo, hi = o["speed_range"]
            apply_heading_speed(A, rows.tan[sl], Pm, self._refs.start, lo, hi)
        else:
            lo, hi = o["frequency_range_deg_s"]
            apply_offset_frequency(A, X, self._i_phi0, self._i_phi0dot, self._i_ldot, o["max_offset"], lo, hi)

    def _finish_rows(self, rows, X, P0, failed, steps, out, sl):
        """After a period: rows ``sl`` measured anew (rows.S) except the failed ones; their rewards,
        terminations, truncations and observations (into ``out``). Returns (reward, terminated,
        truncated, progress, clearance)."""
        S = rows.S[sl]
        B = S.shape[0]
        self._measure_rows(rows, sl.start or 0, (sl.start or 0) + B)
        P1 = S[:, :2]
        mid = 0.5 * (P0 + P1)
        dmid, tmid = np.empty(B), np.empty((B, 2))
        _rows_view(rows, sl).geometry(mid, dmid, tmid)
        c, j = self._clearance_rows(rows, sl)
        o = self.opts
        progress, rew = np.empty(B), np.empty(B)
        term, trunc = np.empty(B, dtype=np.bool_), np.empty(B, dtype=np.bool_)
        has_obst = self.n_obstacle_obs > 0
        reward_rows(P0, P1, tmid, rows.dist[sl], self.stepper.dt, o["cross_track_weight"], has_obst, c,
                    o.get("clearance_margin", 0.0), o.get("clearance_weight", 0.0), o.get("collision_penalty", 0.0),
                    failed, steps, o["episode_steps"], progress, rew, term, trunc)
        self._observe_rows(rows, X, out, sl, c, j)
        return rew, term, trunc, progress, c

    @staticmethod
    def batch_setup(vec) -> None:
        """Give the robots of a vector env one PathRows (each env's row a row of it)."""
        e0 = vec.envs[0]
        rows = PathRows(vec.num_envs, len(e0.signal_columns), e0._max_obstacles())
        for i, e in enumerate(vec.envs):
            e.rows, e._r = rows, i
        vec.path_rows = rows
        vec._S0 = np.empty_like(rows.S)
        vec.batch.advance_signals(e0.signal_columns, rows.S)     # the measurement, evaluated by advance

    @staticmethod
    def batch_step(vec, actions):
        """:meth:`step` of every robot of a :class:`~uwsnake.envs.vector.UWSnakeVectorEnv` at once, on the
        batch arrays (the same compiled row code as :meth:`step`)."""
        e0 = vec.envs[0]
        b, rows = vec.batch, vec.path_rows
        A = np.asarray(actions, dtype=np.float64).reshape(vec.num_envs, 2)
        e0._apply_rows(A, b.x, b.params, rows, slice(None))
        S0 = vec._S0
        S0[:] = rows.S
        P0 = S0[:, :2]
        codes = b.advance()                        # and rows.S of every robot advanced
        failed = codes != 0
        if failed.any():
            rows.S[failed] = S0[failed]            # a failed period keeps the last measurement
        vec._steps += 1
        rew, term, trunc, _, _ = e0._finish_rows(rows, b.x, P0, failed, vec._steps, vec._obs, slice(None))
        return rew, term, trunc

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.current = self._draw_current()
        self.path = self._draw_path()
        self.obstacles = self._draw_obstacles()
        self.stepper.reset(self.current_slots.params(self.current))
        self._steps = 0
        r = self._r
        self.rows.set_episode(r, self.path, self.obstacles)
        self._measure_signals()
        self._measure_rows(self.rows, r, r + 1)
        obs = np.empty((1, self.observation_space.shape[0]))
        self._observe_rows(self.rows, self.stepper.x[None, :], obs, slice(r, r + 1))
        return obs[0], {"current": self.current, "path": self.path.describe(),
                        "obstacles": [list(c) + [r_] for c, r_ in self.obstacles]}

    def _measure_signals(self) -> None:
        s = self.stepper.evaluate_signals()
        self.rows.S[self._r] = s[self.signal_columns]

    def action_to_references(self, action) -> tuple[float, float]:
        """``(θ_ref, v_ref)`` of an action in [−1, 1]² (``action = "heading_speed"``): θ_ref relative to the
        path's tangent direction γ at the CM now."""
        a = np.clip(np.asarray(action, dtype=np.float64).reshape(2), -1.0, 1.0)
        t = self._measured[3]
        gam = math.atan2(t[1], t[0]) if np.all(np.isfinite(t)) else 0.0
        lo, hi = self.opts["speed_range"]
        return gam + math.pi * float(a[0]), lo + 0.5 * (float(a[1]) + 1.0) * (hi - lo)

    def references_to_action(self, theta_ref: float, v_ref: float) -> np.ndarray:
        """The action of ``(θ_ref, v_ref)`` (clipped): the inverse of :meth:`action_to_references`."""
        from ..control.vhc import wrap_angle
        t = self._measured[3]
        gam = math.atan2(t[1], t[0]) if np.all(np.isfinite(t)) else 0.0
        lo, hi = self.opts["speed_range"]
        a = [wrap_angle(theta_ref - gam) / math.pi, 2.0 * (v_ref - lo) / (hi - lo) - 1.0 if hi > lo else 0.0]
        return np.clip(np.asarray(a, dtype=np.float32), -1.0, 1.0)

    def action_to_command(self, action) -> tuple[float, float]:
        """``(φ0, ω)`` of an action in [−1, 1]²."""
        a = np.clip(np.asarray(action, dtype=np.float64).reshape(2), -1.0, 1.0)
        lo, hi = self.opts["frequency_range_deg_s"]
        return float(a[0] * self.opts["max_offset"]), math.radians(lo + 0.5 * (a[1] + 1.0) * (hi - lo))

    def command_to_action(self, phi0: float, omega: float) -> np.ndarray:
        """The action of ``(φ0, ω)`` (clipped to the action space): the inverse of :meth:`action_to_command`."""
        lo, hi = self.opts["frequency_range_deg_s"]
        a = [phi0 / self.opts["max_offset"], 2.0 * (math.degrees(omega) - lo) / (hi - lo) - 1.0 if hi > lo else 0.0]
        return np.clip(np.asarray(a, dtype=np.float32), -1.0, 1.0)

    def step(self, action):
        self._apply(action)
        return self._finish(self.stepper.advance())

    def _apply(self, action) -> None:
        """Set the compensator (4.2) states that hold φ0 and ω over the next period, or (``action =
        "heading_speed"``) the held references θ_ref, θ̇_ref = 0, v_ref of (4.5)-(4.6)."""
        st, r = self.stepper, self._r
        A = np.asarray(action, dtype=np.float64).reshape(1, 2)
        self._apply_rows(A, st.x[None, :], st.params[None, :], self.rows, slice(r, r + 1))
        self._S0 = self.rows.S[r].copy()

    def _finish(self, code: int):
        st, rows, r = self.stepper, self.rows, self._r
        self._steps += 1
        failed = np.array([code != 0])
        if code == 0:
            self._measure_signals()
        else:
            rows.S[r] = self._S0
        obs = np.empty((1, self.observation_space.shape[0]))
        rew, term, trunc, progress, c = self._finish_rows(rows, st.x[None, :], self._S0[None, :2], failed,
                                                          np.array([self._steps]), obs, slice(r, r + 1))
        if code != 0:
            return obs[0], -1.0, True, False, {"current": self.current, "status": code}
        info = {"current": self.current, "progress": float(progress[0]), "cross_track": float(rows.dist[r])}
        if self.n_obstacle_obs:
            info["clearance"] = float(c[0])
            if c[0] < 0:
                info["collision"] = True
        if self.render_mode == "human":
            self.render()
        return obs[0], float(rew[0]), bool(term[0]), bool(trunc[0]), info


def _rows_view(rows: PathRows, sl: slice) -> PathRows:
    """The rows ``sl`` of ``rows`` as a PathRows sharing its arrays (for a geometry at other points)."""
    lo, hi, _ = sl.indices(rows.B)
    if lo == 0 and hi == rows.B:
        return rows
    v = PathRows.__new__(PathRows)
    v.B = hi - lo
    v.prm, v.expr, v.obst, v.n_obst = rows.prm[sl], rows.expr[sl], rows.obst[sl], rows.n_obst[sl]
    v.S, v.dist, v.tan, v.F = rows.S[sl], rows.dist[sl], rows.tan[sl], rows.F[sl]
    v._groups = None
    return v


class ObstacleAvoidanceEnv(PathFollowingEnv):
    """Follow a line past obstacles drawn per episode (see the module docstring)."""

    env_id = "uwsnake/ObstacleAvoidance-v0"
    defaults = {**PathFollowingEnv.defaults,
                "paths": ("line",),
                "gait": {"scaling": "lateral_undulation", "amplitude_deg": 30.0, "frequency_deg_s": 90.0,
                         "phase_shift_deg": 50.0},     # Section 6.4.1
                "line_offset": (-0.3, 0.3),
                "n_obstacles": (1, 2),
                "obstacle_distance": (4.0, 7.0),        # m along the path from the start, then 5 m apart
                "obstacle_lateral": (-0.5, 0.5),        # m from the path
                "obstacle_radius": (0.3, 0.6),          # m (the rim a link must not cross)
                "clearance_margin": 0.5,                # m
                "clearance_weight": 0.2,                # 1/s
                "collision_penalty": 10.0,
                "episode_steps": 800}
    n_obstacle_obs = 3

    def _check_options(self, o) -> None:
        super()._check_options(o)
        E = self.env_id
        lo, hi = check_range(E, "n_obstacles", o["n_obstacles"], ge=0)
        if not (float(lo).is_integer() and float(hi).is_integer()):
            raise EnvConfigError(f"{E}: option n_obstacles = {o['n_obstacles']!r}: must be two integers (low, high)")
        o["n_obstacles"] = (int(lo), int(hi))
        o["obstacle_distance"] = check_range(E, "obstacle_distance", o["obstacle_distance"], ge=0)
        o["obstacle_lateral"] = check_range(E, "obstacle_lateral", o["obstacle_lateral"])
        o["obstacle_radius"] = check_range(E, "obstacle_radius", o["obstacle_radius"])
        if o["obstacle_radius"][0] <= 0:
            raise EnvConfigError(f"{E}: option obstacle_radius = {o['obstacle_radius']!r}: radii must be > 0 (m)")
        for key in ("clearance_margin", "clearance_weight", "collision_penalty"):
            o[key] = check_number(E, key, o[key], ge=0)

    def _draw_obstacles(self) -> list:
        o = self.opts
        lo, hi = o["n_obstacles"]
        n = int(self.np_random.integers(lo, hi + 1))
        path = self.path
        if isinstance(path, ImplicitLine):
            origin = np.asarray(path.point)
            t = np.array([math.cos(path.direction), math.sin(path.direction)])
        else:                                       # along the initial tangent of another path
            origin = np.zeros(2)
            _, t = self.path_geometry(origin)
        nrm = np.array([-t[1], t[0]])
        s0 = self._uniform(o["obstacle_distance"])
        obstacles = []
        for j in range(n):
            c = origin + (s0 + 5.0 * j) * t + self._uniform(o["obstacle_lateral"]) * nrm
            obstacles.append(((float(c[0]), float(c[1])), self._uniform(o["obstacle_radius"])))
        return obstacles

    def _max_obstacles(self) -> int:
        return self.opts["n_obstacles"][1]

    def _clearance_rows(self, rows, sl):
        """Clearance (the smallest distance from a link's CM to an obstacle's rim, m) and the nearest
        obstacle of the rows ``sl``, from their measured plant states (the model's link positions, (B, 1, n)
        so that each row is computed as alone)."""
        Xp = rows.S[sl, self._s_plant:]
        L = np.ascontiguousarray(np.asarray(self.model.link_positions(Xp[:, None, :]))[:, 0])
        B = Xp.shape[0]
        c, j = np.empty(B), np.empty(B, dtype=np.int64)
        clearance_rows(L, rows.obst[sl], rows.n_obst[sl], c, j)
        return c, j

    def clearance(self, s) -> tuple[float, int]:
        """Smallest distance from a link's CM to an obstacle's rim (m), and that obstacle's index, for the
        signal buffer ``s`` (inf, −1 without obstacles)."""
        rows = PathRows(1, len(self.signal_columns), self._max_obstacles())
        rows.set_episode(0, self.path, self.obstacles)
        rows.S[0] = np.asarray(s)[self.signal_columns]
        c, j = self._clearance_rows(rows, slice(0, 1))
        return float(c[0]), int(j[0])
