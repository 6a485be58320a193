"""Planar paths given implicitly, P = {p : h(p) = 0}, for the guidance of Chapter 4.

The path-following vector field (4.7) and its integral form (4.14) need, at the position p of
the robot (m), the value ``h(p)`` and the gradient ``dh_pᵀ = ∇h(p)``; the tangent direction is
``[[0, 1], [−1, 0]] ∇h``. This module provides

- :class:`AbstractImplicitPath`, the contract: ``h``, ``gradient``, ``hessian``, ``distance``,
  ``describe`` (and a vectorised ``fields``);
- the paths of Section 4.3.2: :class:`ImplicitLine` (the straight line ``h = p_y`` by default),
  :class:`Circle` (``h = p_y² + (p_x − 4)² − 9``) and :class:`Sinusoid`
  (``h = p_y − 2 sin(2π p_x / 12)``);
- :class:`ExpressionPath`, where ``h`` is a text expression in ``p_x`` and ``p_y`` from a
  scenario file. The text is parsed with :func:`ast.parse` into a syntax tree that is checked
  against a whitelist and converted into this module's own small expression tree; it is never
  compiled or executed. The gradient and Hessian are exact symbolic derivatives of that tree;
- :func:`path_from_mapping`, which reads a ``[guidance.path]`` scenario table.

Units: positions and distances in m; ``h`` has the units of the expression (m for a line and
the sinusoid, m² for the circle), its gradient those units per m, its Hessian per m².
"""

from __future__ import annotations

import ast
import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Callable

import numpy as np

if TYPE_CHECKING:  # imported lazily at run time: the scenario package imports the blocks
    from ..scenarios.reader import TableReader

__all__ = ["AbstractImplicitPath", "ImplicitLine", "Circle", "Sinusoid", "ExpressionPath",
           "PATH_KINDS", "path_from_mapping", "MAX_EXPRESSION_LENGTH"]

#: Longest accepted text of an :class:`ExpressionPath` (characters).
MAX_EXPRESSION_LENGTH = 500
_MAX_SYNTAX_DEPTH = 200       # nesting depth of the parsed expression
_MAX_TREE_DEPTH = 400         # depth of h and its derivative trees (keeps recursion far from the limit)
_MAX_TREE_SIZE = 200_000      # nodes of h and its derivatives, shared subtrees counted each time


def _finite(key: str, value: Any, allowed: str = "a finite number", ok: Callable[[float], bool] | None = None) -> float:
    """``float(value)`` if it is a finite real number satisfying ``ok``, else a one-line ValueError."""
    try:
        ok_type = not isinstance(value, (bool, str, bytes)) and math.isfinite(float(value))
    except (TypeError, ValueError, OverflowError):
        ok_type = False
    if not ok_type or (ok is not None and not ok(float(value))):
        raise ValueError(f"guidance.path.{key} = {value!r}: must be {allowed}")
    return float(value)


def _finite_pair(key: str, value: Any) -> tuple[float, float]:
    try:
        ok = len(value) == 2 and all(not isinstance(v, (bool, str)) and math.isfinite(float(v)) for v in value)
    except (TypeError, ValueError, OverflowError):
        ok = False
    if not ok:
        raise ValueError(f"guidance.path.{key} = {value!r}: must be two finite numbers (m)")
    return float(value[0]), float(value[1])


# ====================================================================================== the contract
class AbstractImplicitPath(ABC):
    """A planar path ``P = {p ∈ R² : h(p) = 0}`` (thesis Section 4.2.2, Stage 3).

    Subclasses implement :meth:`h`, :meth:`gradient`, :meth:`hessian` and :meth:`describe`;
    :meth:`fields` (many points at once) and :meth:`distance` have generic implementations that
    subclasses may replace by faster or exact ones. The guidance laws (4.7), (4.14) need ``∇h``
    to be non-zero on and near P (a regular curve); the distance below also needs ``h`` to
    change sign across P.
    """

    @abstractmethod
    def h(self, p) -> float:
        """``h(p)`` at the point ``p = (p_x, p_y)`` (m); zero on the path."""

    @abstractmethod
    def gradient(self, p) -> np.ndarray:
        """``dh_pᵀ = ∇h(p) = [∂h/∂p_x, ∂h/∂p_y]``, shape (2,): the normal of (4.7) and (4.14)."""

    @abstractmethod
    def hessian(self, p) -> np.ndarray:
        """``∂²h/∂p²``, shape (2, 2), symmetric (the time derivative of ∇h along a motion, and the distance)."""

    @abstractmethod
    def describe(self) -> dict[str, Any]:
        """``{"kind": ..., parameters...}`` in SI units, for summary.json and the scenario round trip."""

    # ------------------------------------------------------------------ generic parts
    def fields(self, points) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``h``, ``∇h`` and the Hessian at many points at once.

        Parameters
        ----------
        points : array_like, shape (n, 2)
            Points, m.

        Returns
        -------
        h : ndarray, shape (n,)
        gradient : ndarray, shape (n, 2)
        hessian : ndarray, shape (n, 2, 2)

        The generic version loops over :meth:`h`, :meth:`gradient` and :meth:`hessian`;
        concrete paths evaluate with array operations.
        """
        q = np.asarray(points, dtype=float).reshape(-1, 2)
        n = q.shape[0]
        hv, gv, hh = np.empty(n), np.empty((n, 2)), np.empty((n, 2, 2))
        for i in range(n):
            hv[i], gv[i], hh[i] = self.h(q[i]), self.gradient(q[i]), self.hessian(q[i])
        return hv, gv, hh

    def _h_many(self, points: np.ndarray) -> np.ndarray:
        """``h`` only, at points of shape (n, 2) (used by the ray search of the distance)."""
        return self.fields(points)[0]

    def distance(self, p) -> float:
        """Distance from ``p`` to the path (m), signed by ``h(p)``; NaN if it cannot be found.

        The sign is that of ``h(p)``: left of the direction of travel for the lines and the
        sinusoid, negative inside for the circle (and for closed expression paths written, like
        the circle, with ``h < 0`` inside). This generic version is numerical:

        1. **Projection.** Gauss–Newton steps ``q ← q − h(q) ∇h(q) / |∇h(q)|²`` (the
           minimum-norm step onto the linearised curve) from ``p`` give a point ``q₀`` on P, so
           the distance is at most ``R = |q₀ − p|`` (without ``q₀``, R starts at twice the
           first-order estimate ``|h(p)| / |∇h(p)|``, or 1 m).
        2. **Ray search.** ``h`` is sampled along 32 rays from ``p`` out to ``1.05 R`` (16 points
           each); the first sign change on each ray brackets a crossing of P. If no ray crosses,
           R is doubled (at most 12 times).
        3. **Refinement.** From the nearest crossings (and ``q₀``), Newton's method on the
           optimality conditions of ``min |q − p|`` subject to ``h(q) = 0``, that is
           ``h(q) = 0`` and ``(q − p) × ∇h(q) = 0`` (``q − p`` parallel to the normal), with the
           Hessian in the Jacobian and steps limited to ``R / 2``.
        4. The smallest ``|q − p|`` among the refined points that satisfy both conditions to
           about 1e-9 (relative) is returned.

        Every loop has a fixed bound, so the method always ends; NaN means that ``h(p)`` is not
        finite, that no crossing of P was found (e.g. ``h`` does not change sign across P, or P
        is farther than about 4 000 times the first estimate) or that no refinement converged.
        The result is the nearest of the local solutions found; a branch of P narrower than the
        ray spacing may be missed.
        """
        return _numerical_distance(self, p)


def _numerical_distance(path: AbstractImplicitPath, p, *, n_rays: int = 32, n_samples: int = 16,
                        n_seeds: int = 8, max_iter: int = 40) -> float:
    """The algorithm documented in :meth:`AbstractImplicitPath.distance`."""
    p = np.asarray(p, dtype=float).reshape(2)
    if not np.all(np.isfinite(p)):
        return math.nan
    with np.errstate(all="ignore"):
        h0, g0, _ = path.fields(p[None, :])
        h0, g0 = float(h0[0]), g0[0]
        if not math.isfinite(h0):
            return math.nan
        if h0 == 0.0:
            return 0.0
        sign = math.copysign(1.0, h0)
        gnorm = float(np.hypot(*g0))

        # 1. Gauss-Newton projection of p
        first = abs(h0) / gnorm if (math.isfinite(gnorm) and gnorm > 0) else math.inf
        cap0 = first if math.isfinite(first) else 1.0
        q0, ok0 = _project(path, p[None, :], p, step_cap=cap0)
        seeds = [q0[0]] if ok0[0] else []
        radius = float(np.hypot(*(q0[0] - p))) if ok0[0] else (2.0 * first if math.isfinite(first) else 1.0)
        radius = max(radius, 1e-12 * (1.0 + float(np.hypot(*p))))

        # 2. ray search for sign changes of h
        angles = np.linspace(0.0, 2.0 * math.pi, n_rays, endpoint=False)
        dirs = np.stack([np.cos(angles), np.sin(angles)], axis=1)             # (K, 2)
        frac = np.arange(1, n_samples + 1) / n_samples                         # (M,)
        for _ in range(13):
            r_max = 1.05 * radius
            radii = r_max * frac
            pts = p + radii[:, None, None] * dirs[None, :, :]                  # (M, K, 2)
            hv = path._h_many(pts.reshape(-1, 2)).reshape(n_samples, n_rays)
            hv = np.vstack([np.full((1, n_rays), h0), hv])                     # (M+1, K)
            r_all = np.concatenate([[0.0], radii])
            crossed = np.isfinite(hv) & (np.sign(hv) != sign)
            found = []
            for k in np.flatnonzero(crossed.any(axis=0)):
                j = int(np.argmax(crossed[:, k]))
                ha, hb = hv[j - 1, k], hv[j, k]
                t = ha / (ha - hb) if (math.isfinite(ha) and ha != hb) else 0.5
                r = r_all[j - 1] + min(max(t, 0.0), 1.0) * (r_all[j] - r_all[j - 1])
                found.append((r, p + r * dirs[k]))
            if found:
                found.sort(key=lambda item: item[0])
                seeds.extend(q for _, q in found[:n_seeds])
                break
            if seeds:          # q0 exists but no ray caught it: refine q0 alone
                break
            radius *= 2.0
        if not seeds:
            return math.nan

        # 3. Newton on h(q) = 0, (q - p) x grad h(q) = 0
        q = np.array(seeds, dtype=float)
        cap = 0.5 * 1.05 * radius
        active = np.ones(len(q), dtype=bool)
        for _ in range(max_iter):
            hq, g, hh = path.fields(q)
            d = q - p
            f1 = hq
            f2 = d[:, 0] * g[:, 1] - d[:, 1] * g[:, 0]
            j21 = g[:, 1] + d[:, 0] * hh[:, 1, 0] - d[:, 1] * hh[:, 0, 0]
            j22 = -g[:, 0] + d[:, 0] * hh[:, 1, 1] - d[:, 1] * hh[:, 0, 1]
            det = g[:, 0] * j22 - g[:, 1] * j21
            step = np.stack([-(j22 * f1 - g[:, 1] * f2) / det, -(-j21 * f1 + g[:, 0] * f2) / det], axis=1)
            length = np.hypot(step[:, 0], step[:, 1])
            bad = ~np.isfinite(length)
            active &= ~bad
            scale = np.where(length > cap, cap / np.where(length > 0, length, 1.0), 1.0)
            move = active[:, None] & np.isfinite(step)
            q = np.where(move, q + step * scale[:, None], q)
            done = length <= 1e-13 * (1.0 + np.hypot(d[:, 0], d[:, 1]) + np.hypot(q[:, 0], q[:, 1]))
            active &= ~done
            if not active.any():
                break

        # 4. keep the refined points that satisfy both conditions
        hq, g, _ = path.fields(q)
        d = q - p
        dist = np.hypot(d[:, 0], d[:, 1])
        gn = np.hypot(g[:, 0], g[:, 1])
        tol = 1e-9 * (1.0 + dist + np.hypot(q[:, 0], q[:, 1]))
        ok = (np.isfinite(dist) & (gn > 0) & (np.abs(hq) / gn <= tol)
              & (np.abs(d[:, 0] * g[:, 1] - d[:, 1] * g[:, 0]) / gn <= tol))
        if not ok.any():
            return math.nan
        return sign * float(dist[ok].min())


def _project(path: AbstractImplicitPath, q: np.ndarray, p: np.ndarray, *, step_cap: float,
             max_iter: int = 50) -> tuple[np.ndarray, np.ndarray]:
    """Gauss–Newton projection ``q ← q − h ∇h / |∇h|²`` of the rows of ``q`` onto ``h = 0``.

    Returns the points and a flag per point telling whether ``|h| / |∇h|`` fell below about
    1e-12 (relative). Steps are limited to ``step_cap`` (m); at most ``max_iter`` steps.
    """
    q = np.array(q, dtype=float)
    ok = np.zeros(len(q), dtype=bool)
    for _ in range(max_iter + 1):
        hq, g, _ = path.fields(q)
        g2 = g[:, 0] ** 2 + g[:, 1] ** 2
        gap = np.abs(hq) / np.sqrt(g2)
        ok = np.isfinite(gap) & (gap <= 1e-12 * (1.0 + np.hypot(q[:, 0] - p[0], q[:, 1] - p[1])
                                                 + np.hypot(q[:, 0], q[:, 1])))
        if ok.all():
            break
        step = -(hq / g2)[:, None] * g
        length = np.hypot(step[:, 0], step[:, 1])
        if not np.all(np.isfinite(length)):
            break
        scale = np.where(length > step_cap, step_cap / np.where(length > 0, length, 1.0), 1.0)
        q = np.where(ok[:, None], q, q + step * scale[:, None])
    return q, ok


# ====================================================================================== built-in paths
@dataclass(frozen=True)
class ImplicitLine(AbstractImplicitPath):
    """The straight line through ``point`` with direction angle ``direction`` (rad from the x axis).

    ``h(p) = −sin γ (p_x − x₀) + cos γ (p_y − y₀)``: the signed distance, positive to the left
    of the direction of travel (the cross-track error of :class:`~uwsnake.guidance.paths.StraightLine`).
    The default is the straight path of Section 4.3.2, ``h(p) = p_y`` (the x axis, travelled
    towards +x).

    Parameters
    ----------
    point : (float, float)
        A point ``(x₀, y₀)`` of the line, m.
    direction : float
        γ, rad.
    """

    point: tuple[float, float] = (0.0, 0.0)
    direction: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "point", _finite_pair("point", self.point))
        object.__setattr__(self, "direction", _finite("direction", self.direction, "a finite number (rad)"))

    def _cs(self) -> tuple[float, float]:
        return math.cos(self.direction), math.sin(self.direction)

    def h(self, p) -> float:
        c, s = self._cs()
        return -s * (float(p[0]) - self.point[0]) + c * (float(p[1]) - self.point[1])

    def gradient(self, p) -> np.ndarray:
        c, s = self._cs()
        return np.array([-s, c])

    def hessian(self, p) -> np.ndarray:
        return np.zeros((2, 2))

    def fields(self, points):
        q = np.asarray(points, dtype=float).reshape(-1, 2)
        c, s = self._cs()
        hv = -s * (q[:, 0] - self.point[0]) + c * (q[:, 1] - self.point[1])
        return hv, np.tile([-s, c], (len(q), 1)), np.zeros((len(q), 2, 2))

    def distance(self, p) -> float:
        """Signed distance, exact: ``h(p)`` itself (left positive), m."""
        return self.h(p)

    def describe(self) -> dict[str, Any]:
        return {"kind": "line", "point": list(self.point), "direction": self.direction}


@dataclass(frozen=True)
class Circle(AbstractImplicitPath):
    """The circle ``h(p) = (p_x − c_x)² + (p_y − c_y)² − r²`` (h in m², negative inside).

    Section 4.3.2 uses ``h(p) = p_y² + (p_x − 4)² − 9``: ``Circle((4, 0), 3)``. With (4.7) the
    tangent ``[[0, 1], [−1, 0]] ∇h`` runs clockwise.

    Parameters
    ----------
    centre : (float, float)
        ``(c_x, c_y)``, m.
    radius : float
        r > 0, m.
    """

    centre: tuple[float, float]
    radius: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "centre", _finite_pair("centre", self.centre))
        object.__setattr__(self, "radius", _finite("radius", self.radius, "a finite number > 0 (m)",
                                                    lambda v: v > 0))

    def h(self, p) -> float:
        dx, dy = float(p[0]) - self.centre[0], float(p[1]) - self.centre[1]
        return dx * dx + dy * dy - self.radius ** 2

    def gradient(self, p) -> np.ndarray:
        return np.array([2.0 * (float(p[0]) - self.centre[0]), 2.0 * (float(p[1]) - self.centre[1])])

    def hessian(self, p) -> np.ndarray:
        return np.array([[2.0, 0.0], [0.0, 2.0]])

    def fields(self, points):
        q = np.asarray(points, dtype=float).reshape(-1, 2)
        d = q - np.asarray(self.centre)
        return (d[:, 0] ** 2 + d[:, 1] ** 2 - self.radius ** 2, 2.0 * d,
                np.broadcast_to(2.0 * np.eye(2), (len(q), 2, 2)).copy())

    def distance(self, p) -> float:
        """Signed distance, exact: ``|p − c| − r`` (negative inside), m."""
        return math.hypot(float(p[0]) - self.centre[0], float(p[1]) - self.centre[1]) - self.radius

    def describe(self) -> dict[str, Any]:
        return {"kind": "circle", "centre": list(self.centre), "radius": self.radius}


@dataclass(frozen=True)
class Sinusoid(AbstractImplicitPath):
    """The sine wave ``h(p) = p_y − offset − A sin(2π p_x / λ + phase)`` (h in m).

    Section 4.3.2 uses ``h(p) = p_y − 2 sin(2π p_x / 12)``: ``Sinusoid(2, 12)``. The sign of h
    is positive above the curve (left of travel towards +x).

    Parameters
    ----------
    amplitude : float
        A ≥ 0, m.
    wavelength : float
        λ > 0, m.
    phase : float, keyword-only
        rad (default 0).
    offset : float, keyword-only
        Shift of the centre line along y, m (default 0).
    """

    amplitude: float
    wavelength: float
    phase: float = field(default=0.0, kw_only=True)
    offset: float = field(default=0.0, kw_only=True)

    def __post_init__(self) -> None:
        object.__setattr__(self, "amplitude", _finite("amplitude", self.amplitude, "a finite number >= 0 (m)",
                                                       lambda v: v >= 0))
        object.__setattr__(self, "wavelength", _finite("wavelength", self.wavelength, "a finite number > 0 (m)",
                                                        lambda v: v > 0))
        object.__setattr__(self, "phase", _finite("phase", self.phase, "a finite number (rad)"))
        object.__setattr__(self, "offset", _finite("offset", self.offset, "a finite number (m)"))

    @property
    def wavenumber(self) -> float:
        """k = 2π / λ, rad/m."""
        return 2.0 * math.pi / self.wavelength

    def curve(self, x):
        """``y = offset + A sin(k x + phase)`` of the curve at abscissa ``x`` (m); works on arrays."""
        return self.offset + self.amplitude * np.sin(self.wavenumber * np.asarray(x, dtype=float) + self.phase)

    def h(self, p) -> float:
        return float(p[1]) - self.offset - self.amplitude * math.sin(self.wavenumber * float(p[0]) + self.phase)

    def gradient(self, p) -> np.ndarray:
        k = self.wavenumber
        return np.array([-self.amplitude * k * math.cos(k * float(p[0]) + self.phase), 1.0])

    def hessian(self, p) -> np.ndarray:
        k = self.wavenumber
        return np.array([[self.amplitude * k * k * math.sin(k * float(p[0]) + self.phase), 0.0], [0.0, 0.0]])

    def fields(self, points):
        q = np.asarray(points, dtype=float).reshape(-1, 2)
        k, a = self.wavenumber, self.amplitude
        arg = k * q[:, 0] + self.phase
        s, c = np.sin(arg), np.cos(arg)
        n = len(q)
        grad = np.stack([-a * k * c, np.ones(n)], axis=1)
        hess = np.zeros((n, 2, 2))
        hess[:, 0, 0] = a * k * k * s
        return q[:, 1] - self.offset - a * s, grad, hess

    def distance(self, p) -> float:
        """Signed distance (positive above the curve), m, by a global search along x.

        The curve is the graph ``y = f(x)``; the point ``(p_x, f(p_x))`` is ``|h(p)|`` away, so
        the nearest point has ``|x − p_x| ≤ |h(p)|``. ``|q(x) − p|²`` is sampled on that
        interval (at least 64 samples per wavelength, at most 8 193 samples), and the three
        best local minima are refined by a bracketed root search (Brent) of its derivative;
        the smallest wins. Exact up to rounding unless the interval holds more than about
        128 wavelengths (|h| > 64 λ), where the sampling is coarser.
        """
        from scipy.optimize import brentq, minimize_scalar

        px, py = float(p[0]), float(p[1])
        hp = self.h((px, py))
        if not math.isfinite(hp):
            return math.nan
        if hp == 0.0:
            return 0.0
        w = abs(hp)
        k, a, ph = self.wavenumber, self.amplitude, self.phase

        def dphi(x: float) -> float:      # half the derivative of |q(x) − p|²
            y = self.offset + a * math.sin(k * x + ph)
            return (x - px) + (y - py) * a * k * math.cos(k * x + ph)

        def phi(x: float) -> float:
            y = self.offset + a * math.sin(k * x + ph)
            return (x - px) ** 2 + (y - py) ** 2

        n = int(min(max(math.ceil(2.0 * w / (self.wavelength / 64.0)) + 1, 65), 8193))
        xs = np.linspace(px - w, px + w, n)
        vals = (xs - px) ** 2 + (self.curve(xs) - py) ** 2
        inner = np.flatnonzero((vals[1:-1] <= vals[:-2]) & (vals[1:-1] <= vals[2:])) + 1
        if inner.size == 0:
            inner = np.array([int(np.argmin(vals))])
        best = w * w
        for i in inner[np.argsort(vals[inner])][:3]:
            lo, hi = xs[max(i - 1, 0)], xs[min(i + 1, n - 1)]
            dlo, dhi = dphi(lo), dphi(hi)
            if dlo < 0.0 < dhi:
                x = brentq(dphi, lo, hi, xtol=1e-15, rtol=1e-15, maxiter=200)
            else:
                x = minimize_scalar(phi, bounds=(lo, hi), method="bounded",
                                    options={"xatol": 1e-13 * (1.0 + abs(px) + w)}).x
            best = min(best, phi(x), vals[i])
        return math.copysign(math.sqrt(best), hp)

    def describe(self) -> dict[str, Any]:
        return {"kind": "sinusoid", "amplitude": self.amplitude, "wavelength": self.wavelength,
                "phase": self.phase, "offset": self.offset}


# ====================================================================================== expression trees
# A small immutable tree: numbers, the two variables, + − × ÷ ^, negation and one-argument
# functions. Each node evaluates itself on floats (``ev``, with ``math``; where the value is not
# finite it returns nan or ±inf instead of raising) and on arrays (``vec``, with NumPy), and
# differentiates itself (``diff``). The constructors ``_add`` … ``_call`` fold numbers and drop
# 0 and 1 terms, so derivative trees stay small.
_VARIABLES = ("p_x", "p_y")


class _Node:
    __slots__ = ()
    prec = 100                                           # printing precedence

    def ev(self, x: float, y: float) -> float:           # pragma: no cover - abstract
        raise NotImplementedError

    def vec(self, x: np.ndarray, y: np.ndarray):         # pragma: no cover - abstract
        raise NotImplementedError

    def diff(self, var: str) -> "_Node":                 # pragma: no cover - abstract
        raise NotImplementedError

    def children(self) -> tuple["_Node", ...]:
        return ()


@dataclass(frozen=True, slots=True)
class _Num(_Node):
    value: float

    def ev(self, x, y):
        return self.value

    def vec(self, x, y):
        return np.float64(self.value)

    def diff(self, var):
        return _ZERO

    @property
    def prec(self):  # a negative number prints like a negation
        return 3 if (self.value < 0 or math.copysign(1.0, self.value) < 0) else 100

    def __str__(self) -> str:
        v = self.value
        if math.isfinite(v) and v.is_integer() and abs(v) < 1e16:
            return str(int(v))
        return repr(v)


@dataclass(frozen=True, slots=True)
class _Var(_Node):
    name: str

    def ev(self, x, y):
        return x if self.name == "p_x" else y

    def vec(self, x, y):
        return x if self.name == "p_x" else y

    def diff(self, var):
        return _ONE if var == self.name else _ZERO

    def __str__(self) -> str:
        return self.name


_ZERO, _ONE = _Num(0.0), _Num(1.0)


@dataclass(frozen=True, slots=True)
class _Neg(_Node):
    arg: _Node
    prec = 3

    def ev(self, x, y):
        return -self.arg.ev(x, y)

    def vec(self, x, y):
        return -self.arg.vec(x, y)

    def diff(self, var):
        return _neg(self.arg.diff(var))

    def children(self):
        return (self.arg,)

    def __str__(self) -> str:
        return "-" + _wrap(self.arg, self.prec)


@dataclass(frozen=True, slots=True)
class _Bin(_Node):
    a: _Node
    b: _Node
    symbol = "?"

    def children(self):
        return (self.a, self.b)

    def __str__(self) -> str:
        # left-associative operators; ** is right-associative and binds tighter than unary minus on its left
        if self.symbol == "**":
            left = _wrap(self.a, self.prec + 1)
            right = _wrap(self.b, 3)
        else:
            left = _wrap(self.a, self.prec)
            right = _wrap(self.b, self.prec + 1)
        sep = " " if self.symbol in "+-" else ""
        return f"{left}{sep}{self.symbol}{sep}{right}"


def _wrap(node: _Node, prec: int) -> str:
    text = str(node)
    return f"({text})" if node.prec < prec else text


class _Add(_Bin):
    __slots__ = ()
    symbol, prec = "+", 1

    def ev(self, x, y):
        return self.a.ev(x, y) + self.b.ev(x, y)

    def vec(self, x, y):
        return self.a.vec(x, y) + self.b.vec(x, y)

    def diff(self, var):
        return _add(self.a.diff(var), self.b.diff(var))


class _Sub(_Bin):
    __slots__ = ()
    symbol, prec = "-", 1

    def ev(self, x, y):
        return self.a.ev(x, y) - self.b.ev(x, y)

    def vec(self, x, y):
        return self.a.vec(x, y) - self.b.vec(x, y)

    def diff(self, var):
        return _sub(self.a.diff(var), self.b.diff(var))


class _Mul(_Bin):
    __slots__ = ()
    symbol, prec = "*", 2

    def ev(self, x, y):
        return self.a.ev(x, y) * self.b.ev(x, y)

    def vec(self, x, y):
        return self.a.vec(x, y) * self.b.vec(x, y)

    def diff(self, var):
        return _add(_mul(self.a.diff(var), self.b), _mul(self.a, self.b.diff(var)))


class _Div(_Bin):
    __slots__ = ()
    symbol, prec = "/", 2

    def ev(self, x, y):
        return _safe_div(self.a.ev(x, y), self.b.ev(x, y))

    def vec(self, x, y):
        return self.a.vec(x, y) / self.b.vec(x, y)

    def diff(self, var):
        da, db = self.a.diff(var), self.b.diff(var)
        if _is_zero(db):                                  # (a/b)' = a'/b for constant b
            return _div(da, self.b)
        # (a/b)' = a'/b − a b' / b²
        return _sub(_div(da, self.b), _div(_mul(self.a, db), _pow(self.b, _Num(2.0))))


class _Pow(_Bin):
    __slots__ = ()
    symbol, prec = "**", 4

    def ev(self, x, y):
        return _safe_pow(self.a.ev(x, y), self.b.ev(x, y))

    def vec(self, x, y):
        return np.power(self.a.vec(x, y), self.b.vec(x, y))

    def diff(self, var):
        a, b = self.a, self.b
        da, db = a.diff(var), b.diff(var)
        if _is_zero(db):                                  # (a^c)' = c a^(c−1) a'
            if _is_zero(da):
                return _ZERO
            return _mul(_mul(b, _pow(a, _sub(b, _ONE))), da)
        if _is_zero(da):                                  # (c^b)' = c^b log(c) b'
            return _mul(_mul(self, _call("log", a)), db)
        # general a^b = exp(b log a): (a^b)' = a^b (b' log a + b a' / a)
        return _mul(self, _add(_mul(db, _call("log", a)), _div(_mul(b, da), a)))


@dataclass(frozen=True, slots=True)
class _Call(_Node):
    name: str
    arg: _Node

    def ev(self, x, y):
        return _FUNCTIONS[self.name][0](self.arg.ev(x, y))

    def vec(self, x, y):
        return _FUNCTIONS[self.name][1](self.arg.vec(x, y))

    def diff(self, var):
        du = self.arg.diff(var)
        if _is_zero(du):
            return _ZERO
        return _mul(_FUNCTIONS[self.name][2](self.arg), du)

    def children(self):
        return (self.arg,)

    def __str__(self) -> str:
        return f"{self.name}({self.arg})"


# ---------------------------------------------------------------- scalar evaluation that never raises
def _safe_div(a: float, b: float) -> float:
    try:
        return a / b
    except ZeroDivisionError:
        if a == 0.0 or math.isnan(a):
            return math.nan
        return math.copysign(math.inf, a) * math.copysign(1.0, b)


def _safe_pow(a: float, b: float) -> float:
    try:
        return math.pow(a, b)
    except OverflowError:
        odd = b.is_integer() and int(b) % 2 == 1
        return -math.inf if (a < 0 and odd) else math.inf
    except ValueError:                                   # 0 ** negative, or negative ** fraction
        return math.inf if a == 0.0 else math.nan


def _safe(fn: Callable[[float], float], overflow: Callable[[float], float] = lambda u: math.inf,
          domain: Callable[[float], float] = lambda u: math.nan) -> Callable[[float], float]:
    def wrapped(u: float) -> float:
        try:
            return fn(u)
        except OverflowError:
            return overflow(u)
        except ValueError:
            return domain(u)
    return wrapped


def _sign(u: float) -> float:
    if math.isnan(u):
        return math.nan
    return 0.0 if u == 0.0 else math.copysign(1.0, u)


_signed_inf = (lambda u: math.copysign(math.inf, u))

#: name -> (scalar function, array function, derivative f'(u) as a tree). ``sign`` is internal
#: (the derivative of abs) and cannot be written in an expression.
_FUNCTIONS: dict[str, tuple[Callable, Callable, Callable[[_Node], _Node]]] = {
    "sin": (_safe(math.sin), np.sin, lambda u: _call("cos", u)),
    "cos": (_safe(math.cos), np.cos, lambda u: _neg(_call("sin", u))),
    "tan": (_safe(math.tan), np.tan, lambda u: _add(_ONE, _pow(_call("tan", u), _Num(2.0)))),
    "exp": (_safe(math.exp), np.exp, lambda u: _call("exp", u)),
    "log": (_safe(math.log, domain=lambda u: -math.inf if u == 0.0 else math.nan), np.log,
            lambda u: _div(_ONE, u)),
    "sqrt": (_safe(math.sqrt), np.sqrt, lambda u: _div(_Num(0.5), _call("sqrt", u))),
    "atan": (_safe(math.atan), np.arctan, lambda u: _div(_ONE, _add(_ONE, _pow(u, _Num(2.0))))),
    "sinh": (_safe(math.sinh, overflow=_signed_inf), np.sinh, lambda u: _call("cosh", u)),
    "cosh": (_safe(math.cosh), np.cosh, lambda u: _call("sinh", u)),
    "tanh": (_safe(math.tanh), np.tanh, lambda u: _sub(_ONE, _pow(_call("tanh", u), _Num(2.0)))),
    # abs: derivative sign(u) (undefined at u = 0, where 0 is used), second derivative 0
    "abs": (abs, np.abs, lambda u: _call("sign", u)),
    "sign": (_sign, np.sign, lambda u: _ZERO),
}
_USER_FUNCTIONS = ("sin", "cos", "tan", "exp", "log", "sqrt", "atan", "sinh", "cosh", "tanh", "abs")


# ---------------------------------------------------------------- simplifying constructors
def _is_zero(n: _Node) -> bool:
    return isinstance(n, _Num) and n.value == 0.0


def _is_one(n: _Node) -> bool:
    return isinstance(n, _Num) and n.value == 1.0


def _num(a: _Node, b: _Node) -> bool:
    return isinstance(a, _Num) and isinstance(b, _Num)


def _add(a: _Node, b: _Node) -> _Node:
    if _num(a, b):
        return _Num(a.value + b.value)
    if _is_zero(a):
        return b
    if _is_zero(b):
        return a
    if isinstance(b, _Neg):
        return _sub(a, b.arg)
    if isinstance(b, _Num) and isinstance(a, (_Add, _Sub)) and isinstance(a.b, _Num):   # (u ± c1) + c2
        return _add(a.a, _Num(b.value + (a.b.value if isinstance(a, _Add) else -a.b.value)))
    return _Add(a, b)


def _sub(a: _Node, b: _Node) -> _Node:
    if _num(a, b):
        return _Num(a.value - b.value)
    if _is_zero(b):
        return a
    if _is_zero(a):
        return _neg(b)
    if a == b:
        return _ZERO
    if isinstance(b, _Neg):
        return _add(a, b.arg)
    if isinstance(b, _Num) and isinstance(a, (_Add, _Sub)) and isinstance(a.b, _Num):   # (u ± c1) − c2
        return _sub(a.a, _Num(b.value - (a.b.value if isinstance(a, _Add) else -a.b.value)))
    return _Sub(a, b)


def _neg(a: _Node) -> _Node:
    if isinstance(a, _Num):
        return _Num(-a.value)
    if isinstance(a, _Neg):
        return a.arg
    return _Neg(a)


def _mul(a: _Node, b: _Node) -> _Node:
    if _num(a, b):
        return _Num(a.value * b.value)
    if _is_zero(a) or _is_zero(b):
        return _ZERO
    if _is_one(a):
        return b
    if _is_one(b):
        return a
    if isinstance(a, _Num) and a.value == -1.0:
        return _neg(b)
    if isinstance(b, _Num) and b.value == -1.0:
        return _neg(a)
    if isinstance(a, _Neg):
        return _neg(_mul(a.arg, b))
    if isinstance(b, _Neg):
        return _neg(_mul(a, b.arg))
    if isinstance(b, _Num) and not isinstance(a, _Num):   # numbers first: 2*p_x
        return _mul(b, a)
    if isinstance(a, _Num) and isinstance(b, _Mul) and isinstance(b.a, _Num):     # c1 (c2 u) = (c1 c2) u
        return _mul(_Num(a.value * b.a.value), b.b)
    if isinstance(a, _Num) and isinstance(b, _Div) and isinstance(b.b, _Num) and b.b.value != 0.0:
        return _mul(_Num(a.value / b.b.value), b.a)                                 # c1 (u / c2)
    return _Mul(a, b)


def _div(a: _Node, b: _Node) -> _Node:
    if _num(a, b):
        return _Num(_safe_div(a.value, b.value))
    if _is_zero(a):
        return _ZERO
    if _is_one(b):
        return a
    if isinstance(a, _Neg):
        return _neg(_div(a.arg, b))
    if isinstance(a, _Mul) and isinstance(a.a, _Num) and isinstance(b, _Num) and b.value != 0.0:
        return _mul(_Num(a.a.value / b.value), a.b)                                 # (c1 u) / c2
    return _Div(a, b)


def _pow(a: _Node, b: _Node) -> _Node:
    if _num(a, b):
        return _Num(_safe_pow(a.value, b.value))
    if _is_zero(b):
        return _ONE
    if _is_one(b):
        return a
    if _is_one(a):
        return _ONE
    return _Pow(a, b)


def _call(name: str, u: _Node) -> _Node:
    if isinstance(u, _Num):
        return _Num(float(_FUNCTIONS[name][0](u.value)))
    return _Call(name, u)


# ---------------------------------------------------------------- the safe parser
_ALLOWED = ("only numbers, p_x, p_y, pi, e, + - * / ** and the functions "
            + ", ".join(_USER_FUNCTIONS) + " are allowed")
_BINARY = {ast.Add: _add, ast.Sub: _sub, ast.Mult: _mul, ast.Div: _div, ast.Pow: _pow}
_OPERATOR_TEXT = {ast.FloorDiv: "//", ast.Mod: "%", ast.MatMult: "@", ast.LShift: "<<", ast.RShift: ">>",
                  ast.BitOr: "|", ast.BitAnd: "&", ast.BitXor: "^", ast.Not: "not", ast.Invert: "~"}
_NODE_TEXT = {ast.Subscript: "subscript", ast.Compare: "comparison", ast.Lambda: "lambda",
              ast.IfExp: "conditional expression", ast.ListComp: "comprehension",
              ast.SetComp: "comprehension", ast.DictComp: "comprehension", ast.GeneratorExp: "comprehension",
              ast.List: "list", ast.Tuple: "tuple", ast.Dict: "dict", ast.Set: "set",
              ast.BoolOp: "boolean operator", ast.NamedExpr: "assignment expression ':='",
              ast.JoinedStr: "f-string", ast.FormattedValue: "f-string", ast.Starred: "'*' unpacking",
              ast.Slice: "slice", ast.Await: "await", ast.Yield: "yield", ast.YieldFrom: "yield"}


def _show(text: str) -> str:
    """The expression for a message: repr (one line), shortened if long."""
    return repr(text if len(text) <= 60 else text[:57] + "...")


class _Parser:
    """Converts a whitelisted :mod:`ast` tree into an expression tree (nothing is executed)."""

    def __init__(self, text: str, key: str) -> None:
        self.text, self.key = text, key

    def fail(self, reason: str) -> ValueError:
        return ValueError(f"{self.key} = {_show(self.text)}: {reason}")

    def forbidden(self, found: str) -> ValueError:
        return self.fail(f"{_ALLOWED} (found {found})")

    def convert(self, node: ast.AST, depth: int = 0) -> _Node:
        if depth > _MAX_SYNTAX_DEPTH:
            raise self.fail(f"nested too deeply (more than {_MAX_SYNTAX_DEPTH} levels)")
        if isinstance(node, ast.Constant):
            v = node.value
            if isinstance(v, bool) or v is None or v is Ellipsis:
                raise self.forbidden(f"constant {v!r}")
            if isinstance(v, (str, bytes)):
                raise self.forbidden(f"string {v!r}" if len(repr(v)) <= 30 else "a string")
            if isinstance(v, complex):
                raise self.forbidden(f"complex number {v!r}")
            if isinstance(v, (int, float)):
                try:
                    value = float(v)
                except OverflowError:
                    raise self.fail("a number is too large") from None
                return _Num(value)
            raise self.forbidden(f"constant {type(v).__name__}")   # pragma: no cover - no other literals
        if isinstance(node, ast.Name):
            if node.id in _VARIABLES:
                return _Var(node.id)
            if node.id == "pi":
                return _Num(math.pi)
            if node.id == "e":
                return _Num(math.e)
            raise self.forbidden(f"name {node.id!r}")
        if isinstance(node, ast.UnaryOp):
            if isinstance(node.op, ast.UAdd):
                return self.convert(node.operand, depth + 1)
            if isinstance(node.op, ast.USub):
                return _neg(self.convert(node.operand, depth + 1))
            raise self.forbidden(f"operator {_OPERATOR_TEXT.get(type(node.op), type(node.op).__name__)!r}")
        if isinstance(node, ast.BinOp):
            make = _BINARY.get(type(node.op))
            if make is None:
                raise self.forbidden(f"operator {_OPERATOR_TEXT.get(type(node.op), type(node.op).__name__)!r}")
            return make(self.convert(node.left, depth + 1), self.convert(node.right, depth + 1))
        if isinstance(node, ast.Call):
            return self.call(node, depth)
        if isinstance(node, ast.Attribute):
            raise self.forbidden(f"attribute access '.{node.attr}'")
        raise self.forbidden(_NODE_TEXT.get(type(node), type(node).__name__))

    def call(self, node: ast.Call, depth: int) -> _Node:
        if not isinstance(node.func, ast.Name):
            try:
                what = ast.unparse(node.func)
            except Exception:  # pragma: no cover - unparse handles every parsed tree
                what = type(node.func).__name__
            raise self.forbidden(f"call of {what[:40]!r}")
        name = node.func.id
        if name not in _USER_FUNCTIONS:
            raise self.forbidden(f"call of {name!r}")
        for kw in node.keywords:
            if kw.arg is None:
                raise self.fail(f"{name}() takes one positional argument (found '**' unpacking)")
            raise self.fail(f"{name}() takes one positional argument (found keyword argument {kw.arg!r})")
        for arg in node.args:
            if isinstance(arg, ast.Starred):
                raise self.fail(f"{name}() takes one positional argument (found '*' unpacking)")
        if len(node.args) != 1:
            raise self.fail(f"{name}() takes exactly one argument (found {len(node.args)})")
        return _call(name, self.convert(node.args[0], depth + 1))


def _variables(node: _Node, seen: set[str] | None = None) -> set[str]:
    out: set[str] = set() if seen is None else seen
    stack = [node]
    while stack:
        n = stack.pop()
        if isinstance(n, _Var):
            out.add(n.name)
        stack.extend(n.children())
    return out


def _size_and_depth(roots: list[_Node]) -> tuple[int, int]:
    """Tree size (shared subtrees counted every time they occur) and depth, in time linear in the DAG."""
    memo: dict[int, tuple[int, int]] = {}

    def visit(n: _Node) -> tuple[int, int]:
        got = memo.get(id(n))
        if got is None:
            parts = [visit(c) for c in n.children()]
            got = (1 + sum(s for s, _ in parts), 1 + max((d for _, d in parts), default=0))
            memo[id(n)] = got
        return got

    size = depth = 0
    for r in roots:
        s, d = visit(r)
        size, depth = size + s, max(depth, d)
    return size, depth


@dataclass(frozen=True)
class _Compiled:
    h: _Node
    hx: _Node
    hy: _Node
    hxx: _Node
    hxy: _Node
    hyy: _Node


def _compile_expression(text: Any, key: str) -> _Compiled:
    """Parse ``text`` safely and differentiate it twice; ValueError (one line, naming ``key``) if not allowed."""
    if not isinstance(text, str):
        raise ValueError(f"{key} = {text!r}: must be a string (an expression in p_x and p_y)")
    if len(text) > MAX_EXPRESSION_LENGTH:
        raise ValueError(f"{key} = {_show(text)}: must be at most {MAX_EXPRESSION_LENGTH} characters "
                         f"(found {len(text)})")
    parser = _Parser(text, key)
    if not text.strip():
        raise parser.fail("must be a non-empty expression in p_x and p_y")
    try:
        tree = ast.parse(text.strip(), mode="eval")      # parsing only: builds a syntax tree, runs nothing
    except SyntaxError as exc:
        raise parser.fail(f"not a valid expression ({exc.msg})") from None
    except (ValueError, MemoryError, RecursionError) as exc:
        raise parser.fail(f"not a valid expression ({type(exc).__name__})") from None
    try:
        h = parser.convert(tree.body)
        if not _variables(h):
            raise parser.fail("must depend on p_x or p_y")
        hx, hy = h.diff("p_x"), h.diff("p_y")
        compiled = _Compiled(h, hx, hy, hx.diff("p_x"), hx.diff("p_y"), hy.diff("p_y"))
        size, depth = _size_and_depth([compiled.h, compiled.hx, compiled.hy, compiled.hxx, compiled.hxy,
                                       compiled.hyy])
    except RecursionError:
        raise parser.fail("too complex (nested too deeply)") from None
    if depth > _MAX_TREE_DEPTH or size > _MAX_TREE_SIZE:
        raise parser.fail("too complex: its derivatives grow too large")
    return compiled


@dataclass(frozen=True)
class ExpressionPath(AbstractImplicitPath):
    """A path whose ``h(p)`` is a text expression in ``p_x`` and ``p_y`` (m).

    Example: the ellipse with semi-axes 3 m and 2 m, ``ExpressionPath("(p_x/3)**2 + (p_y/2)**2 - 1")``.

    **Safety.** The text (at most 500 characters) is read with ``ast.parse(text, mode="eval")``
    and the resulting syntax tree is checked against a whitelist: numbers, the names ``p_x``,
    ``p_y``, ``pi``, ``e``, unary ``+``/``-``, binary ``+ - * / **`` and calls with one
    positional argument of ``sin, cos, tan, exp, log, sqrt, atan, sinh, cosh, tanh, abs``.
    Anything else (attribute access, subscripts, other names or calls, comparisons, lambdas,
    comprehensions, strings, keyword arguments, ...) raises a one-line ValueError. Accepted
    trees are converted into this module's own expression tree; the text is never compiled to
    code, evaluated or executed. The expression must depend on ``p_x`` or ``p_y``.

    **Derivatives.** ∇h and the Hessian are symbolic derivatives of the tree (sum, product,
    quotient and chain rules; ``(a^c)' = c a^(c−1) a'`` for an exponent without the variable and
    ``(a^b)' = a^b (b' log a + b a'/a)``, from ``a^b = exp(b log a)``, otherwise), simplified
    (numbers folded, 0 and 1 terms dropped), so they are exact up to rounding. ``abs`` has the
    derivative ``sign(u)`` (0 at u = 0) and second derivative 0.

    **Evaluation** walks the tree with :mod:`math` (one point) or NumPy (:meth:`fields`). Where
    h or a derivative is not finite (log of a negative number, division by zero, overflow) the
    result is nan or ±inf; nothing is raised.

    Parameters
    ----------
    expression : str
        h(p), in the variables ``p_x`` and ``p_y`` (m).
    """

    expression: str

    def __post_init__(self) -> None:
        object.__setattr__(self, "_tree", _compile_expression(self.expression, "guidance.path.h"))

    # the derived trees are rebuilt from the text, so pickling and copying carry only the text
    def __reduce__(self):
        return (type(self), (self.expression,))

    def h(self, p) -> float:
        return float(self._tree.h.ev(float(p[0]), float(p[1])))

    def gradient(self, p) -> np.ndarray:
        x, y = float(p[0]), float(p[1])
        t = self._tree
        return np.array([t.hx.ev(x, y), t.hy.ev(x, y)], dtype=float)

    def hessian(self, p) -> np.ndarray:
        x, y = float(p[0]), float(p[1])
        t = self._tree
        hxy = t.hxy.ev(x, y)
        return np.array([[t.hxx.ev(x, y), hxy], [hxy, t.hyy.ev(x, y)]], dtype=float)

    def fields(self, points):
        q = np.asarray(points, dtype=float).reshape(-1, 2)
        x, y = q[:, 0], q[:, 1]
        n = len(q)
        t = self._tree
        hv, grad, hess = np.empty(n), np.empty((n, 2)), np.empty((n, 2, 2))
        with np.errstate(all="ignore"):     # assignment broadcasts constant derivatives
            hv[:] = t.h.vec(x, y)
            grad[:, 0] = t.hx.vec(x, y)
            grad[:, 1] = t.hy.vec(x, y)
            hess[:, 0, 0] = t.hxx.vec(x, y)
            hess[:, 0, 1] = hess[:, 1, 0] = t.hxy.vec(x, y)
            hess[:, 1, 1] = t.hyy.vec(x, y)
        return hv, grad, hess

    def _h_many(self, points):
        q = np.asarray(points, dtype=float).reshape(-1, 2)
        out = np.empty(len(q))
        with np.errstate(all="ignore"):
            out[:] = self._tree.h.vec(q[:, 0], q[:, 1])
        return out

    def derivative_expressions(self) -> dict[str, str]:
        """The simplified derivative trees as text: ``h_x``, ``h_y``, ``h_xx``, ``h_xy``, ``h_yy``."""
        t = self._tree
        return {"h": str(t.h), "h_x": str(t.hx), "h_y": str(t.hy), "h_xx": str(t.hxx), "h_xy": str(t.hxy),
                "h_yy": str(t.hyy)}

    def describe(self) -> dict[str, Any]:
        return {"kind": "implicit", "h": self.expression}


# ====================================================================================== scenario tables
def _read_line(tab: "TableReader") -> AbstractImplicitPath:
    return ImplicitLine(tuple(tab.vector("point", 2, [0.0, 0.0])), tab.angle("direction", 0.0))


def _read_circle(tab: "TableReader") -> AbstractImplicitPath:
    return Circle(tuple(tab.vector("centre", 2)), tab.number("radius", gt=0))


def _read_sinusoid(tab: "TableReader") -> AbstractImplicitPath:
    return Sinusoid(tab.number("amplitude", ge=0), tab.number("wavelength", gt=0),
                    phase=tab.angle("phase", 0.0), offset=tab.number("offset", 0.0))


def _read_implicit(tab: "TableReader") -> AbstractImplicitPath:
    from ..scenarios.reader import ScenarioError

    text = tab.string("h")
    try:
        _compile_expression(text, tab.key("h"))
    except ValueError as exc:
        raise ScenarioError(str(exc)) from None
    return ExpressionPath(text)


_READERS: dict[str, Callable[["TableReader"], AbstractImplicitPath]] = {
    "line": _read_line, "circle": _read_circle, "sinusoid": _read_sinusoid, "implicit": _read_implicit,
}
#: The ``kind`` values of a path table.
PATH_KINDS = tuple(_READERS)


def path_from_mapping(tab: "TableReader") -> AbstractImplicitPath:
    """Read a path table such as ``{ kind = "circle", centre = [4, 0], radius = 3 }``.

    Kinds and keys (lengths in m, angles in rad, or degrees under ``*_deg``):

    - ``line`` (the default kind): ``point = [x0, y0]`` (default [0, 0]), ``direction`` /
      ``direction_deg`` (default 0) — :class:`ImplicitLine`;
    - ``circle``: ``centre = [cx, cy]``, ``radius`` > 0 — :class:`Circle`;
    - ``sinusoid``: ``amplitude`` ≥ 0, ``wavelength`` > 0, optional ``phase`` / ``phase_deg``
      and ``offset`` — :class:`Sinusoid`;
    - ``implicit``: ``h = "<expression in p_x, p_y>"`` — :class:`ExpressionPath`.

    Parameters
    ----------
    tab : TableReader
        The table, with its dotted location (e.g. ``TableReader(data, "guidance.path")``) for
        messages.

    Returns
    -------
    AbstractImplicitPath

    Raises
    ------
    ScenarioError
        One line naming the key, the value and what is allowed; unknown keys are rejected.
        :meth:`AbstractImplicitPath.describe` gives a table that reads back to an equal path.
    """
    kind = tab.choice("kind", PATH_KINDS, "line")
    path = _READERS[kind](tab)
    tab.finish()
    return path
