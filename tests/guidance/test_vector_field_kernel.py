"""Compiled kernels of the path-following guidance (4.13)–(4.15), (4.18), Remark 4.4, checked on
the circle of Section 4.3.2 against the field written out by hand, and the generated kernels of
expression paths against the built-in ones."""

from __future__ import annotations

import importlib
import math

import numpy as np
import pytest

from uwsnake.guidance.implicit import (AbstractImplicitPath, Circle, ExpressionPath, ImplicitLine, PathKernel,
                                       Sinusoid, builtin_path_h, circle_fields)
from uwsnake.guidance.vector_field import (GRADIENT_MESSAGE, PathFollowingGuidance, guidance_kernel_source,
                                           path_following_derivatives, path_following_outputs, vector_field,
                                           vector_field_k, xi_rate_k)
from uwsnake.sim.kernel import KernelBlock, function_reference

V, K_TRAN, K_INT = 0.08, 0.25, 0.002
CIRCLE = Circle((4.0, 0.0), 3.0)                         # h = p_y² + (p_x − 4)² − 9 (Section 4.3.2)


def _u(p, vc=(0.0, 0.0), theta=0.0, v_rel=(0.0, 0.0)):
    return {"position": np.asarray(p, dtype=float), "current_estimate": np.asarray(vc, dtype=float),
            "theta_head": theta, "v_rel": np.asarray(v_rel, dtype=float)}


def _block(path=CIRCLE, **kw):
    return PathFollowingGuidance(path, speed=V, k_tran=K_TRAN, k_int=K_INT, **kw)


def _circle_field(p, xi=0.0, vc=(0.0, 0.0)):
    """μ of (4.13)-(4.14) on the circle written by hand: ∇h = 2 (p − c), |∇h| = 2ρ, h = ρ² − r²;
    μ0 = −n (k_tran h + k_int ξ)/|∇h| + v t with n = (p − c)/ρ and t = J n = (n_y, −n_x)."""
    d = np.asarray(p, dtype=float) - (4.0, 0.0)
    rho = math.hypot(*d)
    n = d / rho
    t = np.array([n[1], -n[0]])
    mu0 = -n * (K_TRAN * (rho ** 2 - 9.0) + K_INT * xi) / (2.0 * rho) + V * t
    return V * mu0 / np.linalg.norm(mu0) - np.asarray(vc)


# ============================================================================ on the circle
@pytest.mark.parametrize("angle", np.linspace(-math.pi, math.pi, 9)[:-1])
def test_on_the_circle_the_reference_is_the_clockwise_tangent_at_speed_v(angle):
    p = (4.0 + 3.0 * math.cos(angle), 3.0 * math.sin(angle))
    tangent = math.atan2(-math.cos(angle), math.sin(angle))          # J n: clockwise
    out = _block().outputs(0.0, np.array([0.0]), _u(p, theta=tangent))
    assert out["theta_ref"] == pytest.approx(tangent, abs=1e-12)
    assert out["v_ref"] == pytest.approx(V, rel=1e-12)
    assert out["path_value"] == pytest.approx(0.0, abs=1e-12)
    # moving along the tangent at speed v, the tangent turns clockwise at v / r (Remark 4.4)
    out = _block().outputs(0.0, np.array([0.0]), _u(p, theta=tangent, v_rel=(V, 0.0)))
    assert out["dtheta_ref"] == pytest.approx(-V / 3.0, rel=1e-10)


@pytest.mark.parametrize("p", [(10.0, 0.0), (4.0, 7.0), (-1.0, -2.0), (5.0, 0.0), (4.0, -1.5), (3.0, 0.5)])
def test_off_the_circle_the_reference_points_towards_it(p):
    out = _block().outputs(0.0, np.array([0.0]), _u(p))
    mu = _circle_field(p)
    assert out["v_ref"] == pytest.approx(V, rel=1e-12)                # |v μ0/|μ0|| with v̂_c = 0
    assert out["theta_ref"] == pytest.approx(math.atan2(mu[1], mu[0]), abs=1e-12)
    radial = np.asarray(p) - (4.0, 0.0)
    inside = np.linalg.norm(radial) < 3.0
    heading = np.array([math.cos(out["theta_ref"]), math.sin(out["theta_ref"])])
    assert (heading @ radial > 0) == inside                            # outward inside, inward outside
    # (4.14): along μ0, dh/dt = ∇h·μ0 = −k_tran h (ξ = 0)
    mu0, _, _, h = vector_field(CIRCLE, p, 0.0, speed=V, k_tran=K_TRAN, k_int=K_INT)
    assert CIRCLE.gradient(p) @ mu0 == pytest.approx(-K_TRAN * h, rel=1e-12)


def test_current_compensation_and_integral_term_by_hand():
    p, xi, vc = (8.0, 1.0), 3.5, (-0.02, 0.015)
    out = _block().outputs(0.0, np.array([xi]), _u(p, vc=vc, theta=-2.0))
    mu = _circle_field(p, xi, vc)                                      # (4.13) μ = v μ0/|μ0| − v̂_c
    assert out["v_ref"] == pytest.approx(np.linalg.norm(mu), rel=1e-12)        # (4.15)
    assert out["theta_ref"] == pytest.approx(math.atan2(mu[1], mu[0]), abs=1e-12)
    mu0, dmu0_dp, dmu0_dxi, h = vector_field(CIRCLE, p, xi, speed=V, k_tran=K_TRAN, k_int=K_INT)
    g = CIRCLE.gradient(p)
    assert dmu0_dxi == pytest.approx(-g / (g @ g) * K_INT, rel=1e-14)
    assert h == (8.0 - 4.0) ** 2 + 1.0 - 9.0


def test_theta_ref_is_the_angle_nearest_to_the_head_angle():
    block, x = _block(), np.array([0.0])
    for theta_n in (2 * math.pi + 0.1, -2 * math.pi + 0.05, 4 * math.pi - 0.2):
        out = block.outputs(0.0, x, _u((4.0, 3.0), theta=theta_n))     # top of the circle: tangent +x
        assert out["theta_ref"] == pytest.approx(2 * math.pi * round(theta_n / (2 * math.pi)), abs=1e-12)


@pytest.mark.parametrize("anti_windup", [False, True])
def test_integrator_rate_4_14_and_anti_windup_4_18(anti_windup):
    block = _block(anti_windup=anti_windup)
    for p, xi in [((8.0, 1.0), 3.5), ((4.0, 0.5), -20.0), ((1.0, 0.0), 0.0)]:
        h = CIRCLE.h(p)
        expected = (h / K_TRAN) / ((h + K_INT * xi) ** 2 + K_TRAN ** -2) if anti_windup else h
        assert block.derivatives(0.0, np.array([xi]), _u(p))[0] == pytest.approx(expected, rel=1e-14)
        assert xi_rate_k(h, xi, K_TRAN, K_INT, float(anti_windup)) == pytest.approx(expected, rel=1e-14)
    # (4.18) saturates: with ξ = 0, ξ̇ = (h/k)/(h² + k⁻²) <= 1/2 (at h = 1/k) whatever h
    big = block.derivatives(0.0, np.array([0.0]), _u((400.0, 0.0)))[0]
    assert (big < 0.5) if anti_windup else (big == CIRCLE.h((400.0, 0.0)))


# ============================================================================ the undefined field
@pytest.mark.parametrize("path, p", [(CIRCLE, (4.0, 0.0)), (ExpressionPath("(p_x/3)**2 + (p_y/2)**2 - 1"), (0.0, 0.0)),
                                     (ExpressionPath("sqrt(p_x) - p_y"), (0.0, 1.0))])   # ∇h = 0 or not finite
def test_vanishing_or_infinite_gradient_raises_value_error(path, p):
    block = _block(path)
    with pytest.raises(ValueError, match=r"^the gradient of the path function vanishes or is not finite"):
        block.outputs(0.0, np.array([0.0]), _u(p))
    with pytest.raises(ValueError) as info:
        vector_field(path, p, 0.0, speed=V, k_tran=K_TRAN, k_int=K_INT)
    assert str(info.value) == GRADIENT_MESSAGE
    assert block.derivatives(0.0, np.array([0.0]), _u(p))[0] == path.h(p)      # ξ̇ = h is still defined
    with pytest.raises(ValueError):
        vector_field_k(np.array([1.0, 0.0, 0.0, 2.0, 0.0, 2.0]), 0.0, V, K_TRAN, K_INT, np.empty(8))


# ============================================================================ kernels and generated kernels
def test_builtin_paths_use_the_module_kernels():
    block = _block(Sinusoid(2.0, 12.0, phase=0.3), anti_windup=True)
    assert isinstance(block, KernelBlock)
    k = block.kernel()
    assert k.outputs is path_following_outputs and k.derivatives is path_following_derivatives and k.source == ""
    np.testing.assert_array_equal(k.params, [V, K_TRAN, K_INT, 1.0, 2.0, 2.0, 2 * math.pi / 12.0, 0.3, 0.0])
    for fn in (path_following_outputs, path_following_derivatives, vector_field_k, xi_rate_k):
        mod, name = function_reference(fn)
        assert getattr(importlib.import_module(mod), name) is fn


EQUIVALENT = [(ExpressionPath("(p_x - 4)**2 + p_y**2 - 9"), CIRCLE),
              (ExpressionPath("p_y - 2*sin(2*pi*p_x/12)"), Sinusoid(2.0, 12.0)),
              (ExpressionPath("-sin(0.6)*(p_x - 1) + cos(0.6)*(p_y + 2)"), ImplicitLine((1.0, -2.0), 0.6))]


@pytest.mark.parametrize("expr, builtin", EQUIVALENT, ids=lambda p: getattr(p, "expression", repr(p)))
@pytest.mark.parametrize("anti_windup", [False, True])
def test_generated_kernels_equal_the_builtin_ones(expr, builtin, anti_windup):
    ge, gb = _block(expr, anti_windup=anti_windup), _block(builtin, anti_windup=anti_windup)
    k = ge.kernel()
    assert (k.outputs, k.derivatives) == ("path_following_outputs", "path_following_derivatives")
    assert k.source.startswith(expr.kernel_source())
    rng = np.random.default_rng(4)
    for _ in range(20):
        u = _u(rng.uniform(-2, 9, 2), rng.uniform(-0.03, 0.03, 2), rng.uniform(-4, 4), rng.uniform(-0.1, 0.1, 2))
        x = np.array([rng.uniform(-3, 3)])
        a, b = ge.outputs(0.0, x, u), gb.outputs(0.0, x, u)
        for name in ge.output_names:
            assert a[name] == pytest.approx(b[name], rel=1e-11, abs=1e-11), name
        assert ge.derivatives(0.0, x, u)[0] == pytest.approx(gb.derivatives(0.0, x, u)[0], rel=1e-11, abs=1e-11)


def test_generated_wrappers_hold_no_text_of_the_expression():
    sources = [guidance_kernel_source(ExpressionPath(t).path_kernel()) for t in ("p_x*p_y - 1", "exp(p_x) - p_y")]
    tails = {s[len(ExpressionPath(t).kernel_source()):] for s, t in zip(sources, ("p_x*p_y - 1", "exp(p_x) - p_y"))}
    assert len(tails) == 1                                             # the wrappers are a fixed template


class _CircleByFunctions(AbstractImplicitPath):
    """A path given by module-level compiled functions that are not the built-in dispatcher."""

    def path_kernel(self):
        return PathKernel(CIRCLE.path_kernel().params, builtin_path_h, circle_fields)

    h = CIRCLE.h
    gradient = CIRCLE.gradient
    hessian = CIRCLE.hessian

    def describe(self):
        return {"kind": "circle-by-functions"}


def test_compiled_path_functions_are_imported_by_name():
    block = _block(_CircleByFunctions())
    k = block.kernel()
    assert "from uwsnake.guidance.implicit import circle_fields as _path_fields" in k.source
    u = _u((6.0, 1.0), (0.01, -0.01), 0.4, (0.05, 0.01))
    assert block.outputs(0.0, np.array([0.7]), u) == _block().outputs(0.0, np.array([0.7]), u)


class _PythonOnly(AbstractImplicitPath):
    def h(self, p):
        return p[1]

    def gradient(self, p):
        return np.array([0.0, 1.0])

    def hessian(self, p):
        return np.zeros((2, 2))

    def describe(self):
        return {"kind": "python"}


def test_a_path_without_compiled_functions_is_refused():
    with pytest.raises(TypeError, match=r"guidance\.path: _PythonOnly has no compiled functions"):
        _block(_PythonOnly())
    mu0, *_ = vector_field(_PythonOnly(), (0.0, 1.0), 0.0, speed=V, k_tran=K_TRAN, k_int=K_INT)
    assert mu0 == pytest.approx([V, -K_TRAN], rel=1e-14)              # the Python entry point still works


@pytest.mark.parametrize("path", [ExpressionPath("(p_x/3)**2 + (p_y/2)**2 - 1"), Sinusoid(2.0, 12.0)],
                         ids=lambda p: type(p).__name__)
def test_theta_ref_rate_with_anti_windup_matches_finite_differences(path):
    """Remark 4.4 with (4.18): θ̇_ref along ṗ = R_θN v_rel + v̂_c and ξ̇ from the derivatives kernel."""
    block = _block(path, anti_windup=True)
    vc, th, v_rel = np.array([-0.01, 0.012]), 0.3, np.array([0.06, -0.01])
    p0, xi0 = np.array([1.3, 0.7]), 40.0
    c, s = math.cos(th), math.sin(th)
    p_dot = np.array([c * v_rel[0] - s * v_rel[1], s * v_rel[0] + c * v_rel[1]]) + vc
    xi_dot = block.derivatives(0.0, np.array([xi0]), _u(p0, vc, th, v_rel))[0]

    def theta_ref(dt):
        return block.outputs(0.0, np.array([xi0 + dt * xi_dot]), _u(p0 + dt * p_dot, vc, th, v_rel))

    step = 1e-5
    fd = (theta_ref(step)["theta_ref"] - theta_ref(-step)["theta_ref"]) / (2 * step)
    assert theta_ref(0.0)["dtheta_ref"] == pytest.approx(fd, rel=1e-5, abs=1e-8)
