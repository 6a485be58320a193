"""Paths for guidance laws.

The path-frame coordinates of a straight line are one compiled function,
:func:`straight_line_path_frame`; the guidance kernels (:mod:`uwsnake.guidance.ilos`) and the
Python methods of :class:`StraightLine` (used by other guidance laws, metrics and tests) all
call it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..sim.kernel import njit

__all__ = ["StraightLine", "straight_line_path_frame"]


@njit
def straight_line_path_frame(px, py, point_x, point_y, angle):  # pragma: no cover - compiled
    """Path-frame coordinates ``(along-track, cross-track)`` of the point ``(px, py)``, m.

    The path is the straight line through ``(point_x, point_y)`` (m) with direction ``angle``
    (rad, from the inertial x axis): ``[s, e] = R_γᵀ (p − p_0)``, i.e.
    ``s = cos γ Δx + sin γ Δy`` and ``e = −sin γ Δx + cos γ Δy``. The cross-track error ``e``
    is positive to the left of the direction of travel; for the thesis's path (the x axis,
    Chapter 3) it is ``e = p_y``.
    """
    c = math.cos(angle)
    s = math.sin(angle)
    dx = px - point_x
    dy = py - point_y
    return c * dx + s * dy, -s * dx + c * dy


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

    def parameters(self) -> list[float]:
        """``[point_x, point_y, angle]``: the path's part of a kernel parameter vector (m, m, rad)."""
        return [float(self.point[0]), float(self.point[1]), float(self.angle)]

    def to_path_frame(self, p) -> tuple[float, float]:
        """(along-track, cross-track) coordinates of the point ``p``, m (:func:`straight_line_path_frame`)."""
        s, e = straight_line_path_frame(float(p[0]), float(p[1]), float(self.point[0]), float(self.point[1]),
                                        float(self.angle))
        return float(s), float(e)

    def cross_track(self, p) -> float:
        """Signed distance of ``p`` from the path (left positive), m."""
        return self.to_path_frame(p)[1]

    def rotate_to_path(self, v) -> np.ndarray:
        """A vector (e.g. the current) in path-frame components (the rotation of
        :func:`straight_line_path_frame` without the translation)."""
        s, e = straight_line_path_frame(float(v[0]), float(v[1]), 0.0, 0.0, float(self.angle))
        return np.array([s, e])
