"""The chapter's classifications, growth vectors and degrees for the registered systems, computed by
the toolkit from `env.unwrapped.system.symbolic()` (section 7.5, section 7.8.1)."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
import sympy as sp
from conftest import env_system

import nonholonomic_envs  # noqa: F401
from nonholonomic_envs.analysis import (
    ad,
    analyze,
    car_transform,
    chained_form_model,
    field_singularities,
    integrals,
    lie_bracket,
    murray_test,
    special_form,
    sufficient_test,
    transform_from_functions,
)
from nonholonomic_envs.systems.base import batched_lambdify


# ----- rolling disk --------------------------------------------------------------------------------
def test_rolling_disk_brackets_growth_and_class():
    s = env_system("RollingDisk-v0")
    sym = s.symbolic()
    x, y, th, ph = sym.q
    rho = sp.nsimplify(s.params.rho)
    g1, g2 = sym.G[:, 0], sym.G[:, 1]
    g3 = lie_bracket(g1, g2, sym.q)
    assert sp.simplify(g3 - sp.Matrix([rho * sp.sin(th), -rho * sp.cos(th), 0, 0])) == sp.zeros(4, 1)
    assert sp.simplify(lie_bracket(g2, g3, sym.q) - sp.Matrix([rho * sp.cos(th), rho * sp.sin(th), 0, 0])) == sp.zeros(4, 1)
    a = analyze(s)
    assert a.growth_vector == [2, 3, 4] and a.relative_growth_vector == [2, 1, 1]
    assert a.degree_of_nonholonomy == 3 and a.classification == "completely nonholonomic"
    assert murray_test(s).convertible  # (2, 1, 1): always convertible (section 7.8.1)


# ----- plate-ball system (not in chapter 7) -----------------------------------------------------------
def test_plate_ball_growth_vector_is_2_3_5():
    """The rolling distribution of a ball on a plane has growth vector (2, 3, 5) (Bor & Montgomery
    (2009), "G2 and the rolling distribution", L'Enseignement Math. 55; Agrachev (2007), "Rolling
    balls and octonions"; Brockett & Dai (1992) for the plate-ball brackets). The brackets in
    closed form: [g1, g2] is a pure spin about the vertical (psi only), and the two brackets of
    length 3 are pure rotations about the world y and x axes with no translation, i.e. g1 and g2
    minus their rolling translations."""
    s = env_system("PlateBall-v0")
    sym = s.symbolic()
    x, y, ps, th, ph = sym.q
    r = sp.nsimplify(s.params.r)
    g1, g2 = sym.G[:, 0], sym.G[:, 1]
    g3 = lie_bracket(g1, g2, sym.q)
    assert sp.simplify(g3 - sp.Matrix([0, 0, -1, 0, 0])) == sp.zeros(5, 1)
    g4, g5 = lie_bracket(g1, g3, sym.q), lie_bracket(g2, g3, sym.q)
    assert sp.simplify(g4 + g2 - sp.Matrix([0, r, 0, 0, 0])) == sp.zeros(5, 1)
    assert sp.simplify(g5 - g1 + sp.Matrix([r, 0, 0, 0, 0])) == sp.zeros(5, 1)
    # full rank wherever the chart is defined: det = r^2 / cos(theta)
    assert sp.simplify(sp.Matrix.hstack(g1, g2, g3, g4, g5).det() - r**2 / sp.cos(th)) == 0
    a = analyze(s)
    assert a.growth_vector == [2, 3, 5] and a.relative_growth_vector == [2, 1, 2]
    assert a.degree_of_nonholonomy == 3 and a.classification == "completely nonholonomic" and a.accessible
    assert analyze(s, at=[0.0, 0.0, 0.0, 0.0, 0.0]).growth_vector == [2, 3, 5]
    # chained forms have (2, 3, 4, ..., n): a (2, 3, 5) distribution is not convertible (section 7.8.1)
    assert not murray_test(s).convertible
    assert dict(field_singularities(s)) == {th: [-sp.pi / 2, sp.pi / 2]}


# ----- car-like robot ----------------------------------------------------------------------------------
def test_car_front_drive_wriggle_and_slide():
    s = env_system("CarLike-v0", drive="front")
    sym = s.symbolic()
    x, y, th, ph = sym.q
    l = sp.nsimplify(s.params.l)
    g1, g2 = sym.G[:, 0], sym.G[:, 1]
    g3 = lie_bracket(g1, g2, sym.q)
    g4 = lie_bracket(g1, g3, sym.q)
    assert sp.simplify(g3 - sp.Matrix([sp.cos(th) * sp.sin(ph), sp.sin(th) * sp.sin(ph), -sp.cos(ph) / l, 0])) == sp.zeros(4, 1)
    assert sp.simplify(g4 - sp.Matrix([-sp.sin(th) / l, sp.cos(th) / l, 0, 0])) == sp.zeros(4, 1)
    a = analyze(s)
    assert a.growth_vector == [2, 3, 4] and a.degree_of_nonholonomy == 3 and a.classification == "completely nonholonomic"
    # no singularity for front drive: full rank at phi = pi/2, where it pivots about the rear axle
    assert field_singularities(s) == []
    b = analyze(s, at=[0.0, 0.0, 0.3, math.pi / 2])
    assert b.growth_vector == [2, 3, 4] and b.accessible


def test_car_rear_drive_brackets_growth_and_singularity():
    s = env_system("CarLike-v0")
    sym = s.symbolic()
    x, y, th, ph = sym.q
    l = sp.nsimplify(s.params.l)
    g1, g2 = sym.G[:, 0], sym.G[:, 1]
    g3 = lie_bracket(g1, g2, sym.q)
    g4 = lie_bracket(g1, g3, sym.q)
    assert sp.simplify(g3 - sp.Matrix([0, 0, -1 / (l * sp.cos(ph) ** 2), 0])) == sp.zeros(4, 1)
    assert sp.simplify(g4 - sp.Matrix([-sp.sin(th) / (l * sp.cos(ph) ** 2), sp.cos(th) / (l * sp.cos(ph) ** 2), 0, 0])) == sp.zeros(4, 1)
    a = analyze(s)
    assert a.growth_vector == [2, 3, 4] and a.relative_growth_vector == [2, 1, 1] and a.degree_of_nonholonomy == 3
    # the control singularity phi = +-pi/2 (section 7.5.1): the fields are undefined there
    sing = dict(field_singularities(s))
    assert sing == {ph: [-sp.pi / 2, sp.pi / 2]}
    with pytest.raises(ValueError, match="singular"):
        analyze(s, at=[0.0, 0.0, 0.0, math.pi / 2])
    # approaching it the fields and brackets blow up like 1/cos^2(phi)
    for phi in (1.0, 1.5, 1.57):
        r = analyze(s, at=[0.0, 0.0, 0.2, phi], check_regularity=False)
        assert r.growth_vector == [2, 3, 4]


def test_car_rear_drive_chained_form_conversion():
    """Section 7.8.1: the special form (u~1 = u1 cos theta), h1 = x, h2 = y give the printed map,
    and pushing (7.27) through it gives exactly (7.45) with n = 4."""
    s = env_system("CarLike-v0")
    sym = s.symbolic()
    x, y, th, ph = sym.q
    T = car_transform(s.params.l)
    assert not T.is_global
    assert T.residual_q(sym) == sp.zeros(4, 2)
    # the constructive procedure (7.46)-(7.47) reproduces the printed z and inputs
    C = transform_from_functions(sym, x, y, input_matrix=sp.diag(1 / sp.cos(th), 1))
    subs = dict(zip(T.q, sym.q))
    assert sp.simplify(C.z_of_q - T.z_of_q.subs(subs)) == sp.zeros(4, 1)
    assert sp.simplify(C.u_of_qv.subs(dict(zip(C.v, T.v))) - T.u_of_qv.subs(subs)) == sp.zeros(2, 1)
    # the pushforward in z coordinates is the chained form
    Gz = T.pushforward_z(sym)
    ch = chained_form_model(4)
    assert sp.simplify(Gz - ch.G.subs(dict(zip(ch.q, T.z)))) == sp.zeros(4, 2)
    # numeric maps inside the domain
    rng = np.random.default_rng(0)
    q = np.column_stack([rng.uniform(-2, 2, 30), rng.uniform(-2, 2, 30), rng.uniform(-1.4, 1.4, 30), rng.uniform(-0.7, 0.7, 30)])
    assert np.all(T.in_domain(q))
    assert np.allclose(T.inverse(T.forward(q)), q, atol=1e-10)
    v = rng.uniform(-1, 1, size=(30, 2))
    u = T.input_from_chained(q, v)
    Dphi = batched_lambdify(T.z_of_q.jacobian(sp.Matrix(T.q)), T.q)(q)
    zdot = np.einsum("bij,bj->bi", Dphi, np.einsum("bij,bj->bi", s.G(q), u))  # the system's own kernel
    z = T.forward(q)
    ref = np.column_stack([v[:, 0], v[:, 1], z[:, 1] * v[:, 0], z[:, 2] * v[:, 0]])
    assert np.allclose(zdot, ref, atol=1e-9)
    # sufficient condition: fails for the fields as given, holds in the special form
    assert not sufficient_test(s).satisfied
    sf, i = special_form(s)
    assert s.state_names[i] == "x" and sufficient_test(sf).satisfied
    assert murray_test(s).convertible


# ----- chained form ------------------------------------------------------------------------------------
@pytest.mark.parametrize("n", [3, 4, 5, 6])
def test_chained_form_env(n):
    s = env_system("ChainedForm-v0", n=n)
    sym = s.symbolic()
    g1, g2 = sym.G[:, 0], sym.G[:, 1]
    for k in range(1, n - 1):
        e = sp.zeros(n, 1)
        e[k + 1] = (-1) ** k
        assert ad(g1, g2, sym.q, k) == e
    assert ad(g1, g2, sym.q, n - 1) == sp.zeros(n, 1)
    a = analyze(s)
    assert a.growth_vector == list(range(2, n + 1)) and a.relative_growth_vector == [2] + [1] * (n - 2)
    assert a.degree_of_nonholonomy == n - 1 and a.classification == "completely nonholonomic"
    m = murray_test(s)
    assert m.convertible and m.E_dims == m.F_dims == list(range(2, n + 1))
    assert sufficient_test(s).satisfied


# ----- PPR robot --------------------------------------------------------------------------------------
def test_ppr_pseudoinverse_is_nonholonomic():
    s = env_system("PPR-v0")
    a = analyze(s)
    assert a.growth_vector == [2, 3] and a.classification == "completely nonholonomic"
    # the bracket is proportional to (l s3, -l c3, 1), not to the printed (l s3, -l c3, 1/w)
    # (equal when w = 1, the default): checked with w != 1 below and in docs/errata.md
    s2 = env_system("PPR-v0", l=0.8, w=1.3)
    q1, q2, q3 = s2.symbolic().q
    br = lie_bracket(s2.symbolic().G[:, 0], s2.symbolic().G[:, 1], s2.symbolic().q)
    l, w = sp.nsimplify(0.8), sp.nsimplify(1.3)
    good = l**2 / (l**2 + w**2) ** 2 * sp.Matrix([l * sp.sin(q3), -l * sp.cos(q3), 1])
    assert sp.simplify(br - good) == sp.zeros(3, 1)
    assert analyze(s2).classification == "completely nonholonomic"


@pytest.mark.parametrize("params", [{}, {"l": 0.8, "w": 1.3}])
def test_ppr_generalized_inverse_7_38_is_holonomic(params):
    s = env_system("PPR-v0", inverse="holonomic", **params)
    sym = s.symbolic()
    assert sp.simplify(lie_bracket(sym.G[:, 0], sym.G[:, 1], sym.q)) == sp.zeros(3, 1)
    a = analyze(s)
    assert a.classification == "holonomic" and a.integrable_constraints == 1 and a.growth_vector == [2]
    hs = integrals(s)
    assert hs is not None and len(hs) == 1
    q1, q2, q3 = sym.q
    l, w = sp.nsimplify(s.params.l), sp.nsimplify(s.params.w)
    chapter = q1 + q2 - w * q3 + l * (sp.sin(q3) + sp.cos(q3))
    # ours is a function of the chapter's h: parallel gradients
    J = sp.Matrix([[sp.diff(h, qi) for qi in sym.q] for h in (hs[0], chapter)])
    assert all(sp.simplify(J[0, i] * J[1, j] - J[0, j] * J[1, i]) == 0 for i in range(3) for j in range(3))


# ----- N-trailer -----------------------------------------------------------------------------------------
@pytest.mark.parametrize("N", [0, 1, 2, 3])
def test_ntrailer_generic_growth_and_controllability(N):
    s = env_system("NTrailer-v0", n_trailers=N)
    a = analyze(s)
    n = N + 4
    assert a.classification == "completely nonholonomic"  # Laumond: controllable
    assert a.growth_vector == list(range(2, n + 1)) and a.degree_of_nonholonomy == n - 1
    assert murray_test(s).convertible  # locally convertible at generic points [41, 56]


def test_ntrailer_filtration_is_not_regular():
    """Section 7.5.1: the filtration of (7.28) is not regular: with the first trailer
    perpendicular to the car the rank stalls and the degree exceeds the generic n - 1."""
    s = env_system("NTrailer-v0", n_trailers=2)
    q = np.array([0.1, -0.2, 0.0, 0.3, 0.3 - math.pi / 2, 0.3 - math.pi / 2])
    a = analyze(s, at=q)
    assert a.regular is False and a.accessible
    assert a.growth_vector == [2, 3, 4, 5, 5, 6] and a.degree_of_nonholonomy == 6
    assert analyze(s).degree_of_nonholonomy == 5


def test_ntrailer_sufficient_condition_fails_from_two_trailers():
    """Section 7.8.1: the sufficient condition is not met for the N-trailer (here with the
    chapter's normalization h1 = x: Delta_2 is not involutive for N >= 2)."""
    for N in (2, 3):
        sf, i = special_form(env_system("NTrailer-v0", n_trailers=N))
        r = sufficient_test(sf)
        assert not r.satisfied and not r.Delta2_involutive


def _exact_dims(fields, q, point, max_len):
    """dim Delta_i at a point by exact sympy arithmetic (symbolic brackets, exact substitution)."""
    from nonholonomic_envs.analysis.lie import lyndon_words, symbolic_word, word_length

    cache: dict = {}
    cols, dims = [], []
    for L in range(1, max_len + 1):
        for w in lyndon_words(2, L):
            if word_length(w) == L:
                cols.append(symbolic_word(w, fields, q, cache, simplify=False).subs(point))
        dims.append(sp.Matrix.hstack(*cols).applyfunc(sp.nsimplify).rank(simplify=True))
    return dims


def _front_scaled(system):
    """The distribution of (7.28) extended to phi = +-pi/2 by u1 = cos(phi) u1' (span unchanged for |phi| < pi/2)."""
    from nonholonomic_envs.systems.base import SymbolicModel

    sym = system.symbolic()
    ph = sym.q[2]
    G = sp.Matrix.hstack((sym.G[:, 0] * sp.cos(ph)).applyfunc(sp.simplify), sym.G[:, 1])
    return SymbolicModel(q=sym.q, G=G)


def test_ntrailer_degree_at_the_excluded_steering_singularity_exact():
    """N = 1 at phi = pi/2: dims (2, 3, 4, 4, 5), degree 5 = F_5 (the chapter's conjectured maximum),
    by the jets and by exact sympy arithmetic; inside (7.28)'s domain the degree stays 4."""
    from nonholonomic_envs.analysis.filtration import filtration_at, generators

    s = env_system("NTrailer-v0", n_trailers=1)
    model = _front_scaled(s)
    q = model.q
    point = {q[0]: 0, q[1]: 0, q[2]: sp.pi / 2, q[3]: sp.Rational(1, 3), q[4]: sp.Rational(1, 3)}
    jets = filtration_at(generators(model), np.array([0, 0, math.pi / 2, 1 / 3, 1 / 3]), 5, stop_on_stall=False).dims
    assert jets == [2, 3, 4, 4, 5]
    assert _exact_dims([model.G[:, 0], model.G[:, 1]], q, point, 5) == jets
    for rel in (0.0, math.pi / 2, math.pi, 1.0):
        assert analyze(s, at=[0.0, 0.0, 0.0, 0.3, 0.3 - rel], check_regularity=False).degree_of_nonholonomy == 4


def test_ntrailer_irregular_point_exact():
    """N = 2, first trailer perpendicular to the car (phi = 0): dims (2, 3, 4, 5, 5, 6) exactly."""
    s = env_system("NTrailer-v0", n_trailers=2)
    sym = s.symbolic()
    q = sym.q
    point = {q[0]: 0, q[1]: 0, q[2]: 0, q[3]: sp.pi / 2, q[4]: 0, q[5]: 0}
    assert _exact_dims([sym.G[:, 0], sym.G[:, 1]], q, point, 6) == [2, 3, 4, 5, 5, 6]
    assert analyze(s, at=[0, 0, 0, math.pi / 2, 0, 0], check_regularity=False).growth_vector == [2, 3, 4, 5, 5, 6]


# ----- second-order and dynamic plants (7.43), section 7.7 -------------------------------------------
@pytest.mark.parametrize("env_id, kw", [("Unicycle-v0", {"order": 2}), ("UnicycleDynamic-v0", {})])
def test_dynamic_unicycle_plants_are_accessible_and_not_smoothly_stabilizable(env_id, kw):
    """The env plants (second-order model (7.43), reduced dynamics of section 7.7) agree with the
    analysis example of section 7.7: accessible, r = (3, 4, 5), (2, 4, 4, 5) at rest, and the
    Brockett obstruction of the kinematic unicycle is inherited."""
    from nonholonomic_envs.analysis.examples import DynamicUnicycle

    env = gym.make(env_id, **kw)
    plant = env.unwrapped.plant
    env.close()
    a = analyze(plant)
    assert a.has_drift and a.accessible and a.growth_vector == analyze(DynamicUnicycle()).growth_vector == [3, 4, 5]
    rest = analyze(plant, at=[0.3, -0.2, 0.5, 0.0, 0.0])
    assert rest.accessible and rest.growth_vector == [2, 4, 4, 5]
    from nonholonomic_envs.analysis import brockett, kalman_rank

    assert brockett(plant, np.zeros(5)).satisfied is False
    assert kalman_rank(plant, np.zeros(5)).uncontrollable_modes == 1
