"""Progress with ETA for the batched commands (batches, sweeps, gait maps, studies, optimize).

One place decides whether a bar is shown: on a terminal (stderr is a TTY) unless the process is
quiet (``uwsnake --quiet``, :func:`set_quiet`, or ``UWSNAKE_QUIET=1``). The bar is tqdm's (rate
and ETA). Code that runs many cells does::

    with progress(total=n, desc="sweep", unit="run") as bar:
        ...
        bar.update(k)

and never prints anything itself; when the bar is disabled :class:`Progress` still counts (its
``n`` reaches ``total``) but writes nothing.
"""

from __future__ import annotations

import os
import sys
from contextlib import contextmanager
from typing import IO, Iterator

__all__ = ["Progress", "progress", "run_progress", "set_quiet", "is_quiet", "enabled"]

_QUIET = [False]


def set_quiet(quiet: bool = True) -> None:
    """Silence (or allow again) every progress bar of this process."""
    _QUIET[0] = bool(quiet)


def is_quiet() -> bool:
    return _QUIET[0] or os.environ.get("UWSNAKE_QUIET", "") not in ("", "0")


def enabled(file: IO[str] | None = None) -> bool:
    """Whether a bar would be drawn on ``file`` (default stderr): a TTY and not quiet."""
    f = sys.stderr if file is None else file
    isatty = getattr(f, "isatty", None)
    return not is_quiet() and bool(isatty and isatty())


class Progress:
    """A counter toward ``total`` drawn as a tqdm bar with rate and ETA when ``show`` is true.

    ``show=None`` decides by :func:`enabled` (TTY and not quiet); ``show=True`` draws on ``file``
    even when it is not a terminal (tests, logs). ``n`` counts what was reported either way.
    """

    def __init__(self, total: int | None, desc: str = "", *, unit: str = "run", show: bool | None = None,
                 file: IO[str] | None = None) -> None:
        self.total = total
        self.desc = desc
        self.n = 0
        self.postfix = ""
        self._bar = None
        if show is None:
            show = enabled(file)
        if show and not is_quiet():
            from tqdm import tqdm
            self._bar = tqdm(total=total, desc=desc, unit=unit, file=file if file is not None else sys.stderr,
                             dynamic_ncols=True, leave=True, mininterval=0.2, smoothing=0.1)

    @property
    def shown(self) -> bool:
        return self._bar is not None

    def update(self, k: int = 1) -> None:
        """``k`` more cells are done."""
        self.n += k
        if self._bar is not None:
            self._bar.update(k)

    def set_total(self, total: int) -> None:
        """Change the total (e.g. when the work left is known only after a resume check)."""
        self.total = total
        if self._bar is not None:
            self._bar.total = total
            self._bar.refresh()

    def note(self, text: str) -> None:
        """A short status after the bar (e.g. the best objective so far)."""
        self.postfix = text
        if self._bar is not None:
            self._bar.set_postfix_str(text, refresh=False)

    def write(self, text: str) -> None:
        """A line of text above the bar (nothing when the bar is not drawn)."""
        if self._bar is not None:
            self._bar.write(text, file=self._bar.fp)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None


@contextmanager
def progress(total: int | None, desc: str = "", *, unit: str = "run", show: bool | None = None,
             file: IO[str] | None = None) -> Iterator[Progress]:
    """A :class:`Progress` closed at the end of the block (also on errors and Ctrl-C)."""
    bar = Progress(total, desc, unit=unit, show=show, file=file)
    try:
        yield bar
    finally:
        bar.close()


def run_progress(label: str):
    """A ``progress(frac)`` callback for one simulation (:func:`uwsnake.sim.simulate`): a bar in
    percent of the horizon, with ETA, on a terminal and not quiet; ``None`` otherwise. Compiled runs
    report the time reached from the waiting thread (``sim.guards.run_watched``)."""
    if not enabled():
        return None
    bar = Progress(100, label, unit="%")
    state = {"last": 0}

    def show(frac: float) -> None:
        pct = int(100 * min(max(frac, 0.0), 1.0))
        if pct > state["last"]:
            bar.update(pct - state["last"])
            state["last"] = pct
        if pct >= 100:
            bar.close()

    return show
