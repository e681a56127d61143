"""Lie brackets: the chapter's convention checked against flows, identities, and the jet engine
checked against independently computed symbolic brackets."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
import sympy as sp
from scipy.integrate import solve_ivp

import nonholonomic_envs  # noqa: F401
from nonholonomic_envs.analysis.examples import R3SingleConstraint
from nonholonomic_envs.analysis.jets import expr_to_jet, jet_space
from nonholonomic_envs.analysis.lie import (
    FieldJets,
    ad,
    bracket_at,
    lie_bracket,
    lie_derivative,
    lyndon_words,
    symbolic_word,
    word_length,
)


def _four_segment(flow, q0, eps):
    """The input sequence (7.12): +g1, +g2, -g1, -g2, each for eps."""
    q = np.asarray(q0, dtype=float)
    for u in ([1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]):
        q = flow(q, np.array(u), eps)
    return q


def test_unicycle_flow_composition_gives_the_bracket_with_the_chapter_convention():
    """(x(4 eps) - x0) / eps^2 -> [g1, g2](x0) = (sin theta, -cos theta, 0) for (7.26).

    The chapter prints [g1, g2] = (-sin theta, cos theta, 0) in section 7.5.1, the opposite
    sign of its own convention (docs/errata.md); the exact unicycle flow settles it.
    """
    system = gym.make("Unicycle-v0").unwrapped.system
    sym = system.symbolic()
    g1, g2 = sym.G[:, 0], sym.G[:, 1]
    rng = np.random.default_rng(0)
    for q0 in rng.uniform([-1, -1, -math.pi], [1, 1, math.pi], size=(5, 3)):
        eps = 1e-3
        disp = (_four_segment(system.flow, q0, eps) - q0) / eps**2
        br = bracket_at(g1, g2, sym.q, q0)
        assert np.allclose(disp, br, atol=5 * eps)
        th = q0[2]
        printed = np.array([-math.sin(th), math.cos(th), 0.0])
        assert np.allclose(disp, -printed, atol=5 * eps)
        assert not np.allclose(disp, printed, atol=0.5)
    # and symbolically
    assert sp.simplify(lie_bracket(g1, g2, sym.q) - sp.Matrix([sp.sin(sym.q[2]), -sp.cos(sym.q[2]), 0])) == sp.zeros(3, 1)


def test_flow_composition_nonlinear_fields_solve_ivp():
    """Same check for two generic nonlinear fields, integrated with solve_ivp at tight tolerance."""
    x, y, z = q = sp.symbols("x y z", real=True)
    g1 = sp.Matrix([sp.sin(y) + z, x * z, sp.exp(x / 3)])
    g2 = sp.Matrix([y**2, sp.cos(x) - z, x * y])
    f1 = sp.lambdify([q], list(g1))
    f2 = sp.lambdify([q], list(g2))

    def flow(q0, u, t):
        rhs = (lambda s, w: np.array(f1(w)) * u[0] + np.array(f2(w)) * u[1])
        return solve_ivp(rhs, (0, t), q0, rtol=1e-12, atol=1e-14, method="DOP853").y[:, -1]

    q0 = np.array([0.3, -0.4, 0.2])
    eps = 2e-3
    disp = (_four_segment(flow, q0, eps) - q0) / eps**2
    assert np.allclose(disp, bracket_at(g1, g2, q, q0), atol=20 * eps)


def test_r3_single_constraint_bracket_by_flow():
    sysm = R3SingleConstraint()
    sym = sysm.symbolic()
    q0 = np.array([0.7, -0.2, 0.1])
    eps = 1e-3
    disp = (_four_segment(sysm.flow, q0, eps) - q0) / eps**2
    assert np.allclose(disp, bracket_at(sym.G[:, 0], sym.G[:, 1], sym.q, q0), atol=5 * eps)


def _fields():
    x, y, z = q = sp.symbols("x y z", real=True)
    f = sp.Matrix([sp.cos(z) * y, x**2 - sp.sin(y), sp.tan(x) + 1])
    g = sp.Matrix([sp.exp(y) * z, sp.sqrt(2 + sp.cos(x)), x * y * z])
    h = sp.Matrix([1 / (2 + sp.sin(z)), sp.log(3 + y**2), sp.atan(x)])
    return q, f, g, h


def test_skew_symmetry_jacobi_and_chain_rule():
    q, f, g, h = _fields()
    x, y, z = q
    br = lambda a, b: lie_bracket(a, b, q, simplify=False)  # noqa: E731
    assert sp.simplify(br(f, g) + br(g, f)) == sp.zeros(3, 1)
    jac = br(f, br(g, h)) + br(h, br(f, g)) + br(g, br(h, f))
    # numerically at points (sympy cannot always simplify this to 0 quickly)
    fn = sp.lambdify([q], jac)
    for p in np.random.default_rng(1).uniform(-0.5, 0.5, size=(4, 3)):
        assert np.max(np.abs(np.asarray(fn(p), dtype=float))) < 1e-10
    alpha, beta = x * sp.sin(y) + 2, sp.exp(z) * y
    lhs = br(alpha * f, beta * g)
    rhs = alpha * beta * br(f, g) + alpha * lie_derivative(beta, f, q, simplify=False) * g - beta * lie_derivative(alpha, g, q, simplify=False) * f
    assert sp.simplify(sp.expand(lhs - rhs)) == sp.zeros(3, 1)


def test_linear_system_brackets_are_kalman_directions():
    """Section 7.3.1: for f = A x, g = b: -[f, g] = A b, [f, [f, g]] = A^2 b, -[f,[f,[f,g]]] = A^3 b."""
    rng = np.random.default_rng(2)
    A = sp.Matrix(rng.integers(-3, 4, size=(4, 4)))
    b = sp.Matrix(rng.integers(-3, 4, size=(4, 1)))
    q = sp.symbols("x1:5", real=True)
    f = A * sp.Matrix(q)
    assert -ad(f, b, q, 1) == A * b
    assert ad(f, b, q, 2) == A**2 * b
    assert -ad(f, b, q, 3) == A**3 * b


def test_jets_match_symbolic_brackets_up_to_length_5():
    """The jet engine against lambdified symbolic brackets (an independent computation)."""
    q, f, g, h = _fields()
    fields = [f, g, h]
    point = np.array([0.31, -0.47, 0.22])
    fj = FieldJets(fields, q, point, max_length=5)
    cache: dict = {}
    words = [w for w in lyndon_words(3, 3)] + [(0, (0, (0, 1))), (0, (0, (0, (0, 1)))), ((0, 1), (0, (1, 2)))]
    for w in words:
        sym = symbolic_word(w, fields, q, cache, simplify=False)
        ref = np.array(sp.lambdify([q], sym)(point), dtype=float).ravel()
        got = fj.value(w)
        assert np.allclose(got, ref, rtol=1e-9, atol=1e-10), (w, got, ref)
    # Jacobians of a bracket
    w = (0, 1)
    J = sp.lambdify([q], symbolic_word(w, fields, q, cache, simplify=False).jacobian(sp.Matrix(q)))(point)
    assert np.allclose(fj.derivative(w), np.asarray(J, dtype=float), rtol=1e-9, atol=1e-10)


def test_jet_taylor_coefficients_match_sympy_derivatives():
    x, y = sp.symbols("x y", real=True)
    e = sp.exp(sp.sin(x) * y) / (2 + sp.cos(y)) + sp.sec(x * y) + (1 + x**2) ** sp.Rational(1, 3)
    K = 4
    space = jet_space(2, K)
    p = (0.4, -0.3)
    jet = expr_to_jet(e, space, (x, y), p, K)
    for i, (a, b) in enumerate(space.monomials):
        d = sp.diff(e, x, a, y, b) if (a or b) else e
        ref = float(d.subs({x: p[0], y: p[1]})) / (math.factorial(a) * math.factorial(b))
        assert jet[i] == pytest.approx(ref, rel=1e-10, abs=1e-12), (a, b)


def test_lyndon_counts_follow_witts_formula():
    def mobius(n):
        res, m, p = 1, n, 2
        while p * p <= m:
            if m % p == 0:
                m //= p
                if m % p == 0:
                    return 0
                res = -res
            p += 1
        return -res if m > 1 else res

    for k in (2, 3):
        words = lyndon_words(k, 9)
        for L in range(1, 10):
            witt = sum(mobius(d) * k ** (L // d) for d in range(1, L + 1) if L % d == 0) // L
            assert sum(1 for w in words if word_length(w) == L) == witt


def test_lie_derivative_and_ad_definitions():
    q, f, g, _ = _fields()
    x, y, z = q
    alpha = x * y + sp.sin(z)
    assert sp.expand(lie_derivative(alpha, g, q, simplify=False) - (sp.Matrix([alpha]).jacobian(sp.Matrix(q)) * g)[0]) == 0
    two = lie_derivative(alpha, g, q, k=2, simplify=False)
    assert sp.expand(two - lie_derivative(lie_derivative(alpha, g, q, simplify=False), g, q, simplify=False)) == 0
    assert ad(f, g, q, 0) == g
    with pytest.raises(ValueError):
        ad(f, g, q, -1)


def test_field_jets_validate_input():
    q, f, g, _ = _fields()
    with pytest.raises(ValueError, match="coordinates"):
        FieldJets([f, g], q, [0.0, 0.0], max_length=2)
    with pytest.raises(ValueError, match="finite"):
        FieldJets([f, g], q, [0.0, np.nan, 0.0], max_length=2)
    a = sp.Symbol("a")
    with pytest.raises(ValueError, match="not coordinates"):
        FieldJets([f * a, g], q, [0.0, 0.1, 0.0], max_length=2)
    fj = FieldJets([f, g], q, [0.0, 0.1, 0.0], max_length=2)
    with pytest.raises(ValueError, match="max_length"):
        fj.value((0, (0, 1)))
