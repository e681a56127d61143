"""Classifications, growth vectors and degrees stated in the chapter, computed by the toolkit from
the systems' own symbolic definitions (`env.unwrapped.system.symbolic()` / the examples)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import sympy as sp
from conftest import env_system

import nonholonomic_envs  # noqa: F401
from nonholonomic_envs.analysis import (
    analyze,
    brockett,
    classify,
    integrals,
    is_involutive,
    is_involutive_symbolic,
    is_regular,
    kalman_rank,
    lie_bracket,
    linearization,
)
from nonholonomic_envs.analysis.examples import (
    EXAMPLES,
    BrockettExample,
    DynamicUnicycle,
    FrobeniusExample,
    OmniRobot,
    R3ConstraintPair,
    R3SingleConstraint,
    make_example,
)
from nonholonomic_envs.analysis.lie import FieldJets


def _same_foliation(ours, theirs, q, fields):
    """Both sets of functions are first integrals of the fields and have the same span of gradients."""
    for h in theirs:
        for g in fields:
            assert sp.simplify(sum(sp.diff(h, qi) * g[i] for i, qi in enumerate(q))) == 0
    J = sp.Matrix([[sp.diff(h, qi) for qi in q] for h in list(ours) + list(theirs)])
    pts = np.random.default_rng(3).uniform(0.1, 0.6, size=(3, len(q)))
    for p in pts:
        Jv = np.array(J.subs(dict(zip(q, p))).evalf(), dtype=float)
        assert np.linalg.matrix_rank(Jv, tol=1e-9) == len(theirs)


# ----- unicycle (section 7.5.1) -------------------------------------------------------------------
def test_unicycle_growth_vector_and_class():
    a = analyze(env_system("Unicycle-v0"))
    assert a.generic and a.samples_agree
    assert a.growth_vector == [2, 3]
    assert a.relative_growth_vector == [2, 1]
    assert a.degree_of_nonholonomy == 2
    assert a.classification == "completely nonholonomic" and a.integrable_constraints == 0
    assert a.brackets == ["g1", "g2", "[g1,g2]"]


def test_unicycle_at_a_point_is_regular_and_flagged_not_generic():
    a = analyze(env_system("Unicycle-v0"), at=[0.3, -1.0, 2.0])
    assert not a.generic and a.point == [0.3, -1.0, 2.0]
    assert a.growth_vector == [2, 3] and a.regular is True
    d = a.to_dict()
    assert d["generic"] is False and d["accessible"] is True


# ----- the R^3 examples of section 7.2 -------------------------------------------------------------------
def test_r3_single_constraint_is_nonholonomic():
    a = analyze(R3SingleConstraint())
    assert a.growth_vector == [2, 3] and a.classification == "completely nonholonomic"
    assert integrals(R3SingleConstraint()) == []


def test_r3_constraint_pair_is_holonomic_with_the_chapters_integrals():
    s = R3ConstraintPair()
    a = analyze(s)
    assert a.classification == "holonomic" and a.integrable_constraints == 2 and a.degree_of_nonholonomy == 1
    hs = integrals(s)
    assert hs is not None and len(hs) == 2
    q1, q2, q3 = s.symbolic().q
    _same_foliation(hs, [q2 + sp.log(q1 + 1), q2 - q3], s.symbolic().q, [s.symbolic().G[:, 0]])


def test_each_constraint_of_the_pair_alone_is_nonholonomic():
    """Section 7.2: the two constraints are not integrable separately."""
    from nonholonomic_envs.systems.base import SymbolicModel

    q1, q2, q3 = q = sp.symbols("q1 q2 q3", real=True)
    for a_row in ([1, q1, 1], [1, 1, q1]):
        G = sp.Matrix.hstack(*sp.Matrix([a_row]).nullspace())
        res = analyze(SymbolicModel(q=q, G=G))
        assert res.classification == "completely nonholonomic", a_row


def test_frobenius_example():
    s = FrobeniusExample()
    sym = s.symbolic()
    g1, g2 = sym.G[:, 0], sym.G[:, 1]
    assert lie_bracket(g1, g2, sym.q) == sp.zeros(3, 1)
    assert is_involutive([g1, g2], sym.q).involutive and is_involutive_symbolic([g1, g2], sym.q)
    assert classify(s) == ("holonomic", 1)
    x1, x2, x3 = sym.q
    _same_foliation(integrals(s), [x1 - x2 * x3], sym.q, [g1, g2])


def test_involutivity_detects_a_non_involutive_distribution():
    s = R3SingleConstraint()
    sym = s.symbolic()
    res = is_involutive([sym.G[:, 0], sym.G[:, 1]], sym.q)
    assert not res.involutive and res.offending == [(0, 1)]
    assert not is_involutive_symbolic([sym.G[:, 0], sym.G[:, 1]], sym.q)


# ----- omnidirectional robot (7.9) -------------------------------------------------------------------------
@pytest.mark.parametrize("params", [{}, {"r": 0.05, "l": 0.2}])
def test_omni_robot_is_partially_nonholonomic_with_p_1(params):
    s = OmniRobot(**params)
    a = analyze(s)
    assert a.classification == "partially nonholonomic"
    assert a.integrable_constraints == 1 and a.accessibility_rank == 5
    assert a.growth_vector == [3, 5]
    hs = integrals(s)
    assert hs is not None and len(hs) == 1
    q = s.symbolic().q
    r, l = sp.nsimplify(s.params.r), sp.nsimplify(s.params.l)
    chapter = q[2] + r / (3 * l) * (q[3] + q[4] + q[5])
    _same_foliation(hs, [chapter], q, [s.symbolic().G[:, j] for j in range(3)])


def test_omni_robot_pfaffian_matrix_annihilates_G_and_matches_7_9():
    s = OmniRobot()
    sym = s.symbolic()
    assert sp.simplify(sym.A.T * sym.G) == sp.zeros(3, 3)
    # the sum of the three constraints (7.9) is the integrable one
    total = sp.simplify(sp.Matrix([[1, 1, 1]]) * sym.A.T)
    l, r = sp.nsimplify(s.params.l), sp.nsimplify(s.params.r)
    assert total == sp.Matrix([[0, 0, 3 * l, r, r, r]])


# ----- dynamic unicycle (section 7.7) ------------------------------------------------------------------------
def test_dynamic_unicycle_accessibility_and_the_chapters_brackets():
    s = DynamicUnicycle()
    sym = s.symbolic()
    q = sym.q
    f, g1, g2 = sym.f, sym.G[:, 0], sym.G[:, 1]
    th = q[2]
    br = lambda a, b: lie_bracket(a, b, q)  # noqa: E731
    assert br(g1, f) == sp.Matrix([sp.cos(th), sp.sin(th), 0, 0, 0])
    assert br(g2, f) == sp.Matrix([0, 0, 1, 0, 0])
    assert sp.simplify(br(g2, br(f, br(g1, f)))) == sp.Matrix([-sp.sin(th), sp.cos(th), 0, 0, 0])
    # the five fields of section 7.7 span R^5 at every state, also at rest (v = 0)
    M = sp.Matrix.hstack(g1, g2, br(g1, f), br(g2, f), br(g2, br(f, br(g1, f))))
    assert sp.simplify(M.det()) in (1, -1)
    a = analyze(s)
    assert a.has_drift and a.accessible and a.classification == "completely nonholonomic"
    assert a.growth_vector == [3, 4, 5]
    # at an equilibrium (v = 0) the drift vanishes: the filtration is not regular there
    e = analyze(s, at=[0.2, -0.1, 0.7, 0.0, 0.0])
    assert e.accessible and e.regular is False and e.growth_vector == [2, 4, 4, 5]


def test_dynamic_unicycle_brockett_and_linearization():
    s = DynamicUnicycle()
    b = brockett(s, np.zeros(5))
    assert b.satisfied is False and "dynamic extension" in b.reason
    k = kalman_rank(s, np.zeros(5))
    assert k.rank == 4 and k.uncontrollable_modes == 1
    A, B = linearization(s, np.zeros(5))
    assert A[0, 3] == 1.0 and A[2, 4] == 1.0 and np.count_nonzero(A) == 2


# ----- the Brockett example (section 7.3.3) ---------------------------------------------------------------
def test_brockett_example():
    s = BrockettExample()
    a = analyze(s)
    assert a.classification == "completely nonholonomic" and a.growth_vector == [2, 3]
    k = kalman_rank(s, np.zeros(3))
    assert k.rank == 2 and k.uncontrollable_modes == 1
    A, B = linearization(s, np.zeros(3))
    assert np.all(A == 0)
    b = brockett(s, np.zeros(3))
    assert b.satisfied is False
    # independent check of the chapter's argument: (0, 0, eps) is not G(x) u for x near 0
    G = s.G_reference
    for x in np.random.default_rng(4).uniform(-1e-2, 1e-2, size=(50, 3)):
        Gx = G(x)
        u, *_ = np.linalg.lstsq(Gx, np.array([0.0, 0.0, 1e-3]), rcond=None)
        assert np.linalg.norm(Gx @ u - np.array([0, 0, 1e-3])) > 0.9e-3


def test_brockett_holds_when_m_equals_n_and_is_undecided_when_fields_are_dependent():
    from nonholonomic_envs.systems.base import SymbolicModel

    x, y = q = sp.symbols("x y", real=True)
    full = SymbolicModel(q=q, G=sp.Matrix([[1, 0], [x, 1]]))
    assert brockett(full, [0.3, 0.1]).satisfied is True
    dep = SymbolicModel(q=q, G=sp.Matrix([[x, 0], [0, 1]]))
    assert brockett(dep, [0.0, 0.0]).satisfied is None  # rank G(0) = 1 < m
    assert brockett(dep, [1.0, 0.0]).satisfied is True


# ----- regularity, errors ----------------------------------------------------------------------------------
def test_regularity_sampling():
    s = DynamicUnicycle()
    assert is_regular(s, [0.0, 0.0, 0.3, 1.0, 0.5], length=4)
    assert not is_regular(s, [0.0, 0.0, 0.3, 0.0, 0.0], length=4)


def test_analysis_input_validation():
    u = env_system("Unicycle-v0")
    with pytest.raises(ValueError, match="3 coordinates"):
        analyze(u, at=[0.0, 1.0])
    with pytest.raises(ValueError, match="finite"):
        analyze(u, at=[0.0, np.inf, 1.0])
    with pytest.raises(ValueError, match="unknown analysis example"):
        make_example("nope")
    with pytest.raises(ValueError, match="r must be"):
        make_example("omni", r=-1.0)


def test_singular_point_raises_value_error():
    from nonholonomic_envs.systems.base import SymbolicModel

    x, y, th, ph = q = sp.symbols("x y theta phi", real=True)
    G = sp.Matrix([[sp.cos(th), 0], [sp.sin(th), 0], [sp.tan(ph), 0], [0, 1]])
    with pytest.raises(ValueError, match="singular"):
        analyze(SymbolicModel(q=q, G=G), at=[0, 0, 0, math.pi / 2])


@pytest.mark.parametrize("name", sorted(EXAMPLES))
def test_examples_are_complete_systems(name):
    """Every example is a simulable System: its batched qdot is f + G u of its symbolic model
    (lambdified here point by point with sympy, not through the System's own reference
    kernels), its constraints annihilate G, and one flow step matches solve_ivp (1e-12) of
    that symbolic right-hand side."""
    from scipy.integrate import solve_ivp

    s = make_example(name)
    rng = np.random.default_rng(5)
    q = rng.uniform(-0.5, 0.5, size=(8, s.n))
    u = rng.uniform(-1, 1, size=(8, s.m))
    sym = s.symbolic()
    G = sp.lambdify(sym.q, sym.G, "numpy")
    f = sp.lambdify(sym.q, sym.f, "numpy") if sym.f is not None else (lambda *a: np.zeros((s.n, 1)))

    def rhs(t, x, ui):
        return (np.asarray(f(*x), dtype=float).ravel() + np.asarray(G(*x), dtype=float) @ ui)

    if sym.A is not None:
        A = sp.lambdify(sym.q, sym.A, "numpy")
        assert max(np.max(np.abs(np.asarray(A(*qi), dtype=float).T @ np.asarray(G(*qi), dtype=float))) for qi in q) < 1e-12
        assert np.max(np.abs(np.einsum("bik,bij->bkj", s.A(q), s.G(q)))) < 1e-12
    qd = s.qdot(q, u)
    assert qd.shape == (8, s.n)
    assert np.allclose(qd, [rhs(0.0, qi, ui) for qi, ui in zip(q, u)], rtol=1e-12, atol=1e-12)
    ref = solve_ivp(rhs, (0.0, 0.05), q[0], args=(u[0],), method="DOP853", rtol=1e-12, atol=1e-13).y[:, -1]
    assert np.allclose(s.flow(q[0], u[0], 0.05), ref, rtol=0, atol=1e-7)


def test_point_vs_generic_jets_agree_with_symbolic_rank():
    """The numeric rank at a point equals the exact sympy rank of the same bracket matrix."""
    s = DynamicUnicycle()
    sym = s.symbolic()
    fields = [sym.f, sym.G[:, 0], sym.G[:, 1]]
    a = analyze(s, at=[0.1, 0.2, 0.3, 0.0, 0.0])
    from nonholonomic_envs.analysis.lie import symbolic_word

    cache: dict = {}
    M = sp.Matrix.hstack(*[symbolic_word(w, fields, sym.q, cache) for w in a.bracket_words])
    Mv = M.subs(dict(zip(sym.q, [sp.Rational(1, 10), sp.Rational(1, 5), sp.Rational(3, 10), 0, 0])))
    assert Mv.rank() == a.accessibility_rank == 5
    fj = FieldJets(fields, sym.q, [0.1, 0.2, 0.3, 0.0, 0.0], max_length=4)
    for w in a.bracket_words:
        ref = np.array(symbolic_word(w, fields, sym.q, cache).subs(dict(zip(sym.q, [0.1, 0.2, 0.3, 0.0, 0.0]))).evalf(), dtype=float).ravel()
        assert np.allclose(fj.value(w), ref, atol=1e-12)
