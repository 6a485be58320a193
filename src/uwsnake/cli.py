"""The ``uwsnake`` command.

Exit status: 0 success, 1 the simulation failed (files hold what was computed), 2 invalid input
(one line on stderr naming the key, the value and what is allowed).
"""

from __future__ import annotations

import argparse
import json
import math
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
    outcome = execute_run(sc, out, progress=_progress_printer(name), plots=not args.no_plots, animation=args.animate)
    if outcome.ok:
        m = outcome.metrics
        print(f"{name}: ok; mean speed {100 * m['mean_speed']:.3f} cm/s over t >= {m['average_from']:g} s; "
              f"outputs in {out}/")
        return 0
    print(f"uwsnake: simulation failed: {outcome.result.message}; partial outputs in {out}/", file=sys.stderr)
    return 1


def _cmd_analyze(args) -> int:
    name, data = load_scenario_data(args.scenario, args.set or [])
    if "study" in data:
        raise ScenarioError(f"scenario = {args.scenario!r}: analyze needs a single-run scenario, not a study")
    sc = RunScenario.from_dict(data, name=name)
    from .analysis.report import analyze_scenario
    from .io import jsonable
    rep = analyze_scenario(sc)
    if args.json:
        print(json.dumps(jsonable(rep)))
        return 0
    g = rep["gait"]
    print(f"{name}: averaging analysis of the control-oriented model (thesis Section 2.5)")
    print(f"  gait            alpha = {100 * g['amplitude']:.3f} cm, omega = {math.degrees(g['frequency']):.4g} deg/s, "
          f"delta = {math.degrees(g['phase_shift']):.4g} deg, phi0 = {100 * g['offset']:.3f} cm")
    print(f"  k_delta (2.64)  {rep['k_delta']:.6g}")
    print(f"  eigenvalues     {', '.join(f'{e:.5g}' for e in rep['eigenvalues'])} 1/s (2.59)")
    print(f"  phi0 bound      |phi0| < {100 * rep['phi0_bound']:.4g} cm (2.60): "
          f"{'satisfied' if rep['stable'] else 'VIOLATED'}")
    ss = rep["steady_state"]
    if ss is None:
        print(f"  {rep['message']}")
    else:
        print(f"  steady state    v_t = {100 * ss['v_t']:.4g} cm/s, v_n = {100 * ss['v_n']:.4g} cm/s, "
              f"v_theta = {math.degrees(ss['v_theta']):.4g} deg/s (2.61)")
        print(f"  relative        v_t,rel = {100 * ss['v_t_rel']:.4g} cm/s, v_n,rel = {100 * ss['v_n_rel']:.4g} cm/s")
        print(f"  headway         makes headway against a head-on current below "
              f"{100 * rep['max_headway_current']:.4g} cm/s (2.63)")
    print(f"  best delta      {math.degrees(rep['optimal_phase_shift']):.4g} deg (k_delta = "
          f"{rep['k_delta_optimal']:.5g}, v_t,rel = {100 * rep['v_t_rel_at_optimal_phase_shift']:.4g} cm/s)")
    return 0


def _cmd_gait_map(args) -> int:
    from .analysis.gait_map import parse_axis, run_gait_map
    x = parse_axis(args.x, "--x")
    y = parse_axis(args.y, "--y")
    name, data = load_scenario_data(args.scenario, args.set or [])
    if "study" in data:
        raise ScenarioError(f"scenario = {args.scenario!r}: gait-map needs a single-run scenario, not a study")
    out = Path(args.out) if args.out else Path("runs") / f"{name}-gait-map"
    status = run_gait_map(data, name, x, y, out, simulate=args.simulate, jobs=args.jobs)
    print(f"{name}: gait map {'ok' if status == 0 else 'with failed simulations'}; outputs in {out}/")
    return status


def _cmd_check_ilos(args) -> int:
    name, data = load_scenario_data(args.scenario, args.set or [])
    if "study" in data:
        raise ScenarioError(f"scenario = {args.scenario!r}: check-ilos needs a single-run scenario, not a study")
    from .analysis.ilos_check import check_ilos
    from .io import jsonable
    rep = check_ilos(RunScenario.from_dict(data, name=name))
    if args.json:
        print(json.dumps(jsonable(rep)))
        return 0
    print(f"{name}: Theorem 3.1 (integral LOS) with V_min = {100 * rep['v_min']:.4g} cm/s, V_max = "
          f"{100 * rep['v_max']:.4g} cm/s ({rep['speed_source']}), V_c,max = {100 * rep['v_c_max']:.4g} cm/s")
    print(f"  (3.14b) 0 < sigma < V_min - V_c,max = {100 * rep['sigma_max']:.4g} cm/s: sigma = "
          f"{100 * rep['sigma']:.4g} cm/s {'ok' if rep['sigma_ok'] else 'VIOLATED'}")
    dm = rep["delta_min"]
    print(f"  (3.14a) Delta > {dm:.4g} m: Delta = {rep['lookahead']:.4g} m {'ok' if rep['delta_ok'] else 'VIOLATED'}"
          + ("" if math.isfinite(dm) else " (no finite bound: sigma violates (3.14b))"))
    print(f"  Assumption 9 (V_min > V_c,max): {'ok' if rep['assumption_9'] else 'VIOLATED'}")
    if rep["crab_angle"] is not None:
        print(f"  crab angle (3.15): {math.degrees(rep['crab_angle']):.4g} deg relative to the path; "
              f"y_int equilibrium (3.17): {rep['y_int_equilibrium']:.4g} m")
    print(f"  conditions {'hold' if rep['conditions_hold'] else 'do not hold'} "
          "(they are sufficient, not necessary)")
    return 0


def _cmd_compare_hardware(args) -> int:
    name, data = load_scenario_data(args.scenario, args.set or [])
    if "study" in data:
        raise ScenarioError(f"scenario = {args.scenario!r}: compare-hardware needs a single-run scenario, not a study")
    from .compare import compare_hardware
    out = Path(args.out) if args.out else Path("runs") / f"{name}-hardware-comparison"
    status, table = compare_hardware(data, name, out)
    width = max((len(r["label"]) + len(r["unit"]) + 3 for r in table.values()), default=10)
    print(f"{'metric':<{width}}  {'ideal':>10}  {'hardware':>10}  {'change':>10}")
    for row in table.values():
        s = row["scale"]
        print(f"{row['label'] + ' [' + row['unit'] + ']':<{width}}  {s * row['ideal']:>10.4g}  "
              f"{s * row['hardware']:>10.4g}  {s * row['change']:>+10.4g}")
    print(f"{name}: outputs in {out}/")
    return status


def _cmd_sweep(args) -> int:
    from .sweep import parse_sweep, run_sweep
    params = [parse_sweep(p) for p in args.param]
    name, data = load_scenario_data(args.scenario, args.set or [])
    if "study" in data:
        raise ScenarioError(f"scenario = {args.scenario!r}: sweep needs a single-run scenario, not a study")
    out = Path(args.out) if args.out else Path("runs") / f"{name}-sweep"
    status = run_sweep(data, name, params, out, metric=args.metric, jobs=args.jobs)
    print(f"{name}: sweep {'ok' if status == 0 else 'with failed runs'}; outputs in {out}/")
    return status


def _report_command(sub, name: str, help_: str, func) -> None:
    """A sub-command that reads a scenario (with --set) and prints a report (or one JSON object)."""
    p = sub.add_parser(name, help=help_)
    p.add_argument("scenario")
    p.add_argument("--set", action="append", metavar="KEY=VALUE")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=func)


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
    r.add_argument("--animate", action="store_true", help="also write animation.gif of the swimming robot")
    r.set_defaults(func=_cmd_run)
    _report_command(sub, "analyze", "averaging-theory prediction of a scenario's gait (Section 2.5)", _cmd_analyze)
    gm = sub.add_parser("gait-map", help="speed map over two gait parameters (2.63), optionally simulated")
    gm.add_argument("scenario", help="scenario giving robot, current and the fixed gait parameters")
    gm.add_argument("--x", default="amplitude=0.02:0.09:8",
                    help="NAME=START:STOP:N or NAME=v1,v2,..; NAME: amplitude (m), max_link_angle_deg, "
                         "frequency_deg_s, phase_shift_deg (default amplitude=0.02:0.09:8)")
    gm.add_argument("--y", default="frequency_deg_s=40:200:9", help="as --x (default frequency_deg_s=40:200:9)")
    gm.add_argument("--simulate", action="store_true", help="also simulate every grid point with both models")
    gm.add_argument("--jobs", type=int, default=max(1, min(2, os.cpu_count() or 1)))
    gm.add_argument("--out", help="output directory (default runs/NAME-gait-map)")
    gm.add_argument("--set", action="append", metavar="KEY=VALUE")
    gm.set_defaults(func=_cmd_gait_map)
    _report_command(sub, "check-ilos", "check the gains against Theorem 3.1 (3.14) and predict the crab angle",
                    _cmd_check_ilos)
    ch = sub.add_parser("compare-hardware", help="run a scenario ideal and hardware-like and compare the metrics")
    ch.add_argument("scenario")
    ch.add_argument("--out", help="output directory (default runs/NAME-hardware-comparison)")
    ch.add_argument("--set", action="append", metavar="KEY=VALUE")
    ch.set_defaults(func=_cmd_compare_hardware)
    sw = sub.add_parser("sweep", help="run a scenario over a grid of one or two keys and tabulate the metrics")
    sw.add_argument("scenario")
    sw.add_argument("--param", action="append", required=True, metavar="KEY=START:STOP:N",
                    help="a scenario key and its values (START:STOP:N or v1,v2,...); once or twice")
    sw.add_argument("--metric", default="mean_speed", help="metric to plot (default mean_speed)")
    sw.add_argument("--jobs", type=int, default=max(1, min(2, os.cpu_count() or 1)))
    sw.add_argument("--out", help="output directory (default runs/NAME-sweep)")
    sw.add_argument("--set", action="append", metavar="KEY=VALUE")
    sw.set_defaults(func=_cmd_sweep)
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
