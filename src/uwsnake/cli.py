"""The ``uwsnake`` command.

Exit status: 0 success, 1 the simulation failed (files hold what was computed), 2 invalid input
(one line on stderr naming the key, the value and what is allowed).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from .scenarios import ScenarioError, describe_builtins, load_scenario_data
from .scenarios.run import RunScenario

__all__ = ["main"]


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2
        self.exit(2, f"uwsnake: error: {message}\n")


def _progress_printer(label: str):
    if not sys.stderr.isatty():
        return None
    state = {"last": -1}

    def show(frac: float) -> None:
        pct = int(100 * min(max(frac, 0.0), 1.0))
        if pct != state["last"]:
            state["last"] = pct
            bar = "#" * (pct // 4)
            sys.stderr.write(f"\r{label} [{bar:<25}] {pct:3d}%")
            if pct >= 100:
                sys.stderr.write("\n")
            sys.stderr.flush()

    return show


def _cmd_scenarios(args) -> int:
    rows = describe_builtins()
    width = max(len(n) for n, _ in rows)
    for name, desc in rows:
        print(f"{name:<{width}}  {desc}")
    return 0


def _cmd_show(args) -> int:
    name, data = load_scenario_data(args.scenario, args.set or [])
    if "study" in data:
        from .studies import resolve_study
        cfg = resolve_study(data).config()
    else:
        cfg = RunScenario.from_dict(data, name=name).config()
    from .io import jsonable
    print(json.dumps(jsonable(cfg), indent=2))
    return 0


def _cmd_run(args) -> int:
    name, data = load_scenario_data(args.scenario, args.set or [])
    out = Path(args.out) if args.out else Path("runs") / name
    if "study" in data:
        from .studies import run_study
        status = run_study(data, out, jobs=args.jobs)
        print(f"{name}: {'ok' if status == 0 else 'failed'}; outputs in {out}/")
        return status
    sc = RunScenario.from_dict(data, name=name)
    for w in sc.warnings:
        print(f"uwsnake: warning: {w}", file=sys.stderr)
    from .runner import execute_run
    outcome = execute_run(sc, out, progress=_progress_printer(name), plots=not args.no_plots)
    if outcome.ok:
        m = outcome.metrics
        print(f"{name}: ok; mean speed {100 * m['mean_speed']:.3f} cm/s over t >= {m['average_from']:g} s; "
              f"outputs in {out}/")
        return 0
    print(f"uwsnake: simulation failed: {outcome.result.message}; partial outputs in {out}/", file=sys.stderr)
    return 1


def _build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="uwsnake", description="Simulate, guide and control underwater snake robots.")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    r = sub.add_parser("run", help="run a scenario (built-in name or TOML file)")
    r.add_argument("scenario")
    r.add_argument("--out", help="output directory (default runs/NAME)")
    r.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override a scenario value, e.g. --set current.velocity=[0.03,-0.04]")
    r.add_argument("--jobs", type=int, default=max(1, min(2, os.cpu_count() or 1)),
                   help="parallel simulations for studies (default: up to 2)")
    r.add_argument("--no-plots", action="store_true", help="skip figures")
    r.set_defaults(func=_cmd_run)
    s = sub.add_parser("scenarios", help="list the built-in scenarios")
    s.set_defaults(func=_cmd_scenarios)
    sh = sub.add_parser("show", help="print a scenario resolved to SI units (JSON)")
    sh.add_argument("scenario")
    sh.add_argument("--set", action="append", metavar="KEY=VALUE")
    sh.set_defaults(func=_cmd_show)
    return p


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit status."""
    parser = _build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "jobs", 1) is not None and getattr(args, "jobs", 1) < 1:
        print(f"uwsnake: error: --jobs = {args.jobs}: must be >= 1", file=sys.stderr)
        return 2
    try:
        return args.func(args)
    except ScenarioError as exc:
        print(f"uwsnake: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("uwsnake: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
