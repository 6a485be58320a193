"""Compiled block kernels: each equation written once (DESIGN.md §3).

A block's equations live in one compiled (numba) kernel on flat float64 arrays. Every kernel
function has the same signature::

    outputs(t, x, z, u, p, y)        # writes the block's outputs into y
    derivatives(t, x, z, u, p, dx)   # writes the time derivative of x into dx
    update(t, x, z, u, p, z_new)     # a sampled block's discrete update at a sample instant

``t`` is the time (s), ``x`` the block's continuous state, ``z`` its discrete state (held
between sample instants), ``u`` its inputs concatenated in ``input_names`` order (each signal
flattened, with the size its producer declares), ``p`` its parameter vector, and the last
argument the array to fill (``y``: the outputs concatenated in ``output_names`` order, each of
the size ``output_shapes`` declares). Kernels allocate nothing that escapes, keep no state and
never call back into Python. A kernel that finds its inputs outside its domain may ``raise`` an
exception with a constant message (numba supports that); the simulator turns it into a failed run.

The block's Python methods (:class:`KernelBlock`), the ``step()`` API, the tests and the fused
loop (:mod:`uwsnake.sim.fuse`) all call the same kernel.

Kernels that depend on user input (an implicit path expression) are generated: ``Kernel.source``
holds Python source defining them, and the functions are named by strings. The source is written
once to the cache directory (:func:`cache_dir`) and imported from there, so numba's
``cache=True`` keeps the compiled code across processes.
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from .blocks import AbstractBlock

__all__ = ["Kernel", "KernelBlock", "Term", "Command", "cache_dir", "compile_source", "cached_module", "njit", "NUMBA_AVAILABLE",
           "shape_size", "function_reference", "package_fingerprint"]

try:
    from numba import njit as _numba_njit
    NUMBA_AVAILABLE = True
except ImportError:  # pragma: no cover - numba is a dependency
    NUMBA_AVAILABLE = False
    _numba_njit = None


def njit(*args, **kwargs):
    """``numba.njit`` with the project's defaults (``cache=True``, ``error_model="numpy"``)."""
    kwargs.setdefault("cache", True)
    kwargs.setdefault("error_model", "numpy")
    if _numba_njit is None:  # pragma: no cover
        if args and callable(args[0]):
            return args[0]
        return lambda f: f
    if args and callable(args[0]):
        return _numba_njit(**kwargs)(args[0])
    return _numba_njit(*args, **kwargs)


def shape_size(shape: tuple[int, ...]) -> int:
    """Number of floats of a signal of ``shape`` (``()`` is a scalar)."""
    return int(np.prod(shape)) if shape else 1


def cache_dir() -> Path:
    """Where generated kernels and fused loops are written (``UWSNAKE_CACHE_DIR`` or
    ``$XDG_CACHE_HOME/uwsnake``, default ``~/.cache/uwsnake``)."""
    env = os.environ.get("UWSNAKE_CACHE_DIR")
    if env:
        d = Path(env)
    else:
        d = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "uwsnake"
    d.mkdir(parents=True, exist_ok=True)
    return d


_MODULES: dict[str, Any] = {}


def compile_source(source: str, *, prefix: str = "gen"):
    """Import generated kernel ``source`` as a module (written once to :func:`cache_dir`).

    The file name is a hash of the source, so the same source always maps to the same file and
    numba finds its cached machine code in the next process.
    """
    digest = hashlib.sha1((package_fingerprint() + source).encode()).hexdigest()[:20]
    name = f"uwsnake_{prefix}_{digest}"
    if name in _MODULES:
        return _MODULES[name]
    path = cache_dir() / f"{name}.py"
    if not path.exists() or path.read_text() != source:
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(source)
        os.replace(tmp, path)
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    _MODULES[name] = module
    return module


def function_reference(fn) -> tuple[str, str]:
    """``(module, name)`` of a module-level compiled kernel function (for generated imports)."""
    py = getattr(fn, "py_func", fn)
    return py.__module__, py.__name__


@dataclass(frozen=True, eq=False)
class Term:
    """A shared term: an intermediate quantity a block's kernels read, computed from one signal.

    ``function(t, a, p, out)`` is a module-level ``njit`` function that fills ``out`` (``size``
    floats) from the time ``t``, the values ``a`` of one signal and the parameter vector ``p``
    (``params``); ``at`` names the block port it is evaluated at: one of the block's inputs, or,
    for a block without feedthrough, one of its own outputs (which depend on t, x and z only).

    A block's kernels receive the values of its terms after its inputs, in ``Kernel.terms``
    order: ``u = [inputs..., term 0, term 1, ...]`` in ``derivatives`` and ``update`` always, and
    in ``outputs`` when the block has feedthrough. The block's Python methods evaluate the terms
    themselves; a fused loop evaluates each distinct term (the same function, the same parameter
    values, at the same signal) once per evaluation of the diagram, so two blocks that need the
    same quantity -- the torque-free terms of (2.18) in the plant and in the joint law (2.46)
    -- share it (docs/kernels.md, "Shared terms").
    """

    function: Any
    params: np.ndarray
    at: str
    size: int

    def __post_init__(self) -> None:
        object.__setattr__(self, "params", np.ascontiguousarray(np.asarray(self.params, dtype=np.float64).ravel()))
        object.__setattr__(self, "size", int(self.size))

    def evaluate(self, t: float, a) -> np.ndarray:
        """The term's values at time ``t`` and signal values ``a``."""
        out = np.empty(self.size)
        self.function(float(t), np.ascontiguousarray(np.asarray(a, dtype=np.float64).ravel()), self.params, out)
        return out

    def key(self, signal: str) -> tuple:
        """What makes two uses of a term the same quantity in a diagram: the function, the
        parameter values and the loop signal ``signal`` it is evaluated at."""
        return (function_reference(self.function), self.params.tobytes(), signal, self.size)


@dataclass(frozen=True, eq=False)
class Kernel:
    """The compiled equations of one block.

    Attributes
    ----------
    params : ndarray
        The flat parameter vector ``p`` (float64).
    outputs, derivatives, update
        Kernel functions: module-level ``njit`` functions, or names of functions defined in
        ``source``. ``derivatives`` is needed when the block has continuous states, ``update``
        when it has discrete states.
    source : str
        Generated Python source defining the functions named by strings ("" for none).
    terms : tuple of Term
        Shared terms the functions read after the inputs in ``u`` (see :class:`Term`).
    command : Command or None
        A joint law that makes the joint accelerations of a model what it commands (feedback
        linearisation, (2.45)/(2.46)): how a fused loop may skip computing its torques
        (see :class:`Command`).
    commanded_derivatives
        A model's derivatives when its ``u`` input holds the joint accelerations commanded by a
        :class:`Command` of this very model instead of joint torques (same signature and ``u``
        layout as ``derivatives``: the commanded values in place of the torques, then the terms).
    """

    params: np.ndarray
    outputs: Any
    derivatives: Any = None
    update: Any = None
    source: str = ""
    terms: tuple = ()
    command: Any = None
    commanded_derivatives: Any = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "params", np.ascontiguousarray(np.asarray(self.params, dtype=np.float64).ravel()))
        object.__setattr__(self, "terms", tuple(self.terms))
        for term in self.terms:
            if not isinstance(term, Term):
                raise TypeError(f"Kernel.terms: {term!r} is not a Term")

    def resolved(self) -> "Kernel":
        """The same kernel with the functions named in ``source`` replaced by the compiled functions."""
        if not self.source:
            return self
        mod = compile_source(self.source, prefix="kernel")
        get = (lambda f: getattr(mod, f) if isinstance(f, str) else f)
        return Kernel(self.params, get(self.outputs), get(self.derivatives), get(self.update), self.source,
                      self.terms, self.command, get(self.commanded_derivatives))


@dataclass(frozen=True, eq=False)
class Command:
    """What a feedback-linearising joint law declares so that a fused loop can skip its torques.

    Such a law computes torques ``u`` that make the model it believes in follow commanded joint
    accelerations ū exactly (φ̈ = ū, (2.45)/(2.46)); the model then solves its equations of motion
    for those torques and recovers the accelerations. When the law's only output feeds only the
    ``u`` input of a model whose parameters are ``model_params`` and whose ``plant_state`` is the
    law's ``state_input``, the two computations cancel: the fused right-hand side calls
    ``outputs`` (same signature as the law's outputs function, writing ū in place of u) and the
    model's ``Kernel.commanded_derivatives`` instead (docs/kernels.md, "Commanded accelerations").
    Everything that reads signals (logging, sampled updates, observations) still sees the torques.
    """

    outputs: Any
    model_params: np.ndarray
    state_input: str = "plant_state"

    def __post_init__(self) -> None:
        object.__setattr__(self, "model_params",
                           np.ascontiguousarray(np.asarray(self.model_params, dtype=np.float64).ravel()))


_EMPTY = np.zeros(0)


class KernelBlock(AbstractBlock):
    """A block whose Python methods evaluate its compiled kernel.

    Subclasses declare ``output_shapes`` (name → ``()`` for a scalar, ``(k,)`` for a vector, for
    every name in ``output_names``) and implement :meth:`kernel`. ``outputs``, ``derivatives``
    and ``update`` then need no Python implementation of the equations: they pack the inputs,
    call the kernel and unpack the result (scalars as ``float``, vectors as arrays).
    """

    output_shapes: Mapping[str, tuple[int, ...]] = {}

    def kernel(self) -> Kernel:  # pragma: no cover - abstract
        raise NotImplementedError(f"{type(self).__name__} has no kernel")

    def compiled(self) -> Kernel:
        """The block's kernel, built and resolved once (blocks are immutable)."""
        k = self.__dict__.get("_compiled_kernel")
        if k is None:
            k = self.kernel().resolved()
            for term in k.terms:
                own = term.at in self.output_names and not self.feedthrough
                if term.at not in self.input_names and not own:
                    raise ValueError(f"block {self.name!r}: term {function_reference(term.function)[1]} at "
                                     f"{term.at!r} must name an input ({', '.join(self.input_names) or 'none'})"
                                     + ("" if self.feedthrough else " or an output"))
            self.__dict__["_compiled_kernel"] = k
        return k

    # ------------------------------------------------------------------ packing
    def pack_inputs(self, u: Mapping[str, Any]) -> np.ndarray:
        """The inputs as the flat array ``u`` the kernel reads."""
        if not self.input_names:
            return _EMPTY
        parts = [np.asarray(u[s], dtype=np.float64).ravel() for s in self.input_names]
        return np.ascontiguousarray(np.concatenate(parts)) if len(parts) > 1 else np.ascontiguousarray(parts[0])

    def kernel_inputs(self, t: float, x, u: Mapping[str, Any], z=None) -> np.ndarray:
        """The ``u`` the kernels read: the packed inputs, then the values of the kernel's shared
        terms (:class:`Term`), each evaluated at the input it names or, for a term at one of the
        block's own outputs, at those outputs (computed from t, x, z)."""
        k = self.compiled()
        if not k.terms:
            return self.pack_inputs(u)
        own = None
        parts = [self.pack_inputs(u)]
        for term in k.terms:
            if term.at in self.input_names:
                a = u[term.at]
            else:
                if own is None:                 # a Moore output: from t, x, z (as ClosedLoop evaluates it)
                    own = self.outputs(t, x, u, z) if self.discrete_state_names else self.outputs(t, x, u)
                a = own[term.at]
            parts.append(term.evaluate(t, a))
        return np.ascontiguousarray(np.concatenate(parts))

    def output_size(self) -> int:
        return sum(shape_size(self.output_shapes[s]) for s in self.output_names)

    def unpack_outputs(self, y: np.ndarray) -> dict[str, Any]:
        out: dict[str, Any] = {}
        i = 0
        for s in self.output_names:
            shape = self.output_shapes[s]
            if shape:
                n = shape_size(shape)
                out[s] = y[i:i + n].reshape(shape).copy()
                i += n
            else:
                out[s] = float(y[i])
                i += 1
        return out

    def _arr(self, v, n: int, what: str = "x") -> np.ndarray:
        """``v`` as a flat float64 array of length ``n`` (zeros when None). The compiled kernels do
        not check bounds, so a wrong length is refused here."""
        if v is None:
            return np.zeros(n)
        a = np.ascontiguousarray(np.asarray(v, dtype=np.float64).ravel())
        if a.size != n:
            raise ValueError(f"block {self.name!r}: {what} has {a.size} values, must have {n}")
        return a

    def _zarr(self, z) -> np.ndarray:
        """The discrete state as a flat array (the initial one when ``z`` is None)."""
        if z is None:
            return self._arr(self.initial_discrete_state(), len(self.discrete_state_names), "z")
        return self._arr(z, len(self.discrete_state_names), "z")

    def unfusable_reason(self) -> str | None:
        """Why this block cannot be compiled into a fused loop (``None``: it can)."""
        return None

    # ------------------------------------------------------------------ the contract
    def outputs(self, t: float, x: np.ndarray, u: Mapping[str, Any], z: np.ndarray | None = None) -> dict[str, Any]:
        k = self.compiled()
        y = np.empty(self.output_size())
        # a block without feedthrough does not read its inputs in its outputs (they may not exist yet)
        k.outputs(float(t), self._arr(x, len(self.state_names)), self._zarr(z),
                  self.kernel_inputs(t, x, u, z) if self.feedthrough else _EMPTY, k.params, y)
        return self.unpack_outputs(y)

    def derivatives(self, t: float, x: np.ndarray, u: Mapping[str, Any], z: np.ndarray | None = None) -> np.ndarray:
        if not self.state_names:
            return np.zeros(0)
        k = self.compiled()
        xa = self._arr(x, len(self.state_names))
        dx = np.empty(xa.size)
        k.derivatives(float(t), xa, self._zarr(z), self.kernel_inputs(t, xa, u, z), k.params, dx)
        return dx

    def update(self, t: float, x: np.ndarray, u: Mapping[str, Any], z: np.ndarray | None = None) -> np.ndarray:
        if not self.discrete_state_names:
            return np.zeros(0)
        k = self.compiled()
        za = self._zarr(z)
        z_new = za.copy()
        k.update(float(t), self._arr(x, len(self.state_names)), za, self.kernel_inputs(t, x, u, za), k.params, z_new)
        return z_new


def cached_module(name: str):
    """The generated module ``name`` (written by :func:`compile_source` in this or an earlier
    process), imported from :func:`cache_dir`; used by generated code to import generated kernels."""
    if name in _MODULES:
        return _MODULES[name]
    if name in sys.modules:
        return sys.modules[name]
    path = cache_dir() / f"{name}.py"
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    _MODULES[name] = module
    return module


_FINGERPRINT: list[str] = []


def package_fingerprint() -> str:
    """A hash of the package's source files: generated modules carry it in their name, so code
    compiled against an older version of a kernel is never reused (numba's cache checks only a
    function's own file, not the kernels it calls)."""
    if not _FINGERPRINT:
        h = hashlib.sha1()
        root = Path(__file__).resolve().parent.parent
        for f in sorted(root.rglob("*.py")):
            h.update(f.relative_to(root).as_posix().encode())
            h.update(f.read_bytes())
        _FINGERPRINT.append(h.hexdigest()[:12])
    return _FINGERPRINT[0]


def _install_cache_stamp() -> None:
    """Make numba's cache of every package kernel stale when any package source file changes.

    numba checks only the stamp of a function's own file; a kernel that calls (and inlines) a
    kernel or a constant of another module — the feedback-linearising law (2.46) calls
    ``complex_terms_mass_apply``, which reads the complex model's parameter layout — would otherwise keep machine
    code compiled against the old version after that module changed (observed: the law read the
    complex model's parameter vector with an outdated layout and the Chapter 2 loop diverged). The
    stamp of files inside the package becomes (numba's own stamp, :func:`package_fingerprint`);
    the cache stays where numba puts it (``NUMBA_CACHE_DIR`` or ``__pycache__``) and a stale
    index is simply overwritten.
    """
    try:
        from numba.core import caching
    except ImportError:  # pragma: no cover - numba is a dependency
        return
    if getattr(caching.CacheImpl, "_uwsnake_stamp", False):
        return
    root = str(Path(__file__).resolve().parent.parent) + os.sep

    class _PackageStamp:
        def get_source_stamp(self):
            return (super().get_source_stamp(), package_fingerprint())

        @classmethod
        def from_function(cls, py_func, py_file):
            if not os.path.abspath(py_file).startswith(root):
                return None
            return super().from_function(py_func, py_file)

    class _UserDir(_PackageStamp, caching.UserProvidedCacheLocator):
        pass

    class _InTree(_PackageStamp, caching.InTreeCacheLocator):
        pass

    caching.CacheImpl._locator_classes = [_UserDir, _InTree, *caching.CacheImpl._locator_classes]
    caching.CacheImpl._uwsnake_stamp = True


if NUMBA_AVAILABLE:
    _install_cache_stamp()
