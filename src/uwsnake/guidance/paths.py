"""Paths for guidance laws."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["StraightLine"]


@dataclass(frozen=True)
class StraightLine:
    """A straight path through ``point`` with direction angle ``angle`` (rad, from the x axis).

    The path frame has its x axis along the path; the cross-track error is the path-frame y
    coordinate, positive to the left of the direction of travel. The thesis's path is the
    inertial x axis (``point = (0, 0)``, ``angle = 0``), where the cross-track error is p_y.
    """

    point: tuple[float, float] = (0.0, 0.0)
    angle: float = 0.0

    def __post_init__(self) -> None:
        if not (len(self.point) == 2 and all(math.isfinite(v) for v in self.point)):
            raise ValueError(f"guidance.path.point = {self.point!r}: must be two finite numbers")
        if not math.isfinite(self.angle):
            raise ValueError(f"guidance.path.direction = {self.angle!r}: must be finite")

    def to_path_frame(self, p) -> tuple[float, float]:
        """(along-track, cross-track) coordinates of the point ``p``, m."""
        c, s = math.cos(self.angle), math.sin(self.angle)
        dx, dy = p[0] - self.point[0], p[1] - self.point[1]
        return c * dx + s * dy, -s * dx + c * dy

    def cross_track(self, p) -> float:
        """Signed distance of ``p`` from the path (left positive), m."""
        return self.to_path_frame(p)[1]

    def rotate_to_path(self, v) -> np.ndarray:
        """A vector (e.g. the current) in path-frame components."""
        c, s = math.cos(self.angle), math.sin(self.angle)
        return np.array([c * v[0] + s * v[1], -s * v[0] + c * v[1]])
