"""Compiled draws from many numpy generators in one loop (imported lazily by `envs.draws`).

Every numpy `BitGenerator` exposes, through its `ctypes` interface, the C function that
`Generator.random` calls for each float64 (`next_double`) and the address of the state that
function advances. Calling it directly from compiled code gives the values `random` gives
and advances the generator exactly as `random` would, without a Python call per generator.
This module imports numba at import time.
"""

from __future__ import annotations

import numba
import numpy as np
from llvmlite import ir
from numba import types
from numba.core.extending import intrinsic

from nonholonomic_envs.jit import KERNEL_OPTIONS

__all__ = ["random_rows"]


@intrinsic
def _next_double(typingctx, fn, state):  # pragma: no cover - compiled
    """`double next_double(void *state)` called through the function pointer `fn` (uintp).

    The pointers are run-time arguments, never constants baked into the machine code, so
    numba's on-disk cache stays valid across processes."""
    sig = types.float64(types.uintp, types.uintp)

    def codegen(context, builder, signature, args):
        vptr = ir.IntType(8).as_pointer()
        fnty = ir.FunctionType(ir.DoubleType(), [vptr])
        f = builder.inttoptr(args[0], fnty.as_pointer())
        return builder.call(f, [builder.inttoptr(args[1], vptr)])

    return sig, codegen


@numba.njit(**KERNEL_OPTIONS)
def random_rows(fns: np.ndarray, states: np.ndarray, idx: np.ndarray, out: np.ndarray) -> None:  # pragma: no cover - compiled
    """out[j, :] = the next out.shape[1] doubles of generator idx[j] (function fns[i], state states[i])."""
    k = out.shape[1]
    for j in range(idx.shape[0]):
        i = idx[j]
        f = fns[i]
        s = states[i]
        for c in range(k):
            out[j, c] = _next_double(f, s)
