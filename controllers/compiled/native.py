"""What compiled code reaches outside itself: a monotonic clock and DAQP's C entry point.

Both are numba *intrinsics* (LLVM IR written here), so every function that uses them
can still be cached on disk (``cache=True``): numba refuses to cache a function that
holds a ctypes pointer as a "dynamic global", so the DAQP entry point's address is an
ordinary integer argument, turned into a function pointer inside the compiled code.

- :func:`monotonic_ns`: ``clock_gettime(CLOCK_MONOTONIC)`` [ns], the clock behind
  ``time.perf_counter_ns`` on Linux, read from compiled code (about 20 ns a read).
- :func:`call_void3`: calls the C function at an address with three pointers.
- :func:`prefetch`: a cache hint for an array element (``llvm.prefetch``).
- :class:`DAQP`: the address of ``daqp_quadprog`` in the ``daqp`` extension module and
  its ``DAQPSettings`` as a buffer (DAQP 0.11 layouts, METHODS.md 4.5).
"""

from __future__ import annotations

import ctypes
import sys
from collections.abc import Callable
from dataclasses import dataclass
from importlib.metadata import version
from typing import Any, cast

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic
from numpy.typing import NDArray

from controllers.base import ControllerError
from controllers.compiled.cache import check_cache

CLOCK_MONOTONIC = 1  # <time.h> on Linux
DAQP_VERSION = "0.11"  # the struct layouts below are DAQP 0.11's (csrc/include/types.h, api.h)

# DAQPProblem: int n, m, ms; (pad); double *H, *f, *A, *bupper, *blower; int *sense,
# *break_points; int nh, problem_type: 80 bytes, 10 words of 8 bytes.
PROBLEM_WORDS = 10
# DAQPResult: double *x, *lam; double fval, soft_slack; int exitflag, iter, nodes; (pad);
# double solve_time, setup_time: 64 bytes.
RESULT_WORDS = 8
RESULT_FVAL, RESULT_FLAGS, RESULT_SOLVE_TIME, RESULT_SETUP_TIME = 2, 4, 6, 7
# DAQPSettings: 17 doubles' worth (136 bytes); primal_tol is the first field.
SETTINGS_WORDS = 17


@intrinsic
def _monotonic_ns(typingctx: Any) -> Any:
    """``clock_gettime(CLOCK_MONOTONIC)`` as int64 nanoseconds, from compiled code."""
    sig = types.int64()

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        i64, i32 = ir.IntType(64), ir.IntType(32)
        timespec = ir.LiteralStructType([i64, i64])
        fnty = ir.FunctionType(i32, [i32, timespec.as_pointer()])
        fn = cgutils.get_or_insert_function(builder.module, fnty, "clock_gettime")
        ts = cgutils.alloca_once(builder, timespec)
        builder.call(fn, [ir.Constant(i32, CLOCK_MONOTONIC), ts])
        sec = builder.load(cgutils.gep_inbounds(builder, ts, 0, 0))
        nsec = builder.load(cgutils.gep_inbounds(builder, ts, 0, 1))
        return builder.add(builder.mul(sec, ir.Constant(i64, 1_000_000_000)), nsec)

    return sig, codegen


@intrinsic
def _call_void3(typingctx: Any, address: Any, a: Any, b: Any, c: Any) -> Any:
    """``((void (*)(void*, void*, void*)) address)(a, b, c)``; all four are integers."""
    sig = types.void(types.intp, types.intp, types.intp, types.intp)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        ptr = ir.IntType(8).as_pointer()
        fnty = ir.FunctionType(ir.VoidType(), [ptr, ptr, ptr])
        fn = builder.inttoptr(args[0], fnty.as_pointer())
        builder.call(fn, [builder.inttoptr(x, ptr) for x in args[1:]])
        return context.get_dummy_value()

    return sig, codegen


@intrinsic
def _prefetch(typingctx: Any, ary: Any, index: Any) -> Any:
    """Hint the CPU to fetch ``ary[index]`` into every cache level (``llvm.prefetch``, a
    read); no effect on any value, never faults (an address past the end is harmless)."""
    sig = types.void(ary, types.intp)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        arr = context.make_array(signature.args[0])(context, builder, args[0])
        i8p, i32 = ir.IntType(8).as_pointer(), ir.IntType(32)
        fnty = ir.FunctionType(ir.VoidType(), [i8p, i32, i32, i32])
        fn = cgutils.get_or_insert_function(builder.module, fnty, "llvm.prefetch.p0")
        ptr = builder.bitcast(builder.gep(arr.data, [args[1]]), i8p)
        builder.call(fn, [ptr, ir.Constant(i32, 0), ir.Constant(i32, 3), ir.Constant(i32, 1)])
        return context.get_dummy_value()

    return sig, codegen


# the intrinsics as mypy should see them (numba resolves the same objects)
monotonic_ns = cast(Callable[[], int], _monotonic_ns)
call_void3 = cast(Callable[[int, int, int, int], None], _call_void3)
prefetch = cast(Callable[[Any, int], None], _prefetch)


@dataclass(frozen=True)
class DAQP:
    """DAQP's ``daqp_quadprog(DAQPResult*, DAQPProblem*, DAQPSettings*)`` for compiled code.

    quadprog: its address; settings: a ``DAQPSettings`` filled by DAQP's own
    ``daqp_default_settings`` with ``primal_tol`` set, as ``daqp.solve(...,
    primal_tol=tol)`` builds it. The compiled call therefore solves exactly what
    ``daqp.solve`` solves (the layout test checks it on known QPs).
    """

    quadprog: int
    settings: NDArray[np.float64]

    @classmethod
    def load(cls, primal_tol: float) -> DAQP:
        """The entry point and settings for ``primal_tol``, after ``check_cache`` (the
        kernels that call it are about to load)."""
        check_cache()
        try:
            import daqp
        except ImportError as exc:  # a project dependency; say so if it is missing
            raise ControllerError("impl=compiled needs daqp (pip install daqp)") from exc
        found = version("daqp")
        if not found.startswith(DAQP_VERSION + "."):
            raise ControllerError(
                f"impl=compiled calls DAQP's C routines with the struct layouts of DAQP "
                f"{DAQP_VERSION}; daqp {found} is installed (pip install 'daqp=={DAQP_VERSION}.*')"
            )
        if sys.byteorder != "little" or ctypes.sizeof(ctypes.c_void_p) != 8:
            raise ControllerError("impl=compiled needs a little-endian 64-bit platform")
        lib = ctypes.CDLL(daqp.__file__)
        settings = np.zeros(SETTINGS_WORDS)
        lib.daqp_default_settings(ctypes.c_void_p(settings.ctypes.data))
        settings[0] = float(primal_tol)
        address = ctypes.cast(lib.daqp_quadprog, ctypes.c_void_p).value
        assert address is not None
        return cls(int(address), settings)


@njit(cache=True)
def _read_clock(n: int) -> NDArray[np.int64]:
    out = np.empty(n, dtype=np.int64)
    for i in range(n):
        out[i] = monotonic_ns()
    return out


def clock_reads(n: int) -> NDArray[np.int64]:
    """n consecutive reads of :func:`monotonic_ns` [ns] (its cost is their spacing), by a
    kernel loaded after ``check_cache``."""
    check_cache()
    return _read_clock(n)
