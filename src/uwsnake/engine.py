"""Where and how many cells run: schedulers, chunks written at once, resume (issue 13).

:func:`run_dataset` takes validated single-run scenarios (the cells of a sweep, a gait map, a
study or an optimiser's generation) and returns one :class:`xarray.Dataset` along ``run``, in the
order of the cells. The cells are split into chunks; each chunk is simulated in batched compiled
calls (:func:`uwsnake.batch.run_cells`) by the scheduler:

``threads`` (default)
    in this process, one thread per core (the compiled integrators release the GIL);
``processes``
    a local process pool, one chunk per task;
``dask``
    a local ``dask.distributed`` cluster (one worker process per core);
``tcp://HOST:PORT`` (any ``dask.distributed`` address)
    an existing cluster (``dask scheduler`` / ``dask worker``, or any Dask deployment).

With a ``store`` directory every finished chunk is written at once (NetCDF,
``STORE/chunk-*.nc``, atomically) with the hash of each cell's resolved configuration. Running the
same cells into the same store again skips every cell whose hash is there (Ctrl-C, a killed
worker or process leaves every finished chunk readable); ``fresh=True`` (``--fresh``) removes the
store first. The hash covers the resolved configuration, what is logged, and the package
fingerprint, so a cell computed by other code is never reused.

The command line sets the scheduler, chunk size and ``--fresh`` for a whole command with
:func:`execution`; the functions read them with :func:`current` (``UWSNAKE_SCHEDULER`` in the
environment gives the default scheduler).
"""

from __future__ import annotations

import contextlib
import contextvars
import hashlib
import json
import math
import os
import shutil
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Callable, Iterator, Sequence

import numpy as np

from .scenarios.reader import ScenarioError

__all__ = ["Execution", "execution", "current", "check_scheduler", "cell_hash", "run_dataset", "LOCAL_SCHEDULERS",
           "clear_batch_outputs", "interrupted_summary", "stored_cells", "write_chunk"]

LOCAL_SCHEDULERS = ("threads", "processes", "dask")
_ADDRESS_PREFIXES = ("tcp://", "tls://", "inproc://", "ucx://", "ws://", "wss://")
#: the variables along ``run`` that are not metrics
RESULT_VARS = ("status", "message", "t_end", "cell_hash")


@dataclass(frozen=True)
class Execution:
    """How batched commands run: ``scheduler`` (see the module doc), ``chunk_size`` (cells per
    chunk; ``None``: chosen from the number of cells and workers), ``fresh`` (ignore stored chunks)."""

    scheduler: str | None = None
    chunk_size: int | None = None
    fresh: bool = False

    @property
    def resolved_scheduler(self) -> str:
        return check_scheduler(self.scheduler or os.environ.get("UWSNAKE_SCHEDULER") or "threads")


_CURRENT: contextvars.ContextVar[Execution] = contextvars.ContextVar("uwsnake_execution", default=Execution())


def current() -> Execution:
    """The execution settings in force (set by :func:`execution`)."""
    return _CURRENT.get()


@contextlib.contextmanager
def execution(**changes: Any) -> Iterator[Execution]:
    """Run the block with some execution settings changed (``scheduler=``, ``chunk_size=``, ``fresh=``)."""
    ex = replace(current(), **{k: v for k, v in changes.items() if v is not None})
    if ex.scheduler is not None:
        check_scheduler(ex.scheduler)
    if ex.chunk_size is not None and (not isinstance(ex.chunk_size, int) or ex.chunk_size < 1):
        raise ScenarioError(f"--chunk-size = {ex.chunk_size!r}: must be an integer >= 1")
    token = _CURRENT.set(ex)
    try:
        yield ex
    finally:
        _CURRENT.reset(token)


def check_scheduler(text: str) -> str:
    """``text`` if it names a scheduler, else a one-line :class:`ScenarioError`."""
    if text in LOCAL_SCHEDULERS or (isinstance(text, str) and text.startswith(_ADDRESS_PREFIXES)
                                    and len(text.split("://", 1)[1]) > 0):
        return text
    raise ScenarioError(f"--scheduler = {text!r}: must be one of {', '.join(LOCAL_SCHEDULERS)} or the address of "
                        "a dask.distributed scheduler such as tcp://HOST:8786")


def cell_hash(sc, *, block_outputs: bool, signals: Sequence[str] | None) -> str:
    """The hash of one cell: its resolved configuration, what is logged, and the package's code."""
    from .io import jsonable
    from .sim.kernel import package_fingerprint
    text = json.dumps({"config": jsonable(sc.config()), "name": sc.name, "block_outputs": bool(block_outputs),
                       "signals": None if signals is None else list(signals), "code": package_fingerprint()},
                      sort_keys=True, default=repr)
    return hashlib.sha256(text.encode()).hexdigest()[:32]


class ChunkInterrupted(KeyboardInterrupt):
    """Ctrl-C inside a chunk: ``dataset`` holds the cells of the chunk that had finished (``None``
    if none had), ``positions`` their positions in the chunk."""

    def __init__(self, dataset, positions: list[int]) -> None:
        super().__init__(f"interrupted with {len(positions)} finished cells in the chunk")
        self.dataset, self.positions = dataset, positions

    def __reduce__(self):                 # sent back by a worker process
        return (ChunkInterrupted, (self.dataset, self.positions))


def _chunk_dataset(scenarios: Sequence[Any], outcomes: Sequence[Any], signals: Sequence[str] | None):
    from .batch import BatchRun, outcomes_dataset
    batch = [BatchRun({}, sc, o) for sc, o in zip(scenarios, outcomes)]
    keep = None
    if signals is not None:
        logged = {k for o in outcomes for k in o.result.signals}
        keep = [s for s in signals if s in logged]
    return outcomes_dataset(batch, signals=keep)


def _run_chunk(scenarios: Sequence[Any], block_outputs: bool, signals: Sequence[str] | None, workers: int | None):
    """Simulate one chunk (in whatever process the scheduler chose): its Dataset along ``run``.
    Ctrl-C raises :class:`ChunkInterrupted` with the Dataset of the cells that had finished."""
    from .batch import BatchInterrupted, run_cells
    try:
        outcomes = run_cells(list(scenarios), block_outputs=block_outputs, workers=workers)
    except BatchInterrupted as exc:
        pos = sorted(exc.finished)
        ds = _chunk_dataset([scenarios[p] for p in pos], [exc.finished[p] for p in pos], signals) if pos else None
        raise ChunkInterrupted(ds, pos) from None
    return _chunk_dataset(scenarios, outcomes, signals)


def _chunks(items: list[int], size: int) -> list[list[int]]:
    return [items[k:k + size] for k in range(0, len(items), size)]


def _read_store(store: Path, wanted: set[str] | None = None) -> dict[str, tuple[Any, int]]:
    """cell hash -> (chunk Dataset, index) of the cells in the readable chunks of ``store``; only
    the hashes in ``wanted`` (default all), and only the chunks holding one of them are loaded."""
    import xarray as xr
    found: dict[str, tuple[Any, int]] = {}
    for f in sorted(store.glob("chunk-*.nc")):
        try:
            with xr.open_dataset(f, engine="scipy", decode_times=False, decode_timedelta=False) as ds:
                if "cell_hash" not in ds:
                    continue
                hashes = [str(h) for h in ds["cell_hash"].values]
                if wanted is not None and not any(h in wanted and h not in found for h in hashes):
                    continue
                ds = ds.load()
        except (OSError, ValueError, TypeError, KeyError):       # not ours or damaged: recomputed
            continue
        for i, h in enumerate(hashes):
            found.setdefault(h, (ds, i))
    return found


def stored_cells(store: Path) -> int:
    """How many distinct cells the readable chunks of ``store`` hold."""
    import xarray as xr
    cells: set[str] = set()
    for f in sorted(Path(store).glob("chunk-*.nc")) if Path(store).is_dir() else []:
        with contextlib.suppress(OSError, ValueError, TypeError, KeyError), \
                xr.open_dataset(f, engine="scipy", decode_times=False, decode_timedelta=False) as ds:
            cells.update(str(h) for h in ds["cell_hash"].values)
    return len(cells)


def clear_batch_outputs(out_dir: Path, names: Sequence[str]) -> None:
    """Remove ``summary.json`` and the result files ``names`` (paths relative to ``out_dir``) of an
    earlier command from ``out_dir`` before a batched command starts, so that an interrupted or
    killed run never leaves the old results beside its own. Only files (and symlinks, removed,
    never followed) of exactly those names; no directory, and the finished chunks in ``chunks/``
    are kept: they are what a resumed run reuses."""
    from .io import TMP_PREFIX
    out_dir = Path(out_dir)
    for name in ["summary.json", *names]:
        path = out_dir / name
        with contextlib.suppress(OSError):
            if path.is_symlink() or path.is_file():
                path.unlink()
    with contextlib.suppress(OSError):
        for path in out_dir.glob(f"{TMP_PREFIX}*"):
            if path.is_symlink() or path.is_file():
                path.unlink()


@contextlib.contextmanager
def interrupted_summary(out_dir: Path, *, scenario: str, total: int, config: dict[str, Any],
                        store: Path | None = None, what: str = "cells") -> Iterator[None]:
    """On Ctrl-C inside the block: ``summary.json`` with status "interrupted" (how many of the
    ``total`` cells finished and are kept in ``store``), then ``KeyboardInterrupt`` again, with
    that one line as its message (the command line prints it and exits with 130)."""
    try:
        yield
    except KeyboardInterrupt:
        from .io import write_summary
        from .runner import _sigint_deferred
        with _sigint_deferred():
            kept = stored_cells(store) if store is not None else 0
            where = (f"{kept} of {total} {what} finished and are kept in {Path(store).name}/: run the same command "
                     "again to resume (--fresh starts over)") if store is not None else \
                f"the {what} computed so far are lost ({total} in all)"
            message = f"interrupted (Ctrl-C); {where}"
            write_summary(out_dir, scenario=scenario, status="interrupted", message=message,
                          metrics={"finished_cells": kept, "total_cells": total}, config=config,
                          extra={"files": []})
        raise KeyboardInterrupt(f"{message}; outputs in {out_dir}/ (summary.json: status \"interrupted\")") from None


def write_chunk(store: Path, ds) -> Path:
    """Write a Dataset returned by :func:`run_dataset` (it holds ``cell_hash``) into ``store`` as a
    chunk, so that a later run of the same cells reuses them."""
    return _write_chunk(Path(store), ds.drop_vars([v for v in ds.coords if v != "time"], errors="ignore"))


def _write_chunk(store: Path, ds) -> Path:
    from .io import atomic_path
    key = hashlib.sha256("".join(map(str, ds["cell_hash"].values)).encode()).hexdigest()[:16]
    path = store / f"chunk-{key}.nc"
    with atomic_path(path) as tmp:
        ds.to_netcdf(tmp, engine="scipy")
    return path


def _default_chunk(n: int, parallel: int, stored: bool) -> int:
    """Enough chunks to balance ``parallel`` workers (4 per worker), few enough that the batch per
    chunk keeps every core busy; with a store at most 64 cells are lost to an interruption."""
    size = max(1, math.ceil(n / (4 * parallel))) if parallel > 1 else n
    if stored:
        size = min(size, 64) if parallel > 1 else min(n, max(8, math.ceil(n / 10)), 64)
    return max(1, min(size, n))


_CLIENTS: dict[str, Any] = {}


@contextlib.contextmanager
def _dask_client(scheduler: str):
    """A ``dask.distributed`` client for ``scheduler``, kept for the rest of the process (one
    local cluster serves every batch of a command: the generations of ``optimize``, the phases
    of a study)."""
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError:
        raise ScenarioError(f"--scheduler = {scheduler!r}: needs dask.distributed (pip install "
                            "'uwsnake[dask]')") from None
    client = _CLIENTS.get(scheduler)
    if client is None or client.status not in ("running", "connecting"):
        if scheduler == "dask":
            cluster = LocalCluster(n_workers=os.cpu_count() or 1, threads_per_worker=1, processes=True,
                                   dashboard_address=None)
            client = Client(cluster)
        else:
            try:
                client = Client(scheduler, timeout="10s")
            except (OSError, TimeoutError, ValueError) as exc:
                raise ScenarioError(f"--scheduler = {scheduler!r}: cannot connect ({exc})") from None
        _CLIENTS[scheduler] = client
        if len(_CLIENTS) == 1:
            import atexit
            atexit.register(_close_clients)
    yield client


def _close_clients() -> None:
    for client in _CLIENTS.values():
        cluster = getattr(client, "cluster", None)
        with contextlib.suppress(Exception):
            client.close()
        if cluster is not None:
            with contextlib.suppress(Exception):
                cluster.close()
    _CLIENTS.clear()


def run_dataset(scenarios: Sequence[Any], *, store: Path | None = None, signals: Sequence[str] | None = None,
                block_outputs: bool = True, labels: Sequence[dict[str, Any]] | None = None,
                desc: str = "runs", on_chunk: Callable[[int, int], None] | None = None,
                settings: Execution | None = None, show: bool | None = None, bar=None,
                default_chunk: int | None = None, write_chunks: str = "each"):
    """Simulate validated scenarios by chunks on the scheduler in force; their Dataset along ``run``.

    Parameters
    ----------
    scenarios : sequence of RunScenario
    store : path, optional
        Directory for the finished chunks (resume; see the module doc).
    signals : sequence of str, optional
        Time series to keep (default all; ``[]`` keeps only metrics, status, message, t_end).
    labels : sequence of dict, optional
        One ``{dotted key: value}`` per cell: coordinates along ``run`` (the swept keys).
    desc : str
        Label of the progress bar.
    on_chunk : callable, optional
        ``on_chunk(done, total)`` after each chunk is written (cells done so far).
    settings : Execution, optional
        Default :func:`current`.
    show : bool, optional
        Draw the progress bar (default: on a terminal unless quiet, :mod:`uwsnake.progress`).
    bar : uwsnake.progress.Progress, optional
        Count the cells on this bar (of a command that runs several batches) instead of a bar
        of its own.
    default_chunk : int, optional
        Cells per chunk of the threads scheduler when ``--chunk-size`` is not given (a study
        runs each phase as one chunk: no core waits at a chunk's end).

    write_chunks : {"each", "interrupted"}
        With a ``store``: write every chunk as it finishes (default), or only when the batch is
        interrupted (a study, whose outputs are tables: the chunks of a finished phase would only
        cost time).

    Ctrl-C (``KeyboardInterrupt``) keeps every cell that had finished: with a ``store``, the
    finished cells of the chunk in flight are written as a chunk of their own before the
    ``KeyboardInterrupt`` is raised again, so running the same cells again resumes after them.

    Returns
    -------
    xarray.Dataset
        As :func:`uwsnake.batch.outcomes_dataset`, plus ``cell_hash``; ``attrs["reused_cells"]``
        counts the cells read from the store.
    """
    from .progress import progress
    ex = current() if settings is None else settings
    scheduler = ex.resolved_scheduler
    scenarios = list(scenarios)
    n = len(scenarios)
    if n == 0:
        raise ValueError("run_dataset: no cells")
    if write_chunks not in ("each", "interrupted"):
        raise ValueError(f"write_chunks = {write_chunks!r}: must be 'each' or 'interrupted'")
    hashes = [cell_hash(sc, block_outputs=block_outputs, signals=signals) for sc in scenarios]
    done: dict[str, tuple[Any, int]] = {}
    if store is not None:
        store = Path(store)
        if ex.fresh and store.exists():
            shutil.rmtree(store)
        store.mkdir(parents=True, exist_ok=True)
        done = _read_store(store, set(hashes))
    reused = sum(1 for h in set(hashes) if h in done)
    first: dict[str, int] = {}
    for i, h in enumerate(hashes):
        if h not in done:
            first.setdefault(h, i)                  # each distinct cell runs once
    todo = list(first.values())
    cpus = os.cpu_count() or 1
    with (contextlib.nullcontext(bar) if bar is not None else progress(total=n, desc=desc, show=show)) as bar:
        bar.update(sum(1 for h in hashes if h in done))
        counts: dict[str, int] = {}
        for h in hashes:
            counts[h] = counts.get(h, 0) + 1

        pending: list[Any] = []                   # computed here, not yet written (write_chunks="interrupted")

        def keep(ds, idx: list[int]) -> None:
            ds = _tag(ds, [hashes[i] for i in idx])
            if store is not None:
                if write_chunks == "each":
                    _write_chunk(store, ds)
                else:
                    pending.append(ds)
            for r, i in enumerate(idx):
                done[hashes[i]] = (ds, r)
            bar.update(sum(counts[hashes[i]] for i in idx))
            if on_chunk is not None:
                on_chunk(bar.n, n)

        try:
            _schedule(todo, scheduler, ex, store, scenarios, block_outputs, signals, default_chunk, cpus, keep,
                      hashes, done)
        except KeyboardInterrupt:
            if pending:
                from .runner import _sigint_deferred
                with _sigint_deferred():
                    for ds in pending:
                        _write_chunk(store, ds)
            raise
    return _assemble(scenarios, hashes, done, labels, reused, scheduler)


def _schedule(todo, scheduler, ex, store, scenarios, block_outputs, signals, default_chunk, cpus, keep, hashes,
              done) -> None:
    """Run the cells ``todo`` by chunks on ``scheduler``; ``keep(ds, idx)`` each finished chunk."""
    if todo:
        if scheduler == "threads":
            size = ex.chunk_size or default_chunk or _default_chunk(len(todo), 1, store is not None)
            for idx in _chunks(todo, size):
                try:
                    ds = _run_chunk([scenarios[i] for i in idx], block_outputs, signals, None)
                except ChunkInterrupted as exc:        # keep the cells of the chunk that finished
                    if exc.dataset is not None:
                        keep(exc.dataset, [idx[p] for p in exc.positions])
                    raise KeyboardInterrupt from None
                keep(ds, idx)
        elif scheduler == "processes":
            from concurrent.futures import ProcessPoolExecutor, as_completed
            size = ex.chunk_size or _default_chunk(len(todo), cpus, store is not None)
            chunks = _chunks(todo, size)
            with ProcessPoolExecutor(min(cpus, len(chunks))) as pool:
                futs = {pool.submit(_run_chunk, [scenarios[i] for i in idx], block_outputs, signals, 1): idx
                        for idx in chunks}
                try:
                    for fut in as_completed(futs):
                        keep(fut.result(), futs[fut])
                except KeyboardInterrupt:             # keep what the workers finish meanwhile
                    for f in futs:
                        f.cancel()
                    pool.shutdown(wait=True)
                    for f, idx in futs.items():
                        if f.done() and not f.cancelled() and f.exception() is None and hashes[idx[0]] not in done:
                            keep(f.result(), idx)
                    raise
                except BaseException:
                    for f in futs:
                        f.cancel()
                    raise
        else:
            with _dask_client(scheduler) as client:
                from dask.distributed import as_completed
                threads = sum(client.nthreads().values()) or cpus
                size = ex.chunk_size or _default_chunk(len(todo), threads, store is not None)
                futs = {client.submit(_run_chunk, [scenarios[i] for i in idx], block_outputs, signals, 1,
                                      pure=False): idx for idx in _chunks(todo, size)}
                try:
                    for fut in as_completed(list(futs)):
                        keep(fut.result(), futs[fut])
                except BaseException:
                    client.cancel(list(futs))
                    raise


def _assemble(scenarios, hashes, done, labels, reused, scheduler):
    """One Dataset along ``run`` in the cells' order from the chunk Datasets holding them."""
    import xarray as xr

    from .batch import _coordinate
    n = len(hashes)
    sources: dict[int, Any] = {}
    for h in hashes:
        ds = done[h][0]
        sources.setdefault(id(ds), ds)
    offset, start = 0, {}
    for k, ds in sources.items():
        start[k] = offset
        offset += ds.sizes["run"]
    rows = [start[id(done[h][0])] + done[h][1] for h in hashes]
    pieces = [ds.drop_vars("run") if "run" in ds.coords else ds for ds in sources.values()]
    whole = pieces[0] if len(pieces) == 1 else xr.concat(pieces, dim="run", join="outer", data_vars="all",
                                                        coords="minimal", compat="override",
                                                        combine_attrs="drop_conflicts")
    whole = whole.isel(run=rows).assign_coords(run=np.arange(n))
    if labels is not None:
        keys = list(dict.fromkeys(k for lab in labels for k in lab))
        whole = whole.assign_coords({k: ("run", _coordinate([lab.get(k) for lab in labels])) for k in keys})
        whole.attrs["swept_keys"] = ",".join(keys)
    whole.attrs["scenario"] = scenarios[0].name
    whole.attrs["reused_cells"] = reused
    whole.attrs["scheduler"] = scheduler
    return whole


def _tag(ds, hashes: list[str]):
    return ds.assign(cell_hash=("run", np.asarray(hashes, dtype=object)))
