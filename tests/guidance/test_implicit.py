"""Implicit paths h(p) = 0 of Chapter 4: derivatives, points on the curves, distances, safe parsing, tables."""

from __future__ import annotations

import ast
import builtins
import copy
import inspect
import json
import math
import pickle
import warnings
from dataclasses import FrozenInstanceError

import numpy as np
import pytest

from uwsnake.guidance import StraightLine
from uwsnake.guidance import implicit as implicit_module
from uwsnake.guidance.implicit import (MAX_EXPRESSION_LENGTH, AbstractImplicitPath, Circle, ExpressionPath,
                                       ImplicitLine, Sinusoid, path_from_mapping)
from uwsnake.scenarios.reader import ScenarioError, TableReader

ELLIPSE = "(p_x/3)**2 + (p_y/2)**2 - 1"
ROTATED_LINE = "-sin(0.6)*(p_x - 1) + cos(0.6)*(p_y + 2)"

#: Expressions smooth on the box [-2, 2]² used for the derivative checks (every function and
#: power form of the whitelist appears at least once).
EXPRESSIONS = [
    ELLIPSE,
    ROTATED_LINE,
    "exp(-p_x**2/4) - p_y/2",
    "log(1 + p_x**2) + sqrt(4 + p_y**2) - 3",
    "atan(p_x) + p_y**3 - 0.5",
    "(3 + p_x)**p_y - 2",                         # general power a**b = exp(b log a)
    "(2 + sin(p_x))**(1 + p_y**2/10) - 2",
    "e**(p_x/5) - pi*p_y",                        # constant base
    "2**p_x - p_y",
    "(p_x**2 + 1)**1.5 - p_y",                    # constant fractional exponent
    "(4 - p_y)**-0.5 + p_x",                      # negative exponent
    "tanh(p_x)*cosh(p_y/3) - sinh(p_y/4)",
    "tan(p_x/4) - p_y",
    "abs(p_x - 0.05) - p_y",
    "p_x/(1 + p_y**2) - 1/(2.5 + p_x)",
    "-(p_x - 1)**2/2 + +p_y",
    "p_x*p_y*cos(p_x*p_y) - 0.3",
    "sqrt(p_x**2 + p_y**2 + 1)**3 - 4",
]

BUILTIN_PATHS = [
    ImplicitLine(),
    ImplicitLine((1.0, -2.0), 0.6),
    Circle((4.0, 0.0), 3.0),
    Sinusoid(2.0, 12.0),
    Sinusoid(1.5, 5.0, phase=0.4, offset=-1.0),
]

ALL_PATHS = BUILTIN_PATHS + [ExpressionPath(text) for text in EXPRESSIONS]


def _id(path: AbstractImplicitPath) -> str:
    d = path.describe()
    return d["h"] if d["kind"] == "implicit" else repr(path)


def _points(rng: np.random.Generator, n: int, half_width: float = 2.0) -> np.ndarray:
    return rng.uniform(-half_width, half_width, size=(n, 2))


# ----------------------------------------------------------------------------- derivatives
# Central differences with step δ have truncation error δ²/6·|f'''| and rounding error about
# ε·|f|/δ (ε = 2.2e-16). With δ = 1e-5 m and |f|, |f'''| below about 1e2 on the test box, both
# are below 1e-8; the tolerance 1e-6 (relative and absolute) keeps a factor of 100 in hand while
# still catching any wrong derivative rule (those are off by O(1)).
FD_STEP = 1e-5
FD_TOL = 1e-6


def _fd_gradient(f, p):
    out = np.empty(2)
    for i in range(2):
        e = np.zeros(2)
        e[i] = FD_STEP
        out[i] = (f(p + e) - f(p - e)) / (2 * FD_STEP)
    return out


@pytest.mark.parametrize("path", ALL_PATHS, ids=_id)
def test_gradient_and_hessian_match_central_differences(path):
    rng = np.random.default_rng(11)
    for p in _points(rng, 12):
        grad = path.gradient(p)
        hess = path.hessian(p)
        assert grad.shape == (2,) and hess.shape == (2, 2)
        np.testing.assert_allclose(grad, _fd_gradient(path.h, p), rtol=FD_TOL, atol=FD_TOL)
        fd_hess = np.column_stack([_fd_gradient(lambda q, i=i: path.gradient(q)[i], p) for i in range(2)]).T
        np.testing.assert_allclose(hess, fd_hess, rtol=FD_TOL, atol=FD_TOL)
        np.testing.assert_array_equal(hess, hess.T)


@pytest.mark.parametrize("path", ALL_PATHS, ids=_id)
def test_vectorised_fields_equal_the_pointwise_methods(path):
    pts = _points(np.random.default_rng(5), 7)
    h, g, hh = path.fields(pts)
    assert h.shape == (7,) and g.shape == (7, 2) and hh.shape == (7, 2, 2)
    for i, p in enumerate(pts):
        assert h[i] == pytest.approx(path.h(p), rel=1e-13, abs=1e-13)
        np.testing.assert_allclose(g[i], path.gradient(p), rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(hh[i], path.hessian(p), rtol=1e-13, atol=1e-13)


def test_abs_has_sign_derivative_and_zero_hessian():
    path = ExpressionPath("abs(p_x) - p_y")
    np.testing.assert_array_equal(path.gradient((-2.0, 0.0)), [-1.0, -1.0])
    np.testing.assert_array_equal(path.gradient((3.0, 0.0)), [1.0, -1.0])
    np.testing.assert_array_equal(path.gradient((0.0, 0.0)), [0.0, -1.0])
    np.testing.assert_array_equal(path.hessian((-2.0, 1.0)), np.zeros((2, 2)))


def test_thesis_paths_of_section_4_3_2():
    rng = np.random.default_rng(2)
    circle, sine, line = Circle((4, 0), 3), Sinusoid(2, 12), ImplicitLine()
    for px, py in _points(rng, 10, 6.0):
        assert circle.h((px, py)) == pytest.approx(py ** 2 + (px - 4) ** 2 - 9, abs=1e-12)
        assert sine.h((px, py)) == pytest.approx(py - 2 * math.sin(2 * math.pi / 12 * px), abs=1e-12)
        assert line.h((px, py)) == py


# ----------------------------------------------------------------------------- points on the curves
def _curve_points(path, t):
    """Points constructed on each curve, parametrised by t, and their tangents dq/dt."""
    if isinstance(path, ImplicitLine):
        c, s = math.cos(path.direction), math.sin(path.direction)
        return np.array(path.point) + np.outer(t, [c, s]), np.tile([c, s], (len(t), 1))
    if isinstance(path, Circle):
        q = np.array(path.centre) + path.radius * np.column_stack([np.cos(t), np.sin(t)])
        return q, path.radius * np.column_stack([-np.sin(t), np.cos(t)])
    if isinstance(path, Sinusoid):
        k = path.wavenumber
        q = np.column_stack([t, path.offset + path.amplitude * np.sin(k * t + path.phase)])
        return q, np.column_stack([np.ones_like(t), path.amplitude * k * np.cos(k * t + path.phase)])
    raise AssertionError(path)


CURVES = BUILTIN_PATHS + [
    (ExpressionPath(ELLIPSE), lambda t: (np.column_stack([3 * np.cos(t), 2 * np.sin(t)]),
                                         np.column_stack([-3 * np.sin(t), 2 * np.cos(t)]))),
    (ExpressionPath(ROTATED_LINE), lambda t: (np.array([1.0, -2.0]) + np.outer(t, [math.cos(0.6), math.sin(0.6)]),
                                              np.tile([math.cos(0.6), math.sin(0.6)], (len(t), 1)))),
    (ExpressionPath("(p_x - 4)**2 + p_y**2 - 9"), lambda t: (np.column_stack([4 + 3 * np.cos(t), 3 * np.sin(t)]),
                                                             np.column_stack([-3 * np.sin(t), 3 * np.cos(t)]))),
]


@pytest.mark.parametrize("case", CURVES, ids=lambda c: _id(c[0] if isinstance(c, tuple) else c))
def test_h_vanishes_on_the_curve_and_the_gradient_is_normal_to_it(case):
    path, param = case if isinstance(case, tuple) else (case, lambda t, p=case: _curve_points(p, t))
    t = np.linspace(-6.0, 6.0, 41)
    q, tangent = param(t)
    for qi, ti in zip(q, tangent):
        g = path.gradient(qi)
        assert abs(path.h(qi)) <= 1e-12 * (1 + np.abs(qi).max() ** 2)
        # the tangent of (4.7), [[0, 1], [-1, 0]] dh_p^T, is along the curve
        assert g @ ti == pytest.approx(0.0, abs=1e-12 * (1 + np.abs(g).max()))
        assert np.linalg.norm(g) > 0


# ----------------------------------------------------------------------------- distances
def test_line_distance_is_the_straight_line_cross_track_error():
    rng = np.random.default_rng(3)
    for point, gamma in [((0.0, 0.0), 0.0), ((1.0, -2.0), 0.6), ((-3.0, 5.0), -2.5)]:
        line, ref = ImplicitLine(point, gamma), StraightLine(point, gamma)
        for p in _points(rng, 8, 6.0):
            assert line.distance(p) == pytest.approx(ref.cross_track(p), abs=1e-13)
            assert line.h(p) == pytest.approx(ref.cross_track(p), abs=1e-13)
    assert ImplicitLine().distance((3.0, -0.7)) == -0.7


def test_circle_distance_is_exact_and_negative_inside():
    circle = Circle((4.0, -1.0), 3.0)
    for t in np.linspace(0, 2 * math.pi, 9):
        for d in (-2.5, -0.1, 0.0, 0.4, 3.0):
            p = np.array([4.0, -1.0]) + (3.0 + d) * np.array([math.cos(t), math.sin(t)])
            assert circle.distance(p) == pytest.approx(d, abs=1e-12)
    assert circle.distance((4.0, -1.0)) == -3.0


def _brute_force_distance(curve_points: np.ndarray, p) -> float:
    return float(np.hypot(curve_points[:, 0] - p[0], curve_points[:, 1] - p[1]).min())


# Brute force: the curve sampled with arc spacing below 5e-4 m; a sample at most δ = 2.5e-4 m
# along the curve from the foot point overestimates the distance d by about δ²/(2d)(1 + κd),
# below 1e-6 m for the points used here (d >= 0.1 m, κ <= 1.5 1/m).
BRUTE_TOL = 2e-6


@pytest.mark.parametrize("path", [Sinusoid(2.0, 12.0), ExpressionPath("p_y - 2*sin(2*pi*p_x/12)"),
                                  Sinusoid(1.5, 5.0, phase=0.4, offset=-1.0)], ids=_id)
def test_sinusoid_distance_agrees_with_dense_sampling(path):
    ref = path if isinstance(path, Sinusoid) else Sinusoid(2.0, 12.0)
    rng = np.random.default_rng(8)
    x = np.arange(-25.0, 25.0, 2e-4)
    curve = np.column_stack([x, ref.curve(x)])
    checked = 0
    for p in rng.uniform([-10, -5], [10, 5], size=(40, 2)):
        if abs(path.h(p)) < 0.2:
            continue
        d = path.distance(p)
        assert math.copysign(1.0, d) == math.copysign(1.0, path.h(p))
        assert abs(d) == pytest.approx(_brute_force_distance(curve, p), abs=BRUTE_TOL)
        checked += 1
    assert checked > 25


def test_expression_sinusoid_distance_equals_the_builtin_one():
    expr, sine = ExpressionPath("p_y - 2*sin(2*pi*p_x/12)"), Sinusoid(2.0, 12.0)
    for p in np.random.default_rng(4).uniform([-15, -6], [15, 6], size=(25, 2)):
        assert expr.distance(p) == pytest.approx(sine.distance(p), abs=1e-9)


@pytest.mark.parametrize("path", [ImplicitLine((1.0, -2.0), 0.6), Circle((4.0, 0.0), 3.0), Sinusoid(2.0, 12.0),
                                  Sinusoid(1.5, 5.0, phase=0.4, offset=-1.0), Sinusoid(0.0, 3.0),
                                  ExpressionPath(ELLIPSE)], ids=_id)
def test_distances_of_many_points_equal_the_pointwise_distance(path):
    """``distances`` (what the metrics call once per run) gives :meth:`distance` at every row,
    including points on the curve, far off it (|h| of several wavelengths) and NaN input."""
    rng = np.random.default_rng(11)
    pts = np.vstack([rng.uniform([-12, -6], [12, 6], size=(60, 2)), [[0.0, 0.0], [3.0, 0.0], [1.0, 40.0],
                                                                      [math.nan, 1.0]]])
    many = path.distances(pts)
    one = np.array([path.distance(p) for p in pts])
    assert many.shape == (len(pts),)
    np.testing.assert_allclose(many, one, rtol=1e-14, atol=1e-14)
    assert math.isnan(many[-1]) and np.all(np.isfinite(many[:-1]))


def test_sinusoid_distance_of_points_on_the_normal_is_the_offset():
    """A point ``s`` along the unit normal from a curve point, closer than the radius of
    curvature there, is exactly ``s`` from the curve (signed: positive above)."""
    path = Sinusoid(2.0, 12.0)
    k = 2 * math.pi / 12.0
    for x in (-7.0, 0.3, 2.9, 5.0):
        slope = 2.0 * k * math.cos(k * x)
        curvature = abs(2.0 * k * k * math.sin(k * x)) / (1 + slope ** 2) ** 1.5
        nrm = np.array([-slope, 1.0]) / math.hypot(slope, 1.0)
        for s_ in (0.05, -0.05, 0.5 / max(curvature, 1.0), -0.5 / max(curvature, 1.0)):
            q = np.array([x, 2.0 * math.sin(k * x)]) + s_ * nrm
            assert path.distance(q) == pytest.approx(s_, abs=1e-12)


def test_ellipse_distance_agrees_with_dense_sampling_and_known_values():
    path = ExpressionPath(ELLIPSE)
    t = np.linspace(0.0, 2 * math.pi, 200_001)
    curve = np.column_stack([3 * np.cos(t), 2 * np.sin(t)])
    rng = np.random.default_rng(9)
    for p in rng.uniform(-5, 5, size=(40, 2)):
        if abs(path.h(p)) < 0.1:
            continue
        d = path.distance(p)
        assert math.copysign(1.0, d) == math.copysign(1.0, path.h(p))   # negative inside
        assert abs(d) == pytest.approx(_brute_force_distance(curve, p), abs=BRUTE_TOL)
    # the centre (zero gradient) and a point inside on the major axis, where the two nearest
    # points are off the axis: min over c = cos t of 5c² - 6c + 5 gives 3.2 at c = 0.6
    assert path.distance((0.0, 0.0)) == pytest.approx(-2.0, abs=1e-10)
    assert path.distance((1.0, 0.0)) == pytest.approx(-math.sqrt(3.2), abs=1e-10)
    assert path.distance((3.0, 0.0)) == 0.0


@pytest.mark.parametrize("offset", [0.3, -0.3])
def test_ellipse_distance_of_a_point_offset_along_the_normal(offset):
    """p = q + d n with q on the ellipse, n the unit normal and |d| below the radius of curvature."""
    path = ExpressionPath(ELLIPSE)
    for t in np.linspace(0.1, 2 * math.pi, 13):
        q = np.array([3 * math.cos(t), 2 * math.sin(t)])
        g = path.gradient(q)
        p = q + offset * g / np.linalg.norm(g)
        assert path.distance(p) == pytest.approx(offset, abs=1e-10)


def test_expressions_written_like_builtins_are_the_builtins():
    pairs = [(ExpressionPath("(p_x - 4)**2 + p_y**2 - 9"), Circle((4, 0), 3)),
             (ExpressionPath("p_y - 2*sin(2*pi*p_x/12)"), Sinusoid(2, 12)),
             (ExpressionPath("p_y + 1 - 1.5*sin(2*pi*p_x/5 + 0.4)"), Sinusoid(1.5, 5, phase=0.4, offset=-1)),
             (ExpressionPath(ROTATED_LINE), ImplicitLine((1, -2), 0.6)),
             (ExpressionPath("p_y"), ImplicitLine())]
    rng = np.random.default_rng(6)
    for expr, builtin in pairs:
        for p in _points(rng, 6, 5.0):
            assert expr.h(p) == pytest.approx(builtin.h(p), rel=1e-12, abs=1e-12)
            np.testing.assert_allclose(expr.gradient(p), builtin.gradient(p), rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(expr.hessian(p), builtin.hessian(p), rtol=1e-12, atol=1e-12)
            assert expr.distance(p) == pytest.approx(builtin.distance(p), abs=1e-9)


class _Parabola(AbstractImplicitPath):
    """A user path with only the abstract methods: h = p_y - p_x²/2."""

    def h(self, p):
        return p[1] - 0.5 * p[0] ** 2

    def gradient(self, p):
        return np.array([-p[0], 1.0])

    def hessian(self, p):
        return np.array([[-1.0, 0.0], [0.0, 0.0]])

    def describe(self):
        return {"kind": "parabola"}


def test_generic_distance_of_a_user_subclass():
    path = _Parabola()
    x = np.arange(-12.0, 12.0, 2e-4)
    curve = np.column_stack([x, 0.5 * x ** 2])
    for p in [(0.0, 3.0), (1.0, -2.0), (-2.5, 0.4), (0.0, 0.5)]:
        d = path.distance(p)
        assert math.copysign(1.0, d) == math.copysign(1.0, path.h(p))
        assert abs(d) == pytest.approx(_brute_force_distance(curve, p), abs=BRUTE_TOL)


@pytest.mark.parametrize("text, p", [("p_x**2 + p_y**2 + 1", (0.0, 0.0)),     # h > 0: no curve at all
                                     ("log(p_x) - p_y", (-1.0, 0.0)),         # h(p) not finite
                                     ("p_x**2 + p_y**2 + 1", (1e300, 0.0))])
def test_numerical_distance_returns_nan_when_it_fails(text, p):
    assert math.isnan(ExpressionPath(text).distance(p))


def test_numerical_distance_always_ends_on_a_wild_curve():
    d = ExpressionPath("sin(1/p_x) - p_y").distance((1e-3, 0.5))   # infinitely many oscillations
    assert isinstance(d, float)
    assert math.isnan(d) or 0 < d <= 0.5 + 1e-9


# ----------------------------------------------------------------------------- non-finite values
def test_evaluation_outside_the_domain_gives_nan_or_inf_without_raising():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert math.isnan(ExpressionPath("log(p_x) - p_y").h((-1.0, 0.0)))
        assert ExpressionPath("log(p_x) - p_y").h((0.0, 0.0)) == -math.inf
        assert ExpressionPath("1/p_x - p_y").h((0.0, 0.0)) == math.inf
        assert math.isnan(ExpressionPath("p_x/p_y").h((0.0, 0.0)))
        assert math.isnan(ExpressionPath("sqrt(p_x) - p_y").h((-1.0, 0.0)))
        assert ExpressionPath("sqrt(p_x) - p_y").gradient((0.0, 1.0))[0] == math.inf
        assert math.isnan(ExpressionPath("p_x**0.5 - p_y").h((-1.0, 0.0)))
        assert ExpressionPath("p_x**-1 - p_y").h((0.0, 0.0)) == math.inf
        assert ExpressionPath("exp(p_x) - p_y").h((1000.0, 0.0)) == math.inf
        assert ExpressionPath("sinh(p_x) - p_y").h((-1000.0, 0.0)) == -math.inf
        assert ExpressionPath("p_x**3 - p_y").h((-1e200, 0.0)) == -math.inf
        assert math.isnan(ExpressionPath("sin(p_x) - p_y").h((math.inf, 0.0)))
        h, g, hh = ExpressionPath("log(p_x) + 1/p_y").fields([[-1.0, 0.0], [1.0, 1.0]])
        assert math.isnan(h[0]) and h[1] == 1.0
        assert not np.isfinite(hh[0]).all() and np.isfinite(hh[1]).all()


# ----------------------------------------------------------------------------- parser and simplifier
def test_derivatives_are_simplified():
    d = ExpressionPath("p_x**2 + 3*p_y").derivative_expressions()
    assert d == {"h": "p_x**2 + 3*p_y", "h_x": "2*p_x", "h_y": "3", "h_xx": "2", "h_xy": "0", "h_yy": "0"}
    d = ExpressionPath(ELLIPSE).derivative_expressions()
    assert d["h_xy"] == "0" and d["h_y"] == "0.5*p_y"
    assert ExpressionPath("exp(p_x) + sin(p_y)").derivative_expressions()["h_x"] == "exp(p_x)"


@pytest.mark.parametrize("text", [t for t in EXPRESSIONS if "abs" not in t])   # sign() is internal
def test_printed_derivatives_read_back_to_the_same_values(text):
    path = ExpressionPath(text)
    rng = np.random.default_rng(1)
    pts = _points(rng, 4)
    exact = {"h_x": lambda p: path.gradient(p)[0], "h_y": lambda p: path.gradient(p)[1],
             "h_xx": lambda p: path.hessian(p)[0, 0], "h_xy": lambda p: path.hessian(p)[0, 1],
             "h_yy": lambda p: path.hessian(p)[1, 1]}
    for name, printed in path.derivative_expressions().items():
        if name == "h":
            continue
        try:
            again = ExpressionPath(printed)
        except ValueError:               # a constant derivative (does not depend on p_x, p_y)
            assert float(printed) == exact[name](pts[0])
            continue
        for p in pts:
            assert again.h(p) == pytest.approx(exact[name](p), rel=1e-12, abs=1e-12)


def test_constants_and_unary_operators():
    assert ExpressionPath("p_x - pi").h((math.pi, 0)) == 0.0
    assert ExpressionPath("p_x - e").h((math.e, 0)) == 0.0
    assert ExpressionPath("-p_x + +p_y - -1").h((2.0, 3.0)) == 2.0
    assert ExpressionPath("p_x**2**3").h((2.0, 0.0)) == 256.0       # right-associative
    assert ExpressionPath("(-p_x)**2").h((3.0, 0.0)) == 9.0
    assert ExpressionPath("-p_x**2").h((3.0, 0.0)) == -9.0
    assert ExpressionPath("  p_x ").h((1.0, 0.0)) == 1.0


ALLOWED = r"only numbers, p_x, p_y, pi, e, \+ - \* / \*\* and the functions sin, cos, tan, exp, log, sqrt"


@pytest.mark.parametrize("text, match", [
    ("__import__('os').system('x')", ALLOWED + r".*found call of \"__import__\('os'\).system\""),
    ('__import__("os")', r"^guidance\.path\.h = '__import__\(\"os\"\)': " + ALLOWED + r".* are allowed "
                         r"\(found call of '__import__'\)$"),
    ("p_x.__class__", r"found attribute access '\.__class__'"),
    ("p_x.real + 1", r"found attribute access '\.real'"),
    ("[1][0]", r"found subscript"),
    ("p_x[0]", r"found subscript"),
    ("lambda: 1", r"found lambda"),
    ("p_x if 1 else 2", r"found conditional expression"),
    ('"a"', r"found string 'a'"),
    ("q_x + 1", r"found name 'q_x'"),
    ("__builtins__", r"found name '__builtins__'"),
    ("sin + p_x", r"found name 'sin'"),
    ("sin(p_x, p_y)", r"sin\(\) takes exactly one argument \(found 2\)"),
    ("cos()", r"cos\(\) takes exactly one argument \(found 0\)"),
    ("sin(x=p_x)", r"found keyword argument 'x'"),
    ("sin(**{'x': p_x})", r"found '\*\*' unpacking"),
    ("sin(*[p_x])", r"found '\*' unpacking"),
    ("eval('p_x')", r"found call of 'eval'"),
    ("exec('1') + p_x", r"found call of 'exec'"),
    ("open('f') + p_x", r"found call of 'open'"),
    ("getattr(p_x, 'real')", r"found call of 'getattr'"),
    ("(lambda: p_x)()", r"found call of 'lambda: p_x'"),
    ("1 + 2", r"must depend on p_x or p_y"),
    ("pi*e", r"must depend on p_x or p_y"),
    ("p_x - p_x + 1", r"must depend on p_x or p_y"),
    ("(p_x + 1", r"not a valid expression"),
    ("p_x + 1)", r"not a valid expression"),
    ("p_x +", r"not a valid expression"),
    ("p_x = 1", r"not a valid expression"),
    ("p_x; import os", r"not a valid expression"),
    ("p_x\n+1", r"not a valid expression"),
    ("p_x\x00", r"not a valid expression"),
    ("", r"must be a non-empty expression"),
    ("   ", r"must be a non-empty expression"),
    ("p_x + " * 100 + "1", r"must be at most 500 characters \(found 601\)"),
    ("-" * 300 + "p_x", r"nested too deeply"),
    ("p_x // 2", r"found operator '//'"),
    ("p_x % 2", r"found operator '%'"),
    ("p_x ^ 2", r"found operator '\^'"),
    ("~p_x", r"found operator '~'"),
    ("not p_x", r"found operator 'not'"),
    ("p_x < 1", r"found comparison"),
    ("p_x and p_y", r"found boolean operator"),
    ("[p_x for p_x in (1,)]", r"found comprehension"),
    ("(p_x, p_y)", r"found tuple"),
    ("{p_x: 1}", r"found dict"),
    ("(p_x := 1)", r"found assignment expression"),
    ("f'{p_x}'", r"found f-string"),
    ("1j*p_x", r"found complex number 1j"),
    ("True + p_x", r"found constant True"),
    ("None", r"found constant None"),
    ("b'x'", r"found string b'x'"),
    ("9" * 400 + " + p_x", r"a number is too large"),
])
def test_malicious_and_malformed_expressions_are_rejected(text, match):
    with pytest.raises(ValueError, match=match):
        ExpressionPath(text)


def test_rejection_messages_are_one_line_and_name_the_key():
    for text in ["p_x\n+1", "__import__('os')\n", "x" * 600]:
        with pytest.raises(ValueError) as info:
            ExpressionPath(text)
        msg = str(info.value)
        assert "\n" not in msg and msg.startswith("guidance.path.h = ") and len(msg) < 300


def test_non_string_expression_is_rejected():
    with pytest.raises(ValueError, match=r"guidance\.path\.h = 3: must be a string"):
        ExpressionPath(3)


def test_longest_accepted_expression():
    text = ("p_x + " * 100)[: MAX_EXPRESSION_LENGTH - 3].rstrip(" +") + " + 1"
    assert len(text) <= MAX_EXPRESSION_LENGTH
    assert ExpressionPath(text).gradient((0.0, 0.0))[0] > 50


def test_nothing_is_executed(monkeypatch):
    """Construction and evaluation work with eval/exec disabled, and the module never calls them."""
    def refuse(*args, **kwargs):
        raise AssertionError("eval/exec called")

    monkeypatch.setattr(builtins, "eval", refuse)
    monkeypatch.setattr(builtins, "exec", refuse)
    path = ExpressionPath("exp(-p_x**2) + log(2 + p_y) - 1")
    path.h((0.3, 0.1)), path.gradient((0.3, 0.1)), path.hessian((0.3, 0.1)), path.distance((0.3, 0.1))
    monkeypatch.undo()

    tree = ast.parse(inspect.getsource(implicit_module))
    called = {n.func.id if isinstance(n.func, ast.Name) else getattr(n.func, "attr", "")
              for n in ast.walk(tree) if isinstance(n, ast.Call)}
    assert not called & {"eval", "exec", "compile", "__import__", "getattr", "import_module"}


def test_expression_path_is_a_frozen_value():
    a, b = ExpressionPath(ELLIPSE), ExpressionPath(ELLIPSE)
    assert a == b and hash(a) == hash(b) and a != ExpressionPath("p_y")
    for other in (pickle.loads(pickle.dumps(a)), copy.deepcopy(a), copy.copy(a)):
        assert other == a and other.h((1.0, 1.0)) == a.h((1.0, 1.0))
    with pytest.raises(FrozenInstanceError):
        a.expression = "p_x"


# ----------------------------------------------------------------------------- built-in validation
@pytest.mark.parametrize("make, match", [
    (lambda: Circle((0, 0), -1), r"guidance\.path\.radius = -1: must be a finite number > 0"),
    (lambda: Circle((0, 0), math.inf), r"guidance\.path\.radius = inf"),
    (lambda: Circle((0, math.nan), 1), r"guidance\.path\.centre = .*: must be two finite numbers"),
    (lambda: Circle((0,), 1), r"guidance\.path\.centre"),
    (lambda: Sinusoid(2, 0), r"guidance\.path\.wavelength = 0: must be a finite number > 0"),
    (lambda: Sinusoid(-1, 12), r"guidance\.path\.amplitude = -1: must be a finite number >= 0"),
    (lambda: Sinusoid(2, 12, phase=math.nan), r"guidance\.path\.phase = nan"),
    (lambda: Sinusoid(2, 12, offset="1"), r"guidance\.path\.offset = '1'"),
    (lambda: ImplicitLine(direction=math.inf), r"guidance\.path\.direction = inf"),
    (lambda: ImplicitLine(point=(1.0, 2.0, 3.0)), r"guidance\.path\.point"),
])
def test_builtin_paths_validate_their_parameters(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_builtin_paths_are_frozen_and_take_options_by_keyword():
    s = Sinusoid(2, 12, phase=0.5, offset=1)
    with pytest.raises(FrozenInstanceError):
        s.amplitude = 3.0
    with pytest.raises(TypeError):
        Sinusoid(2, 12, 0.5)   # phase is keyword-only
    assert ImplicitLine([1, 2], 0).point == (1.0, 2.0)      # lists become tuples: hashable
    hash(ImplicitLine([1, 2], 0)), hash(Circle([0, 0], 1))


# ----------------------------------------------------------------------------- scenario tables
@pytest.mark.parametrize("data, expected", [
    ({}, ImplicitLine()),
    ({"kind": "line"}, ImplicitLine()),
    ({"kind": "line", "point": [1, -2], "direction_deg": 30}, ImplicitLine((1.0, -2.0), math.radians(30))),
    ({"kind": "line", "direction": 0.5}, ImplicitLine((0.0, 0.0), 0.5)),
    ({"kind": "circle", "centre": [4, 0], "radius": 3}, Circle((4.0, 0.0), 3.0)),
    ({"kind": "sinusoid", "amplitude": 2, "wavelength": 12}, Sinusoid(2.0, 12.0)),
    ({"kind": "sinusoid", "amplitude": 1.5, "wavelength": 5, "phase_deg": 90, "offset": -1},
     Sinusoid(1.5, 5.0, phase=math.pi / 2, offset=-1.0)),
    ({"kind": "implicit", "h": "p_y - 0.5*p_x**2"}, ExpressionPath("p_y - 0.5*p_x**2")),
])
def test_path_from_mapping_reads_every_kind(data, expected):
    path = path_from_mapping(TableReader(data, "guidance.path"))
    assert path == expected
    # describe() is JSON-ready and reads back to an equal path
    described = json.loads(json.dumps(path.describe()))
    assert path_from_mapping(TableReader(described, "guidance.path")) == path


@pytest.mark.parametrize("data, match", [
    ({"kind": "circle", "centre": [4, 0], "radius": -1}, r"^guidance\.path\.radius = -1: must be a finite number > 0$"),
    ({"kind": "circle", "radius": 3}, r"^guidance\.path\.centre: missing; a list of 2 numbers is required$"),
    ({"kind": "circle", "centre": [4], "radius": 3}, r"guidance\.path\.centre = \[4\]: must be a list of 2 finite"),
    ({"kind": "circle", "centre": [4, 0], "radious": 3}, r"guidance\.path\.radius: missing"),
    ({"kind": "circle", "centre": [4, 0], "radius": 3, "radious": 3},
     r"guidance\.path\.radious: unknown key; did you mean 'guidance\.path\.radius'\?"),
    ({"kind": "circle", "center": [4, 0], "radius": 3}, r"guidance\.path\.centre: missing"),
    ({"kind": "line", "radius": 3}, r"guidance\.path\.radius: unknown key"),
    ({"kind": "line", "direction": 1, "direction_deg": 1}, r"give one of them, not both"),
    ({"kind": "line", "direction_deg": "north"}, r"guidance\.path\.direction_deg = 'north': must be a finite number"),
    ({"kind": "ellipse"}, r"guidance\.path\.kind = 'ellipse': must be one of 'line', 'circle', 'sinusoid', 'implicit'"),
    ({"kind": "Circle"}, r"did you mean 'circle'\?"),
    ({"kind": "sinusoid", "amplitude": 2, "wavelength": 0}, r"^guidance\.path\.wavelength = 0: must be a finite number > 0$"),
    ({"kind": "sinusoid", "amplitude": -2, "wavelength": 12}, r"guidance\.path\.amplitude = -2: must be a finite number >= 0"),
    ({"kind": "sinusoid", "amplitude": 2, "wavelength": 12, "phase_deg": True}, r"guidance\.path\.phase_deg = true"),
    ({"kind": "implicit"}, r"^guidance\.path\.h: missing; a string is required$"),
    ({"kind": "implicit", "h": 3}, r"^guidance\.path\.h = 3: must be a string$"),
    ({"kind": "implicit", "h": '__import__("os")'},
     r"^guidance\.path\.h = '__import__\(\"os\"\)': " + ALLOWED + r".*\(found call of '__import__'\)$"),
    ({"kind": "implicit", "h": "1 + 2"}, r"^guidance\.path\.h = '1 \+ 2': must depend on p_x or p_y$"),
    ({"kind": "implicit", "h": "p_y", "expression": "p_x"}, r"guidance\.path\.expression: unknown key"),
])
def test_path_from_mapping_errors(data, match):
    with pytest.raises(ScenarioError, match=match):
        path_from_mapping(TableReader(data, "guidance.path"))


def test_path_from_mapping_messages_use_the_callers_prefix():
    with pytest.raises(ScenarioError, match=r"^studies\[2\]\.path\.h = 'q_x': .*found name 'q_x'"):
        path_from_mapping(TableReader({"kind": "implicit", "h": "q_x"}, "studies[2].path"))
    with pytest.raises(ScenarioError, match=r"^studies\[2\]\.path\.radius = 0: "):
        path_from_mapping(TableReader({"kind": "circle", "centre": [0, 0], "radius": 0}, "studies[2].path"))
