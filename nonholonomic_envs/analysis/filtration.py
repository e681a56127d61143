"""Filtrations, growth vectors, degree of nonholonomy, accessibility and classification.

Sections 7.3.2 and 7.4 of the chapter. For a driftless system qdot = G(q) u the filtration is

    Delta_1 = span{g_1, ..., g_m},   Delta_i = Delta_{i-1} + [Delta_1, Delta_{i-1}],

r_i = dim Delta_i (growth vector), sigma_i = r_i - r_{i-1} (relative growth vector), and the
degree of nonholonomy kappa is the smallest integer with dim Delta_{kappa+1} = dim Delta_kappa
(for a regular filtration). Delta_i is spanned by the brackets of length <= i, hence by the
Lyndon basis words of length <= i (`lie.lyndon_words`), which is how it is computed.

For a system with drift qdot = f(q) + G(q) u (7.14)/(7.24) the accessibility algebra contains
f (section 7.3.2): Delta_1 = span{f, g_1, ..., g_m} and the same recursion with f among the
generators.

Classification (Propositions 1 and 2, section 7.4), with Delta_C the accessibility
distribution and k = n - m constraints:
  holonomic                 dim Delta_C = m           (p = k integrable constraints)
  partially nonholonomic    m < dim Delta_C < n       (p = n - dim Delta_C)
  completely nonholonomic   dim Delta_C = n           (p = 0)

Ranks are computed numerically and exactly (to rounding) at points, with Taylor jets. Two
modes, always labelled in the result (`generic`):
  generic=True   at random points (the rank there is the generic, maximal rank: the set
                 where it is attained is open and dense for analytic fields);
  generic=False  at a given point, where the filtration may be irregular (e.g. the 3-body
                 space robot on phi_1 + phi_2 = 0) and the degree can exceed the generic one.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any, Sequence

import numpy as np
import sympy as sp

from nonholonomic_envs.analysis.lie import FieldJets, Word, lie_bracket, lie_derivative, lyndon_words, symbolic_word, word_length, word_str
from nonholonomic_envs.systems.base import SymbolicModel, System

__all__ = [
    "Generators",
    "generators",
    "sample_points",
    "PointFiltration",
    "filtration_at",
    "Analysis",
    "analyze",
    "growth_vector",
    "degree_of_nonholonomy",
    "accessibility_rank",
    "classify",
    "is_regular",
    "is_involutive",
    "is_involutive_symbolic",
    "frobenius_integrals",
    "integrals",
    "field_singularities",
    "RANK_TOL",
]

#: Rank decisions at a point. A bracket value v counts as zero when |v| <= ZERO_TOL * S, with
#: S the largest bracket norm seen so far at that point (rounding noise of an exactly-zero
#: bracket scales with the terms that cancelled), and as independent of the span V of the
#: earlier ones when sin(angle(v, V)) = |v - P_V v| / |v| > RANK_TOL (bracket bases are
#: often ill-conditioned: the normalized N-trailer brackets reach condition numbers ~1e7, so
#: this must sit well below such genuine angles and well above rounding, ~1e-13 here).
#: Every result carries the observed margin between accepted and rejected ratios (`rank_gap`).
RANK_TOL = 1e-9
ZERO_TOL = 1e-10


# ----- the generators --------------------------------------------------------------------------
@dataclass(frozen=True)
class Generators:
    """Generator fields of the (accessibility) filtration: f first (if drift), then g_1..g_m."""

    q: tuple[sp.Symbol, ...]
    fields: tuple[sp.Matrix, ...]
    names: tuple[str, ...]
    has_drift: bool
    m: int
    system: System | None = None
    label: str = "system"

    @property
    def n(self) -> int:
        return len(self.q)

    @property
    def input_fields(self) -> tuple[sp.Matrix, ...]:
        return self.fields[1:] if self.has_drift else self.fields


def generators(target: System | SymbolicModel | Generators, include_drift: bool = True) -> Generators:
    """The generator fields of a `System` / `SymbolicModel` (drift f first when present)."""
    if isinstance(target, Generators):
        return target
    system = target if isinstance(target, System) else None
    sym = target.symbolic() if isinstance(target, System) else target
    if not isinstance(sym, SymbolicModel):
        raise ValueError(f"expected a System, SymbolicModel or Generators, got {type(target).__name__}")
    gs = [sym.G[:, j] for j in range(sym.m)]
    names = [f"g{j + 1}" for j in range(sym.m)]
    drift = include_drift and sym.f is not None and any(e != 0 for e in sym.f)
    if drift:
        gs = [sp.Matrix(sym.f)] + gs
        names = ["f"] + names
    label = type(system).__name__ if system is not None else "model"
    return Generators(q=tuple(sym.q), fields=tuple(gs), names=tuple(names), has_drift=drift, m=sym.m, system=system, label=label)


def _angle_mask(gens: Generators) -> np.ndarray:
    if gens.system is not None:
        return np.asarray(gens.system.angle_mask, dtype=bool)
    return np.zeros(gens.n, dtype=bool)


def sample_points(gens: Generators, k: int, rng: np.random.Generator, low: float = -1.0, high: float = 1.0) -> np.ndarray:
    """k random configurations: angles uniform in [-pi, pi), other coordinates in [low, high].

    Points the system flags as singular (`System.singular`, e.g. the rear-wheel car beyond
    phi_max) or where a field is not finite are rejected.
    """
    mask = _angle_mask(gens)
    out: list[np.ndarray] = []
    tries = 0
    while len(out) < k:
        tries += 1
        if tries > 200 * k:
            raise ValueError(f"could not sample {k} regular points of {gens.label} (singular almost everywhere?)")
        q = rng.uniform(low, high, size=gens.n)
        q[mask] = rng.uniform(-math.pi, math.pi, size=int(mask.sum()))
        if gens.system is not None and bool(np.asarray(gens.system.singular(q))):
            continue
        out.append(q)
    return np.asarray(out)


# ----- rank of a filtration at one point ------------------------------------------------------------
class _RankAccumulator:
    """Incremental rank of a list of vectors (Gram-Schmidt, twice) with the tolerances above."""

    def __init__(self, n: int, tol: float = RANK_TOL, zero_tol: float = ZERO_TOL) -> None:
        self.n = n
        self.tol = tol
        self.zero_tol = zero_tol
        self.Q = np.zeros((0, n))
        self.scale = 0.0
        self.min_accepted = math.inf  # smallest accepted ratio
        self.max_rejected = 0.0  # largest rejected ratio

    def observe(self, vectors: Sequence[np.ndarray]) -> None:
        for v in vectors:
            self.scale = max(self.scale, float(np.linalg.norm(v)))

    def residual(self, v: np.ndarray) -> np.ndarray:
        r = np.array(v, dtype=float)
        for _ in range(2):
            r = r - self.Q.T @ (self.Q @ r)
        return r

    def _ratio(self, v: np.ndarray) -> tuple[float, np.ndarray | None]:
        """(ratio, residual): |v| / S and None for a numerically zero v, else sin(angle) and the residual."""
        self.observe([v])
        nv = float(np.linalg.norm(v))
        if nv == 0.0 or nv <= self.zero_tol * self.scale:
            return nv / max(self.scale, 1e-300), None
        r = self.residual(v)
        return float(np.linalg.norm(r)) / nv, r

    def contains(self, v: np.ndarray) -> bool:
        """Is v (numerically) in the current span?"""
        ratio, r = self._ratio(v)
        return r is None or ratio <= self.tol

    def add(self, v: np.ndarray) -> bool:
        if self.rank >= self.n:
            return False
        ratio, r = self._ratio(v)
        if r is not None and ratio > self.tol:
            self.Q = np.vstack([self.Q, r / float(np.linalg.norm(r))])
            self.min_accepted = min(self.min_accepted, ratio)
            return True
        self.max_rejected = max(self.max_rejected, ratio)
        return False

    @property
    def rank(self) -> int:
        return self.Q.shape[0]


@dataclass
class PointFiltration:
    """dims[i-1] = dim Delta_i(q) for i = 1..len(dims), and the words that raised the rank."""

    point: np.ndarray
    dims: list[int]
    words: list[Word]  # in order of acceptance
    word_lengths: list[int]
    min_accepted: float
    max_rejected: float

    @property
    def rank(self) -> int:
        return self.dims[-1] if self.dims else 0


def filtration_at(
    gens: Generators,
    point: Sequence[float],
    max_length: int,
    stop_on_stall: bool,
    target: int | None = None,
    tol: float = RANK_TOL,
) -> PointFiltration:
    """dim Delta_i(point) for i = 1, 2, ... (Lyndon words of length i added at step i).

    Stops at full rank n (or `target`), at `max_length`, or - when `stop_on_stall` (valid at
    regular points only) - at the first i with dim Delta_{i+1} = dim Delta_i.
    """
    n = gens.n
    goal = n if target is None else target
    try:
        fj = FieldJets(gens.fields, gens.q, point, max_length)
    except ZeroDivisionError as exc:
        raise ValueError(f"the fields of {gens.label} are singular at q = {list(map(float, point))}: {exc}") from exc
    words = lyndon_words(len(gens.fields), max_length)
    acc = _RankAccumulator(n, tol)
    dims: list[int] = []
    accepted: list[Word] = []
    by_len: dict[int, list[Word]] = {}
    for w in words:
        by_len.setdefault(word_length(w), []).append(w)
    for L in range(1, max_length + 1):
        try:
            vals = [(w, fj.value(w)) for w in by_len.get(L, [])]
        except ZeroDivisionError as exc:
            raise ValueError(f"the fields of {gens.label} are singular at q = {list(map(float, point))}: {exc}") from exc
        for _, v in vals:
            if not np.all(np.isfinite(v)):
                raise ValueError(f"a bracket of {gens.label} is not finite at q = {list(map(float, point))}")
        acc.observe([v for _, v in vals])
        for w, v in vals:
            if acc.add(v):
                accepted.append(w)
        dims.append(acc.rank)
        if acc.rank >= goal:
            break
        if stop_on_stall and L >= 2 and dims[-1] == dims[-2]:
            break
    return PointFiltration(
        point=np.asarray(point, dtype=float),
        dims=dims,
        words=accepted,
        word_lengths=[word_length(w) for w in accepted],
        min_accepted=acc.min_accepted,
        max_rejected=acc.max_rejected,
    )


def _growth_from_dims(dims: Sequence[int], n: int) -> list[int]:
    """r = (dim Delta_1, ..., dim Delta_kappa): up to full rank or the first stall."""
    r: list[int] = []
    for d in dims:
        if r and d == r[-1]:
            break
        r.append(int(d))
        if d >= n:
            break
    return r


# ----- the analysis result ------------------------------------------------------------------------
@dataclass
class Analysis:
    """Result of `analyze`. `generic` says whether it holds at random points or at `point`."""

    system: str
    n: int
    m: int
    has_drift: bool
    generic: bool
    point: list[float] | None
    growth_vector: list[int]
    relative_growth_vector: list[int]
    degree_of_nonholonomy: int | None
    accessibility_rank: int
    classification: str
    integrable_constraints: int
    brackets: list[str]
    bracket_words: list[Any] = field(repr=False, default_factory=list)
    dims: list[int] = field(default_factory=list)
    regular: bool | None = None
    samples: int = 0
    samples_agree: bool | None = None
    rank_gap: tuple[float, float] = (math.inf, 0.0)
    notes: list[str] = field(default_factory=list)

    @property
    def accessible(self) -> bool:
        """Accessibility rank condition dim Delta_C = n (Theorem 2, Chow)."""
        return self.accessibility_rank == self.n

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d.pop("bracket_words")
        d["accessible"] = self.accessible
        d["rank_gap"] = {"min_accepted_residual": _finite(self.rank_gap[0]), "max_rejected_residual": _finite(self.rank_gap[1])}
        return d


def _finite(x: float) -> float | None:
    return None if not math.isfinite(x) else float(x)


def _classification(dim_c: int, gens: Generators) -> tuple[str, int]:
    n, m = gens.n, gens.m
    p = n - dim_c
    if dim_c >= n:
        return "completely nonholonomic", 0
    if dim_c <= m and not gens.has_drift:
        return "holonomic", p
    return "partially nonholonomic", p


def _generic_filtration(gens: Generators, samples: int, seed: int, tol: float) -> tuple[list[int], list[PointFiltration]]:
    rng = np.random.default_rng(seed)
    pts = sample_points(gens, samples, rng)
    max_len = max(1, gens.n - gens.m + 1)
    runs = [filtration_at(gens, p, max_len, stop_on_stall=True, tol=tol) for p in pts]
    L = max(len(r.dims) for r in runs)
    # past its end a run is constant (full rank or a stall, which at a regular point terminates)
    padded = [r.dims + [r.dims[-1]] * (L - len(r.dims)) for r in runs]
    dims = [max(col) for col in zip(*padded)]
    return dims, runs


def analyze(
    target: System | SymbolicModel | Generators,
    at: Sequence[float] | None = None,
    samples: int = 3,
    seed: int = 0,
    max_length: int | None = None,
    check_regularity: bool = True,
    tol: float = RANK_TOL,
) -> Analysis:
    """Growth vector, degree of nonholonomy, accessibility rank and class (sections 7.3.2, 7.4).

    at=None: generic analysis at `samples` random points (`generic=True`).
    at=q:    at the configuration q (`generic=False`); the brackets are taken up to
             `max_length` (default: adaptively up to 3(n - m) + 1) until the generic
             accessibility rank is reached, and regularity near q is checked by sampling.
    """
    gens = generators(target)
    n = gens.n
    gdims, gruns = _generic_filtration(gens, samples, seed, tol)
    generic_r = _growth_from_dims(gdims, n)
    dim_c = generic_r[-1]
    best = max(gruns, key=lambda r: (r.dims, -len(r.words)))
    gap = (min(r.min_accepted for r in gruns), max(r.max_rejected for r in gruns))
    agree = all(_growth_from_dims(r.dims, n) == generic_r for r in gruns)
    cls, p = _classification(dim_c, gens)
    notes: list[str] = []
    if not agree:
        notes.append("the random sample points disagree; generic ranks are the maxima over the samples")

    if at is None:
        r = generic_r
        kappa = len(r)
        return Analysis(
            system=gens.label,
            n=n,
            m=gens.m,
            has_drift=gens.has_drift,
            generic=True,
            point=None,
            growth_vector=r,
            relative_growth_vector=_relative(r),
            degree_of_nonholonomy=kappa,
            accessibility_rank=dim_c,
            classification=cls,
            integrable_constraints=p,
            brackets=[word_str(w, gens.names) for w in best.words],
            bracket_words=list(best.words),
            dims=list(gdims),
            regular=True if agree else None,
            samples=samples,
            samples_agree=agree,
            rank_gap=gap,
            notes=notes,
        )

    q0 = np.asarray(at, dtype=float).reshape(-1)
    if q0.shape != (n,):
        raise ValueError(f"at must have {n} coordinates {tuple(map(str, gens.q))}, got {q0.size}")
    if not np.all(np.isfinite(q0)):
        raise ValueError(f"at must be finite, got {q0.tolist()}")
    if gens.system is not None and bool(np.asarray(gens.system.singular(q0))):
        notes.append(f"the system flags this configuration ({gens.system.singular_reason()}); analysed anyway")
    cap = max_length if max_length is not None else max(3 * (n - gens.m) + 1, n - gens.m + 2)
    L = min(cap, n - gens.m + 2) if max_length is None else cap
    while True:
        pf = filtration_at(gens, q0, L, stop_on_stall=False, target=dim_c, tol=tol)
        if pf.rank >= dim_c or L >= cap:
            break
        L = min(cap, 2 * L)
    dims = pf.dims
    reached = pf.rank >= dim_c
    # at the point, r lists dim Delta_i(q) up to the first i where the generic rank is reached
    r = list(dims)
    kappa = len(r) if reached else None
    if not reached:
        notes.append(f"rank {pf.rank} < generic accessibility rank {dim_c} with brackets up to length {L}; raise max_length")
    regular = None
    if check_regularity:
        regular = is_regular(gens, q0, length=max(len(generic_r) + 1, 2), tol=tol)
        if not regular:
            notes.append("the filtration is not regular at this point: r and kappa are those of the point (section 7.4)")
    point_cls, point_p = _classification(pf.rank, gens)
    return Analysis(
        system=gens.label,
        n=n,
        m=gens.m,
        has_drift=gens.has_drift,
        generic=False,
        point=q0.tolist(),
        growth_vector=[int(d) for d in r],
        relative_growth_vector=_relative(r),
        degree_of_nonholonomy=kappa,
        accessibility_rank=int(pf.rank),
        classification=point_cls if reached else cls,
        integrable_constraints=point_p if reached else p,
        brackets=[word_str(w, gens.names) for w in pf.words],
        bracket_words=list(pf.words),
        dims=list(dims),
        regular=regular,
        samples=1,
        samples_agree=None,
        rank_gap=(pf.min_accepted, pf.max_rejected),
        notes=notes,
    )


def _relative(r: Sequence[int]) -> list[int]:
    return [int(r[i] - (r[i - 1] if i else 0)) for i in range(len(r))]


def growth_vector(target, at=None, **kw) -> list[int]:
    """r = (dim Delta_1, ..., dim Delta_kappa) (section 7.4), generic or at a point."""
    return analyze(target, at=at, check_regularity=False, **kw).growth_vector


def degree_of_nonholonomy(target, at=None, **kw) -> int | None:
    """kappa (section 7.4): generic, or at a point (smallest i with dim Delta_i(q) = dim Delta_C)."""
    return analyze(target, at=at, check_regularity=False, **kw).degree_of_nonholonomy


def accessibility_rank(target, at=None, **kw) -> int:
    """dim Delta_C (with f among the generators for systems with drift, section 7.3.2)."""
    return analyze(target, at=at, check_regularity=False, **kw).accessibility_rank


def classify(target, at=None, **kw) -> tuple[str, int]:
    """(class, p): "holonomic" | "partially nonholonomic" | "completely nonholonomic" and the
    number p of integrable constraints (Proposition 2)."""
    a = analyze(target, at=at, check_regularity=False, **kw)
    return a.classification, a.integrable_constraints


def is_regular(target, q0: Sequence[float], length: int | None = None, radius: float = 1e-3, samples: int = 6, seed: int = 1, tol: float = RANK_TOL) -> bool:
    """Sampled regularity of the filtration near q0 (section 7.4): dim Delta_i(q) = dim Delta_i(q0)
    for i <= length at `samples` random points within `radius` of q0."""
    gens = generators(target)
    if length is None:
        length = gens.n - gens.m + 1
    q0 = np.asarray(q0, dtype=float)
    base = filtration_at(gens, q0, length, stop_on_stall=False, tol=tol).dims
    rng = np.random.default_rng(seed)
    for _ in range(samples):
        q = q0 + radius * rng.standard_normal(gens.n)
        d = filtration_at(gens, q, length, stop_on_stall=False, tol=tol).dims
        if d != base:
            return False
    return True


# ----- involutivity and Frobenius ----------------------------------------------------------------
@dataclass
class Involutivity:
    involutive: bool
    generic: bool
    dim: int
    offending: list[tuple[int, int]]


def is_involutive(fields: Sequence[sp.Matrix], q: Sequence[sp.Symbol], at: Sequence[float] | None = None, samples: int = 3,
                  seed: int = 0, angle_mask: Sequence[bool] | None = None, tol: float = RANK_TOL) -> Involutivity:
    """Is span{fields} closed under brackets (section 7.3.1)? Numeric, at random points or `at`.

    Returns the pairs (i, j) whose bracket leaves the span. At a point, involutivity of a
    distribution also needs its dimension to be constant nearby (Frobenius, Theorem 1).
    """
    fields = [sp.Matrix(f) for f in fields]
    n = len(q)
    if at is None:
        rng = np.random.default_rng(seed)
        pts = rng.uniform(-1, 1, size=(samples, n))
        if angle_mask is not None:
            mk = np.asarray(angle_mask, dtype=bool)
            pts[:, mk] = rng.uniform(-math.pi, math.pi, size=(samples, int(mk.sum())))
    else:
        pts = np.asarray(at, dtype=float).reshape(1, n)
    offending: set[tuple[int, int]] = set()
    dim = 0
    for p in pts:
        fj = FieldJets(fields, q, p, max_length=2)
        acc = _RankAccumulator(n, tol)
        vals = [fj.value(i) for i in range(len(fields))]
        brs = {(i, j): fj.value((i, j)) for i in range(len(fields)) for j in range(i + 1, len(fields))}
        acc.observe(vals)
        for v in vals:
            acc.add(v)
        dim = max(dim, acc.rank)
        for ij, v in brs.items():
            if not acc.contains(v):
                offending.add(ij)
    return Involutivity(involutive=not offending, generic=at is None, dim=dim, offending=sorted(offending))


def is_involutive_symbolic(fields: Sequence[sp.Matrix], q: Sequence[sp.Symbol]) -> bool:
    """Exact check with sympy: rank[fields, all pairwise brackets] == rank[fields]."""
    fields = [sp.Matrix(f) for f in fields]
    D = sp.Matrix.hstack(*fields)
    brs = [lie_bracket(fields[i], fields[j], q) for i in range(len(fields)) for j in range(i + 1, len(fields))]
    if not brs:
        return True
    return sp.Matrix.hstack(D, *brs).rank(simplify=True) == D.rank(simplify=True)


def _rationalize(e):
    """Floats -> exact rationals (so that sympy can cancel, e.g. (2.5 + c)/(5.0 + 2 c) = 1/2)."""
    return e.applyfunc(lambda x: sp.nsimplify(x, rational=True)) if isinstance(e, sp.MatrixBase) else sp.nsimplify(e, rational=True)


def _is_closed(w: Sequence[sp.Expr], q: Sequence[sp.Symbol]) -> bool:
    for i in range(len(q)):
        for j in range(i + 1, len(q)):
            if sp.simplify(sp.diff(w[i], q[j]) - sp.diff(w[j], q[i])) != 0:
                return False
    return True


def _potential(w: Sequence[sp.Expr], q: Sequence[sp.Symbol]) -> sp.Expr | None:
    """h with dh = w for a closed 1-form w (successive integration)."""
    h = sp.Integer(0)
    for i, qi in enumerate(q):
        resid = sp.simplify(w[i] - sp.diff(h, qi))
        if resid == 0:
            continue
        if any(resid.has(qj) for qj in q[:i]):
            return None
        part = sp.integrate(resid, qi)
        if part.has(sp.Integral):
            return None
        h = h + part
    return sp.simplify(h)


def _integrate_codistribution(covectors: Sequence[Sequence[sp.Expr]], q: tuple, fields: Sequence[sp.Matrix]) -> list[sp.Expr] | None:
    """Integrals of an integrable codistribution given by row covectors (see frobenius_integrals)."""
    if not covectors:
        return []
    W = sp.Matrix([list(w) for w in covectors])
    # reduced row echelon form: each row is dq_pivot + ..., the "simple manipulations" of 7.2
    W = W.rref(simplify=True)[0]
    hs: list[sp.Expr] = []
    for i in range(W.shape[0]):
        w = [sp.simplify(x) for x in W[i, :]]
        if all(x == 0 for x in w):
            continue
        found = None
        candidates = [sp.Integer(1)] + [1 / x for x in w if x != 0 and not x.is_number]
        for gamma in candidates:
            wg = [sp.simplify(gamma * x) for x in w]
            if _is_closed(wg, q):
                h = _potential(wg, q)
                if h is not None:
                    found = h
                    break
        if found is None:
            return None
        hs.append(found)
    # verify: L_g h = 0 for every field and independent differentials
    for h in hs:
        for g in fields:
            if sp.simplify(lie_derivative(h, g, q, simplify=False)) != 0:
                return None
    J = sp.Matrix([[sp.diff(h, qi) for qi in q] for h in hs])
    if J.rank(simplify=True) != len(hs):
        return None
    return hs


def frobenius_integrals(fields: Sequence[sp.Matrix], q: Sequence[sp.Symbol]) -> list[sp.Expr] | None:
    """Independent h_1..h_{n-d} with L_g h_i = 0 for every g in span{fields} (7.13), if sympy can.

    The distribution must be involutive (Frobenius, Theorem 1). Method: the annihilating
    covectors (left null space of [fields]) in reduced row echelon form, each row tried with
    the integrating factors 1 and 1/w_j (7.7), integrated when closed (7.8); every h is
    checked with L_g h = 0. Returns None when this fails (not every integrable case has an
    elementary closed form that this finds).
    """
    q = tuple(q)
    fields = [_rationalize(sp.Matrix(f)) for f in fields]
    D = sp.Matrix.hstack(*fields)
    covectors = [list(w) for w in D.T.nullspace(simplify=True)]
    return _integrate_codistribution(covectors, q, fields)


def _constant_nullspace(M: sp.Matrix, q: tuple, seed: int) -> list[sp.Matrix] | None:
    """Constant vectors lambda with lambda^T M(q) = 0, if the left null space is constant.

    The numeric left null space at a few random points is compared; if it is the same
    everywhere, its (rationalized) basis is returned after an exact sympy check. This
    avoids sympy's slow simplification of trigonometric null spaces (the omnidirectional
    robot: lambda = (1, 1, 1), the sum of the three constraints of (7.9)).
    """
    f = sp.lambdify([q], M, modules="numpy")
    rng = np.random.default_rng(seed)
    bases = []
    for _ in range(3):
        Mv = np.asarray(f(rng.uniform(-np.pi, np.pi, size=len(q))), dtype=float)
        u, sv, vt = np.linalg.svd(Mv.T)
        rank = int(np.sum(sv > 1e-9 * max(1.0, sv.max(initial=0.0))))
        N = vt[rank:]  # rows span the null space of M^T
        if N.shape[0] == 0:
            return None
        bases.append(N)
    P0 = bases[0].T @ bases[0]
    if any(not np.allclose(B.T @ B, P0, atol=1e-9) for B in bases[1:]):
        return None
    # a rational basis: reduced row echelon form of the projector's row space
    R = sp.Matrix(bases[0]).applyfunc(lambda x: sp.nsimplify(x, [sp.sqrt(2), sp.sqrt(3)], tolerance=1e-10))
    R = R.rref()[0]
    lams = [R[i, :].T for i in range(R.shape[0]) if any(x != 0 for x in R[i, :])]
    for lam in lams:
        if any(sp.simplify(sp.expand_trig(x)) != 0 for x in (lam.T * M)):
            return None
    return lams


def integrals(target, seed: int = 0) -> list[sp.Expr] | None:
    """The p integrals h(q) of a holonomic or partially nonholonomic system (Proposition 2).

    The accessibility distribution Delta_C is involutive; its basis is g_1..g_m plus the
    brackets the generic analysis found. When the system has a Pfaffian matrix A(q), the
    annihilator of Delta_C is sought inside span{a_i} (it is contained in it, since
    Delta_C contains ker A^T): covectors A(q) lambda(q) with lambda^T A^T [brackets] = 0,
    a k-dimensional problem instead of an n-dimensional one. Returns [] for a completely
    nonholonomic system and None if sympy cannot integrate.
    """
    gens = generators(target)
    a = analyze(gens, seed=seed, check_regularity=False)
    if a.integrable_constraints == 0:
        return []
    cache: dict = {}
    basis = [_rationalize(symbolic_word(w, gens.fields, gens.q, cache)) for w in a.bracket_words]
    sym = gens.system.symbolic() if gens.system is not None else None
    if sym is not None and sym.A is not None and not gens.has_drift:
        A = _rationalize(sym.A)
        extra = [b for w, b in zip(a.bracket_words, basis) if not isinstance(w, int)]
        if extra:
            M = A.T * sp.Matrix.hstack(*extra)  # k x (d - m)
            lams = _constant_nullspace(M, gens.q, seed)
            if lams is None:
                lams = M.applyfunc(sp.simplify).T.nullspace(simplify=True)
            covectors = [list((A * lam).applyfunc(sp.simplify)) for lam in lams]
        else:
            covectors = [list(A[:, i]) for i in range(A.shape[1])]
        return _integrate_codistribution(covectors, gens.q, basis)
    return frobenius_integrals(basis, gens.q)


def field_singularities(target) -> list[tuple[sp.Symbol, list[sp.Expr]]]:
    """Where the input fields are undefined: real zeros of their denominators, per coordinate.

    E.g. the rear-wheel car (7.27): [(phi, [-pi/2, pi/2])] (mod pi) - the control singularity
    of section 7.5.1. Periodic solution sets are reported over one period [-pi, pi).
    """
    gens = generators(target)
    found: dict[sp.Symbol, set] = {}
    for f in gens.fields:
        for e in f:
            e = sp.together(sp.sympify(e).rewrite(sp.cos) if e.has(sp.tan, sp.sec) else e)
            _, den = sp.fraction(e)
            if den.is_number:
                continue
            for qi in gens.q:
                if not den.has(qi):
                    continue
                sols = sp.solveset(den, qi, domain=sp.Interval.Ropen(-sp.pi, sp.pi))
                if isinstance(sols, sp.FiniteSet):
                    found.setdefault(qi, set()).update(sols)
    return [(qi, sorted(found[qi], key=lambda s: float(s))) for qi in gens.q if qi in found]
