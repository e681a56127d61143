"""Independent re-derivations for the docs/errata.md tests: built here from the chapter's
printed formulas with sympy and exact arithmetic, not from the project's systems or analysis
code.

* `trailer_fields(N, ell, ells)`: g1, g2 of the N-trailer (7.28) as printed, q = (x, y, phi,
  theta_0, ..., theta_N).
* `exact_dims(fields, q, point, L)`: dim Delta_k(point) for k = 1..L (Delta_1 = span of the
  fields, Delta_k spanned by the Lyndon brackets of length <= k, section 7.4), computed from
  exact Taylor jets: at a point whose sines, cosines and tangents are rational (Pythagorean
  angles), every Taylor coefficient of (7.28) is rational, the brackets are exact rationals
  and the ranks are exact (`sympy.Matrix.rank` over QQ), no tolerance involved.
"""

from __future__ import annotations

import itertools
from fractions import Fraction
from functools import lru_cache
from math import factorial
from typing import Sequence

import mpmath
import sympy as sp


def trailer_fields(N: int, ell, ells: Sequence) -> tuple[list[sp.Symbol], sp.Matrix, sp.Matrix]:
    x, y, phi = sp.symbols("x y phi")
    th = sp.symbols(f"theta0:{N + 1}")
    q = [x, y, phi, *th]
    g1 = [sp.cos(th[0]), sp.sin(th[0]), sp.Integer(0), sp.tan(phi) / ell]
    for i in range(1, N + 1):
        prod = sp.Mul(*[sp.cos(th[j] - th[j - 1]) for j in range(1, i)])
        g1.append(-prod * sp.sin(th[i] - th[i - 1]) / ells[i - 1])
    g2 = [0, 0, 1] + [0] * (N + 1)
    return q, sp.Matrix(g1), sp.Matrix(g2)


def bracket(f: sp.Matrix, g: sp.Matrix, q) -> sp.Matrix:
    """[f, g] = (dg/dq) f - (df/dq) g (the chapter's convention, section 7.3.1)."""
    return g.jacobian(q) * f - f.jacobian(q) * g


def lyndon_words(max_len: int) -> list[tuple[int, ...]]:
    """Lyndon words on {0, 1} of length <= max_len (Duval's algorithm), by length."""
    out, w = [], [-1]
    while w:
        w[-1] += 1
        out.append(tuple(w))
        m = len(w)
        while len(w) < max_len:
            w.append(w[len(w) - m])
        while w and w[-1] == 1:
            w.pop()
    return sorted(out, key=len)


def standard_bracketing(s: tuple[int, ...], lyndon: set):
    """The standard bracketing of a Lyndon word: (u, v) with v its longest proper Lyndon suffix."""
    if len(s) == 1:
        return s[0]
    for i in range(1, len(s)):
        if s[i:] in lyndon:
            return (standard_bracketing(s[:i], lyndon), standard_bracketing(s[i:], lyndon))
    raise ValueError(s)


# ----- exact truncated Taylor jets ------------------------------------------------------------
Jet = dict  # {exponent tuple: Fraction}


def _mul(a: Jet, b: Jet, K: int) -> Jet:
    out: Jet = {}
    for ea, ca in a.items():
        da = sum(ea)
        for eb, cb in b.items():
            if da + sum(eb) <= K:
                e = tuple(i + j for i, j in zip(ea, eb))
                out[e] = out.get(e, 0) + ca * cb
    return {e: c for e, c in out.items() if c != 0}


def _deriv(a: Jet, v: int) -> Jet:
    out: Jet = {}
    for e, c in a.items():
        if e[v]:
            e2 = e[:v] + (e[v] - 1,) + e[v + 1:]
            out[e2] = c * e[v]
    return out


def _truncate(a: Jet, K: int) -> Jet:
    return {e: c for e, c in a.items() if sum(e) <= K}


def _reciprocal(a: Jet, K: int) -> Jet:
    """1 / a to degree K: (1/a0) sum_k (-(a - a0)/a0)^k."""
    zero = next(iter(a)) if a else None
    zero = tuple(0 for _ in zero) if zero is not None else None
    a0 = a.get(zero, 0)
    if a0 == 0:
        raise ZeroDivisionError("the scale vanishes at the point")
    t = {e: -c / a0 for e, c in a.items() if e != zero}
    out: Jet = {zero: 1 / a0 if isinstance(a0, Fraction) else mpmath.mpf(1) / a0}
    power: Jet = {zero: 1}
    for _ in range(K):
        power = _mul(power, t, K)
        if not power:
            break
        for e, c in power.items():
            out[e] = out.get(e, 0) + c / a0
    return out


def _to_fraction(c: sp.Expr) -> Fraction:
    if not c.is_Rational:  # e.g. cos(atan(3/4) + atan(5/12)) = 33/65
        c = sp.expand_trig(c)

    if not c.is_Rational:
        raise ValueError(f"Taylor coefficient {c} is not rational: choose a point with rational trig values")
    return Fraction(int(c.p), int(c.q))


def expr_jet(e: sp.Expr, variables: Sequence[sp.Symbol], point: dict, K: int, dps: int | None = None) -> Jet:
    """Taylor coefficients of e at the point up to total degree K: exact rationals, or (dps
    given) mpmath floats of dps digits."""
    out: Jet = {}

    @lru_cache(maxsize=None)
    def d(alpha: tuple[int, ...]) -> sp.Expr:
        if not any(alpha):
            return e
        v = next(i for i, a in enumerate(alpha) if a)
        prev = alpha[:v] + (alpha[v] - 1,) + alpha[v + 1:]
        return sp.diff(d(prev), variables[v])

    for deg in range(K + 1):
        for alpha in itertools.product(range(deg + 1), repeat=len(variables)):
            if sum(alpha) != deg:
                continue
            c = d(alpha).subs(point)
            if c != 0:
                f = _to_fraction(c) if dps is None else mpmath.mpf(str(sp.N(c, dps)))
                for a in alpha:
                    f /= factorial(a)
                if f:
                    out[alpha] = f
    return out


class PointJets:
    """Truncated Taylor jets of vector fields at one point, and of their brackets (any nested
    (X, Y) tuple of field indices): exact rationals, or mpmath floats of `dps` digits."""

    def __init__(self, fields: Sequence[sp.Matrix], q: Sequence[sp.Symbol], point: dict, K: int, dps: int | None = None,
                 scales: Sequence[sp.Expr | None] | None = None) -> None:
        """scales[j] (optional): field j is fields[j] / scales[j], its jet the product of the
        jet of fields[j] with the reciprocal jet of scales[j] (cheaper than differentiating
        the quotient)."""
        scales = list(scales) if scales is not None else [None] * len(fields)
        free = set().union(*(f.free_symbols for f in fields), *(sp.sympify(c).free_symbols for c in scales if c is not None))
        self.variables = [s for s in q if s in free]
        self.n = len(q)
        idx = {s: i for i, s in enumerate(q)}
        self.vpos = [idx[s] for s in self.variables]
        self.K = K
        self._cache: dict = {}
        self._fields = []
        for f, c in zip(fields, scales):
            jets = [expr_jet(f[i], self.variables, point, K, dps) for i in range(self.n)]
            if c is not None:
                r = _reciprocal(expr_jet(sp.sympify(c), self.variables, point, K, dps), K)
                jets = [_mul(j, r, K) for j in jets]
            self._fields.append(jets)

    def jet(self, w, order: int) -> list[Jet]:
        key = (w, order)
        hit = self._cache.get(key)
        if hit is not None:
            return hit
        if isinstance(w, int):
            if order > self.K:
                raise ValueError(f"jets of order {self.K} are too short for a bracket of this depth (order {order} needed)")
            out = [_truncate(c, order) for c in self._fields[w]]
        else:
            X, Y = self.jet(w[0], order + 1), self.jet(w[1], order + 1)
            out = []
            for i in range(self.n):
                acc: Jet = {}
                for v, c in enumerate(self.vpos):
                    for a, b, sign in ((X[c], _deriv(Y[i], v), 1), (Y[c], _deriv(X[i], v), -1)):
                        if a and b:
                            for e, val in _mul(a, b, order).items():
                                acc[e] = acc.get(e, 0) + sign * val
                out.append({e: val for e, val in acc.items() if val != 0})
        self._cache[key] = out
        return out

    def value(self, w) -> list:
        """The field of word w at the point (n numbers)."""
        zero = (0,) * len(self.variables)
        return [c.get(zero, 0) for c in self.jet(w, 0)]


def depth(w) -> int:
    return 0 if isinstance(w, int) else 1 + max(depth(w[0]), depth(w[1]))


def ad_chain(k: int):
    """The word of ad_{g1}^k g2 (field 0 = g1, field 1 = g2)."""
    w = 1
    for _ in range(k):
        w = (0, w)
    return w


def exact_rank(cols: Sequence[Sequence]) -> int:
    return int(sp.Matrix([[sp.Rational(c.numerator, c.denominator) if isinstance(c, Fraction) else sp.Integer(c) for c in col] for col in cols]).rank())


def exact_dims(fields: Sequence[sp.Matrix], q: Sequence[sp.Symbol], point: dict, L: int) -> list[int]:
    """[dim Delta_1(point), ..., dim Delta_L(point)], exact (see the module docstring)."""
    return [int(sp.Matrix(M).rank()) for M in _bracket_matrices(fields, q, point, L, None)]


def singular_values(fields: Sequence[sp.Matrix], q: Sequence[sp.Symbol], point: dict, L: int, dps: int = 40) -> list[list]:
    """The singular values of the bracket matrix of Delta_k (k = 1..L) in dps-digit arithmetic
    (for points whose trig values are not rational)."""
    mpmath.mp.dps = dps
    return [sorted(mpmath.svd_r(mpmath.matrix(M), compute_uv=False), reverse=True) for M in _bracket_matrices(fields, q, point, L, dps)]


def _bracket_matrices(fields, q, point, L, dps):
    """Per level k, the matrix (columns: the Lyndon brackets of length <= k at the point)."""
    pj = PointJets(fields, q, point, L - 1, dps)
    words = lyndon_words(L)
    lyn = set(words)
    cols: list[list] = []
    for k in range(1, L + 1):
        for s in (w for w in words if len(w) == k):
            cols.append(pj.value(standard_bracketing(s, lyn)))
        if dps is None:
            yield [[sp.Rational(c.numerator, c.denominator) if isinstance(c, Fraction) else sp.Integer(c) for c in row] for row in zip(*cols)]
        else:
            yield [[mpmath.mpf(c) for c in row] for row in zip(*cols)]


# ----- the sufficient condition of section 7.8.1 --------------------------------------------
def sufficient_condition(g1: sp.Matrix, g2: sp.Matrix, h1: sp.Expr, q, point: dict, scale: sp.Expr | None = None) -> dict:
    """The sufficient condition for chained form of section 7.8.1 at one point, exactly, for
    the generators (g1 / scale, g2) and the candidate h1: dim Delta_0 = n, Delta_1 and Delta_2
    involutive (every bracket of two generators in the span), dh1 . Delta_1 = 0 and
    dh1 . g1 = 1 (7.46). The spans use ad_{g1}^k g2 of the given g1 (its scaling matters)."""
    n = len(q)
    pj = PointJets([g1, g2], q, point, n - 1, scales=[scale, None])  # depth of [ad^{n-2}, ad^{n-3}] is n - 1
    ads = [ad_chain(k) for k in range(n - 1)]  # g2, ad g2, ..., ad^{n-2} g2
    val = {w: pj.value(w) for w in ads + [0]}
    D0, D1, D2 = [0] + ads, ads, ads[:-1]

    def involutive(D) -> bool:
        r = exact_rank([val[w] for w in D])
        return all(exact_rank([val[w] for w in D] + [pj.value((a, b))]) == r for i, a in enumerate(D) for b in D[i + 1:])

    grad = [_to_fraction(sp.diff(h1, s).subs(point)) for s in q]
    dot = lambda v: sum(a * b for a, b in zip(grad, v))  # noqa: E731
    return {
        "dim_Delta0": exact_rank([val[w] for w in D0]),
        "Delta1_involutive": involutive(D1),
        "Delta2_involutive": involutive(D2),
        "dh1_Delta1": [dot(val[w]) for w in D1],
        "dh1_g1": dot(val[0]),
    }
