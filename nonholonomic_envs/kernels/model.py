"""The kernel's view of a system: its symbolic model with the parameters as symbols.

`kernel_model(system, plant)` asks the plant for its sympy model (`kernel_symbolic`: the
kinematic model itself, its second-order lift (7.43), or a reduced dynamic model (7.40)-(7.42)
of section 7.6), its exact flow if it has one (`flow_expr`) and its steering stop, and the
kinematic system for the goal-frame error (`relative_expr`) and singular set
(`singular_expr`) of the configuration q (the first `system.n` state coordinates), all while
`param_symbol` hands out symbols instead of numbers. The result names every parameter the expressions use and carries the instance's
values, so the compiled kernel takes them as data (the gymnax pattern: a pure step of
(state, action, params)), and one compilation serves a whole parameter sweep. A dynamic
plant's reduction is computed with its parameter values substituted; for it
(`kernel_numbers_as_data`) every non-integer number of the flow is lifted into the parameter
array (`_lift_numbers`), so parameter sets of one structure share a compilation too.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import sympy as sp

__all__ = ["KernelModel", "kernel_model"]


@dataclass(frozen=True)
class KernelModel:
    """Expressions in the plant state q (n; the configuration is its first nq entries, then
    the reduced velocities at order 2), u (m), g (the goal configuration, nq), dt and the
    parameter symbols p."""

    structure: tuple[Any, ...]
    nq: int                                  # configuration dimension (error, goal, bounds)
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

    @property
    def order(self) -> int:
        """1: the state is q; 2: it is (q, v), v the m reduced velocities."""
        return 1 if self.nq == self.n else 2

    def params_array(self) -> np.ndarray:
        return np.asarray(self.p_values, dtype=float)


def kernel_model(system: Any, plant: Any = None) -> KernelModel:
    """The `KernelModel` of a kinematic system and the plant the env integrates (default: the
    system itself; see the module docstring)."""
    plant = system if plant is None else plant
    symbols: dict[str, tuple[sp.Symbol, float]] = {}
    holders = [system] if plant is system else [system, plant]
    for obj in holders:
        obj.__dict__["_kernel_param_symbols"] = symbols
    try:
        sym = plant.kernel_symbolic()
        m, nq = sym.m, system.n
        x = tuple(sym.q)
        u = tuple(sp.Symbol(f"u_{j}", real=True) for j in range(m))
        g = tuple(sp.Symbol(f"g_{k}", real=True) for k in range(nq))
        dt = sp.Symbol("dt", positive=True)
        rhs = sym.G * sp.Matrix(u)
        if sym.f is not None:
            rhs = rhs + sym.f
        flow = plant.flow_expr(x, u, dt)
        stop = plant.steering_stop()
        if stop is not None:
            k, j, name = stop
            plant.param_symbol(name)
        relative = system.relative_expr(x[:nq], g)
        singular = system.singular_expr(x[:nq])
    finally:
        for obj in holders:
            del obj.__dict__["_kernel_param_symbols"]
    names = list(symbols)
    p = tuple(symbols[k][0] for k in names)
    values = tuple(symbols[k][1] for k in names)
    stop_t = None if stop is None else (stop[0], stop[1], names.index(stop[2]))
    if getattr(plant, "kernel_numbers_as_data", False):
        # a model that keeps its parameter values as numbers (a reduction computed with them):
        # the numbers become data too, so the source depends on the structure only
        exprs, numbers = _lift_numbers([tuple(rhs), None if flow is None else tuple(flow)])
        rhs, flow = exprs
        p, values = p + tuple(numbers), values + tuple(float(v) for v in numbers.values())
    structure = tuple(plant.kernel_structure()) + (() if plant is system else tuple(system.kernel_structure()))
    return KernelModel(
        structure=structure, nq=nq,
        q=x, u=u, g=g, dt=dt, p=p, p_values=values,
        rhs=tuple(rhs), flow=None if flow is None else tuple(flow), substeps=int(plant.substeps),
        stop=stop_t, relative=tuple(relative), singular=singular, angle_mask=tuple(bool(a) for a in plant.angle_mask),
    )


def _lift_numbers(groups: list[tuple[sp.Expr, ...] | None]) -> tuple[list[tuple[sp.Expr, ...] | None], dict[sp.Symbol, sp.Number]]:
    """Every non-integer number of the expressions replaced by a symbol (numbered in order of
    first appearance), and the symbols' values. The kernel reads them from its parameter array:
    the same doubles as literals would be, so the results do not change, but two parameter
    sets of one structure print the same source and share one compilation."""
    found: dict[sp.Basic, sp.Symbol] = {}
    memo: dict[sp.Basic, tuple] = {}

    def is_number(node: sp.Basic) -> bool:
        return isinstance(node, (sp.Float, sp.Rational)) and not isinstance(node, sp.Integer)

    def key(node: sp.Basic) -> tuple:
        # a structural key that ignores the numbers' values: sympy orders the terms of a sum
        # and the factors of a product by them, so their first appearance must be taken in
        # an order of their own (children of + and * sorted by this key, bottom-up, memoised)
        k = memo.get(node)
        if k is None:
            if is_number(node):
                k = ("0", "", ())
            elif not node.args:
                k = (type(node).__name__, str(node), ())
            else:
                kids = [key(a) for a in node.args]
                k = (type(node).__name__, "", tuple(sorted(kids) if isinstance(node, (sp.Add, sp.Mul)) else kids))
            memo[node] = k
        return k

    def visit(node: sp.Basic) -> None:
        if is_number(node):
            if node not in found:
                found[node] = sp.Symbol(f"num_{len(found)}", real=True)
            return
        args = sorted(node.args, key=key) if isinstance(node, (sp.Add, sp.Mul)) else node.args
        for a in args:
            visit(a)

    for group in groups:
        for e in group or ():
            visit(sp.sympify(e))
    out = [None if group is None else tuple(sp.sympify(e).xreplace(found) for e in group) for group in groups]
    return out, {sym: num for num, sym in found.items()}
