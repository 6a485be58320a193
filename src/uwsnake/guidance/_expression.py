"""The SymPy side of :class:`uwsnake.guidance.implicit.ExpressionPath`: the whitelisted parser of
the text ``h(p)``, SymPy's derivatives, and the straight-line program printed as numba source and
evaluated with NumPy.

Kept apart from :mod:`uwsnake.guidance.implicit` so that SymPy (about 0.4 s to import) is loaded
only when a scenario uses an expression path, not by every command that loads the registry.
"""

from __future__ import annotations

import ast
import functools
import math
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
import sympy as sp
from sympy.printing.precedence import PRECEDENCE
from sympy.printing.str import StrPrinter

from .implicit import (_MAX_FIRST_SIZE, _MAX_INLINE_DEPTH, _MAX_SYNTAX_DEPTH, _MAX_TREE_DEPTH, _MAX_TREE_SIZE,
                       MAX_EXPRESSION_LENGTH)

# ====================================================================================== expression paths
# The whitelisted syntax tree becomes a SymPy expression in the real symbols p_x, p_y
# (numbers folded with float arithmetic as they are read). SymPy differentiates it. The six
# expressions h, h_x, h_y, h_xx, h_xy, h_yy are then linearised into one straight-line program
# (every subexpression used twice, or nested deeper than _MAX_INLINE_DEPTH, becomes a
# temporary) of a few operation kinds; that program is printed as numba source (the compiled
# path functions) and, without generating any code, turned into NumPy closures (the Python
# methods h, gradient, hessian, fields). Both evaluate the same operations in the same order.
_X = sp.Symbol("p_x", real=True)
_Y = sp.Symbol("p_y", real=True)
_VARIABLES = {"p_x": _X, "p_y": _Y}


class _Abs(sp.Function):
    """``abs(u)`` of an expression: derivative ``sign(u)`` (0 at u = 0), second derivative 0.

    SymPy's own ``Abs`` differentiates through ``re``/``im`` when it cannot prove its argument
    real; this one keeps the rule of the former hand-written differentiator.
    """

    nargs = 1

    def fdiff(self, argindex=1):
        return _Sign(self.args[0])


class _Sign(sp.Function):
    """``sign(u)`` (the derivative of :class:`_Abs`); its derivative is taken as 0."""

    nargs = 1

    def fdiff(self, argindex=1):
        return sp.S.Zero


class _Rejected(Exception):
    """Why an expression is not accepted (the caller adds the key and the text)."""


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


_signed_inf = (lambda u: math.copysign(math.inf, u))

#: name -> (SymPy function, float function used to fold a numeric argument)
_FUNCTIONS: dict[str, tuple[Any, Callable[[float], float]]] = {
    "sin": (sp.sin, _safe(math.sin)), "cos": (sp.cos, _safe(math.cos)), "tan": (sp.tan, _safe(math.tan)),
    "exp": (sp.exp, _safe(math.exp)),
    "log": (sp.log, _safe(math.log, domain=lambda u: -math.inf if u == 0.0 else math.nan)),
    "sqrt": (sp.sqrt, _safe(math.sqrt)), "atan": (sp.atan, _safe(math.atan)),
    "sinh": (sp.sinh, _safe(math.sinh, overflow=_signed_inf)), "cosh": (sp.cosh, _safe(math.cosh)),
    "tanh": (sp.tanh, _safe(math.tanh)), "abs": (_Abs, abs),
}
_USER_FUNCTIONS = tuple(_FUNCTIONS)


# ---------------------------------------------------------------- numbers: folded as floats
def _number(value: float) -> sp.Expr:
    """A folded constant as a SymPy number (an Integer when it is a float integer below 2⁵³)."""
    if not math.isfinite(value):
        raise _Rejected(f"a constant part evaluates to {value!r} (a division by zero, an overflow or a "
                        "function outside its domain)")
    if value.is_integer() and abs(value) < 2.0 ** 53:
        return sp.Integer(int(value))
    return sp.Float(value)


def _as_float(e: sp.Expr) -> float | None:
    return float(e) if isinstance(e, sp.Number) else None


def _fold2(a: sp.Expr, b: sp.Expr, op: Callable[[float, float], float], sym: Callable[[Any, Any], Any]) -> sp.Expr:
    fa, fb = _as_float(a), _as_float(b)
    if fa is not None and fb is not None:
        return _number(op(fa, fb))
    return sym(a, b)


def _symbolic_div(a: sp.Expr, b: sp.Expr) -> sp.Expr:
    if b == 0:
        raise _Rejected("a division by zero")
    return a / b


_BINARY_OPS = {
    ast.Add: lambda a, b: _fold2(a, b, lambda x, y: x + y, lambda x, y: x + y),
    ast.Sub: lambda a, b: _fold2(a, b, lambda x, y: x - y, lambda x, y: x - y),
    ast.Mult: lambda a, b: _fold2(a, b, lambda x, y: x * y, lambda x, y: x * y),
    ast.Div: lambda a, b: _fold2(a, b, _safe_div, _symbolic_div),
    ast.Pow: lambda a, b: _fold2(a, b, _safe_pow, lambda x, y: x ** y),
}


# ---------------------------------------------------------------- the safe parser
_ALLOWED = ("only numbers, p_x, p_y, pi, e, + - * / ** and the functions "
            + ", ".join(_USER_FUNCTIONS) + " are allowed")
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
    """Converts a whitelisted :mod:`ast` tree into a SymPy expression (nothing is executed).

    Only the node types below are read; every other node raises :class:`_Rejected`. The
    SymPy expression is built from this module's symbols, numbers and the SymPy functions of
    ``_FUNCTIONS``: no name or text of the expression reaches SymPy or the generated code.
    """

    def forbidden(self, found: str) -> _Rejected:
        return _Rejected(f"{_ALLOWED} (found {found})")

    def convert(self, node: ast.AST, depth: int = 0) -> sp.Expr:
        if depth > _MAX_SYNTAX_DEPTH:
            raise _Rejected(f"nested too deeply (more than {_MAX_SYNTAX_DEPTH} levels)")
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
                    raise _Rejected("a number is too large") from None
                return _number(value)
            raise self.forbidden(f"constant {type(v).__name__}")   # pragma: no cover - no other literals
        if isinstance(node, ast.Name):
            if node.id in _VARIABLES:
                return _VARIABLES[node.id]
            if node.id == "pi":
                return _number(math.pi)
            if node.id == "e":
                return _number(math.e)
            raise self.forbidden(f"name {node.id!r}")
        if isinstance(node, ast.UnaryOp):
            if isinstance(node.op, ast.UAdd):
                return self.convert(node.operand, depth + 1)
            if isinstance(node.op, ast.USub):
                a = self.convert(node.operand, depth + 1)
                fa = _as_float(a)
                return _number(-fa) if fa is not None else -a
            raise self.forbidden(f"operator {_OPERATOR_TEXT.get(type(node.op), type(node.op).__name__)!r}")
        if isinstance(node, ast.BinOp):
            make = _BINARY_OPS.get(type(node.op))
            if make is None:
                raise self.forbidden(f"operator {_OPERATOR_TEXT.get(type(node.op), type(node.op).__name__)!r}")
            return make(self.convert(node.left, depth + 1), self.convert(node.right, depth + 1))
        if isinstance(node, ast.Call):
            return self.call(node, depth)
        if isinstance(node, ast.Attribute):
            raise self.forbidden(f"attribute access '.{node.attr}'")
        raise self.forbidden(_NODE_TEXT.get(type(node), type(node).__name__))

    def call(self, node: ast.Call, depth: int) -> sp.Expr:
        if not isinstance(node.func, ast.Name):
            try:
                what = ast.unparse(node.func)
            except Exception:  # pragma: no cover - unparse handles every parsed tree
                what = type(node.func).__name__
            raise self.forbidden(f"call of {what[:40]!r}")
        name = node.func.id
        if name not in _FUNCTIONS:
            raise self.forbidden(f"call of {name!r}")
        for kw in node.keywords:
            if kw.arg is None:
                raise _Rejected(f"{name}() takes one positional argument (found '**' unpacking)")
            raise _Rejected(f"{name}() takes one positional argument (found keyword argument {kw.arg!r})")
        for arg in node.args:
            if isinstance(arg, ast.Starred):
                raise _Rejected(f"{name}() takes one positional argument (found '*' unpacking)")
        if len(node.args) != 1:
            raise _Rejected(f"{name}() takes exactly one argument (found {len(node.args)})")
        u = self.convert(node.args[0], depth + 1)
        sym_fn, float_fn = _FUNCTIONS[name]
        fu = _as_float(u)
        if fu is not None:
            return _number(float(float_fn(fu)))
        return sym_fn(u)


def _size_and_depth(roots) -> tuple[int, int]:
    """Tree size (shared subtrees counted every time they occur) and depth, in time linear in the DAG."""
    memo: dict[Any, tuple[int, int]] = {}

    def visit(n) -> tuple[int, int]:
        got = memo.get(n)
        if got is None:
            parts = [visit(c) for c in n.args]
            got = (1 + sum(s for s, _ in parts), 1 + max((d for _, d in parts), default=0))
            memo[n] = got
        return got

    size = depth = 0
    for r in roots:
        s, d = visit(r)
        size, depth = size + s, max(depth, d)
    return size, depth


def _derivative_size_estimate(root) -> int:
    """Size of ∂h/∂p (shared subtrees counted each time) if the sum, product and chain rules were
    applied without simplification: a bound on the work SymPy's ``diff`` will do, in time linear
    in the DAG of h (so that hostile expressions are rejected before SymPy starts)."""
    memo: dict[Any, tuple[int, int]] = {}

    def visit(e) -> tuple[int, int]:                 # (size of e, size of its derivative)
        got = memo.get(e)
        if got is not None:
            return got
        if not e.args:
            got = (1, 1)
        else:
            parts = [visit(a) for a in e.args]
            s = 1 + sum(p[0] for p in parts)
            if isinstance(e, sp.Add):
                d = 1 + sum(p[1] for p in parts)
            elif isinstance(e, sp.Mul):                   # Σ_i a_1 ... a_i' ... a_n
                d = 1 + sum(p[1] + s - p[0] for p in parts)
            elif isinstance(e, sp.Pow):                   # a^b (b' log a + b a'/a)
                (sa, da), (sb, db) = parts
                d = s + da + db + 2 * sa + sb + 6
            else:                                         # f'(u) u', f'(u) about as large as f(u)
                d = parts[0][1] + s + 4
            got = (s, d)
        memo[e] = got
        return got

    return visit(root)[1]


# ---------------------------------------------------------------- the straight-line program
# Operations (tuples): ("const", v) ("var", i) ("tmp", i) ("add", [ops]) ("mul", [num], [den])
# ("neg", op) ("pow", base, exponent) ("sqrt", op) ("rsqrt", op) ("inv", op) ("call", name, op).
# "var" 0 is p_x, 1 is p_y.
_CALLS = {sp.sin: "sin", sp.cos: "cos", sp.tan: "tan", sp.exp: "exp", sp.log: "log", sp.atan: "atan",
          sp.sinh: "sinh", sp.cosh: "cosh", sp.tanh: "tanh", _Abs: "abs", sp.Abs: "abs", _Sign: "sign",
          sp.sign: "sign"}
_CODE_CALLS = {"sin": "math.sin", "cos": "math.cos", "tan": "math.tan", "exp": "math.exp", "log": "math.log",
               "atan": "math.atan", "sinh": "math.sinh", "cosh": "math.cosh", "tanh": "math.tanh", "abs": "abs",
               "sign": "np.sign"}
_NUMPY_CALLS = {"sin": np.sin, "cos": np.cos, "tan": np.tan, "exp": np.exp, "log": np.log, "atan": np.arctan,
                "sinh": np.sinh, "cosh": np.cosh, "tanh": np.tanh, "abs": np.abs, "sign": np.sign}


def _const(e) -> tuple:
    try:
        v = float(e)
    except (OverflowError, TypeError, ValueError):
        v = math.nan
    if not math.isfinite(v):
        raise _Rejected(f"h or its derivatives are not finite real functions (found the constant {sp.sstr(e)[:30]})")
    return ("const", v)


@dataclass(frozen=True)
class _Program:
    """``temps[i]`` is evaluated (in order) into temporary i; ``outputs`` are the results."""

    temps: tuple
    outputs: tuple


def _linearise(roots) -> _Program:
    count: dict[Any, int] = {}
    order: list = []

    def visit(e) -> None:
        if not e.args:
            return
        c = count.get(e)
        if c is not None:
            count[e] = c + 1
            return
        count[e] = 1
        for a in e.args:
            visit(a)
        order.append(e)

    for r in roots:
        visit(r)
    temps: dict[Any, int] = {}
    inline_depth: dict[Any, int] = {}
    for e in order:                                   # post-order: children first
        d = 1 + max((inline_depth.get(a, 0) for a in e.args if a not in temps), default=0)
        if count[e] > 1 or d > _MAX_INLINE_DEPTH:
            temps[e] = len(temps)
            d = 0
        inline_depth[e] = d

    def lower(e, top: bool = False) -> tuple:
        if not top and e in temps:
            return ("tmp", temps[e])
        if e == _X:
            return ("var", 0)
        if e == _Y:
            return ("var", 1)
        if isinstance(e, sp.Number) or e is sp.pi or e is sp.E:
            return _const(e)
        if isinstance(e, sp.Add):
            return ("add", [lower(a) for a in e.args])
        if isinstance(e, sp.Mul):
            num, den, negate = [], [], False
            for a in e.args:
                if isinstance(a, sp.Number):
                    if a == -1:
                        negate = not negate
                        continue
                    if a == 1:
                        continue
                if isinstance(a, sp.Pow) and a.exp == -1 and a not in temps:
                    den.append(lower(a.base))
                else:
                    num.append(lower(a))
            op = ("mul", num or [("const", 1.0)], den)
            return ("neg", op) if negate else op
        if isinstance(e, sp.Pow):
            b, x = e.args
            if x == sp.S.Half:
                return ("sqrt", lower(b))
            if x == -sp.S.Half:
                return ("rsqrt", lower(b))
            if x == -1:
                return ("inv", lower(b))
            return ("pow", lower(b), lower(x))
        name = _CALLS.get(e.func)
        if name is not None and len(e.args) == 1:
            return ("call", name, lower(e.args[0]))
        if isinstance(e, sp.Symbol):                                  # pragma: no cover - only p_x, p_y exist
            raise _Rejected("cannot be compiled (found an unknown symbol)")
        raise _Rejected(f"h or its derivatives are not finite real functions (found {type(e).__name__})")

    return _Program(tuple(lower(e, top=True) for e in temps), tuple(lower(r) for r in roots))


# ---------------------------------------------------------------- printing the program as numba source
_CODE_VARS = ("p_x", "p_y")


def _code(op: tuple) -> str:
    kind = op[0]
    if kind == "const":
        text = repr(op[1])
        return f"({text})" if op[1] < 0 or text.startswith("-") else text
    if kind == "var":
        return _CODE_VARS[op[1]]
    if kind == "tmp":
        return f"_c{op[1]}"
    if kind == "add":
        return "(" + " + ".join(_code(a) for a in op[1]) + ")"
    if kind == "mul":
        num = " * ".join(_code(a) for a in op[1])
        if not op[2]:
            return f"({num})"
        return f"(({num}) / ({' * '.join(_code(a) for a in op[2])}))"
    if kind == "neg":
        return f"(-{_code(op[1])})"
    if kind == "pow":
        return f"({_code(op[1])} ** {_code(op[2])})"
    if kind == "sqrt":
        return f"math.sqrt({_code(op[1])})"
    if kind == "rsqrt":
        return f"(1.0 / math.sqrt({_code(op[1])}))"
    if kind == "inv":
        return f"(1.0 / {_code(op[1])})"
    if kind == "call":
        return f"{_CODE_CALLS[op[1]]}({_code(op[2])})"
    raise AssertionError(op)                                          # pragma: no cover


def _code_body(prog: _Program) -> list[str]:
    return [f"    _c{i} = {_code(t)}" for i, t in enumerate(prog.temps)]


_SOURCE_HEADER = '''"""Generated by uwsnake.guidance.implicit: h(p), its gradient and Hessian (see ExpressionPath)."""

import math

import numpy as np

from uwsnake.sim.kernel import njit
'''


def _kernel_source(h_prog: _Program, all_prog: _Program) -> str:
    lines = [_SOURCE_HEADER, "", "@njit", "def path_h(p_x, p_y, prm):  # pragma: no cover - compiled",
             '    """h(p); prm is unused (the expression has no parameters)."""']
    lines += _code_body(h_prog)
    lines += [f"    return {_code(h_prog.outputs[0])}", "", "", "@njit",
              "def path_fields(p_x, p_y, prm, out):  # pragma: no cover - compiled",
              '    """out = [h, h_x, h_y, h_xx, h_xy, h_yy] at p."""']
    lines += _code_body(all_prog)
    lines += [f"    out[{i}] = {_code(o)}" for i, o in enumerate(all_prog.outputs)]
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------- the same program as NumPy closures
def _closure(op: tuple) -> Callable[[list], Any]:
    kind = op[0]
    if kind == "const":
        v = op[1]
        return lambda env: v
    if kind == "var" or kind == "tmp":
        i = op[1] if kind == "var" else 2 + op[1]
        return lambda env: env[i]
    if kind == "add":
        first, rest = _closure(op[1][0]), [_closure(a) for a in op[1][1:]]

        def add(env):
            r = first(env)
            for f in rest:
                r = r + f(env)
            return r
        return add
    if kind == "mul":
        nfirst, nrest = _closure(op[1][0]), [_closure(a) for a in op[1][1:]]
        dens = [_closure(a) for a in op[2]]

        def mul(env):
            r = nfirst(env)
            for f in nrest:
                r = r * f(env)
            if dens:
                d = dens[0](env)
                for f in dens[1:]:
                    d = d * f(env)
                r = r / d
            return r
        return mul
    if kind == "neg":
        a = _closure(op[1])
        return lambda env: -a(env)
    if kind == "pow":
        b, x = _closure(op[1]), _closure(op[2])
        return lambda env: np.power(b(env), x(env))
    if kind == "sqrt":
        a = _closure(op[1])
        return lambda env: np.sqrt(a(env))
    if kind == "rsqrt":
        a = _closure(op[1])
        return lambda env: 1.0 / np.sqrt(a(env))
    if kind == "inv":
        a = _closure(op[1])
        return lambda env: 1.0 / a(env)
    if kind == "call":
        fn, a = _NUMPY_CALLS[op[1]], _closure(op[2])
        return lambda env: fn(a(env))
    raise AssertionError(op)                                          # pragma: no cover


def _evaluator(prog: _Program) -> Callable[[np.ndarray, np.ndarray], list]:
    """``f(x, y) -> [outputs]`` on float64 arrays (constants come back as floats; nothing raises)."""
    temps = [_closure(t) for t in prog.temps]
    outs = [_closure(o) for o in prog.outputs]

    def evaluate(x: np.ndarray, y: np.ndarray) -> list:
        env = [x, y]
        with np.errstate(all="ignore"):
            for t in temps:
                env.append(t(env))
            return [o(env) for o in outs]
    return evaluate


# ---------------------------------------------------------------- text of derivatives
class _TextPrinter(StrPrinter):
    """SymPy's text printer with numbers as floats (``0.5*p_y``) and the names of the whitelist."""

    @staticmethod
    def _num(v: float) -> str:
        if math.isfinite(v) and v.is_integer() and abs(v) < 1e16:
            return str(int(v))
        return repr(v)

    def _print_Float(self, expr):
        return self._num(float(expr))

    def _print_Rational(self, expr):
        return self._num(float(expr))

    def _print_Exp1(self, expr):
        return "e"

    def _print_Pi(self, expr):
        return "pi"

    def _print_Mul(self, expr):
        c, rest = expr.as_coeff_Mul()
        if isinstance(c, sp.Rational) and not isinstance(c, sp.Integer) and rest != 1:
            sign = "-" if c < 0 else ""
            return f"{sign}{self._num(float(abs(c)))}*{self.parenthesize(rest, PRECEDENCE['Mul'])}"
        return super()._print_Mul(expr)

    def _print__Abs(self, expr):
        return f"abs({self._print(expr.args[0])})"

    def _print__Sign(self, expr):
        return f"sign({self._print(expr.args[0])})"


_TEXT = _TextPrinter()


# ---------------------------------------------------------------- parse, differentiate, generate
@dataclass(frozen=True, eq=False)
class _Derived:
    h: sp.Expr
    hx: sp.Expr
    hy: sp.Expr
    hxx: sp.Expr
    hxy: sp.Expr
    hyy: sp.Expr
    source: str
    eval_h: Callable
    eval_all: Callable


def _no_delta(e: sp.Expr) -> sp.Expr:
    """SymPy's own Abs/sign (from e.g. sqrt(p_x**2)) differentiate to DiracDelta; use 0 as for abs."""
    if e.has(sp.DiracDelta):
        e = e.replace(lambda a: isinstance(a, sp.DiracDelta), lambda a: sp.S.Zero)
    return e


@functools.lru_cache(maxsize=256)
def _derive(text: str) -> _Derived:
    """Parse ``text`` safely, differentiate it with SymPy, build its programs; :class:`_Rejected` if not allowed."""
    if not text.strip():
        raise _Rejected("must be a non-empty expression in p_x and p_y")
    try:
        tree = ast.parse(text.strip(), mode="eval")      # parsing only: builds a syntax tree, runs nothing
    except SyntaxError as exc:
        raise _Rejected(f"not a valid expression ({exc.msg})") from None
    except (ValueError, MemoryError, RecursionError) as exc:
        raise _Rejected(f"not a valid expression ({type(exc).__name__})") from None
    try:
        h = _Parser().convert(tree.body)
        h = h.replace(sp.Abs, _Abs).replace(sp.sign, _Sign)    # SymPy may write sqrt(u**2) as Abs(u)
        if not (h.free_symbols & {_X, _Y}):
            raise _Rejected("must depend on p_x or p_y")
        if 2 * _derivative_size_estimate(h) > _MAX_FIRST_SIZE:
            raise _Rejected("too complex: its derivatives grow too large")
        hx, hy = h.diff(_X), h.diff(_Y)
        if _size_and_depth([h, hx, hy])[0] > _MAX_FIRST_SIZE:
            raise _Rejected("too complex: its derivatives grow too large")
        hxx, hxy, hyy = (_no_delta(e) for e in (hx.diff(_X), hx.diff(_Y), hy.diff(_Y)))
        hx, hy = _no_delta(hx), _no_delta(hy)
        exprs = (h, hx, hy, hxx, hxy, hyy)
        size, depth = _size_and_depth(exprs)
        if depth > _MAX_TREE_DEPTH or size > _MAX_TREE_SIZE:
            raise _Rejected("too complex: its derivatives grow too large")
        h_prog, all_prog = _linearise([h]), _linearise(list(exprs))
    except RecursionError:
        raise _Rejected("too complex (nested too deeply)") from None
    return _Derived(*exprs, source=_kernel_source(h_prog, all_prog), eval_h=_evaluator(h_prog),
                    eval_all=_evaluator(all_prog))


# SymPy imports some of its modules on first use (for instance inside exp() and diff()). Deriving
# one expression that uses every function here, at import, does those imports now, so that
# building and evaluating an ExpressionPath later runs no import (and no exec of module code).
_derive("sin(p_x)*cos(p_y) + tan(p_x*p_y) + exp(-p_x**2) + log(2 + p_y) + sqrt(1 + p_x**2) + atan(p_y)"
        " + sinh(p_x)*cosh(p_y) + tanh(p_x/p_y) + abs(p_x - p_y) + (2 + p_x)**p_y + sqrt(p_y**2)")


def _compile_expression(text: Any, key: str) -> _Derived:
    """:func:`_derive` with the checks of the text; ValueError (one line, naming ``key``) if not allowed."""
    if not isinstance(text, str):
        raise ValueError(f"{key} = {text!r}: must be a string (an expression in p_x and p_y)")
    if len(text) > MAX_EXPRESSION_LENGTH:
        raise ValueError(f"{key} = {_show(text)}: must be at most {MAX_EXPRESSION_LENGTH} characters "
                         f"(found {len(text)})")
    try:
        return _derive(text)
    except _Rejected as exc:
        raise ValueError(f"{key} = {_show(text)}: {exc}") from None
