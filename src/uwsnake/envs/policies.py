"""Reference policies: the thesis's controllers acting through an environment's action space.

A thesis controller is its registered stack of kernel blocks (the same blocks as the built-in
scenario named below), without the gait and the joint controller, which belong to the
environment. It runs as a :class:`~uwsnake.hardware.SampledController` at the environment's
control period (zero-order hold, its continuous states advanced by RK4 over the period with the
measurement held), measures the robot with the ideal sensors, and its command becomes the action
``(φ0, ω)``:

``ilos``
    integral LOS (3.10) → reference filter (3.13) → model-based orientation control (3.11) →
    saturated low-pass offset (Section 3.6.2), at the gait frequency of the environment
    (``ilos-complex-lateral``; ``ilos-straight-line`` on the control-oriented model). Lines only.
``vhc``
    the vector field (4.13)–(4.15) with the current observer (4.10) (``vhc-circle``, Table 4.1;
    the observer with the environment's ``observer_gain`` and a zero initial estimate): the
    action is its heading and speed references θ_ref, v_ref, for the environment's heading (4.5)
    and speed (4.6) controllers, compensators (4.2) and VHC (4.1) (``action = "heading_speed"``:
    the cascade of Fig. 4.4 with only its outer, slow loop sampled). Any path; complex model.
``set_based``
    Algorithm 1 (6.4)–(6.7) → reference filter → heading PD (6.8), at the gait frequency
    (``obstacle-on-path``); the obstacles' safe radius r_s is the obstacle radius plus the
    environment's ``clearance_margin``. Lines only.
``gait``
    Swim-v0 with ``action="offsets"`` only: zero offsets, i.e. the gait (1.3) tracked by the joint
    controller (2.46), the thesis's locomotion controller.
``random``
    uniform actions (seeded).

A saved policy (``.npz`` with ``W`` and ``b``, see :class:`LinearPolicy`) acts as
``clip(W obs + b, −1, 1)``.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Callable

import numpy as np

from ..registry import MODELS
from ..scenarios import load_scenario_data
from ..scenarios.reader import ScenarioError
from ..scenarios.run import RunScenario
from .core import EnvConfigError

__all__ = ["POLICIES", "make_policy", "ThesisPolicy", "GaitPolicy", "RandomPolicy", "LinearPolicy", "evaluate"]


class RandomPolicy:
    """Uniform random actions from the action space, seeded at :meth:`reset`."""

    name = "random"

    def reset(self, env, seed: int | None = None) -> None:
        self.space = env.action_space
        self.space.seed(seed)

    def __call__(self, obs) -> np.ndarray:
        return self.space.sample()


class GaitPolicy:
    """The thesis's open-loop locomotion controller in Swim-v0: the gait (1.3) tracked by the joint
    controller (2.46), i.e. zero joint reference offsets (``action="offsets"``)."""

    name = "gait"

    def reset(self, env, seed: int | None = None) -> None:
        if env.env_id != "uwsnake/Swim-v0" or env.opts.get("action") != "offsets":
            raise EnvConfigError("policy 'gait' is the thesis gait in uwsnake/Swim-v0 with action = 'offsets' "
                                 f"(got {env.env_id}" + (f" with action = {env.opts.get('action')!r})"
                                                         if env.env_id == "uwsnake/Swim-v0" else ")"))
        self.zero = np.zeros(env.action_space.shape, dtype=np.float32)

    def __call__(self, obs) -> np.ndarray:
        return self.zero


class LinearPolicy:
    """``a = clip(W obs + b, −1, 1)``; saved as ``.npz`` with arrays ``W`` (m, n) and ``b`` (m,)."""

    name = "linear"

    def __init__(self, W, b) -> None:
        self.W = np.asarray(W, dtype=float)
        self.b = np.asarray(b, dtype=float)

    @classmethod
    def load(cls, path) -> "LinearPolicy":
        try:
            with np.load(path) as f:
                return cls(f["W"], f["b"])
        except (OSError, KeyError, ValueError) as exc:
            raise EnvConfigError(f"POLICY = {str(path)!r}: not a saved linear policy (.npz with W and b): "
                                 f"{type(exc).__name__}: {exc}") from None

    def save(self, path) -> Path:
        from ..io import atomic_path
        path = Path(path)
        with atomic_path(path) as tmp:
            with open(tmp, "wb") as fh:
                np.savez(fh, W=self.W, b=self.b)
        return path

    def reset(self, env, seed: int | None = None) -> None:
        n_act, n_obs = env.action_space.shape[0], env.observation_space.shape[0]
        if self.W.shape != (n_act, n_obs) or self.b.shape != (n_act,):
            raise EnvConfigError(f"policy: W has shape {self.W.shape} and b {self.b.shape}; {env.env_id} needs "
                                 f"({n_act}, {n_obs}) and ({n_act},)")

    def __call__(self, obs) -> np.ndarray:
        return np.clip(self.W @ np.asarray(obs, dtype=float) + self.b, -1.0, 1.0).astype(np.float32)


class ThesisPolicy:
    """A thesis controller (see the module docstring) as a policy of a path environment."""

    def __init__(self, name: str, builtin: Callable[[str], str], lines_only: bool, output: str) -> None:
        self.name = name
        self._builtin = builtin
        self.lines_only = lines_only
        self.output = output            # "offset": φ0 at the gait frequency; "references": θ_ref and v_ref

    def _data(self, env) -> dict[str, Any]:
        from ..guidance.implicit import ImplicitLine
        if not hasattr(env, "path"):
            raise EnvConfigError(f"policy {self.name!r} follows paths: use it with uwsnake/PathFollowing-v0 or "
                                 f"uwsnake/ObstacleAvoidance-v0, not {env.env_id}")
        if self.lines_only and not isinstance(env.path, ImplicitLine):
            raise EnvConfigError(f"policy {self.name!r} needs straight paths; the episode drew a "
                                 f"{env.path.describe()['kind']} (set the option paths = ['line'])")
        o = env.opts
        _, data = load_scenario_data(self._builtin(o["model"]))
        for key in ("robot", "gait"):
            data[key] = dict(o[key])
        data["model"] = o["model"]
        data["current"] = {"velocity": list(env.current)}
        data["initial"] = {"position": [0.0, 0.0], "heading": 0.0}
        data.pop("hardware", None)
        data["duration"] = o["episode_steps"] * o["control_period"]
        data["output_step"] = data["duration"]       # the policy logs nothing
        path = env.path.describe()
        g = data.setdefault("guidance", {})
        if self.name == "ilos":
            g["path"] = {"kind": "line", "point": path["point"], "direction": path["direction"]}
        elif self.name == "set_based":
            g["path"] = {"kind": "line", "point": path["point"], "direction": path["direction"]}
            margin = float(o.get("clearance_margin", 0.5))
            g["obstacles"] = [{"centre": list(c), "safe_radius": r + margin} for c, r in env.obstacles]
            g.pop("mode_change_margin", None)
        else:
            if o.get("action") != "heading_speed":
                raise EnvConfigError(f"policy {self.name!r} gives the heading and speed references of the Chapter 4 "
                                     f"cascade: make {env.env_id} with action = 'heading_speed' (got action = "
                                     f"{o.get('action')!r})")
            g["path"] = path
            data.setdefault("joint_control", {})["kind"] = "pd"
            freq = data["gait"].pop("frequency_deg_s", None)
            freq = math.radians(freq) if freq is not None else data["gait"].pop("frequency", None)
            if freq is not None:
                data.setdefault("control", {})["lambda_dot0"] = freq
            # the observer the environment offers (its gain), starting from a zero estimate
            data["observer"] = {"kind": "current_observer", "gain": o["observer_gain"],
                                "initial_estimate": [0.0, 0.0]}
        return data

    def reset(self, env, seed: int | None = None) -> None:
        from ..control.joint import FeedbackLinearizingJointController
        from ..control.vhc import BodyShapeController, VHCGait
        from ..gaits import SinusoidalGait
        from ..hardware import SampledController
        from ..sensors import IdealSensors
        data = self._data(env)
        try:
            sc = RunScenario.from_dict(data, name=f"policy-{self.name}")
        except ScenarioError as exc:
            raise EnvConfigError(f"policy {self.name!r}: {exc}") from None
        self.env = env
        model = MODELS[sc.model].build(sc)
        blocks = list(sc.stack_entry.blocks(sc, model))
        self.sensors = next(b for b in blocks if isinstance(b, IdealSensors))
        drop = (IdealSensors, SinusoidalGait, VHCGait, FeedbackLinearizingJointController, BodyShapeController)
        if self.output == "references":      # the environment has Stages 1-2 (4.2)-(4.6); the policy is Stage 3
            from ..control.manoeuvring import HeadingController, SpeedController
            from ..control.vhc import VHCCompensators
            drop += (HeadingController, SpeedController, VHCCompensators)
        stack = [b for b in blocks if not isinstance(b, drop)]
        # the stack's explicit wiring among the kept blocks (as the hardware-like loop keeps it); a
        # source outside them is a measurement, named by its bare signal
        entry = sc.stack_entry
        connect, aliases = ((w(sc) if callable(w) else w) for w in (entry.connect, entry.aliases))
        inner = {b.name for b in stack}
        connect = {k: (v if v.partition(".")[0] in inner else v.partition(".")[2] or v)
                   for k, v in dict(connect).items() if k.partition(".")[0] in inner}
        aliases = {k: v for k, v in dict(aliases).items() if k.partition(".")[0] in inner}
        probe = self._measure()
        self.controller = SampledController(stack, period=env.stepper.dt, probe=probe, substeps=4, name="policy",
                                            connect=connect, aliases=aliases)
        self.state = self.controller.initial_inner_state()
        self.frequency = sc.gait.frequency

    def _measure(self) -> dict[str, Any]:
        env = self.env
        x = env.stepper.evaluate_signals()[env._plant].copy()
        meas = self.sensors.outputs(env.stepper.t, None, {"plant_state": x})
        meas["plant_state"] = x
        return meas

    def __call__(self, obs) -> np.ndarray:
        self.state, cmd = self.controller.step(self.env.stepper.t, self.state, self._measure())
        if self.output == "references":
            return self.env.references_to_action(float(cmd["theta_ref"]), float(cmd["v_ref"]))
        return self.env.command_to_action(float(cmd["phi0"]), self.frequency)


def _ilos_builtin(model: str) -> str:
    return "ilos-complex-lateral" if model == "complex" else "ilos-straight-line"


def _vhc_builtin(model: str) -> str:
    if model != "complex":
        raise EnvConfigError("policy 'vhc': the VHC stack (4.3) is built for the complex model; use model = "
                             "'complex'")
    return "vhc-circle"


POLICIES: dict[str, Callable[[], Any]] = {
    "ilos": lambda: ThesisPolicy("ilos", _ilos_builtin, True, "offset"),
    "vhc": lambda: ThesisPolicy("vhc", _vhc_builtin, False, "references"),
    "set_based": lambda: ThesisPolicy("set_based", lambda m: "obstacle-on-path", True, "offset"),
    "gait": GaitPolicy,
    "random": RandomPolicy,
}


def make_policy(name: str):
    """A policy by name (:data:`POLICIES`) or from a saved ``.npz`` file."""
    if name in POLICIES:
        return POLICIES[name]()
    if name.endswith(".npz") or Path(name).exists():
        if not Path(name).is_file():
            raise EnvConfigError(f"POLICY = {name!r}: no such file")
        return LinearPolicy.load(name)
    raise EnvConfigError(f"POLICY = {name!r}: must be one of {', '.join(map(repr, POLICIES))} or a saved "
                         "policy file (.npz)")


def evaluate(env, policy, *, episodes: int = 5, seed: int = 0) -> np.ndarray:
    """Returns of ``episodes`` seeded episodes (episode i reset with seed + i)."""
    returns = []
    for i in range(episodes):
        obs, _ = env.reset(seed=seed + i)
        policy.reset(env, seed=seed + i)
        total, done = 0.0, False
        while not done:
            obs, r, term, trunc, _ = env.step(policy(obs))
            total += r
            done = term or trunc
        returns.append(total)
    return np.asarray(returns)
