"""The path environments' actions, observations and rewards on arrays of robots (docs/envs.md).

One implementation for ``uwsnake/PathFollowing-v0`` and ``uwsnake/ObstacleAvoidance-v0``, used by
a single environment (one row) and by the vector environment (one row per robot), so robot i of a
vector env and a single env with the same seed and actions agree bit for bit by construction:
each row's arithmetic is the same compiled scalar code, whatever the number of rows.

:class:`PathRows` holds each robot's episode (its path's compiled parameters, its obstacles) and
its last measurement (the signals the observation needs, the distance from the path and the
tangent (4.7)). The compiled functions below loop over the rows:

- :func:`path_geometry`: the signed distance from the path and the unit tangent (4.7) at a point,
  with the built-in paths' compiled fields (:func:`~uwsnake.guidance.implicit.builtin_path_fields`);
  an expression path's ``h, ∇h`` come from its own evaluation (:meth:`ExpressionPath.fields`,
  NumPy, elementwise), done for all robots following that expression at once;
- :func:`clearance_rows`: the smallest distance from a link's CM to an obstacle's rim;
- :func:`observe_rows` and :func:`reward_rows`: the observation and the reward, termination and
  truncation, as documented in :mod:`uwsnake.envs.path`;
- :func:`apply_offset_frequency`, :func:`apply_heading_speed`: the action written into the state
  (compensators (4.2)) or the held references of (4.5)-(4.6).
"""

from __future__ import annotations

import math

import numpy as np

from ..guidance.implicit import KIND_EXPRESSION, builtin_path_fields
from ..sim.kernel import njit

__all__ = ["PathRows", "path_geometry", "clearance_rows", "observe_rows", "reward_rows",
           "apply_offset_frequency", "apply_heading_speed", "PRM_SIZE"]

#: Length of a row of compiled path parameters (the built-in paths' ``prm``, zero-padded).
PRM_SIZE = 6
#: The columns of a row of measured signals: position (2), θ̄ (1), v_rel (2), θ̇_N (1), θ_N (1),
#: then optionally the current estimate (2), then the plant state (obstacle avoidance).
S_POS, S_THETA, S_VREL, S_RATE, S_HEAD, S_EST = 0, 2, 3, 5, 6, 7
#: π/180 as CPython's math.radians multiplies by it (numba's math.radians rounds differently)
DEG_TO_RAD = math.pi / 180.0


@njit(nogil=True)
def path_geometry(P, prm, F, dist, tan):  # pragma: no cover - compiled
    """Signed distance ``dist[r]`` (m) and unit tangent (4.7) ``tan[r] = [h_y, −h_x]/|∇h|`` at the points
    ``P[r]`` of the paths ``prm[r]`` (kind code ``prm[r, 0]``; for an expression path, kind 3, ``F[r, :3]``
    holds ``h, h_x, h_y`` at ``P[r]``). The distance is exact for lines (h) and circles (|p − c| − r), and
    ``h/|∇h|`` otherwise; NaN where ∇h is zero or not finite."""
    f = np.empty(6)
    for r in range(P.shape[0]):
        kind = prm[r, 0]
        if kind == 3.0:
            h, hx, hy = F[r, 0], F[r, 1], F[r, 2]
        else:
            builtin_path_fields(P[r, 0], P[r, 1], prm[r], f)
            h, hx, hy = f[0], f[1], f[2]
        norm = math.hypot(hx, hy)
        if not (norm > 0.0 and math.isfinite(norm)):
            dist[r] = math.nan
            tan[r, 0] = math.nan
            tan[r, 1] = math.nan
            continue
        if kind == 0.0:
            dist[r] = h
        elif kind == 1.0:
            dist[r] = math.hypot(P[r, 0] - prm[r, 1], P[r, 1] - prm[r, 2]) - prm[r, 3]
        else:
            dist[r] = h / norm
        tan[r, 0] = hy / norm
        tan[r, 1] = -hx / norm


@njit(nogil=True)
def clearance_rows(L, obst, n_obst, c, j):  # pragma: no cover - compiled
    """``c[r]``: the smallest distance from a link CM ``L[r, i]`` (N, 2) to the rim of an obstacle
    ``obst[r, k] = (c_x, c_y, radius)``, k < n_obst[r] (m; inf without obstacles); ``j[r]``: that obstacle (−1:
    none). A NaN position makes that obstacle's distance NaN (it is then never the nearest)."""
    for r in range(L.shape[0]):
        best = math.inf
        jb = -1
        for k in range(n_obst[r]):
            cx, cy, rad = obst[r, k, 0], obst[r, k, 1], obst[r, k, 2]
            m = math.inf
            for i in range(L.shape[1]):
                d = math.hypot(L[r, i, 0] - cx, L[r, i, 1] - cy)
                if d != d:
                    m = d
                    break
                if d < m:
                    m = d
            ck = m - rad
            if ck < best:
                best = ck
                jb = k
        c[r] = best
        j[r] = jb


@njit(nogil=True)
def observe_rows(dist, tan, S, X, i_phi0, i_ldot, has_est, c, j, obst, out):  # pragma: no cover - compiled
    """The observations (see :mod:`uwsnake.envs.path`) into ``out`` (B, n_obs), non-finite entries 0:
    ``e, sin(θ̄ − γ), cos(θ̄ − γ), v_rel, θ̇_N, φ0, λ̇`` (γ the direction of the tangent), then with
    ``has_est`` the current estimate in the head frame, then (if ``out`` has 3 more columns) the nearest
    obstacle's centre in the head frame and the clearance (capped at 10 m; [0, 0, 10] without obstacles)."""
    n_obs = out.shape[1]
    for r in range(S.shape[0]):
        gam = math.atan2(tan[r, 1], tan[r, 0])
        rel = S[r, S_THETA] - gam
        o = out[r]
        o[0] = dist[r]
        o[1] = math.sin(rel)
        o[2] = math.cos(rel)
        o[3] = S[r, S_VREL]
        o[4] = S[r, S_VREL + 1]
        o[5] = S[r, S_RATE]
        o[6] = X[r, i_phi0]
        o[7] = X[r, i_ldot]
        k = 8
        if has_est:
            th = S[r, S_HEAD]
            co, sn = math.cos(th), math.sin(th)
            e0, e1 = S[r, S_EST], S[r, S_EST + 1]
            o[8] = co * e0 + sn * e1
            o[9] = -sn * e0 + co * e1
            k = 10
        if k + 3 <= n_obs:
            if j[r] < 0:
                o[k] = 0.0
                o[k + 1] = 0.0
                o[k + 2] = 10.0
            else:
                th = S[r, S_HEAD]
                dx = obst[r, j[r], 0] - S[r, S_POS]
                dy = obst[r, j[r], 1] - S[r, S_POS + 1]
                co, sn = math.cos(th), math.sin(th)
                o[k] = co * dx + sn * dy
                o[k + 1] = -sn * dx + co * dy
                o[k + 2] = 10.0 if 10.0 < c[r] else c[r]
        for i in range(n_obs):
            if not math.isfinite(o[i]):
                o[i] = 0.0


@njit(nogil=True)
def reward_rows(P0, P1, tmid, dist, dt, w_cross, has_obst, c, margin, w_clear, penalty, failed, steps,
                episode_steps, progress, rew, term, trunc):  # pragma: no cover - compiled
    """Reward ``progress − w_cross |e|`` (progress ``(P1 − P0)·T(p̄)/dt``), minus ``w_clear · max(0, margin −
    c)`` with obstacles, where touching one (c < 0) ends the episode with ``−penalty`` added; a non-finite
    reward ends it with −1, and so does a failed integration (``failed[r]``, reward −1). Truncated at
    ``steps[r] >= episode_steps`` unless terminated."""
    for r in range(P0.shape[0]):
        if failed[r]:
            progress[r] = math.nan
            rew[r] = -1.0
            term[r] = True
            trunc[r] = False
            continue
        pr = ((P1[r, 0] - P0[r, 0]) * tmid[r, 0] + (P1[r, 1] - P0[r, 1]) * tmid[r, 1]) / dt
        progress[r] = pr
        v = pr - w_cross * abs(dist[r])
        t = False
        if has_obst:
            if c[r] < 0.0:
                v -= penalty
                t = True
            else:
                v -= w_clear * max(0.0, margin - c[r])
        if not math.isfinite(v):
            v = -1.0
            t = True
        rew[r] = v
        term[r] = t
        trunc[r] = (steps[r] >= episode_steps) and not t


@njit(nogil=True)
def apply_offset_frequency(A, X, i_phi0, i_phi0dot, i_ldot, max_offset, lo_deg, hi_deg):  # pragma: no cover
    """Action ``[a_φ0, a_ω]`` (clipped to [−1, 1]) into the compensator states: ``φ0 = a_φ0 · max_offset``,
    ``φ̇0 = 0``, ``λ̇ = ω = radians(lo + (a_ω + 1)/2 · (hi − lo))``."""
    for r in range(A.shape[0]):
        a0 = min(max(A[r, 0], -1.0), 1.0)
        a1 = min(max(A[r, 1], -1.0), 1.0)
        X[r, i_phi0] = a0 * max_offset
        X[r, i_phi0dot] = 0.0
        X[r, i_ldot] = (lo_deg + 0.5 * (a1 + 1.0) * (hi_deg - lo_deg)) * DEG_TO_RAD     # as math.radians


@njit(nogil=True)
def apply_heading_speed(A, tan, Pm, i_refs, lo, hi):  # pragma: no cover - compiled
    """Action ``[a_θ, a_v]`` (clipped) into the held references ``θ_ref = γ + π a_θ`` (γ the direction of the
    tangent ``tan[r]`` now, 0 if it is not finite), ``θ̇_ref = 0``, ``v_ref = lo + (a_v + 1)/2 · (hi − lo)``."""
    for r in range(A.shape[0]):
        a0 = min(max(A[r, 0], -1.0), 1.0)
        a1 = min(max(A[r, 1], -1.0), 1.0)
        t0, t1 = tan[r, 0], tan[r, 1]
        gam = math.atan2(t1, t0) if (math.isfinite(t0) and math.isfinite(t1)) else 0.0
        Pm[r, i_refs] = gam + math.pi * a0
        Pm[r, i_refs + 1] = 0.0
        Pm[r, i_refs + 2] = lo + 0.5 * (a1 + 1.0) * (hi - lo)


class PathRows:
    """The episodes and last measurements of B robots of a path environment (one row each).

    Attributes
    ----------
    prm : ndarray (B, PRM_SIZE)
        Each robot's path in compiled form (kind code first; ``KIND_EXPRESSION`` for an expression path,
        whose object is in :attr:`expr`).
    obst, n_obst : ndarray (B, M, 3), (B,)
        Obstacles ``(c_x, c_y, radius)`` (m) and how many.
    S : ndarray (B, n_signals)
        The measured signals of the last control instant (columns ``S_*``; the plant state last).
    dist, tan : ndarray (B,), (B, 2)
        Distance from the path and unit tangent (4.7) there.
    """

    def __init__(self, B: int, n_signals: int, max_obstacles: int) -> None:
        self.B = B
        self.prm = np.zeros((B, PRM_SIZE))
        self.expr: list = [None] * B
        self.obst = np.zeros((B, max(max_obstacles, 1), 3))
        self.n_obst = np.zeros(B, dtype=np.int64)
        self.S = np.zeros((B, n_signals))
        self.dist = np.zeros(B)
        self.tan = np.zeros((B, 2))
        self.F = np.zeros((B, 3))
        self._groups: dict | None = None

    def set_episode(self, r: int, path, obstacles) -> None:
        """Robot r's path (a built-in path with compiled parameters, or an expression path) and obstacles."""
        prm = getattr(path, "_prm", None)
        self.prm[r] = 0.0
        if prm is not None and float(prm[0]) != KIND_EXPRESSION:
            self.prm[r, :len(prm)] = prm
            self.expr[r] = None
        else:
            self.prm[r, 0] = KIND_EXPRESSION
            self.expr[r] = path
        self._groups = None
        n = len(obstacles)
        if n > self.obst.shape[1]:
            raise ValueError(f"PathRows: {n} obstacles, room for {self.obst.shape[1]}")
        self.n_obst[r] = n
        for k, ((cx, cy), rad) in enumerate(obstacles):
            self.obst[r, k] = (cx, cy, rad)

    def _expression_groups(self) -> list:
        if self._groups is None:
            groups: dict = {}
            for r, path in enumerate(self.expr):
                if path is not None:
                    groups.setdefault(path.expression, (path, []))[1].append(r)
            self._groups = [(path, np.array(rows, dtype=np.int64)) for path, rows in groups.values()]
        return self._groups

    def geometry(self, P: np.ndarray, dist: np.ndarray, tan: np.ndarray) -> None:
        """:func:`path_geometry` of every robot at the points ``P`` (B, 2)."""
        for path, rows in self._expression_groups():
            hv, grad, _ = path.fields(P[rows])          # elementwise NumPy: a row's values do not depend on the others
            self.F[rows, 0] = hv
            self.F[rows, 1:] = grad
        path_geometry(P, self.prm, self.F, dist, tan)
