"""Vector environments: many robots stepped in one compiled call per worker thread (docs/envs.md).

:class:`UWSnakeVectorEnv` holds ``num_envs`` copies of an environment, whose loops are the rows of
one :class:`~uwsnake.envs.core.BatchStepper`: every ``step`` writes each robot's action, then
advances all robots with one compiled, GIL-free call per thread (each robot with its own
adaptive steps, as :meth:`~uwsnake.sim.fuse.FusedLoop.simulate_batch`), then computes each
robot's observation and reward. Episodes that end are reset at the next ``step`` (Gymnasium's
``AutoresetMode.NEXT_STEP``: that step returns the first observation of the new episode, reward 0).

``gymnasium.make_vec("uwsnake/Swim-v0", num_envs=64, vectorization_mode="vector_entry_point")``
or :func:`make_vector_env`.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .core import BatchStepper

__all__ = ["UWSnakeVectorEnv", "make_vector_env", "swim_vector", "path_following_vector",
           "obstacle_avoidance_vector"]


class UWSnakeVectorEnv(VectorEnv):
    """``num_envs`` robots of one uwsnake environment, batched (see the module docstring)."""

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": ["rgb_array"]}

    def __init__(self, env_id: str, num_envs: int, *, workers: int | None = None, **options: Any) -> None:
        from . import ENV_IDS
        from .core import EnvConfigError
        if env_id not in ENV_IDS:
            raise EnvConfigError(f"env_id = {env_id!r}: must be one of {', '.join(ENV_IDS)}")
        if not (isinstance(num_envs, int) and num_envs >= 1):
            raise EnvConfigError(f"num_envs = {num_envs!r}: must be an integer >= 1")
        if workers is not None and not (isinstance(workers, int) and not isinstance(workers, bool) and workers >= 1):
            raise EnvConfigError(f"workers = {workers!r}: must be an integer >= 1 (threads), or None (one per core)")
        options.pop("render_mode", None)
        self.envs = [gym.make(env_id, **options).unwrapped for _ in range(num_envs)]
        self.num_envs = num_envs
        self.batch = BatchStepper([e.stepper for e in self.envs], workers=workers)
        e0 = self.envs[0]
        self.single_observation_space = e0.observation_space
        self.single_action_space = e0.action_space
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.spec = e0.spec
        self.render_mode = None
        n_obs = self.single_observation_space.shape[0]
        self._obs = np.zeros((num_envs, n_obs), dtype=np.float64)
        self._rew = np.zeros(num_envs)
        self._term = np.zeros(num_envs, dtype=bool)
        self._trunc = np.zeros(num_envs, dtype=bool)
        self._autoreset = np.zeros(num_envs, dtype=bool)
        self._steps = np.zeros(num_envs, dtype=np.int64)
        self._batch_step = getattr(type(e0), "batch_step", None)
        setup = getattr(type(e0), "batch_setup", None)
        if setup is not None:                     # e.g. the path environments' per-robot rows
            setup(self)

    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None):
        if seed is None:
            seeds = [None] * self.num_envs
        elif isinstance(seed, int):
            seeds = [seed + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
        super().reset(seed=seeds[0])
        for i, (e, s) in enumerate(zip(self.envs, seeds)):
            self._obs[i], _ = e.reset(seed=s)
        self._autoreset[:] = False
        self._steps[:] = 0
        return self._obs.copy(), {}

    def step(self, actions):
        actions = np.asarray(actions)
        self.batch.skip[:] = self._autoreset      # robots reset now are not integrated first
        if self._batch_step is not None:          # observations and rewards on the batch arrays
            self._rew[:], self._term[:], self._trunc[:] = self._batch_step(self, actions)
            for i in np.nonzero(self._autoreset)[0]:
                self._obs[i], _ = self.envs[i].reset()
                self._rew[i], self._term[i], self._trunc[i] = 0.0, False, False
                self._steps[i] = 0
            self._autoreset[:] = self._term | self._trunc
            return self._obs.copy(), self._rew.copy(), self._term.copy(), self._trunc.copy(), {}
        for i, e in enumerate(self.envs):
            e._apply(actions[i])
        codes = self.batch.advance()
        for i, e in enumerate(self.envs):
            if self._autoreset[i]:
                self._obs[i], _ = e.reset()
                self._rew[i], self._term[i], self._trunc[i] = 0.0, False, False
            else:
                self._obs[i], self._rew[i], self._term[i], self._trunc[i], _ = e._finish(int(codes[i]))
        self._autoreset[:] = self._term | self._trunc
        return self._obs.copy(), self._rew.copy(), self._term.copy(), self._trunc.copy(), {}

    def close_extras(self, **kwargs) -> None:
        self.batch.close()
        for e in self.envs:
            e.close()


def make_vector_env(env_id: str, num_envs: int = 1, **options: Any) -> UWSnakeVectorEnv:
    return UWSnakeVectorEnv(env_id, num_envs, **options)


def swim_vector(num_envs: int = 1, **options: Any) -> UWSnakeVectorEnv:
    return UWSnakeVectorEnv("uwsnake/Swim-v0", num_envs, **options)


def path_following_vector(num_envs: int = 1, **options: Any) -> UWSnakeVectorEnv:
    return UWSnakeVectorEnv("uwsnake/PathFollowing-v0", num_envs, **options)


def obstacle_avoidance_vector(num_envs: int = 1, **options: Any) -> UWSnakeVectorEnv:
    return UWSnakeVectorEnv("uwsnake/ObstacleAvoidance-v0", num_envs, **options)
