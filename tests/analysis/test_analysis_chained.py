"""Chained form (section 7.8.1): Murray's test, the sufficient condition, and the transformations
shown symbolically to produce (7.45)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import sympy as sp
from conftest import env_system
from scipy.integrate import solve_ivp

import nonholonomic_envs  # noqa: F401
from nonholonomic_envs.analysis import (
    ad,
    analyze,
    chained_form_model,
    murray_test,
    special_form,
    sufficient_test,
    transform_from_functions,
    unicycle_transform,
)
from nonholonomic_envs.analysis.examples import BrockettExample, R3SingleConstraint
from nonholonomic_envs.systems.base import SymbolicModel


# ----- the chained form itself (7.45), from its definition ----------------------------------------------
@pytest.mark.parametrize("n", [3, 4, 5, 6])
def test_chained_form_model_ad_brackets_and_growth(n):
    sym = chained_form_model(n)
    g1, g2 = sym.G[:, 0], sym.G[:, 1]
    for k in range(1, n - 1):
        e = sp.zeros(n, 1)
        e[k + 1] = (-1) ** k
        assert ad(g1, g2, sym.q, k) == e
    assert ad(g1, g2, sym.q, n - 1) == sp.zeros(n, 1)  # nilpotency
    a = analyze(sym)
    assert a.growth_vector == list(range(2, n + 1))
    assert a.relative_growth_vector == [2] + [1] * (n - 2)
    assert a.degree_of_nonholonomy == n - 1
    m = murray_test(sym)
    assert m.convertible and m.E_dims == m.F_dims == list(range(2, n + 1))
    assert sufficient_test(sym).satisfied


# ----- Murray's test -------------------------------------------------------------------------------------
def test_murray_rejects_growth_2_3_5():
    """g1 = e1, g2 = e2 + x1 e3 + x1^2/2 e4 + x1 x2 e5 has r = (2, 3, 5): not convertible (F_3 = 5 != 4)."""
    x = sp.symbols("x1:6", real=True)
    g1 = sp.Matrix([1, 0, 0, 0, 0])
    g2 = sp.Matrix([0, 1, x[0], x[0] ** 2 / 2, x[0] * x[1]])
    sym = SymbolicModel(q=tuple(x), G=sp.Matrix.hstack(g1, g2))
    assert analyze(sym).growth_vector == [2, 3, 5]
    m = murray_test(sym)
    assert not m.convertible and m.F_dims[-1] == 5
    assert not sufficient_test(sym).satisfied


def test_murray_needs_two_inputs_and_no_drift():
    from nonholonomic_envs.analysis.examples import DynamicUnicycle, OmniRobot

    with pytest.raises(ValueError, match="two-input"):
        murray_test(OmniRobot())
    with pytest.raises(ValueError, match="drift"):
        murray_test(DynamicUnicycle())


@pytest.mark.parametrize("system", [R3SingleConstraint(), BrockettExample()], ids=["r3-single", "brockett"])
def test_two_input_growth_2_1_is_always_convertible(system):
    """Section 7.8.1: relative growth (2, 1) can always be put in chained form."""
    assert analyze(system).relative_growth_vector == [2, 1]
    assert murray_test(system).convertible


# ----- the unicycle transformation (section 7.8.2, global) ---------------------------------------------------
def test_unicycle_transform_pushes_forward_to_chained_form():
    system = env_system("Unicycle-v0")
    T = unicycle_transform()
    assert T.is_global
    assert T.residual_q(system.symbolic()) == sp.zeros(3, 2)
    assert T.residual_z(system.symbolic()) == sp.zeros(3, 2)
    Gz = T.pushforward_z(system.symbolic())
    assert Gz == chained_form_model(3).G.subs(dict(zip(chained_form_model(3).q, T.z)))
    assert murray_test(system).convertible


def test_unicycle_transform_numeric_maps_and_trajectories():
    system = env_system("Unicycle-v0")
    T = unicycle_transform()
    rng = np.random.default_rng(0)
    q = rng.uniform([-5, -5, -math.pi], [5, 5, math.pi], size=(20, 3))
    assert np.allclose(T.inverse(T.forward(q)), q, atol=1e-12)
    v = rng.uniform(-1, 1, size=(20, 2))
    assert np.allclose(T.input_to_chained(q, T.input_from_chained(q, v)), v, atol=1e-12)
    # an independent dynamic check: integrate the unicycle under u = beta^{-1}(q) v and the
    # chained form under v; the images must coincide
    q0 = np.array([1.0, -0.5, 0.4])
    vv = np.array([0.3, -0.7])
    sol_q = solve_ivp(lambda t, s: system.qdot(s, T.input_from_chained(s, vv)), (0, 2.0), q0, rtol=1e-11, atol=1e-12).y[:, -1]
    z0 = T.forward(q0)
    chain = lambda t, z: np.array([vv[0], vv[1], z[1] * vv[0]])  # noqa: E731
    sol_z = solve_ivp(chain, (0, 2.0), z0, rtol=1e-11, atol=1e-12).y[:, -1]
    assert np.allclose(T.forward(sol_q), sol_z, atol=1e-8)


def test_unicycle_from_the_constructive_procedure():
    """(7.46)-(7.47) with generating input u2 (h1 = theta, h2 = x sin - y cos) give the 7.8.2 map."""
    sym = env_system("Unicycle-v0").symbolic()
    x, y, th = sym.q
    z3 = x * sp.sin(th) - y * sp.cos(th)
    # input change: generating field g2 first (u = [[0, 1], [1, 0]] u')
    T = transform_from_functions(sym, th, z3, input_matrix=sp.Matrix([[0, 1], [1, 0]]))
    ref = unicycle_transform()
    assert sp.simplify(T.z_of_q - ref.z_of_q.subs(dict(zip(ref.q, sym.q)))) == sp.zeros(3, 1)
    assert T.residual_q(sym) == sp.zeros(3, 2)


def test_special_form_of_the_unicycle():
    sym = env_system("Unicycle-v0").symbolic()
    assert not sufficient_test(sym).satisfied  # Delta_1 = span{g2, [g1, g2]} is not involutive
    sf, i = special_form(sym)
    assert i == 0 and sf.G[0, 0] == 1
    assert sufficient_test(sf).satisfied
