"""Chained form (7.45): Murray's test, the sufficient condition, and the chapter's transformations.

Section 7.8.1. The two-input one-chain form is

    z1dot = v1, z2dot = v2, z3dot = z2 v1, ..., zndot = z_{n-1} v1            (7.45)

* `murray_test`: Murray's necessary and sufficient condition: with Delta = span{g1, g2},
  E_1 = F_1 = Delta, E_{i+1} = E_i + [E_i, E_i], F_{i+1} = F_i + [F_i, F_1], the system is
  (locally, around a point) convertible iff dim E_i = dim F_i = i + 1, i = 1..n-1.
* `sufficient_test`: the sufficient condition with Delta_0, Delta_1, Delta_2 of section 7.8.1
  (dim Delta_0 = n, Delta_1 and Delta_2 involutive, h1 of (7.46) exists). The existence of
  h1 with dh1 . Delta_1 = 0 and dh1 . g1 = 1 is decided by an equivalent bracket condition:
  the 1-form w fixed by w(Delta_1) = 0, w(g1) = 1 is closed iff w([X, Y]) = 0 for X, Y in
  Delta_1 (involutivity) and w([g1, ad^k g2]) = 0, i.e. ad_{g1}^{n-1} g2 lies in Delta_1.
* `special_form`: rescale g1 so that g1_i = 1 on a coordinate where g2_i = 0 (the chapter's
  "scale the input u1 so that it enters directly into xdot"); then h1 = q_i.
* `ChainedTransform`: a state map z = phi(q) with its inverse and the input map v = beta(q) u,
  numerically (batched) and symbolically; `unicycle_transform()` (global, section 7.8.2) and
  `car_transform(l)` (rear-wheel car (7.27), local, section 7.8.1); `transform_from_functions`
  builds the map of the sufficient condition from h1, h2 (z = (h1, L^{n-2} h2, ..., h2)).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np
import sympy as sp

from nonholonomic_envs.analysis.filtration import RANK_TOL, Generators, _RankAccumulator, generators, sample_points
from nonholonomic_envs.analysis.lie import FieldJets, Word, lie_derivative, lyndon_words, word_length
from nonholonomic_envs.systems.base import SymbolicModel, batched_lambdify

__all__ = [
    "chained_form_model",
    "MurrayResult",
    "murray_test",
    "SufficientResult",
    "sufficient_test",
    "special_form",
    "ChainedTransform",
    "unicycle_transform",
    "car_transform",
    "transform_from_functions",
]


def chained_form_model(n: int, names: str = "z") -> SymbolicModel:
    """The one-chain form (7.45) in n variables z1..zn (symbols named `names`1..n)."""
    if n < 2:
        raise ValueError(f"n must be >= 2, got {n}")
    z = sp.symbols(f"{names}1:{n + 1}", real=True)
    g1 = [1, 0] + [z[i - 1] for i in range(2, n)]
    g2 = [0, 1] + [0] * (n - 2)
    return SymbolicModel(q=tuple(z), G=sp.Matrix([g1, g2]).T)


def _two_input(gens: Generators, what: str) -> None:
    if gens.has_drift:
        raise ValueError(f"{what} applies to driftless systems; {gens.label} has a drift")
    if gens.m != 2:
        raise ValueError(f"{what} applies to two-input systems; {gens.label} has m = {gens.m}")


# ----- Murray's necessary and sufficient test --------------------------------------------------
@dataclass
class MurrayResult:
    convertible: bool
    generic: bool
    E_dims: list[int]
    F_dims: list[int]
    reason: str
    points: int = 1

    def to_dict(self) -> dict:
        return {"convertible": self.convertible, "generic": self.generic, "E_dims": self.E_dims, "F_dims": self.F_dims, "reason": self.reason}


def _span_dim(vals: Sequence[np.ndarray], n: int, tol: float) -> tuple[int, list[int]]:
    acc = _RankAccumulator(n, tol)
    acc.observe(vals)
    picked = [i for i, v in enumerate(vals) if acc.add(v)]
    return acc.rank, picked


def _murray_at(gens: Generators, q0: np.ndarray, tol: float) -> MurrayResult:
    n = gens.n
    depth = max(2, 2 * (n - 2))
    fj = FieldJets(gens.fields, gens.q, q0, max_length=depth)
    words = lyndon_words(2, n - 1)
    E_dims: list[int] = []
    F_dims: list[int] = []
    basis: list[Word] = []  # words spanning E_i = F_i at the current step
    for i in range(1, n):
        Fw = [w for w in words if word_length(w) <= i]
        dF, pickedF = _span_dim([fj.value(w) for w in Fw], n, tol)
        F_dims.append(dF)
        if i == 1:
            dE = dF
            basis = [Fw[j] for j in pickedF]
        else:
            cand = list(basis) + [(a, b) for ia, a in enumerate(basis) for b in basis[ia + 1 :]]
            dE, _ = _span_dim([fj.value(w) for w in cand], n, tol)
        E_dims.append(dE)
        if dE != i + 1 or dF != i + 1:
            which = "E" if dE != i + 1 else "F"
            return MurrayResult(False, False, E_dims, F_dims, f"dim {which}_{i} = {dE if which == 'E' else dF} != {i + 1}")
        basis = [Fw[j] for j in pickedF]
    return MurrayResult(True, False, E_dims, F_dims, f"dim E_i = dim F_i = i + 1 for i = 1..{n - 1}")


def murray_test(target, at: Sequence[float] | None = None, samples: int = 3, seed: int = 0, tol: float = RANK_TOL) -> MurrayResult:
    """Murray's necessary and sufficient condition for (local) conversion to chained form.

    Generic (at random points) unless `at` is given. The condition is invariant under input
    transformations v = beta(q) u, so it is a property of the distribution Delta.
    """
    gens = generators(target)
    _two_input(gens, "Murray's test")
    if at is not None:
        return _murray_at(gens, np.asarray(at, dtype=float), tol)
    pts = sample_points(gens, samples, np.random.default_rng(seed))
    res = [_murray_at(gens, p, tol) for p in pts]
    # majority over the random points (they should all agree; `agree` records it)
    yes = [r for r in res if r.convertible]
    no = [r for r in res if not r.convertible]
    r = yes[0] if len(yes) > len(no) else no[0]
    reason = r.reason if not (yes and no) else r.reason + f" ({len(yes)} of {len(res)} random points convertible)"
    return MurrayResult(r.convertible, True, r.E_dims, r.F_dims, reason, points=samples)


# ----- the sufficient condition ------------------------------------------------------------------
@dataclass
class SufficientResult:
    satisfied: bool
    generic: bool
    dim_Delta0: int
    Delta1_involutive: bool
    Delta2_involutive: bool
    h1_exists: bool
    reason: str

    def to_dict(self) -> dict:
        return dict(self.__dict__)


def _ad_word(k: int) -> Word:
    w: Word = 1
    for _ in range(k):
        w = (0, w)
    return w


def _involutive_at(fj: FieldJets, words: Sequence[Word], n: int, tol: float) -> bool:
    acc = _RankAccumulator(n, tol)
    vals = [fj.value(w) for w in words]
    acc.observe(vals)
    for v in vals:
        acc.add(v)
    return all(acc.contains(fj.value((a, b))) for i, a in enumerate(words) for b in words[i + 1 :])


def _sufficient_at(gens: Generators, q0: np.ndarray, tol: float) -> SufficientResult:
    n = gens.n
    fj = FieldJets(gens.fields, gens.q, q0, max_length=max(2, 2 * (n - 1)))
    D0 = [0] + [_ad_word(k) for k in range(n - 1)]
    D1 = [_ad_word(k) for k in range(n - 1)]
    D2 = [_ad_word(k) for k in range(n - 2)]
    d0, _ = _span_dim([fj.value(w) for w in D0], n, tol)
    inv1 = _involutive_at(fj, D1, n, tol)
    inv2 = _involutive_at(fj, D2, n, tol)
    # h1 exists iff the 1-form w with w(Delta_1) = 0, w(g1) = 1 is closed iff ad^{n-1} g2 in Delta_1
    acc = _RankAccumulator(n, tol)
    vals1 = [fj.value(w) for w in D1]
    acc.observe(vals1)
    for v in vals1:
        acc.add(v)
    h1 = inv1 and d0 == n and acc.contains(fj.value(_ad_word(n - 1)))
    ok = d0 == n and inv1 and inv2 and h1
    if ok:
        reason = "dim Delta_0 = n, Delta_1 and Delta_2 involutive, h1 of (7.46) exists"
    else:
        fails = []
        if d0 != n:
            fails.append(f"dim Delta_0 = {d0} < n = {n}")
        if not inv1:
            fails.append("Delta_1 not involutive")
        if not inv2:
            fails.append("Delta_2 not involutive")
        if not h1:
            fails.append("no h1 with dh1 Delta_1 = 0, dh1 g1 = 1 (ad^{n-1} g2 not in Delta_1)")
        reason = "; ".join(fails)
    return SufficientResult(ok, False, d0, inv1, inv2, h1, reason)


def sufficient_test(target, at: Sequence[float] | None = None, samples: int = 3, seed: int = 0, tol: float = RANK_TOL) -> SufficientResult:
    """The sufficient condition of section 7.8.1 for the fields *as given* (g1 generating).

    It depends on the choice of g1 (input scaling); see `special_form` for the chapter's
    normalization.
    """
    gens = generators(target)
    _two_input(gens, "the sufficient condition")
    if at is not None:
        return _sufficient_at(gens, np.asarray(at, dtype=float), tol)
    pts = sample_points(gens, samples, np.random.default_rng(seed))
    res = [_sufficient_at(gens, p, tol) for p in pts]
    yes = [x for x in res if x.satisfied]
    no = [x for x in res if not x.satisfied]
    r = yes[0] if len(yes) > len(no) else no[0]
    if yes and no:
        r.reason += f" ({len(yes)} of {len(res)} random points satisfy it)"
    r.generic = True
    return r


def special_form(target) -> tuple[SymbolicModel, int]:
    """(model with g1 / g1_i, i): rescale the generating field so that its i-th component is 1,
    for the first coordinate i with g2_i = 0 and g1_i not identically 0 (section 7.8.1).

    In the special form g1 = (.., 1, ..), g2 = (.., 0, ..) Delta_1 lies in ker dq_i, so it is
    involutive and h1 = q_i (the chapter's car example: u~1 = u1 cos(theta), h1 = x).
    """
    gens = generators(target)
    _two_input(gens, "special_form")
    g1, g2 = gens.fields
    for i in range(gens.n):
        if sp.simplify(g2[i]) == 0 and sp.simplify(g1[i]) != 0:
            G = sp.Matrix.hstack((g1 / g1[i]).applyfunc(sp.simplify), g2)
            return SymbolicModel(q=gens.q, G=G), i
    raise ValueError(f"{gens.label}: no coordinate with g2_i = 0 and g1_i != 0; reorder the inputs")


# ----- transformations ---------------------------------------------------------------------------
@dataclass
class ChainedTransform:
    """z = phi(q), v = beta(q) u turning qdot = G(q) u into the chained form (7.45).

    q, z: symbols; z_of_q: phi(q); q_of_z: phi^{-1}(z) (None: numeric Newton inverse);
    u_of_qv: u as a (linear in v) expression of q and v. `is_global` and `domain` say where
    the map is a diffeomorphism.
    """

    name: str
    q: tuple[sp.Symbol, ...]
    z: tuple[sp.Symbol, ...]
    v: tuple[sp.Symbol, sp.Symbol]
    z_of_q: sp.Matrix
    q_of_z: sp.Matrix | None
    u_of_qv: sp.Matrix
    is_global: bool
    domain: str
    in_domain: Callable[[np.ndarray], np.ndarray]
    reference: str = ""
    _cache: dict = field(default_factory=dict, repr=False)

    @property
    def n(self) -> int:
        return len(self.q)

    # ----- symbolic ------------------------------------------------------------------------------
    def input_matrix(self) -> sp.Matrix:
        """B(q) with u = B(q) v (so beta(q) = B(q)^{-1})."""
        return self.u_of_qv.jacobian(sp.Matrix(self.v))

    def v_of_qu(self, u: Sequence[sp.Symbol]) -> sp.Matrix:
        """v = beta(q) u symbolically."""
        return (self.input_matrix().inv() * sp.Matrix(u)).applyfunc(sp.simplify)

    def _subs_q(self, model: SymbolicModel) -> dict:
        if model.n != self.n:
            raise ValueError(f"transform {self.name} is for n = {self.n}, model has n = {model.n}")
        return dict(zip(model.q, self.q))

    def pushforward_q(self, model: SymbolicModel) -> sp.Matrix:
        """d phi/dq G(q) B(q): the transformed fields, as functions of q (n x 2)."""
        G = model.G.subs(self._subs_q(model))
        return (self.z_of_q.jacobian(sp.Matrix(self.q)) * G * self.input_matrix()).applyfunc(sp.simplify)

    def residual_q(self, model: SymbolicModel) -> sp.Matrix:
        """pushforward - chained-form fields evaluated at z = phi(q); zero iff the map works."""
        ch = chained_form_model(self.n).G.subs(dict(zip(chained_form_model(self.n).q, list(self.z_of_q))))
        return (self.pushforward_q(model) - ch).applyfunc(lambda e: sp.simplify(sp.expand_trig(e)))

    def pushforward_z(self, model: SymbolicModel) -> sp.Matrix:
        """The transformed fields as functions of z (needs q_of_z)."""
        if self.q_of_z is None:
            raise ValueError(f"transform {self.name} has no symbolic inverse")
        P = self.pushforward_q(model)
        return P.subs(dict(zip(self.q, list(self.q_of_z)))).applyfunc(sp.simplify)

    def residual_z(self, model: SymbolicModel) -> sp.Matrix:
        ch = chained_form_model(self.n).G.subs(dict(zip(chained_form_model(self.n).q, self.z)))
        return (self.pushforward_z(model) - ch).applyfunc(sp.simplify)

    # ----- numeric (batched) -----------------------------------------------------------------------
    def _fn(self, key: str, expr: sp.Matrix, args: Sequence[sp.Symbol]) -> Callable:
        f = self._cache.get(key)
        if f is None:
            f = batched_lambdify(expr, args)
            self._cache[key] = f
        return f

    def forward(self, q: np.ndarray) -> np.ndarray:
        """z = phi(q), (..., n) -> (..., n)."""
        return self._fn("fwd", self.z_of_q, self.q)(np.asarray(q, dtype=float))[..., 0]

    def inverse(self, z: np.ndarray, q_guess: np.ndarray | None = None) -> np.ndarray:
        """q = phi^{-1}(z), (..., n) -> (..., n) (Newton from q_guess if no symbolic inverse)."""
        z = np.asarray(z, dtype=float)
        if self.q_of_z is not None:
            return self._fn("inv", self.q_of_z, self.z)(z)[..., 0]
        J = self._fn("jac", self.z_of_q.jacobian(sp.Matrix(self.q)), self.q)
        q = np.zeros_like(z) if q_guess is None else np.array(np.broadcast_to(q_guess, z.shape), dtype=float)
        for _ in range(50):
            r = self.forward(q) - z
            if np.max(np.abs(r), initial=0.0) < 1e-13:
                break
            q = q - np.linalg.solve(J(q), r[..., None])[..., 0]
        return q

    def input_from_chained(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """u = beta(q)^{-1} v, batched."""
        B = self._fn("B", self.input_matrix(), self.q)(np.asarray(q, dtype=float))
        return np.einsum("...ij,...j->...i", B, np.asarray(v, dtype=float))

    def input_to_chained(self, q: np.ndarray, u: np.ndarray) -> np.ndarray:
        """v = beta(q) u, batched."""
        B = self._fn("B", self.input_matrix(), self.q)(np.asarray(q, dtype=float))
        return np.linalg.solve(B, np.asarray(u, dtype=float)[..., None])[..., 0]


def unicycle_transform() -> ChainedTransform:
    """Unicycle (7.26) -> chained form, section 7.8.2 (globally defined):

    z1 = theta, z2 = x cos(theta) + y sin(theta), z3 = x sin(theta) - y cos(theta),
    u = [[z3, 1], [1, 0]] v.
    """
    x, y, th = sp.symbols("x y theta", real=True)
    z = sp.symbols("z1:4", real=True)
    v = sp.symbols("v1 v2", real=True)
    z3 = x * sp.sin(th) - y * sp.cos(th)
    z_of_q = sp.Matrix([th, x * sp.cos(th) + y * sp.sin(th), z3])
    q_of_z = sp.Matrix([z[1] * sp.cos(z[0]) + z[2] * sp.sin(z[0]), z[1] * sp.sin(z[0]) - z[2] * sp.cos(z[0]), z[0]])
    u_of_qv = sp.Matrix([[z3, 1], [1, 0]]) * sp.Matrix(v)
    return ChainedTransform(
        name="unicycle",
        q=(x, y, th),
        z=tuple(z),
        v=tuple(v),
        z_of_q=z_of_q,
        q_of_z=q_of_z,
        u_of_qv=u_of_qv,
        is_global=True,
        domain="all of R^2 x S^1",
        in_domain=lambda q: np.ones(np.shape(q)[:-1], dtype=bool),
        reference="section 7.8.2",
    )


def car_transform(l: float | sp.Expr) -> ChainedTransform:
    """Rear-wheel-drive car (7.27), q = (x, y, theta, phi) -> chained form (section 7.8.1), local:

    u~1 = u1 cos(theta) (so that u~1 enters xdot directly), h1 = x, h2 = y,
    z1 = x, z2 = sec^3(theta) tan(phi) / l, z3 = tan(theta), z4 = y,
    u~1 = v1,  u~2 = u2 = -3 sin(theta) sin^2(phi) / (l cos^2(theta)) v1 + l cos^3(theta) cos^2(phi) v2.

    Defined for |theta| < pi/2 and |phi| < pi/2.
    """
    l = sp.nsimplify(l)
    x, y, th, ph = sp.symbols("x y theta phi", real=True)
    z = sp.symbols("z1:5", real=True)
    v = sp.symbols("v1 v2", real=True)
    z_of_q = sp.Matrix([x, sp.sec(th) ** 3 * sp.tan(ph) / l, sp.tan(th), y])
    q_of_z = sp.Matrix([z[0], z[3], sp.atan(z[2]), sp.atan(l * z[1] / (1 + z[2] ** 2) ** sp.Rational(3, 2))])
    u1t = v[0]
    u2 = -3 * sp.sin(th) / (l * sp.cos(th) ** 2) * sp.sin(ph) ** 2 * v[0] + l * sp.cos(th) ** 3 * sp.cos(ph) ** 2 * v[1]
    u_of_qv = sp.Matrix([u1t / sp.cos(th), u2])
    return ChainedTransform(
        name="car (rear-wheel drive)",
        q=(x, y, th, ph),
        z=tuple(z),
        v=tuple(v),
        z_of_q=z_of_q,
        q_of_z=q_of_z,
        u_of_qv=u_of_qv,
        is_global=False,
        domain="|theta| < pi/2, |phi| < pi/2",
        in_domain=lambda q: (np.abs(np.asarray(q)[..., 2]) < math.pi / 2) & (np.abs(np.asarray(q)[..., 3]) < math.pi / 2),
        reference="section 7.8.1, example after (7.47)",
    )


def transform_from_functions(target, h1: sp.Expr, h2: sp.Expr, input_matrix: sp.Matrix | None = None, name: str = "constructed") -> ChainedTransform:
    """The map of the sufficient condition (section 7.8.1) from h1 (7.46) and h2 (7.47):

    z1 = h1, z2 = L_{g1}^{n-2} h2, ..., z_{n-1} = L_{g1} h2, z_n = h2,
    v1 = u1, v2 = (L_{g1}^{n-1} h2) u1 + (L_{g2} L_{g1}^{n-2} h2) u2.

    g1, g2 are the model's fields, optionally after an input change u = input_matrix(q) u'
    (e.g. the special form's scaling); the returned transform maps the original inputs.
    h1 must satisfy L_{g1} h1 = 1, L_{g2} h1 = 0 (checked). No symbolic inverse is attempted.
    """
    gens = generators(target)
    _two_input(gens, "transform_from_functions")
    q = gens.q
    n = gens.n
    Gm = sp.Matrix.hstack(*gens.fields)
    Bm = sp.eye(2) if input_matrix is None else sp.Matrix(input_matrix)
    Gp = (Gm * Bm).applyfunc(sp.simplify)
    g1, g2 = Gp[:, 0], Gp[:, 1]
    if sp.simplify(lie_derivative(h1, g1, q) - 1) != 0 or sp.simplify(lie_derivative(h1, g2, q)) != 0:
        raise ValueError("h1 must satisfy L_g1 h1 = 1 and L_g2 h1 = 0 (7.46)")
    Lk = [sp.sympify(h2)]
    for _ in range(n - 1):
        Lk.append(lie_derivative(Lk[-1], g1, q))
    z_of_q = sp.Matrix([h1] + [Lk[k] for k in range(n - 2, -1, -1)])  # z2 = L^{n-2} h2 ... zn = h2
    a = sp.simplify(Lk[n - 1])
    b = sp.simplify(lie_derivative(Lk[n - 2], g2, q))
    v = sp.symbols("v1 v2", real=True)
    # v1 = u'1, v2 = a u'1 + b u'2  ->  u' = (v1, (v2 - a v1)/b), u = Bm u'
    up = sp.Matrix([v[0], (v[1] - a * v[0]) / b])
    u_of_qv = (Bm * up).applyfunc(sp.simplify)
    z = sp.symbols(f"z1:{n + 1}", real=True)
    return ChainedTransform(
        name=name,
        q=tuple(q),
        z=tuple(z),
        v=tuple(v),
        z_of_q=z_of_q.applyfunc(sp.simplify),
        q_of_z=None,
        u_of_qv=u_of_qv,
        is_global=False,
        domain="where L_{g2} L_{g1}^{n-2} h2 != 0 and phi is invertible",
        in_domain=lambda qq: np.ones(np.shape(qq)[:-1], dtype=bool),
        reference="section 7.8.1, (7.46)-(7.47)",
    )
