"""Space robots of section 7.5.2: the 2-body robot is holonomic, the 3-body robot completely
nonholonomic with an irregular filtration on phi_1 + phi_2 = 0 (equal uniform bodies)."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp
from conftest import env_system

import nonholonomic_envs  # noqa: F401
from nonholonomic_envs.analysis import analyze, brockett, integrals, lie_bracket, murray_test


def test_two_body_space_robot_is_holonomic_with_theta1_plus_half_phi1():
    s = env_system("SpaceRobot-v0", n_bodies=2)
    a = analyze(s)
    assert a.classification == "holonomic" and a.integrable_constraints == 1
    assert a.growth_vector == [1] and a.degree_of_nonholonomy == 1
    # equal bodies (the default uniform rods): Jbar_1 = Jbar_2, theta_1 = -phi_1/2 + c
    hs = integrals(s)
    assert hs is not None and len(hs) == 1
    th1, ph1 = s.symbolic().q
    grad = [sp.diff(hs[0], v) for v in (th1, ph1)]
    assert sp.simplify(grad[1] - grad[0] / 2) == 0


def test_two_body_unequal_is_still_holonomic():
    s = env_system("SpaceRobot-v0", n_bodies=2, m=(10.0, 4.0), l=(1.5, 1.0), d=(0.5, 0.3))
    assert analyze(s).classification == "holonomic"


def test_three_body_space_robot():
    s = env_system("SpaceRobot-v0", n_bodies=3)
    sym = s.symbolic()
    a = analyze(s)
    assert a.classification == "completely nonholonomic" and a.growth_vector == [2, 3]
    # g3 = [g1, g2] = (ds2/dphi1 - ds1/dphi2, 0, 0) (section 7.5.2)
    g1, g2 = sym.G[:, 0], sym.G[:, 1]
    th1, p1, p2 = sym.q
    g3 = lie_bracket(g1, g2, sym.q, simplify=False)
    assert g3[1] == 0 and g3[2] == 0
    assert sp.simplify(g3[0] - (sp.diff(g2[0], p1) - sp.diff(g1[0], p2))) == 0
    # equal bodies with uniform mass distribution: g3 = 0 on phi1 + phi2 = 0, irregular filtration,
    # yet the accessibility distribution has dimension 3 there (higher brackets)
    f = sp.lambdify([sym.q], g3[0])
    for t in np.linspace(-2.5, 2.5, 11):
        assert abs(f([0.3, t, -t])) < 1e-12
    for q in ([0.0, 0.5, -0.5], [0.3, 1.2, -1.2], [0.0, 0.0, 0.0]):
        b = analyze(s, at=q)
        assert b.growth_vector == [2, 2, 3] and b.regular is False and b.accessible
    c = analyze(s, at=[0.0, 0.5, 0.5])
    assert c.growth_vector == [2, 3] and c.regular is True
    assert murray_test(s).convertible
    assert brockett(s, np.zeros(3)).satisfied is False


def test_three_body_unequal_bodies_bracket_does_not_vanish_on_the_line():
    s = env_system("SpaceRobot-v0", n_bodies=3, m=(20.0, 10.0, 5.0))
    assert analyze(s, at=[0.0, 0.5, -0.5]).growth_vector == [2, 3]


@pytest.mark.parametrize("n_bodies", [4])
def test_n_body_space_robot_is_completely_nonholonomic(n_bodies):
    s = env_system("SpaceRobot-v0", n_bodies=n_bodies)
    a = analyze(s)
    assert a.classification == "completely nonholonomic" and a.accessibility_rank == n_bodies
