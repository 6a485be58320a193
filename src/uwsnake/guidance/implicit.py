"""Planar paths given implicitly, P = {p : h(p) = 0}, for the guidance of Chapter 4.

The path-following vector field (4.7) and its integral form (4.14) need, at the position p of
the robot (m), the value ``h(p)`` and the gradient ``dh_pᵀ = ∇h(p)``; the tangent direction is
``[[0, 1], [−1, 0]] ∇h``. This module provides

- :class:`AbstractImplicitPath`, the contract: ``h``, ``gradient``, ``hessian``, ``distance``,
  ``describe`` (and a vectorised ``fields``), and :meth:`~AbstractImplicitPath.path_kernel`,
  the path's compiled functions for the guidance kernel;
- the paths of Section 4.3.2: :class:`ImplicitLine` (the straight line ``h = p_y`` by default),
  :class:`Circle` (``h = p_y² + (p_x − 4)² − 9``) and :class:`Sinusoid`
  (``h = p_y − 2 sin(2π p_x / 12)``). Their equations live once, in the compiled kernels
  :func:`line_fields`, :func:`circle_fields` and :func:`sinusoid_fields` (dispatched by
  :func:`builtin_path_fields` on the kind code in ``prm[0]``); the Python methods call them;
- :class:`ExpressionPath`, where ``h`` is a text expression in ``p_x`` and ``p_y`` from a
  scenario file. The text is parsed with :func:`ast.parse` into a syntax tree that is checked
  against a whitelist and converted into a SymPy expression; it is never compiled or executed.
  SymPy differentiates it; numba source for ``h``, ∇h and the Hessian is printed from the
  SymPy expressions (:meth:`ExpressionPath.kernel_source`);
- :func:`path_from_mapping`, which reads a ``[guidance.path]`` scenario table.

**Compiled path functions.** Every compiled path has the two functions

    ``path_h(p_x, p_y, prm) -> h``  and  ``path_fields(p_x, p_y, prm, out)``

with ``out = [h, ∂h/∂p_x, ∂h/∂p_y, ∂²h/∂p_x², ∂²h/∂p_x∂p_y, ∂²h/∂p_y²]`` (6 floats) and ``prm``
the path's parameter vector (:class:`PathKernel`); ``prm[0]`` is a kind code
(:data:`KIND_LINE`, :data:`KIND_CIRCLE`, :data:`KIND_SINUSOID`, :data:`KIND_EXPRESSION`).

Units: positions and distances in m; ``h`` has the units of the expression (m for a line and
the sinusoid, m² for the circle), its gradient those units per m, its Hessian per m².
"""

from __future__ import annotations

import ast
import functools
import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Callable

import numpy as np

from ..registry import PATHS, choose_component, register_component
from ..sim.kernel import compile_source, njit

if TYPE_CHECKING:  # imported lazily at run time: the scenario package imports the blocks
    from ..scenarios.reader import TableReader

__all__ = ["AbstractImplicitPath", "ImplicitLine", "Circle", "Sinusoid", "ExpressionPath", "PathKernel",
           "PATH_KINDS", "path_from_mapping", "MAX_EXPRESSION_LENGTH", "KIND_LINE", "KIND_CIRCLE",
           "KIND_SINUSOID", "KIND_EXPRESSION", "line_fields", "circle_fields", "sinusoid_fields",
           "builtin_path_fields", "builtin_path_h", "builtin_path_fields_many", "sinusoid_distance",
           "sinusoid_distances"]

#: Longest accepted text of an :class:`ExpressionPath` (characters).
MAX_EXPRESSION_LENGTH = 500
_MAX_SYNTAX_DEPTH = 200       # nesting depth of the parsed expression
_MAX_TREE_DEPTH = 400         # depth of h and its derivatives (keeps recursion far from the limit)
_MAX_TREE_SIZE = 200_000      # nodes of h and its derivatives, shared subtrees counted each time
_MAX_FIRST_SIZE = 6_000       # nodes of h and ∇h (same count): bounds the time SymPy takes for the Hessian
_MAX_INLINE_DEPTH = 40        # nesting of one generated statement (deeper nodes become temporaries)

#: Kind codes, ``prm[0]`` of a compiled path's parameter vector.
KIND_LINE, KIND_CIRCLE, KIND_SINUSOID, KIND_EXPRESSION = 0.0, 1.0, 2.0, 3.0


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
@dataclass(frozen=True, eq=False)
class PathKernel:
    """The compiled functions of a path (see the module docstring for their signatures).

    Attributes
    ----------
    params : ndarray
        ``prm``, the path's parameter vector (``prm[0]`` is the kind code).
    h, fields
        ``path_h(p_x, p_y, prm) -> float`` and ``path_fields(p_x, p_y, prm, out)``: module-level
        njit functions, or the names of functions defined in ``source``.
    source : str
        Generated Python source defining the functions named by strings ("" for none).
    """

    params: np.ndarray
    h: Any
    fields: Any
    source: str = ""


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

    def path_kernel(self) -> "PathKernel | None":
        """The path's compiled functions (:class:`PathKernel`), or None for a Python-only path.

        The guidance kernel of :class:`~uwsnake.guidance.vector_field.PathFollowingGuidance`
        calls them; a path without them can be evaluated from Python but not followed by the
        compiled guidance. The built-in kinds and :class:`ExpressionPath` have them.
        """
        return None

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

    def distances(self, points) -> np.ndarray:
        """:meth:`distance` at each row of ``points`` (n, 2), m (shape (n,)).

        The generic version calls :meth:`distance` point by point; the built-in paths evaluate
        all points at once (the line and the circle in closed form, the sinusoid in compiled
        code), which is what the metrics of a run (one distance per output sample) use."""
        q = np.asarray(points, dtype=float).reshape(-1, 2)
        return np.array([self.distance(r) for r in q], dtype=float)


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



# ====================================================================================== compiled built-in paths
# prm layouts (the kind code first):
#   line      [KIND_LINE, x0, y0, cos γ, sin γ]
#   circle    [KIND_CIRCLE, c_x, c_y, r]
#   sinusoid  [KIND_SINUSOID, A, k = 2π/λ, phase, offset]
@njit
def line_fields(px, py, prm, out):  # pragma: no cover - compiled
    """The straight line ``h = −sin γ (p_x − x₀) + cos γ (p_y − y₀)`` (m), ∇h = [−sin γ, cos γ], Hessian 0.

    ``prm = [KIND_LINE, x₀ (m), y₀ (m), cos γ, sin γ]``; fills ``out`` (6 floats, see the module docstring).
    """
    c = prm[3]
    s = prm[4]
    out[0] = -s * (px - prm[1]) + c * (py - prm[2])
    out[1] = -s
    out[2] = c
    out[3] = 0.0
    out[4] = 0.0
    out[5] = 0.0


@njit
def circle_fields(px, py, prm, out):  # pragma: no cover - compiled
    """The circle ``h = (p_x − c_x)² + (p_y − c_y)² − r²`` (m²), ∇h = 2 (p − c), Hessian 2 I.

    ``prm = [KIND_CIRCLE, c_x (m), c_y (m), r (m)]``; fills ``out`` (6 floats).
    """
    dx = px - prm[1]
    dy = py - prm[2]
    r = prm[3]
    out[0] = dx * dx + dy * dy - r * r
    out[1] = 2.0 * dx
    out[2] = 2.0 * dy
    out[3] = 2.0
    out[4] = 0.0
    out[5] = 2.0


@njit
def sinusoid_fields(px, py, prm, out):  # pragma: no cover - compiled
    """The sine wave ``h = p_y − offset − A sin(k p_x + phase)`` (m), k = 2π/λ.

    ∇h = [−A k cos(k p_x + phase), 1], ∂²h/∂p_x² = A k² sin(k p_x + phase), other second
    derivatives 0. ``prm = [KIND_SINUSOID, A (m), k (rad/m), phase (rad), offset (m)]``.
    """
    a = prm[1]
    k = prm[2]
    arg = k * px + prm[3]
    s = math.sin(arg)
    c = math.cos(arg)
    out[0] = py - prm[4] - a * s
    out[1] = -a * k * c
    out[2] = 1.0
    out[3] = a * k * k * s
    out[4] = 0.0
    out[5] = 0.0


@njit
def builtin_path_fields(px, py, prm, out):  # pragma: no cover - compiled
    """``out = [h, h_x, h_y, h_xx, h_xy, h_yy]`` of the built-in path whose kind code is ``prm[0]``."""
    kind = prm[0]
    if kind == 0.0:
        line_fields(px, py, prm, out)
    elif kind == 1.0:
        circle_fields(px, py, prm, out)
    elif kind == 2.0:
        sinusoid_fields(px, py, prm, out)
    else:
        raise ValueError("builtin_path_fields: unknown path kind code in prm[0]")


@njit
def builtin_path_h(px, py, prm):  # pragma: no cover - compiled
    """``h(p)`` of the built-in path ``prm`` (the first entry of :func:`builtin_path_fields`)."""
    f = np.empty(6)
    builtin_path_fields(px, py, prm, f)
    return f[0]


@njit
def builtin_path_fields_many(q, prm, hv, grad, hess):  # pragma: no cover - compiled
    """:func:`builtin_path_fields` at the rows of ``q`` (n, 2): ``hv`` (n,), ``grad`` (n, 2), ``hess`` (n, 2, 2)."""
    f = np.empty(6)
    for i in range(q.shape[0]):
        builtin_path_fields(q[i, 0], q[i, 1], prm, f)
        hv[i] = f[0]
        grad[i, 0] = f[1]
        grad[i, 1] = f[2]
        hess[i, 0, 0] = f[3]
        hess[i, 0, 1] = f[4]
        hess[i, 1, 0] = f[4]
        hess[i, 1, 1] = f[5]


@njit
def _sine_dphi(x, px, py, prm, f):  # pragma: no cover - compiled
    """Half the derivative of ``|q(x) − p|²`` along the sinusoid ``q(x) = (x, −h(x, 0))``."""
    sinusoid_fields(x, 0.0, prm, f)
    return (x - px) + (-f[0] - py) * -f[1]


@njit
def _sine_phi(x, px, py, prm, f):  # pragma: no cover - compiled
    """``|q(x) − p|²`` along the sinusoid."""
    sinusoid_fields(x, 0.0, prm, f)
    return (x - px) ** 2 + (-f[0] - py) ** 2


@njit
def sinusoid_distance(px, py, prm):  # pragma: no cover - compiled
    """Signed distance (m, positive above the curve) from ``(px, py)`` to the sinusoid ``prm``
    (:func:`sinusoid_fields`) by a global search along x.

    The curve is the graph ``y = f(x)``; the point ``(p_x, f(p_x))`` is ``|h(p)|`` away, so the
    nearest point has ``|x − p_x| ≤ |h(p)|``. ``|q(x) − p|²`` is sampled on that interval (at
    least 64 samples per wavelength, at most 8 193 samples), and the three best local minima are
    refined on the bracket of their neighbouring samples: where the derivative changes sign
    there, by bisection of the derivative down to adjacent floating-point numbers (the root to
    rounding; the distance is stationary there, so its error is of second order), otherwise by a
    golden-section search to ``1e-13 (1 + |p_x| + |h|)``; the smallest wins. Exact up to rounding
    unless the interval holds more than about 128 wavelengths (|h| > 64 λ), where the sampling
    is coarser. NaN for a non-finite ``h(p)``.
    """
    f = np.empty(6)
    sinusoid_fields(px, py, prm, f)
    hp = f[0]
    if not math.isfinite(hp):
        return math.nan
    if hp == 0.0:
        return 0.0
    w = abs(hp)
    lam = 2.0 * math.pi / prm[2]
    n = int(min(max(math.ceil(2.0 * w / (lam / 64.0)) + 1, 65), 8193))
    xs = np.linspace(px - w, px + w, n)
    vals = np.empty(n)
    for i in range(n):
        vals[i] = _sine_phi(xs[i], px, py, prm, f)
    # the three lowest interior local minima (the global minimum of the samples if none)
    cand = np.full(3, -1)
    cval = np.full(3, np.inf)
    for i in range(1, n - 1):
        v = vals[i]
        if v <= vals[i - 1] and v <= vals[i + 1] and v < cval[2]:
            k = 2
            while k > 0 and v < cval[k - 1]:
                cand[k] = cand[k - 1]
                cval[k] = cval[k - 1]
                k -= 1
            cand[k] = i
            cval[k] = v
    if cand[0] < 0:
        cand[0] = int(np.argmin(vals))
    best = w * w
    for c in range(3):
        i = cand[c]
        if i < 0:
            break
        lo = xs[max(i - 1, 0)]
        hi = xs[min(i + 1, n - 1)]
        dlo = _sine_dphi(lo, px, py, prm, f)
        dhi = _sine_dphi(hi, px, py, prm, f)
        if dlo < 0.0 < dhi:
            for _ in range(200):                     # bisection to adjacent floats
                mid = 0.5 * (lo + hi)
                if not (lo < mid < hi):
                    break
                if _sine_dphi(mid, px, py, prm, f) < 0.0:
                    lo = mid
                else:
                    hi = mid
            x = 0.5 * (lo + hi)
        else:                                        # golden-section search on |q - p|²
            xtol = 1e-13 * (1.0 + abs(px) + w)
            r = 0.5 * (math.sqrt(5.0) - 1.0)
            a, b = lo, hi
            x1 = b - r * (b - a)
            x2 = a + r * (b - a)
            f1 = _sine_phi(x1, px, py, prm, f)
            f2 = _sine_phi(x2, px, py, prm, f)
            for _ in range(200):
                if b - a <= xtol:
                    break
                if f1 <= f2:
                    b = x2
                    x2 = x1
                    f2 = f1
                    x1 = b - r * (b - a)
                    f1 = _sine_phi(x1, px, py, prm, f)
                else:
                    a = x1
                    x1 = x2
                    f1 = f2
                    x2 = a + r * (b - a)
                    f2 = _sine_phi(x2, px, py, prm, f)
            x = 0.5 * (a + b)
        best = min(best, _sine_phi(x, px, py, prm, f), vals[i])
    return math.copysign(math.sqrt(best), hp)


@njit
def sinusoid_distances(q, prm, out):  # pragma: no cover - compiled
    """:func:`sinusoid_distance` at the rows of ``q`` (n, 2) into ``out`` (n,)."""
    for i in range(q.shape[0]):
        out[i] = sinusoid_distance(q[i, 0], q[i, 1], prm)


class _BuiltinPath(AbstractImplicitPath):
    """The Python methods of a built-in path: each calls the compiled :func:`builtin_path_fields`."""

    def _params(self) -> np.ndarray:      # pragma: no cover - abstract
        raise NotImplementedError

    @property
    def _prm(self) -> np.ndarray:
        prm = self.__dict__.get("_prm_cache")
        if prm is None:
            prm = np.ascontiguousarray(self._params(), dtype=np.float64)
            object.__setattr__(self, "_prm_cache", prm)
        return prm

    def _f(self, p) -> np.ndarray:
        out = np.empty(6)
        builtin_path_fields(float(p[0]), float(p[1]), self._prm, out)
        return out

    def path_kernel(self) -> PathKernel:
        return PathKernel(self._prm.copy(), builtin_path_h, builtin_path_fields)

    def h(self, p) -> float:
        return float(builtin_path_h(float(p[0]), float(p[1]), self._prm))

    def gradient(self, p) -> np.ndarray:
        f = self._f(p)
        return np.array([f[1], f[2]])

    def hessian(self, p) -> np.ndarray:
        f = self._f(p)
        return np.array([[f[3], f[4]], [f[4], f[5]]])

    def fields(self, points):
        q = np.ascontiguousarray(np.asarray(points, dtype=np.float64).reshape(-1, 2))
        n = q.shape[0]
        hv, grad, hess = np.empty(n), np.empty((n, 2)), np.empty((n, 2, 2))
        builtin_path_fields_many(q, self._prm, hv, grad, hess)
        return hv, grad, hess


@dataclass(frozen=True)
class ImplicitLine(_BuiltinPath):
    """The straight line through ``point`` with direction angle ``direction`` (rad from the x axis).

    ``h(p) = −sin γ (p_x − x₀) + cos γ (p_y − y₀)``: the signed distance, positive to the left
    of the direction of travel (the cross-track error of :class:`~uwsnake.guidance.paths.StraightLine`).
    The default is the straight path of Section 4.3.2, ``h(p) = p_y`` (the x axis, travelled
    towards +x). Compiled: :func:`line_fields`.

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

    def _params(self) -> np.ndarray:
        return np.array([KIND_LINE, self.point[0], self.point[1], math.cos(self.direction),
                         math.sin(self.direction)])

    def distance(self, p) -> float:
        """Signed distance, exact: ``h(p)`` itself (left positive), m."""
        return self.h(p)

    def distances(self, points) -> np.ndarray:
        """:meth:`distance` at the rows of ``points`` (n, 2): ``h`` there, m."""
        return self.fields(points)[0]

    def describe(self) -> dict[str, Any]:
        return {"kind": "line", "point": list(self.point), "direction": self.direction}


@dataclass(frozen=True)
class Circle(_BuiltinPath):
    """The circle ``h(p) = (p_x − c_x)² + (p_y − c_y)² − r²`` (h in m², negative inside).

    Section 4.3.2 uses ``h(p) = p_y² + (p_x − 4)² − 9``: ``Circle((4, 0), 3)``. With (4.7) the
    tangent ``[[0, 1], [−1, 0]] ∇h`` runs clockwise. Compiled: :func:`circle_fields`.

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

    def _params(self) -> np.ndarray:
        return np.array([KIND_CIRCLE, self.centre[0], self.centre[1], self.radius])

    def distance(self, p) -> float:
        """Signed distance, exact: ``|p − c| − r`` (negative inside), m."""
        return math.hypot(float(p[0]) - self.centre[0], float(p[1]) - self.centre[1]) - self.radius

    def distances(self, points) -> np.ndarray:
        """:meth:`distance` at the rows of ``points`` (n, 2), m."""
        q = np.asarray(points, dtype=float).reshape(-1, 2)
        return np.hypot(q[:, 0] - self.centre[0], q[:, 1] - self.centre[1]) - self.radius

    def describe(self) -> dict[str, Any]:
        return {"kind": "circle", "centre": list(self.centre), "radius": self.radius}


@dataclass(frozen=True)
class Sinusoid(_BuiltinPath):
    """The sine wave ``h(p) = p_y − offset − A sin(2π p_x / λ + phase)`` (h in m).

    Section 4.3.2 uses ``h(p) = p_y − 2 sin(2π p_x / 12)``: ``Sinusoid(2, 12)``. The sign of h
    is positive above the curve (left of travel towards +x). Compiled: :func:`sinusoid_fields`.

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

    def _params(self) -> np.ndarray:
        return np.array([KIND_SINUSOID, self.amplitude, self.wavenumber, self.phase, self.offset])

    def curve(self, x):
        """``y = offset + A sin(k x + phase)`` of the curve at abscissa ``x`` (m); works on arrays.

        Evaluated as ``−h(x, 0)`` with the compiled kernel (exactly ``offset + A sin(k x + phase)``).
        """
        xa = np.asarray(x, dtype=float)
        q = np.column_stack([xa.ravel(), np.zeros(xa.size)])
        y = -self.fields(q)[0]
        return y.reshape(xa.shape) if xa.ndim else float(y[0])

    def distance(self, p) -> float:
        """Signed distance (positive above the curve), m, by a global search along x
        (compiled: :func:`sinusoid_distance`, whose docstring gives the method)."""
        return float(sinusoid_distance(float(p[0]), float(p[1]), self._prm))

    def distances(self, points) -> np.ndarray:
        """:meth:`distance` at the rows of ``points`` (n, 2), m, in one compiled loop."""
        q = np.ascontiguousarray(np.asarray(points, dtype=np.float64).reshape(-1, 2))
        out = np.empty(q.shape[0])
        sinusoid_distances(q, self._prm, out)
        return out

    def describe(self) -> dict[str, Any]:
        return {"kind": "sinusoid", "amplitude": self.amplitude, "wavelength": self.wavelength,
                "phase": self.phase, "offset": self.offset}


def _first(v) -> float:
    return float(v[0]) if isinstance(v, np.ndarray) else float(v)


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
    trees are converted into a SymPy expression built from the symbols, numbers and functions of
    :mod:`uwsnake.guidance._expression`; the text is never compiled to code, evaluated or executed, and no part of it
    reaches the generated source (:meth:`kernel_source`), which is printed from the SymPy
    expressions. The expression must depend on ``p_x`` or ``p_y``. Numbers are folded as they
    are read, with float arithmetic; a constant part that is not finite (``1/0``, ``log(0)``,
    ``(-8)**(1/3)``, ``exp(1000)``) is rejected, as are expressions whose derivatives SymPy
    cannot write as real functions of the whitelist (e.g. ``(-2)**p_x``, whose derivative
    holds ``log(-2)``).

    **Derivatives.** ∇h and the Hessian are SymPy's symbolic derivatives, so they are exact up
    to rounding. ``abs`` has the derivative ``sign(u)`` (0 at u = 0) and second derivative 0.
    Expressions whose derivatives grow too large (more than about 6 000 nodes for ∇h) are
    rejected, so that SymPy's work stays within a few seconds.

    **Evaluation.** h, ∇h and the Hessian form one straight-line program (common
    subexpressions computed once). :meth:`kernel_source` prints it as numba functions
    ``path_h``/``path_fields`` (:meth:`path_kernel`, used by the compiled guidance);
    :meth:`h`, :meth:`gradient`, :meth:`hessian` and :meth:`fields` evaluate the same program
    with NumPy, without generating code (so the Python methods work where code generation is
    unwanted, and agree with the compiled functions up to the last bits of the library math
    functions). Where h or a derivative is not finite (log of a negative number, division by
    zero, overflow) the result is nan or ±inf; nothing is raised.

    Parameters
    ----------
    expression : str
        h(p), in the variables ``p_x`` and ``p_y`` (m).
    """

    expression: str

    def __post_init__(self) -> None:
        from ._expression import _compile_expression     # SymPy, loaded when an expression path is used
        object.__setattr__(self, "_tree", _compile_expression(self.expression, "guidance.path.h"))

    # the derived expressions are rebuilt from the text, so pickling and copying carry only the text
    def __reduce__(self):
        return (type(self), (self.expression,))

    def _at(self, p) -> list:
        return self._tree.eval_all(np.array([float(p[0])]), np.array([float(p[1])]))

    def h(self, p) -> float:
        return _first(self._tree.eval_h(np.array([float(p[0])]), np.array([float(p[1])]))[0])

    def gradient(self, p) -> np.ndarray:
        v = self._at(p)
        return np.array([_first(v[1]), _first(v[2])])

    def hessian(self, p) -> np.ndarray:
        v = self._at(p)
        hxy = _first(v[4])
        return np.array([[_first(v[3]), hxy], [hxy, _first(v[5])]])

    def fields(self, points):
        q = np.asarray(points, dtype=float).reshape(-1, 2)
        n = len(q)
        v = self._tree.eval_all(np.ascontiguousarray(q[:, 0]), np.ascontiguousarray(q[:, 1]))
        hv, grad, hess = np.empty(n), np.empty((n, 2)), np.empty((n, 2, 2))
        hv[:] = v[0]                         # assignment broadcasts constant derivatives
        grad[:, 0] = v[1]
        grad[:, 1] = v[2]
        hess[:, 0, 0] = v[3]
        hess[:, 0, 1] = hess[:, 1, 0] = v[4]
        hess[:, 1, 1] = v[5]
        return hv, grad, hess

    def _h_many(self, points):
        q = np.asarray(points, dtype=float).reshape(-1, 2)
        out = np.empty(len(q))
        out[:] = self._tree.eval_h(np.ascontiguousarray(q[:, 0]), np.ascontiguousarray(q[:, 1]))[0]
        return out

    def sympy_expressions(self) -> dict[str, "sympy.Expr"]:
        """h and its derivatives as SymPy expressions in the real symbols ``p_x``, ``p_y``.

        ``abs`` and its derivative appear as the functions ``_Abs`` and ``_Sign`` of
        :mod:`uwsnake.guidance._expression`.
        """
        t = self._tree
        return {"h": t.h, "h_x": t.hx, "h_y": t.hy, "h_xx": t.hxx, "h_xy": t.hxy, "h_yy": t.hyy}

    def derivative_expressions(self) -> dict[str, str]:
        """h and its derivatives as text: ``h``, ``h_x``, ``h_y``, ``h_xx``, ``h_xy``, ``h_yy``.

        Numbers print as floats (``0.5*p_y``); except for ``sign`` (the derivative of ``abs``),
        the text reads back as an expression of the whitelist.
        """
        from ._expression import _TEXT
        return {k: _TEXT.doprint(v) for k, v in self.sympy_expressions().items()}

    def kernel_source(self) -> str:
        """Python source defining the numba functions ``path_h(p_x, p_y, prm)`` and ``path_fields(p_x, p_y, prm, out)``.

        Printed from the SymPy expressions: it holds only numbers, ``p_x``, ``p_y``, ``prm``,
        ``out``, temporaries ``_c<i>``, arithmetic and ``math``/``np`` functions of the whitelist.
        """
        return self._tree.source

    def path_kernel(self) -> PathKernel:
        return PathKernel(np.array([KIND_EXPRESSION]), "path_h", "path_fields", self._tree.source)

    def compiled(self):
        """The module compiled from :meth:`kernel_source` (``path_h``, ``path_fields``), via
        :func:`uwsnake.sim.kernel.compile_source`."""
        return compile_source(self._tree.source, prefix="path")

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

    from ._expression import _compile_expression
    text = tab.string("h")
    try:
        _compile_expression(text, tab.key("h"))
    except ValueError as exc:
        raise ScenarioError(str(exc)) from None
    return ExpressionPath(text)


# the built-in path kinds, registered in uwsnake.registry.PATHS (docs/registry.md: a new kind is a
# class with its kernel and one register_component(PATHS, kind=…, read=…) call)
for _kind, _read, _cls in (("line", _read_line, ImplicitLine), ("circle", _read_circle, Circle),
                           ("sinusoid", _read_sinusoid, Sinusoid), ("implicit", _read_implicit, ExpressionPath)):
    register_component(PATHS, kind=_kind, read=_read, build=_cls, module=__name__,
                       description=(_cls.__doc__ or "").strip().split("\n")[0])
#: The built-in ``kind`` values of a path table (``registry.component_kinds(PATHS)`` lists all).
PATH_KINDS = ("line", "circle", "sinusoid", "implicit")


def path_from_mapping(tab: "TableReader") -> AbstractImplicitPath:
    """Read a path table such as ``{ kind = "circle", centre = [4, 0], radius = 3 }``.

    Kinds and keys (lengths in m, angles in rad, or degrees under ``*_deg``):

    - ``line`` (the default kind): ``point = [x0, y0]`` (default [0, 0]), ``direction`` /
      ``direction_deg`` (default 0) — :class:`ImplicitLine`;
    - ``circle``: ``centre = [cx, cy]``, ``radius`` > 0 — :class:`Circle`;
    - ``sinusoid``: ``amplitude`` ≥ 0, ``wavelength`` > 0, optional ``phase`` / ``phase_deg``
      and ``offset`` — :class:`Sinusoid`;
    - ``implicit``: ``h = "<expression in p_x, p_y>"`` — :class:`ExpressionPath`;
    - any kind registered in :data:`uwsnake.registry.PATHS` (``read(tab) -> path``).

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
    path = choose_component(PATHS, tab, "kind", "line").read(tab)
    tab.finish()
    return path
