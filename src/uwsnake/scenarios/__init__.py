"""Scenario files: the built-in registry, loading, ``--set`` overrides and validation."""

from __future__ import annotations

import copy
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any, Iterable

from .reader import ScenarioError, apply_override, parse_override
from .run import RunScenario, build_loop

__all__ = ["ScenarioError", "RunScenario", "build_loop", "builtin_scenarios", "load_scenario_data",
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


def load_scenario_data(source: str, overrides: Iterable[str] = ()) -> tuple[str, dict[str, Any]]:
    """Read a built-in name or a TOML path and apply ``--set`` overrides.

    Returns ``(name, data)``; raises :class:`ScenarioError` for a missing file, bad TOML or a
    malformed override.
    """
    builtins = builtin_scenarios()
    if source in builtins:
        text = builtins[source].read_text()
        name = source
    else:
        path = Path(source)
        if not path.is_file():
            import difflib
            hint = difflib.get_close_matches(source, list(builtins), n=1)
            extra = f"; did you mean {hint[0]!r}?" if hint else f"; built-ins: {', '.join(builtins)}"
            raise ScenarioError(f"scenario = {source!r}: no such built-in scenario or file{extra}")
        try:
            text = path.read_text()
        except OSError as exc:
            raise ScenarioError(f"scenario = {source!r}: cannot read ({exc.strerror})") from None
        name = path.stem
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"scenario = {source!r}: not valid TOML ({exc})") from None
    data = copy.deepcopy(data)
    for text_ in overrides:
        parts, value = parse_override(text_)
        apply_override(data, parts, value)
    data.setdefault("name", name)
    return name, data
