"""Averaging analysis of the velocity dynamics of the control-oriented model, thesis Section 2.5.

All functions take the robot parameters and a gait (amplitude α in metres — the joint
coordinates of the control-oriented model are lengths —, frequency ω in rad/s, phase shift δ in
rad, profile g(i)) and return SI values. The analysis holds for the control-oriented model
(2.33) under the exponentially stable joint controller (2.45)+(2.47) with a constant offset φ0
and a current constant in the body frame (V_t, V_n).

Phase convention: ``ωt + (i−1)δ`` as in (1.3) and (2.49) (see the erratum to (2.48)); with it
k_δ (2.64) is positive for the usual forward gaits and the robot swims forwards.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..sim.kernel import njit
from scipy.optimize import minimize_scalar

from ..models.chain import chain_matrices
from ..params import RobotParameters

__all__ = [
    "k_delta",
    "averaged_matrices",
    "averaged_eigenvalues",
    "offset_bound",
    "steady_state",
    "relative_forward_speed",
    "optimal_phase_shift",
    "SteadyState",
]


def k_delta(profile: Sequence[float], phase_shift: float) -> float:
    """k_δ of (2.64): ``Σ_i Σ_j a_ij g(i) g(j) sin((j − i) δ)`` with ``a_ij = (A D̄)_ij``.

    Parameters
    ----------
    profile : sequence of N−1 floats
        The amplitude scaling g(i).
    phase_shift : float
        δ, rad. Arrays of δ are accepted and give an array.
    """
    g = np.asarray(profile, dtype=float)
    n = g.size + 1
    a = chain_matrices(n).AD_bar
    idx = np.arange(n - 1)
    diff = idx[None, :] - idx[:, None]            # j - i
    w = a * np.outer(g, g)
    d = np.asarray(phase_shift, dtype=float)
    val = np.tensordot(np.sin(np.multiply.outer(d, diff)), w, axes=([-2, -1], [0, 1]))
    return float(val) if val.ndim == 0 else val


@njit
def averaged_matrices_k(c_t, c_n, c_p, lambda_1, lambda_2, m, n, offset, b0, vt, vn, A, B):  # pragma: no cover
    """(2.56) into ``A`` (3×3) and ``B`` (3): ``b0 = c_p/(2Nm) α² ω k_δ`` is the propulsion term,
    ``(vt, vn)`` the current in the body frame, ``B = [b0, 0, 0] − A [vt, vn, 0]``."""
    k = 2.0 * c_p * (n - 1) / (n * m) * offset
    A[0, 0] = -c_t / m
    A[0, 1] = k
    A[0, 2] = 0.0
    A[1, 0] = k
    A[1, 1] = -c_n / m
    A[1, 2] = 0.0
    A[2, 0] = lambda_2 * offset
    A[2, 1] = 0.0
    A[2, 2] = -lambda_1
    for i in range(3):
        B[i] = -(A[i, 0] * vt + A[i, 1] * vn)
    B[0] += b0


def propulsion_term(params: RobotParameters, *, amplitude: float, frequency: float, profile: Sequence[float],
                    phase_shift: float) -> float:
    """``c_p/(2Nm) α² ω k_δ``: the first entry of ℬ(φ0) of (2.56) without current, m/s²."""
    p = params
    return p.c_p / (2.0 * p.n_links * p.link_mass) * amplitude ** 2 * frequency * k_delta(profile, phase_shift)


def averaged_matrices(params: RobotParameters, offset: float, *, amplitude: float, frequency: float,
                      profile: Sequence[float], phase_shift: float, current_body: Sequence[float] = (0.0, 0.0)):
    """𝒜(φ0) and ℬ(φ0) of (2.56), so that ``v̇_av = 𝒜 v_av + ℬ`` (2.57), ``v = [v_t, v_n, v_θ]``
    (the compiled :func:`averaged_matrices_k`).

    Parameters
    ----------
    offset : float
        φ0, m.
    amplitude : float
        α, m.
    frequency : float
        ω, rad/s.
    current_body : (V_t, V_n)
        The current in the body frame, m/s.
    """
    p = params
    A, B = np.empty((3, 3)), np.empty(3)
    b0 = propulsion_term(p, amplitude=amplitude, frequency=frequency, profile=profile, phase_shift=phase_shift)
    vt, vn = current_body
    averaged_matrices_k(p.c_t, p.c_n, p.c_p, p.lambda_1, p.lambda_2, p.link_mass, float(p.n_links), float(offset),
                        b0, float(vt), float(vn), A, B)
    return A, B


def averaged_eigenvalues(params: RobotParameters, offset: float) -> np.ndarray:
    """The eigenvalues (2.59) of 𝒜(φ0), 1/s: ``[−λ1, −(c_n+c_t)/2m ∓ √((c_n N − c_t N)² + (4(N−1)c_p φ0)²)/(2Nm)]``.

    They do not depend on the gait or on the current (Remark 2.11).
    """
    p = params
    n, m = p.n_links, p.link_mass
    root = math.sqrt((p.c_n * n - p.c_t * n) ** 2 + (4.0 * (n - 1) * p.c_p * offset) ** 2)
    base = -(p.c_n + p.c_t) / (2.0 * m)
    return np.array([-p.lambda_1, base - root / (2.0 * n * m), base + root / (2.0 * n * m)])


def offset_bound(params: RobotParameters) -> float:
    """The bound (2.60) on |φ0| below which all eigenvalues (2.59) are negative, m:
    ``N/(2(N−1)) · √(c_n c_t) / c_p``."""
    p = params
    n = p.n_links
    return n / (2.0 * (n - 1)) * math.sqrt(p.c_n * p.c_t) / p.c_p


@dataclass(frozen=True)
class SteadyState:
    """Steady state of the averaged velocity dynamics (2.61), m/s and rad/s."""

    v_t: float
    v_n: float
    v_theta: float
    v_t_rel: float
    v_n_rel: float


def steady_state(params: RobotParameters, *, amplitude: float, frequency: float, profile: Sequence[float],
                 phase_shift: float, offset: float = 0.0, current_body: Sequence[float] = (0.0, 0.0)) -> SteadyState:
    """The steady-state velocity ``v* = −𝒜⁻¹ℬ`` in closed form (2.61).

    Raises ``ValueError`` when |φ0| violates (2.60) (then 𝒜 has a non-negative eigenvalue and
    there is no stable steady state).
    """
    bound = offset_bound(params)
    if abs(offset) >= bound:
        raise ValueError(f"gait.offset = {offset:.6g} m: |phi0| must be < {bound:.6g} m (2.60) for the "
                         "averaged velocity dynamics to be stable")
    p = params
    n = p.n_links
    kk = amplitude ** 2 * frequency * k_delta(profile, phase_shift)
    den = p.c_n * p.c_t * n ** 2 - 4.0 * (n - 1) ** 2 * p.c_p ** 2 * offset ** 2
    vt_rel = kk * n * p.c_n * p.c_p / (2.0 * den)
    vn_rel = kk * p.c_p ** 2 * offset * (n - 1) / den
    vth = kk * n * p.c_n * p.c_p * p.lambda_2 * offset / (2.0 * p.lambda_1 * den)
    Vt, Vn = current_body
    return SteadyState(v_t=vt_rel + Vt, v_n=vn_rel + Vn, v_theta=vth, v_t_rel=vt_rel, v_n_rel=vn_rel)


def relative_forward_speed(params: RobotParameters, *, amplitude: float, frequency: float,
                           profile: Sequence[float], phase_shift: float):
    """``v*_t,rel = α² ω k_δ c_p / (2 c_t N)`` for φ0 = 0, (2.63), m/s (arrays broadcast)."""
    p = params
    return (np.asarray(amplitude) ** 2 * np.asarray(frequency) * k_delta(profile, phase_shift)
            * p.c_p / (2.0 * p.c_t * p.n_links))


def optimal_phase_shift(profile: Sequence[float]) -> tuple[float, float]:
    """The phase shift δ in (0, π) that maximises k_δ (2.64), and that k_δ.

    A grid of 721 points brackets the global maximum, which a bounded scalar search refines.
    (k_δ is 2π-periodic and odd in δ, so (0, π) holds every forward-swimming maximum.)
    Kept per profile (it depends on nothing else): every cell of a gait map or sweep asks it
    again when its scenario is read (the current plausibility check), ~1 ms each time.
    """
    return _optimal_phase_shift(tuple(float(v) for v in np.ravel(np.asarray(profile, dtype=float))))


@functools.lru_cache(maxsize=256)
def _optimal_phase_shift(profile: tuple[float, ...]) -> tuple[float, float]:
    grid = np.linspace(1e-4, math.pi - 1e-4, 721)
    vals = k_delta(profile, grid)
    i = int(np.argmax(vals))
    lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)]
    res = minimize_scalar(lambda d: -k_delta(profile, d), bounds=(lo, hi), method="bounded",
                          options={"xatol": 1e-10})
    best = float(res.x) if -res.fun >= vals[i] else float(grid[i])
    return best, k_delta(profile, best)
