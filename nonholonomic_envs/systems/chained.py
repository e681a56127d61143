"""One-chain form, chapter 7 section 7.8.1, eq. (7.45).

q = z = (z_1, ..., z_n), n >= 3; u = (u1, u2) (u1 is the generating input):

    zdot_1 = u1,  zdot_2 = u2,  zdot_k = z_{k-1} u1  (k = 3..n),               (7.45)

i.e. g1 = (1, 0, z_2, ..., z_{n-1}), g2 = (0, 1, 0, ..., 0). As Pfaffian constraints (7.2),
the n - 2 rows a_k^T = e_k^T - z_{k-1} e_1^T, k = 3..n: zdot_k - z_{k-1} zdot_1 = 0.

Exact integration. The system is nilpotent: under constant inputs (a, b) the flow is
polynomial in t,

    z_1(t) = z_1 + a t,
    z_k(t) = sum_{j=2}^{k} z_j (a t)^(k-j) / (k-j)!  +  b a^(k-2) t^(k-1) / (k-1)!,   k >= 2,

(induction on k: zdot_k = a z_{k-1}(t)), which `flow` implements; it is exact up to rounding.

Goal frame. The one-chain system is invariant under z_1 -> z_1 + c and under
z_k -> z_k + sum_{j=2}^{k} c_j z_1^(k-j)/(k-j)! (a transitive group of symmetries), so the
error with respect to a goal g,

    e_1 = z_1 - g_1,   e_k = z_k - sum_{j=2}^{k} g_j e_1^(k-j) / (k-j)!,   k >= 2,

is itself a chained-form state (edot obeys (7.45) with the same inputs) that vanishes exactly
at the goal: the analogue of the unicycle's SE(2) goal frame. For the goal 0, e = z.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import sympy as sp

from nonholonomic_envs.systems.base import Params, SymbolicModel, System

__all__ = ["ChainedForm", "ChainedFormParams"]


@dataclass(frozen=True)
class ChainedFormParams(Params):
    """The chained form has no physical parameters (its dimension n is a constructor argument)."""


def _free_orbit(g: np.ndarray, s: np.ndarray, n: int) -> np.ndarray:
    """Components 2..n of the point reached from g along g1 after z_1 advances by s: (..., n-1)."""
    out = np.zeros(np.broadcast_shapes(g.shape[:-1], np.shape(s)) + (n - 1,))
    for k in range(2, n + 1):
        acc = 0.0
        for j in range(2, k + 1):
            acc = acc + g[..., j - 1] * s ** (k - j) / math.factorial(k - j)
        out[..., k - 2] = acc
    return out


class ChainedForm(System):
    """Two-input one-chain form (7.45) of dimension n >= 3 with its exact polynomial flow."""

    name = "chained_form"
    Params = ChainedFormParams

    def __init__(self, params: ChainedFormParams | None = None, *, n: int = 4, **kwargs: Any) -> None:
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 3:
            raise ValueError(f"n must be an integer >= 3 (the one-chain form (7.45) needs n >= 3), got {n!r}")
        self._n = int(n)
        super().__init__(params, **kwargs)
        self._names = tuple(f"z{k}" for k in range(1, self._n + 1))

    @property
    def state_names(self) -> tuple[str, ...]:
        return self._names

    @property
    def input_names(self) -> tuple[str, ...]:
        return ("u1", "u2")

    @property
    def angle_mask(self) -> tuple[bool, ...]:
        return (False,) * self._n

    @property
    def has_drift(self) -> bool:
        return False

    def _build_symbolic(self) -> SymbolicModel:
        n = self._n
        z = sp.symbols(f"z1:{n + 1}", real=True)
        g1 = [1, 0] + [z[k - 2] for k in range(3, n + 1)]
        g2 = [0, 1] + [0] * (n - 2)
        G = sp.Matrix.hstack(sp.Matrix(g1), sp.Matrix(g2))
        A = sp.zeros(n, n - 2)
        for c, k in enumerate(range(3, n + 1)):
            A[k - 1, c] = 1
            A[0, c] = -z[k - 2]
        return SymbolicModel(q=tuple(z), G=G, A=A)

    # fast kernels ------------------------------------------------------------------------
    def G(self, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        out = np.zeros(q.shape[:-1] + (self._n, 2))
        out[..., 0, 0] = 1.0
        out[..., 2:, 0] = q[..., 1 : self._n - 1]
        out[..., 1, 1] = 1.0
        return out

    def A(self, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        n = self._n
        out = np.zeros(q.shape[:-1] + (n, n - 2))
        idx = np.arange(n - 2)
        out[..., idx + 2, idx] = 1.0
        out[..., 0, :] = -q[..., 1 : n - 1]
        return out

    def qdot(self, q: np.ndarray, u: np.ndarray) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        u = np.asarray(u, dtype=float)
        out = np.empty(np.broadcast_shapes(q.shape, u.shape[:-1] + (self._n,)))
        out[..., 0] = u[..., 0]
        out[..., 1] = u[..., 1]
        out[..., 2:] = q[..., 1 : self._n - 1] * u[..., 0:1]
        return out

    def flow(self, q: np.ndarray, u: np.ndarray, dt: float) -> np.ndarray:
        """Exact flow under constant u over dt (the closed form in the module docstring)."""
        q = np.asarray(q, dtype=float)
        u = np.asarray(u, dtype=float)
        n = self._n
        a, b = u[..., 0], u[..., 1]
        s = a * dt
        out = np.empty(np.broadcast_shapes(q.shape, u.shape[:-1] + (n,)))
        out[..., 0] = q[..., 0] + s
        out[..., 1:] = _free_orbit(q, s, n)
        for k in range(2, n + 1):
            out[..., k - 1] += b * a ** (k - 2) * dt ** (k - 1) / math.factorial(k - 1)
        return out

    # the compiled step's view (nonholonomic_envs.kernels) -------------------------------------
    def kernel_structure(self) -> tuple:
        return super().kernel_structure() + (self._n,)

    def flow_expr(self, q, u, dt):
        """The exact polynomial flow of `flow`, as expressions."""
        s = u[0] * dt
        out = [q[0] + s]
        for k in range(2, self._n + 1):
            acc = sum((q[j - 1] * s ** (k - j) / math.factorial(k - j) for j in range(2, k + 1)), sp.Integer(0))
            out.append(acc + u[1] * u[0] ** (k - 2) * dt ** (k - 1) / math.factorial(k - 1))
        return out

    def relative_expr(self, q, goal):
        """The chained-form error of `relative`, as expressions."""
        e1 = q[0] - goal[0]
        out = [e1]
        for k in range(2, self._n + 1):
            out.append(q[k - 1] - sum((goal[j - 1] * e1 ** (k - j) / math.factorial(k - j) for j in range(2, k + 1)), sp.Integer(0)))
        return out

    # goal frame --------------------------------------------------------------------------------
    def relative(self, q: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """The chained-form error e (module docstring): e = 0 iff q = goal; e obeys (7.45)."""
        q = np.asarray(q, dtype=float)
        goal = np.asarray(goal, dtype=float)
        e1 = q[..., 0] - goal[..., 0]
        e = np.empty(np.broadcast_shapes(q.shape, goal.shape))
        e[..., 0] = e1
        e[..., 1:] = q[..., 1:] - _free_orbit(goal, e1, self._n)
        return e

    def compose(self, goal: np.ndarray, e: np.ndarray) -> np.ndarray:
        goal = np.asarray(goal, dtype=float)
        e = np.asarray(e, dtype=float)
        q = np.empty(np.broadcast_shapes(goal.shape, e.shape))
        q[..., 0] = goal[..., 0] + e[..., 0]
        q[..., 1:] = e[..., 1:] + _free_orbit(goal, e[..., 0], self._n)
        return q

    def __repr__(self) -> str:
        return f"ChainedForm(n={self._n})"
