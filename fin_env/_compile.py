"""One switch for compiling the numeric hot loops.

The hot loops are written once, as plain Python over flat float64 arrays, in the subset numba compiles. By default
they are compiled with ``numba.njit(cache=True)``; set ``FIN_ENV_JIT=0`` (or numba's own ``NUMBA_DISABLE_JIT=1``)
before importing ``fin_env`` to run the readable Python reference instead. Tests compare the two paths.

Compiled functions follow NumPy's floating-point error model (a division by zero gives ±inf or nan, as it does for
the NumPy scalars the Python reference computes with) rather than raising. Besides matching the reference, this
keeps the hot loop free of exception branches, which would otherwise stop numba from pruning the reference counting
of the array arguments of every call (about half the cost of a substep).

``jit(inline=True)`` inlines a small helper into its callers at numba's IR level; ``jit(parallel=True)`` compiles a
kernel twice, with ``prange`` loops over vehicles run in parallel and run serially on the calling thread, and
``threads_for(n_rows)`` picks the serial one for small batches (``prange`` is ``range`` in the Python reference);
``launch_parallel_threads`` starts the thread pool with sleeping rather than spinning idle workers. A parallel loop
that needs large scratch arrays takes them per thread (``thread_id``, ``max_threads``) rather than allocating them per
iteration: a freed allocation of more than 128 KiB can make glibc give the memory back and fault it in again.
Per-row loops pass rows as ``row_view(a, v)`` and scratch as ``borrow(a)`` (with ``retain`` of the owner after its
last use): views without reference counting, whose atomic updates otherwise stall the vector code around them.
"""

from __future__ import annotations

import os
import threading
import types
from collections.abc import Callable
from typing import Any, TypeVar, cast, overload

F = TypeVar("F", bound=Callable[..., Any])

JIT_ENABLED = os.environ.get("FIN_ENV_JIT", "1") not in ("0", "false", "no")

prange: Any  # numba.prange when compiling, the built-in range in the Python reference
thread_id: Any  # the calling thread's index in numba's pool (0 … max_threads() − 1); 0 in the Python reference
if JIT_ENABLED:
    import numba

    from fin_env._cache import install_cache_locator

    install_cache_locator()  # before the first @jit: every cached function of ours is keyed on the source hash
    prange = numba.prange
    thread_id = numba.get_thread_id
else:
    prange = range

    def thread_id() -> int:
        return 0


def max_threads() -> int:
    """How many threads a parallel loop can run on (numba's pool size): the bound of ``thread_id``."""
    return int(numba.config.NUMBA_NUM_THREADS) if JIT_ENABLED else 1  # type: ignore[attr-defined]


@overload
def jit(func: F) -> F: ...


@overload
def jit(*, inline: bool = False, parallel: bool = False) -> Callable[[F], F]: ...


def jit(func: F | None = None, *, inline: bool = False, parallel: bool = False) -> F | Callable[[F], F]:
    """Compile ``func`` in nopython mode with an on-disk cache (or leave it as the Python reference).

    Args:
        func: the function, when used as a bare ``@jit``.
        inline: inline into every caller at numba's IR level (for small helpers that take arrays).
        parallel: compile ``prange`` loops as parallel loops, and a serial twin for small batches (``ParallelKernel``).

    Returns:
        The compiled function, or a decorator when called with options only.
    """
    if func is None:
        return lambda f: _compile(f, inline, parallel)
    return _compile(func, inline, parallel)


def _compile(func: F, inline: bool, parallel: bool) -> F:
    if not JIT_ENABLED:
        return func
    options: dict[str, Any] = {"cache": True, "nogil": True, "error_model": "numpy"}
    if inline:
        options["inline"] = "always"
    if parallel:
        return cast(F, ParallelKernel(func, options))
    return cast(F, numba.njit(**options)(func))


class _Serial(threading.local):
    active = False  # inside threads_for of a small batch, on this thread


_SERIAL = _Serial()


class ParallelKernel:
    """A kernel with ``prange`` loops, compiled parallel and serial (the serial one runs inside small ``threads_for``).

    Even on one thread a parallel loop enters the threading layer (an OpenMP region, a few microseconds) and is
    sandwiched by thread-count switches; the serial twin is a plain loop. It is compiled from a copy of the function
    named ``<name>__serial`` so that the two keep separate on-disk cache entries. Like a numba dispatcher, a
    ``ParallelKernel`` is called from Python, not from other compiled code.

    The first call starts numba's thread pool (``launch_parallel_threads``): either twin may call ``thread_id``, which
    reads the threading layer, and code loaded from the on-disk cache does not start it (a vector env of one vehicle,
    whose plant starts no threads, crashed on its first step with a warm cache).
    """

    _threads_launched = False  # one launch per process, for every kernel

    def __init__(self, func: Callable[..., Any], options: dict[str, Any]) -> None:
        self.py_func = func
        self.parallel = numba.njit(parallel=True, **options)(func)
        twin = types.FunctionType(func.__code__, func.__globals__, f"{func.__name__}__serial", func.__defaults__)
        twin.__qualname__ = f"{func.__qualname__}__serial"
        twin.__module__ = func.__module__
        self.serial = numba.njit(**options)(twin)
        self.__doc__ = func.__doc__
        self.__name__ = func.__name__
        self.__qualname__ = func.__qualname__
        self.__module__ = func.__module__
        self.__wrapped__ = func

    def __call__(self, *args: Any) -> Any:
        """Run the serial twin inside ``threads_for`` of a small batch, else the parallel kernel."""
        if not ParallelKernel._threads_launched:
            launch_parallel_threads()
            ParallelKernel._threads_launched = True
        return (self.serial if _SERIAL.active else self.parallel)(*args)


def launch_parallel_threads() -> None:
    """Start numba's thread pool now, with workers that sleep between parallel loops unless the user chose otherwise.

    GNU OpenMP (numba's default threading layer) lets idle workers spin. When other processes or threads compete for
    the cores (a training loop, a second env), the spinning takes the CPU from the threads that have work: a batch of
    64 vehicles then ran 4–10× slower than on one thread. ``OMP_WAIT_POLICY`` is read once, when the OpenMP library
    loads, so it is set to ``PASSIVE`` only around the launch and then removed again: an OpenMP runtime loaded later
    (torch ships its own) sees the user's environment. Nothing changes if the pool already runs or the user has set
    ``OMP_WAIT_POLICY`` or ``GOMP_SPINCOUNT``; in the Python reference this does nothing.
    """
    if not JIT_ENABLED:
        return
    if "OMP_WAIT_POLICY" in os.environ or "GOMP_SPINCOUNT" in os.environ:
        numba.get_num_threads()
        return
    os.environ["OMP_WAIT_POLICY"] = "PASSIVE"
    try:
        numba.get_num_threads()  # launches the threading layer (and loads its OpenMP library) if not running yet
    finally:
        del os.environ["OMP_WAIT_POLICY"]


SERIAL_BELOW = 128  # batches smaller than this run their kernels' serial twins on the calling thread


class threads_for:  # noqa: N801  (used as a function: ``with threads_for(n):``)
    """Run the enclosed ``ParallelKernel`` calls serially when the batch has fewer than ``SERIAL_BELOW`` rows.

    Waking numba's sleeping workers costs tens of microseconds per parallel loop, more than a small batch's work
    (a vector env of 8 vehicles steps 2.6× faster on one thread); large batches keep every thread. A plain class
    rather than a generator-based context manager: it is entered on every vector-env step (0.3 against 2.5 µs).
    """

    __slots__ = ("_switch",)

    def __init__(self, n_rows: int) -> None:
        self._switch = JIT_ENABLED and n_rows < SERIAL_BELOW and not _SERIAL.active

    def __enter__(self) -> None:
        if self._switch:
            _SERIAL.active = True

    def __exit__(self, *exc: object) -> None:
        if self._switch:
            _SERIAL.active = False


def _python_row(array: Any, index: int) -> Any:
    return array[index]


def _python_borrow(array: Any) -> Any:
    return array


# Views that compiled code does not reference-count. A view of an array (a row a[i], a slice) takes a reference to
# the array's memory, and numba counts it with atomic updates (lock-prefixed instructions, which also wait for the
# core's pending stores): in the vector env's per-vehicle loops these were about 4 % of a step's samples. A
# borrowed view has no memory-info pointer, so its reference counting does nothing; it must not outlive the array it
# views (in the fused kernels the arrays outlive the call). In the Python reference both are the plain view or the
# array.
row_view: Any  # row_view(a, i): a[i] of an array of ndim ≥ 2, borrowed
borrow: Any  # borrow(a): the whole array a, borrowed (for scratch arrays passed to many calls); see retain
if JIT_ENABLED:
    from numba.core import cgutils
    from numba.core import types as nb_types
    from numba.extending import intrinsic
    from numba.np.arrayobj import make_array

    @intrinsic
    def _borrowed_row(typingctx: Any, array: Any, index: Any) -> Any:
        if not isinstance(array, nb_types.Array) or array.ndim < 2 or not isinstance(index, nb_types.Integer):
            return None
        row_type = array.copy(ndim=array.ndim - 1, layout="C" if array.layout == "C" else "A")

        def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
            parent_type = signature.args[0]
            parent = make_array(parent_type)(context, builder, args[0])
            index_value = context.cast(builder, args[1], signature.args[1], nb_types.intp)
            shape = cgutils.unpack_tuple(builder, parent.shape)
            strides = cgutils.unpack_tuple(builder, parent.strides)
            data = cgutils.pointer_add(builder, parent.data, builder.mul(index_value, strides[0]))
            out = make_array(signature.return_type)(context, builder)
            context.populate_array(
                out,
                data=builder.bitcast(data, out.data.type),
                shape=cgutils.pack_array(builder, shape[1:]),
                strides=cgutils.pack_array(builder, strides[1:]),
                itemsize=parent.itemsize,
                meminfo=None,
                parent=None,
            )
            return out._getvalue()

        return row_type(array, index), codegen

    @intrinsic
    def _borrowed(typingctx: Any, array: Any) -> Any:
        if not isinstance(array, nb_types.Array):
            return None

        def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
            array_type = signature.args[0]
            parent = make_array(array_type)(context, builder, args[0])
            out = make_array(signature.return_type)(context, builder)
            context.populate_array(
                out,
                data=parent.data,
                shape=parent.shape,
                strides=parent.strides,
                itemsize=parent.itemsize,
                meminfo=None,
                parent=None,
            )
            return out._getvalue()

        return array(array), codegen

    row_view = _borrowed_row
    borrow = _borrowed
else:
    row_view = _python_row
    borrow = _python_borrow


def retain(*arrays: Any) -> None:
    """Keep arrays alive to this point of a compiled function: after the last use of views ``borrow``ed from them.

    Compiled code releases an array after its last use; a borrowed view does not hold it, so the owner of a
    borrowed scratch array is passed here at the end of the function that borrows from it.
    """


if JIT_ENABLED:
    retain = numba.njit(cache=True, nogil=True)(retain)
