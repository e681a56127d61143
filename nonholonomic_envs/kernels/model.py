"""The kernel's view of a system: its symbolic model with the parameters as symbols.

`kernel_model(system)` asks the system for its sympy model (`_build_symbolic`), its exact
flow if it has one (`flow_expr`), its steering stop, goal-frame error (`relative_expr`) and
singular set (`singular_expr`), all while `param_symbol` hands out symbols instead of
numbers. The result names every parameter the expressions use and carries the instance's
values, so the compiled kernel takes them as data (the gymnax pattern: a pure step of
(state, action, params)), and one compilation serves a whole parameter sweep.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import sympy as sp

__all__ = ["KernelModel", "kernel_model"]


@dataclass(frozen=True)
class KernelModel:
    """Expressions in q (n), u (m), g (the goal, n), dt and the parameter symbols p."""

    structure: tuple[Any, ...]
    q: tuple[sp.Symbol, ...]
    u: tuple[sp.Symbol, ...]
    g: tuple[sp.Symbol, ...]
    dt: sp.Symbol
    p: tuple[sp.Symbol, ...]
    p_values: tuple[float, ...]
    rhs: tuple[sp.Expr, ...]                 # f(q) + G(q) u
    flow: tuple[sp.Expr, ...] | None         # the exact flow over dt, or None (RK4 of rhs)
    substeps: int
    stop: tuple[int, int, int] | None        # (coordinate, input, index into p) of a steering stop
    relative: tuple[sp.Expr, ...]            # goal-frame error, in q, g, p
    singular: sp.Basic | None                # condition in q, p
    angle_mask: tuple[bool, ...]

    @property
    def n(self) -> int:
        return len(self.q)

    @property
    def m(self) -> int:
        return len(self.u)

    def params_array(self) -> np.ndarray:
        return np.asarray(self.p_values, dtype=float)


def kernel_model(system: Any) -> KernelModel:
    """The `KernelModel` of a kinematic system (see the module docstring)."""
    symbols: dict[str, tuple[sp.Symbol, float]] = {}
    system.__dict__["_kernel_param_symbols"] = symbols
    try:
        sym = system._build_symbolic()
        n, m = sym.n, sym.m
        q = tuple(sym.q)
        u = tuple(sp.Symbol(f"u_{j}", real=True) for j in range(m))
        g = tuple(sp.Symbol(f"g_{k}", real=True) for k in range(n))
        dt = sp.Symbol("dt", positive=True)
        rhs = sym.G * sp.Matrix(u)
        if sym.f is not None:
            rhs = rhs + sym.f
        flow = system.flow_expr(q, u, dt)
        stop = system.steering_stop()
        if stop is not None:
            k, j, name = stop
            system.param_symbol(name)
        relative = system.relative_expr(q, g)
        singular = system.singular_expr(q)
    finally:
        del system.__dict__["_kernel_param_symbols"]
    names = list(symbols)
    p = tuple(symbols[k][0] for k in names)
    stop_t = None if stop is None else (stop[0], stop[1], names.index(stop[2]))
    return KernelModel(
        structure=tuple(system.kernel_structure()),
        q=q, u=u, g=g, dt=dt, p=p, p_values=tuple(symbols[k][1] for k in names),
        rhs=tuple(rhs), flow=None if flow is None else tuple(flow), substeps=int(system.substeps),
        stop=stop_t, relative=tuple(relative), singular=singular, angle_mask=tuple(bool(a) for a in system.angle_mask),
    )
