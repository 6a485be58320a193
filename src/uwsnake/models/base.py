"""What both robot models share: the plant block contract and the derived signals."""

from __future__ import annotations

from abc import abstractmethod
from typing import Any, Mapping

import numpy as np

from ..params import RobotParameters
from ..sim.blocks import AbstractBlock
from .chain import ChainMatrices, chain_matrices

__all__ = ["AbstractRobotModel", "SIGNAL_UNITS"]

#: Units of the signals the models log.
SIGNAL_UNITS = {
    "p_x": "m", "p_y": "m", "v_x": "m/s", "v_y": "m/s",
    "theta": "rad", "theta_head": "rad", "theta_dot": "rad/s",
    "v_t": "m/s", "v_n": "m/s", "v_t_rel": "m/s", "v_n_rel": "m/s",
    "speed": "m/s", "speed_rel": "m/s",
}


class AbstractRobotModel(AbstractBlock):
    """A planar snake robot as a plant block.

    Input: ``u`` (joint actuation, N-1 values). Output: ``plant_state`` (the whole state,
    which controllers read). The model also turns states into the physical signals of
    Section 2.2.1 (:meth:`kinematic_signals`) and into link positions for drawing.

    Parameters
    ----------
    params : RobotParameters
    current : array_like, shape (2,)
        Constant ocean current ``v_c = [V_x, V_y]`` in the inertial frame, m/s (Assumption 2).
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
        self.current = np.asarray(current, dtype=float).reshape(2)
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

    def _velocity_signals(self, pdot: np.ndarray, heading: np.ndarray) -> dict[str, np.ndarray]:
        """v_t, v_n (2.5) and their relative counterparts (2.7), for the given heading angle."""
        ch, sh = np.cos(heading), np.sin(heading)
        vx, vy = pdot[:, 0], pdot[:, 1]
        rx, ry = vx - self.current[0], vy - self.current[1]
        return {
            "v_x": vx, "v_y": vy,
            "v_t": ch * vx + sh * vy, "v_n": -sh * vx + ch * vy,
            "v_t_rel": ch * rx + sh * ry, "v_n_rel": -sh * rx + ch * ry,
            "speed": np.hypot(vx, vy), "speed_rel": np.hypot(rx, ry),
        }
