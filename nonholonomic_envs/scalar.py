"""Helpers of the scalar fast path: one configuration as Python floats, no numpy calls.

The batched numpy kernels (`(..., n)`) are the definition of every env's transition; the
single env steps through their *scalar twins* (`System.step_scalar`, `Task.reward_scalar`,
...), which perform the same floating-point operations in the same order on Python floats.
A numpy call on a 3-vector costs about a microsecond of dispatch, so a step built from ~60
of them is ~25x slower than the same arithmetic on floats (profile in benchmarks/RESULTS.md).

Bitwise agreement with numpy holds for +, -, *, /, %, sqrt, sin and cos (IEEE operations
and the same libm on this platform; checked by tests/envs/test_vector.py), and for sums because
`np_sum` reproduces numpy's pairwise summation order. Where a twin cannot mirror the batched
arithmetic exactly (a sympy-lambdified right-hand side vs a hand-written kernel), results
agree to rounding (tested to 1e-12).

`twin_is_current` decides whether a scalar twin may be used: it must be defined in the class
that defines its batched method, or in a subclass of it. A subclass that overrides a batched
method without its twin therefore silently gets the (always correct) batched path.
"""

from __future__ import annotations

import math
from typing import Any, Callable, Iterable, Sequence

__all__ = ["np_sum", "wrap_angle_scalar", "twin_is_current", "compile_function", "TWO_PI"]

TWO_PI = 2.0 * math.pi


def wrap_angle_scalar(a: float) -> float:
    """Scalar twin of `systems.base.wrap_angle` (Python's float % has numpy's semantics)."""
    return (a + math.pi) % TWO_PI - math.pi


def compile_function(src: str, name: str, namespace: dict[str, Any] | None = None) -> Callable[..., Any]:
    """Define the function `name` from generated source `src` (unrolled scalar kernels).

    The scalar twins of small fixed-size kernels (a 3-vector's encoding, a task's reward
    loop, an n-body right-hand side) are fastest written out for their size with their
    constants as literals (`repr` of a float is exact); they are generated once per object.
    The namespace provides cos, sin, sqrt, PI, TWO_PI, wrap (`wrap_angle_scalar`), np_sum."""
    ns: dict[str, Any] = {
        "cos": math.cos, "sin": math.sin, "sqrt": math.sqrt, "PI": math.pi, "TWO_PI": TWO_PI,
        "wrap": wrap_angle_scalar, "np_sum": np_sum, **(namespace or {}),
    }
    exec(compile(src, f"<generated {name}>", "exec"), ns)
    return ns[name]


def np_sum(v: Sequence[float]) -> float:
    """Sum in numpy's order (`np.add.reduce` on a contiguous float64 axis).

    numpy adds fewer than 8 numbers left to right, and longer runs with 8 interleaved
    accumulators combined pairwise (`pairwise_sum` in numpy's loops; blocks of <= 128).
    """
    n = len(v)
    if n < 8:
        r = 0.0
        for x in v:
            r += x
        return r
    if n > 128:  # numpy recurses on halves above its block size
        half = (n // 2) - (n // 2) % 8
        return np_sum(v[:half]) + np_sum(v[half:])
    r0, r1, r2, r3, r4, r5, r6, r7 = v[:8]
    i = 8
    while i <= n - 8:
        r0 += v[i]
        r1 += v[i + 1]
        r2 += v[i + 2]
        r3 += v[i + 3]
        r4 += v[i + 4]
        r5 += v[i + 5]
        r6 += v[i + 6]
        r7 += v[i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += v[i]
        i += 1
    return res


def _owner(cls: type, name: str) -> type | None:
    for k in cls.__mro__:
        if name in k.__dict__:
            return k
    return None


def provided_by(obj: object, name: str, cls: type) -> bool:
    """True if `obj.name` is `cls`'s own definition: not overridden by a subclass of it, not
    shadowed by an instance attribute (what a fused or shortcut path may rely on)."""
    return _owner(type(obj), name) is cls and name not in getattr(obj, "__dict__", {})


def twin_is_current(obj: object, pairs: Iterable[tuple[str, str]]) -> bool:
    """True if, for each (batched, scalar) method pair, the scalar twin is at least as derived.

    I.e. the class that provides `scalar` is the class that provides `batched` or a subclass
    of it, so the twin was written against the batched method actually in use.
    """
    cls = type(obj)
    for batched, scalar in pairs:
        ob, os_ = _owner(cls, batched), _owner(cls, scalar)
        if ob is None or os_ is None or not issubclass(os_, ob):
            return False
        # an instance attribute (e.g. a test's monkeypatch) shadows the class method
        if batched in getattr(obj, "__dict__", {}):
            return False
    return True
