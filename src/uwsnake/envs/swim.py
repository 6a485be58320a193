"""``uwsnake/Swim-v0``: learn to swim forward through the water, in a current (docs/envs.md).

The loop (kernel blocks, fused and compiled once):

- ``action = "torque"``: held joint torques (forces on the control-oriented model)
  → the robot model (2.18) or (2.33);
- ``action = "offsets"``: the gait (1.3) → plus held joint reference offsets → the joint
  controller (2.46) → the robot model;

with the ideal sensors and a :class:`~uwsnake.envs.blocks.RewardMeter` integrating the distance
through the water ``∫ v_t,rel dt`` (2.20) and the joint work ``∫ Σ|u_i φ̇_i| dt`` over each
control period.

Reward per period: ``Δs/Δt − power_cost · ΔW/Δt`` (m/s, with power_cost in (m/s)/W): the mean
forward speed through the water minus the weighted mean joint power.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np

from ..control.joint import joint_controller_for
from ..gaits import SinusoidalGait
from ..registry import MODELS
from ..sensors import IdealSensors
from ..sim.blocks import ClosedLoop
from ..sim.kernel import njit
from .base import UWSnakeEnv, check_choice, check_number
from .blocks import HeldCommand, JointEncoders, RewardMeter, values_slice

__all__ = ["SwimEnv", "ACTIONS"]

ACTIONS = ("torque", "offsets")


@njit(nogil=True)
def swim_finish_rows(X, before, i_dist, i_work, dt, power_cost, S, T, omega, codes, steps, episode_steps, obs, rew,
                     term, trunc):  # pragma: no cover - compiled
    """:meth:`SwimEnv._finish` of every robot after a period, with the same arithmetic: the observation
    (the measured signals S[r], then sin ωt, cos ωt; after a failed integration its non-finite entries 0),
    the reward ``Δs/Δt − power_cost · ΔW/Δt`` from the meter's states before (``before[r]``) and after
    (X[r]), −1 on a failure (terminated), truncation at ``episode_steps`` (``steps[r]`` counted here)."""
    m = S.shape[1]
    for r in range(X.shape[0]):
        for c in range(m):
            obs[r, c] = S[r, c]
        wt = omega * T[r]
        obs[r, m] = math.sin(wt)
        obs[r, m + 1] = math.cos(wt)
        steps[r] += 1
        if codes[r] != 0:
            rew[r] = -1.0
            term[r] = True
            trunc[r] = False
            for c in range(m + 2):
                if not math.isfinite(obs[r, c]):
                    obs[r, c] = 0.0
        else:
            speed = (X[r, i_dist] - before[r, 0]) / dt
            power = (X[r, i_work] - before[r, 1]) / dt
            rew[r] = speed - power_cost * power
            term[r] = False
            trunc[r] = steps[r] >= episode_steps


class _GaitBeneathOffsets(SinusoidalGait):
    """The gait (1.3) whose φ_ref the held offsets are added to (same kernel, renamed output)."""

    output_names = ("gait_phi_ref", "dphi_ref", "ddphi_ref")


class SwimEnv(UWSnakeEnv):
    """Forward swimming in a current.

    Observation (float64): joint coordinates φ (N−1; rad, or m on the control-oriented model),
    their rates φ̇ (N−1), the velocity through the water in the head frame ``v_rel`` (4.4) (2, m/s),
    the head's turn rate θ̇_N (rad/s), and the gait clock ``sin ωt, cos ωt``.

    Action in [−1, 1]^(N−1): the joint torques as fractions of ``max_torque`` (N·m; N on the
    control-oriented model), or with ``action = "offsets"`` the joint reference offsets as
    fractions of ``max_offset`` (rad or m), held over each control period.

    Options (``gymnasium.make("uwsnake/Swim-v0", **options)``): see :attr:`defaults`.
    """

    env_id = "uwsnake/Swim-v0"
    defaults: dict[str, Any] = {
        "model": "complex",
        "robot": {},                       # [robot] table: preset and overrides
        "gait": {"scaling": "lateral_undulation", "max_link_angle_deg": 20.0, "frequency_deg_s": 120.0,
                 "phase_shift_deg": 40.0},   # Table 2.4 Case 2
        "joint_control": {},
        "solver": {"rtol": 1e-4, "atol": 1e-4},
        "action": "torque",
        "max_torque": 2.0,                 # N m (N on the control-oriented model)
        "max_offset": math.radians(20.0),  # rad (m on the control-oriented model)
        "power_cost": 0.01,                # (m/s) per W
        "control_period": 0.1,
        "episode_steps": 200,
        "current_speed": (0.0, 0.05),      # m/s
        "current_direction_deg": (0.0, 360.0),
        "render_mode": None,
    }

    def __init__(self, render_mode: str | None = None, **options: Any) -> None:
        super().__init__()
        options["render_mode"] = render_mode
        self.opts = o = self._options(options)
        E = self.env_id
        o["action"] = check_choice(E, "action", o["action"], ACTIONS)
        o["max_torque"] = check_number(E, "max_torque", o["max_torque"], gt=0)
        o["max_offset"] = check_number(E, "max_offset", o["max_offset"], gt=0)
        o["power_cost"] = check_number(E, "power_cost", o["power_cost"], ge=0)
        self.render_mode = render_mode
        sc = self._scenario()
        self.sc = sc
        self.n_links = sc.robot.n_links
        k = self.n_links - 1
        self.k = k
        self._make_stepper(self._build)
        st = self.stepper
        self._act = values_slice(st.fused)
        self._scale = o["max_torque"] if o["action"] == "torque" else o["max_offset"]
        self._plant = st.signal_index("plant_state")
        sl = [st.signal_index(n) for n in ("phi", "dphi", "v_rel", "theta_head_dot")]
        #: where the measured part of the observation sits in the signal buffer
        self.obs_index = np.concatenate([np.arange(q.start, q.stop) for q in sl]).astype(np.int64)
        self._i_dist = st.state_index("reward_meter.distance")
        self._i_work = st.state_index("reward_meter.work")
        self._omega = sc.gait.frequency
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(k,), dtype=np.float32)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(2 * k + 5,), dtype=np.float64)
        self.current = (0.0, 0.0)
        self._steps = 0

    def _build(self, current) -> ClosedLoop:
        sc = self._scenario(current)
        model = MODELS[sc.model].build(sc)
        self.model = model
        k = sc.robot.n_links - 1
        blocks = [IdealSensors(model, speed="v_t_rel"), JointEncoders(model), RewardMeter(model), model]
        if self.opts["action"] == "torque":
            blocks.insert(0, HeldCommand(["u"], [k]))
        else:
            g = sc.gait
            blocks[:0] = [_GaitBeneathOffsets(g.amplitude, np.asarray(g.profile), g.frequency, g.phase_shift),
                          HeldCommand(["phi_ref"], [k], base="gait_phi_ref"), joint_controller_for(model, sc.gains)]
        return ClosedLoop(blocks, name="swim")

    # ------------------------------------------------------------------ gymnasium API
    def _obs(self) -> np.ndarray:
        s = self.stepper.evaluate_signals()
        wt = self._omega * self.stepper.t
        return np.concatenate([s[self.obs_index], [math.sin(wt), math.cos(wt)]])

    # ------------------------------------------------------------------ batched (vector env)
    @staticmethod
    def batch_setup(vec) -> None:
        """The measured part of the robots' observations, evaluated by the batch's advance (its threads)."""
        vec.swim_S = np.zeros((vec.num_envs, len(vec.envs[0].obs_index)))
        vec.batch.advance_signals(vec.envs[0].obs_index, vec.swim_S)

    @staticmethod
    def batch_step(vec, actions):
        """:meth:`step` of every robot of a :class:`~uwsnake.envs.vector.UWSnakeVectorEnv` at once:
        the actions written and the observations and rewards computed on the batch arrays."""
        e0 = vec.envs[0]
        b = vec.batch
        a = np.clip(np.asarray(actions, dtype=np.float64).reshape(vec.num_envs, e0.k), -1.0, 1.0)
        b.params[:, e0._act] = a * e0._scale
        cols = [e0._i_dist, e0._i_work]
        before = b.x[:, cols]
        m = len(e0.obs_index)
        S = vec.swim_S
        codes = b.advance()                      # and S, the measured part of the observations
        n = vec.num_envs
        rew, term, trunc = np.empty(n), np.empty(n, dtype=np.bool_), np.empty(n, dtype=np.bool_)
        swim_finish_rows(b.x, before, e0._i_dist, e0._i_work, b.dt, e0.opts["power_cost"], S, b.t, e0._omega, codes,
                         vec._steps, e0.opts["episode_steps"], vec._obs, rew, term, trunc)
        return rew, term, trunc

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.current = self._draw_current()
        self.stepper.reset(self.current_slots.params(self.current))
        self._steps = 0
        self._last_action = np.zeros(self.k)
        self._trace = []
        return self._obs(), {"current": self.current}

    def step(self, action):
        self._apply(action)
        return self._finish(self.stepper.advance())

    def _apply(self, action) -> None:
        """Hold the action over the next period (written into the fused parameter vector)."""
        a = np.clip(np.asarray(action, dtype=np.float64).reshape(self.k), -1.0, 1.0)
        st = self.stepper
        st.params[self._act] = a * self._scale
        self._before = (st.x[self._i_dist], st.x[self._i_work])

    def _finish(self, code: int):
        """Observation, reward, termination after the period was integrated with status ``code``."""
        st = self.stepper
        self._steps += 1
        dt = st.dt
        if code != 0:
            info = {"current": self.current, "status": code}
            return self._obs_failed(), -1.0, True, False, info
        d0, w0 = self._before
        speed = (st.x[self._i_dist] - d0) / dt
        power = (st.x[self._i_work] - w0) / dt
        reward = float(speed - self.opts["power_cost"] * power)
        truncated = self._steps >= self.opts["episode_steps"]
        if self.render_mode == "human":
            self.render()
        return self._obs(), reward, False, truncated, {"current": self.current, "speed": speed, "power": power}

    def _obs_failed(self) -> np.ndarray:
        o = self._obs()
        return np.where(np.isfinite(o), o, 0.0)
