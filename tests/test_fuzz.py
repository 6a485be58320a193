"""Property-based fuzzing of the scenario boundary (issue 15): malformed scenario tables and
``--set`` overrides always end in exit 2 with one line that names the key, never a traceback,
and no path expression executes code.

The bounded profile (derandomized, 100-200 examples per family, 1,050 in all) runs in CI in well
under a minute; ``make fuzz`` runs many more examples (``UWSNAKE_FUZZ_EXAMPLES``, random seeds).
Three families are malformed by construction and must all end in exit 2 (wrong types 200,
unknown keys 150, binary and non-UTF-8 files 150: the 500 cases of issue 15's "What must hold");
the others (out-of-range numbers, broken syntax, path expressions, ``--set`` strings) may
generate a valid input, so they assert exit 0 or 2, one line and no traceback. No case runs a
simulation (``uwsnake show`` validates only), so none can take long.
"""

from __future__ import annotations

import atexit
import copy
import io
import math
import os
import re
import shutil
import tempfile
import tomllib
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, assume, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from uwsnake.cli import main  # noqa: E402
from uwsnake.scenarios import builtin_scenarios  # noqa: E402

_EXAMPLES = int(os.environ.get("UWSNAKE_FUZZ_EXAMPLES", "0"))


def fuzz(n: int):
    """``n`` derandomized examples in CI; ``UWSNAKE_FUZZ_EXAMPLES`` random ones under ``make fuzz``."""
    return settings(max_examples=_EXAMPLES or n, deadline=None, derandomize=not _EXAMPLES, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                           HealthCheck.filter_too_much])


_WORK = Path(tempfile.mkdtemp(prefix="uwsnake-fuzz-"))
atexit.register(shutil.rmtree, _WORK, True)
SENTINEL = _WORK / "code-was-executed"

_RUNS = {name: tomllib.loads(res.read_text()) for name, res in builtin_scenarios().items()}
_RUNS = {name: data for name, data in _RUNS.items() if "study" not in data}
_TEXTS = {name: builtin_scenarios()[name].read_text() for name in _RUNS}


def _leaves(node, path=()):
    """(path, value) of every scalar, vector or inline table; arrays of tables are entered."""
    if isinstance(node, dict) and not (path and path[-1] == "path"):
        for k, v in node.items():
            yield from _leaves(v, path + (k,))
    elif isinstance(node, list) and node and all(isinstance(e, dict) for e in node):
        for i, e in enumerate(node):
            yield from _leaves(e, path + (i,))
    else:
        yield path, node


_LEAVES = [(name, path, value) for name, data in _RUNS.items() for path, value in _leaves(data)]
_TABLES = sorted({(name, path[:-1]) for name, path, _ in _LEAVES if path[:-1] and isinstance(path[-2], str)})


def _dotted(path) -> str:
    out = ""
    for p in path:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else p)
    return out


# ------------------------------------------------------------------ writing TOML for the file route
def _tstr(s: str) -> str:
    """A TOML basic string (json.dumps would write surrogate pairs, which TOML forbids)."""
    out = []
    for ch in s:
        if ch in "\"\\":
            out.append("\\" + ch)
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def _toml(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "nan" if v != v else ("inf" if v == math.inf else "-inf" if v == -math.inf else repr(v))
    if isinstance(v, str):
        return _tstr(v)
    if isinstance(v, list):
        return "[" + ", ".join(_toml(e) for e in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_tstr(str(k))} = {_toml(e)}" for k, e in v.items()) + "}"
    raise TypeError(type(v))


def _toml_doc(data: dict) -> str:
    return "\n".join(f"{_tstr(k)} = {_toml(v)}" for k, v in data.items()) + "\n"


def _write(content: bytes | str) -> str:
    path = _WORK / "case.toml"
    path.write_bytes(content if isinstance(content, bytes) else content.encode())
    return str(path)


# ------------------------------------------------------------------ running the CLI in process
def _cli(argv) -> tuple[int, list[str]]:
    err, out = io.StringIO(), io.StringIO()
    try:
        with redirect_stderr(err), redirect_stdout(out):
            code = main(argv)
    except SystemExit as exc:                                  # argparse's own errors
        code = exc.code
    return code, [ln for ln in err.getvalue().splitlines() if ln.strip()]


def _check_clean(code, lines, argv):
    assert code in (0, 2), (code, lines, argv)
    assert not any("Traceback" in ln for ln in lines), lines
    if code == 2:
        assert len(lines) == 1, lines
        assert lines[0].startswith("uwsnake: error: "), lines
    assert not SENTINEL.exists(), f"code was executed by {argv}"


def _rejected(argv, *needles):
    code, lines = _cli(argv)
    _check_clean(code, lines, argv)
    assert code == 2, (argv, lines)
    for n in needles:
        assert n in lines[0], (n, lines[0])
    return lines[0]


def _replace(data, path, value):
    data = copy.deepcopy(data)
    node = data
    for p in path[:-1]:
        node = node[p]
    node[path[-1]] = value
    return data


# ------------------------------------------------------------------ strategies
_text = st.text(st.characters(blacklist_categories=("Cs",)), max_size=12)
_number = st.one_of(st.integers(-10, 10**6), st.floats(allow_nan=False, allow_infinity=False, width=64))
_wrong = {
    "number": st.one_of(_text, st.booleans(), st.lists(st.integers(0, 9), max_size=3),
                        st.dictionaries(st.sampled_from(["a", "kind"]), st.integers(0, 9), max_size=2)),
    "str": st.one_of(_number, st.booleans(), st.lists(_text, max_size=2),
                     st.dictionaries(st.sampled_from(["a", "b"]), st.integers(0, 9), max_size=2)),
    "bool": st.one_of(_number, _text, st.lists(st.booleans(), max_size=2)),
    "list": st.one_of(_text, _number, st.booleans(), st.dictionaries(st.sampled_from(["x", "y"]), _number,
                                                                      max_size=2)),
    "dict": st.one_of(_text, _number, st.booleans(), st.lists(_number, max_size=2)),
}


def _kind(v) -> str:
    if isinstance(v, bool):
        return "bool"
    if isinstance(v, (int, float)):
        return "number"
    return {str: "str", list: "list", dict: "dict"}[type(v)]


@st.composite
def wrong_type_cases(draw):
    name, path, value = draw(st.sampled_from(_LEAVES))
    bad = draw(_wrong[_kind(value)])
    return name, path, bad


# ------------------------------------------------------------------ the properties
@fuzz(200)
@given(case=wrong_type_cases(), route=st.sampled_from(["file", "set"]))
def test_wrong_type_for_any_key(case, route):
    name, path, bad = case
    if route == "set" and not any(isinstance(p, int) for p in path):
        argv = ["show", name, "--set", f"{_dotted(path)}={_toml(bad)}"]
    else:
        argv = ["show", _write(_toml_doc(_replace(_RUNS[name], path, bad)))]
    _rejected(argv, _dotted(path))


_EXTREME = st.sampled_from([-1e300, 1e300, math.nan, math.inf, -math.inf, -1.0, 0.0, -0.0, 1e-300, 5e-324,
                            2 ** 63 - 1, -(2 ** 63), 10 ** 6, -7])


@fuzz(150)
@given(case=st.sampled_from([c for c in _LEAVES if _kind(c[2]) == "number"]), value=_EXTREME)
def test_out_of_range_numbers(case, value):
    name, path, _ = case
    argv = ["show", _write(_toml_doc(_replace(_RUNS[name], path, value)))]
    code, lines = _cli(argv)
    _check_clean(code, lines, argv)
    if code == 2:                                   # named: the key itself or a key it is bounded by
        assert re.search(r"uwsnake: error: [a-z_]+[a-z_0-9.\[\]]*", lines[0]), lines


_NEW_KEY = st.from_regex(r"[a-z][a-z0-9_]{0,10}", fullmatch=True)


@fuzz(150)
@given(table=st.sampled_from(_TABLES + [(n, ()) for n in _RUNS]), key=_NEW_KEY, value=_number)
def test_unknown_keys(table, key, value):
    name, tpath = table
    node = _RUNS[name]
    for p in tpath:
        node = node[p]
    assume(key not in node and key not in ("guidance", "control", "observer", "hardware", "study")
           and not (tpath == () and key in ("robot", "current", "gait", "joint_control", "initial", "solver",
                                               "fluid", "metrics", "name", "description", "model",
                                               "duration", "output_step")))
    data = _replace(_RUNS[name], tpath + (key,), value)
    _rejected(["show", _write(_toml_doc(data))], key)


@fuzz(100)
@given(name=st.sampled_from(sorted(_TEXTS)), cut=st.integers(0, 4000), length=st.integers(0, 40),
       insert=st.text(alphabet="[]{}=\"'.,#\n\r\t \\0123456789aeinrstx_-+", max_size=8))
def test_broken_syntax(name, cut, length, insert):
    text = _TEXTS[name]
    cut = min(cut, len(text))
    argv = ["show", _write(text[:cut] + insert + text[cut + length:])]
    code, lines = _cli(argv)
    _check_clean(code, lines, argv)


@fuzz(150)
@given(name=st.sampled_from(sorted(_TEXTS)), junk=st.binary(min_size=1, max_size=64), at=st.integers(0, 4000),
       encoding=st.sampled_from(["bytes", "utf-16", "utf-32", "latin-1", "nul"]))
def test_binary_and_non_utf8_files(name, junk, at, encoding):
    text = _TEXTS[name] + "# naïve café\n"
    if encoding == "bytes":
        raw = text.encode()
        at = min(at, len(raw))
        raw = raw[:at] + b"\xff" + junk + raw[at:]
    elif encoding == "nul":
        raw = junk + b"\x00" + text.encode()
    else:
        raw = text.encode(encoding)
    _rejected(["show", _write(raw)], "scenario = ")


_TOKENS = ["p_x", "p_y", "pi", "e", "1", "2.5", "1e308", "0", "+", "-", "*", "/", "**", "(", ")", ",", ".",
           "sin", "cos", "exp", "log", "sqrt", "atan", "__import__", "'os'", "system", "__class__", "__bases__",
           "__subclasses__", "()", "[0]", "lambda", ":", "eval", "exec", "open", "getattr", "globals", "os",
           "Symbol", "I", "oo", "zoo", "nan", "if", "else", "[", "]", "{", "}", ";", "%", "//", "<", "==", "~",
           "\\", "\n", "é"]
_HOSTILE = [f"__import__('os').system('touch {SENTINEL}')", f"open('{SENTINEL}', 'w')",
            f"eval(\"open('{SENTINEL}','w')\")", "().__class__.__bases__[0].__subclasses__()",
            f"p_x + __import__('pathlib').Path('{SENTINEL}').touch()", f"exec(\"open('{SENTINEL}','w')\")"]


@fuzz(150)
@given(h=st.one_of(st.lists(st.sampled_from(_TOKENS), min_size=1, max_size=12).map(" ".join),
                   st.sampled_from(_HOSTILE), _text),
       kind=st.sampled_from(["implicit"]))
def test_hostile_path_expressions(h, kind):
    value = "{kind = \"%s\", h = %s}" % (kind, _tstr(h))
    argv = ["show", "vhc-circle", "--set", f"guidance.path={value}"]
    code, lines = _cli(argv)
    _check_clean(code, lines, argv)
    if code == 2:
        assert "guidance.path" in lines[0], lines
    if any(bad in h for bad in ("__", "open", "eval", "exec", "lambda", "system", "getattr", "globals")):
        assert code == 2, (h, lines)


_KEY = st.one_of(st.sampled_from(sorted({_dotted(p) for _, p, _ in _LEAVES if not any(isinstance(q, int) for q in p)})),
                 st.from_regex(r"[a-z_.\[\]0-9 -]{0,20}", fullmatch=True), _text)
_VALUE = st.one_of(_text, st.sampled_from(["[", "{", "]", "\"", "'''", "1e999", "nan", "-inf", "[1,", "{a=",
                                           "0x10", "1_000", "true", "1979-05-27", "[[]]", "{}", "[" * 50,
                                           "[" * 3000 + "]" * 3000]))


@fuzz(150)
@given(name=st.sampled_from(sorted(_RUNS)), overrides=st.lists(st.tuples(_KEY, _VALUE), min_size=1, max_size=3),
       equals=st.booleans())
def test_set_overrides(name, overrides, equals):
    argv = ["show", name]
    for key, value in overrides:
        argv += ["--set", f"{key}={value}" if equals else f"{key}{value}"]
    code, lines = _cli(argv)
    _check_clean(code, lines, argv)
