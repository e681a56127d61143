"""The composed step kernel: one control period of a kinematic env for every row of a batch.

    step_rows = observe . evaluate . relative . wrap . flow . clip

is generated as one numba function per (plant structure, task structure, observation
layout) from:

* the plant's `KernelModel` (`kernels.model`): its exact flow, or RK4 in `substeps`
  substeps of f(x) + G(x) u printed from the sympy model (with the steering stop of the
  car-like robots integrated in two pieces at the exact hitting time, as `flow_with_steering_stop`);
  the plant is the kinematic model (order 1), its second-order lift (7.43) or a reduced
  dynamic model (7.40)-(7.42), whose state x = (q, v) carries the reduced velocities v;
  the goal-frame error and singular set of the configuration q;
* the task (`PointStabilization.kernel_task`): success, out-of-bounds, the reward
  r = -dt (e^T W e + c_u |u / u_max|^2) - penalty [out of bounds], the error norm, and the
  observed shape angles; at order 2 also the velocity cost -dt c_v |v|^2 and the rest test
  max_i |v_i| < vel_tol of success (section 7.6's task on the velocity level);
* the env: the action clip, the observed velocities (order 2), the clock features, the
  observation clip to the Box.

Everything numeric (parameters, bounds, tolerances, weights, dt) is an argument, so a
kernel is compiled once per structure and machine (numba's disk cache, `kernels.codegen`).
The single env calls it with one row, the native vector env with N, the leaderboard with
the whole suite, all through `NonholonomicEnv.transition`. The numpy methods of the system
and task stay as the reference (tests/envs/test_kernels.py compares the two, and the flow
with `solve_ivp`).

The arithmetic is IEEE double without fast-math. The reductions keep numpy's order
(left to right below 8 terms, numpy's pairwise blocks of 8 above), so the task's terms
equal the numpy methods' bitwise; the flow is the sympy expression after common-
subexpression elimination, which rounds differently from a hand-ordered formula by a few
ulp per step (measured against `solve_ivp`, the kernel is as accurate as the numpy flow).
A step that is not finite, or whose reward or error overflows, is a numerical fault: the
row keeps its previous state and terminates (the contract of `NonholonomicEnv.transition`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np
import sympy as sp

from nonholonomic_envs.envs.observation import decode_angles
from nonholonomic_envs.kernels.codegen import load_module, row_source
from nonholonomic_envs.kernels.model import KernelModel

__all__ = ["TaskLayout", "StepKernel", "step_source", "const_offsets", "obs_dim", "goal_dim"]

#: the kernel's per-row results: reward and error (the rows of out_f (2, B)), then the flags (bool rows of out_b (5, B))
F_FIELDS = ("reward", "error", "success", "out_of_bounds", "singular", "fault", "terminated")
N_FLAGS = 5
#: the packed constants, in order (scal: dt, pos_tol, ang_tol, input_weight, penalty,
#: terminate_on_success, velocity_weight, vel_tol; the last two used at order 2 only)
CONSTS = ("scal", "p", "u_max", "w", "bound", "obs_lo", "obs_hi", "freqs")
N_SCAL = 8


def const_offsets(km: KernelModel, layout: TaskLayout) -> dict[str, int]:
    """Where each group of constants starts in the packed array (structural: literals in the source)."""
    sizes = {"scal": N_SCAL, "p": len(km.p), "u_max": km.m, "w": km.nq, "bound": len(layout.lin),
             "obs_lo": obs_dim(km, layout), "obs_hi": obs_dim(km, layout), "freqs": layout.n_clock}
    off, k = {}, 0
    for name in CONSTS:
        off[name] = k
        k += sizes[name]
    off["end"] = k
    return off


def goal_dim(km: KernelModel) -> int:
    """Entries of an encoded configuration (a goal of the goal-conditioned envs)."""
    return km.nq + sum(km.angle_mask[: km.nq])


def obs_dim(km: KernelModel, layout: TaskLayout) -> int:
    """Entries the kernel writes per row into out_obs: the Box observation, or for a
    goal-conditioned layout the Dict's "observation" (the achieved goal and the clock
    features) followed by its "desired_goal"."""
    if layout.goal_reward is not None:
        return 2 * goal_dim(km) + 2 * layout.n_clock
    velocities = km.m if km.order == 2 else 0
    return km.nq + sum(km.angle_mask[: km.nq]) + 2 * len(layout.shape) + velocities + 2 * layout.n_clock


@dataclass(frozen=True)
class TaskLayout:
    """The structure a task and env give the kernel (numbers go in `StepKernel.consts`)."""

    lin: tuple[int, ...]           # non-angle error coordinates (position tolerance, bounds)
    ang: tuple[int, ...]           # angle error coordinates (angle tolerance)
    shape: tuple[sp.Expr, ...]     # observed shape angles, expressions in q and p (cos, sin each)
    n_clock: int                   # clock frequencies (sin and cos each)
    #: goal-conditioned (`envs.goal`): None for a Box observation, else the reward type of
    #: `GoalMode.compute_reward` ("dense" or "sparse") the kernel evaluates on the Dict observation
    goal_reward: str | None = None


def _tuple(items: Sequence[str]) -> str:
    return f"({', '.join(items)}{',' if len(items) == 1 else ''})"


def _sum(terms: Sequence[str]) -> list[str]:
    """Lines computing `acc` = the sum of `terms` in numpy's order (np.sum over a last axis):
    left to right below 8 terms; above, numpy's pairwise sum (8 accumulators over the
    blocks, combined pairwise, then the remainder), exact up to 128 terms."""
    k = len(terms)
    if k == 0:
        return ["acc = 0.0"]
    if k < 8:
        return [f"acc = {' + '.join(terms)}" if k > 1 else f"acc = {terms[0]}"]
    if k > 128:
        raise ValueError("more than 128 terms: numpy's pairwise sum recurses there (not generated)")
    lines = [f"r{j} = {terms[j]}" for j in range(8)]
    i = 8
    while i + 8 <= k:
        lines += [f"r{j} = r{j} + {terms[i + j]}" for j in range(8)]
        i += 8
    lines.append("acc = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))")
    lines += [f"acc = acc + {terms[j]}" for j in range(i, k)]
    return lines


def _same_bits(a: str, b: str, k: int) -> str:
    """`a[j]` equal to `b[j]` for j < k, signed zeros told apart (the memo tests below)."""
    return " and ".join(f"{a}[{j}] == {b}[{j}] and math.copysign(1.0, {a}[{j}]) == math.copysign(1.0, {b}[{j}])" for j in range(k))


def _goal_funcs_init(hoisted: Sequence[Any], n_key: int) -> list[str]:
    """The memo of the hoisted goal functions gf: its key's last value `la` (n_key entries)."""
    if not hoisted:
        return ["gf = ()"]
    return ["have_gf = False", f"gf = {_tuple(['0.0'] * len(hoisted))}", f"la = {_tuple(['0.0'] * n_key)}"]


def _goal_funcs_row(key: str, n_key: int, args: str) -> str:
    """gf = goal_funcs(args), recomputed only when `key` differs from the previous row's
    (every row of a fixed-goal task shares it), so bitwise the values of a call per row."""
    return f"if not (have_gf and {_same_bits(key, 'la', n_key)}):\n    gf = goal_funcs({args})\n    la = {key}\n    have_gf = True"


def _success_lines(layout: TaskLayout) -> list[str]:
    """`success` of the error e_k: |e_lin|_2 < pos_tol and every |e_ang| < ang_tol (`is_success`)."""
    lines = _sum([f"e{k} * e{k}" for k in layout.lin])
    lines.append("success = math.sqrt(acc) < pos_tol")
    return lines + [f"success = success and abs(e{k}) < ang_tol" for k in layout.ang]


def _cost_lines(km: KernelModel, off: dict[str, int], u: str) -> list[str]:
    """`cost` = e^T W e + c_u |u / u_max|^2 of the error e_k and inputs `u` (a format of j), as `reward`."""
    W, U = off["w"], off["u_max"]
    lines = _sum([f"c[{W + k}] * (e{k} * e{k})" for k in range(km.nq)]) + ["cost = acc"]
    uj = [u.format(j=j) for j in range(km.m)]
    return lines + _sum([f"({x} / c[{U + j}]) * ({x} / c[{U + j}])" for j, x in enumerate(uj)]) + ["cost = cost + c_u * acc"]


def _velocity_settled(km: KernelModel) -> str:
    vs = [f"x{k}" for k in range(km.nq, km.n)]
    return f"success = success and max({', '.join(f'abs({x})' for x in vs)}{', 0.0' if len(vs) == 1 else ''}) < vel_tol"


def _flow_source(km: KernelModel) -> str:
    n, m = km.n, km.m
    if km.flow is not None:
        d = sp.Symbol("dt_")
        exprs = [e.xreplace({km.dt: d}) for e in km.flow]
        return row_source("flow", exprs, [("q", km.q), ("u", km.u), ("p", km.p), ("d", (d,))], decorator="@njit(**INLINE)").replace(
            "def flow(q, u, p, d):", "def flow(q, u, p, dt):\n    d = (dt,)")
    xs = [f"x{k}" for k in range(n)]
    S = km.substeps

    def rk4(u: str, h: str) -> list[str]:
        lines = [f"hh = 0.5 * {h}", f"h6 = {h} / 6.0", f"for _ in range({S}):"]
        lines.append(f"    a = rhs({_tuple(xs)}, {u}, p)")
        lines.append(f"    b = rhs({_tuple([f'{x} + hh * a[{k}]' for k, x in enumerate(xs)])}, {u}, p)")
        lines.append(f"    c = rhs({_tuple([f'{x} + hh * b[{k}]' for k, x in enumerate(xs)])}, {u}, p)")
        lines.append(f"    d = rhs({_tuple([f'{x} + {h} * c[{k}]' for k, x in enumerate(xs)])}, {u}, p)")
        lines += [f"    {x} = {x} + h6 * (a[{k}] + 2.0 * b[{k}] + 2.0 * c[{k}] + d[{k}])" for k, x in enumerate(xs)]
        return lines

    body = [f"{x} = q[{k}]" for k, x in enumerate(xs)]
    if km.stop is None:
        body += [f"h = dt / {S}.0"] + rk4("u", "h")
    else:
        k, j, ip = km.stop
        stop_u = _tuple(["0.0" if i == j else f"u[{i}]" for i in range(m)])
        # phi_k is affine in t (it is driven by u_j alone): the hitting time of the stop is exact
        body += [
            f"uj = u[{j}]",
            f"stop = p[{ip}]",
            f"if uj > 0:\n        t_hit = (stop - x{k}) / uj",
            f"elif uj < 0:\n        t_hit = (-stop - x{k}) / uj",
            "else:\n        t_hit = math.inf",
            "t1 = min(max(t_hit, 0.0), dt)",
            # a row already on the stop and pushing into it has t1 = 0: its first piece is
            # x + 0 * k = x exactly (k is finite inside the stop), so it is skipped
            "if t1 > 0.0:",
            f"    h = t1 / {S}.0",
        ]
        body += ["    " + line for line in rk4("u", "h")]
        body += [
            "if t1 < dt:",
            f"    x{k} = (1.0 if uj > 0 else -1.0) * stop",  # exactly on the stop
            f"    us = {stop_u}",
            f"    h = (dt - t1) / {S}.0",
        ]
        body += ["    " + line for line in rk4("us", "h")]
    rhs = row_source("rhs", km.rhs, [("q", km.q), ("u", km.u), ("p", km.p)], decorator="@njit(**INLINE)")
    flow = ["@njit(**INLINE)", "def flow(q, u, p, dt):"] + ["    " + line for line in "\n".join(body).split("\n")] + [f"    return {_tuple(xs)}"]
    return rhs + "\n\n" + "\n".join(flow) + "\n"


def _hoist_goal_functions(km: KernelModel) -> tuple[list[sp.Expr], list[tuple[sp.Symbol, sp.Expr]]]:
    """The goal-frame error with its one-argument functions of the goal and parameters alone
    (cos and sin of the goal heading) replaced by symbols gf_k: (expressions, [(gf_k, f)])."""
    const = set(km.g) | set(km.p)
    found: list[sp.Expr] = []
    for expr in km.relative:
        for f in sorted(sp.sympify(expr).atoms(sp.Function), key=sp.default_sort_key):
            if len(f.args) == 1 and f.free_symbols and f.free_symbols <= const and f not in found:
                found.append(f)
    hoisted = [(sp.Symbol(f"gf_{k}"), f) for k, f in enumerate(found)]
    fmap = {f: s for s, f in hoisted}
    return [sp.sympify(e).xreplace(fmap) for e in km.relative], hoisted


def _goal_arguments(hoisted: Sequence[tuple[sp.Symbol, sp.Expr]]) -> list[sp.Expr]:
    """The distinct arguments of the hoisted goal functions, in order of appearance."""
    args: list[sp.Expr] = []
    for _, f in hoisted:
        if f.args[0] not in args:
            args.append(f.args[0])
    return args


def step_source(km: KernelModel, layout: TaskLayout) -> str:
    """The source of the kernel module of this model and task layout."""
    n, m, nq = km.n, km.m, km.nq
    angles = [k for k, a in enumerate(km.angle_mask) if a]
    parts = [
        '"""Generated by nonholonomic_envs.kernels.step from a system\'s sympy model; do not edit."""',
        "import math",
        "from numba import njit",
        "from nonholonomic_envs.kernels.runtime import INLINE, KERNEL, sinc, wrap  # noqa: F401",
        "",
        _flow_source(km),
    ]
    rel, hoisted = _hoist_goal_functions(km)
    args = _goal_arguments(hoisted)
    parts.append(row_source("relative", rel, [("q", km.q), ("g", km.g), ("p", km.p), ("gf", [s for s, _ in hoisted])],
                            decorator="@njit(**INLINE)"))
    if hoisted:
        parts.append(row_source("goal_args", args, [("g", km.g), ("p", km.p)], decorator="@njit(**INLINE)"))
        a_syms = sp.symbols(f"ga_:{len(args)}")
        amap = dict(zip(args, a_syms))
        parts.append(row_source("goal_funcs", [f.func(amap[f.args[0]]) for _, f in hoisted], [("ga", a_syms)],
                                decorator="@njit(**INLINE)"))
    if km.singular is None:
        parts.append("@njit(**INLINE)\ndef singular(q, p):\n    return False\n")
    else:
        parts.append(row_source("singular_", [sp.Piecewise((1, km.singular), (0, True))], [("q", km.q), ("p", km.p)], decorator="@njit(**INLINE)")
                     + "\n\n@njit(**INLINE)\ndef singular(q, p):\n    return singular_(q, p)[0] != 0\n")
    if layout.shape:
        parts.append(row_source("shape", layout.shape, [("q", km.q), ("p", km.p)], decorator="@njit(**INLINE)"))

    off = const_offsets(km, layout)
    e = [f"e{k}" for k in range(nq)]
    U, BND = off["u_max"], off["bound"]
    body = [
        "B = state.shape[0]",
        f"p = c[{off['p']}:{off['p'] + len(km.p)}]",
        "dt = c[0]",
        "pos_tol = c[1]",
        "ang_tol = c[2]",
        "c_u = c[3]",
        "penalty = c[4]",
        "stop_on_success = c[5] != 0.0",
        "c_v = c[6]",
        "vel_tol = c[7]",
    ]
    body += _goal_funcs_init(hoisted, len(args))
    body.append("for i in range(B):")
    row: list[str] = []
    row.append(f"q = {_tuple([f'state[i, {k}]' for k in range(n)])}")
    row.append(f"g = {_tuple([f'goal[i, {k}]' for k in range(nq)])}")
    for j in range(m):
        row.append(f"v{j} = float(a[i, {j}])")
    # a non-finite action: the row's reward is NaN (the caller raises; nothing else is written)
    row.append(f"if not ({' and '.join(f'math.isfinite(v{j})' for j in range(m))}):\n    out_f[0, i] = math.nan\n    continue")
    for j in range(m):
        row.append(f"if clip:\n    v{j} = min(max(v{j}, -c[{U + j}]), c[{U + j}])")
    row.append(f"u = {_tuple([f'v{j}' for j in range(m)])}")
    row.append("y = flow(q, u, p, dt)")
    xs = [f"x{k}" for k in range(n)]
    row += [f"x{k} = wrap(y[{k}])" if k in angles else f"x{k} = y[{k}]" for k in range(n)]
    row.append(f"fault = not math.isfinite({' + '.join(xs)})")
    row.append("if fault:  # a sum is finite iff its terms are, unless it overflows: then check each")
    row.append(f"    fault = not ({' and '.join(f'math.isfinite({x})' for x in xs)})")
    row.append("if fault:")
    row += [f"    x{k} = q[{k}]" for k in range(n)]
    if hoisted:
        # the goal's own transcendental terms (cos, sin of the goal heading, ...)
        row += ["ga = goal_args(g, p)", _goal_funcs_row("ga", len(args), "ga")]
    row.append("for attempt in range(2):")
    ev: list[str] = []
    ev.append(f"x = {_tuple(xs)}")
    ev.append(f"{', '.join(e)}{',' if nq == 1 else ''} = relative(x, g, p, gf)")
    ev.append("oob = False")
    for b, k in enumerate(layout.lin):
        ev.append(f"if abs(x{k}) > c[{BND + b}]:\n    oob = True")
    ev.append("sing = singular(x, p)")
    ev += _success_lines(layout)
    ev += _cost_lines(km, off, "u[{j}]")
    ev.append("reward = -dt * cost - penalty * (1.0 if oob else 0.0)")
    if km.order == 2:  # the velocity terms (`PointStabilization.velocity_cost`, `velocity_settled`)
        ev += _sum([f"x{k} * x{k}" for k in range(nq, n)])
        ev.append("reward = reward - dt * (c_v * acc)")
        ev.append(_velocity_settled(km))
    ev += _sum([f"e{k} * e{k}" for k in range(nq)])
    ev.append("err = math.sqrt(acc)")
    ev.append("if fault or (math.isfinite(reward) and math.isfinite(err)):\n    break")
    ev.append("fault = True  # a finite state whose cost overflows (a runaway step)")
    ev += [f"x{k} = q[{k}]" for k in range(n)]
    row += ["    " + line for line in "\n".join(ev).split("\n")]
    row += [f"out_state[i, {k}] = x{k}" for k in range(n)]
    row += [f"out_e[i, {k}] = e{k}" for k in range(nq)]
    # reward and error as rows of out_f (2, B), the flags as booleans, one row each: out_b (5, B) =
    # (success, out_of_bounds, singular, fault, terminated), so the caller hands out contiguous
    # rows without a conversion
    row += ["out_f[0, i] = reward", "out_f[1, i] = err", "out_b[0, i] = success", "out_b[1, i] = oob", "out_b[2, i] = sing",
            "out_b[3, i] = fault", "out_b[4, i] = oob or sing or fault or (stop_on_success and success)"]
    if layout.goal_reward is not None:
        body[body.index("for i in range(B):"):body.index("for i in range(B):")] = _goal_init(km)
        row += _goal_rows(km, layout, off, "t[i] + dt")
        parts.append(_goal_reward_source(km, layout, off, hoisted))
    else:
        row += _box_obs_lines(km, layout, off, "t[i] + dt")
    body += ["    " + line for line in "\n".join(row).split("\n")]
    parts.append(_observe_source(km, layout, off, hoisted, args))
    return _kernel_source(parts, body)


def _box_obs_lines(km: KernelModel, layout: TaskLayout, off: dict[str, int], time: str) -> list[str]:
    """The Box observation of row i from its error e_k and state x_k: the encoded error, the
    shape angles, the velocities (order 2), the clock features at `time`, clipped to the Box."""
    LO, HI, FR = off["obs_lo"], off["obs_hi"], off["freqs"]
    lines: list[str] = []
    obs: list[str] = []
    for k in range(km.nq):
        obs += [f"math.cos(e{k})", f"math.sin(e{k})"] if km.angle_mask[k] else [f"e{k}"]
    if layout.shape:
        lines.append("s = shape(x, p)")
        for k in range(len(layout.shape)):
            obs += [f"math.cos(s[{k}])", f"math.sin(s[{k}])"]
    obs += [f"x{k}" for k in range(km.nq, km.n)]  # the velocities (order 2)
    if layout.n_clock:
        lines.append(f"tn = {time}")
        obs += [f"math.sin(c[{FR + k}] * tn)" for k in range(layout.n_clock)]
        obs += [f"math.cos(c[{FR + k}] * tn)" for k in range(layout.n_clock)]
    for j, o in enumerate(obs):
        lines.append(f"out_obs[i, {j}] = min(max({o}, c[{LO + j}]), c[{HI + j}])")
    return lines


def _observe_source(km: KernelModel, layout: TaskLayout, off: dict[str, int], hoisted: Sequence[Any], args: Sequence[Any]) -> str:
    """`observe_rows(state, goal, t, c, out_e, out_err, out_success, out_obs)`: the first
    observation of rows that start an episode (the vector env's resets): the goal-frame error,
    its norm, the success test (order 2: at rest too) and the observation at time t, the
    same expressions as `step_rows` after its flow."""
    n, nq = km.n, km.nq
    body = ["B = state.shape[0]", f"p = c[{off['p']}:{off['p'] + len(km.p)}]", "dt = c[0]", "pos_tol = c[1]", "ang_tol = c[2]",
            "vel_tol = c[7]"]
    body += _goal_funcs_init(hoisted, len(args))
    if layout.goal_reward is not None:
        body += _goal_init(km)
    row = [f"x{k} = state[i, {k}]" for k in range(n)]
    row.append(f"x = {_tuple([f'x{k}' for k in range(n)])}")
    row.append(f"g = {_tuple([f'goal[i, {k}]' for k in range(nq)])}")
    if hoisted:
        row += ["ga = goal_args(g, p)", _goal_funcs_row("ga", len(args), "ga")]
    e = [f"e{k}" for k in range(nq)]
    row.append(f"{', '.join(e)}{',' if nq == 1 else ''} = relative(x, g, p, gf)")
    row += _success_lines(layout)
    if km.order == 2:
        row.append(_velocity_settled(km))
    row += _sum([f"e{k} * e{k}" for k in range(nq)])
    row.append("out_err[i] = math.sqrt(acc)")
    row.append("out_success[i] = success")
    row += [f"out_e[i, {k}] = e{k}" for k in range(nq)]
    if layout.goal_reward is not None:
        row += _goal_rows(km, layout, off, "t[i]")
    else:
        row += _box_obs_lines(km, layout, off, "t[i]")
    body.append("for i in range(B):")
    body += ["    " + line for line in "\n".join(row).split("\n")]
    return "\n".join(["@njit(**KERNEL)", "def observe_rows(state, goal, t, c, out_e, out_err, out_success, out_obs):"]
                     + ["    " + line for line in body]) + "\n"


def _kernel_source(parts: list[str], body: list[str]) -> str:
    kernel = ["@njit(**KERNEL)", "def step_rows(state, goal, t, a, c, clip, out_state, out_e, out_f, out_b, out_obs):"]
    kernel += ["    " + line for line in body]
    parts.append("\n".join(kernel) + "\n")
    return "\n\n".join(parts)


def _encoded(km: KernelModel, x: Sequence[str]) -> list[str]:
    """`encode_angles` of the configuration x (names): each angle as its cos, sin."""
    out: list[str] = []
    for k in range(km.nq):
        out += [f"math.cos({x[k]})", f"math.sin({x[k]})"] if km.angle_mask[k] else [x[k]]
    return out


def _decoded(km: KernelModel, enc: Sequence[str]) -> list[str]:
    """`decode_angles` of encoded entries (names): each angle as atan2(sin, cos)."""
    out, j = [], 0
    for k in range(km.nq):
        if km.angle_mask[k]:
            out.append(f"math.atan2({enc[j + 1]}, {enc[j]})")
            j += 2
        else:
            out.append(enc[j])
            j += 1
    return out


def _goal_init(km: KernelModel) -> list[str]:
    """The goal-conditioned kernel's desired-goal memo (recomputed when the goal row changes)."""
    return ["have_dg = False", f"lg = {_tuple(['0.0'] * km.nq)}", f"dg = {_tuple(['0.0'] * goal_dim(km))}"]


def _goal_rows(km: KernelModel, layout: TaskLayout, off: dict[str, int], time: str) -> list[str]:
    """The Dict observation of a goal-conditioned env (`GoalMode.observe`), flat per row:
    [achieved goal encode(x), clock features | desired goal encode(g)], each clipped to its
    space and stored as float32."""
    nq, gd = km.nq, goal_dim(km)
    LO, HI, FR = off["obs_lo"], off["obs_hi"], off["freqs"]
    D = gd + 2 * layout.n_clock  # where the desired goal starts
    lines = []
    ach = _encoded(km, [f"x{k}" for k in range(nq)])
    if layout.n_clock:
        lines.append(f"tn = {time}")
        ach += [f"math.sin(c[{FR + k}] * tn)" for k in range(layout.n_clock)]
        ach += [f"math.cos(c[{FR + k}] * tn)" for k in range(layout.n_clock)]
    lines += [f"out_obs[i, {j}] = min(max({o}, c[{LO + j}]), c[{HI + j}])" for j, o in enumerate(ach)]
    # the desired goal: recomputed only when the goal row changes (every row of a fixed-goal
    # task shares it), so bitwise that of a call per row
    des = _encoded(km, [f"g[{k}]" for k in range(nq)])
    lines.append(f"if not (have_dg and {_same_bits('g', 'lg', nq)}):")
    lines.append(f"    dg = {_tuple([f'min(max({o}, c[{LO + D + j}]), c[{HI + D + j}])' for j, o in enumerate(des)])}")
    lines += ["    lg = g", "    have_dg = True"]
    lines += [f"out_obs[i, {D + j}] = dg[{j}]" for j in range(gd)]
    return lines


def _goal_reward_source(km: KernelModel, layout: TaskLayout, off: dict[str, int], hoisted: Sequence[Any]) -> str:
    """`goal_reward_rows(qa, qd, u, c, out)`: `GoalMode.compute_reward` of decoded achieved and
    desired goals (B, nq) with the applied inputs u (B, m): the task's reward (dense) or
    -[not success] (sparse), minus the out-of-bounds penalty of the achieved goal. The goals
    are decoded by the caller with numpy's atan2 (`decode_angles`), whose last bit differs
    from libm's on some machines (numpy's SIMD loops), as compute_reward decodes them."""
    nq = km.nq
    BND = off["bound"]
    body = ["B = qa.shape[0]", f"p = c[{off['p']}:{off['p'] + len(km.p)}]", "dt = c[0]", "pos_tol = c[1]", "ang_tol = c[2]", "c_u = c[3]",
            "penalty = c[4]"] + _goal_funcs_init(hoisted, nq)
    row = [f"q = {_tuple([f'qa[i, {k}]' for k in range(nq)])}", f"g = {_tuple([f'qd[i, {k}]' for k in range(nq)])}"]
    if hoisted:
        row.append(_goal_funcs_row("g", nq, "goal_args(g, p)"))
    e = [f"e{k}" for k in range(nq)]
    row.append(f"{', '.join(e)}{',' if nq == 1 else ''} = relative(q, g, p, gf)")
    row.append("oob = False")
    for b, k in enumerate(layout.lin):
        row.append(f"if abs(q[{k}]) > c[{BND + b}]:\n    oob = True")
    if layout.goal_reward == "sparse":
        row += _success_lines(layout)
        row.append("out[i] = -(0.0 if success else 1.0) - penalty * (1.0 if oob else 0.0)")
    else:
        row += _cost_lines(km, off, "u[i, {j}]")
        row.append("out[i] = -dt * cost - penalty * (1.0 if oob else 0.0)")
    body.append("for i in range(B):")
    body += ["    " + line for line in "\n".join(row).split("\n")]
    return "\n".join(["@njit(**KERNEL)", "def goal_reward_rows(qa, qd, u, c, out):"] + ["    " + line for line in body]) + "\n"


def exact_error(relative: Sequence[Any]) -> bool:
    """Whether the printed goal-frame error rounds as the numpy methods do (a sufficient rule,
    checked on every registered env by tests/envs/test_kernels.py): no atan2 (numpy's SIMD
    atan2 differs from libm's in the last bit), no powers but squares (printed x*x, as numpy's
    x**2), and no rational coefficients but powers of two (exact products; the chained form's
    1/k! of its free orbit (n >= 5) is a rounded product in the kernel and a division in numpy)."""
    for expr in relative:
        expr = sp.sympify(expr)
        if expr.has(sp.atan2):
            return False
        if any(pw.exp != 2 for pw in expr.atoms(sp.Pow)):
            return False
        for r in expr.atoms(sp.Rational):
            if not r.is_Integer and (abs(r.p) != 1 or r.q & (r.q - 1)):
                return False
        if expr.atoms(sp.Float):
            return False
    return True


class StepKernel:
    """The compiled step of one env configuration: its generated module and packed constants."""

    def __init__(self, km: KernelModel, layout: TaskLayout, consts: dict[str, np.ndarray]) -> None:
        source = step_source(km, layout)
        self.module = load_module(f"{km.structure[1].lower()}", source)
        self._fn = self.module.step_rows
        self.n, self.nq, self.m, self.obs_dim = km.n, km.nq, km.m, obs_dim(km, layout)
        off = const_offsets(km, layout)
        c = np.empty(off["end"])
        for name, following in zip(CONSTS, CONSTS[1:] + ("end",)):
            v = np.asarray(consts[name], dtype=float).ravel()
            start, end = off[name], off[following]
            if v.size != end - start:
                raise ValueError(f"kernel constants {name!r}: {v.size} values, the layout has {end - start}")
            c[start:end] = v
        self.consts = c
        #: goal-conditioned: out_obs holds the Dict observation's entries (`split_goal_obs`)
        self.goal_dim = goal_dim(km) if layout.goal_reward is not None else None
        self.angle_mask = tuple(km.angle_mask[: km.nq])
        #: whether `goal_reward` equals compute_reward bitwise: not when the goal-frame error
        #: itself has an atan2 (the plate-ball's rotation angles), libm's in the kernel and
        #: numpy's in compute_reward, which differ in the last bit on some machines
        self.goal_reward_exact = not any(sp.sympify(e).has(sp.atan2) for e in km.relative)
        #: whether `observe` equals the numpy methods (task.error, observe) bitwise: see `exact_error`
        self.observe_exact = exact_error(km.relative)
        self._f1 = np.empty((2, 1))  # the one-row results, read out by one tolist() each
        self._b1 = np.empty((N_FLAGS, 1), dtype=np.bool_)
        self._f1_flat, self._b1_flat = self._f1.reshape(-1), self._b1.reshape(-1)
        self._e1 = np.empty((1, self.nq))
        self._t1 = np.empty(1)

    def __call__(self, state: np.ndarray, goal: np.ndarray, t: np.ndarray, a: np.ndarray, *, clip: bool) -> dict[str, Any]:
        """The fields of `Transition` (t excluded) and the observation, for rows (B, n)
        (goal-conditioned: `obs` holds the flat Dict entries, `split_goal_obs` makes the Dict)."""
        B = state.shape[0]
        out_state = np.empty((B, self.n))
        out_e = np.empty((B, self.nq))
        out_f = np.empty((2, B))
        out_b = np.empty((N_FLAGS, B), dtype=np.bool_)
        out_obs = np.empty((B, self.obs_dim), dtype=np.float32)
        self._fn(state, goal, t, a, self.consts, clip, out_state, out_e, out_f, out_b, out_obs)
        return {
            "state": out_state, "e": out_e, "reward": out_f[0], "error": out_f[1],
            "success": out_b[0], "out_of_bounds": out_b[1], "singular": out_b[2], "fault": out_b[3], "terminated": out_b[4],
            "obs": out_obs,
        }

    def observe(self, state: np.ndarray, goal: np.ndarray, t: np.ndarray) -> dict[str, np.ndarray]:
        """The first observation of rows (B, n) at time t (B,): e, error, success and obs
        (goal-conditioned: the flat Dict entries), as `step_rows` computes them after its flow."""
        B = state.shape[0]
        out_e = np.empty((B, self.nq))
        out_err = np.empty(B)
        out_success = np.empty(B, dtype=np.bool_)
        out_obs = np.empty((B, self.obs_dim), dtype=np.float32)
        self.module.observe_rows(state, goal, t, self.consts, out_e, out_err, out_success, out_obs)
        return {"e": out_e, "error": out_err, "success": out_success, "obs": out_obs}

    def goal_reward(self, flat: np.ndarray, u: np.ndarray) -> np.ndarray:
        """`GoalMode.compute_reward(achieved_goal, desired_goal, {"u": u})` of flat goal-conditioned
        observation rows (B, obs_dim) and the applied inputs u (B, m), bitwise: the goals
        decoded by `decode_angles` (numpy's atan2), the rest compiled."""
        gd = self.goal_dim
        qa = decode_angles(np.asarray(flat[:, :gd], dtype=float), self.angle_mask)
        qd = decode_angles(np.asarray(flat[:, self.obs_dim - gd :], dtype=float), self.angle_mask)
        out = np.empty(flat.shape[0])
        self.module.goal_reward_rows(qa, qd, np.ascontiguousarray(u, dtype=float), self.consts, out)
        return out

    def split_goal_obs(self, flat: np.ndarray) -> dict[str, np.ndarray]:
        """The Dict observation (`GoalMode.observe`) of flat goal-conditioned rows (..., obs_dim):
        fresh arrays, as `observe` gives."""
        gd = self.goal_dim
        return {"observation": flat[..., : self.obs_dim - gd].copy(), "achieved_goal": flat[..., :gd].copy(),
                "desired_goal": flat[..., self.obs_dim - gd :].copy()}

    def step_one(self, state: np.ndarray, goal: np.ndarray, t: float, a: np.ndarray) -> tuple[np.ndarray, np.ndarray, list[Any]]:
        """One row (the single env's step, action clipped here): (state', obs, [reward, error,
        success, out_of_bounds, singular, fault, terminated]) as fresh arrays, floats and bools. The action may be of any real dtype; a
        non-finite one gives a NaN reward and nothing else."""
        out_state = np.empty((1, self.n))
        out_obs = np.empty((1, self.obs_dim), dtype=np.float32)
        t1 = self._t1
        t1[0] = t
        self._fn(state.reshape(1, -1), goal.reshape(1, -1), t1, a.reshape(1, -1), self.consts, True, out_state, self._e1,
                 self._f1, self._b1, out_obs)
        return out_state[0], out_obs[0], self._f1_flat.tolist() + self._b1_flat.tolist()


