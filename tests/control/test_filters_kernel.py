"""Compiled kernels of the reference filter (3.13) and the saturated low-pass filter (Section 3.6.2),
checked against closed-form solutions."""

from __future__ import annotations

import importlib
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from uwsnake.control.filters import (SaturatedLowPass, ThirdOrderReferenceFilter, saturated_low_pass_derivatives,
                                     saturated_low_pass_outputs, third_order_filter_derivatives,
                                     third_order_filter_outputs)
from uwsnake.sim.kernel import KernelBlock, function_reference


def _third(omega=2.0, zeta=1.0, x0=0.0):
    return ThirdOrderReferenceFilter("f", input="r", outputs=("y", "dy", "ddy"), omega=omega, zeta=zeta, x0=x0)


def _step(block, r, t_end, t_eval):
    sol = solve_ivp(lambda t, x: block.derivatives(t, x, {block.input_names[0]: r}), (0.0, t_end),
                    block.initial_state(), t_eval=t_eval, rtol=1e-12, atol=1e-14, method="DOP853")
    assert sol.success
    return sol.y


def _importable(fn):
    mod, name = function_reference(fn)
    assert getattr(importlib.import_module(mod), name) is fn


# ============================================================================ (3.13)
def test_third_order_filter_is_a_kernel_block_with_importable_kernels():
    f = _third()
    assert isinstance(f, KernelBlock)
    assert f.output_shapes == {"y": (), "dy": (), "ddy": ()}
    k = f.compiled()
    assert k.outputs is third_order_filter_outputs and k.derivatives is third_order_filter_derivatives
    assert k.update is None
    for fn in (k.outputs, k.derivatives):
        _importable(fn)


@pytest.mark.parametrize("omega, zeta", [(0.5, 1.0), (2.0, 0.7), (6.283185307179586, 1.0)])
def test_third_order_filter_parameters_are_the_coefficients_of_3_13(omega, zeta):
    p = _third(omega, zeta).compiled().params
    assert p == pytest.approx([omega ** 3, (2 * zeta + 1) * omega ** 2, (2 * zeta + 1) * omega], rel=1e-15)


@pytest.mark.parametrize("omega, zeta", [(0.5, 1.0), (2.0, 0.7), (1.3, 2.5)])
def test_third_order_filter_system_matrix_is_3_13(omega, zeta):
    """d/dt x = A x + b r with A, b of (3.13): columns of A from unit states, b from a unit input;
    the poles are those of ω³ / ((s + ω)(s² + 2ζω s + ω²))."""
    f = _third(omega, zeta)
    A = np.column_stack([f.derivatives(0.0, e, {"r": 0.0}) for e in np.eye(3)])
    b = f.derivatives(0.0, np.zeros(3), {"r": 1.0})
    w3, a1, a2 = omega ** 3, (2 * zeta + 1) * omega ** 2, (2 * zeta + 1) * omega
    np.testing.assert_allclose(A, [[0, 1, 0], [0, 0, 1], [-w3, -a1, -a2]], rtol=1e-15)
    np.testing.assert_allclose(b, [0, 0, w3], rtol=1e-15)
    poles = np.sort_complex(np.linalg.eigvals(A))
    expected = np.sort_complex(np.concatenate([[-omega], np.roots([1, 2 * zeta * omega, omega ** 2])]))
    np.testing.assert_allclose(poles, expected, rtol=1e-5, atol=1e-5)   # triple pole at ζ = 1: eigvals ~ 1e-5


@pytest.mark.parametrize("r", [1.0, -0.3, 2.5])
def test_third_order_filter_step_response_critically_damped(r):
    """ζ_f = 1: ω³/(s + ω)³, step response x = r(1 − e^{−ωt}(1 + ωt + (ωt)²/2)),
    ẋ = r ω³ t²/2 e^{−ωt}, ẍ = r ω³ t (1 − ωt/2) e^{−ωt}."""
    w = 1.5707963267948966
    f = _third(w, 1.0)
    t = np.linspace(0.0, 12.0, 61)
    X = _step(f, r, 12.0, t)
    e = np.exp(-w * t)
    np.testing.assert_allclose(X[0], r * (1 - e * (1 + w * t + (w * t) ** 2 / 2)), atol=1e-10)
    np.testing.assert_allclose(X[1], r * w ** 3 * t ** 2 / 2 * e, atol=1e-10)
    np.testing.assert_allclose(X[2], r * w ** 3 * t * (1 - w * t / 2) * e, atol=1e-10)


@pytest.mark.parametrize("omega, zeta, x0, r", [(2.0, 1.0, 0.0, 1.0), (1.0, 0.6, 0.4, -1.2), (3.0, 1.8, -1.0, 0.5)])
def test_third_order_filter_has_unit_gain(omega, zeta, x0, r):
    """x = r, ẋ = ẍ = 0 is an equilibrium for every r, and the filter converges to it from x0."""
    f = _third(omega, zeta, x0)
    assert f.initial_state().tolist() == [x0, 0.0, 0.0]
    np.testing.assert_array_equal(f.derivatives(0.0, np.array([r, 0.0, 0.0]), {"r": r}), [0.0, 0.0, 0.0])
    X = _step(f, r, 120.0 / omega, [120.0 / omega])            # slowest pole ≥ 0.3 ω
    np.testing.assert_allclose(X[:, -1], [r, 0.0, 0.0], atol=1e-9)


def test_third_order_filter_outputs_are_consistent_derivatives():
    """The outputs are x, ẋ, ẍ: the state rates equal the next output, and along a solution the
    output ẋ is the time derivative of the output x (central differences)."""
    f = _third(2.0, 0.8)
    rng = np.random.default_rng(1)
    for _ in range(5):
        x = rng.normal(size=3)
        out = f.outputs(0.0, x, {"r": rng.normal()})
        dx = f.derivatives(0.0, x, {"r": rng.normal()})
        assert (out["y"], out["dy"], out["ddy"]) == tuple(x)
        assert (dx[0], dx[1]) == (out["dy"], out["ddy"])
    t = np.linspace(0.0, 5.0, 5001)
    X = _step(f, 1.0, 5.0, t)
    h = t[1] - t[0]
    np.testing.assert_allclose((X[0, 2:] - X[0, :-2]) / (2 * h), X[1, 1:-1], atol=1e-5)
    np.testing.assert_allclose((X[1, 2:] - X[1, :-2]) / (2 * h), X[2, 1:-1], atol=1e-5)


def test_third_order_filter_outputs_need_no_input():
    """No feedthrough: the outputs can be evaluated without the command; the derivatives cannot
    (a missing command is an error naming it, never a made-up value)."""
    f = _third()
    x = np.array([0.3, -0.1, 0.02])
    assert f.outputs(0.0, x, {}) == f.outputs(0.0, x, {"r": 5.0}) == {"y": 0.3, "dy": -0.1, "ddy": 0.02}
    with pytest.raises(KeyError, match="'r'"):
        f.derivatives(0.0, x, {})


def test_third_order_filter_kernel_called_directly():
    """The kernels on flat arrays (the fused loop's view) give what the block gives."""
    f = _third(1.7, 0.9)
    k = f.compiled()
    x, u = np.array([0.2, -0.4, 1.1]), np.array([0.7])
    dx, y = np.empty(3), np.empty(3)
    k.derivatives(0.0, x, np.zeros(0), u, k.params, dx)
    k.outputs(0.0, x, np.zeros(0), u, k.params, y)
    np.testing.assert_array_equal(dx, f.derivatives(0.0, x, {"r": 0.7}))
    assert y.tolist() == x.tolist()
    w3, a1, a2 = 1.7 ** 3, 2.8 * 1.7 ** 2, 2.8 * 1.7
    assert dx[2] == pytest.approx(w3 * (0.7 - 0.2) - a1 * (-0.4) - a2 * 1.1, rel=1e-14)


@pytest.mark.parametrize("kw, needle", [({"omega": 0.0}, "f.omega = 0.0"), ({"omega": math.inf}, "f.omega = inf"),
                                        ({"omega": 1.0, "zeta": -1.0}, "f.zeta = -1.0")])
def test_third_order_filter_rejects_bad_parameters(kw, needle):
    with pytest.raises(ValueError, match=needle):
        ThirdOrderReferenceFilter("f", input="r", outputs=("y", "dy", "ddy"), **kw)


# ============================================================================ Section 3.6.2
def _lp(limit=math.inf, cutoff_hz=1.25, x0=0.0):
    return SaturatedLowPass("lp", input="r", outputs=("y", "dy", "ddy"), limit=limit, cutoff_hz=cutoff_hz, x0=x0)


def test_saturated_low_pass_is_a_kernel_block_with_importable_kernels():
    f = _lp(0.3)
    assert isinstance(f, KernelBlock)
    k = f.compiled()
    assert k.outputs is saturated_low_pass_outputs and k.derivatives is saturated_low_pass_derivatives
    assert k.params.tolist() == [0.3, 1.0 / (2.0 * math.pi * 1.25)]
    for fn in (k.outputs, k.derivatives):
        _importable(fn)


@pytest.mark.parametrize("limit, r, target", [(math.inf, 0.8, 0.8), (0.5, 0.3, 0.3), (0.5, 2.0, 0.5),
                                              (0.5, -2.0, -0.5), (math.radians(20), 1.0, math.radians(20))])
def test_saturated_low_pass_step_response(limit, r, target):
    """x = sat(r)(1 − e^{−t/τ}) with τ = 1/(2π f_c) and sat(r) = min(max(r, −limit), limit)."""
    f = _lp(limit, cutoff_hz=0.4)
    tau = 1.0 / (2.0 * math.pi * 0.4)
    t = np.linspace(0.0, 3.0, 31)
    X = _step(f, r, 3.0, t)
    np.testing.assert_allclose(X[0], target * (1 - np.exp(-t / tau)), atol=1e-11)
    for ti, xi in zip(t, X[0]):
        out = f.outputs(ti, np.array([xi]), {"r": r})
        assert out["y"] == xi and out["ddy"] == 0.0
        assert out["dy"] == pytest.approx(target / tau * math.exp(-ti / tau), abs=1e-9)


def test_saturated_low_pass_rate_output_is_the_derivative():
    f = _lp(0.4, cutoff_hz=2.0)
    rng = np.random.default_rng(2)
    for _ in range(20):
        x, r = rng.normal(size=1), rng.normal()
        assert f.outputs(0.0, x, {"r": r})["dy"] == f.derivatives(0.0, x, {"r": r})[0]
        assert f.derivatives(0.0, x, {"r": r})[0] == pytest.approx((min(max(r, -0.4), 0.4) - x[0]) * 4 * math.pi,
                                                                   rel=1e-14)


def test_saturated_low_pass_passes_nan_through():
    """A non-finite command is not clipped into a finite one (the run then fails where it went wrong)."""
    f = _lp(0.4)
    assert math.isnan(f.derivatives(0.0, np.zeros(1), {"r": math.nan})[0])


@pytest.mark.parametrize("kw, needle", [({"limit": 0.0, "cutoff_hz": 1.0}, "lp.limit = 0.0"),
                                        ({"limit": 1.0, "cutoff_hz": 0.0}, "lp.cutoff_hz = 0.0")])
def test_saturated_low_pass_rejects_bad_parameters(kw, needle):
    with pytest.raises(ValueError, match=needle):
        SaturatedLowPass("lp", input="r", outputs=("y", "dy", "ddy"), **kw)
