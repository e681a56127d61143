"""Three statements of docs/errata.md, re-derived independently of the project's code.

Everything here is built from the chapter's printed formulas with sympy and exact (or
40-digit) arithmetic in `errata_models`; nothing comes from `nonholonomic_envs`.

* §7.7, n-body robot with B = I: P P^T = (G^T G)^{-1} (no factor 3), and the main claim
  M = G^T B G = (P B^{-1} P^T)^{-1} != P B P^T for a general inertia matrix B.
* §7.8.1, the sufficient condition for chained form on the N-trailer (7.28): it depends on
  h1 and on the scaling of u1. With h1 = x of the car (g1 / cos(theta_0), the car example's
  recipe) it holds for N = 1 and fails for N = 2 (Delta_2 not involutive); with h1 = x_N,
  the last trailer's abscissa (g1 / L_{g1} x_N), it holds for N = 1 and N = 2.
* §7.5.1, maximum degree of nonholonomy of the N-trailer: for N = 2 the degree is 7 (growth
  vector (2, 3, 4, 5, 5, 5, 6)) where the first trailer is perpendicular to the car
  (theta_1 - theta_0 = +pi/2) and tan(phi) = -l / l_1, and the generic 5 elsewhere.
"""

from __future__ import annotations

import mpmath
import pytest
import sympy as sp
from errata_models import exact_dims, singular_values, sufficient_condition, trailer_fields

R = sp.Rational


# ----- §7.7: the reduced inertia of the n-body robot --------------------------------------
def _zero_momentum_basis(B: sp.Matrix, P: sp.Matrix) -> sp.Matrix:
    """G (n x (n-1)) solving P G = I (phidot = v) and 1^T B G = 0 (zero angular momentum),
    found by solving the linear equations for its entries (no formula assumed)."""
    n = B.shape[0]
    G = sp.Matrix(n, n - 1, lambda i, j: sp.Symbol(f"G{i}{j}"))
    eqs = list(P * G - sp.eye(n - 1)) + list(sp.ones(1, n) * B * G)
    sol = sp.solve(eqs, list(G), dict=True)
    assert len(sol) == 1
    return G.subs(sol[0])


def _difference_matrix(n: int) -> sp.Matrix:
    """phi = P theta, phi_i = theta_{i+1} - theta_i (the relative joint angles)."""
    return sp.Matrix(n - 1, n, lambda i, j: -1 if j == i else (1 if j == i + 1 else 0))


def test_b_identity_example_ppt_equals_inverse_gtg_without_factor_3():
    P = _difference_matrix(3)
    G = _zero_momentum_basis(sp.eye(3), P)
    GtG = G.T * G
    assert GtG == sp.Matrix([[R(2, 3), R(1, 3)], [R(1, 3), R(2, 3)]])
    assert P * P.T == sp.Matrix([[2, -1], [-1, 2]])
    assert P * P.T == GtG.inv()  # exactly, not 3 (G^T G)^{-1}
    assert P * P.T != 3 * GtG.inv()


def test_reduced_inertia_is_gtbg_equal_to_inverse_of_p_binv_pt_not_pbpt():
    """The main claim of the erratum, for a general symmetric B (symbolic entries)."""
    b = sp.symbols("b0:6")
    B = sp.Matrix([[b[0], b[1], b[2]], [b[1], b[3], b[4]], [b[2], b[4], b[5]]])
    P = _difference_matrix(3)
    G = _zero_momentum_basis(B, P)
    M = (G.T * B * G).applyfunc(sp.factor)
    assert (M - (P * B.inv() * P.T).inv()).applyfunc(sp.simplify) == sp.zeros(2, 2)
    # P B P^T is another matrix (e.g. at a positive definite B)
    B0 = {b[0]: 3, b[1]: 1, b[2]: 0, b[3]: 2, b[4]: R(1, 2), b[5]: 4}
    assert M.subs(B0) != (P * B * P.T).subs(B0)


# ----- §7.8.1: the sufficient condition for chained form ------------------------------------
def _trailer_point(N: int, q) -> dict:
    """A generic point with rational sines/cosines (absolute angles atan of rationals)."""
    x, y, phi, *th = q
    angles = [sp.atan(R(3, 4)), -sp.atan(R(5, 12)), sp.atan(R(8, 15)), -sp.atan(R(7, 24))]
    pt = {x: R(1, 3), y: R(-1, 2), phi: sp.atan(R(1, 2))}
    for i in range(N + 1):
        pt[th[i]] = angles[i]
    return pt


def _condition(N: int, choice: str) -> dict:
    ells = [R(1), R(2, 3), R(3, 2)][:N]
    q, g1, g2 = trailer_fields(N, R(1), ells)
    x, y, phi, *th = q
    if choice == "x":  # the car example: u1 scaled so that it enters xdot directly
        h1, scale = x, sp.cos(th[0])
    else:  # x_N, the last trailer's abscissa; u1 scaled by L_{g1} x_N
        h1 = x - sum(l * sp.cos(t) for l, t in zip(ells, th[1:]))
        scale = (g1.T * sp.Matrix([sp.diff(h1, s) for s in q]))[0]
    return sufficient_condition(g1, g2, h1, q, _trailer_point(N, q), scale)


def _holds(r: dict, n: int) -> bool:
    return r["dim_Delta0"] == n and r["Delta1_involutive"] and r["Delta2_involutive"] and not any(r["dh1_Delta1"]) and r["dh1_g1"] == 1


@pytest.mark.parametrize("choice", ["x", "x_N"])
def test_sufficient_condition_one_trailer_both_choices(choice):
    r = _condition(1, choice)
    assert _holds(r, 5), r


@pytest.mark.slow
def test_sufficient_condition_two_trailers_fails_with_car_x_holds_with_last_trailer_x():
    r = _condition(2, "x")
    assert r["dim_Delta0"] == 6 and r["Delta1_involutive"] and not r["Delta2_involutive"], r
    r = _condition(2, "x_N")
    assert _holds(r, 6), r


# ----- §7.5.1: degree of nonholonomy of the N-trailer ----------------------------------------
def _two_trailer_point(q, tan_phi, rel1, rel2) -> dict:
    x, y, phi, t0, t1, t2 = q
    a0 = sp.atan(R(3, 4))
    return {x: 0, y: 0, phi: sp.atan(tan_phi), t0: a0, t1: a0 + rel1, t2: a0 + rel1 + rel2}


def test_two_trailers_degree_seven_first_trailer_perpendicular_exact():
    """l = 3, l_1 = 4, l_2 = 1; theta_1 - theta_0 = pi/2, tan(phi) = -l / l_1 = -3/4, a
    generic theta_2 - theta_1 (atan(5/12)): exact ranks (2, 3, 4, 5, 5, 5, 6), degree 7."""
    q, g1, g2 = trailer_fields(2, 3, [4, 1])
    pt = _two_trailer_point(q, R(-3, 4), sp.pi / 2, sp.atan(R(5, 12)))
    assert exact_dims([g1, g2], q, pt, 7) == [2, 3, 4, 5, 5, 5, 6]


@pytest.mark.slow
def test_two_trailers_degree_at_other_points_exact():
    q, g1, g2 = trailer_fields(2, 3, [4, 1])
    # the opposite steering sign: one drop only (degree 6); a generic shape: degree 5
    assert exact_dims([g1, g2], q, _two_trailer_point(q, R(3, 4), sp.pi / 2, sp.atan(R(5, 12))), 7)[:6] == [2, 3, 4, 5, 5, 6]
    assert exact_dims([g1, g2], q, _two_trailer_point(q, R(1, 2), sp.atan(R(8, 15)), sp.atan(R(5, 12))), 5) == [2, 3, 4, 5, 6]


@pytest.mark.slow
def test_two_trailers_degree_seven_at_the_points_of_the_report():
    """The exact point of the report: l = 3, l_1 = 4, l_2 = 1, phi = -atan(3/4),
    theta_0 = 0.2, theta_1 = theta_0 + pi/2, theta_2 = theta_1 + 0.4, in 40-digit arithmetic:
    the smallest singular value of Delta_3 .. Delta_6 is ~1e-40 (rank n - 1 = 5 at levels
    4..6), that of Delta_7 is 0.017 (rank 6)."""
    q, g1, g2 = trailer_fields(2, 3, [4, 1])
    x, y, phi, t0, t1, t2 = q
    pt = {x: 0, y: 0, phi: -sp.atan(R(3, 4)), t0: R(1, 5), t1: R(1, 5) + sp.pi / 2, t2: R(1, 5) + sp.pi / 2 + R(2, 5)}
    sv = singular_values([g1, g2], q, pt, 7, dps=40)
    rank = [sum(1 for s in level[:6] if s > mpmath.mpf("1e-30")) for level in sv]
    assert rank == [2, 3, 4, 5, 5, 5, 6]
    assert min(s for level in sv for s in level[:6] if s > mpmath.mpf("1e-30")) > 1e-3  # a clean gap


def test_chained_form_spans_are_invariant_under_g1_plus_a_g2_and_beta_g2():
    """The invariance argument of the §7.8.1 erratum, on the chained form (7.45) with n = 5:
    with g1' = g1 + a g2, g2' = beta g2 (a, beta polynomials, beta != 0 at the point), the
    spans of Delta_1, Delta_2 built from g1', g2' are those built from g1, g2, and the
    condition holds with h1 = z1 (exact ranks at a rational point)."""
    from errata_models import PointJets, ad_chain, exact_rank

    z = sp.symbols("z1:6")
    g1 = sp.Matrix([1, 0, z[1], z[2], z[3]])
    g2 = sp.Matrix([0, 1, 0, 0, 0])
    a = z[0] * z[2] + z[3] ** 2 - 3 * z[4]
    beta = 2 + z[1] * z[4] + z[2] ** 2
    point = {s: v for s, v in zip(z, [R(1, 3), R(-2, 5), R(3, 7), R(1, 2), R(-1, 4)])}
    n = 5
    old = PointJets([g1, g2], z, point, n - 1)
    new = PointJets([g1 + a * g2, beta * g2], z, point, n - 1)
    ads = [ad_chain(k) for k in range(n - 1)]
    for D in (ads, ads[:-1]):  # Delta_1, Delta_2
        vo, vn = [old.value(w) for w in D], [new.value(w) for w in D]
        assert exact_rank(vo) == exact_rank(vn) == exact_rank(vo + vn) == len(D)
        r = exact_rank(vn)
        assert all(exact_rank(vn + [new.value((u, w))]) == r for i, u in enumerate(D) for w in D[i + 1:])
        assert all(v[0] == 0 for v in vn)  # dz1 . Delta = 0
    assert new.value(0)[0] == 1  # dz1 . g1' = 1
