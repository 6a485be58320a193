"""Scenario files: the built-in registry, loading, ``--set`` overrides and validation."""

from __future__ import annotations

import copy
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any, Iterable

from .reader import ScenarioError, apply_override, parse_override
from .run import RunScenario, build_loop

__all__ = ["ScenarioError", "RunScenario", "build_loop", "builtin_scenarios", "load_scenario_data", "check_tree",
           "describe_builtins"]


def _builtin_dir():
    return resources.files(__package__) / "builtin"


def builtin_scenarios() -> dict[str, Any]:
    """Name -> resource of every built-in scenario file."""
    out = {}
    for entry in _builtin_dir().iterdir():
        if entry.name.endswith(".toml"):
            out[entry.name[:-5]] = entry
    return dict(sorted(out.items()))


def describe_builtins() -> list[tuple[str, str]]:
    """(name, one-line description) of each built-in scenario."""
    rows = []
    for name, res in builtin_scenarios().items():
        data = tomllib.loads(res.read_text())
        rows.append((name, str(data.get("description", "")).strip().splitlines()[0] if data.get("description") else ""))
    return rows


#: Largest scenario file read (bytes); a scenario is a few kB, a long offset schedule a few hundred.
MAX_FILE_BYTES = 1 << 20
#: Deepest nesting of tables and arrays accepted in a scenario (the built-ins need 4).
MAX_DEPTH = 32
#: TOML integers are 64-bit (toml.io, "Integer"); tomllib accepts any size.
_INT_MAX = 2 ** 63 - 1


def _decode(raw: bytes, source: str) -> str:
    """Scenario bytes as text: UTF-8 without NUL bytes or lone carriage returns, else one line."""
    if raw.startswith((b"\xff\xfe", b"\xfe\xff")):
        raise ScenarioError(f"scenario = {source!r}: UTF-16 text, not UTF-8; TOML files must be UTF-8")
    if b"\x00" in raw:
        raise ScenarioError(f"scenario = {source!r}: a binary file (NUL bytes), not a TOML text file")
    if raw.startswith(b"\xef\xbb\xbf"):
        raw = raw[3:]
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw[:exc.start].count(b"\n") + 1
        raise ScenarioError(f"scenario = {source!r}: not UTF-8 text (byte 0x{raw[exc.start]:02x} at offset "
                            f"{exc.start}, line {line}); TOML files must be UTF-8") from None
    pos = text.replace("\r\n", "\n\n").find("\r")
    if pos >= 0:
        line = text[:pos].count("\n") + 1
        raise ScenarioError(f"scenario = {source!r}: a lone carriage return at line {line}; TOML line ends "
                            "are LF or CRLF")
    return text


def _parse_toml(text: str, where: str) -> dict[str, Any]:
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{where}: not valid TOML ({exc})") from None
    except RecursionError:
        raise ScenarioError(f"{where}: tables or arrays nested too deeply (at most {MAX_DEPTH} levels)") from None


def check_tree(data: Any, where: str = "") -> None:
    """Reject nesting deeper than :data:`MAX_DEPTH` and integers beyond 64 bits, naming the key.

    Iterative, so no input can exhaust the interpreter's stack.
    """
    stack = [(data, where, 0)]
    while stack:
        node, key, depth = stack.pop()
        if isinstance(node, (dict, list)):
            if depth > MAX_DEPTH:
                raise ScenarioError(f"{key or 'scenario'}: tables or arrays nested too deeply "
                                    f"(at most {MAX_DEPTH} levels)")
            items = node.items() if isinstance(node, dict) else enumerate(node)
            for k, v in items:
                sub = (f"{key}[{k}]" if isinstance(node, list) else (f"{key}.{k}" if key else str(k)))
                stack.append((v, sub, depth + 1))
        elif isinstance(node, int) and not isinstance(node, bool) and abs(node) > _INT_MAX:
            digits = len(str(abs(node)))
            raise ScenarioError(f"{key} = <an integer of {digits} digits>: must be an integer within 64 bits "
                                f"(|n| <= {_INT_MAX})")


def _read_file(source: str, builtins: dict[str, Any]) -> str:
    import errno
    path = Path(source)
    try:
        exists = path.is_file()
    except OSError as exc:                       # a name too long, a loop of symlinks, ...
        raise ScenarioError(f"scenario = {source[:80]!r}{'…' if len(source) > 80 else ''}: cannot open "
                            f"({exc.strerror or exc})") from None
    except ValueError:                           # an embedded NUL byte
        raise ScenarioError(f"scenario = {source[:80]!r}: not a valid file name") from None
    if not exists:
        if path.is_dir():
            raise ScenarioError(f"scenario = {source!r}: a directory, not a scenario file")
        import difflib
        hint = difflib.get_close_matches(source, list(builtins), n=1)
        extra = f"; did you mean {hint[0]!r}?" if hint else f"; built-ins: {', '.join(builtins)}"
        raise ScenarioError(f"scenario = {source!r}: no such built-in scenario or file{extra}")
    try:
        with open(path, "rb") as fh:
            raw = fh.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        why = exc.strerror or errno.errorcode.get(exc.errno or 0, str(exc))
        raise ScenarioError(f"scenario = {source!r}: cannot read ({why})") from None
    if len(raw) > MAX_FILE_BYTES:
        raise ScenarioError(f"scenario = {source!r}: larger than {MAX_FILE_BYTES // 1024} KiB; not a scenario file")
    return _decode(raw, source)


def load_scenario_data(source: str, overrides: Iterable[str] = ()) -> tuple[str, dict[str, Any]]:
    """Read a built-in name or a TOML path and apply ``--set`` overrides.

    Returns ``(name, data)``; raises :class:`ScenarioError` for a missing, unreadable, binary,
    non-UTF-8 or oversized file, bad TOML, nesting beyond :data:`MAX_DEPTH`, integers beyond
    64 bits or a malformed override.
    """
    builtins = builtin_scenarios()
    if source in builtins:
        text = builtins[source].read_text()
        name = source
    else:
        text = _read_file(source, builtins)
        name = Path(source).stem
    data = _parse_toml(text, f"scenario = {source!r}")
    check_tree(data)
    data = copy.deepcopy(data)
    for text_ in overrides:
        parts, value = parse_override(text_)
        apply_override(data, parts, value)
    check_tree(data)
    data.setdefault("name", name)
    return name, data
