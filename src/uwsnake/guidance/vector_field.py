"""Path-following vector field with current compensation, thesis (4.13)–(4.15), (4.18), for any implicit path.

The equations live once, in the compiled kernels of this module:

- :func:`vector_field_k`: μ0 of (4.14) and its derivatives with respect to p and ξ, from the
  path's ``[h, ∇h, Hessian]`` at p;
- :func:`xi_rate_k`: ξ̇ of (4.14), or of the anti-wind-up law (4.18);
- :func:`path_following_outputs_core`: (4.13), (4.15) and θ̇_ref (Remark 4.4), from the inputs
  and the path values;
- :func:`path_following_outputs` / :func:`path_following_derivatives`: the block's kernels
  (contract of :mod:`uwsnake.sim.kernel`) for the built-in paths, which call
  :func:`~uwsnake.guidance.implicit.builtin_path_fields`. For any other compiled path (an
  :class:`~uwsnake.guidance.implicit.ExpressionPath`) the same two kernels are generated
  (:func:`guidance_kernel_source`): the path's source followed by thin wrappers that call the
  path's ``path_fields``/``path_h`` and the cores above, imported by name.

Parameter vector of the block: ``p = [v (m/s), k_tran (1/s), k_int (1/s), anti_windup (0/1),
prm...]`` with ``prm`` the path's parameter vector (``prm[0]`` its kind code). Inputs ``u =
[p_x, p_y (m), v̂_c,x, v̂_c,y (m/s), θ_N (rad), v_t,rel, v_n,rel (m/s)]``, state ``x = [ξ]``,
outputs ``y = [θ_ref (rad), θ̇_ref (rad/s), v_ref (m/s), h(p)]``.

Where ∇h vanishes or is not finite the field (4.14) is undefined: the kernels raise
``ValueError`` with a constant message (:data:`GRADIENT_MESSAGE`), which ends a simulation as a
failed run.
"""

from __future__ import annotations

import math

import numpy as np

from ..control.vhc import wrap_angle_k
from ..sim.kernel import Kernel, KernelBlock, function_reference, njit
from .implicit import AbstractImplicitPath, builtin_path_fields, builtin_path_h

__all__ = ["PathFollowingGuidance", "vector_field", "vector_field_k", "xi_rate_k", "path_following_outputs",
           "path_following_derivatives", "path_following_outputs_core", "guidance_kernel_source",
           "GRADIENT_MESSAGE"]

#: Message of the ValueError raised where ∇h vanishes or is not finite.
GRADIENT_MESSAGE = ("the gradient of the path function vanishes or is not finite at the position; "
                    "the vector field (4.14) is undefined there")


@njit
def vector_field_k(f, xi, speed, k_tran, k_int, out):  # pragma: no cover - compiled
    """μ0 of (4.14) and its derivatives.

    ``μ0 = −∇h/|∇h|² (k_tran h + k_int ξ) + J ∇h v/|∇h|``, J = [[0, 1], [−1, 0]] (J ∇h is the
    tangent of (4.7)).

    Parameters
    ----------
    f : array (6,)
        ``[h, h_x, h_y, h_xx, h_xy, h_yy]`` of the path at p (units of h, per m, per m²).
    xi : float
        ξ, the integral of h (units of h times s).
    speed, k_tran, k_int : float
        v (m/s), k_tran and k_int (1/s; μ0 in m/s when h is a distance in m).
    out : array (8,)
        Filled with ``[μ0_x, μ0_y, ∂μ0_x/∂p_x, ∂μ0_x/∂p_y, ∂μ0_y/∂p_x, ∂μ0_y/∂p_y,
        ∂μ0_x/∂ξ, ∂μ0_y/∂ξ]``; the p-derivatives use the exact Hessian of h.

    Raises ValueError (:data:`GRADIENT_MESSAGE`) where ∇h vanishes or is not finite.
    """
    h = f[0]
    gx = f[1]
    gy = f[2]
    hxx = f[3]
    hxy = f[4]
    hyy = f[5]
    n2 = gx * gx + gy * gy
    n = math.sqrt(n2)
    if not (n > 0.0 and math.isfinite(n)):
        raise ValueError(GRADIENT_MESSAGE)
    a = k_tran * h + k_int * xi
    gHx = gx * hxx + gy * hxy                  # (∇hᵀ H)
    gHy = gx * hxy + gy * hyy
    ux = gx / n2                               # ∇h / |∇h|²
    uy = gy / n2
    vn = speed / n
    out[0] = -ux * a + gy * vn
    out[1] = -uy * a + -gx * vn
    n4 = n2 * n2
    n3 = n2 * n
    # d(∇h/|∇h|²)/dp = H/|∇h|² − 2 ∇h (∇hᵀH)/|∇h|⁴ ;  d(∇h/|∇h|)/dp = H/|∇h| − ∇h (∇hᵀH)/|∇h|³
    d2_00 = hxx / n2 - 2.0 * gx * gHx / n4
    d2_01 = hxy / n2 - 2.0 * gx * gHy / n4
    d2_10 = hxy / n2 - 2.0 * gy * gHx / n4
    d2_11 = hyy / n2 - 2.0 * gy * gHy / n4
    d1_00 = hxx / n - gx * gHx / n3
    d1_01 = hxy / n - gx * gHy / n3
    d1_10 = hxy / n - gy * gHx / n3
    d1_11 = hyy / n - gy * gHy / n3
    # dμ0/dp = −(d unit2) a − (∇h/|∇h|²)(k_tran ∇h)ᵀ + v J (d unit)
    out[2] = -d2_00 * a - ux * (k_tran * gx) + speed * d1_10
    out[3] = -d2_01 * a - ux * (k_tran * gy) + speed * d1_11
    out[4] = -d2_10 * a - uy * (k_tran * gx) - speed * d1_00
    out[5] = -d2_11 * a - uy * (k_tran * gy) - speed * d1_01
    out[6] = -ux * k_int
    out[7] = -uy * k_int


@njit
def xi_rate_k(h, xi, k_tran, k_int, anti_windup):  # pragma: no cover - compiled
    """ξ̇: ``h`` (4.14), or with ``anti_windup`` ≠ 0 ``(h/k_tran) / ((h + k_int ξ)² + k_tran⁻²)`` (4.18)."""
    if anti_windup != 0.0:
        return (h / k_tran) / ((h + k_int * xi) ** 2 + k_tran ** -2)
    return h


@njit
def path_following_outputs_core(x, u, p, f, y):  # pragma: no cover - compiled
    """(4.13), (4.15) and θ̇_ref (Remark 4.4) from the path values ``f`` at the position.

    ``μ = v μ0/|μ0| − v̂_c`` (4.13), ``θ_ref = atan2(μ_y, μ_x)`` and ``v_ref = |μ|`` (4.15; atan2
    for the thesis's arctan). θ̇_ref is exact: μ's derivative along the estimated motion
    ``ṗ ≈ R_θN v_rel + v̂_c`` (4.8) and ``ξ̇``, with the current estimate's own rate taken as zero
    (the observer equations (4.10)–(4.11)). θ_ref is output as the angle nearest to θ_N,
    ``θ_N − wrap(θ_N − atan2(μ_y, μ_x))``. ``y = [θ_ref, θ̇_ref, v_ref, h]``. ``f`` has 14
    floats: the six path values, then scratch for μ0 and its derivatives (one buffer, one allocation
    per evaluation).
    """
    speed = p[0]
    k_tran = p[1]
    k_int = p[2]
    xi = x[0]
    m = f[6:14]                                   # scratch: μ0 and its derivatives
    vector_field_k(f, xi, speed, k_tran, k_int, m)
    mu0x = m[0]
    mu0y = m[1]
    m0 = math.hypot(mu0x, mu0y)
    vcx = u[2]
    vcy = u[3]
    mux = speed * mu0x / m0 - vcx                                             # (4.13)
    muy = speed * mu0y / m0 - vcy
    th_n = u[4]
    c = math.cos(th_n)
    s = math.sin(th_n)
    vt = u[5]
    vn = u[6]
    pdx = c * vt - s * vn + vcx                                               # (4.8) with v̂_c
    pdy = s * vt + c * vn + vcy
    xi_dot = xi_rate_k(f[0], xi, k_tran, k_int, p[3])
    d0x = m[2] * pdx + m[3] * pdy + m[6] * xi_dot                             # dμ0/dt
    d0y = m[4] * pdx + m[5] * pdy + m[7] * xi_dot
    proj = mu0x * d0x + mu0y * d0y
    m03 = m0 ** 3
    mdx = speed * (d0x / m0 - mu0x * proj / m03)                              # dμ/dt
    mdy = speed * (d0y / m0 - mu0y * proj / m03)
    v_ref = math.hypot(mux, muy)                                              # (4.15)
    th = math.atan2(muy, mux)
    y[0] = th_n - wrap_angle_k(th_n - th)
    y[1] = (mux * mdy - muy * mdx) / (v_ref * v_ref)
    y[2] = v_ref
    y[3] = f[0]


@njit
def path_following_outputs(t, x, z, u, p, y):  # pragma: no cover - compiled
    """The block's outputs for a built-in path (``p[4:]`` its parameter vector)."""
    f = np.empty(14)
    builtin_path_fields(u[0], u[1], p[4:], f)
    path_following_outputs_core(x, u, p, f, y)


@njit
def path_following_derivatives(t, x, z, u, p, dx):  # pragma: no cover - compiled
    """``dx = [ξ̇]``, (4.14) or (4.18), for a built-in path."""
    dx[0] = xi_rate_k(builtin_path_h(u[0], u[1], p[4:]), x[0], p[1], p[2], p[3])


def _dependency_digest() -> str:
    """Digest of the sources the generated wrappers compile in (this module, the angle wrap).

    It is written into the generated source, so an edit of the cores gives a new source file
    (numba's cache of a generated module does not notice changes of the modules it imports).
    """
    import hashlib
    from pathlib import Path

    from ..control import vhc
    digest = hashlib.sha1()
    for f in (__file__, vhc.__file__):
        digest.update(Path(f).read_bytes())
    return digest.hexdigest()[:16]


_WRAPPERS = '''

# guidance cores: uwsnake.guidance.vector_field (sources {digest})
from uwsnake.guidance.vector_field import path_following_outputs_core, xi_rate_k
{imports}

@njit
def path_following_outputs(t, x, z, u, p, y):  # pragma: no cover - compiled
    """The outputs of PathFollowingGuidance for this path (p[4:] is the path's prm)."""
    f = np.empty(14)
    {fields}(u[0], u[1], p[4:], f)
    path_following_outputs_core(x, u, p, f, y)


@njit
def path_following_derivatives(t, x, z, u, p, dx):  # pragma: no cover - compiled
    """dx = [xi rate] of PathFollowingGuidance for this path."""
    dx[0] = xi_rate_k({h}(u[0], u[1], p[4:]), x[0], p[1], p[2], p[3])
'''


_DIGEST = _dependency_digest()


def guidance_kernel_source(path_kernel) -> str:
    """Source of the two guidance kernels for a compiled path that is not built in.

    With ``path_kernel.source`` (an :class:`~uwsnake.guidance.implicit.ExpressionPath`) the
    path's source comes first and the wrappers call its functions by name; otherwise the
    path's module-level njit functions are imported by module and name.
    """
    if path_kernel.source:
        return path_kernel.source + _WRAPPERS.format(imports="", fields=path_kernel.fields, h=path_kernel.h,
                                                     digest=_DIGEST)
    (mod_f, name_f), (mod_h, name_h) = function_reference(path_kernel.fields), function_reference(path_kernel.h)
    imports = (f"from {mod_f} import {name_f} as _path_fields\nfrom {mod_h} import {name_h} as _path_h\n")
    header = "import numpy as np\n\nfrom uwsnake.sim.kernel import njit\n"
    return header + _WRAPPERS.format(imports=imports, fields="_path_fields", h="_path_h", digest=_DIGEST)


def _path_values(path: AbstractImplicitPath, p) -> np.ndarray:
    """``[h, h_x, h_y, h_xx, h_xy, h_yy]`` at ``p`` from the path's Python methods."""
    hv, g, hh = path.fields(np.asarray(p, dtype=float).reshape(1, 2))
    return np.array([hv[0], g[0, 0], g[0, 1], hh[0, 0, 0], hh[0, 0, 1], hh[0, 1, 1]])


def vector_field(path: AbstractImplicitPath, p, xi: float, *, speed: float, k_tran: float, k_int: float):
    """μ0 of (4.14) and its derivatives with respect to p and ξ (Python entry point of :func:`vector_field_k`).

    ``μ0 = −∇h/|∇h|² (k_tran h + k_int ξ) + J ∇h v/|∇h|``, J = [[0, 1], [−1, 0]].

    Returns ``(mu0, dmu0_dp (2×2), dmu0_dxi (2,), h)``; the derivatives use the exact Hessian of h.
    Raises ValueError (:data:`GRADIENT_MESSAGE`) where ∇h vanishes or is not finite.
    """
    f = _path_values(path, p)
    out = np.empty(8)
    vector_field_k(f, float(xi), float(speed), float(k_tran), float(k_int), out)
    return out[0:2].copy(), out[2:6].reshape(2, 2).copy(), out[6:8].copy(), float(f[0])


class PathFollowingGuidance(KernelBlock):
    """Stage 3 of the VHC controller: (4.13)–(4.15) with the integrator ξ of (4.14).

    .. math::
        μ = v μ_0/|μ_0| − \\hat v_c,\\quad θ_{ref} = \\operatorname{atan2}(μ_y, μ_x),\\quad v_{ref} = |μ|

    ``anti_windup=True`` replaces ``ξ̇ = h`` by (4.18), ``ξ̇ = (h/k_tran) / ((h + k_int ξ)² + k_tran⁻²)``.

    θ̇_ref (Remark 4.4) is computed exactly from μ's derivatives along the estimated motion
    ``ṗ ≈ R_θN v_rel + v̂_c`` (4.8) with the current estimate, whose own rate is then zero by the
    observer equations (4.10)–(4.11).

    ``theta_ref`` is output as the angle nearest to θ_N (θ_N − wrap(θ_N − atan2(μ_y, μ_x))), so it
    plots next to the continuous head angle; controllers wrap the error anyway.

    Inputs ``position`` (2), ``current_estimate`` (2), ``theta_head``, ``v_rel`` (2). Outputs
    ``theta_ref`` (rad), ``dtheta_ref`` (rad/s), ``v_ref`` (m/s), ``path_value`` (h(p)). State
    ``xi``. (The distance to the path is a logged quantity, computed after the run, not something
    the controller needs.)

    Compiled: :func:`path_following_outputs` / :func:`path_following_derivatives` for the
    built-in paths, the same kernels generated (:func:`guidance_kernel_source`) for any other
    path with a :meth:`~uwsnake.guidance.implicit.AbstractImplicitPath.path_kernel`. Parameter
    vector ``[speed, k_tran, k_int, anti_windup, prm...]``. Where ∇h vanishes or is not finite
    the kernels raise ``ValueError`` (:data:`GRADIENT_MESSAGE`).
    """

    name = "guidance"
    state_names = ("xi",)
    input_names = ("position", "current_estimate", "theta_head", "v_rel")
    output_names = ("theta_ref", "dtheta_ref", "v_ref", "path_value")
    output_shapes = {"theta_ref": (), "dtheta_ref": (), "v_ref": (), "path_value": ()}
    feedthrough = True

    def __init__(self, path, *, speed: float, k_tran: float, k_int: float, anti_windup: bool = False,
                 xi0: float = 0.0) -> None:
        for key, v, strict in (("guidance.speed", speed, True), ("guidance.k_tran", k_tran, True),
                               ("guidance.k_int", k_int, False)):
            if not (math.isfinite(v) and (v > 0 if strict else v >= 0)):
                raise ValueError(f"{key} = {v!r}: must be a finite number {'>' if strict else '>='} 0")
        pk = path.path_kernel() if hasattr(path, "path_kernel") else None
        if pk is None:
            raise TypeError(f"guidance.path: {type(path).__name__} has no compiled functions (path_kernel() "
                            "returned None); the built-in kinds and ExpressionPath have them")
        self.path = path
        self.speed, self.k_tran, self.k_int = float(speed), float(k_tran), float(k_int)
        self.anti_windup = bool(anti_windup)
        self.xi0 = float(xi0)
        self._path_kernel = pk

    def initial_state(self) -> np.ndarray:
        return np.array([self.xi0])

    def params(self) -> np.ndarray:
        """``[speed, k_tran, k_int, anti_windup, prm...]``."""
        head = [self.speed, self.k_tran, self.k_int, 1.0 if self.anti_windup else 0.0]
        return np.concatenate([head, np.asarray(self._path_kernel.params, dtype=float)])

    def kernel(self) -> Kernel:
        pk = self._path_kernel
        if not pk.source and pk.fields is builtin_path_fields and pk.h is builtin_path_h:
            return Kernel(self.params(), path_following_outputs, path_following_derivatives)
        return Kernel(self.params(), "path_following_outputs", "path_following_derivatives",
                      source=guidance_kernel_source(pk))
