"""What every uwsnake environment shares: options, the scenario behind it, the current per episode.

An environment is a scenario (the same tables as a scenario file: ``model``, ``robot``,
``gait``, ``joint_control``, ``solver``), whose closed loop is built from the registered kernel
blocks and fused once (:class:`~uwsnake.envs.core.LoopStepper`), plus the environment's options
(control period, episode length, current range, reward weights). Per episode only parameter
values change (the current, a path, obstacles), never the structure, so the compiled loop is
reused for every episode.
"""

from __future__ import annotations

import copy
import math
from typing import Any, Callable, Mapping, Sequence

import gymnasium as gym
import numpy as np

from ..registry import MODELS
from ..scenarios.reader import ScenarioError
from ..scenarios.run import RunScenario
from ..sim.blocks import ClosedLoop
from .core import EnvConfigError, LoopStepper

__all__ = ["UWSnakeEnv", "check_range", "check_number", "check_choice", "CurrentSlots"]


def check_number(env: str, key: str, value: Any, *, gt: float | None = None, ge: float | None = None,
                 integer: bool = False) -> float:
    """A finite number option, else :class:`EnvConfigError` naming it."""
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    if ok and integer:
        ok = float(value).is_integer()
    if ok and gt is not None:
        ok = value > gt
    if ok and ge is not None:
        ok = value >= ge
    if not ok:
        what = "an integer" if integer else "a finite number"
        bound = f" > {gt:g}" if gt is not None else (f" >= {ge:g}" if ge is not None else "")
        raise EnvConfigError(f"{env}: option {key} = {value!r}: must be {what}{bound}")
    return int(value) if integer else float(value)


def check_range(env: str, key: str, value: Any, *, ge: float | None = None) -> tuple[float, float]:
    """A ``(low, high)`` option with low <= high, else :class:`EnvConfigError` naming it."""
    try:
        lo, hi = value
    except (TypeError, ValueError):
        raise EnvConfigError(f"{env}: option {key} = {value!r}: must be a pair (low, high)") from None
    lo = check_number(env, key, lo, ge=ge)
    hi = check_number(env, key, hi, ge=ge)
    if hi < lo:
        raise EnvConfigError(f"{env}: option {key} = {value!r}: low must be <= high")
    return lo, hi


def check_choice(env: str, key: str, value: Any, allowed: Sequence[str]) -> str:
    if value not in allowed:
        raise EnvConfigError(f"{env}: option {key} = {value!r}: must be one of {', '.join(map(repr, allowed))}")
    return value


class CurrentSlots:
    """Where the current (V_x, V_y) appears in a loop structure's fused parameter vector.

    The loop is built at two generic currents; the entries that differ must equal V_x or V_y
    (the plant header and the model's parameters hold the current as it is). A third build
    confirms it. :meth:`params` then gives the parameter vector for any current without
    rebuilding the loop; where the check fails (a block derives a quantity from the current),
    :meth:`params` rebuilds.
    """

    def __init__(self, build: Callable[[tuple[float, float]], ClosedLoop]) -> None:
        from ..sim.fuse import fuse
        self.build = build
        a, b = (0.0123456789, -0.0234567891), (-0.0345678912, 0.0456789123)
        pa, pb = fuse(build(a)).params, fuse(build(b)).params
        diff = np.nonzero(pa != pb)[0]
        self.ix = [int(i) for i in diff if pa[i] == a[0] and pb[i] == b[0]]
        self.iy = [int(i) for i in diff if pa[i] == a[1] and pb[i] == b[1]]
        self.base = pa.copy()
        self.exact = len(self.ix) + len(self.iy) == len(diff)
        if self.exact:
            c = (0.0567891234, 0.0678912345)
            self.exact = bool(np.array_equal(self.params(c), fuse(build(c)).params))

    def params(self, current: tuple[float, float]) -> np.ndarray:
        from ..sim.fuse import fuse
        if not self.exact:
            return fuse(self.build(current)).params.copy()
        p = self.base.copy()
        p[self.ix] = current[0]
        p[self.iy] = current[1]
        return p


class UWSnakeEnv(gym.Env):
    """Base of the uwsnake environments (see :mod:`uwsnake.envs`)."""

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 10}
    env_id = "uwsnake"
    #: option -> default, for the checks and the docs
    defaults: dict[str, Any] = {}

    def _options(self, options: Mapping[str, Any]) -> dict[str, Any]:
        unknown = sorted(set(options) - set(self.defaults))
        if unknown:
            from difflib import get_close_matches
            k = unknown[0]
            near = get_close_matches(k, list(self.defaults), n=1)
            hint = f" (did you mean {near[0]!r}?)" if near else ""
            raise EnvConfigError(f"{self.env_id}: unknown option {k!r}{hint}; options are "
                                 f"{', '.join(sorted(self.defaults))}")
        o = copy.deepcopy(self.defaults)
        o.update(copy.deepcopy(dict(options)))
        E = self.env_id
        o["model"] = check_choice(E, "model", o["model"], tuple(MODELS.kinds()))
        o["control_period"] = check_number(E, "control_period", o["control_period"], gt=0)
        o["episode_steps"] = check_number(E, "episode_steps", o["episode_steps"], gt=0, integer=True)
        o["current_speed"] = check_range(E, "current_speed", o["current_speed"], ge=0)
        o["current_direction_deg"] = check_range(E, "current_direction_deg", o["current_direction_deg"])
        if o["render_mode"] is not None:
            check_choice(E, "render_mode", o["render_mode"], tuple(self.metadata["render_modes"]))
        for key in ("robot", "gait", "joint_control", "solver"):
            if not isinstance(o[key], Mapping):
                raise EnvConfigError(f"{E}: option {key} = {o[key]!r}: must be a table (dict) of scenario keys")
        return o

    def _scenario(self, current=(0.0, 0.0), extra: Mapping[str, Any] | None = None) -> RunScenario:
        """The scenario of the options (the tables of a scenario file), validated by the reader."""
        o = self.opts
        duration = o["episode_steps"] * o["control_period"]
        # an environment logs nothing: one output point (no output-grid size limit on episode_steps)
        data: dict[str, Any] = {"model": o["model"], "duration": duration, "output_step": duration,
                                "robot": dict(o["robot"]), "gait": dict(o["gait"]),
                                "joint_control": dict(o["joint_control"]), "solver": dict(o["solver"]),
                                "current": {"velocity": [float(current[0]), float(current[1])]}}
        data.update(copy.deepcopy(dict(extra or {})))
        try:
            return RunScenario.from_dict(data, name=self.env_id)
        except ScenarioError as exc:
            raise EnvConfigError(f"{self.env_id}: {exc}") from None

    def _draw_current(self) -> tuple[float, float]:
        lo, hi = self.opts["current_speed"]
        dlo, dhi = self.opts["current_direction_deg"]
        speed = float(self.np_random.uniform(lo, hi)) if hi > lo else lo
        ang = math.radians(float(self.np_random.uniform(dlo, dhi)) if dhi > dlo else dlo)
        return speed * math.cos(ang), speed * math.sin(ang)

    def _make_stepper(self, build: Callable[[tuple[float, float]], ClosedLoop]) -> None:
        from .core import COMPILED_METHODS
        sc = self._scenario()
        if sc.solver.method not in COMPILED_METHODS:
            raise EnvConfigError(f"{self.env_id}: option solver.method = {sc.solver.method!r}: an environment steps "
                                 f"with a compiled integrator, one of {', '.join(map(repr, COMPILED_METHODS))}")
        self.stepper = LoopStepper(build((0.0, 0.0)), sc.solver, self.opts["control_period"])
        self.current_slots = CurrentSlots(build)
        self.solver = sc.solver

    # ------------------------------------------------------------------ rendering
    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        from .render import render_frame
        return render_frame(self)

    def close(self):
        fig = getattr(self, "_figure", None)
        if fig is not None:
            import matplotlib.pyplot as plt
            plt.close(fig)
            self._figure = None
