"""Path-following vector field with current compensation, thesis (4.13)–(4.15), for any implicit path."""

from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np

from ..control.vhc import wrap_angle
from ..sim.blocks import AbstractBlock

__all__ = ["PathFollowingGuidance", "vector_field"]

_J = np.array([[0.0, 1.0], [-1.0, 0.0]])   # gradient -> tangent, as in (4.7)


def vector_field(path, p, xi: float, *, speed: float, k_tran: float, k_int: float):
    """μ0 of (4.14) and its derivatives with respect to p and ξ.

    ``μ0 = −∇h/|∇h|² (k_tran h + k_int ξ) + J ∇h v/|∇h|``, J = [[0, 1], [−1, 0]].

    Returns ``(mu0, dmu0_dp (2×2), dmu0_dxi (2,), h)``; the derivatives use the exact Hessian of h.
    """
    h = path.h(p)
    g = path.gradient(p)
    H = path.hessian(p)
    n2 = float(g @ g)
    n = math.sqrt(n2)
    if not (n > 0 and math.isfinite(n)):
        raise ArithmeticError(f"the gradient of the path function vanishes or is not finite at p = ({p[0]:.4g}, "
                              f"{p[1]:.4g}); the vector field (4.14) is undefined there")
    a = k_tran * h + k_int * xi
    gH = g @ H
    mu0 = -g / n2 * a + _J @ g * (speed / n)
    d_unit2 = H / n2 - 2.0 * np.outer(g, gH) / (n2 * n2)       # d(g/|g|²)/dp
    d_unit = H / n - np.outer(g, gH) / (n2 * n)                 # d(g/|g|)/dp
    dmu0_dp = -d_unit2 * a - np.outer(g / n2, k_tran * g) + speed * (_J @ d_unit)
    dmu0_dxi = -g / n2 * k_int
    return mu0, dmu0_dp, dmu0_dxi, h


class PathFollowingGuidance(AbstractBlock):
    """Stage 3 of the VHC controller: (4.13)–(4.15) with the integrator ξ of (4.14).

    .. math::
        μ = v μ_0/|μ_0| − \\hat v_c,\\quad θ_{ref} = \\operatorname{atan2}(μ_y, μ_x),\\quad v_{ref} = |μ|

    ``anti_windup=True`` replaces ``ξ̇ = h`` by (4.18), ``ξ̇ = (h/k_tran) / ((h + k_int ξ)² + k_tran⁻²)``.

    θ̇_ref (Remark 4.4) is computed exactly from μ's derivatives along the estimated motion
    ``ṗ ≈ R_θN v_rel + v̂_c`` (4.8) with the current estimate, whose own rate is then zero by the
    observer equations (4.10)–(4.11).

    ``theta_ref`` is output as the angle nearest to θ_N (θ_N − wrap(θ_N − atan2(μ_y, μ_x))), so it
    plots next to the continuous head angle; controllers wrap the error anyway.

    Inputs ``position``, ``current_estimate``, ``theta_head``, ``v_rel``. Outputs ``theta_ref``,
    ``dtheta_ref``, ``v_ref``, ``path_value`` (h(p)). State ``xi``. (The distance to the path is a
    logged quantity, computed after the run, not something the controller needs.)
    """

    name = "guidance"
    state_names = ("xi",)
    input_names = ("position", "current_estimate", "theta_head", "v_rel")
    output_names = ("theta_ref", "dtheta_ref", "v_ref", "path_value")
    feedthrough = True

    def __init__(self, path, *, speed: float, k_tran: float, k_int: float, anti_windup: bool = False,
                 xi0: float = 0.0) -> None:
        for key, v, strict in (("guidance.speed", speed, True), ("guidance.k_tran", k_tran, True),
                               ("guidance.k_int", k_int, False)):
            if not (math.isfinite(v) and (v > 0 if strict else v >= 0)):
                raise ValueError(f"{key} = {v!r}: must be a finite number {'>' if strict else '>='} 0")
        self.path = path
        self.speed, self.k_tran, self.k_int = float(speed), float(k_tran), float(k_int)
        self.anti_windup = bool(anti_windup)
        self.xi0 = float(xi0)

    def initial_state(self) -> np.ndarray:
        return np.array([self.xi0])

    def _xi_rate(self, h: float, xi: float) -> float:
        if self.anti_windup:                                                     # (4.18)
            return (h / self.k_tran) / ((h + self.k_int * xi) ** 2 + self.k_tran ** -2)
        return h                                                                 # (4.14)

    def derivatives(self, t: float, x: np.ndarray, u: Mapping[str, Any]) -> np.ndarray:
        return np.array([self._xi_rate(self.path.h(u["position"]), x[0])])

    def outputs(self, t: float, x: np.ndarray, u: Mapping[str, Any]) -> dict[str, Any]:
        p = np.asarray(u["position"], dtype=float)
        vc_hat = np.asarray(u["current_estimate"], dtype=float)
        mu0, dmu0_dp, dmu0_dxi, h = vector_field(self.path, p, x[0], speed=self.speed, k_tran=self.k_tran,
                                                 k_int=self.k_int)
        m0 = math.hypot(mu0[0], mu0[1])
        mu = self.speed * mu0 / m0 - vc_hat                                       # (4.13)
        th_n = u["theta_head"]
        c, s = math.cos(th_n), math.sin(th_n)
        vt, vn = u["v_rel"]
        p_dot = np.array([c * vt - s * vn, s * vt + c * vn]) + vc_hat             # (4.8) with v̂_c
        mu0_dot = dmu0_dp @ p_dot + dmu0_dxi * self._xi_rate(h, x[0])
        mu_dot = self.speed * (mu0_dot / m0 - mu0 * (mu0 @ mu0_dot) / m0 ** 3)
        v_ref = math.hypot(mu[0], mu[1])                                           # (4.15)
        th = math.atan2(mu[1], mu[0])
        th_near = th_n - wrap_angle(th_n - th)
        dth = (mu[0] * mu_dot[1] - mu[1] * mu_dot[0]) / (v_ref * v_ref)
        return {"theta_ref": th_near, "dtheta_ref": dth, "v_ref": v_ref, "path_value": h}
