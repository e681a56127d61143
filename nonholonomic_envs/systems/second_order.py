"""The second-order kinematic model (7.43): a kinematic `System` lifted to the velocity level.

Section 7.6 of De Luca & Oriolo shows that, for a constrained mechanical system whose
dynamics (7.40)-(7.41) are known, the computed-torque feedback (7.42) leaves

    qdot = G(q) v,    vdot = a,                                           (7.43)

i.e. the kinematic model qdot = G(q) v of section 7.3 with its inputs v made states and
the reduced accelerations a made inputs: the dynamic extension (7.16)-(7.17) of
section 7.3.2. With x = (q, v) in R^(n+m) this is the control system with drift

    xdot = f(x) + g(x) a,   f(x) = [G(q) v; 0],   g(x) = [0; I_m].

`SecondOrder(system)` builds it for any kinematic `System` (a kinematic drift f(q) is
kept: qdot = f(q) + G(q) v). It is itself a `System` - n = n_q + m, symbolic model,
batched kernels, RK4 flow - so the analysis toolkit (Lie brackets, accessibility) and
the generic kernel tests apply to it unchanged; the env core integrates it as a *plant*
(see `System.order`, `System.configuration`).

Naming: the velocity states are v1..vm, where v_i is the order-1 input u_i
(`system.input_names[i]`; unicycle: v1 = driving velocity v, v2 = steering velocity w);
the inputs are the accelerations a1..am.
"""

from __future__ import annotations

from typing import ClassVar, Sequence

import numpy as np
import sympy as sp

from nonholonomic_envs.systems.base import SymbolicModel, System

__all__ = ["SecondOrder", "velocity_names"]


def velocity_names(system: System, prefix: str = "v") -> tuple[str, ...]:
    """Names v1..vm of the reduced velocities (suffixed with '_' if a coordinate clashes)."""
    names = tuple(f"{prefix}{i + 1}" for i in range(system.m))
    while set(names) & set(system.state_names):
        names = tuple(n + "_" for n in names)
    return names


class SecondOrder(System):
    """The second-order kinematic model (7.43) of a kinematic `System`.

    State x = (q, v), shape (..., n_q + m); input a = vdot, shape (..., m). As a `System`,
    `n` is the dimension of x; `system` is the wrapped kinematic system (configuration
    dimension `system.n`).
    """

    order: ClassVar[int] = 2
    action_bound_name: ClassVar[str] = "a_max"

    def __init__(self, system: System) -> None:
        if not isinstance(system, System) or system.order != 1:
            raise ValueError(f"system must be a kinematic (order-1) System, got {system!r}")
        self._system = system
        self.params = system.params
        self.name = f"{system.name}_order2"
        self.substeps = system.substeps
        self._v_names = velocity_names(system)

    # ----- plant interface ------------------------------------------------------------
    @property
    def system(self) -> System:
        return self._system

    def configuration(self, x: np.ndarray) -> np.ndarray:
        return np.asarray(x, dtype=float)[..., : self._system.n]

    def velocity(self, x: np.ndarray) -> np.ndarray:
        """The reduced velocities v of a state x, (..., n) -> (..., m)."""
        return np.asarray(x, dtype=float)[..., self._system.n :]

    def join(self, q: np.ndarray, v: np.ndarray | None = None) -> np.ndarray:
        """The state x = (q, v) (v = 0 if omitted), broadcast over leading axes."""
        q = np.asarray(q, dtype=float)
        if v is None:
            v = np.zeros(q.shape[:-1] + (self._system.m,))
        v = np.asarray(v, dtype=float)
        batch = np.broadcast_shapes(q.shape[:-1], v.shape[:-1])
        return np.concatenate([np.broadcast_to(q, batch + q.shape[-1:]), np.broadcast_to(v, batch + v.shape[-1:])], axis=-1)

    # ----- description ------------------------------------------------------------------
    @property
    def state_names(self) -> tuple[str, ...]:
        return tuple(self._system.state_names) + self._v_names

    @property
    def velocity_names(self) -> tuple[str, ...]:
        return self._v_names

    @property
    def input_names(self) -> tuple[str, ...]:
        return tuple(f"a{i + 1}" for i in range(self._system.m))

    @property
    def angle_mask(self) -> tuple[bool, ...]:
        return tuple(self._system.angle_mask) + (False,) * self._system.m

    @property
    def has_drift(self) -> bool:
        return True

    # ----- symbolic model (7.43) ----------------------------------------------------------
    def _velocity_symbols(self) -> tuple[sp.Symbol, ...]:
        return tuple(sp.Symbol(n, real=True) for n in self._v_names)

    def _build_symbolic(self) -> SymbolicModel:
        return self._lift(self._system.symbolic())

    def kernel_symbolic(self) -> SymbolicModel:
        """(7.43) of the kinematic model with its parameters as the kernel's symbols."""
        return self._lift(self._system._build_symbolic())

    def singular_expr(self, x: Sequence[sp.Symbol]) -> sp.Basic | None:
        """The kinematic system's singular set, in the configuration part of x."""
        return self._system.singular_expr(tuple(x)[: self._system.n])

    def _lift(self, ks: SymbolicModel) -> SymbolicModel:
        v = sp.Matrix(self._velocity_symbols())
        n, m = ks.n, ks.m
        qdot = ks.G * v
        if ks.f is not None:
            qdot = qdot + ks.f
        f = sp.Matrix.vstack(qdot, sp.zeros(m, 1))
        g = sp.Matrix.vstack(sp.zeros(n, m), sp.eye(m))
        A = None if ks.A is None else sp.Matrix.vstack(ks.A, sp.zeros(m, ks.A.shape[1]))
        return SymbolicModel(q=tuple(ks.q) + tuple(v), G=g, A=A, f=f)

    # ----- fast kernels ------------------------------------------------------------------------
    def G(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        n, m = self._system.n, self._system.m
        out = np.zeros(x.shape[:-1] + (n + m, m))
        out[..., n:, :] = np.eye(m)
        return out

    def f(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        out = np.zeros(x.shape)
        out[..., : self._system.n] = self._system.qdot(self.configuration(x), self.velocity(x))
        return out

    def A(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        Aq = self._system.A(self.configuration(x))
        return np.concatenate([Aq, np.zeros(x.shape[:-1] + (self._system.m, Aq.shape[-1]))], axis=-2)

    def acceleration(self, q: np.ndarray, v: np.ndarray, u: np.ndarray) -> np.ndarray:
        """vdot as a function of (q, v, input): here the input itself, a (not copied)."""
        return np.asarray(u, dtype=float)

    def qdot(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """xdot = (f(q) + G(q) v, vdot(q, v, u)), shape (..., n)."""
        x = np.asarray(x, dtype=float)
        n = self._system.n
        q, v = x[..., :n], x[..., n:]
        qd = self._system.qdot(q, v)
        acc = self.acceleration(q, v, u)
        batch = qd.shape[:-1] if acc.shape[:-1] == qd.shape[:-1] else np.broadcast_shapes(qd.shape[:-1], acc.shape[:-1])
        out = np.empty(batch + (n + self._system.m,))
        out[..., :n] = qd
        out[..., n:] = acc
        return out

    # ----- integration and charts ------------------------------------------------------------
    def wrap(self, x: np.ndarray) -> np.ndarray:
        x = np.array(x, dtype=float, copy=True)
        x[..., : self._system.n] = self._system.wrap(x[..., : self._system.n])
        return x

    def singular(self, x: np.ndarray) -> np.ndarray:
        return self._system.singular(self.configuration(x))

    def singular_reason(self) -> str:
        return self._system.singular_reason()

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self._system!r})"
