"""What both robot models share: the plant block contract and the derived signals."""

from __future__ import annotations

from abc import abstractmethod
import math
from typing import Any, Mapping

import numpy as np

from ..params import RobotParameters
from ..sim.blocks import AbstractBlock
from .chain import ChainMatrices, chain_matrices

__all__ = ["AbstractRobotModel", "SIGNAL_UNITS", "plant_current_params"]

#: Units of the signals the models log.
SIGNAL_UNITS = {
    "p_x": "m", "p_y": "m", "v_x": "m/s", "v_y": "m/s",
    "theta": "rad", "theta_head": "rad", "theta_dot": "rad/s",
    "v_t": "m/s", "v_n": "m/s", "v_t_rel": "m/s", "v_n_rel": "m/s",
    "speed": "m/s", "speed_rel": "m/s", "current_x": "m/s", "current_y": "m/s",
}


class AbstractRobotModel(AbstractBlock):
    """A planar snake robot as a plant block.

    Input: ``u`` (joint actuation, N-1 values). Output: ``plant_state`` (the whole state,
    which controllers read). The model also turns states into the physical signals of
    Section 2.2.1 (:meth:`kinematic_signals`) and into link positions for drawing.

    Parameters
    ----------
    params : RobotParameters
    current : array_like, shape (2,), or AbstractCurrent
        Ocean current in the inertial frame, m/s: a constant ``v_c = [V_x, V_y]`` (Assumption 2) or
        a field of :mod:`uwsnake.currents` (time- or space-varying), which the plant kernels
        evaluate per link (complex model) or at the CM (control-oriented model). ``self.current``
        is its uniform part ``V``.
    position : array_like, shape (2,)
        Initial CM position, m.
    heading : float
        Initial orientation of the straight robot at rest, rad.
    """

    name = "plant"
    input_names = ("u",)
    output_names = ("plant_state",)
    feedthrough = False
    kind: str = "model"
    joint_unit: str = "rad"

    def __init__(self, params: RobotParameters, *, current=(0.0, 0.0), position=(0.0, 0.0),
                 heading: float = 0.0) -> None:
        self.params = params
        self.n = params.n_links
        self.mats: ChainMatrices = chain_matrices(self.n)
        from ..currents import as_current
        self.current_field = as_current(current)
        self.current = np.asarray(self.current_field.velocity, dtype=float)
        self.position0 = np.asarray(position, dtype=float).reshape(2)
        self.heading0 = float(heading)

    def outputs(self, t: float, x: np.ndarray, u: Mapping[str, Any]) -> dict[str, Any]:
        return {"plant_state": x}

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(f"phi_{i}" for i in range(1, self.n))

    @abstractmethod
    def joint_coordinates(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Joint coordinates and their rates, ``(phi, phi_dot)``, shape (..., N-1)."""

    @abstractmethod
    def orientation(self, x: np.ndarray) -> float:
        """θ̄ (complex, Def. 3) or θ (control-oriented, Def. 6), rad."""

    @abstractmethod
    def heading(self, x: np.ndarray) -> float:
        """θ_N (Def. 4), rad."""

    @abstractmethod
    def heading_rate(self, x: np.ndarray) -> float:
        """θ̇_N, rad/s."""

    @abstractmethod
    def cm_position(self, x: np.ndarray) -> np.ndarray:
        """CM position, m."""

    @abstractmethod
    def cm_velocity(self, x: np.ndarray) -> np.ndarray:
        """CM velocity in the inertial frame, m/s."""

    @abstractmethod
    def kinematic_signals(self, X: np.ndarray) -> dict[str, np.ndarray]:
        """Derived signals for states ``X`` of shape (T, n_states), each of shape (T,) or (T, k)."""

    @abstractmethod
    def link_positions(self, x: np.ndarray) -> np.ndarray:
        """Positions of the link CMs in the inertial frame, shape (N, 2), m."""

    def current_along(self, p: np.ndarray, t) -> np.ndarray:
        """The true current at the CM positions ``p`` (T, 2) and times ``t`` (T,), shape (T, 2), m/s."""
        if self.current_field.is_constant:
            return np.broadcast_to(self.current, np.shape(p)).copy()
        return self.current_field.at(p[..., 0], p[..., 1], t)

    def divergence_guards(self, speed_limit_bl: float) -> list:
        """The physical ranges of the state (:class:`~uwsnake.sim.guards.Guard` s; issue 15).

        ``speed_limit_bl`` (body lengths per second, ``solver.divergence_speed``) bounds every
        speed: ``v_max = speed_limit_bl · N L + 2 |v_c|`` (m/s; the robot drifts with the current),
        and every angular rate by ``v_max / l`` (a link end moving at ``v_max``, rad/s). A
        snake robot swims at well under one body length per second, so a state beyond that
        is a loop that diverged, not a manoeuvre."""
        p = self.params
        vmax = speed_limit_bl * p.body_length + 2.0 * float(np.hypot(*self.current))
        return self._guards(vmax, vmax / p.l)

    def _guards(self, vmax: float, wmax: float) -> list:
        return []

    def _velocity_signals(self, pdot: np.ndarray, heading: np.ndarray, current=None) -> dict[str, np.ndarray]:
        """v_t, v_n (2.5) and their relative counterparts (2.7), for the given heading angle; ``current``
        (T, 2) is the current at the CM (default: the constant ``self.current``)."""
        ch, sh = np.cos(heading), np.sin(heading)
        vx, vy = pdot[:, 0], pdot[:, 1]
        if current is None:
            rx, ry = vx - self.current[0], vy - self.current[1]
        else:
            rx, ry = vx - current[:, 0], vy - current[:, 1]
        extra = {} if current is None else {"current_x": current[:, 0], "current_y": current[:, 1]}
        return {**extra,
            "v_x": vx, "v_y": vy,
            "v_t": ch * vx + sh * vy, "v_n": -sh * vx + ch * vy,
            "v_t_rel": ch * rx + sh * ry, "v_n_rel": -sh * rx + ch * ry,
            "speed": np.hypot(vx, vy), "speed_rel": np.hypot(rx, ry),
        }


# ============================================================================ compiled accessors
# Both models share the positions of θ_N, p, θ̇_N in the state (complex: θ_N = x[N−1], p = x[N:N+2],
# θ̇_N = x[2N+1]; control-oriented: θ = x[N−1], p = x[N:N+2], v_θ = x[2N+1]) and the state size
# 2N + 4. Blocks that read ``plant_state`` start their parameter vector with
# :func:`plant_header` = ``[kind, N, V_x, V_y]`` and call these functions.
from ..sim.kernel import njit  # noqa: E402

#: Model kinds in compiled parameter vectors.
KIND_COMPLEX = 0
KIND_CONTROL_ORIENTED = 1
#: Length of :func:`plant_header`.
PLANT_HEADER = 4


def plant_current_params(model: "AbstractRobotModel") -> list[float]:
    """The model's packed current field (:func:`uwsnake.currents.current_at` reads it), for kernels
    that need the true current at the robot (relative-velocity sensors)."""
    return [float(a) for a in model.current_field.packed()]


def plant_header(model: "AbstractRobotModel") -> list[float]:
    """``[kind, N, V_x, V_y]``: what a compiled kernel needs to read the model's state."""
    kind = KIND_COMPLEX if model.kind == "complex" else KIND_CONTROL_ORIENTED
    return [float(kind), float(model.n), float(model.current[0]), float(model.current[1])]


@njit(inline="always")
def plant_orientation(kind, n, xp):  # pragma: no cover - compiled
    """θ̄ (2.3) of the complex model, θ (Def. 6) of the control-oriented one, rad."""
    if kind == KIND_COMPLEX:
        acc = 0.0
        for i in range(n):
            acc += xp[i]
        return acc / n
    return xp[n - 1]


@njit(inline="always")
def plant_heading(kind, n, xp):  # pragma: no cover - compiled
    """θ_N (Def. 4), rad (θ for the control-oriented model)."""
    return xp[n - 1]


@njit(inline="always")
def plant_heading_rate(kind, n, xp):  # pragma: no cover - compiled
    """θ̇_N, rad/s."""
    return xp[2 * n + 1]


@njit(inline="always")
def plant_position(kind, n, xp):  # pragma: no cover - compiled
    """CM position ``(p_x, p_y)``, m."""
    return xp[n], xp[n + 1]


@njit
def plant_velocity(kind, n, xp):  # pragma: no cover - compiled
    """CM velocity ``(ṗ_x, ṗ_y)`` in the inertial frame, m/s ((2.33c, d) for the control-oriented model)."""
    if kind == KIND_COMPLEX:
        return xp[2 * n + 2], xp[2 * n + 3]
    k = n - 1
    th = xp[k]
    vt = xp[2 * k + 4]
    vn = xp[2 * k + 5]
    c = math.cos(th)
    s = math.sin(th)
    return vt * c - vn * s, vt * s + vn * c


@njit(inline="always")
def plant_joint(kind, n, xp, i):  # pragma: no cover - compiled
    """Joint ``i`` (0-based) coordinate and rate ``(φ_i, φ̇_i)``: (2.1) ``θ_{i+1} − θ_i`` for the
    complex model (rad), the prismatic coordinate for the control-oriented one (m)."""
    if kind == KIND_COMPLEX:
        return xp[i + 1] - xp[i], xp[n + 3 + i] - xp[n + 2 + i]
    return xp[i], xp[n + 2 + i]


@njit
def plant_joints(kind, n, xp, phi, dphi):  # pragma: no cover - compiled
    """Joint coordinates and rates into ``phi``, ``dphi`` (N−1 each), :func:`plant_joint`."""
    for i in range(n - 1):
        phi[i], dphi[i] = plant_joint(kind, n, xp, i)
