"""RollingDisk-v0, CarLike-v0, NTrailer-v0, ChainedForm-v0, PPR-v0: model-specific checks.

Every reference here is independent of the code under test: the chapter's constraint rows
and printed formulas typed in again (sympy), scipy's solve_ivp at tight tolerance (with an
event for the steering stop), and closed forms derived by hand (PPR holonomy, (7.50)).
"""

from __future__ import annotations

import math
import re

import gymnasium as gym
import numpy as np
import pytest
import sympy as sp
from scipy.integrate import solve_ivp

import nonholonomic_envs  # noqa: F401
from nonholonomic_envs.systems import PPR, CarLike, ChainedForm, NTrailer, RollingDisk, wrap_angle

RNG = np.random.default_rng(12345)


def _ivp(system, q0, u, dt, rhs=None):
    f = rhs or (lambda t, q: system.qdot(q, u))
    return solve_ivp(f, (0.0, dt), np.asarray(q0, float), rtol=1e-12, atol=1e-13, method="DOP853").y[:, -1]


def _br(f, g, q):
    """Lie bracket with the chapter's convention (section 7.3.1): dg/dq f - df/dq g."""
    return sp.simplify(g.jacobian(q) * f - f.jacobian(q) * g)


# ---------------------------------------------------------------------------------------------
# invalid kwargs
# ---------------------------------------------------------------------------------------------
INVALID = [
    ("ChainedForm-v0", {"n": 2}, "n"),
    ("ChainedForm-v0", {"n": 3.5}, "n"),
    ("ChainedForm-v0", {"n": True}, "n"),
    ("NTrailer-v0", {"n_trailers": -1}, "n_trailers"),
    ("NTrailer-v0", {"n_trailers": 1.5}, "n_trailers"),
    ("NTrailer-v0", {"l": 0.0}, "l"),
    ("NTrailer-v0", {"l_i": -0.5}, "l_i"),
    ("NTrailer-v0", {"l_i": (0.5, 0.0)}, "l_i"),
    ("NTrailer-v0", {"n_trailers": 2, "l_i": (0.5, 0.5, 0.5)}, "l_i"),
    ("NTrailer-v0", {"phi_max": math.pi / 2}, "phi_max"),
    ("NTrailer-v0", {"jackknife_angle": 0.0}, "jackknife_angle"),
    ("CarLike-v0", {"l": -1.0}, "l"),
    ("CarLike-v0", {"l": float("nan")}, "l"),
    ("CarLike-v0", {"phi_max": math.pi / 2}, "phi_max"),
    ("CarLike-v0", {"phi_max": 2.0}, "phi_max"),
    ("CarLike-v0", {"phi_max": 0.0}, "phi_max"),
    ("CarLike-v0", {"drive": "middle"}, "drive"),
    ("RollingDisk-v0", {"rho": 0.0}, "rho"),
    ("RollingDisk-v0", {"rho": -0.3}, "rho"),
    ("PPR-v0", {"l": 0.0}, "l"),
    ("PPR-v0", {"w": -1.0}, "w"),
    ("PPR-v0", {"inverse": "transpose"}, "inverse"),
    ("PPR-v0", {"start_low": (0.0, 0.0, 0.0)}, "start_low"),
    ("CarLike-v0", {"goal": (0.0, 0.0, 0.0, 1.0)}, "phi_max"),
    ("CarLike-v0", {"start_low": (-1, -1, -1, -1.0), "start_high": (1, 1, 1, 1.0)}, "phi_max"),
]


@pytest.mark.parametrize("env_id,kw,name", INVALID, ids=[f"{e}-{k}" for e, k, _ in INVALID])
def test_invalid_kwargs_raise_naming_the_parameter(env_id, kw, name):
    with pytest.raises(ValueError, match=r"(^|[^\w])" + re.escape(name) + r"([^\w]|$)"):
        gym.make(env_id, **kw)


def test_valid_structural_kwargs():
    assert gym.make("ChainedForm-v0", n=3).unwrapped.system.n == 3
    assert gym.make("NTrailer-v0", n_trailers=0).unwrapped.system.n == 4
    env = gym.make("NTrailer-v0", n_trailers=3, l_i=(0.4, 0.5, 0.6))
    assert env.unwrapped.system.n == 7 and np.allclose(env.unwrapped.system.lengths, [0.4, 0.5, 0.6])
    assert gym.make("CarLike-v0", drive="front").unwrapped.system.drive == "front"


# ---------------------------------------------------------------------------------------------
# integration accuracy vs solve_ivp
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("n", [3, 4, 6])
@pytest.mark.parametrize("dt", [0.05, 1.0, 3.0])
def test_chained_closed_form_matches_solve_ivp(n, dt):
    sysm = ChainedForm(n=n)
    for u in ([0.0, 0.0], [0.0, 1.3], [1.1, 0.0], [-0.7, 0.9], [2.0, -2.0]):
        u = np.asarray(u)
        q0 = RNG.uniform(-1, 1, n)
        exact = sysm.flow(q0, u, dt)
        ref = _ivp(sysm, q0, u, dt)
        assert np.allclose(exact, ref, rtol=1e-10, atol=1e-10), (n, dt, u, exact - ref)


def test_chained_closed_form_symbolic():
    """The polynomial flow solves (7.45) identically in t (sympy), n = 5."""
    n = 5
    t, a, b = sp.symbols("t a b", real=True)
    z0 = sp.symbols("z1:6", real=True)
    z = [z0[0] + a * t] + [
        sum(z0[j - 1] * (a * t) ** (k - j) / sp.factorial(k - j) for j in range(2, k + 1)) + b * a ** (k - 2) * t ** (k - 1) / sp.factorial(k - 1)
        for k in range(2, n + 1)
    ]
    assert sp.simplify(sp.diff(z[0], t) - a) == 0 and sp.simplify(sp.diff(z[1], t) - b) == 0
    for k in range(3, n + 1):
        assert sp.expand(sp.diff(z[k - 1], t) - z[k - 2] * a) == 0
    assert all(sp.simplify(zk.subs(t, 0) - z0[i]) == 0 for i, zk in enumerate(z))
    # and the code evaluates that polynomial
    vals = {a: 0.8, b: -1.1, t: 0.9, **{zi: v for zi, v in zip(z0, (0.1, -0.2, 0.3, 0.5, -0.4))}}
    code = ChainedForm(n=n).flow(np.array([0.1, -0.2, 0.3, 0.5, -0.4]), np.array([0.8, -1.1]), 0.9)
    assert np.allclose(code, [float(zk.subs(vals)) for zk in z], rtol=0, atol=1e-13)


def _rk4_cases():
    return [
        ("rolling disk", RollingDisk(), np.array([8.0, 4.0])),
        ("car rear", CarLike(), np.array([2.0, 2.0])),
        ("car front", CarLike(drive="front"), np.array([2.0, 2.0])),
        ("3 trailers", NTrailer(n_trailers=3), np.array([1.0, 2.0])),
        ("ppr", PPR(), np.array([2.0, 2.0])),
        ("ppr holonomic", PPR(inverse="holonomic"), np.array([2.0, 2.0])),
    ]


@pytest.mark.parametrize("case", _rk4_cases(), ids=lambda c: c[0])
def test_flow_accuracy_at_full_inputs(case):
    """One control period at the env's dt with inputs up to u_max, away from the steering stop.

    Measured max errors over 200 draws: rolling disk 4e-16 (exact flow), car 9e-10 (rear) /
    6e-10 (front), 3 trailers 2e-9, PPR 3e-11 (pseudoinverse) / 3e-10 (holonomic); the bound
    below is 1e-7."""
    _, sysm, u_max = case
    dt = 0.05
    worst = 0.0
    for _ in range(20):
        q0 = np.zeros(sysm.n)
        q0[:2] = RNG.uniform(-2, 2, 2)
        q0[2:] = RNG.uniform(-0.5, 0.5, sysm.n - 2)
        u = RNG.uniform(-1, 1, sysm.m) * u_max
        if isinstance(sysm, (CarLike, NTrailer)):
            i = 3 if isinstance(sysm, CarLike) else 2
            q0[i] = RNG.uniform(-0.4, 0.4)  # stays clear of the stop at pi/4 for one step
        got = sysm.flow(q0, u, dt)
        worst = max(worst, float(np.max(np.abs(got - _ivp(sysm, q0, u, dt)))))
    assert worst < 1e-7, worst


def test_rolling_disk_flow_is_exact_over_long_steps():
    sysm = RollingDisk(rho=0.4)
    for dt in (0.5, 2.0):
        q0 = RNG.uniform(-1, 1, 4)
        u = np.array([3.0, -1.7])
        assert np.allclose(sysm.flow(q0, u, dt), _ivp(sysm, q0, u, dt), rtol=0, atol=1e-10)


# ---------------------------------------------------------------------------------------------
# steering stop
# ---------------------------------------------------------------------------------------------
def _stop_reference(sysm, phi_index, q0, u, dt):
    """solve_ivp with an event at the stop, then the stopped dynamics (phidot = 0)."""
    phi_max = float(sysm.params.phi_max)
    target = math.copysign(phi_max, u[1])

    def free(t, q):
        return sysm.free_qdot(q, u)

    def hit(t, q):
        return q[phi_index] - target

    hit.terminal = True
    s1 = solve_ivp(free, (0, dt), q0, rtol=1e-12, atol=1e-13, method="DOP853", events=hit)
    q1 = s1.y[:, -1].copy()
    if s1.status != 1:
        return q1
    q1[phi_index] = target
    u_stop = np.array([u[0], 0.0])
    s2 = solve_ivp(lambda t, q: sysm.free_qdot(q, u_stop), (s1.t[-1], dt), q1, rtol=1e-12, atol=1e-13, method="DOP853")
    return s2.y[:, -1]


@pytest.mark.parametrize("sysm,phi_index", [(CarLike(), 3), (CarLike(drive="front"), 3), (NTrailer(n_trailers=2), 2)], ids=["rear", "front", "trailer"])
def test_steering_stop_clips_and_is_integrated_exactly(sysm, phi_index):
    phi_max = float(sysm.params.phi_max)
    q0 = np.zeros(sysm.n)
    q0[:2] = (0.3, -0.2)
    q0[phi_index] = phi_max - 0.03
    u = np.array([1.0, 2.0])  # reaches the stop after 0.015 s of the 0.05 s step
    got = sysm.flow(q0, u, 0.05)
    assert got[phi_index] == pytest.approx(phi_max, abs=0)
    # RK4 (4 substeps) on each piece: 1e-9 is its error level here, the stop itself is exact
    assert np.allclose(got, _stop_reference(sysm, phi_index, q0, u, 0.05), rtol=0, atol=1e-9)
    # pushing further into the stop does nothing to phi; the vehicle still drives
    again = sysm.flow(got, u, 0.05)
    assert again[phi_index] == pytest.approx(phi_max, abs=0) and not np.allclose(again[:2], got[:2])
    # steering back acts normally
    back = sysm.flow(got, np.array([0.0, -2.0]), 0.05)
    assert back[phi_index] == pytest.approx(phi_max - 0.1, abs=1e-14)
    # the other side
    q0[phi_index] = -phi_max + 0.01
    low = sysm.flow(q0, np.array([-0.5, -1.0]), 0.05)
    assert low[phi_index] == pytest.approx(-phi_max, abs=0)
    assert np.allclose(low, _stop_reference(sysm, phi_index, q0, np.array([-0.5, -1.0]), 0.05), rtol=0, atol=1e-9)
    # qdot reports the stop too
    assert sysm.qdot(got, u)[phi_index] == 0.0 and sysm.qdot(got, -u)[phi_index] == -2.0


def test_steering_stop_batched_equals_rowwise():
    sysm = CarLike()
    q = np.zeros((5, 4))
    q[:, 3] = [0.0, 0.77, -0.78, 0.785398, -0.2]
    u = np.array([[1.0, 2.0], [1.0, 2.0], [-1.0, -2.0], [0.5, 1.0], [1.0, -2.0]])
    batched = sysm.step(q, u, 0.05)
    rows = np.stack([sysm.step(q[i], u[i], 0.05) for i in range(5)])
    assert np.allclose(batched, rows, rtol=0, atol=1e-15)
    assert np.all(np.abs(batched[:, 3]) <= sysm.params.phi_max)


def test_car_env_never_passes_the_stop_and_rejects_states_beyond_it():
    env = gym.make("CarLike-v0", terminate_on_success=False)
    env.reset(seed=0, options={"state": [0.0, 0.0, 0.0, 0.0]})
    for _ in range(40):
        env.step(np.array([1.0, 2.0], dtype=np.float32))
    assert env.unwrapped.state[3] == pytest.approx(math.pi / 4, abs=1e-15)
    with pytest.raises(ValueError, match="phi_max"):
        env.reset(options={"state": [0.0, 0.0, 0.0, 1.0]})
    with pytest.raises(ValueError, match="state"):
        env.reset(options={"state": [0.0, 0.0, 0.0, math.pi / 2]})  # the rear-drive singularity


def test_rear_drive_singularity_is_flagged():
    rear, front = CarLike(), CarLike(drive="front")
    q = np.array([[0, 0, 0, 0.3], [0, 0, 0, math.pi / 2], [0, 0, 0, -math.pi / 2 - 0.1]])
    assert rear.singular(q).tolist() == [False, True, True]
    assert front.singular(q).tolist() == [False, False, False]
    assert rear.singular_reason() == "steering_singularity"
    # the front-drive car pivots about its rear axle there (section 7.5.1)
    g1 = front.G(np.array([0.0, 0.0, 0.4, math.pi / 2]))[:, 0]
    assert np.allclose(g1, [0, 0, 1 / front.params.l, 0], atol=1e-15)


# ---------------------------------------------------------------------------------------------
# jackknife
# ---------------------------------------------------------------------------------------------
def test_jackknife_terminates_with_info_flag():
    env = gym.make("NTrailer-v0", n_trailers=2)
    # trailer 1 at 1.45 rad from the car; backing up folds it further (thetadot_1 > 0)
    q0 = [0.0, 0.0, 0.0, 0.0, 1.45, 1.45]
    env.reset(seed=0, options={"state": q0})
    for k in range(40):
        obs, r, term, trunc, info = env.step(np.array([-1.0, 0.0], dtype=np.float32))
        assert np.all(np.isfinite(obs)) and np.isfinite(r)
        if term:
            break
    assert term and info.get("jackknife") is True and not info["is_success"]
    rel = env.unwrapped.system.relative_angles(env.unwrapped.state)
    assert np.max(np.abs(rel)) >= math.pi / 2
    assert k < 10  # 1.45 -> pi/2 takes ~0.03 s at 1 m/s with l_1 = 0.5 m


def test_jackknife_threshold_is_a_parameter_and_starts_are_valid():
    env = gym.make("NTrailer-v0", n_trailers=3, jackknife_angle=0.5)
    sysm = env.unwrapped.system
    for seed in range(20):
        env.reset(seed=seed)
        assert not sysm.singular(env.unwrapped.state)
    with pytest.raises(ValueError, match="state"):
        env.reset(options={"state": [0, 0, 0, 0, 0.6, 0.6, 0.6]})
    # relative angles are wrapped: 3.0 and -3.0 are 0.28 rad apart, 3.0 and -2.5 are 0.78 apart
    assert not sysm.singular(np.array([0, 0, 0, 3.0, -3.0, -3.0, -3.0]))
    assert sysm.singular(np.array([0, 0, 0, 3.0, -2.5, -2.5, -2.5]))


def test_n_trailer_zero_is_the_rear_drive_car():
    t0, car = NTrailer(n_trailers=0), CarLike()
    q = RNG.uniform(-1, 1, (16, 4))
    qt = q[:, [0, 1, 3, 2]]  # (x, y, phi, theta)
    u = RNG.uniform(-1, 1, (16, 2))
    assert np.allclose(t0.flow(qt, u, 0.1)[:, [0, 1, 3, 2]], car.flow(q, u, 0.1), rtol=0, atol=1e-14)


def test_trailer_axle_points_satisfy_their_rolling_constraints():
    """Finite differences of the axle midpoints x_i(t) are along theta_i (no lateral slip)."""
    sysm = NTrailer(n_trailers=3, l_i=(0.4, 0.6, 0.5))
    q = np.array([0.2, -0.1, 0.3, 0.2, 0.0, -0.3, 0.1])
    u = np.array([0.7, 0.0])
    h = 1e-6
    p0, p1 = sysm.axle_points(q), sysm.axle_points(sysm.flow(q, u, h))
    v = (p1 - p0) / h
    th = q[3:]
    lateral = v[:, 0] * np.sin(th) - v[:, 1] * np.cos(th)
    assert np.max(np.abs(lateral)) < 1e-5


# ---------------------------------------------------------------------------------------------
# symbolic checks against the chapter's constraints and printed fields
# ---------------------------------------------------------------------------------------------
def _span_equal_numeric(G_fn, N_syms, q_syms, n_points=20, box=0.6):
    """rank [G | N] = rank G = rank N = m at random points (N from sympy's nullspace)."""
    N_fn = sp.lambdify([q_syms], sp.Matrix.hstack(*N_syms), "numpy")
    for _ in range(n_points):
        qv = RNG.uniform(-box, box, len(q_syms))
        G = G_fn(qv)
        N = np.asarray(N_fn(qv), dtype=float)
        m = G.shape[1]
        assert np.linalg.matrix_rank(G, tol=1e-9) == m and np.linalg.matrix_rank(N, tol=1e-9) == m
        assert np.linalg.matrix_rank(np.hstack([G, N]), tol=1e-9) == m


def _check_against_chapter(system, AT_chapter):
    sym = system.symbolic()
    assert sp.simplify(AT_chapter * sym.G) == sp.zeros(AT_chapter.shape[0], sym.m)
    N = AT_chapter.nullspace(simplify=True)
    assert len(N) == system.n - AT_chapter.shape[0] == system.m
    _span_equal_numeric(system.G, N, sym.q)
    # the code's A spans the same constraint space as the chapter's rows
    assert sp.simplify(sym.A.T - AT_chapter) == sp.zeros(*AT_chapter.shape)


def test_rolling_disk_against_chapter():
    sysm = RollingDisk(rho=0.3)
    x, y, th, ph = sysm.symbolic().q
    rho = sp.Rational(3, 10)
    AT = sp.Matrix([[1, 0, 0, -rho * sp.cos(th)], [0, 1, 0, -rho * sp.sin(th)]])  # (7.4)-(7.5)
    _check_against_chapter(sysm, AT)
    g1, g2 = sysm.symbolic().vector_fields()
    q = sp.Matrix(sysm.symbolic().q)
    g3 = _br(g1, g2, q)
    assert sp.simplify(g3 - sp.Matrix([rho * sp.sin(th), -rho * sp.cos(th), 0, 0])) == sp.zeros(4, 1)  # as printed
    assert sp.simplify(_br(g2, g3, q) - sp.Matrix([rho * sp.cos(th), rho * sp.sin(th), 0, 0])) == sp.zeros(4, 1)
    assert sp.simplify(sp.Matrix.hstack(g1, g2, g3, _br(g2, g3, q)).det()) != 0  # r = (2, 3, 4)


@pytest.mark.parametrize("drive", ["rear", "front"])
def test_car_like_against_chapter(drive):
    sysm = CarLike(drive=drive, l=0.5)
    x, y, th, ph = sysm.symbolic().q
    l = sp.Rational(1, 2)
    AT = sp.Matrix([[sp.sin(th), -sp.cos(th), 0, 0], [sp.sin(th + ph), -sp.cos(th + ph), -l * sp.cos(ph), 0]])
    _check_against_chapter(sysm, AT)
    g1, g2 = sysm.symbolic().vector_fields()
    q = sp.Matrix(sysm.symbolic().q)
    g3 = _br(g1, g2, q)
    g4 = _br(g1, g3, q)
    if drive == "rear":  # (7.27) and the brackets printed after it
        assert sp.simplify(g1 - sp.Matrix([sp.cos(th), sp.sin(th), sp.tan(ph) / l, 0])) == sp.zeros(4, 1)
        assert sp.simplify(g3 - sp.Matrix([0, 0, -1 / (l * sp.cos(ph) ** 2), 0])) == sp.zeros(4, 1)
        assert sp.simplify(g4 - sp.Matrix([-sp.sin(th), sp.cos(th), 0, 0]) / (l * sp.cos(ph) ** 2)) == sp.zeros(4, 1)
    else:  # wriggle and slide
        assert sp.simplify(g3 - sp.Matrix([sp.cos(th) * sp.sin(ph), sp.sin(th) * sp.sin(ph), -sp.cos(ph) / l, 0])) == sp.zeros(4, 1)
        assert sp.simplify(g4 - sp.Matrix([-sp.sin(th) / l, sp.cos(th) / l, 0, 0])) == sp.zeros(4, 1)


def test_car_like_chained_form_conversion_of_section_7_8_1():
    """The example of section 7.8.1: z = (x, sec^3(theta) tan(phi)/l, tan(theta), y) with the
    printed input transformation turns the rear-drive model (7.27) into (7.45), n = 4."""
    sysm = CarLike(l=0.5)
    x, y, th, ph = sysm.symbolic().q
    l = sp.Rational(1, 2)
    v1, v2 = sp.symbols("v1 v2", real=True)
    ut1 = v1
    ut2 = -3 * sp.sin(th) / (l * sp.cos(th) ** 2) * sp.sin(ph) ** 2 * v1 + l * sp.cos(th) ** 3 * sp.cos(ph) ** 2 * v2
    u = sp.Matrix([ut1 / sp.cos(th), ut2])  # u1 = u~1 / cos(theta): u~1 enters xdot directly
    qdot = sysm.symbolic().G * u
    q = sp.Matrix([x, y, th, ph])
    z = sp.Matrix([x, sp.tan(ph) / (l * sp.cos(th) ** 3), sp.tan(th), y])
    zdot = z.jacobian(q) * qdot
    chained = sp.Matrix([v1, v2, z[1] * v1, z[2] * v1])
    assert sp.simplify(zdot - chained) == sp.zeros(4, 1)


@pytest.mark.parametrize("N", [0, 1, 2, 3])
def test_n_trailer_against_chapter(N):
    lens = (0.5, 0.4, 0.6)[:N]
    sysm = NTrailer(n_trailers=N, l=0.7, l_i=lens if N else 0.5)
    sym = sysm.symbolic()
    x, y, ph = sym.q[:3]
    th = sym.q[3:]
    l = sp.Rational(7, 10)
    li = [sp.Rational(str(v)) for v in lens]
    # the chapter's N + 2 constraint rows (section 7.5.1), typed in again
    rows = [[sp.sin(th[0] + ph), -sp.cos(th[0] + ph), 0, -l * sp.cos(ph)] + [0] * N, [sp.sin(th[0]), -sp.cos(th[0]), 0, 0] + [0] * N]
    for i in range(1, N + 1):
        rows.append([sp.sin(th[i]), -sp.cos(th[i]), 0, 0] + [li[j - 1] * sp.cos(th[i] - th[j]) if j <= i else 0 for j in range(1, N + 1)])
    AT = sp.Matrix(rows)
    assert sp.simplify(AT * sym.G) == sp.zeros(N + 2, 2)
    assert sp.simplify(sym.A.T - AT) == sp.zeros(N + 2, N + 4)
    # the printed (7.28), with its product structure and signs
    printed = [sp.cos(th[0]), sp.sin(th[0]), 0, sp.tan(ph) / l]
    for i in range(1, N + 1):
        prod = sp.Mul(*[sp.cos(th[j] - th[j - 1]) for j in range(1, i)])
        printed.append(-prod * sp.sin(th[i] - th[i - 1]) / li[i - 1])
    assert sp.simplify(sym.G[:, 0] - sp.Matrix(printed)) == sp.zeros(N + 4, 1)
    assert list(sym.G[:, 1]) == [0, 0, 1] + [0] * (N + 1)
    # nullspace of the chapter's A^T vs span(G): symbolic up to N = 1, numeric spans always
    if N <= 1:
        _check_against_chapter(sysm, AT)
    else:
        # sympy's symbolic nullspace of the (N+2) x (N+4) trig matrix is slow; compare the
        # spans with the numeric nullspace (SVD) of the lambdified chapter rows instead
        AT_fn = sp.lambdify([sym.q], AT, "numpy")
        for _ in range(20):
            qv = RNG.uniform(-0.6, 0.6, N + 4)
            _, s, Vt = np.linalg.svd(np.asarray(AT_fn(qv), float))
            assert s[-1] > 1e-6  # rank N + 2
            Nn = Vt[N + 2 :].T
            assert np.linalg.matrix_rank(np.hstack([sysm.G(qv), Nn]), tol=1e-9) == 2


@pytest.mark.parametrize("n", [3, 4, 6])
def test_chained_form_against_chapter(n):
    sysm = ChainedForm(n=n)
    z = sysm.symbolic().q
    g1 = sp.Matrix([1, 0] + [z[k - 2] for k in range(3, n + 1)])  # (7.45)
    g2 = sp.Matrix([0, 1] + [0] * (n - 2))
    assert sysm.symbolic().G == sp.Matrix.hstack(g1, g2)
    AT = sp.Matrix([[(-z[k - 2] if j == 0 else (1 if j == k - 1 else 0)) for j in range(n)] for k in range(3, n + 1)])
    _check_against_chapter(sysm, AT)
    # ad^k_{g1} g2 = (-1)^k e_{k+2}, 1 <= k <= n-2, and 0 beyond (nilpotency), section 7.8.1
    q = sp.Matrix(z)
    ad = g2
    for k in range(1, n):
        ad = _br(g1, ad, q)
        expected = sp.zeros(n, 1)
        if k <= n - 2:
            expected[k + 1] = (-1) ** k
        assert ad == expected, (k, ad.T)


def test_chained_goal_frame_error_obeys_the_chained_form():
    """e = relative(z, g) is a chained-form state: flowing e equals the error of the flow."""
    for n in (3, 4, 6):
        sysm = ChainedForm(n=n)
        for _ in range(10):
            z, g = RNG.uniform(-1, 1, (2, n))
            u = RNG.uniform(-2, 2, 2)
            lhs = sysm.relative(sysm.flow(z, u, 0.3), g)
            rhs = sysm.flow(sysm.relative(z, g), u, 0.3)
            assert np.allclose(lhs, rhs, rtol=0, atol=1e-12)
            assert np.allclose(sysm.compose(g, sysm.relative(z, g)), z, atol=1e-12)
            assert np.allclose(sysm.relative(g, g), 0.0, atol=0)


@pytest.mark.parametrize("inverse", ["pseudoinverse", "holonomic"])
def test_ppr_against_chapter(inverse):
    sysm = PPR(inverse=inverse, l=0.8, w=1.3)
    q1, q2, q3 = sysm.symbolic().q
    l, w = sp.Rational(4, 5), sp.Rational(13, 10)
    s3, c3 = sp.sin(q3), sp.cos(q3)
    G = sysm.symbolic().G
    J = sp.Matrix([[1, 0, -l * s3], [0, 1, l * c3]])
    assert sp.simplify(J * G) == sp.eye(2)  # a generalized inverse: pdot = u exactly
    if inverse == "pseudoinverse":
        r2 = (l / w) ** 2
        printed = sp.Matrix([[1 + r2 * c3**2, r2 * s3 * c3], [r2 * s3 * c3, 1 + r2 * s3**2], [-(l / w**2) * s3, (l / w**2) * c3]]) / (1 + r2)  # (7.37)
        AT = sp.Matrix([[l * s3, -l * c3, w**2]])
    else:
        printed = sp.Matrix([[1 + (l / w) * s3, (l / w) * s3], [-(l / w) * c3, 1 - (l / w) * c3], [1 / w, 1 / w]])  # (7.38)
        AT = sp.Matrix([[1, 1, -w + l * (c3 - s3)]])
    assert sp.simplify(G - printed) == sp.zeros(3, 2)
    _check_against_chapter(sysm, AT)
    q = sp.Matrix([q1, q2, q3])
    bracket = _br(G[:, 0], G[:, 1], q)
    if inverse == "holonomic":
        assert bracket == sp.zeros(3, 1)
        h = q1 + q2 - w * q3 + l * (s3 + c3)
        assert sp.simplify(sp.Matrix([h]).jacobian(q) - AT) == sp.zeros(1, 3)
    else:
        # erratum (docs/errata.md): [j1, j2] = beta (l s3 / w, -l c3 / w, 1 / w); the printed
        # beta (l s3, -l c3, 1/w) is dimensionally inconsistent and wrong unless w = 1
        beta = (1 / w) * (l / w) ** 2 / (1 + (l / w) ** 2) ** 2
        assert sp.simplify(bracket - beta * sp.Matrix([l * s3 / w, -l * c3 / w, 1 / w])) == sp.zeros(3, 1)
        assert sp.simplify(bracket - beta * sp.Matrix([l * s3, -l * c3, 1 / w])) != sp.zeros(3, 1)
        assert sp.simplify((AT * bracket)[0]) != 0  # not in span{j1, j2}: nonholonomic


def test_unicycle_bracket_sign_in_section_7_5_1():
    """Erratum: with the chapter's convention (7.3.1), [g1, g2] = (sin, -cos, 0) for (7.26)."""
    x, y, th = sp.symbols("x y theta", real=True)
    q = sp.Matrix([x, y, th])
    g1, g2 = sp.Matrix([sp.cos(th), sp.sin(th), 0]), sp.Matrix([0, 0, 1])
    assert _br(g1, g2, q) == sp.Matrix([sp.sin(th), -sp.cos(th), 0])


# ---------------------------------------------------------------------------------------------
# goal frames: the error is a configuration with the same kinematics (rotate the inputs)
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("sysm", [RollingDisk(), CarLike(), CarLike(drive="front"), NTrailer(n_trailers=2), PPR()],
                         ids=["disk", "car", "front", "trailer", "ppr"])
def test_goal_frame_error_is_equivariant(sysm):
    for _ in range(5):
        q = np.zeros(sysm.n)
        q[:2] = RNG.uniform(-2, 2, 2)
        q[2:] = RNG.uniform(-0.5, 0.5, sysm.n - 2)
        goal = q + RNG.uniform(-0.3, 0.3, sysm.n)
        u = RNG.uniform(-0.5, 0.5, 2)
        if isinstance(sysm, PPR):
            # the input is a planar vector: express it in the goal frame
            c, s = np.cos(goal[2]), np.sin(goal[2])
            u_e = np.array([c * u[0] + s * u[1], -s * u[0] + c * u[1]])
        else:
            u_e = u
        # relative() differences the shape angles (steering, trailer headings) instead of
        # transforming them; shift them back to get q in the goal's SE(2) frame
        shift = np.zeros(sysm.n)
        if isinstance(sysm, CarLike):
            shift[3] = goal[3]
        elif isinstance(sysm, NTrailer):
            shift[2] = goal[2]
            shift[4:] = goal[4:] - goal[3]
        lhs = sysm.relative(sysm.flow(q, u, 0.05), goal) + shift
        rhs = sysm.flow(sysm.relative(q, goal) + shift, u_e, 0.05)
        d = lhs - rhs
        mask = np.asarray(sysm.angle_mask)
        d[mask] = wrap_angle(d[mask])
        assert np.max(np.abs(d)) < 1e-9


# ---------------------------------------------------------------------------------------------
# observations
# ---------------------------------------------------------------------------------------------
def test_steered_observations_append_shape_angles():
    env = gym.make("CarLike-v0")
    obs, _ = env.reset(options={"state": [1.0, 0.0, 0.0, 0.2], "goal": [0.0, 0.0, 0.0, 0.1]})
    assert obs.shape == (8,)
    assert np.allclose(obs, [1.0, 0.0, 1.0, 0.0, np.cos(0.1), np.sin(0.1), np.cos(0.2), np.sin(0.2)], atol=1e-6)
    env = gym.make("NTrailer-v0", n_trailers=2)
    obs, _ = env.reset(options={"state": [0, 0, 0.1, 0.0, 0.2, 0.5], "goal": [0.0] * 6})
    assert obs.shape == (16,)
    assert np.allclose(obs[10:], [np.cos(0.1), np.sin(0.1), np.cos(0.2), np.sin(0.2), np.cos(0.3), np.sin(0.3)], atol=1e-6)


def test_rolling_disk_observation_and_success():
    env = gym.make("RollingDisk-v0")
    goal = np.array([1.0, 1.0, np.pi / 2, 0.5])
    obs, info = env.reset(options={"state": [1.0, 1.3, np.pi / 2, 0.8], "goal": goal})
    assert np.allclose(obs, [0.3, 0.0, 1.0, 0.0, np.cos(0.3), np.sin(0.3)], atol=1e-6)
    env.reset(options={"state": [1.01, 1.0, np.pi / 2, 0.55], "goal": goal})
    _, _, term, _, info = env.step(np.zeros(2, dtype=np.float32))
    assert term and info["is_success"]


# ---------------------------------------------------------------------------------------------
# PPR: reconfiguration task and the holonomic invariant
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("inverse", ["pseudoinverse", "holonomic"])
def test_ppr_reconfiguration_goal_keeps_the_end_effector(inverse):
    env = gym.make("PPR-v0", inverse=inverse, l=0.8)
    sysm = env.unwrapped.system
    for seed in range(30):
        env.reset(seed=seed)
        q0, qf = env.unwrapped.state, env.unwrapped.goal
        # k(q) = (q1 + l c3, q2 + l s3), written out here independently of `end_effector`
        k0 = np.array([q0[0] + 0.8 * np.cos(q0[2]), q0[1] + 0.8 * np.sin(q0[2])])
        kf = np.array([qf[0] + 0.8 * np.cos(qf[2]), qf[1] + 0.8 * np.sin(qf[2])])
        assert np.allclose(k0, kf, atol=1e-12)  # (7.48)
        gamma = abs(float(np.angle(np.exp(1j * (qf[2] - q0[2])))))
        assert math.pi / 6 - 1e-12 <= gamma <= math.pi / 2 + 1e-12
    # a given start gets a goal derived from it
    env.reset(seed=3, options={"state": [0.5, -0.2, 1.0]})
    qf = env.unwrapped.goal
    assert np.allclose(sysm.end_effector(qf), sysm.end_effector(np.array([0.5, -0.2, 1.0])), atol=1e-12) and abs(qf[2] - 1.0) > 0.5
    # a fixed goal gets starts derived from it
    env = gym.make("PPR-v0", inverse=inverse, goal=(0.2, 0.3, 0.4), l=0.8)
    env.reset(seed=1)
    assert np.allclose(env.unwrapped.goal, [0.2, 0.3, 0.4])
    assert np.allclose(sysm.end_effector(env.unwrapped.state), sysm.end_effector(np.array([0.2, 0.3, 0.4])), atol=1e-12)


def _delta_from_corrected_7_50(q03: float, q3T: float) -> float:
    """Smallest-|Delta| root of the (corrected) closed form for l = w = 1 (alpha = 1/2).

    Each side of the square integrates dq3/dp = -alpha sin q3 (x sides) or alpha cos q3 (y
    sides), i.e. tan(q3/2) scales by exp(-+alpha Delta) and tan(q3/2 + pi/4) by exp(+-alpha Delta).
    Composing the four sides gives, with x = exp(Delta/2), t0 = tan(q03/2):
    tan(q3(T)/2 + pi/4) = ((x + 1/x) + (1 + 2/x - 1/x^2) t0) / ((1 + 2x - x^2) - (x + 1/x) t0).
    """
    t0 = math.tan(q03 / 2)
    c = math.tan(q3T / 2 + math.pi / 4)
    # multiply through by x^2: (x^3 + x) + (x^2 + 2x - 1) t0 = c (x^2 + 2x^3 - x^4 - (x^3 + x) t0)
    # times x^2: (x^3 + x) + (x^2 + 2x - 1) t0 = c ((x^2 + 2x^3 - x^4) - (x^3 + x) t0), i.e.
    # c x^4 + (1 - 2c + c t0) x^3 + (t0 - c) x^2 + (1 + 2 t0 + c t0) x - t0 = 0 (x = e^(Delta/2))
    coeffs = [c, 1.0 - 2.0 * c + c * t0, t0 - c, 1.0 + 2.0 * t0 + c * t0, -t0]
    roots = [r.real for r in np.roots(coeffs) if abs(r.imag) < 1e-9 and r.real > 0]
    deltas = [2 * math.log(r) for r in roots]
    return min(deltas, key=abs)


def test_ppr_chapter_square_path_reaches_the_reconfiguration():
    """Section 7.8.2: q0 = (1, 1, pi/3), qf = (2, 1, 2pi/3), T = 4 s, square of side Delta.

    Delta from the corrected (7.50) is 1.5776 (the chapter prints 1.578); driving the env
    open loop along that square ends at q_f (success) with the end effector back at k(q_0)."""
    q0, qf, T = np.array([1.0, 1.0, math.pi / 3]), np.array([2.0, 1.0, 2 * math.pi / 3]), 4.0
    delta = _delta_from_corrected_7_50(q0[2], qf[2])
    assert delta == pytest.approx(1.578, abs=5e-4)
    env = gym.make("PPR-v0", terminate_on_success=False)
    env.reset(options={"state": q0, "goal": qf})
    v = 4 * delta / T
    steps = int(round(T / env.unwrapped.dt))
    for k in range(steps):
        side = k * 4 // steps
        u = [(v, 0.0), (0.0, v), (-v, 0.0), (0.0, -v)][side]
        _, _, _, _, info = env.step(np.array(u, dtype=np.float32))
    sysm = env.unwrapped.system
    assert info["is_success"]
    assert np.allclose(env.unwrapped.state, qf, atol=2e-6)  # float32 actions
    assert np.allclose(sysm.end_effector(env.unwrapped.state), [1.5, 1 + math.sqrt(3) / 2], atol=2e-6)


def test_holonomic_ppr_preserves_h_along_trajectories():
    env = gym.make("PPR-v0", inverse="holonomic", terminate_on_success=False, l=0.7, w=1.2)
    env.reset(seed=0)
    env.action_space.seed(0)
    q = env.unwrapped.state.copy()
    h0 = q[0] + q[1] - 1.2 * q[2] + 0.7 * (np.sin(q[2]) + np.cos(q[2]))
    unwrapped_q3 = q[2]
    drift = 0.0
    for _ in range(200):
        a = env.action_space.sample()
        prev = env.unwrapped.state.copy()
        _, _, term, _, _ = env.step(a)
        q = env.unwrapped.state
        unwrapped_q3 += float(np.angle(np.exp(1j * (q[2] - prev[2]))))
        h = q[0] + q[1] - 1.2 * unwrapped_q3 + 0.7 * (np.sin(q[2]) + np.cos(q[2]))
        drift = max(drift, abs(h - h0))
        if term:
            break
    assert drift < 1e-9, drift
    # under the pseudoinverse (7.37) h is not conserved (nonholonomic: no such invariant)
    env = gym.make("PPR-v0", terminate_on_success=False)
    env.reset(seed=0, options={"state": [0.0, 0.0, 0.3]})
    h_start = PPR().holonomic_h(env.unwrapped.state)
    for k in range(40):
        env.step(np.array([1.0, 0.0] if k < 20 else [0.0, 1.0], dtype=np.float32))
    assert abs(PPR().holonomic_h(env.unwrapped.state) - h_start) > 1e-2


def test_holonomic_ppr_cannot_reach_the_reconfiguration_goal():
    """h(q_f) - h(q_0) = -w gamma: the goal lies on another leaf of h."""
    env = gym.make("PPR-v0", inverse="holonomic")
    sysm = env.unwrapped.system
    for seed in range(10):
        env.reset(seed=seed)
        q0, qf = env.unwrapped.state, env.unwrapped.goal
        gamma = float(np.angle(np.exp(1j * (qf[2] - q0[2]))))
        dh = sysm.holonomic_h(np.array([qf[0], qf[1], q0[2] + gamma])) - sysm.holonomic_h(q0)
        assert dh == pytest.approx(-sysm.params.w * gamma, abs=1e-12)


def test_holonomic_ppr_observation_has_absolute_angle():
    env = gym.make("PPR-v0", inverse="holonomic")
    obs, _ = env.reset(options={"state": [0.1, 0.2, 0.3], "goal": [0.0, 0.0, 0.0]})
    assert obs.shape == (6,)
    assert np.allclose(obs, [0.1, 0.2, np.cos(0.3), np.sin(0.3), np.cos(0.3), np.sin(0.3)], atol=1e-6)
