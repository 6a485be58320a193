"""Compiled path functions of implicit.py: the built-in kernels against their closed forms and
central differences, the SymPy-generated kernels of expression paths against closed forms,
central differences and the NumPy evaluation of the same program, and the generated source
against the whitelist."""

from __future__ import annotations

import ast
import importlib
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from uwsnake.guidance.implicit import (KIND_CIRCLE, KIND_EXPRESSION, KIND_LINE, KIND_SINUSOID, Circle,
                                       ExpressionPath, ImplicitLine, Sinusoid, builtin_path_fields,
                                       builtin_path_fields_many, builtin_path_h, circle_fields, line_fields,
                                       sinusoid_fields)
from uwsnake.sim.kernel import function_reference

# central differences: step 1e-5, truncation ~1e-10·|f'''|, rounding ~1e-11·|f| (see test_implicit.py)
FD_STEP = 1e-5
FD_TOL = 1e-6


def _fd(fn, p, i):
    e = np.zeros(2)
    e[i] = FD_STEP
    return (fn(p + e) - fn(p - e)) / (2 * FD_STEP)


def _check_fields_against_fd(fields, p):
    """``fields(px, py) -> out`` (6 values); ∇h from central differences of h, Hessian from those of ∇h."""
    f = lambda q, k: fields(q[0], q[1])[k]  # noqa: E731
    out = fields(p[0], p[1])
    for i, k in enumerate((1, 2)):
        assert out[k] == pytest.approx(_fd(lambda q: f(q, 0), p, i), rel=FD_TOL, abs=FD_TOL)
    # h_xx = d(h_x)/dx, h_xy = d(h_x)/dy = d(h_y)/dx, h_yy = d(h_y)/dy
    assert out[3] == pytest.approx(_fd(lambda q: f(q, 1), p, 0), rel=FD_TOL, abs=FD_TOL)
    assert out[4] == pytest.approx(_fd(lambda q: f(q, 1), p, 1), rel=FD_TOL, abs=FD_TOL)
    assert out[4] == pytest.approx(_fd(lambda q: f(q, 2), p, 0), rel=FD_TOL, abs=FD_TOL)
    assert out[5] == pytest.approx(_fd(lambda q: f(q, 2), p, 1), rel=FD_TOL, abs=FD_TOL)


def _kernel_fields(fn, prm):
    def fields(px, py):
        out = np.full(6, np.nan)
        fn(float(px), float(py), prm, out)
        return out
    return fields


def _importable(fn):
    mod, name = function_reference(fn)
    assert getattr(importlib.import_module(mod), name) is fn


POINTS = np.random.default_rng(21).uniform(-3.0, 3.0, size=(10, 2))


# ============================================================================ built-in kernels
@pytest.mark.parametrize("x0, y0, gamma", [(0.0, 0.0, 0.0), (1.0, -2.0, 0.6), (-3.0, 5.0, -2.5)])
def test_line_kernel_closed_form_and_fd(x0, y0, gamma):
    prm = np.array([KIND_LINE, x0, y0, math.cos(gamma), math.sin(gamma)])
    fields = _kernel_fields(line_fields, prm)
    for px, py in POINTS:
        # signed distance to the line, left of the direction of travel positive
        d = -math.sin(gamma) * (px - x0) + math.cos(gamma) * (py - y0)
        out = fields(px, py)
        assert out == pytest.approx([d, -math.sin(gamma), math.cos(gamma), 0, 0, 0], abs=1e-14)
        _check_fields_against_fd(fields, np.array([px, py]))
    # on the line, 2 m along the direction of travel from (x0, y0): h = 0
    assert fields(x0 + 2 * math.cos(gamma), y0 + 2 * math.sin(gamma))[0] == pytest.approx(0.0, abs=1e-14)


@pytest.mark.parametrize("cx, cy, r", [(4.0, 0.0, 3.0), (-1.0, 2.0, 0.5)])
def test_circle_kernel_closed_form_and_fd(cx, cy, r):
    prm = np.array([KIND_CIRCLE, cx, cy, r])
    fields = _kernel_fields(circle_fields, prm)
    for px, py in POINTS:
        out = fields(px, py)
        expected = [(px - cx) ** 2 + (py - cy) ** 2 - r ** 2, 2 * (px - cx), 2 * (py - cy), 2, 0, 2]
        assert out == pytest.approx(expected, rel=1e-14, abs=1e-13)
        _check_fields_against_fd(fields, np.array([px, py]))
    for t in np.linspace(0, 2 * math.pi, 7):           # on the circle h = 0, ∇h = 2 r (cos t, sin t)
        out = fields(cx + r * math.cos(t), cy + r * math.sin(t))
        assert out[0] == pytest.approx(0.0, abs=1e-14)
        assert out[1:3] == pytest.approx([2 * r * math.cos(t), 2 * r * math.sin(t)], abs=1e-14)


@pytest.mark.parametrize("a, lam, phase, offset", [(2.0, 12.0, 0.0, 0.0), (1.5, 5.0, 0.4, -1.0)])
def test_sinusoid_kernel_closed_form_and_fd(a, lam, phase, offset):
    k = 2 * math.pi / lam
    prm = np.array([KIND_SINUSOID, a, k, phase, offset])
    fields = _kernel_fields(sinusoid_fields, prm)
    for px, py in POINTS:
        arg = k * px + phase
        expected = [py - offset - a * math.sin(arg), -a * k * math.cos(arg), 1, a * k * k * math.sin(arg), 0, 0]
        assert fields(px, py) == pytest.approx(expected, rel=1e-14, abs=1e-14)
        _check_fields_against_fd(fields, np.array([px, py]))
    # the thesis sinusoid of Section 4.3.2 at the crest x = λ/4: y = 2, slope 0, curvature -A k²
    if (a, lam, phase, offset) == (2.0, 12.0, 0.0, 0.0):
        assert fields(3.0, 2.0) == pytest.approx([0, 0, 1, 2 * k * k, 0, 0], abs=1e-14)


def test_builtin_dispatch_h_and_many_points():
    prms = [Circle((4, 0), 3)._prm, Sinusoid(1.5, 5.0, phase=0.4, offset=-1.0)._prm, ImplicitLine((1, -2), 0.6)._prm]
    for prm, fn in zip(prms, (circle_fields, sinusoid_fields, line_fields)):
        hv, g, hh = np.empty(len(POINTS)), np.empty((len(POINTS), 2)), np.empty((len(POINTS), 2, 2))
        builtin_path_fields_many(POINTS, prm, hv, g, hh)
        for i, (px, py) in enumerate(POINTS):
            direct, via = _kernel_fields(fn, prm)(px, py), _kernel_fields(builtin_path_fields, prm)(px, py)
            np.testing.assert_array_equal(direct, via)
            assert builtin_path_h(px, py, prm) == direct[0]
            np.testing.assert_array_equal([hv[i], *g[i], hh[i, 0, 0], hh[i, 0, 1], hh[i, 1, 1]], direct)
            assert hh[i, 1, 0] == hh[i, 0, 1]
    with pytest.raises(ValueError, match="unknown path kind"):
        builtin_path_fields(0.0, 0.0, np.array([7.0]), np.empty(6))
    for fn in (line_fields, circle_fields, sinusoid_fields, builtin_path_fields, builtin_path_h,
               builtin_path_fields_many):
        _importable(fn)


def test_builtin_path_kernels_describe_the_python_paths():
    c = Circle((4.0, -1.0), 2.5)
    pk = c.path_kernel()
    assert pk.h is builtin_path_h and pk.fields is builtin_path_fields and pk.source == ""
    np.testing.assert_array_equal(pk.params, [KIND_CIRCLE, 4.0, -1.0, 2.5])
    s = Sinusoid(2.0, 12.0, phase=0.1, offset=0.2)
    np.testing.assert_array_equal(s.path_kernel().params, [KIND_SINUSOID, 2.0, 2 * math.pi / 12.0, 0.1, 0.2])
    line = ImplicitLine((1.0, 2.0), 0.3)
    np.testing.assert_array_equal(line.path_kernel().params, [KIND_LINE, 1.0, 2.0, math.cos(0.3), math.sin(0.3)])
    # the Python methods are the kernel
    for path in (c, s, line):
        for p in POINTS[:3]:
            out = _kernel_fields(builtin_path_fields, path.path_kernel().params)(*p)
            assert path.h(p) == out[0]
            np.testing.assert_array_equal(path.gradient(p), out[1:3])
            np.testing.assert_array_equal(path.hessian(p), [[out[3], out[4]], [out[4], out[5]]])
    # Sinusoid.curve is -h(x, 0): exactly offset + A sin(k x + phase)
    x = np.linspace(-7, 7, 15)
    np.testing.assert_array_equal(s.curve(x), 0.2 + 2.0 * np.sin(2 * math.pi / 12.0 * x + 0.1))
    assert isinstance(s.curve(1.0), float)


# ============================================================================ generated kernels
#: (expression, closed-form [h, h_x, h_y, h_xx, h_xy, h_yy] written by hand)
CLOSED_FORMS = [
    ("(p_x/3)**2 + (p_y/2)**2 - 1",
     lambda x, y: [x * x / 9 + y * y / 4 - 1, 2 * x / 9, y / 2, 2 / 9, 0, 1 / 2]),
    ("p_y - 2*sin(2*pi*p_x/12)",
     lambda x, y: [y - 2 * math.sin(math.pi * x / 6), -math.pi / 3 * math.cos(math.pi * x / 6), 1,
                   2 * (math.pi / 6) ** 2 * math.sin(math.pi * x / 6), 0, 0]),
    ("exp(-p_x**2/4) - p_y/2",
     lambda x, y: [math.exp(-x * x / 4) - y / 2, -x / 2 * math.exp(-x * x / 4), -0.5,
                   (x * x / 4 - 0.5) * math.exp(-x * x / 4), 0, 0]),
    ("p_x*p_y - 1",
     lambda x, y: [x * y - 1, y, x, 0, 1, 0]),
    ("(3 + p_x)**p_y - 2",       # a^b: ∂/∂x = b a^(b-1), ∂/∂y = a^b log a
     lambda x, y: [(3 + x) ** y - 2, y * (3 + x) ** (y - 1), (3 + x) ** y * math.log(3 + x),
                   y * (y - 1) * (3 + x) ** (y - 2), (3 + x) ** (y - 1) * (1 + y * math.log(3 + x)),
                   (3 + x) ** y * math.log(3 + x) ** 2]),
    ("log(1 + p_x**2) + atan(p_y)",
     lambda x, y: [math.log(1 + x * x) + math.atan(y), 2 * x / (1 + x * x), 1 / (1 + y * y),
                   (2 - 2 * x * x) / (1 + x * x) ** 2, 0, -2 * y / (1 + y * y) ** 2]),
    ("abs(p_x) - p_y",
     lambda x, y: [abs(x) - y, math.copysign(1.0, x) if x else 0.0, -1, 0, 0, 0]),
    ("sqrt(p_x**2 + p_y**2) - 2",     # the circle of radius 2 as a distance function
     lambda x, y: [math.hypot(x, y) - 2, x / math.hypot(x, y), y / math.hypot(x, y),
                   y * y / math.hypot(x, y) ** 3, -x * y / math.hypot(x, y) ** 3, x * x / math.hypot(x, y) ** 3]),
]

EXPRESSIONS = [
    "(p_x/3)**2 + (p_y/2)**2 - 1", "-sin(0.6)*(p_x - 1) + cos(0.6)*(p_y + 2)", "exp(-p_x**2/4) - p_y/2",
    "log(1 + p_x**2) + sqrt(4 + p_y**2) - 3", "atan(p_x) + p_y**3 - 0.5", "(3 + p_x)**p_y - 2",
    "(2 + sin(p_x))**(1 + p_y**2/10) - 2", "e**(p_x/5) - pi*p_y", "2**p_x - p_y", "(p_x**2 + 1)**1.5 - p_y",
    "(4 - p_y)**-0.5 + p_x", "tanh(p_x)*cosh(p_y/3) - sinh(p_y/4)", "tan(p_x/4) - p_y", "abs(p_x - 0.05) - p_y",
    "p_x/(1 + p_y**2) - 1/(2.5 + p_x)", "-(p_x - 1)**2/2 + +p_y", "p_x*p_y*cos(p_x*p_y) - 0.3",
    "sqrt(p_x**2 + p_y**2 + 1)**3 - 4",
]


def _compiled_fields(path: ExpressionPath):
    mod = path.compiled()
    return (lambda px, py: _kernel_fields(mod.path_fields, np.zeros(1))(px, py)), mod


@pytest.mark.parametrize("text, closed", CLOSED_FORMS, ids=[c[0] for c in CLOSED_FORMS])
def test_generated_kernel_matches_closed_forms(text, closed):
    fields, mod = _compiled_fields(ExpressionPath(text))
    for px, py in np.random.default_rng(3).uniform([0.1, 0.2], [1.9, 1.8], size=(6, 2)):
        assert fields(px, py) == pytest.approx(closed(px, py), rel=1e-12, abs=1e-12)
        assert mod.path_h(px, py, np.zeros(1)) == fields(px, py)[0]


@pytest.mark.parametrize("text", EXPRESSIONS)
def test_generated_kernel_matches_central_differences_and_the_python_methods(text):
    path = ExpressionPath(text)
    fields, mod = _compiled_fields(path)
    for p in np.random.default_rng(11).uniform(-2.0, 2.0, size=(6, 2)):
        _check_fields_against_fd(fields, p)
        out = fields(*p)
        # the NumPy evaluation of the same straight-line program: equal up to library math rounding
        assert path.h(p) == pytest.approx(out[0], rel=1e-13, abs=1e-13)
        np.testing.assert_allclose(path.gradient(p), out[1:3], rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(path.hessian(p), [[out[3], out[4]], [out[4], out[5]]], rtol=1e-13, atol=1e-13)
        assert mod.path_h(p[0], p[1], np.zeros(1)) == pytest.approx(out[0], rel=1e-15, abs=1e-15)


def test_generated_kernel_gives_nan_or_inf_outside_the_domain_without_raising():
    prm = np.zeros(1)
    for text, p, expect in [("log(p_x) - p_y", (-1.0, 0.0), math.nan), ("log(p_x) - p_y", (0.0, 0.0), -math.inf),
                            ("1/p_x - p_y", (0.0, 0.0), math.inf), ("p_x/p_y", (0.0, 0.0), math.nan),
                            ("sqrt(p_x) - p_y", (-1.0, 0.0), math.nan), ("exp(p_x) - p_y", (1000.0, 0.0), math.inf),
                            ("p_x**0.5 - p_y", (-1.0, 0.0), math.nan), ("sinh(p_x) - p_y", (-1000.0, 0.0), -math.inf)]:
        mod = ExpressionPath(text).compiled()
        got = mod.path_h(p[0], p[1], prm)
        assert (math.isnan(got) if math.isnan(expect) else got == expect), (text, got)
        out = np.empty(6)
        mod.path_fields(p[0], p[1], prm, out)
        assert (math.isnan(out[0]) if math.isnan(expect) else out[0] == expect), (text, out)


def test_expression_path_kernel_and_source():
    path = ExpressionPath("(p_x/3)**2 + (p_y/2)**2 - 1")
    pk = path.path_kernel()
    assert (pk.h, pk.fields) == ("path_h", "path_fields") and pk.source == path.kernel_source()
    np.testing.assert_array_equal(pk.params, [KIND_EXPRESSION])
    mod = path.compiled()
    assert mod is ExpressionPath("(p_x/3)**2 + (p_y/2)**2 - 1").compiled()     # one module per source


# ---------------------------------------------------------------------------- the generated source
_ALLOWED_NAMES = {"math", "np", "njit", "abs", "p_x", "p_y", "prm", "out", "path_h", "path_fields"}
_ALLOWED_ATTRS = {("math", f) for f in ("sin", "cos", "tan", "exp", "log", "sqrt", "atan", "sinh", "cosh", "tanh")}
_ALLOWED_ATTRS |= {("np", "sign")}
_DOCSTRINGS = ["Generated by uwsnake.guidance.implicit: h(p), its gradient and Hessian (see ExpressionPath).",
               "h(p); prm is unused (the expression has no parameters).", "out = [h, h_x, h_y, h_xx, h_xy, h_yy] at p."]


def _check_whitelisted(source: str) -> None:
    tree = ast.parse(source)
    imports = [n for n in tree.body if isinstance(n, (ast.Import, ast.ImportFrom))]
    assert [ast.unparse(n) for n in imports] == ["import math", "import numpy as np",
                                                  "from uwsnake.sim.kernel import njit"]
    docstrings = {}
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.FunctionDef)) and ast.get_docstring(node) is not None:
            docstrings[id(node.body[0].value)] = node.body[0].value.value
    # the three docstrings are fixed texts (the same for every expression)
    assert sorted(docstrings.values()) == sorted(_DOCSTRINGS)
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant):
            if id(node) not in docstrings:
                assert isinstance(node.value, (int, float)) and not isinstance(node.value, bool), ast.dump(node)
        elif isinstance(node, ast.Name):
            assert node.id in _ALLOWED_NAMES or (node.id.startswith("_c") and node.id[2:].isdigit()), node.id
        elif isinstance(node, ast.Attribute):
            assert isinstance(node.value, ast.Name) and (node.value.id, node.attr) in _ALLOWED_ATTRS, ast.dump(node)
        elif isinstance(node, ast.Call):
            assert isinstance(node.func, ast.Attribute) or node.func.id == "abs", ast.dump(node)
        elif isinstance(node, ast.FunctionDef):
            assert node.name in ("path_h", "path_fields")
            assert [d.id for d in node.decorator_list] == ["njit"]
        else:
            assert isinstance(node, (ast.Module, ast.Expr, ast.Import, ast.ImportFrom, ast.alias, ast.arguments,
                                     ast.arg, ast.Assign, ast.Return, ast.Subscript, ast.BinOp, ast.UnaryOp,
                                     ast.Load, ast.Store, ast.operator, ast.unaryop, ast.FunctionDef)), ast.dump(node)


@pytest.mark.parametrize("text", EXPRESSIONS + [
    "p_x*2.50000 + p_y - 1e-3",                  # number spellings are not copied: only the floats
    "p_x + 0x1F*p_y + 1_000",                    # hex and underscores read as numbers
    "sin  (  p_x )    +  +  +  p_y",
    "sqrt(p_x**2) - e**p_y",                     # SymPy's own Abs/sign from sqrt(u**2)
])
def test_generated_source_holds_only_whitelisted_names_and_numbers(text):
    source = ExpressionPath(text).kernel_source()
    _check_whitelisted(source)
    for spelling in ("2.50000", "1e-3", "0x1F", "1_000", "  ("):
        if spelling in text:
            assert spelling not in source


def test_generated_source_is_the_same_in_every_process():
    """The source (hence its cache file and numba's cached code) does not depend on hash seeds."""
    text = "tanh(p_x)*cosh(p_y/3) - sinh(p_y/4) + abs(p_x*p_y) + (3 + p_x)**p_y"
    code = ("import sys; from uwsnake.guidance.implicit import ExpressionPath; "
            f"sys.stdout.write(ExpressionPath({text!r}).kernel_source())")
    runs = {subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                           env={**os.environ, "PYTHONHASHSEED": seed}).stdout for seed in ("1", "2")}
    assert runs == {ExpressionPath(text).kernel_source()}


def test_sympy_expressions_are_the_derivatives():
    import sympy as sp
    d = ExpressionPath("p_x**2*sin(p_y) + exp(p_x*p_y)").sympy_expressions()
    x, y = sp.Symbol("p_x", real=True), sp.Symbol("p_y", real=True)
    h = x ** 2 * sp.sin(y) + sp.exp(x * y)
    for key, expected in [("h", h), ("h_x", h.diff(x)), ("h_y", h.diff(y)), ("h_xx", h.diff(x, 2)),
                          ("h_xy", h.diff(x, y)), ("h_yy", h.diff(y, 2))]:
        assert sp.simplify(d[key] - expected) == 0, key


@pytest.mark.parametrize("text, match", [
    ("p_x/0", r"a division by zero"),
    ("(-8)**(1/3)*p_x", r"a constant part evaluates to nan"),
    ("exp(1000)*p_x", r"a constant part evaluates to inf"),
    ("(-2)**p_x", r"h or its derivatives are not finite real functions \(found ImaginaryUnit\)"),
    ("sin(" * 98 + "p_x" + ")" * 98, r"too complex: its derivatives grow too large"),
    ("*".join(f"tan(p_x-p_y*{i})" for i in range(30)), r"too complex: its derivatives grow too large"),
])
def test_expressions_without_finite_real_compiled_derivatives_are_rejected(text, match):
    with pytest.raises(ValueError, match=r"^guidance\.path\.h = .*: " + match):
        ExpressionPath(text)
