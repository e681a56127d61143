"""numba for the compiled kernels: whether it is installed, and compiling a kernel once.

The kernels (`envs.fused`, `systems.car_like_kernels`, `systems.space_robot_kernels`) are
plain Python functions of rows and scalars; numba compiles them on first use and keeps the
machine code in its on-disk cache next to the source. numba is imported only then, so
`import nonholonomic_envs` stays fast, and without numba every caller keeps its numpy path.
"""

from __future__ import annotations

import functools
import importlib.util
from typing import Any, Callable

__all__ = ["numba_available", "compiled"]


@functools.cache
def numba_available() -> bool:
    return importlib.util.find_spec("numba") is not None


@functools.cache
def compiled(fn: Callable[..., Any]) -> Callable[..., Any]:
    """fn compiled by numba (no fast-math: the IEEE operations as written), once per process.

    Division follows numpy's error model (x / 0 is inf or nan, as in the numpy methods each
    kernel reproduces) instead of Python's ZeroDivisionError check, which is also what lets
    LLVM vectorize a loop that divides (a loop with an exception exit cannot be)."""
    import numba

    return numba.njit(cache=True, nogil=True, error_model="numpy")(fn)
