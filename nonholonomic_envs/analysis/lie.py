"""Lie brackets, ad^k and Lie derivatives: symbolic (sympy) and numeric at a point (section 7.3.1).

Convention of the chapter (section 7.3.1):

    [f, g](q) = (dg/dq) f(q) - (df/dq) g(q),

so that the flow composition (7.12) phi^{-g2}_e o phi^{-g1}_e o phi^{g2}_e o phi^{g1}_e (q0)
= q0 + e^2 [g1, g2](q0) + O(e^3) (checked by integration in tests/analysis/test_analysis_lie.py).

    ad_f g = [f, g],   ad_f^k g = [f, ad_f^{k-1} g]        (section 7.8.1)
    L_g alpha = (d alpha/dq) g                             (section 7.3.1)

Numeric evaluation uses Taylor jets (`jets.py`): `FieldJets` holds the jets of a set of
generator fields at one point, and evaluates any bracket word exactly (to rounding) there.
Words are nested tuples of generator indices, e.g. (0, (0, 1)) = [g1, [g1, g2]].
"""

from __future__ import annotations

from functools import lru_cache
from typing import Sequence, Union

import numpy as np
import sympy as sp

from nonholonomic_envs.analysis.jets import JetSpace, expr_to_jet, jet_space

__all__ = [
    "lie_bracket",
    "ad",
    "lie_derivative",
    "Word",
    "word_length",
    "word_str",
    "word_letters",
    "lyndon_words",
    "lyndon_bracket",
    "symbolic_word",
    "FieldJets",
    "bracket_at",
]

Word = Union[int, tuple]


# ----- symbolic ------------------------------------------------------------------------------
def _col(v: sp.Matrix | Sequence) -> sp.Matrix:
    m = sp.Matrix(v)
    return m if m.shape[1] == 1 else m.T


def lie_bracket(f: sp.Matrix, g: sp.Matrix, q: Sequence[sp.Symbol], simplify: bool = True) -> sp.Matrix:
    """[f, g] = (dg/dq) f - (df/dq) g, the chapter's convention (section 7.3.1)."""
    f, g = _col(f), _col(g)
    qv = sp.Matrix(list(q))
    out = g.jacobian(qv) * f - f.jacobian(qv) * g
    return sp.simplify(out) if simplify else out


def ad(f: sp.Matrix, g: sp.Matrix, q: Sequence[sp.Symbol], k: int = 1, simplify: bool = True) -> sp.Matrix:
    """ad_f^k g = [f, ad_f^{k-1} g], ad_f^0 g = g (section 7.8.1)."""
    if k < 0:
        raise ValueError(f"k must be >= 0, got {k}")
    out = _col(g)
    for _ in range(k):
        out = lie_bracket(f, out, q, simplify=simplify)
    return out


def lie_derivative(alpha: sp.Expr, g: sp.Matrix, q: Sequence[sp.Symbol], k: int = 1, simplify: bool = True) -> sp.Expr:
    """L_g^k alpha with L_g alpha = (d alpha / dq) g (section 7.3.1)."""
    if k < 0:
        raise ValueError(f"k must be >= 0, got {k}")
    g = _col(g)
    out = sp.sympify(alpha)
    for _ in range(k):
        out = sum((sp.diff(out, qi) * g[i] for i, qi in enumerate(q)), sp.Integer(0))
        if simplify:
            out = sp.simplify(out)
    return out


# ----- bracket words ---------------------------------------------------------------------------
def word_length(w: Word) -> int:
    return 1 if isinstance(w, int) else word_length(w[0]) + word_length(w[1])


def word_letters(w: Word) -> list[int]:
    return [w] if isinstance(w, int) else word_letters(w[0]) + word_letters(w[1])


def word_str(w: Word, names: Sequence[str] | None = None) -> str:
    """(0, (0, 1)) -> "[g1,[g1,g2]]" (or with the given generator names)."""
    if isinstance(w, int):
        return names[w] if names is not None else f"g{w + 1}"
    return f"[{word_str(w[0], names)},{word_str(w[1], names)}]"


def _lyndon_strings(alphabet: int, max_len: int) -> list[tuple[int, ...]]:
    """All Lyndon words over {0..alphabet-1} of length <= max_len (Duval's algorithm)."""
    out: list[tuple[int, ...]] = []
    if alphabet <= 0:
        return out
    w = [-1]
    while w:
        w[-1] += 1
        out.append(tuple(w))
        m = len(w)
        while len(w) < max_len:
            w.append(w[len(w) - m])
        while w and w[-1] == alphabet - 1:
            w.pop()
    return out


def _is_lyndon(s: tuple[int, ...]) -> bool:
    return all(s < s[i:] + s[:i] for i in range(1, len(s))) if len(s) > 1 else True


@lru_cache(maxsize=None)
def lyndon_bracket(s: tuple[int, ...]) -> Word:
    """Standard bracketing of a Lyndon word: w = u v with v its longest proper Lyndon suffix."""
    if len(s) == 1:
        return s[0]
    for i in range(1, len(s)):
        if _is_lyndon(s[i:]):
            return (lyndon_bracket(s[:i]), lyndon_bracket(s[i:]))
    raise AssertionError("unreachable: a Lyndon word of length > 1 has a proper Lyndon suffix")


def lyndon_words(alphabet: int, max_len: int) -> list[Word]:
    """The Lyndon basis of the free Lie algebra on `alphabet` generators up to `max_len`, by length.

    The brackets of length <= L of the generators span the same distribution as the Lyndon
    basis elements of length <= L (every bracket is an integer combination of basis elements
    of the same length), so the filtration Delta_L of section 7.4 is spanned by these words:
    2, 1, 2, 3, 6, 9, 18, ... words per length for two generators instead of 2^(L-1).
    """
    strings = sorted(_lyndon_strings(alphabet, max_len), key=lambda s: (len(s), s))
    return [lyndon_bracket(s) for s in strings]


def symbolic_word(w: Word, fields: Sequence[sp.Matrix], q: Sequence[sp.Symbol], cache: dict | None = None, simplify: bool = True) -> sp.Matrix:
    """The symbolic vector field of a bracket word (memoized in `cache`)."""
    if cache is None:
        cache = {}
    if w in cache:
        return cache[w]
    if isinstance(w, int):
        out = _col(fields[w])
    else:
        out = lie_bracket(symbolic_word(w[0], fields, q, cache, simplify), symbolic_word(w[1], fields, q, cache, simplify), q, simplify=simplify)
    cache[w] = out
    return out


# ----- numeric (jets) --------------------------------------------------------------------------
class FieldJets:
    """Taylor jets of generator fields at one point q0; evaluates bracket words there.

    fields: sympy column vectors in the coordinates q (parameters substituted).
    max_length: the longest bracket word that will be evaluated; the generators are expanded
    to order max_length - 1 and a word of length L is kept to order max_length - L.
    """

    def __init__(self, fields: Sequence[sp.Matrix], q: Sequence[sp.Symbol], point: Sequence[float], max_length: int) -> None:
        if max_length < 1:
            raise ValueError(f"max_length must be >= 1, got {max_length}")
        self.q = tuple(q)
        self.n = len(self.q)
        point = np.asarray(point, dtype=float).reshape(-1)
        if point.shape != (self.n,):
            raise ValueError(f"point must have {self.n} coordinates {self.q}, got shape {point.shape}")
        if not np.all(np.isfinite(point)):
            raise ValueError(f"point must be finite, got {point.tolist()}")
        self.point = point
        self.fields = [_col(f) for f in fields]
        for f in self.fields:
            if f.shape != (self.n, 1):
                raise ValueError(f"each field must have {self.n} components, got shape {f.shape}")
        free = set().union(*(f.free_symbols for f in self.fields)) if self.fields else set()
        stray = free - set(self.q)
        if stray:
            raise ValueError(f"fields contain symbols {sorted(map(str, stray))} that are not coordinates")
        # expand only in the coordinates the fields depend on
        self.var_coords = [i for i, s in enumerate(self.q) if s in free]
        self.variables = [self.q[i] for i in self.var_coords]
        self.max_length = max_length
        self.K = max_length - 1
        self.space: JetSpace = jet_space(len(self.variables), self.K)
        vp = [point[i] for i in self.var_coords]
        cache: dict = {}
        self._jets: dict[Word, np.ndarray] = {}
        for j, f in enumerate(self.fields):
            self._jets[j] = np.vstack([expr_to_jet(f[i], self.space, self.variables, vp, self.K, cache) for i in range(self.n)])

    def jet(self, w: Word) -> np.ndarray:
        """Jet (n, coefficients) of the word's field, of order max_length - length(w)."""
        hit = self._jets.get(w)
        if hit is not None:
            return hit
        if isinstance(w, int):
            raise ValueError(f"generator index {w} out of range (have {len(self.fields)} fields)")
        L = word_length(w)
        if L > self.max_length:
            raise ValueError(f"word of length {L} exceeds max_length {self.max_length}")
        target = self.max_length - L
        X = self.space.truncate(self.jet(w[0]), target + 1)
        Y = self.space.truncate(self.jet(w[1]), target + 1)
        out = self._bracket(X, Y)
        self._jets[w] = out
        return out

    def _bracket(self, X: np.ndarray, Y: np.ndarray) -> np.ndarray:
        """[X, Y] = sum_v X_v dY/dq_v - Y_v dX/dq_v over the expansion variables."""
        sp_ = self.space
        k = sp_.order(X) - 1
        out = np.zeros((self.n, sp_.size[k]))
        for v, c in enumerate(self.var_coords):
            xc = sp_.truncate(X[c], k)
            yc = sp_.truncate(Y[c], k)
            if np.any(xc):
                out += sp_.mul(sp_.deriv(Y, v), xc)
            if np.any(yc):
                out -= sp_.mul(sp_.deriv(X, v), yc)
        return out

    def value(self, w: Word) -> np.ndarray:
        """The word's vector field at q0, shape (n,)."""
        return self.jet(w)[:, 0].copy()

    def derivative(self, w: Word) -> np.ndarray:
        """Jacobian d(field)/dq at q0, shape (n, n) (needs length(w) < max_length)."""
        J = self.jet(w)
        if self.space.order(J) < 1:
            raise ValueError("increase max_length to get a Jacobian of this word")
        out = np.zeros((self.n, self.n))
        for v, c in enumerate(self.var_coords):
            out[:, c] = self.space.deriv(J, v)[:, 0]
        return out


def bracket_at(f: sp.Matrix, g: sp.Matrix, q: Sequence[sp.Symbol], point: Sequence[float]) -> np.ndarray:
    """[f, g](point) numerically (exact to rounding, via jets)."""
    return FieldJets([f, g], q, point, max_length=2).value((0, 1))
