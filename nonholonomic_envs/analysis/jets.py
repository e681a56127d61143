"""Truncated multivariate Taylor series ("jets") for exact numeric Lie brackets at a point.

A Lie bracket of length L evaluated at q0 needs the (L-1)-th derivatives of the input vector
fields at q0. Lambdifying symbolic brackets suffers expression swell (the N-trailer (7.28) at
length 13 is hopeless), and finite differences lose all accuracy beyond length 3. Instead we
propagate truncated Taylor expansions of the fields around q0 (Taylor-mode automatic
differentiation of the sympy expressions): a field known to order K gives its brackets
exactly (up to rounding) to order K - 1, and so on. Only the variables a field actually
depends on are expanded (the wheeled robots do not depend on x, y), which keeps the
polynomial spaces small.

Representation: a jet of order k in `nv` variables is a float array of the Taylor
coefficients of the monomials of total degree <= k, in graded order (all degree-0, then
all degree-1, ... monomials), so the jet truncated to order k' < k is a prefix of the array.
Vector jets are 2-D arrays (rows, coefficients).
"""

from __future__ import annotations

import math
from functools import lru_cache
from itertools import combinations_with_replacement
from typing import Callable, Sequence

import numpy as np
import scipy.sparse as sps
import sympy as sp

__all__ = ["JetSpace", "jet_space", "expr_to_jet", "JetEvaluationError"]

#: products with at least this many coefficient pairs go through a sparse matrix
_SPARSE_FROM = 4000


class JetEvaluationError(ValueError):
    """A sympy expression contains a construct the jet evaluator cannot expand."""


def _graded_monomials(nv: int, K: int) -> list[tuple[int, ...]]:
    monos: list[tuple[int, ...]] = []
    for d in range(K + 1):
        block = []
        for combo in combinations_with_replacement(range(nv), d):
            e = [0] * nv
            for i in combo:
                e[i] += 1
            block.append(tuple(e))
        # a fixed order inside each degree (reverse-lexicographic is fine, any fixed one is)
        block.sort(reverse=True)
        monos.extend(block)
    return monos


class JetSpace:
    """Multiplication and differentiation tables for jets in `nv` variables up to order `K`."""

    def __init__(self, nv: int, K: int) -> None:
        if nv < 0 or K < 0:
            raise ValueError(f"nv and K must be >= 0, got nv={nv}, K={K}")
        self.nv = nv
        self.K = K
        monos = _graded_monomials(nv, K)
        self.monomials = monos
        index = {e: i for i, e in enumerate(monos)}
        degree = np.array([sum(e) for e in monos], dtype=np.int64)
        #: size[k] = number of monomials of degree <= k
        self.size = [int(np.sum(degree <= k)) for k in range(K + 1)]
        self._length_to_order = {s: k for k, s in enumerate(self.size)}

        # product table: (i, j) -> r with mono_i + mono_j = mono_r, sorted by deg(r).
        # Monomials are encoded in base K+1 (no carries: every exponent of a product of
        # degree <= K is <= K), so a product's code is the sum of the codes.
        E = np.asarray(monos, dtype=np.int64).reshape(len(monos), nv)
        codes = E @ ((K + 1) ** np.arange(nv, dtype=np.int64)) if nv else np.zeros(len(monos), dtype=np.int64)
        order_codes = np.argsort(codes)
        sorted_codes = codes[order_codes]
        Is, Js, Rs = [], [], []
        for i in range(len(monos)):
            cnt = self.size[K - int(degree[i])]  # graded order: partners are a prefix
            j = np.arange(cnt, dtype=np.int64)
            r = order_codes[np.searchsorted(sorted_codes, codes[i] + codes[:cnt])]
            Is.append(np.full(cnt, i, dtype=np.int64))
            Js.append(j)
            Rs.append(r)
        I_a, J_a, R_a = np.concatenate(Is), np.concatenate(Js), np.concatenate(Rs)
        order = np.argsort(degree[R_a], kind="stable")
        self._I, self._J, self._R = I_a[order], J_a[order], R_a[order]
        rdeg = degree[self._R]
        self._pairs = [int(np.searchsorted(rdeg, k, side="right")) for k in range(K + 1)]
        self._csr: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self._row_index: dict[tuple[int, int], np.ndarray] = {}

        # derivative tables per variable: src -> dst = src - e_v, factor = exponent
        self._dsrc, self._ddst, self._dfac, self._dcount = [], [], [], []
        for v in range(nv):
            src, dst, fac = [], [], []
            for i, e in enumerate(monos):
                if e[v] > 0:
                    d = list(e)
                    d[v] -= 1
                    src.append(i)
                    dst.append(index[tuple(d)])
                    fac.append(float(e[v]))
            s, d_, f = (np.asarray(x) for x in (src, dst, fac))
            o = np.argsort(degree[d_], kind="stable") if len(d_) else np.zeros(0, dtype=np.int64)
            s, d_, f = s[o].astype(np.int64), d_[o].astype(np.int64), f[o]
            ddeg = degree[d_] if len(d_) else np.zeros(0, dtype=np.int64)
            self._dsrc.append(s)
            self._ddst.append(d_)
            self._dfac.append(f)
            self._dcount.append([int(np.sum(ddeg <= k)) for k in range(K + 1)])

    # ----- basic queries ---------------------------------------------------------------
    def order(self, a: np.ndarray) -> int:
        """Order of a jet (from its coefficient count)."""
        try:
            return self._length_to_order[a.shape[-1]]
        except KeyError as exc:  # pragma: no cover - internal misuse
            raise ValueError(f"array of length {a.shape[-1]} is not a jet of this space") from exc

    def truncate(self, a: np.ndarray, k: int) -> np.ndarray:
        if k > self.order(a):
            raise ValueError(f"cannot raise a jet of order {self.order(a)} to order {k}")
        return a[..., : self.size[k]]

    def constant(self, c: float, k: int) -> np.ndarray:
        out = np.zeros(self.size[k])
        out[0] = c
        return out

    def variable(self, v: int, value: float, k: int) -> np.ndarray:
        out = self.constant(value, k)
        if k >= 1:
            # degree-1 monomials follow the constant; find e_v
            for i in range(1, self.size[1]):
                if self.monomials[i][v] == 1:
                    out[i] = 1.0
                    break
        return out

    # ----- arithmetic ------------------------------------------------------------------
    def _mul_structure(self, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """CSR structure (indices, indptr, J permutation) of the product map at order k.

        For a fixed factor b, "multiply by b" is the sparse matrix S_b[r, i] = b[j] over the
        pairs (i, j) -> r; its sparsity pattern depends only on k, so it is built once and
        only the data b[J] changes per product.
        """
        hit = self._csr.get(k)
        if hit is None:
            p = self._pairs[k]
            size = self.size[k]
            S0 = sps.csr_matrix((np.arange(1, p + 1, dtype=float), (self._R[:p], self._I[:p])), shape=(size, size))
            perm = (S0.data - 1.0).astype(np.int64)
            hit = (S0.indices, S0.indptr, self._J[:p][perm])
            self._csr[k] = hit
        return hit

    def mul(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Truncated product; a may be (rows, M) and b (M,) or both 1-D."""
        if a.ndim == 1 and b.ndim == 2:
            return self.mul(b, a)
        if b.ndim != 1 or a.ndim not in (1, 2):
            raise ValueError("mul supports (M,)x(M,) and (rows, M)x(M,)")
        k = min(self.order(a), self.order(b))
        size = self.size[k]
        a = a[..., :size]
        p = self._pairs[k]
        if p < _SPARSE_FROM:
            # small products: gather + bincount beats building a sparse matrix
            I, J, R = self._I[:p], self._J[:p], self._R[:p]
            if a.ndim == 1:
                return np.bincount(R, weights=a[I] * b[J], minlength=size)
            rows = a.shape[0]
            idx = self._row_index.get((k, rows))
            if idx is None:
                idx = (R[None, :] + size * np.arange(rows)[:, None]).ravel()
                self._row_index[(k, rows)] = idx
            return np.bincount(idx, weights=(a[:, I] * b[J]).ravel(), minlength=rows * size).reshape(rows, size)
        indices, indptr, Jp = self._mul_structure(k)
        S = sps.csr_matrix((b[Jp], indices, indptr), shape=(size, size))
        return S @ a if a.ndim == 1 else (S @ a.T).T

    def deriv(self, a: np.ndarray, v: int) -> np.ndarray:
        """Partial derivative with respect to variable v (order drops by one)."""
        k = self.order(a)
        if k == 0:
            raise ValueError("cannot differentiate a jet of order 0")
        c = self._dcount[v][k - 1]
        out = np.zeros(a.shape[:-1] + (self.size[k - 1],))
        out[..., self._ddst[v][:c]] = a[..., self._dsrc[v][:c]] * self._dfac[v][:c]
        return out

    def series(self, a: np.ndarray, coeffs: Sequence[float]) -> np.ndarray:
        """sum_j coeffs[j] * h^j with h = a - a(q0) (nilpotent part), truncated at order k."""
        k = self.order(a)
        h = a.copy()
        h[0] = 0.0
        out = self.constant(coeffs[0], k)
        power = self.constant(1.0, k)
        for j in range(1, k + 1):
            power = self.mul(power, h)
            if coeffs[j] != 0.0:
                out = out + coeffs[j] * power
        return out

    def unary(self, a: np.ndarray, derivs: Callable[[float, int], list[float]]) -> np.ndarray:
        """F(a) from the derivatives F^(j)(c), j = 0..k, at c = a(q0) (Taylor composition)."""
        k = self.order(a)
        d = derivs(float(a[0]), k)
        return self.series(a, [d[j] / math.factorial(j) for j in range(k + 1)])

    def reciprocal(self, a: np.ndarray) -> np.ndarray:
        c = float(a[0])
        # |c| <= 1e-14 also catches cos(pi/2) = 6e-17 in floating point
        if abs(c) <= 1e-14:
            raise ZeroDivisionError(f"division by a quantity that vanishes at the point ({c:.3g})")
        k = self.order(a)
        return self.series(a, [(-1.0) ** j / c ** (j + 1) for j in range(k + 1)])

    def power(self, a: np.ndarray, p: float) -> np.ndarray:
        """a**p: exact repeated products for integer p, binomial series otherwise (a(q0) > 0)."""
        if float(p).is_integer():
            n = int(p)
            base = a if n >= 0 else self.reciprocal(a)
            n = abs(n)
            result = self.constant(1.0, self.order(a))
            while n:
                if n & 1:
                    result = self.mul(result, base)
                n >>= 1
                if n:
                    base = self.mul(base, base)
            return result
        c = float(a[0])
        if c <= 0.0:
            raise JetEvaluationError(f"non-integer power {p} of a non-positive value {c}")
        k = self.order(a)
        coeffs = []
        binom = 1.0
        for j in range(k + 1):
            coeffs.append(binom * c ** (p - j))
            binom *= (p - j) / (j + 1)
        return self.series(a, coeffs)


@lru_cache(maxsize=64)
def jet_space(nv: int, K: int) -> JetSpace:
    """Cached tables (building them is the costly part for large orders)."""
    return JetSpace(nv, K)


# ----- unary function derivatives --------------------------------------------------------
def _sin_derivs(c: float, k: int) -> list[float]:
    s, co = math.sin(c), math.cos(c)
    cyc = [s, co, -s, -co]
    return [cyc[j % 4] for j in range(k + 1)]


def _cos_derivs(c: float, k: int) -> list[float]:
    s, co = math.sin(c), math.cos(c)
    cyc = [co, -s, -co, s]
    return [cyc[j % 4] for j in range(k + 1)]


def _exp_derivs(c: float, k: int) -> list[float]:
    e = math.exp(c)
    return [e] * (k + 1)


def _log_derivs(c: float, k: int) -> list[float]:
    if c <= 0.0:
        raise JetEvaluationError(f"log of a non-positive value {c}")
    return [math.log(c)] + [(-1.0) ** (j + 1) * math.factorial(j - 1) / c**j for j in range(1, k + 1)]


_X = sp.Symbol("_x_jet", real=True)


@lru_cache(maxsize=256)
def _symbolic_derivs(func: type, k: int) -> Callable[[float], list[float]]:
    """Fallback for other unary functions (atan, sinh, ...): differentiate F symbolically."""
    exprs = [func(_X)]
    for _ in range(k):
        exprs.append(sp.diff(exprs[-1], _X))
    fns = [sp.lambdify(_X, e, modules="math") for e in exprs]
    return lambda c: [float(f(c)) for f in fns]


_UNARY: dict[type, Callable[[float, int], list[float]]] = {
    sp.sin: _sin_derivs,
    sp.cos: _cos_derivs,
    sp.exp: _exp_derivs,
    sp.log: _log_derivs,
}


def expr_to_jet(
    expr: sp.Expr,
    space: JetSpace,
    variables: Sequence[sp.Symbol],
    point: Sequence[float],
    k: int,
    cache: dict | None = None,
) -> np.ndarray:
    """The order-k jet at `point` of a sympy expression in `variables`.

    Supports numbers, the variables, +, *, powers, sin, cos, tan, cot, sec, csc, exp, log and
    any other one-argument sympy function (via symbolic derivatives). A symbol that is not in
    `variables` raises `JetEvaluationError` (systems substitute their parameter values).
    `cache` memoizes shared subexpressions across calls at the same point and order.
    """
    if cache is None:
        cache = {}
    var_index = {s: i for i, s in enumerate(variables)}

    def ev(e: sp.Expr) -> np.ndarray:
        hit = cache.get(e)
        if hit is not None:
            return hit
        out = _ev(e)
        cache[e] = out
        return out

    def _ev(e: sp.Expr) -> np.ndarray:
        if e.is_Number or e.is_NumberSymbol:
            return space.constant(float(e), k)
        if e.is_Symbol:
            if e not in var_index:
                raise JetEvaluationError(f"free symbol {e} is not a coordinate (substitute parameters first)")
            i = var_index[e]
            return space.variable(i, float(point[i]), k)
        if e.is_Add:
            out = space.constant(0.0, k)
            for a in e.args:
                out = out + ev(a)
            return out
        if e.is_Mul:
            coeff = 1.0
            out = None
            for a in e.args:
                if a.is_Number:
                    coeff *= float(a)
                    continue
                j = ev(a)
                out = j if out is None else space.mul(out, j)
            if out is None:
                return space.constant(coeff, k)
            return coeff * out
        if e.is_Pow:
            base, ex = e.args
            if not ex.is_Number:
                # b**g = exp(g log b)
                return space.unary(space.mul(ev(ex), space.unary(ev(base), _log_derivs)), _exp_derivs)
            return space.power(ev(base), float(ex))
        if isinstance(e, sp.tan):
            a = ev(e.args[0])
            return space.mul(space.unary(a, _sin_derivs), space.reciprocal(space.unary(a, _cos_derivs)))
        if isinstance(e, sp.cot):
            a = ev(e.args[0])
            return space.mul(space.unary(a, _cos_derivs), space.reciprocal(space.unary(a, _sin_derivs)))
        if isinstance(e, sp.sec):
            return space.reciprocal(space.unary(ev(e.args[0]), _cos_derivs))
        if isinstance(e, sp.csc):
            return space.reciprocal(space.unary(ev(e.args[0]), _sin_derivs))
        if isinstance(e, sp.Function) and len(e.args) == 1:
            func = type(e)
            a = ev(e.args[0])
            if func in _UNARY:
                return space.unary(a, _UNARY[func])
            fn = _symbolic_derivs(func, k)
            return space.unary(a, lambda c, kk: fn(c))
        raise JetEvaluationError(f"cannot expand {type(e).__name__} expression {e} into a Taylor jet")

    return ev(sp.sympify(expr))
