"""SpaceRobot-v0 / `SpaceRobot` (section 7.5.2, model (7.33)): the model checked against
independent computations, and the chapter's printed formulas checked against the model.

Independent references used here:
* a brute-force sympy angular momentum computed from the chain geometry (explicit cos/sin,
  positions differentiated by sympy, no k_ij, no trig identity);
* the chapter's explicit three-body and two-body expressions, typed in from the text;
* a pymunk simulation of the same rods joined by pivot joints in zero gravity, with the
  joint velocities enforced by motors (`nonholonomic_envs.physics`).
The errata these tests settle are in docs/errata.md, section "7.5.2".
"""

from __future__ import annotations

import functools

import gymnasium as gym
import numpy as np
import pytest
import sympy as sp
from scipy.integrate import quad, solve_ivp

from nonholonomic_envs.physics import PymunkSpaceRobot
from nonholonomic_envs.physics.validation import joint_profile
from nonholonomic_envs.systems.space_robot import SpaceRobot, SpaceRobotParams, com_coefficients, symbolic_chain

DEG = np.pi / 180


def random_params(rng: np.random.Generator, n: int) -> dict:
    m = rng.uniform(1.0, 20.0, n)
    l = rng.uniform(0.3, 2.0, n)
    d = l * rng.uniform(0.0, 1.0, n)
    J = m * l**2 * rng.uniform(0.02, 0.3, n)
    return dict(n_bodies=n, m=tuple(m), l=tuple(l), d=tuple(d), J=tuple(J))


# ----------------------------------------------------------------------------------------
# Parameters
# ----------------------------------------------------------------------------------------
def test_defaults_are_the_case_study_rods():
    p = SpaceRobotParams()
    assert p.n_bodies == 3 and p.m == (10.0,) * 3 and p.l == (1.0,) * 3 and p.d == (0.5,) * 3
    assert p.J == pytest.approx((10.0 / 12.0,) * 3)


@pytest.mark.parametrize(
    "kw,name",
    [
        ({"n_bodies": 1}, "n_bodies"),
        ({"n_bodies": 2.5}, "n_bodies"),
        ({"n_bodies": True}, "n_bodies"),
        ({"m": 0.0}, r"m\[0\]"),
        ({"m": (10.0, -1.0, 10.0)}, r"m\[1\]"),
        ({"m": (10.0, 10.0)}, "m must"),
        ({"l": -1.0}, r"l\[0\]"),
        ({"l": (1.0, 1.0, float("nan"))}, r"l\[2\]"),
        ({"J": 0.0}, r"J\[0\]"),
        ({"J": (1.0, 1.0, -1.0)}, r"J\[2\]"),
        ({"d": -0.1}, r"d\[0\]"),
        ({"d": (0.5, 1.2, 0.5)}, r"d\[1\]"),
        ({"m": "heavy"}, "m must"),
    ],
)
def test_invalid_params_raise_naming_the_parameter(kw, name):
    with pytest.raises(ValueError, match=name):
        SpaceRobotParams(**kw)
    with pytest.raises(ValueError, match=name):
        gym.make("SpaceRobot-v0", **kw)


def test_d_may_sit_on_either_hinge_and_params_replace():
    SpaceRobotParams(d=(0.0, 1.0, 0.5))
    p = SpaceRobotParams().replace(m=20.0)
    assert p.J == pytest.approx((20.0 / 12.0,) * 3)  # J keeps following the thin-rod default
    p4 = SpaceRobotParams().replace(n_bodies=4)
    assert p4.m == (10.0,) * 4
    assert SpaceRobotParams(J=2.0).replace(m=20.0).J == (2.0,) * 3


# ----------------------------------------------------------------------------------------
# k_ij, B(theta) and the angular momentum against the geometry
# ----------------------------------------------------------------------------------------
@pytest.mark.parametrize("n", [2, 3, 4])
def test_com_coefficients_closed_form_equals_geometry(n):
    """The closed form k_ij (1/m_t) equals the coefficients sympy reads off the positions."""
    m = sp.symbols(f"m1:{n + 1}", positive=True)
    l = sp.symbols(f"l1:{n + 1}", positive=True)
    d = sp.symbols(f"d1:{n + 1}", positive=True)
    J = sp.symbols(f"J1:{n + 1}", positive=True)
    chain = symbolic_chain(m, l, d, J)
    K = com_coefficients(m, l, d)
    for i in range(n):
        for j in range(n):
            assert sp.simplify(chain.K[i, j] - K[i, j]) == 0, (i, j)


def printed_k_general(m, l, d):
    """k_ij exactly as printed in section 7.5.2 (n-body robot), with the 1/m_i prefactor."""
    n = len(m)
    K = np.zeros((n, n))
    for i in range(n):
        for j in range(n):
            if j < i:
                K[i, j] = (l[j] * sum(m[:j]) + (l[j] - d[j]) * m[j]) / m[i]
            elif j == i:
                K[i, j] = (d[i] * sum(m[:i]) - (l[i] - d[i]) * sum(m[i + 1 :])) / m[i]
            else:
                K[i, j] = (-l[j] * sum(m[j + 1 :]) - d[j] * m[j]) / m[i]
    return K


def test_printed_general_k_has_1_over_m_i_in_place_of_1_over_m_t():
    """Erratum: the printed k_ij is the true one times m_t / m_i; the CoM would move."""
    rng = np.random.default_rng(3)
    p = random_params(rng, 4)
    K = com_coefficients(p["m"], p["l"], p["d"])
    Kp = printed_k_general(p["m"], p["l"], p["d"])
    mt = sum(p["m"])
    assert np.allclose(Kp, K * mt / np.asarray(p["m"])[:, None], rtol=1e-12)
    assert not np.allclose(Kp, K, rtol=1e-2)
    # The true coefficients put the system centre of mass at the origin: sum_i m_i k_ij = 0.
    assert np.allclose(np.asarray(p["m"]) @ K, 0.0, atol=1e-12)
    assert not np.allclose(np.asarray(p["m"]) @ Kp, 0.0, atol=1e-3)


@functools.lru_cache(maxsize=None)
def brute_force_momentum(n: int):
    """L(q, qdot, m, l, d, J) by sympy from the raw geometry, lambdified (numpy).

    Positions: r_i = p_0 + sum_{j<i} l_j e_j + d_i e_i with explicit cos/sin and p_0 from
    sum m_i r_i = 0; velocities by differentiating r_i(q) (sympy jacobian); L about the
    system centre of mass = sum J_i thetadot_i + m_i (x_i ydot_i - y_i xdot_i).
    """
    q = sp.symbols(f"q0:{n}", real=True)
    qd = sp.symbols(f"qd0:{n}", real=True)
    m = sp.symbols(f"m0:{n}", positive=True)
    l = sp.symbols(f"l0:{n}", positive=True)
    d = sp.symbols(f"d0:{n}", positive=True)
    J = sp.symbols(f"J0:{n}", positive=True)
    theta = [sum(q[: i + 1]) for i in range(n)]
    thetadot = [sum(qd[: i + 1]) for i in range(n)]
    x0, y0 = sp.symbols("x0 y0")
    px, py = x0, y0
    rs = []
    for i in range(n):
        rs.append((px + d[i] * sp.cos(theta[i]), py + d[i] * sp.sin(theta[i])))
        px, py = px + l[i] * sp.cos(theta[i]), py + l[i] * sp.sin(theta[i])
    sol = sp.solve([sum(m[i] * rs[i][0] for i in range(n)), sum(m[i] * rs[i][1] for i in range(n))], [x0, y0], dict=True)[0]
    L = 0
    for i in range(n):
        x, y = rs[i][0].subs(sol), rs[i][1].subs(sol)
        xd = sum(sp.diff(x, qk) * qdk for qk, qdk in zip(q, qd))
        yd = sum(sp.diff(y, qk) * qdk for qk, qdk in zip(q, qd))
        L += J[i] * thetadot[i] + m[i] * (x * yd - y * xd)
    return sp.lambdify([q, qd, m, l, d, J], L, modules="numpy")


def geometric_L(p: dict, q: np.ndarray, qd: np.ndarray) -> float:
    f = brute_force_momentum(p["n_bodies"])
    return float(f(tuple(q), tuple(qd), p["m"], p["l"], p["d"], p["J"]))


@pytest.mark.parametrize("n", [2, 3, 4])
def test_angular_momentum_equals_brute_force_geometry(n):
    """a(q)^T qdot = 1^T B [1 S] qdot equals the geometric angular momentum, any qdot."""
    rng = np.random.default_rng(10 + n)
    for _ in range(4):
        p = random_params(rng, n)
        s = SpaceRobot(**p)
        for _ in range(5):
            q = rng.uniform(-np.pi, np.pi, n)
            qd = rng.normal(size=n)
            ref = geometric_L(p, q, qd)
            assert s.angular_momentum(q, qd) == pytest.approx(ref, rel=1e-11, abs=1e-11)
            # and along the model's admissible velocities it vanishes
            u = rng.normal(size=n - 1)
            scale = s.locked_inertia(q) * np.abs(s.qdot(q, u)).max()
            assert abs(geometric_L(p, q, s.qdot(q, u))) < 1e-12 * scale


def test_inertia_matrix_is_the_kinetic_energy():
    """1/2 thetadot^T B thetadot equals sum 1/2 m_i |rdot_i|^2 + 1/2 J_i w_i^2 (finite geometry)."""
    rng = np.random.default_rng(5)
    p = random_params(rng, 4)
    s = SpaceRobot(**p)
    q = rng.uniform(-np.pi, np.pi, 4)
    thd = rng.normal(size=4)
    T_model = 0.5 * thd @ s.inertia_matrix(s.theta(q)) @ thd
    # centre-of-mass velocities by central differences of the geometric positions
    h = 1e-6
    rp = s.com_positions(s.q_from_theta(s.theta(q) + h * thd))
    rm = s.com_positions(s.q_from_theta(s.theta(q) - h * thd))
    v = (rp - rm) / (2 * h)
    T_geo = 0.5 * np.sum(s.masses * np.sum(v**2, axis=1)) + 0.5 * np.sum(s.inertias * thd**2)
    assert T_model == pytest.approx(T_geo, rel=1e-8)
    # the system centre of mass stays at the origin
    assert np.allclose(s.masses @ s.com_positions(q), 0.0, atol=1e-12)


def test_printed_diagonal_of_7_31_has_swapped_indices():
    """(7.31) prints b_ii = J_i + sum_h m_h k_ih^2; the energy gives J_i + sum_h m_h k_hi^2."""
    s = SpaceRobot()
    true_diag = s.inertias + np.diag(s.H)
    assert np.allclose(true_diag, s.inertias + (s.masses[:, None] * s.K**2).sum(axis=0))
    printed = s.inertias + (s.masses[None, :] * s.K**2).sum(axis=1)
    assert not np.allclose(printed, true_diag, rtol=1e-3)
    assert np.allclose(np.diag(s.inertia_matrix(np.zeros(3))), true_diag)


# ----------------------------------------------------------------------------------------
# The chapter's explicit expressions
# ----------------------------------------------------------------------------------------
def chapter_three_body_s(p: dict, phi: np.ndarray) -> np.ndarray:
    """s_1, s_2 from the chapter's explicit three-body formulas (section 7.5.2), as printed."""
    m1, m2, m3 = p["m"]
    l1, l2, l3 = p["l"]
    d1, d2, d3 = p["d"]
    J1, J2, J3 = p["J"]
    mt = m1 + m2 + m3
    k11 = -(l1 - d1) * (m2 + m3) / mt
    k12 = -(l2 * m3 + d2 * m2) / mt
    k13 = -d3 * m3 / mt
    k21 = (l1 - d1) * m1 / mt
    k22 = (d2 * m1 - (l2 - d2) * m3) / mt
    k23 = k13
    k31 = k21
    k32 = (l2 * m1 + (l2 - d2) * m2) / mt
    k33 = d3 * (m1 + m2) / mt
    Jb1 = J1 + m1 * k11**2 + m2 * k21**2 + m3 * k31**2
    Jb2 = J2 + m1 * k12**2 + m2 * k22**2 + m3 * k32**2
    Jb3 = J3 + m1 * k13**2 + m2 * k23**2 + m3 * k33**2
    h12 = m1 * k11 * k12 + m2 * k21 * k22 + m3 * k31 * k32
    h13 = m1 * k11 * k13 + m2 * k21 * k23 + m3 * k31 * k33
    h23 = m1 * k12 * k13 + m2 * k22 * k23 + m3 * k32 * k33
    p1, p2 = phi
    s1p = Jb2 + Jb3 + h12 * np.cos(p1) + 2 * h23 * np.cos(p2) + h13 * np.cos(p1 + p2)
    s2p = Jb3 + h23 * np.cos(p2) + h13 * np.cos(p1 + p2)
    den = Jb1 + Jb2 + Jb3 + 2 * (h12 * np.cos(p1) + h23 * np.cos(p2) + h13 * np.cos(p1 + p2))
    return -np.array([s1p, s2p]) / den


def test_chapter_three_body_expressions_match_model():
    rng = np.random.default_rng(7)
    for k in range(10):
        p = random_params(rng, 3)
        s = SpaceRobot(**p)
        q = rng.uniform(-np.pi, np.pi, (5, 3))
        assert np.allclose(s.s(q), chapter_three_body_s(p, q[:, 1:].T).T, rtol=1e-12, atol=1e-14)
        if k < 2:  # the sympy model too (slower to build)
            assert np.allclose(s.G_reference(q)[:, 0, :], s.s(q), rtol=1e-12)


def printed_general_s(s: SpaceRobot, q: np.ndarray, *, keep_h_equals_j: bool) -> np.ndarray:
    """s_i = -s'_i / 1^T B 1 with s'_i and 1^T B 1 as printed for the n-body robot.

    The printed s'_i sums h over 1..n *including* h = j, on top of Jbar_j. cos(sum_{r=h}^{j-1}
    phi_r) is evaluated as cos(theta_j - theta_h) (the reversed-sum convention for h > j).
    """
    n = s.n_bodies
    th = s.theta(q)
    C = np.cos(th[:, None] - th[None, :])
    H = s.H
    Jbar = s.inertias + np.diag(H)
    sp_ = []
    for i in range(n - 1):
        tot = 0.0
        for j in range(i + 1, n):
            hs = range(n) if keep_h_equals_j else [h for h in range(n) if h != j]
            tot += Jbar[j] + sum(H[j, h] * C[j, h] for h in hs)
        sp_.append(tot)
    den = Jbar.sum() + sum(H[j, h] * C[j, h] for j in range(n) for h in range(n) if h != j)
    return -np.array(sp_) / den


@pytest.mark.parametrize("n", [3, 4])
def test_printed_general_s_prime_double_counts_h_equals_j(n):
    """Erratum: the printed s'_i (with h = j in the inner sum) disagrees with the model and
    with the chapter's own three-body s'_1, s'_2; excluding h = j fixes it. The printed
    denominator 1^T B 1 is right (with cos(sum_{r=h}^{j-1}) read as cos(theta_j - theta_h))."""
    rng = np.random.default_rng(20 + n)
    s = SpaceRobot(**random_params(rng, n))
    for _ in range(5):
        q = rng.uniform(-np.pi, np.pi, n)
        assert np.allclose(printed_general_s(s, q, keep_h_equals_j=False), s.s(q), rtol=1e-12)
        assert not np.allclose(printed_general_s(s, q, keep_h_equals_j=True), s.s(q), rtol=1e-2)
        assert s.locked_inertia(q) == pytest.approx(
            (s.inertias + np.diag(s.H)).sum() + sum(s.H[j, h] * np.cos(s.theta(q)[j] - s.theta(q)[h]) for j in range(n) for h in range(n) if h != j),
            rel=1e-12,
        )


def test_two_body_formula_matches_model():
    """Section 7.5.2 two-body robot: thetadot_1 = -(Jbar_2 + b_12)/(Jbar_1 + Jbar_2 + 2 b_12) phidot_1."""
    rng = np.random.default_rng(8)
    for _ in range(10):
        p = random_params(rng, 2)
        s = SpaceRobot(**p)
        m1, m2 = p["m"]
        (l1, _), (d1, d2) = p["l"], p["d"]
        mt = m1 + m2
        k11, k12, k21, k22 = -m2 * (l1 - d1) / mt, -m2 * d2 / mt, m1 * (l1 - d1) / mt, m1 * d2 / mt
        Jb1 = p["J"][0] + m1 * k11**2 + m2 * k21**2
        Jb2 = p["J"][1] + m1 * k12**2 + m2 * k22**2
        phi = rng.uniform(-np.pi, np.pi)
        b12 = (m1 * k11 * k12 + m2 * k21 * k22) * np.cos(phi)
        assert s.s(np.array([0.3, phi]))[0] == pytest.approx(-(Jb2 + b12) / (Jb1 + Jb2 + 2 * b12), rel=1e-12)
    # equal Jbar (two identical symmetric bodies): theta_1 = -phi_1 / 2 + c
    s = SpaceRobot(n_bodies=2)
    assert np.allclose(s.s(np.array([[0.0, a] for a in np.linspace(-3, 3, 13)])), -0.5, rtol=1e-13)


def test_two_body_constraint_is_holonomic_along_env_trajectory():
    """n = 2: theta_1 - F(phi_1) is constant, F(phi) = int_0^phi s; n = 3: a shape cycle moves theta_1."""
    env = gym.make("SpaceRobot-v0", n_bodies=2)
    env.reset(seed=0)
    sysm = env.unwrapped.system
    F = lambda phi: quad(lambda a: sysm.s(np.array([0.0, a]))[0], 0.0, phi, epsabs=1e-13, epsrel=1e-13)[0]
    rng = np.random.default_rng(0)
    q = env.unwrapped.state
    c0 = q[0] - F(q[1])
    unwrapped_th1, prev = q[0], q[0]
    for _ in range(80):
        env.step(rng.uniform(-1, 1, size=1).astype(np.float32))
        q = env.unwrapped.state
        unwrapped_th1 += (q[0] - prev + np.pi) % (2 * np.pi) - np.pi
        prev = q[0]
        assert unwrapped_th1 - F(q[1]) == pytest.approx(c0, abs=1e-8)
    # three bodies: a square cycle in shape space returns phi but not theta_1
    s3 = SpaceRobot()
    q = np.array([0.0, 0.0, 0.0])
    for u in ([1, 0], [0, 1], [-1, 0], [0, -1]):
        q = solve_ivp(lambda t, x: s3.qdot(x, np.array(u, float)), (0, 1.0), q, rtol=1e-12, atol=1e-12).y[:, -1]
    assert np.allclose(q[1:], 0.0, atol=1e-10) and abs(q[0]) > 1e-2


def test_bracket_g3_zero_set_for_equal_uniform_bodies():
    """The chapter: g3 = [g1, g2] = 0 on phi_1 + phi_2 = 0 for equal uniform bodies. True;
    for any m, l the first component is -4 (3 sin phi1 + 3 sin phi2 + sin(phi1 + phi2)) /
    (...)^2, so g3 also vanishes on cos((phi1+phi2)/2) + 3 cos((phi1-phi2)/2) = 0."""
    m, l = sp.symbols("m l", positive=True)
    ch = symbolic_chain([m] * 3, [l] * 3, [l / 2] * 3, [m * l**2 / 12] * 3)
    a = ch.a
    p1, p2 = ch.q[1], ch.q[2]
    s1, s2 = -a[1] / a[0], -a[2] / a[0]
    g3 = sp.simplify(sp.diff(s2, p1) - sp.diff(s1, p2))
    num, den = sp.fraction(sp.factor(g3))
    assert sp.simplify(num / (3 * sp.sin(p1) + 3 * sp.sin(p2) + sp.sin(p1 + p2))).free_symbols == set()
    assert not ({m, l} & g3.free_symbols)
    f = sp.lambdify((p1, p2), g3)
    for a_ in np.linspace(-3.0, 3.0, 13):
        assert abs(f(a_, -a_)) < 1e-14
    assert abs(f(0.5, 0.2)) > 1e-3
    # the second branch: delta = phi1 - phi2 with cos(delta/2) = -1/6 ... e.g. sigma = 1
    sigma = 1.0
    delta = 2 * np.arccos(-np.cos(sigma / 2) / 3)
    assert abs(f((sigma + delta) / 2, (sigma - delta) / 2)) < 1e-13
    # and the numeric model's bracket agrees with sympy (finite differences of s)
    s = SpaceRobot()
    h = 1e-6
    q = np.array([0.0, 0.5, 0.2])
    ds2_dp1 = (s.s(q + [0, h, 0])[1] - s.s(q - [0, h, 0])[1]) / (2 * h)
    ds1_dp2 = (s.s(q + [0, 0, h])[0] - s.s(q - [0, 0, h])[0]) / (2 * h)
    assert ds2_dp1 - ds1_dp2 == pytest.approx(f(0.5, 0.2), rel=1e-6)


# ----------------------------------------------------------------------------------------
# pymunk: the same rods, pivot joints, zero gravity, joint velocities enforced by motors
# ----------------------------------------------------------------------------------------
#: |theta_1(pymunk) - theta_1(model)| over 5 s with substep 1e-3 s (measured 2.6e-5 rad for
#: n = 3; the difference is first order in the substep, see the convergence test).
PYMUNK_THETA1_TOL = 1e-4
#: joint angles: the motors integrate phidot by the midpoint rule (second order).
PYMUNK_PHI_TOL = 1e-6


def model_solution(s: SpaceRobot, q0: np.ndarray, u, T: float) -> np.ndarray:
    return solve_ivp(lambda t, q: s.qdot(q, u(t)), (0, T), q0, rtol=1e-12, atol=1e-12, method="DOP853").y[:, -1]


def pymunk_solution(s: SpaceRobot, q0: np.ndarray, u, T: float, h: float) -> tuple[np.ndarray, PymunkSpaceRobot]:
    pm = PymunkSpaceRobot(s, q0, u(0.5 * h), substep=h, motors=True)
    pm.step_velocity(u, T)
    return pm.q(), pm


@pytest.mark.parametrize("n", [2, 3, 4])
def test_pymunk_chain_follows_kinematic_model(n):
    s = SpaceRobot(n_bodies=n)
    rng = np.random.default_rng(n)
    q0 = rng.uniform(-1.0, 1.0, n)
    u = joint_profile(n)
    ref = model_solution(s, q0, u, 5.0)
    got, pm = pymunk_solution(s, q0, u, 5.0, 1e-3)
    assert abs(got[0] - ref[0]) < PYMUNK_THETA1_TOL, got - ref
    assert np.max(np.abs(got[1:] - ref[1:])) < PYMUNK_PHI_TOL, got - ref
    assert abs(ref[0] - q0[0]) > 0.05  # theta_1 did move: the check is not vacuous
    assert np.allclose(pm.linear_momentum(), 0.0, atol=1e-10)


def test_pymunk_difference_is_discretization_error():
    """Halving pymunk's substep halves the theta_1 difference (first-order convergence to the
    model), and the model with random non-default parameters is matched as well."""
    rng = np.random.default_rng(4)
    p = random_params(rng, 3)
    s = SpaceRobot(**p)
    q0 = np.array([0.3, -0.4, 0.5])
    u = joint_profile(3)
    ref = model_solution(s, q0, u, 5.0)
    e1 = abs(pymunk_solution(s, q0, u, 5.0, 1e-3)[0][0] - ref[0])
    e2 = abs(pymunk_solution(s, q0, u, 5.0, 5e-4)[0][0] - ref[0])
    assert e1 < PYMUNK_THETA1_TOL
    assert 1.6 < e1 / e2 < 2.4, (e1, e2)


def test_pymunk_refutes_the_printed_general_formulas():
    """The printed k_ij (1/m_i) or the printed s'_i (h = j kept) predict a theta_1 that the
    rigid-body simulation does not show (differences >> PYMUNK_THETA1_TOL)."""
    p = random_params(np.random.default_rng(11), 3)
    s = SpaceRobot(**p)
    q0 = np.array([0.3, -0.4, 0.5])
    u = joint_profile(3)
    got, _ = pymunk_solution(s, q0, u, 5.0, 1e-3)
    assert abs(got[0] - model_solution(s, q0, u, 5.0)[0]) < PYMUNK_THETA1_TOL

    class PrintedK(SpaceRobot):
        def __init__(self, **kw):
            super().__init__(**kw)
            self.K = printed_k_general(self.params.m, self.params.l, self.params.d)
            self.H = self.K.T @ np.diag(self.masses) @ self.K

    class PrintedSPrime(SpaceRobot):
        def s(self, q):
            return printed_general_s(SpaceRobot(), np.asarray(q), keep_h_equals_j=True)

    for wrong in (PrintedK(), PrintedSPrime()):
        pred = model_solution(wrong, q0, u, 5.0)
        assert abs(pred[0] - got[0]) > 100 * PYMUNK_THETA1_TOL, (type(wrong).__name__, pred[0], got[0])


def test_case_study_phase_one_attitude():
    """Section 7.8.4, phase 1 from q0 = (30, -30, 30) deg with u = k_phi sign(phi_f - phi),
    k_phi = 1: both joints reach (30, -30) deg at t1 = pi/3 s and theta_1(t1) = 1.134 deg by
    the model and by pymunk; the chapter prints 58.5 deg (erratum: wrong sign of the change)."""
    s = SpaceRobot()
    q0 = np.array([30.0, -30.0, 30.0]) * DEG
    t1 = np.pi / 3
    u = lambda t: np.array([1.0, -1.0])
    ref = model_solution(s, q0, u, t1)
    assert np.allclose(ref[1:], [30 * DEG, -30 * DEG], atol=1e-10)
    # The change of theta_1 has a closed-form integral along the straight shape path.
    dth = quad(lambda a: s.s(np.array([0.0, -30 * DEG + a, 30 * DEG - a])) @ [1.0, -1.0], 0.0, 60 * DEG, epsabs=1e-14)[0]
    assert ref[0] == pytest.approx(q0[0] + dth, abs=1e-10)
    assert ref[0] / DEG == pytest.approx(1.134, abs=1e-3)
    h = 1e-3
    pm = PymunkSpaceRobot(s, q0, u(0.0), substep=h, motors=True)
    pm.step_velocity(u, round(t1 / h) * h)
    assert pm.q()[0] / DEG == pytest.approx(1.134, abs=0.1)
    assert abs(ref[0] / DEG - 58.5) > 50


# ----------------------------------------------------------------------------------------
# The env
# ----------------------------------------------------------------------------------------
@pytest.mark.parametrize("n", [2, 3, 4])
def test_zero_angular_momentum_along_env_trajectories(n):
    """1^T B(theta) thetadot, from the brute-force geometric L, is ~0 (relative 1e-9) at every
    state of env trajectories under random actions."""
    env = gym.make("SpaceRobot-v0", n_bodies=n)
    p = env.unwrapped.system.params
    pd = dict(n_bodies=n, m=p.m, l=p.l, d=p.d, J=p.J)
    sysm = env.unwrapped.system
    env.action_space.seed(0)
    env.reset(seed=0)
    for _ in range(60):
        a = env.action_space.sample()
        q = env.unwrapped.state.copy()
        qd = sysm.qdot(q, np.clip(a, -env.unwrapped.u_max, env.unwrapped.u_max))
        scale = sysm.locked_inertia(q) * np.max(np.abs(qd))
        assert abs(geometric_L(pd, q, qd)) <= 1e-9 * scale
        env.step(a)
    env.close()


def test_env_layout_and_case_study_reset():
    env = gym.make("SpaceRobot-v0")
    assert env.observation_space.shape == (10,) and env.action_space.shape == (2,)
    q0 = np.array([30.0, -30.0, 30.0]) * DEG
    qf = np.array([90.0, 30.0, -30.0]) * DEG
    obs, info = env.reset(options={"state": q0, "goal": qf})
    e = q0 - qf
    # error as (cos, sin) pairs, then the absolute shape phi = q0[1:] as (cos, sin) pairs
    expected = np.concatenate([np.ravel(np.column_stack([np.cos(e), np.sin(e)])), np.ravel(np.column_stack([np.cos(q0[1:]), np.sin(q0[1:])]))])
    assert np.allclose(obs, expected, atol=1e-6)
    assert info["error"] == pytest.approx(np.linalg.norm(e))
    # starting distribution: theta_1 in [-pi, pi], phi in [-pi/2, pi/2]
    starts = []
    for k in range(50):
        env.reset(seed=k)
        starts.append(env.unwrapped.state.copy())
    starts = np.array(starts)
    assert np.all(np.abs(starts[:, 1:]) <= np.pi / 2 + 1e-12)
    assert np.ptp(starts[:, 0]) > np.pi
    ext = env.unwrapped.render_extent
    pts = env.unwrapped.system.joint_positions(starts)
    assert np.all(np.abs(pts) < ext[1])


def test_stepping_matches_model_and_success_terminates():
    env = gym.make("SpaceRobot-v0")
    q0 = np.array([0.2, 0.3, -0.2])
    env.reset(options={"state": q0, "goal": q0 + np.array([0.0, 0.05, 0.0])})
    obs, r, term, trunc, info = env.step(np.array([1.0, 0.0], dtype=np.float32))
    sysm = env.unwrapped.system
    ref = solve_ivp(lambda t, q: sysm.qdot(q, np.array([1.0, 0.0])), (0, 0.05), q0, rtol=1e-12, atol=1e-12).y[:, -1]
    assert np.allclose(env.unwrapped.state, ref, atol=1e-9)
    assert term and info["is_success"]
