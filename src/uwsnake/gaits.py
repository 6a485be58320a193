"""Sinusoidal gaits (thesis (1.3), (2.44)) and the amplitude mappings of Propositions 2.1 and 2.2.

Phase convention (erratum to (2.48)): the reference is ``α g(i) sin(ωt + (i−1)δ) + φ0`` as in
(1.3) and (2.49); with it the body wave travels from the head (link N) to the tail and the
robot swims head first.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from .sim.kernel import Kernel, KernelBlock, njit

__all__ = [
    "amplitude_profile",
    "PROFILES",
    "OffsetSchedule",
    "SinusoidalGait",
    "joint_amplitude_complex",
    "joint_amplitude_control_oriented",
    "OffsetInputGait",
    "gait_outputs",
    "offset_input_gait_outputs",
    "schedule_value",
]

_EMPTY = np.zeros(0)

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
    allowed = f"one of {', '.join(PROFILES)} or a list of N-1 = {n_links - 1} finite numbers"
    if not isinstance(scaling, (list, tuple, np.ndarray)):
        raise ValueError(f"gait.scaling = {scaling!r}: must be {allowed}")
    items = list(scaling)
    if len(items) != n_links - 1 or not all(
            isinstance(v, numbers.Real) and not isinstance(v, bool) and math.isfinite(v) for v in items):
        shown = repr(items) if len(repr(items)) <= 120 else f"<a list of {len(items)} items>"
        raise ValueError(f"gait.scaling = {shown}: a list must have N-1 = {n_links - 1} finite numbers")
    return np.asarray(items, dtype=float)


def check_gait_arguments(owner: str, *, amplitude, profile, phase_shift, frequency=0.0) -> None:
    """Type and range checks shared by the gait blocks: a finite amplitude α >= 0, a non-empty
    1-D profile of finite numbers, a finite phase shift and frequency. Raises ``TypeError`` for a
    value that is not a number and ``ValueError`` for one out of range, naming the argument."""
    for arg, v in (("amplitude", amplitude), ("phase_shift", phase_shift), ("frequency", frequency)):
        if not isinstance(v, numbers.Real) or isinstance(v, bool):
            raise TypeError(f"{owner}: {arg} = {v!r}: must be a real number, got {type(v).__name__}")
        if not math.isfinite(v):
            raise ValueError(f"{owner}: {arg} = {v!r}: must be finite")
    if amplitude < 0:
        raise ValueError(f"{owner}: amplitude = {amplitude!r}: must be >= 0 (the sign of a gait is its phase)")
    if isinstance(profile, (str, bytes)) or not hasattr(profile, "__len__"):
        raise TypeError(f"{owner}: profile = {profile!r}: must be a sequence of N-1 numbers")
    g = np.asarray(profile)
    if g.ndim != 1 or g.size == 0 or g.dtype.kind not in "iuf" or not np.all(np.isfinite(g)):
        raise ValueError(f"{owner}: profile: must be a non-empty 1-D sequence of finite numbers "
                         f"(got shape {g.shape}, dtype {g.dtype})")


def joint_amplitude_complex(max_link_angle: float, phase_shift: float) -> float:
    """Joint-angle amplitude for a maximal link angle, Proposition 2.1 (2.37): ``α = 2 sin(δ/2) θ_max``, rad."""
    return 2.0 * math.sin(phase_shift / 2.0) * max_link_angle


def joint_amplitude_control_oriented(max_link_angle: float, phase_shift: float, link_length: float) -> float:
    """Joint-coordinate amplitude, Proposition 2.2 (2.43): ``a = 2 l cos(δ/2) sin θ_max`` = ``L cos(δ/2) sin θ_max``, m."""
    return link_length * math.cos(phase_shift / 2.0) * math.sin(max_link_angle)


@njit
def schedule_value(q, t):  # pragma: no cover - compiled
    """φ0(t) of a piecewise-constant schedule packed as ``q = [n, default, start_1, end_1, value_1, …]``:
    ``value_j`` on ``start_j <= t < end_j`` (later segments win), ``default`` elsewhere."""
    n = int(q[0])
    value = q[1]
    for j in range(n):
        if q[2 + 3 * j] <= t < q[3 + 3 * j]:
            value = q[4 + 3 * j]
    return value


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

    def packed(self) -> np.ndarray:
        """``[n, default, start_1, end_1, value_1, …]`` as :func:`schedule_value` reads it."""
        return np.array([len(self.segments), self.default, *[v for seg in self.segments for v in seg]], dtype=float)

    def __call__(self, t: float) -> float:
        return float(schedule_value(self.packed(), float(t)))

    def values(self, t: np.ndarray) -> np.ndarray:
        t = np.asarray(t, dtype=float)
        out = np.full(t.shape, self.default)
        for start, end, v in self.segments:
            out[(t >= start) & (t < end)] = v
        return out

    def switch_times(self) -> list[float]:
        return sorted({x for s in self.segments for x in s[:2] if math.isfinite(x)})


@njit
def _wave(t, p, y, offset, d_offset, dd_offset):  # pragma: no cover - compiled
    """(1.3), (2.49): ``φ_ref = α g(i) sin(ωt + (i−1)δ) + φ0`` and its two time derivatives."""
    k = int(p[0])
    w = p[1]
    for i in range(k):
        arg = w * t + p[2 + k + i]
        sn = p[2 + i] * math.sin(arg)
        y[i] = sn + offset
        y[k + i] = p[2 + i] * w * math.cos(arg) + d_offset
        y[2 * k + i] = -(w * w) * sn + dd_offset


@njit
def gait_outputs(t, x, z, u, p, y):  # pragma: no cover - compiled
    """Gait (1.3) with a piecewise-constant φ0(t); ``p = [N−1, ω, α g(i) (N−1), (i−1)δ (N−1),
    schedule (see :func:`schedule_value`)]``; outputs φ_ref, φ̇_ref, φ̈_ref."""
    k = int(p[0])
    _wave(t, p, y, schedule_value(p[2 + 2 * k:], t), 0.0, 0.0)


@njit
def offset_input_gait_outputs(t, x, z, u, p, y):  # pragma: no cover - compiled
    """Gait (3.7) with ``u = [φ0, φ̇0, φ̈0]``; ``p`` as :func:`gait_outputs` without the schedule."""
    _wave(t, p, y, u[0], u[1], u[2])


@dataclass(frozen=True, eq=False)
class SinusoidalGait(KernelBlock):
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
        check_gait_arguments(type(self).__name__, amplitude=self.amplitude, profile=self.profile,
                             phase_shift=self.phase_shift, frequency=self.frequency)
        object.__setattr__(self, "_phase", np.arange(len(self.profile)) * self.phase_shift)
        object.__setattr__(self, "_amp", self.amplitude * np.asarray(self.profile, dtype=float))
        k = len(self.profile)
        object.__setattr__(self, "output_shapes", {s: (k,) for s in self.output_names})

    def _wave_params(self) -> np.ndarray:
        return np.concatenate([[len(self.profile), self.frequency], self._amp, self._phase])

    def kernel(self) -> Kernel:
        return Kernel(np.concatenate([self._wave_params(), self.offset.packed()]), gait_outputs)

    def references(self, t: np.ndarray) -> np.ndarray:
        """φ_ref at the times ``t``, shape (T, N−1)."""
        k = self.compiled()
        n = len(self.profile)
        y = np.empty(3 * n)
        out = np.empty((np.size(t), n))
        for i, ti in enumerate(np.asarray(t, dtype=float).ravel()):
            k.outputs(float(ti), _EMPTY, _EMPTY, _EMPTY, k.params, y)
            out[i] = y[:n]
        return out

    def breakpoints(self, t0: float, t1: float) -> list[float]:
        return [s for s in self.offset.switch_times() if t0 < s < t1]


class OffsetInputGait(SinusoidalGait):
    """The gait (3.7) with the joint offset φ0 and its derivatives read from signals.

    Inputs ``phi0``, ``dphi0``, ``ddphi0`` (from an orientation controller through a reference
    filter); outputs as :class:`SinusoidalGait`, with ``φ̇_ref`` and ``φ̈_ref`` including φ̇0, φ̈0.
    """

    input_names = ("phi0", "dphi0", "ddphi0")
    feedthrough = True

    def kernel(self) -> Kernel:
        return Kernel(self._wave_params(), offset_input_gait_outputs)

    def references(self, t: np.ndarray) -> np.ndarray:
        raise NotImplementedError("OffsetInputGait references depend on the loop; read them from the Result")

    def breakpoints(self, t0: float, t1: float) -> list[float]:
        return []
