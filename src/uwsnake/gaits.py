"""Sinusoidal gaits (thesis (1.3), (2.44)) and the amplitude mappings of Propositions 2.1 and 2.2.

Phase convention (erratum to (2.48)): the reference is ``α g(i) sin(ωt + (i−1)δ) + φ0`` as in
(1.3) and (2.49); with it the body wave travels from the head (link N) to the tail and the
robot swims head first.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

from .sim.blocks import AbstractBlock

__all__ = [
    "amplitude_profile",
    "PROFILES",
    "OffsetSchedule",
    "SinusoidalGait",
    "joint_amplitude_complex",
    "joint_amplitude_control_oriented",
    "OffsetInputGait",
]

#: Named amplitude profiles g(i), i = 1..N-1.
PROFILES = ("lateral_undulation", "eel_like", "exponential")


def amplitude_profile(scaling: str | Sequence[float], n_links: int) -> np.ndarray:
    """The amplitude scaling g(i), i = 1..N−1, of the gait (1.3).

    Parameters
    ----------
    scaling
        ``"lateral_undulation"`` (g = 1, (1.2)), ``"eel_like"`` (g = (N−i)/(N+1)),
        ``"exponential"`` (g = e^{−0.11 i}, Section 4.3.2), or a list of N−1 numbers.
    n_links
        Number of links N.
    """
    i = np.arange(1, n_links)
    if isinstance(scaling, str):
        if scaling == "lateral_undulation":
            return np.ones(n_links - 1)
        if scaling == "eel_like":
            return (n_links - i) / (n_links + 1.0)
        if scaling == "exponential":
            return np.exp(-0.11 * i)
        raise ValueError(f"gait.scaling = {scaling!r}: must be one of {', '.join(PROFILES)} "
                         f"or a list of {n_links - 1} numbers")
    g = np.asarray(scaling, dtype=float)
    if g.shape != (n_links - 1,) or not np.all(np.isfinite(g)):
        raise ValueError(f"gait.scaling = {list(scaling)!r}: a list must have N-1 = {n_links - 1} "
                         "finite numbers")
    return g


def joint_amplitude_complex(max_link_angle: float, phase_shift: float) -> float:
    """Joint-angle amplitude for a maximal link angle, Proposition 2.1 (2.37): ``α = 2 sin(δ/2) θ_max``, rad."""
    return 2.0 * math.sin(phase_shift / 2.0) * max_link_angle


def joint_amplitude_control_oriented(max_link_angle: float, phase_shift: float, link_length: float) -> float:
    """Joint-coordinate amplitude, Proposition 2.2 (2.43): ``a = 2 l cos(δ/2) sin θ_max`` = ``L cos(δ/2) sin θ_max``, m."""
    return link_length * math.cos(phase_shift / 2.0) * math.sin(max_link_angle)


@dataclass(frozen=True)
class OffsetSchedule:
    """A piecewise-constant joint offset φ0(t).

    ``segments`` holds ``(start, end, value)``: φ0 = value for start <= t < end, and
    ``default`` elsewhere (later segments win where they overlap). Units are those of the
    joint coordinates (rad for the complex model, m for the control-oriented one).
    Between switches φ0 is constant, so φ̇0 = φ̈0 = 0 in the references, as in (2.49);
    the solver restarts at each switch.
    """

    default: float = 0.0
    segments: tuple[tuple[float, float, float], ...] = ()

    def __call__(self, t: float) -> float:
        value = self.default
        for start, end, v in self.segments:
            if start <= t < end:
                value = v
        return value

    def values(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        out = np.full(t.shape, self.default)
        for start, end, v in self.segments:
            out[(t >= start) & (t < end)] = v
        return out

    def switch_times(self) -> list[float]:
        return sorted({x for s in self.segments for x in s[:2] if math.isfinite(x)})


@dataclass(frozen=True, eq=False)
class SinusoidalGait(AbstractBlock):
    """Joint references of the gait (1.3), ``φ_i,ref = α g(i) sin(ωt + (i−1)δ) + φ0(t)``.

    Outputs ``phi_ref``, ``dphi_ref``, ``ddphi_ref`` (2.49), each of N−1 values.

    Parameters
    ----------
    amplitude : float
        α: rad for revolute joints, m for the prismatic joints of the control-oriented model.
    profile : ndarray
        g(i), i = 1..N−1, see :func:`amplitude_profile`.
    frequency : float
        ω, rad/s.
    phase_shift : float
        δ, rad.
    offset : OffsetSchedule
        φ0(t).
    """

    amplitude: float
    profile: np.ndarray
    frequency: float
    phase_shift: float
    offset: OffsetSchedule = field(default_factory=OffsetSchedule)
    name: str = "gait"

    input_names = ()
    output_names = ("phi_ref", "dphi_ref", "ddphi_ref")
    state_names = ()
    feedthrough = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "_phase", np.arange(len(self.profile)) * self.phase_shift)
        object.__setattr__(self, "_amp", self.amplitude * np.asarray(self.profile, dtype=float))

    def outputs(self, t: float, x: np.ndarray, u: Mapping[str, Any]) -> dict[str, Any]:
        arg = self.frequency * t + self._phase
        s = self._amp * np.sin(arg)
        w = self.frequency
        return {"phi_ref": s + self.offset(t),
                "dphi_ref": self._amp * w * np.cos(arg),
                "ddphi_ref": -(w * w) * s}

    def references(self, t: np.ndarray) -> np.ndarray:
        """φ_ref at the times ``t``, shape (T, N−1)."""
        t = np.asarray(t, dtype=float)
        arg = self.frequency * t[:, None] + self._phase[None, :]
        return self._amp[None, :] * np.sin(arg) + self.offset.values(t)[:, None]

    def breakpoints(self, t0: float, t1: float) -> list[float]:
        return [s for s in self.offset.switch_times() if t0 < s < t1]


class OffsetInputGait(SinusoidalGait):
    """The gait (3.7) with the joint offset φ0 and its derivatives read from signals.

    Inputs ``phi0``, ``dphi0``, ``ddphi0`` (from an orientation controller through a reference
    filter); outputs as :class:`SinusoidalGait`, with ``φ̇_ref`` and ``φ̈_ref`` including φ̇0, φ̈0.
    """

    input_names = ("phi0", "dphi0", "ddphi0")
    feedthrough = True

    def outputs(self, t: float, x: np.ndarray, u: Mapping[str, Any]) -> dict[str, Any]:
        arg = self.frequency * t + self._phase
        s = self._amp * np.sin(arg)
        w = self.frequency
        return {"phi_ref": s + u["phi0"],
                "dphi_ref": self._amp * w * np.cos(arg) + u["dphi0"],
                "ddphi_ref": -(w * w) * s + u["ddphi0"]}

    def references(self, t: np.ndarray) -> np.ndarray:
        raise NotImplementedError("OffsetInputGait references depend on the loop; read them from the Result")

    def breakpoints(self, t0: float, t1: float) -> list[float]:
        return []
