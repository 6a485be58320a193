"""Many robots at once: batched compiled simulation with labelled results (issue 13).

:func:`simulate_batch` runs a scenario over a grid of overrides. Cells of the same structure —
the same diagram and sizes, the same output grid, breakpoints and sample instants, the same
solver — are simulated together in one compiled call (:meth:`uwsnake.sim.fuse.FusedLoop.simulate_batch`:
one thread per robot, each with its own adaptive steps, all cores busy in compiled code); cells
whose structure differs (another number of links, another model) form groups of their own. The
result is one :class:`xarray.Dataset` with dimensions ``(run, time)``: every logged signal, every
scalar metric, the status, message and end time of each run, and the swept keys as coordinates
along ``run`` (named by the dotted key).

A run that fails inside a batch is marked failed with its message and the time it stopped; the
others are unaffected.
"""

from __future__ import annotations

import copy
import itertools
import time
from dataclasses import dataclass
from typing import Any, Callable, Iterable, Mapping, Sequence

import numpy as np

from .runner import RunOutcome, finish_run
from .scenarios import RunScenario, build_loop, load_scenario_data
from .scenarios.reader import ScenarioError, apply_override
from .sim.fuse import fuse, unfusable_reason
from .sim.simulate import COMPILED_METHODS, simulate

__all__ = ["simulate_batch", "BatchRun", "expand_grid", "outcomes_dataset", "BatchInterrupted"]


class BatchInterrupted(KeyboardInterrupt):
    """Ctrl-C during :func:`run_cells`: ``finished`` maps the index of every cell that ran to its
    end (its outcome is complete and may be kept) to its outcome; the cells interrupted in
    flight and those never started are not in it."""

    def __init__(self, finished: dict[int, RunOutcome]) -> None:
        super().__init__(f"interrupted after {len(finished)} finished cells")
        self.finished = finished


@dataclass
class BatchRun:
    """One cell of a batch: its overrides, scenario and outcome."""

    overrides: dict[str, Any]
    scenario: RunScenario
    outcome: RunOutcome


def expand_grid(grid: Mapping[str, Sequence[Any]] | Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """The cells of ``grid``: a mapping key -> values gives their Cartesian product (first key
    slowest); a sequence of mappings is taken as the cells themselves."""
    if isinstance(grid, Mapping):
        keys = list(grid)
        for k in keys:
            if isinstance(grid[k], (str, bytes)) or not isinstance(grid[k], Iterable):
                raise TypeError(f"overrides_grid[{k!r}] = {grid[k]!r}: must be a sequence of values")
        return [dict(zip(keys, combo)) for combo in itertools.product(*(list(grid[k]) for k in keys))]
    cells = [dict(c) for c in grid]
    for c in cells:
        if not all(isinstance(k, str) for k in c):
            raise TypeError(f"overrides_grid: each cell must map dotted keys to values, got {c!r}")
    return cells


def _scenario_data(scenario) -> tuple[str, dict[str, Any]]:
    if isinstance(scenario, RunScenario):
        raise TypeError("scenario: pass a built-in name, a file path or a parsed scenario dict (the overrides are "
                        "applied to the file's data before validation)")
    if isinstance(scenario, Mapping):
        data = copy.deepcopy(dict(scenario))
        return str(data.get("name", "scenario")), data
    if isinstance(scenario, str):
        return load_scenario_data(scenario)
    raise TypeError(f"scenario = {scenario!r}: must be a built-in name, a file path or a scenario dict")


def _cell(data: Mapping[str, Any], name: str, overrides: Mapping[str, Any]) -> RunScenario:
    d = copy.deepcopy(dict(data))
    for key, value in overrides.items():
        apply_override(d, key.split("."), value)
    if "study" in d:
        raise ScenarioError(f"scenario {name!r} is a study; simulate_batch takes single-run scenarios")
    return RunScenario.from_dict(d, name=name)


def simulate_batch(scenario, overrides_grid, *, block_outputs: bool = True, dataset: bool = True,
                   signals: Sequence[str] | None = None, store=None, scheduler: str | None = None,
                   chunk_size: int | None = None, fresh: bool = False):
    """Simulate ``scenario`` over ``overrides_grid`` in batched compiled calls.

    Parameters
    ----------
    scenario : str or mapping
        A built-in name, a TOML path, or a parsed scenario dict.
    overrides_grid : mapping or sequence of mappings
        ``{"gait.phase_shift_deg": [30, 40, 50], "current.velocity": [[0, 0], [0.02, 0]]}`` (the
        Cartesian product) or a list of override dicts, one per run. Keys are the dotted scenario
        keys of ``--set``.
    block_outputs : bool
        Log the block outputs too (references, torques, …), not only the plant's signals.
    dataset : bool
        Return an :class:`xarray.Dataset` (default) or the list of :class:`BatchRun`.
    signals : sequence of str, optional
        The time series to keep in the Dataset (default: all).
    store : path, optional
        A directory where every finished chunk is written at once; calling again with the same
        cells and store resumes (cells whose configuration hash is stored are not re-run).
    scheduler, chunk_size, fresh
        Where the chunks run (``"threads"`` (default), ``"processes"``, ``"dask"`` or the address
        of a ``dask.distributed`` scheduler), how many cells a chunk holds, and whether stored
        chunks are discarded first (:mod:`uwsnake.engine`; default: the settings in force).

    Returns
    -------
    xarray.Dataset or list of BatchRun
        Dimensions ``(run, time)``; a variable per logged signal (``(run, time)``, NaN after the
        end of a failed run) and per scalar metric (``(run,)``), ``status``, ``message``,
        ``t_end``; one coordinate along ``run`` per swept key. ``attrs["units"]`` are the signal
        units.
    """
    name, data = _scenario_data(scenario)
    cells = expand_grid(overrides_grid)
    if not cells:
        raise ValueError("overrides_grid: no cells")
    scenarios = [_cell(data, name, c) for c in cells]           # validates every cell before any run
    if not dataset:
        runs = run_cells(scenarios, block_outputs=block_outputs)
        return [BatchRun(c, sc, o) for c, sc, o in zip(cells, scenarios, runs)]
    from dataclasses import replace

    from .engine import current, run_dataset
    settings = replace(current(), **{k: v for k, v in (("scheduler", scheduler), ("chunk_size", chunk_size))
                                     if v is not None}, fresh=fresh or current().fresh)
    ds = run_dataset(scenarios, store=store, signals=signals, block_outputs=block_outputs, labels=cells,
                     desc=f"{name}: batch", settings=settings)
    missing = [s for s in (signals or []) if s not in ds]
    if missing:
        raise ValueError(f"signals: {missing} are not logged; available: "
                         f"{', '.join(str(v) for v in ds.data_vars if ds[v].dims == ('run', 'time'))}")
    return ds


def run_cells(scenarios: Sequence[RunScenario], *, block_outputs: bool = True, workers: int | None = None,
              on_done: Callable[[int], None] | None = None) -> list[RunOutcome]:
    """Simulate validated scenarios in compiled code, all cores busy; one outcome per scenario.

    Cells of the same compiled structure share one compiled module; every robot of every group is
    one task of a single set of ``workers`` threads (default one per CPU), so no core idles while
    another group finishes, and each thread also logs its robot's signals and computes its
    metrics. Each compiled robot is one direct call of its integrator in that thread
    (:meth:`~uwsnake.sim.fuse.FusedLoop.run_robot`), watched by the calling thread
    (:func:`~uwsnake.sim.fuse.run_watched_batch`: Ctrl-C, wall time, pace); each thread also
    builds and fuses its robot's loop. Cells without a compiled loop (the SciPy path) are tasks
    of the same threads.
    ``on_done(1)`` after each finished cell (for progress, from the thread that finished it)."""
    import os
    import threading

    from .sim.fuse import run_watched_batch
    from .sim.guards import STOP_ALL
    STOP_ALL.clear()                    # left set only by a second Ctrl-C that ended an earlier batch
    n_cells = len(scenarios)
    modules: dict[str, Any] = {}
    build_lock = threading.Lock()
    outcomes: list[RunOutcome | None] = [None] * n_cells
    # rows per cell: [stop request, run began] (sim/guards.py), [filled, t, evaluations, status],
    # and each compiled robot's evaluation budget (set before it starts)
    ctl = np.zeros((n_cells, 2))
    info = np.zeros((n_cells, 4))
    budget = np.full(n_cells, np.inf)

    def work(i: int) -> None:
        # The loop is built and fused here, in the worker thread, so that this Python work of one
        # robot overlaps the compiled integration of the others (in the calling thread, before the
        # threads started, it left the cores idle at the start of every chunk). It holds the GIL
        # anyway: the lock costs no overlap.
        sc = scenarios[i]
        if ctl[i, 0] != 0.0 or STOP_ALL.is_set():           # interrupted: no robot starts any more
            return
        with build_lock:    # one thread at a time builds and fuses (kernel modules are compiled and cached once)
            loop = build_loop(sc)
            f = None
            if unfusable_reason(loop) is None and sc.solver.method in COMPILED_METHODS:
                f = _fused(loop, modules)
        t0 = time.perf_counter()
        if f is None:                                       # the SciPy path (watches itself)
            res = simulate(loop, sc.duration, output_step=sc.output_step, solver=sc.solver)
        else:
            plan = f.batch_plan(sc.duration, output_step=sc.output_step, solver=sc.solver)
            budget[i] = plan.max_rhs
            res = f.run_robot(plan, f.params, loop.initial_state(), np.asarray(loop.initial_discrete_state(),
                                                                               dtype=float).reshape(-1),
                              ctl[i], info[i])
        wall = time.perf_counter() - t0
        if res.status == "interrupted":
            return
        outcomes[i] = finish_run(sc, loop, res, wall=wall, block_outputs=block_outputs)
        if on_done is not None:
            on_done(1)

    def finished() -> dict[int, RunOutcome]:
        return {i: o for i, o in enumerate(outcomes) if o is not None}

    n = max(1, min(n_cells, workers or os.cpu_count() or 1))
    # The threads fill the cores: BLAS may not start threads of its own for the logging's small
    # matrix products (OpenBLAS's, two per library, competed with the integrators and spun: a
    # 20 x 20 gait map took 25-40 % more CPU time; the results are the same bits either way).
    from threadpoolctl import threadpool_limits
    try:
        with threadpool_limits(limits=1, user_api="blas"):
            run_watched_batch(n_cells, work, ctl, info, workers=n, t_start=0.0,
                              t_final=np.asarray([sc.duration for sc in scenarios], dtype=float), max_rhs=budget,
                              max_wall_time=np.asarray([float(sc.solver.max_wall_time) for sc in scenarios]),
                              on_interrupt=STOP_ALL.set)
    except KeyboardInterrupt:           # a second Ctrl-C: STOP_ALL stays set, the robots in flight still stop
        raise BatchInterrupted(finished()) from None
    if STOP_ALL.is_set() or any(o is None for o in outcomes):
        STOP_ALL.clear()
        raise BatchInterrupted(finished())
    return outcomes  # type: ignore[return-value]


def _fused(loop, modules: dict[str, Any]):
    """``fuse(loop)``, sharing the compiled module of an earlier loop of the same structure.

    The generated code depends only on the structure (DESIGN: a diagram compiles), so a loop
    whose generated body equals one already fused gets a view of that FusedLoop with its own
    loop, parameter vector and scratch buffers (importing the module again costs ~30 ms a cell)."""
    from .sim.fuse import FusedLoop, diagram_source
    if "_fused" in loop.__dict__:
        return loop.__dict__["_fused"]
    imports: list[str] = []
    body, layout, params = diagram_source(loop, imports=imports)
    key = "\n".join([*dict.fromkeys(imports), *body, repr(layout), repr(loop.signal_shapes)])
    proto = modules.get(key)
    if proto is None:
        modules[key] = f = fuse(loop)
        return f
    f = FusedLoop.__new__(FusedLoop)
    f.__dict__.update(proto.__dict__)
    f.loop, f.params = loop, params
    f._ext, f._s, f._g = np.zeros(1), np.empty_like(proto._s), np.empty_like(proto._g)
    loop.__dict__["_fused"] = f
    return f


def _coordinate(values: list[Any]):
    """A coordinate array for the values of one swept key (numbers stay numbers, the rest strings)."""
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
        return np.asarray(values, dtype=float)
    return np.asarray([v if isinstance(v, str) else repr(v) for v in values], dtype=object)


def outcomes_dataset(batch: Sequence[BatchRun], *, signals: Sequence[str] | None = None):
    """The labelled Dataset of a batch (see :func:`simulate_batch`)."""
    import xarray as xr
    n = len(batch)
    results = [b.outcome.result for b in batch]
    longest = max(results, key=lambda r: len(r.t))
    t = longest.t
    names = list(dict.fromkeys(k for r in results for k in r.signals))
    if signals is not None:
        missing = [s for s in signals if s not in names]
        if missing:
            raise ValueError(f"signals: {missing} are not logged; available: {', '.join(names)}")
        names = list(signals)
    data_vars: dict[str, Any] = {}
    units: dict[str, str] = {}
    for s in names:
        arr = np.full((n, len(t)), np.nan)
        for i, r in enumerate(results):
            if s in r.signals:
                v = np.asarray(r.signals[s], dtype=float)
                arr[i, :len(v)] = v
                units.setdefault(s, r.units.get(s, ""))
        data_vars[s] = (("run", "time"), arr, {"units": units.get(s, "")})
    metric_names = list(dict.fromkeys(k for b in batch for k, v in b.outcome.metrics.items()
                                      if isinstance(v, (int, float)) and not isinstance(v, bool)))
    from .metrics import metric_unit
    joint_unit = "rad" if batch[0].scenario.model == "complex" else "m"
    for m in metric_names:
        if m in data_vars:
            continue
        vals = [b.outcome.metrics.get(m, np.nan) for b in batch]
        data_vars[m] = (("run",), np.asarray([v if isinstance(v, (int, float)) else np.nan for v in vals], dtype=float),
                        {"units": metric_unit(m, longest.units, joint_unit=joint_unit)})
    data_vars["status"] = (("run",), np.asarray([r.status for r in results], dtype=object))
    data_vars["message"] = (("run",), np.asarray([r.message for r in results], dtype=object))
    data_vars["t_end"] = (("run",), np.asarray([float(r.t[-1]) if len(r.t) else np.nan for r in results]),
                          {"units": "s"})
    keys = list(dict.fromkeys(k for b in batch for k in b.overrides))
    coords: dict[str, Any] = {"run": np.arange(n), "time": ("time", t, {"units": "s"})}
    for k in keys:
        coords[k] = ("run", _coordinate([b.overrides.get(k) for b in batch]))
    ds = xr.Dataset(data_vars, coords=coords)
    ds.attrs["scenario"] = batch[0].scenario.name
    ds.attrs["swept_keys"] = ",".join(keys)
    return ds
