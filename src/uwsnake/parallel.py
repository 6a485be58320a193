"""Running many independent simulations: in order, in a process pool when asked, with progress."""

from __future__ import annotations

import sys
from concurrent.futures import ProcessPoolExecutor
from typing import Any, Callable, Sequence

__all__ = ["parallel_map", "counter"]


def parallel_map(func: Callable[[Any], Any], tasks: Sequence[Any], *, jobs: int = 1,
                 on_result: Callable[[int, int, Any], None] | None = None) -> list[Any]:
    """``[func(t) for t in tasks]``, in a pool of ``jobs`` processes when ``jobs > 1`` (``func`` must
    be importable at module level); ``on_result(k, n, result)`` after each result, in order."""
    n = len(tasks)
    out: list[Any] = []

    def keep(r):
        out.append(r)
        if on_result is not None:
            on_result(len(out), n, r)

    if jobs <= 1 or n <= 1:
        for t in tasks:
            keep(func(t))
    else:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            for r in pool.map(func, tasks):
                keep(r)
    return out


def counter(label: str, *, enabled: bool | None = None) -> Callable[[int, int, Any], None]:
    """An ``on_result`` that shows ``label: k/n`` on a terminal (nothing when stderr is not one)."""
    on = sys.stderr.isatty() if enabled is None else enabled

    def show(k: int, n: int, _result: Any) -> None:
        if on:
            print(f"\r{label}: {k}/{n}", end="\n" if k == n else "", file=sys.stderr, flush=True)

    return show
