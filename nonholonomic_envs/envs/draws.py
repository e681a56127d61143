"""Uniform draws for many sub-envs, each from its own generator, in one call.

The vector env keeps one `np.random.Generator` per sub-env, so that sub-env i reproduces
`gym.make(ID)` reset with seed s + i; an autoreset of all 4096 sub-envs of a batch then costs
4096 calls of `rng.random(n)`, ~5 ms of interpreter time every episode length. `RowDraws`
makes the same draws from compiled code (`envs.draws_kernel`): each generator's own C
`next_double`, which is what `Generator.random` calls per float64, on its own state. The
values are the same and every generator is left in the state `random` would leave it in
(tests/envs/test_draws.py checks both against `rng.random`, for several bit generators).

A generator is taken by identity: the function and state address of sub-env i are looked up
when sub-env i's generator changes (a seeded reset makes a new one, a user may assign one),
and the generator is referenced while its address is used, so it cannot be freed under it.
The generators' locks are not taken (a vector env is stepped by one thread). Without numba
the draws are the `rng.random(n)` calls themselves.
"""

from __future__ import annotations

import ctypes
from typing import Sequence

import numpy as np

from nonholonomic_envs.jit import numba_available
from nonholonomic_envs.pickling import Rebuildable

__all__ = ["RowDraws"]


class RowDraws(Rebuildable):
    """`random(rngs, idx, k)` = np.stack([rngs[i].random(k) for i in idx]), batched.

    Pickled or deep-copied without its address cache (`_derived`): the copy's generators
    live elsewhere, so it looks their addresses up again on its first draw."""

    _derived = ("_owner", "_fn", "_state", "_kernel")

    def __init__(self, num_envs: int) -> None:
        self.num_envs = num_envs
        self._rebuild()

    def _rebuild(self) -> None:
        num_envs = self.num_envs
        self._owner: list[np.random.Generator | None] = [None] * num_envs
        self._fn = np.zeros(num_envs, dtype=np.uintp)
        self._state = np.zeros(num_envs, dtype=np.uintp)
        self._kernel = None  # imported (numba) on the first draw

    def random(self, rngs: Sequence[np.random.Generator], idx: np.ndarray, k: int) -> np.ndarray:
        """(len(idx), k) doubles in [0, 1): row j is `rngs[idx[j]].random(k)`, in that order."""
        idx = np.asarray(idx, dtype=np.intp)
        if self._kernel is None:
            if not numba_available():
                return np.stack([rngs[i].random(k) for i in idx]) if len(idx) else np.empty((0, k))
            from nonholonomic_envs.envs.draws_kernel import random_rows

            self._kernel = random_rows
        owner = self._owner
        for i in idx.tolist():
            rng = rngs[i]
            if owner[i] is not rng:
                iface = rng.bit_generator.ctypes
                self._fn[i] = ctypes.cast(iface.next_double, ctypes.c_void_p).value
                self._state[i] = iface.state_address
                owner[i] = rng
        out = np.empty((len(idx), k))
        self._kernel(self._fn, self._state, idx, out)
        return out
