"""Calling one CasADi-generated C function through ``ctypes`` with preallocated numpy buffers.

A library is opened once per path (``ctypes.CDLL``); a ``CompiledFunction`` reads a function's
metadata from the library's own API (``<f>_n_in``, ``<f>_name_in``, ``<f>_sparsity_in``,
``<f>_work``, ...), and a ``Workspace`` holds everything one call needs: the work arrays
``arg``/``res``/``iw``/``w``, a checked-out memory id, and one float64 buffer per input and
output (its nonzeros, column-major) whose address sits in ``arg``/``res`` from the start. A call
is then the copies into the input buffers and ONE foreign call, with no allocation; ``ctypes``
releases the GIL during it, so workspaces of different threads run in parallel.

    f = CompiledFunction(library, "ctr_pcs_warm_step")
    ws = f.local()                   # this thread's workspace (``f.workspace()``: a new one)
    ws.set_input("q", q); ...; ws.run()
    ws.out("jacobian")               # (nrow, ncol): a view of a dense output, a scatter of a sparse one

Rules the generated code imposes, kept here:

* **Re-entrancy.** The generated functions keep no mutable static data (``<f>_checkout`` hands
  out memory ids, ``<f>_release`` takes them back), so concurrent calls are safe as long as each
  has its own ``arg``/``res``/``iw``/``w``: one ``Workspace`` per thread (``local()``). A
  ``Workspace`` itself is not thread-safe. CasADi's generated checkout/release are not
  thread-safe for functions that do carry memory (an unlocked counter), so they run under one
  lock per function.
* **Sparsity.** An output may be sparse (e.g. the ``states`` matrix has structural zeros): its
  buffer holds nonzeros only, and ``Sparsity.dense`` scatters them; reshaping would be wrong.
* **No aliasing.** A generated function reads its inputs while it writes its outputs, so an
  output buffer must never overlap an input buffer (``bind_input``/``bind_output`` refuse it).
  ``bind_output(i, None)`` skips output ``i`` (the generated code checks ``if (res[i])``).
"""

from __future__ import annotations

import ctypes
import threading
import weakref
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np

_LIBRARIES: dict[str, ctypes.CDLL] = {}
_LIBRARIES_LOCK = threading.Lock()
_EVAL_ARGTYPES = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int]


def open_library(path) -> ctypes.CDLL:
    """The one ``ctypes.CDLL`` of the library at ``path`` (opened on first use, then shared).
    A rebuilt library has a new hashed folder, so a handle is never stale."""
    key = str(Path(path).resolve())
    with _LIBRARIES_LOCK:
        if key not in _LIBRARIES:
            _LIBRARIES[key] = ctypes.CDLL(key)
        return _LIBRARIES[key]


def casadi_int_type(library: ctypes.CDLL, symbol: str):
    """The ctypes type of ``casadi_int`` in ``library``: the generated file exports
    ``<prefix>_casadi_int_size()`` under the CodeGenerator's name, a prefix of every symbol;
    without it, CasADi's default ``long long int``."""
    parts = symbol.split("_")
    for k in range(len(parts), 0, -1):
        getter = getattr(library, "_".join(parts[:k]) + "_casadi_int_size", None)
        if getter is not None:
            getter.restype, getter.argtypes = ctypes.c_int, []
            return {8: ctypes.c_longlong, 4: ctypes.c_int32}[getter()]
    return ctypes.c_longlong


@dataclass(frozen=True)
class Sparsity:
    """A CasADi compressed-column pattern: ``colind`` (ncol + 1) and ``row`` (nnz)."""

    nrow: int
    ncol: int
    colind: np.ndarray = field(repr=False)
    row: np.ndarray = field(repr=False)

    @property
    def nnz(self) -> int:
        return int(self.colind[-1])

    @property
    def is_dense(self) -> bool:
        return self.nnz == self.nrow * self.ncol

    @cached_property
    def columns(self) -> np.ndarray:
        """The column of every nonzero."""
        return np.repeat(np.arange(self.ncol), np.diff(self.colind))

    @staticmethod
    def read(pointer: int, int_type) -> "Sparsity":
        """The pattern a generated ``<f>_sparsity_in/out`` returns: {nrow, ncol, 1} is dense,
        else {nrow, ncol, colind..., row...}."""
        sp = ctypes.cast(pointer, ctypes.POINTER(int_type))
        nrow, ncol = int(sp[0]), int(sp[1])
        if sp[2] == 1:  # colind[0] of a compressed pattern is 0: 1 is the dense flag
            colind = np.arange(0, (ncol + 1) * nrow, nrow, dtype=np.int64) if nrow else np.zeros(ncol + 1, np.int64)
            return Sparsity(nrow, ncol, colind, np.tile(np.arange(nrow, dtype=np.int64), ncol))
        colind = np.array([sp[2 + j] for j in range(ncol + 1)], dtype=np.int64)
        row = np.array([sp[3 + ncol + k] for k in range(int(colind[-1]))], dtype=np.int64)
        return Sparsity(nrow, ncol, colind, row)

    def dense(self, nonzeros: np.ndarray) -> np.ndarray:
        """The (nrow, ncol) value of ``nonzeros``: a column-major view if dense, else a new
        array with the nonzeros scattered into zeros."""
        if self.is_dense:
            return nonzeros.reshape((self.nrow, self.ncol), order="F")
        out = np.zeros((self.nrow, self.ncol))
        out[self.row, self.columns] = nonzeros
        return out

    def nonzeros(self, value) -> np.ndarray:
        """The nonzeros (CasADi order) of ``value``: a (nrow, ncol) array, or a vector of nnz."""
        value = np.asarray(value, dtype=float)
        if value.ndim <= 1 and value.size == self.nnz:
            return value.reshape(-1)
        if value.size != self.nrow * self.ncol:
            raise ValueError(f"expected {self.nrow}x{self.ncol} values or {self.nnz} nonzeros, got shape {value.shape}")
        value = value.reshape((self.nrow, self.ncol), order="F") if value.ndim < 2 else value
        return value.reshape(-1, order="F") if self.is_dense else value[self.row, self.columns]


class CompiledFunction:
    """One generated function of a shared library, called through ctypes.

    ``library_path``: the ``.so``; ``symbol``: the function's C name. Metadata: ``n_in``,
    ``n_out``, ``name_in``, ``name_out``, ``sparsity_in``, ``sparsity_out`` and ``sizes``
    (sz_arg, sz_res, sz_iw, sz_w). ``workspace()`` makes a new workspace, ``local()`` returns
    the calling thread's (made on first use), ``__call__`` is a convenience call on it.
    """

    def __init__(self, library_path, symbol: str):
        self.library_path = Path(library_path)
        self.symbol = symbol
        library = open_library(library_path)
        self.casadi_int = int_type = casadi_int_type(library, symbol)

        def get(suffix, restype, argtypes):
            function = getattr(library, symbol + suffix)
            function.restype, function.argtypes = restype, argtypes
            return function

        self.eval = get("", ctypes.c_int, _EVAL_ARGTYPES)
        self._checkout = get("_checkout", ctypes.c_int, [])
        self._release = get("_release", None, [ctypes.c_int])
        name_in, name_out = (get(s, ctypes.c_char_p, [int_type]) for s in ("_name_in", "_name_out"))
        sp_in, sp_out = (get(s, ctypes.c_void_p, [int_type]) for s in ("_sparsity_in", "_sparsity_out"))
        self.n_in, self.n_out = int(get("_n_in", int_type, [])()), int(get("_n_out", int_type, [])())
        self.name_in = [name_in(i).decode() for i in range(self.n_in)]
        self.name_out = [name_out(i).decode() for i in range(self.n_out)]
        self.sparsity_in = [Sparsity.read(sp_in(i), int_type) for i in range(self.n_in)]
        self.sparsity_out = [Sparsity.read(sp_out(i), int_type) for i in range(self.n_out)]
        sizes = [int_type() for _ in range(4)]
        if get("_work", ctypes.c_int, [ctypes.POINTER(int_type)] * 4)(*sizes):
            raise RuntimeError(f"{symbol}_work failed")
        self.sizes = tuple(int(s.value) for s in sizes)
        get("_incref", None, [])()
        # decref when this object goes (not at interpreter exit, after the library is gone).
        self._finalizer = weakref.finalize(self, get("_decref", None, []))
        self._thread_local = threading.local()
        self.memory_lock = threading.Lock()

    def index_in(self, name) -> int:
        """Position of input ``name`` (a name or already an index)."""
        return name if isinstance(name, int) else self.name_in.index(name)

    def index_out(self, name) -> int:
        """Position of output ``name`` (a name or already an index)."""
        return name if isinstance(name, int) else self.name_out.index(name)

    def checkout(self) -> int:
        with self.memory_lock:
            mem = self._checkout()
        if mem < 0:
            raise RuntimeError(f"{self.symbol}_checkout failed (no free memory)")
        return mem

    def release(self, mem: int) -> None:
        with self.memory_lock:
            self._release(mem)

    def workspace(self) -> "Workspace":
        """A new workspace (for one thread at a time)."""
        return Workspace(self)

    def local(self) -> "Workspace":
        """The calling thread's workspace, made on first use."""
        workspace = getattr(self._thread_local, "workspace", None)
        if workspace is None:
            workspace = self._thread_local.workspace = Workspace(self)
        return workspace

    def __call__(self, *inputs) -> tuple:
        """One call on this thread's workspace with ``inputs`` (dense values or nonzeros, in
        order); returns copies of every output as (nrow, ncol) arrays."""
        workspace = self.local()
        for i, value in enumerate(inputs):
            workspace.set_input(i, value)
        workspace.run()
        return tuple(np.array(workspace.out(i)) for i in range(self.n_out))

    def __repr__(self):
        ins = ", ".join(f"{n}[{s.nrow}x{s.ncol}]" for n, s in zip(self.name_in, self.sparsity_in))
        outs = ", ".join(f"{n}[{s.nrow}x{s.ncol}]" for n, s in zip(self.name_out, self.sparsity_out))
        return f"CompiledFunction({self.symbol}: ({ins}) -> ({outs}))"


def pointer_tables(function: CompiledFunction) -> tuple:
    """Fresh ``arg`` and ``res`` pointer tables of ``function``'s work sizes."""
    sz_arg, sz_res = function.sizes[:2]
    return (ctypes.c_void_p * max(sz_arg, 1))(), (ctypes.c_void_p * max(sz_res, 1))()


class Workspace:
    """Work memory and I/O buffers of one function, for ONE thread.

    ``inputs[i]`` / ``outputs[i]``: float64 vectors of the i-th input's / output's nonzeros;
    their addresses sit in ``arg`` / ``res``. ``bind_input`` / ``bind_output`` point a slot at a
    caller's C-contiguous float64 array instead (a block of a result array, say) and ``None``
    restores the own buffer (input) or skips the output. ``run()`` is one foreign call.
    """

    def __init__(self, function: CompiledFunction):
        self.function = f = function
        self.arg, self.res = pointer_tables(f)
        sz_iw, sz_w = f.sizes[2:]
        self.iw = np.zeros(max(sz_iw, 1), dtype=np.int64 if ctypes.sizeof(f.casadi_int) == 8 else np.int32)
        self.w = np.zeros(max(sz_w, 1))
        self.inputs = [np.zeros(s.nnz) for s in f.sparsity_in]
        self.outputs = [np.zeros(s.nnz) for s in f.sparsity_out]
        self._bound_in = list(self.inputs)   # what each slot points at (kept alive while bound)
        self._bound_out = list(self.outputs)
        for i, buffer in enumerate(self.inputs):
            self.arg[i] = buffer.ctypes.data
        for i, buffer in enumerate(self.outputs):
            self.res[i] = buffer.ctypes.data
        self.mem = f.checkout()
        self._finalizer = weakref.finalize(self, f.release, self.mem)
        # The whole foreign call, pre-bound: eval(arg, res, iw, w, mem).
        self.call_arguments = (ctypes.addressof(self.arg), ctypes.addressof(self.res), self.iw.ctypes.data,
                               self.w.ctypes.data, self.mem)
        self._eval = f.eval

    def run(self) -> None:
        """One call with what the bound input buffers hold; raises on a nonzero status."""
        if self._eval(*self.call_arguments):
            raise RuntimeError(f"{self.function.symbol} returned a nonzero status")

    def set_input(self, i, value) -> None:
        """Copy ``value`` (dense, or its nonzeros) into input ``i``'s own buffer."""
        i = self.function.index_in(i)
        self.inputs[i][:] = self.function.sparsity_in[i].nonzeros(value)

    def out(self, i) -> np.ndarray:
        """Output ``i`` as (nrow, ncol): a view of a dense output's buffer (valid until the next
        call), a new array for a sparse one."""
        i = self.function.index_out(i)
        return self.function.sparsity_out[i].dense(self._bound_out[i])

    @staticmethod
    def _checked(array, size: int) -> np.ndarray:
        if not (isinstance(array, np.ndarray) and array.dtype == np.float64 and array.flags.c_contiguous
                and array.size == size):
            raise ValueError(f"need a C-contiguous float64 array of {size} numbers")
        return array

    def bind_input(self, i, array) -> None:
        """Point input ``i`` at ``array`` (None: back to the own buffer)."""
        i = self.function.index_in(i)
        array = self.inputs[i] if array is None else self._checked(array, self.function.sparsity_in[i].nnz)
        if any(out is not None and np.may_share_memory(array, out) for out in self._bound_out):
            raise ValueError(f"input {self.function.name_in[i]} would alias an output buffer")
        self._bound_in[i] = array
        self.arg[i] = array.ctypes.data

    def bind_output(self, i, array) -> None:
        """Point output ``i`` at ``array``; None skips the output (not computed into anything)."""
        i = self.function.index_out(i)
        if array is not None:
            self._checked(array, self.function.sparsity_out[i].nnz)
            if any(np.may_share_memory(array, bound) for bound in self._bound_in):
                raise ValueError(f"output {self.function.name_out[i]} would alias an input buffer")
        self._bound_out[i] = array
        self.res[i] = None if array is None else array.ctypes.data

    def restore_output(self, i) -> None:
        """Point output ``i`` back at its own buffer."""
        self.bind_output(i, self.outputs[self.function.index_out(i)])

    def close(self) -> None:
        """Release the memory id now (otherwise when the workspace is collected)."""
        self._finalizer()
