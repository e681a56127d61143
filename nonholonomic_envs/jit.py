"""numba for the compiled kernels: whether it is installed, and compiling a kernel once.

The hand-written kernel (`envs.draws_kernel`) is a function of rows and scalars, compiled with
`KERNEL_OPTIONS`; numba compiles them on first use and keeps the machine code in its on-disk
cache next to the source. The kernel modules (or `compiled`) are imported only then, so
`import nonholonomic_envs` stays fast, and without numba every caller keeps its numpy path.
"""

from __future__ import annotations

import functools
import importlib.util
from typing import Any, Callable

__all__ = ["numba_available", "compiled", "KERNEL_OPTIONS", "INLINE_OPTIONS"]

#: numba options of every kernel: on-disk cache, no GIL, and numpy's error model (x / 0 is
#: inf or nan, as in the numpy methods each kernel reproduces, instead of Python's
#: ZeroDivisionError check, which is also what lets LLVM vectorize a loop that divides: a
#: loop with an exception exit cannot be). No fast-math: the IEEE operations as written.
KERNEL_OPTIONS: dict[str, Any] = dict(cache=True, nogil=True, error_model="numpy")
#: helpers inlined into the kernels (numba IR inlining: no call, the caller stays vectorizable)
INLINE_OPTIONS: dict[str, Any] = dict(KERNEL_OPTIONS, inline="always")


@functools.cache
def numba_available() -> bool:
    return importlib.util.find_spec("numba") is not None


@functools.cache
def compiled(fn: Callable[..., Any]) -> Callable[..., Any]:
    """fn compiled by numba with `KERNEL_OPTIONS`, once per process."""
    import numba

    return numba.njit(**KERNEL_OPTIONS)(fn)
