"""Blocks and closed loops (DESIGN.md §2).

Every element of a control system is a :class:`AbstractBlock`: it declares its state
names, the signals it reads and the signals it writes, and has one signature for its
dynamics, ``derivatives(t, x, u)``, and one for its outputs, ``outputs(t, x, u)``,
where ``u`` maps input signal names to values. A :class:`ClosedLoop` wires blocks by
signal name, checks the wiring when it is built (every input has exactly one
producer, no algebraic loops), and is itself a block with no inputs, so
:func:`uwsnake.sim.simulate` integrates it.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any, Mapping, Sequence

import numpy as np

__all__ = ["AbstractBlock", "ClosedLoop", "WiringError"]


class WiringError(ValueError):
    """A closed loop whose blocks do not fit together."""


class AbstractBlock(ABC):
    """One block of the cascade.

    Subclasses set the class or instance attributes

    ``name``
        a short identifier, unique within a loop;
    ``state_names``
        names of the continuous states (may be empty);
    ``input_names`` / ``output_names``
        the signals read and written;
    ``feedthrough``
        ``True`` when ``outputs`` reads ``u`` (then the loop evaluates the producers first).

    and implement :meth:`outputs` (and :meth:`derivatives` when there are states).
    Blocks are immutable: everything that changes in time is in ``x``.
    """

    name: str = "block"
    state_names: tuple[str, ...] = ()
    input_names: tuple[str, ...] = ()
    output_names: tuple[str, ...] = ()
    feedthrough: bool = True
    #: Sampled blocks set a period (s): :meth:`update` then runs at t0, t0 + T, t0 + 2T, …, and
    #: the states it changes are held (zero derivative) in between — a zero-order hold.
    sample_period: float | None = None

    def initial_state(self) -> np.ndarray:
        """Initial state, shape ``(len(state_names),)``."""
        return np.zeros(len(self.state_names))

    def derivatives(self, t: float, x: np.ndarray, u: Mapping[str, Any]) -> np.ndarray:
        """Time derivative of the state."""
        return np.zeros(0)

    @abstractmethod
    def outputs(self, t: float, x: np.ndarray, u: Mapping[str, Any]) -> dict[str, Any]:
        """Output signals, a dict with exactly the keys ``output_names``."""

    def breakpoints(self, t0: float, t1: float) -> list[float]:
        """Times in (t0, t1) where the block's inputs or dynamics jump (the solver restarts there)."""
        return []

    def update(self, t: float, x: np.ndarray, u: Mapping[str, Any]) -> np.ndarray:
        """Discrete update of a sampled block at a sample instant: the new state vector."""
        return x


class ClosedLoop(AbstractBlock):
    """A diagram of blocks wired by signal name; itself a block (without inputs when closed).

    Parameters
    ----------
    blocks
        The blocks. Each input signal must be produced by exactly one block.
    name
        Name of the loop.
    external_inputs
        Signals a sub-diagram receives from outside (a controller's measurements); they become
        the diagram's ``input_names``. Empty for a closed loop.
    """

    feedthrough = True

    def __init__(self, blocks: Sequence[AbstractBlock], *, name: str = "closed_loop",
                 external_inputs: Sequence[str] = ()) -> None:
        self.name = name
        self.blocks = tuple(blocks)
        names = [b.name for b in self.blocks]
        if len(set(names)) != len(names):
            raise WiringError(f"block names must be unique, got {names}")
        producer: dict[str, AbstractBlock] = {}
        for b in self.blocks:
            for s in b.output_names:
                if s in producer:
                    raise WiringError(f"signal {s!r} is produced by both {producer[s].name!r} and {b.name!r}")
                producer[s] = b
        external = tuple(external_inputs)
        for s in external:
            if s in producer:
                raise WiringError(f"external input {s!r} is also produced by block {producer[s].name!r}")
        for b in self.blocks:
            for s in b.input_names:
                if s not in producer and s not in external:
                    raise WiringError(f"block {b.name!r} reads signal {s!r}, which no block produces")
        self.input_names = external
        self._order = self._evaluation_order(producer)
        sizes = [len(b.state_names) for b in self.blocks]
        offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(int)
        self._slices = {b.name: slice(int(offsets[i]), int(offsets[i + 1])) for i, b in enumerate(self.blocks)}
        self.state_names = tuple(f"{b.name}.{s}" for b in self.blocks for s in b.state_names)
        self.output_names = tuple(producer)
        self._stateful = tuple(b for b in self.blocks if b.state_names)
        self._sampled = tuple(b for b in self.blocks if b.sample_period is not None)
        for b in self._sampled:
            if not (b.sample_period > 0):
                raise WiringError(f"block {b.name!r}: sample_period = {b.sample_period!r} must be > 0")

    def _evaluation_order(self, producer: Mapping[str, AbstractBlock]) -> tuple[AbstractBlock, ...]:
        order: list[AbstractBlock] = []
        mark: dict[str, int] = {}

        def visit(b: AbstractBlock, path: tuple[str, ...]) -> None:
            if mark.get(b.name) == 2:
                return
            if mark.get(b.name) == 1:
                raise WiringError(f"algebraic loop through blocks {' -> '.join(path + (b.name,))}")
            mark[b.name] = 1
            if b.feedthrough:
                for s in b.input_names:
                    if s in producer:
                        visit(producer[s], path + (b.name,))
            mark[b.name] = 2
            order.append(b)

        for b in self.blocks:
            visit(b, ())
        return tuple(order)

    def block(self, name: str) -> AbstractBlock:
        """The block called ``name``."""
        for b in self.blocks:
            if b.name == name:
                return b
        raise KeyError(name)

    def state_slice(self, name: str) -> slice:
        """Where block ``name``'s states sit in the loop state."""
        return self._slices[name]

    def initial_state(self) -> np.ndarray:
        parts = [np.asarray(b.initial_state(), dtype=float) for b in self.blocks]
        return np.concatenate(parts) if parts else np.zeros(0)

    def signals(self, t: float, x: np.ndarray, u: Mapping[str, Any] | None = None) -> dict[str, Any]:
        """All signals of the loop at (t, x) (``u``: values of the external inputs of a sub-diagram)."""
        sig: dict[str, Any] = dict(u) if u else {}
        sl = self._slices
        for b in self._order:
            sig.update(b.outputs(t, x[sl[b.name]], sig))
        return sig

    def outputs(self, t: float, x: np.ndarray, u: Mapping[str, Any] | None = None) -> dict[str, Any]:
        return self.signals(t, x, u)

    def derivatives(self, t: float, x: np.ndarray, u: Mapping[str, Any] | None = None) -> np.ndarray:
        sig = self.signals(t, x, u)
        sl = self._slices
        if not self._stateful:
            return np.zeros(0)
        if len(self._stateful) == 1:
            b = self._stateful[0]
            return b.derivatives(t, x[sl[b.name]], sig)
        return np.concatenate([b.derivatives(t, x[sl[b.name]], sig) for b in self._stateful])

    def breakpoints(self, t0: float, t1: float) -> list[float]:
        return sorted({bp for b in self.blocks for bp in b.breakpoints(t0, t1) if t0 < bp < t1})

    @property
    def sampled(self) -> bool:
        """Whether any block has discrete updates."""
        return bool(self._sampled)

    def sample_times(self, t0: float, t1: float) -> list[float]:
        """Sample instants in [t0, t1) of all sampled blocks (each from its own period, starting at t0)."""
        times: set[float] = set()
        for b in self._sampled:
            k = np.arange(0, int(np.floor((t1 - t0) / b.sample_period + 1e-9)) + 1)
            times.update(float(v) for v in t0 + k * b.sample_period if v < t1 - 1e-12)
        return sorted(times)

    def update(self, t: float, x: np.ndarray, u: Mapping[str, Any] | None = None, *, t0: float = 0.0) -> np.ndarray:
        """Apply the discrete updates of the blocks whose sample instant is ``t`` (periods counted from ``t0``)."""
        due = {b.name for b in self._sampled
               if abs((t - t0) / b.sample_period - round((t - t0) / b.sample_period)) < 1e-7}
        if not due:
            return x
        x = np.array(x, dtype=float)
        # in evaluation order, each with the signals as updated so far: a sampled controller sees
        # the measurement its sampled sensor took at the same instant
        for b in self._order:
            if b.name in due:
                sl = self._slices[b.name]
                x[sl] = b.update(t, x[sl], self.signals(t, x, u))
        return x
