"""The ``uwsnake`` command.

Exit status: 0 success, 1 the simulation failed (files hold what was computed), 2 invalid input
(one line on stderr naming the key, the value and what is allowed).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import sys
from pathlib import Path

from .cli_batch import add_execution_args, add_optimize_command, execution_of, take_quiet
from .progress import run_progress
from .scenarios import ScenarioError, describe_builtins, load_scenario_data
from .scenarios.run import RunScenario

__all__ = ["main"]


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2
        self.exit(2, f"uwsnake: error: {message}\n")


def _checked_out(out: Path, args) -> Path:
    """The output directory, created and checked writable before any simulation runs."""
    from .io import OutputDirError, check_output_dir
    try:
        return check_output_dir(out, option="--out" if getattr(args, "out", None) else "output directory")
    except OutputDirError as exc:
        raise ScenarioError(str(exc)) from None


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
    """Every scenario of the command line in turn (all validated before the first runs); the exit
    status is the worst of them (130 stops at once)."""
    from .cmdcheck import run_targets
    worst = 0
    for source, out in run_targets(args):
        status = _run_one(args, source, out)
        if status == 130:
            return status
        worst = max(worst, status)
    return worst


def _run_one(args, source: str, out: Path) -> int:
    name, data = load_scenario_data(source, args.set or [])
    if "study" in data:
        from .studies import run_study
        _checked_out(out, args)
        status = run_study(data, out, jobs=args.jobs)
        _study_report(out)
        print(f"{name}: {'ok' if status == 0 else 'failed'}; outputs in {out}/")
        return status
    sc = RunScenario.from_dict(data, name=name)
    if args.set:                                    # recorded in the config and the figure titles
        import dataclasses
        sc = dataclasses.replace(sc, overrides=tuple(dict.fromkeys(s.split("=", 1)[0].strip() for s in args.set)))
    for w in sc.warnings:
        print(f"uwsnake: warning: {w}", file=sys.stderr)
    _checked_out(out, args)
    from .runner import execute_run
    from .outputs import FORMATS, parse_signals
    outcome = execute_run(sc, out, progress=run_progress(name), plots=not args.no_plots, animation=args.animate,
                          signals=parse_signals(args.signals), formats=FORMATS[args.output_format])
    if outcome.result.status == "interrupted":
        print(f"uwsnake: {outcome.result.message}; outputs in {out}/ (summary.json: status \"interrupted\")",
              file=sys.stderr)
        return 130
    _print_warnings([w for w in outcome.warnings if w not in sc.warnings])   # the scenario's: printed above
    if outcome.ok:
        m = outcome.metrics
        n_w = len(outcome.warnings)
        print(f"{name}: ok{f' with {n_w} warning' + ('s' if n_w > 1 else '') if n_w else ''}; mean speed "
              f"{100 * m['mean_speed']:.3f} cm/s over t >= {m['average_from']:g} s; outputs in {out}/ "
              f"(report.html)")
        return 0
    print(f"uwsnake: simulation failed: {outcome.result.message}; partial outputs in {out}/", file=sys.stderr)
    return 1


def _study_report(out: Path) -> None:
    """report.html of a study or comparison from its summary.json and figures; a failure is a warning."""
    from .report import write_report
    try:
        write_report(out)
    except (OSError, ValueError) as exc:
        print(f"uwsnake: warning: report.html not written: {exc}", file=sys.stderr)


def _print_warnings(warnings) -> None:
    """The run's warnings (those of the scenario and of the results), at the end of the run, on stderr."""
    for w in warnings:
        print(f"uwsnake: warning: {w}", file=sys.stderr)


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
    out = _checked_out(Path(args.out) if args.out else Path("runs") / f"{name}-gait-map", args)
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
        print(f"  crab angle (3.15) at the design speed (V_min + V_max)/2 = {100 * rep['crab_angle_speed']:.4g} cm/s: "
              f"{math.degrees(rep['crab_angle']):.4g} deg relative to the path; y_int equilibrium (3.17): "
              f"{rep['y_int_equilibrium']:.4g} m")
        print("  (a run's crab_angle_predicted is (3.15) at the mean v_t,rel the run reached, "
              "its crab_angle_achieved the mean of theta minus the path angle)")
    print(f"  conditions {'hold' if rep['conditions_hold'] else 'do not hold'} "
          "(they are sufficient, not necessary)")
    return 0


def _cmd_compare_hardware(args) -> int:
    name, data = load_scenario_data(args.scenario, args.set or [])
    if "study" in data:
        raise ScenarioError(f"scenario = {args.scenario!r}: compare-hardware needs a single-run scenario, not a study")
    from .compare import compare_hardware
    out = _checked_out(Path(args.out) if args.out else Path("runs") / f"{name}-hardware-comparison", args)
    from .outputs import FORMATS, parse_signals
    status, table = compare_hardware(data, name, out, signals=parse_signals(args.signals),
                                     formats=FORMATS[args.output_format])
    _study_report(out)
    width = max((len(r["label"]) + len(r["unit"]) + 3 for r in table.values()), default=10)
    print(f"{'metric':<{width}}  {'ideal':>10}  {'hardware':>10}  {'change':>10}")
    for row in table.values():
        s = row["scale"]
        print(f"{row['label'] + ' [' + row['unit'] + ']':<{width}}  {s * row['ideal']:>10.4g}  "
              f"{s * row['hardware']:>10.4g}  {s * row['change']:>+10.4g}")
    print(f"{name}: outputs in {out}/")
    return status


def _cmd_plot_sweep(args) -> int:
    from .sweep import plot_sweep
    out = plot_sweep(Path(args.file), args.metric, Path(args.out) if args.out else None)
    print(f"{args.metric}: plotted to {out}")
    return 0


def _cmd_sweep(args) -> int:
    from .sweep import parse_sweep, run_sweep
    params = [parse_sweep(p) for p in args.param]
    name, data = load_scenario_data(args.scenario, args.set or [])
    if "study" in data:
        raise ScenarioError(f"scenario = {args.scenario!r}: sweep needs a single-run scenario, not a study")
    out = _checked_out(Path(args.out) if args.out else Path("runs") / f"{name}-sweep", args)
    status = run_sweep(data, name, params, out, metric=args.metric, jobs=args.jobs)
    print(f"{name}: sweep {'ok' if status == 0 else 'with failed runs'}; outputs in {out}/")
    return status


_SCENARIO_HELP = "a built-in scenario name (list them with `uwsnake scenarios`) or the path of a TOML scenario file"
_SET_HELP = ("override a scenario key before validation, with a TOML value, e.g. --set current.velocity=[0.03,-0.04] "
             "or --set initial.heading_deg=30; repeat for several keys")
_JOBS_HELP = "number of simulations run in parallel (processes) for {what}; default: up to 2"


def _sub(sub, name: str, help_: str, description: str, example: str):
    """A sub-command parser with a one-paragraph description and an example in its --help."""
    import textwrap
    return sub.add_parser(name, help=help_, description=textwrap.fill(description, 79),
                          epilog="example:\n  " + example, formatter_class=argparse.RawDescriptionHelpFormatter)


def _scenario_args(p, *, help_: str = _SCENARIO_HELP) -> None:
    p.add_argument("scenario", help=help_)
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help=_SET_HELP)


def _report_command(sub, name: str, help_: str, func, description: str, example: str) -> None:
    """A sub-command that reads a scenario (with --set) and prints a report (or one JSON object)."""
    p = _sub(sub, name, help_, description, example)
    _scenario_args(p)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=func)


def _cmd_report(args) -> int:
    from .report import write_report
    out = Path(args.dir)
    try:
        path = write_report(out)
    except (FileNotFoundError, ValueError) as exc:
        raise ScenarioError(f"report {args.dir!r}: {exc}") from None
    print(f"{out.name or out}: report written to {path}")
    return 0


def _build_parser() -> argparse.ArgumentParser:
    from . import __version__
    p = _Parser(prog="uwsnake", description="Simulate, guide and control underwater snake robots (after Kohl, "
                                            "NTNU 2017). `uwsnake COMMAND --help` describes each command.")
    p.add_argument("--version", action="version", version=f"uwsnake {__version__}")
    p.add_argument("--debug", action="store_true",
                   help="show the Python traceback of an unexpected error (also accepted after the command)")
    p.add_argument("--quiet", action="store_true", help="no progress bars (also accepted after the command)")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    r = _sub(sub, "run", "run a scenario (built-in name or TOML file)",
             "Simulate a scenario and write its outputs into one directory: summary.json (status, metrics "
             "with units, warnings, provenance, the resolved configuration), timeseries.csv (SI units), "
             "the figures, and report.html, a self-contained page with all of them. A study scenario "
             "(study = ...) runs all its cells. Warnings are printed at the end of the run.",
             "uwsnake run showcase --out runs/showcase --set current.velocity=[0.03,-0.04]")
    r.add_argument("scenario", nargs="+", help=_SCENARIO_HELP + "; several run one after the other, all "
                   "validated before the first starts")
    r.add_argument("--set", action="append", metavar="KEY=VALUE", help=_SET_HELP + " (applied to every scenario)")
    r.add_argument("--out", help="output directory (default runs/NAME; with several scenarios, OUT/NAME)")
    r.add_argument("--jobs", type=int, default=max(1, min(2, os.cpu_count() or 1)),
                   help=_JOBS_HELP.format(what="studies"))
    r.add_argument("--no-plots", action="store_true", help="skip figures")
    r.add_argument("--animate", action="store_true", help="also write animation.gif of the swimming robot")
    from .outputs import add_output_options
    add_output_options(r)
    r.set_defaults(func=_cmd_run)
    add_execution_args(r, resumable=False)
    _report_command(sub, "analyze", "averaging-theory prediction of a scenario's gait (Section 2.5)", _cmd_analyze,
                    "Evaluate the averaging theory of Section 2.5 for the scenario's robot and gait, without "
                    "simulating: the gait coefficient k_delta (2.64), the eigenvalues of the averaged model "
                    "(2.59), the joint-offset bound (2.60), the steady-state velocities (2.61)-(2.63) and the "
                    "phase shift that maximises the forward speed.",
                    "uwsnake analyze case2-control-oriented-lateral-undulation --json")
    gm = _sub(sub, "gait-map", "speed map over two gait parameters (2.63), optionally simulated",
              "Map the forward speed through the water over a grid of two gait parameters, as predicted by "
              "the averaging theory (2.63) and, with --simulate, as simulated with both models. Writes "
              "gait_map.csv, gait_map.nc (the grid, NetCDF) and gait_map.png into the output directory.",
              "uwsnake gait-map showcase --x amplitude=0.02:0.09:8 --y phase_shift_deg=20:80:7 --simulate")
    gm.add_argument("scenario", help="scenario giving robot, current and the fixed gait parameters (" +
                    _SCENARIO_HELP + ")")
    gm.add_argument("--x", default="amplitude=0.02:0.09:8",
                    help="NAME=START:STOP:N or NAME=v1,v2,..; NAME: amplitude (m), max_link_angle_deg, "
                         "frequency_deg_s, phase_shift_deg (default amplitude=0.02:0.09:8)")
    gm.add_argument("--y", default="frequency_deg_s=40:200:9", help="as --x (default frequency_deg_s=40:200:9)")
    gm.add_argument("--simulate", action="store_true", help="also simulate every grid point with both models")
    gm.add_argument("--jobs", type=int, default=max(1, min(2, os.cpu_count() or 1)),
                    help=_JOBS_HELP.format(what="--simulate"))
    gm.add_argument("--out", help="output directory (default runs/NAME-gait-map)")
    gm.add_argument("--set", action="append", metavar="KEY=VALUE", help=_SET_HELP)
    gm.set_defaults(func=_cmd_gait_map)
    add_execution_args(gm)
    _report_command(sub, "check-ilos", "check the gains against Theorem 3.1 (3.14) and predict the crab angle",
                    _cmd_check_ilos,
                    "Check an integral-LOS scenario's lookahead distance and integral gain against the "
                    "sufficient conditions (3.14) of Theorem 3.1 and Assumption 9, and predict, before any "
                    "simulation, the crab angle (3.15) and the y_int equilibrium (3.17) at the design speed "
                    "(V_min + V_max)/2 (by default the averaging-theory speed (2.63)). A run's summary gives "
                    "crab_angle_predicted, (3.15) at the speed the run actually reached.",
                    "uwsnake check-ilos ilos-straight-line --set guidance.lookahead=4.0")
    ch = _sub(sub, "compare-hardware", "run a scenario ideal and hardware-like and compare the metrics",
              "Run one scenario twice, with ideal continuous control and sensing and in its hardware-like "
              "form (sampled control, motion-capture sensing, position servos; the [hardware] table), "
              "and compare their metrics in comparison.md, comparison.png and on the console. Each run's "
              "own outputs are in the ideal/ and hardware/ subdirectories.",
              "uwsnake compare-hardware obstacle-experiment-left --out runs/obstacle-hw")
    _scenario_args(ch)
    ch.add_argument("--out", help="output directory (default runs/NAME-hardware-comparison)")
    add_output_options(ch)
    ch.set_defaults(func=_cmd_compare_hardware)
    sw = _sub(sub, "sweep", "run a scenario over a grid of one or two keys and tabulate the metrics",
              "Run a scenario for every value (or pair of values) of one or two scenario keys, each point "
              "validated like a run with --set, and write every metric of every point (sweep.csv), a "
              "plot of one metric (sweep.png) and summary.json.",
              "uwsnake sweep showcase --param gait.phase_shift_deg=20:60:5 --param gait.scaling='\"eel_like\"',"
              "'\"lateral_undulation\"'")
    sw.add_argument("scenario", help=_SCENARIO_HELP)
    sw.add_argument("--param", action="append", required=True, metavar="KEY=START:STOP:N",
                    help="a scenario key and its values (START:STOP:N or v1,v2,...); once or twice")
    sw.add_argument("--metric", default="mean_speed", help="metric to plot (default mean_speed)")
    sw.add_argument("--jobs", type=int, default=max(1, min(2, os.cpu_count() or 1)),
                    help=_JOBS_HELP.format(what="the grid points"))
    sw.add_argument("--out", help="output directory (default runs/NAME-sweep)")
    sw.add_argument("--set", action="append", metavar="KEY=VALUE", help=_SET_HELP)
    sw.set_defaults(func=_cmd_sweep)
    add_execution_args(sw)
    add_optimize_command(sub, _sub, _SET_HELP, _SCENARIO_HELP)
    ps = _sub(sub, "plot-sweep", "plot any metric of a sweep.nc written earlier, without re-running",
              "Plot a metric from the NetCDF grid that `uwsnake sweep` writes (sweep.nc: every metric on the "
              "grid of the swept keys), without running anything.",
              "uwsnake plot-sweep runs/showcase-sweep/sweep.nc --metric distance")
    ps.add_argument("file", help="a sweep.nc written by `uwsnake sweep`")
    ps.add_argument("--metric", required=True, help="the metric to plot (a variable of the file)")
    ps.add_argument("--out", help="output PNG (default: METRIC.png beside the file)")
    ps.set_defaults(func=_cmd_plot_sweep)
    s = _sub(sub, "scenarios", "list the built-in scenarios",
             "List the built-in scenarios, one line each: the name to pass to run, show, analyze and the other "
             "commands, and what the scenario reproduces from the thesis.", "uwsnake scenarios")
    s.set_defaults(func=_cmd_scenarios)
    sh = _sub(sub, "show", "print a scenario resolved to SI units (JSON)",
              "Validate a scenario (with its --set overrides) and print it as the simulation will see it: "
              "every default filled in, degrees converted to radians, all values in SI units.",
              "uwsnake show vhc-circle --set guidance.speed=0.1")
    _scenario_args(sh)
    sh.set_defaults(func=_cmd_show)
    rp = _sub(sub, "report", "rebuild report.html of a run from its summary.json and figures",
              "Write DIR/report.html again from DIR/summary.json and the PNG and GIF files in DIR, without "
              "simulating: one self-contained HTML page (images embedded) with the status, warnings, metrics "
              "with units and the thesis's reference values, the figures and the resolved scenario.",
              "uwsnake report runs/showcase")
    rp.add_argument("dir", metavar="DIR", help="the output directory of a run (holds summary.json)")
    rp.set_defaults(func=_cmd_report)
    from .evaluate_policy import add_subparser as _add_evaluate_policy
    _add_evaluate_policy(sub, _sub)
    return p


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text if len(text) <= 300 else text[:297] + "..."


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit status.

    Exit status: 0 ok, 1 a simulation failed or a file could not be written, 2 invalid input,
    3 an internal error (a bug: one line, and ``--debug`` shows the traceback), 130 interrupted.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv
    argv = [a for a in argv if a != "--debug"]
    argv = take_quiet(argv)
    parser = _build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "jobs", 1) is not None and getattr(args, "jobs", 1) < 1:
        print(f"uwsnake: error: --jobs = {args.jobs}: must be >= 1", file=sys.stderr)
        return 2
    try:
        from .cmdcheck import check_command_line
        problems = check_command_line(args)       # the whole command line, before any simulation
        for problem in problems:
            print(f"uwsnake: error: {problem}", file=sys.stderr)
        if problems:
            return 2
        with execution_of(args):
            return args.func(args)
    except ScenarioError as exc:
        print(f"uwsnake: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:              # a batch says what it kept (uwsnake.engine.interrupted_summary)
        print(f"uwsnake: {exc}" if str(exc) else "uwsnake: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:                       # `uwsnake ... | head`
        with contextlib.suppress(OSError):
            sys.stdout = open(os.devnull, "w")
        return 0
    except (OSError, MemoryError) as exc:         # the disk, the file system or the memory gave out
        if debug:
            raise
        print(f"uwsnake: error: {_one_line(exc) if isinstance(exc, OSError) else 'out of memory'} "
              "(--debug shows the traceback)", file=sys.stderr)
        return 1
    except Exception as exc:                      # last line of defence: a bug, in one line
        if debug:
            raise
        print(f"uwsnake: internal error: {type(exc).__name__}: {_one_line(exc)} "
              "(a bug; run again with --debug for the traceback)", file=sys.stderr)
        return 3


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
