"""PlateBall-v0: the plate-ball system (a ball rolling without slipping or spinning on a plane).

Every check compares the package's G(q), flows and chart against something derived here
independently: the rotation matrix R(psi, theta, phi) differentiated in sympy, scipy's
`Rotation` for the Z-Y-X angles, and solve_ivp of the rotation ODE Rdot = omega^ R on SO(3).
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import sympy as sp
from scipy.integrate import solve_ivp
from scipy.spatial.transform import Rotation
from scipy.stats import kstest

import nonholonomic_envs  # noqa: F401
from nonholonomic_envs.systems import PlateBall
from nonholonomic_envs.systems.base import wrap_angle
from nonholonomic_envs.systems.plate_ball import euler_to_rotation, rotation_to_euler

RNG = np.random.default_rng(20260)


def _hat(w):
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def _omega(u):
    """World angular velocity of the rolling rates, as the module docstring defines them."""
    return np.array([-u[1], u[0], 0.0])


def _ball_rhs(r, u_of_t):
    """(p, R) on R^2 x SO(3): pdot = omega x (r e_z) (no slip), Rdot = omega^ R, omega_z = 0."""

    def rhs(t, y):
        w = _omega(u_of_t(t))
        R = y[2:].reshape(3, 3)
        pdot = np.cross(w, [0.0, 0.0, r])[:2]
        return np.concatenate([pdot, (_hat(w) @ R).ravel()])

    return rhs


def _angles_from_scipy(R):
    """(psi, theta, phi) with R = Rz(psi) Ry(theta) Rx(phi): scipy's intrinsic 'ZYX'."""
    return Rotation.from_matrix(R).as_euler("ZYX")


def _canonical_q(size):
    q = RNG.uniform([-2, -2, -np.pi, -1.3, -np.pi], [2, 2, np.pi, 1.3, np.pi], (size, 5))
    return q


# ----- G(q) against a second derivation -------------------------------------------------------------
def test_G_gives_the_rolling_angular_velocity_and_no_slip_symbolically():
    """Rdot R^T along each column g_j of the sympy G is omega^ with omega = (-u2, u1, 0)
    (horizontal: no spin), and the material contact point is at rest (no slip)."""
    s = PlateBall(r=0.3)
    sym = s.symbolic()
    x, y, ps, th, ph = sym.q
    r = sp.Rational(3, 10)

    def Rz(a):
        return sp.Matrix([[sp.cos(a), -sp.sin(a), 0], [sp.sin(a), sp.cos(a), 0], [0, 0, 1]])

    def Ry(a):
        return sp.Matrix([[sp.cos(a), 0, sp.sin(a)], [0, 1, 0], [-sp.sin(a), 0, sp.cos(a)]])

    def Rx(a):
        return sp.Matrix([[1, 0, 0], [0, sp.cos(a), -sp.sin(a)], [0, sp.sin(a), sp.cos(a)]])

    R = Rz(ps) * Ry(th) * Rx(ph)
    for j, u in enumerate(([1, 0], [0, 1])):
        g = sym.G[:, j]
        Rdot = sum((sp.diff(R, qi) * g[i] for i, qi in enumerate(sym.q)), sp.zeros(3, 3))
        W = sp.simplify(Rdot * R.T)
        assert sp.simplify(W + W.T) == sp.zeros(3, 3)  # skew: a rotation rate
        omega = sp.Matrix([W[2, 1], W[0, 2], W[1, 0]])
        assert sp.simplify(omega - sp.Matrix([-u[1], u[0], 0])) == sp.zeros(3, 1)
        contact_velocity = sp.Matrix([g[0], g[1], 0]) + omega.cross(sp.Matrix([0, 0, -r]))
        assert sp.simplify(contact_velocity) == sp.zeros(3, 1)


def test_chart_functions_match_scipy_rotation():
    q = _canonical_q(200)
    R = euler_to_rotation(q[:, 2:])
    assert np.allclose(R, Rotation.from_euler("ZYX", q[:, 2:]).as_matrix(), rtol=0, atol=1e-15)
    assert np.allclose(rotation_to_euler(R), q[:, 2:], rtol=0, atol=1e-13)
    # the other sheet (psi + pi, pi - theta, phi + pi) is the same rotation
    other = q[:, 2:] + np.array([np.pi, 0.0, np.pi])
    other[:, 1] = np.pi - q[:, 3]
    assert np.allclose(euler_to_rotation(other), R, rtol=0, atol=1e-15)


def test_chart_ODE_against_the_rotation_ODE_with_time_varying_inputs():
    """qdot = G(q) u(t) (the lambdified sympy G) and Rdot = omega(t)^ R, both by solve_ivp at
    rtol 1e-10, agree after the chart conversion by scipy (no code of the package in the
    reference)."""
    s = PlateBall(r=0.4)

    def u_of_t(t):
        return np.array([1.3 * np.cos(2.0 * t) + 0.2, 0.9 * np.sin(3.0 * t) - 0.4])

    compared = 0
    for q0 in _canonical_q(6):
        T = 2.0
        chart = solve_ivp(lambda t, q: s.G_reference(q) @ u_of_t(t), (0, T), q0, rtol=1e-10, atol=1e-12, method="DOP853")
        y0 = np.concatenate([q0[:2], Rotation.from_euler("ZYX", q0[2:]).as_matrix().ravel()])
        ball = solve_ivp(_ball_rhs(0.4, u_of_t), (0, T), y0, rtol=1e-10, atol=1e-12, method="DOP853")
        qT = chart.y[:, -1]
        if abs(np.cos(qT[3])) < 0.05:  # rare: too close to gimbal lock to compare angles
            continue
        assert np.allclose(qT[:2], ball.y[:2, -1], rtol=0, atol=1e-8)
        d = wrap_angle(qT[2:] - _angles_from_scipy(ball.y[2:, -1].reshape(3, 3)))
        assert np.max(np.abs(d)) < 1e-9, d  # measured <= 4e-11
        compared += 1
    assert compared >= 4


# ----- the env's step -------------------------------------------------------------------------------
@pytest.mark.parametrize("dt", [0.05, 0.7])
def test_env_steps_match_solve_ivp(dt):
    """Env steps (the exact flow) against solve_ivp of the sympy G, period by period; the flow is
    exact, so long periods are as accurate as short ones."""
    env = gym.make("PlateBall-v0", dt=dt, terminate_on_success=False, state_bound=50.0)
    u = env.unwrapped
    env.reset(seed=1)
    q = u.state.copy()
    for _ in range(15):
        a = RNG.uniform(env.action_space.low, env.action_space.high).astype(np.float32)
        env.step(a)
        ref = solve_ivp(lambda t, x: u.system.G_reference(x) @ a.astype(float), (0, dt), q, rtol=1e-12, atol=1e-12, method="DOP853").y[:, -1]
        d = u.state - ref
        d[2:] = wrap_angle(d[2:])
        assert np.max(np.abs(d)) < 1e-10, d  # measured <= 4e-12
        q = u.state.copy()


def test_flow_equals_the_rotation_about_a_fixed_axis():
    """Under a held input the ball rolls along a line about the fixed axis omega: compare with
    scipy's rotation vector (exp of dt omega^) and p + r dt u."""
    s = PlateBall(r=0.25)
    for q0 in _canonical_q(20):
        u = RNG.uniform(-8, 8, 2)
        dt = RNG.uniform(0.01, 2.0)
        R = Rotation.from_rotvec(dt * _omega(u)).as_matrix() @ Rotation.from_euler("ZYX", q0[2:]).as_matrix()
        q1 = s.step(q0, u, dt)
        assert np.allclose(q1[:2], q0[:2] + 0.25 * dt * u, rtol=0, atol=1e-14)
        assert np.allclose(euler_to_rotation(q1[2:]), R, rtol=0, atol=1e-13)


def test_order2_plant_against_the_rotation_ODE_near_gimbal_lock():
    """The Magnus flow of PlateBall-v0(order=2) against solve_ivp on SO(3) with v(t) = v0 + a t,
    compared as rotations, including within 1e-3 of gimbal lock (where the chart fields are
    1e3 times larger)."""
    env = gym.make("PlateBall-v0", order=2)
    plant = env.unwrapped.plant
    dt = env.unwrapped.dt
    for cos_theta in (0.9, 0.3, 1e-3):
        q0 = np.array([0.3, -0.2, RNG.uniform(-np.pi, np.pi), np.arccos(cos_theta), RNG.uniform(-np.pi, np.pi)])
        v0, a = RNG.uniform(-8, 8, 2), RNG.uniform(-16, 16, 2)
        x1 = plant.step(np.concatenate([q0, v0]), a, dt)
        y0 = np.concatenate([q0[:2], Rotation.from_euler("ZYX", q0[2:]).as_matrix().ravel()])
        ref = solve_ivp(_ball_rhs(0.25, lambda t: v0 + a * t), (0, dt), y0, rtol=1e-12, atol=1e-13, method="DOP853").y[:, -1]
        assert np.allclose(x1[:2], ref[:2], rtol=0, atol=1e-12)
        # the fourth-order Magnus truncation at |v| <= 8 rad/s, |a| <= 16 rad/s^2: measured <= 8e-9
        assert np.max(np.abs(euler_to_rotation(x1[2:5]) - ref[2:].reshape(3, 3))) < 3e-8
        assert np.allclose(x1[5:], v0 + a * dt, rtol=0, atol=1e-14)


@pytest.mark.parametrize("dt", [0.05, 0.7])
def test_compiled_step_against_the_rotation_ODE_on_both_sheets(dt):
    """The compiled step (one row of `transition`) against solve_ivp of Rdot = omega^ R on SO(3),
    compared as rotations: from canonical starts, within 1e-3 of gimbal lock, and from the
    second reading (psi + pi, pi - theta, phi + pi) of the same starts, which the step keeps."""
    env = gym.make("PlateBall-v0", dt=dt, r=0.4, state_bound=50.0).unwrapped
    assert env.kernel_unavailable is None
    goal = np.zeros((1, 5))
    for k, q0 in enumerate(_canonical_q(12)):
        if k % 3 == 0:
            q0[3] = np.sign(q0[3]) * np.arccos(1e-3)
        u = RNG.uniform(-8, 8, 2)
        R0 = Rotation.from_euler("ZYX", q0[2:]).as_matrix()
        y0 = np.concatenate([q0[:2], R0.ravel()])
        ref = solve_ivp(_ball_rhs(0.4, lambda t: u), (0, dt), y0, rtol=1e-12, atol=1e-13, method="DOP853").y[:, -1]
        other = np.concatenate([q0[:2], wrap_angle(q0[2:] + np.pi * np.array([1.0, 0.0, 1.0]))])
        other[3] = wrap_angle(np.pi - q0[3])
        assert np.allclose(euler_to_rotation(other[2:]), R0, atol=1e-15)
        for start, sheet in ((q0, 1.0), (other, -1.0)):
            tr = env.transition(start[None], goal, np.zeros(1), u[None])
            q1 = tr.state[0]
            assert np.allclose(q1[:2], ref[:2], rtol=0, atol=1e-13)
            # solve_ivp's own error over turns of up to 5.6 rad: measured <= 8e-13 (5e-14 at dt = 0.05)
            assert np.max(np.abs(euler_to_rotation(q1[2:]) - ref[2:].reshape(3, 3))) < 3e-12
            assert np.sign(np.cos(q1[3])) == sheet and bool(tr.singular[0]) is (sheet < 0)


def test_compiled_step_takes_the_radius_as_data():
    """Two radii share one generated kernel; each step moves the contact point by r dt u."""
    a = gym.make("PlateBall-v0", r=0.25).unwrapped
    b = gym.make("PlateBall-v0", r=0.6).unwrapped
    assert a.step_kernel().module is b.step_kernel().module
    q0, u = np.array([[0.1, -0.2, 0.3, 0.4, 0.5]]), np.array([[2.0, -1.0]])
    for env, r in ((a, 0.25), (b, 0.6)):
        x = env.transition(q0, np.zeros((1, 5)), np.zeros(1), u).state[0]
        assert np.allclose(x[:2], q0[0, :2] + r * env.dt * u[0], rtol=0, atol=1e-15)


def test_order2_plant_runs_the_numpy_methods():
    """Its Magnus step on SO(3) is not the RK4 the kernel would generate: declared, not silent."""
    env = gym.make("PlateBall-v0", order=2).unwrapped
    assert env.step_kernel() is None and env.kernel_unavailable == "PlateBallSecondOrder declares compiled = False"


# ----- constraints along trajectories -----------------------------------------------------------
def _derivative(f, t, h=1e-4):
    """d/dt f at t by the fourth-order central difference (error O(h^4))."""
    return (-f(t + 2 * h) + 8 * f(t + h) - 8 * f(t - h) + f(t - 2 * h)) / (12 * h)


def test_constraint_residual_along_flow_trajectories():
    """A(q)^T qdot = 0 along the flows (order 1 and the order-2 plant), with qdot taken by
    differencing the trajectory itself, not from G."""
    s = PlateBall()
    for q0 in _canonical_q(10):
        u = RNG.uniform(-8, 8, 2)
        for t in (0.1, 0.4, 1.3):
            qdot = _derivative(lambda tt: s.flow(q0, u, tt), t)
            # the flow is exact: what remains is the differencing error (measured <= 3e-11)
            assert s.constraint_residual(s.flow(q0, u, t), qdot) < 1e-9
    # the order-2 plant's orientation is a fourth-order Magnus approximation, not exact: over
    # one period (dt = 0.05 s, 4 substeps) the residual is its truncation error, measured
    # <= 2e-7 at these speeds (|v| <= 4 rad/s, |a| <= 16 rad/s^2)
    env = gym.make("PlateBall-v0", order=2)
    plant = env.unwrapped.plant
    for q0 in _canonical_q(10):
        x0 = np.concatenate([q0, RNG.uniform(-4, 4, 2)])
        a = RNG.uniform(-16, 16, 2)
        for t in (0.02, 0.05):
            xdot = _derivative(lambda tt: plant.flow(x0, a, tt), t)
            assert plant.constraint_residual(plant.flow(x0, a, t), xdot) < 1e-5


# ----- goal frame, singular set, start distribution, parameters --------------------------------
def test_goal_frame_error_obeys_the_same_kinematics():
    s = PlateBall()
    for q, g in zip(_canonical_q(10), _canonical_q(10)):
        u = RNG.uniform(-3, 3, 2)
        lhs = s.relative(s.flow(q, u, 0.3), g)
        rhs = s.flow(s.relative(q, g), u, 0.3)
        d = lhs - rhs
        d[2:] = wrap_angle(d[2:])
        assert np.max(np.abs(d)) < 1e-12
        back = s.compose(g, s.relative(q, g)) - q
        back[2:] = wrap_angle(back[2:])
        assert np.max(np.abs(back)) < 1e-12
        assert np.max(np.abs(s.relative(g, g))) < 1e-15
        # the rotation part is R R_g^T, by scipy
        Re = Rotation.from_euler("ZYX", q[2:]) * Rotation.from_euler("ZYX", g[2:]).inv()
        assert np.allclose(euler_to_rotation(s.relative(q, g)[2:]), Re.as_matrix(), atol=1e-14)


def test_singular_set_is_the_gimbal_lock():
    s = PlateBall()
    q = np.zeros(5)
    for th, flagged in ((0.0, False), (np.pi / 2 - 1e-9, False), (np.pi / 2, True), (-np.pi / 2, True), (2.0, True), (-3.0, True)):
        q[3] = th
        assert bool(s.singular(q)) is flagged
    # |G| grows as 1/cos(theta) towards the lock
    for c in (1e-2, 1e-4):
        q[3] = np.arccos(c)
        assert np.max(np.abs(s.G(q))) == pytest.approx(1.0 / c, rel=1e-6)
    with pytest.raises(ValueError, match="gimbal_lock"):
        gym.make("PlateBall-v0").reset(options={"state": [0.0, 0.0, 0.0, np.pi / 2, 0.0]})
    # a state planted on the other sheet stays there (the flow keeps the sheet) and is flagged
    env = gym.make("PlateBall-v0")
    env.reset(seed=0)
    env.unwrapped.state = np.array([0.5, 0.5, 0.2, 2.0, -0.4])
    obs, reward, terminated, truncated, info = env.step(np.array([1.0, -2.0], dtype=np.float32))
    assert terminated and info["gimbal_lock"] and np.all(np.isfinite(obs))


@pytest.mark.parametrize("which", ["start", "goal"])
def test_default_start_and_goal_orientations_are_uniform_on_SO3(which):
    """The start sampler's orientations (and the random goals of the goal-conditioned mode) are
    Haar distributed: each entry of a uniformly random rotation matrix is uniform on [-1, 1]
    (its columns are uniform on the sphere)."""
    env = gym.make("PlateBall-v0", goal_conditioned=which == "goal")
    task = env.unwrapped.task
    rng = np.random.default_rng(7)
    draw = (lambda: task.sample_start(rng, task.goal)) if which == "start" else (lambda: task.sample_goal(rng))
    q = np.array([draw() for _ in range(4000)])
    assert not np.any(env.unwrapped.system.singular(q))
    R = euler_to_rotation(q[:, 2:])
    for i, j in ((0, 0), (2, 2), (1, 2), (2, 0)):
        assert kstest(R[:, i, j], "uniform", args=(-1.0, 2.0)).pvalue > 1e-3, (i, j)


@pytest.mark.parametrize("kw, name", [({"r": 0.0}, "r"), ({"r": -0.1}, "r"), ({"r": float("nan")}, "r"),
                                      ({"start_low": [-2, -2, -3, -2.0, -3]}, "start_low"),
                                      ({"start_high": [2, 2, 3, 1.7, 3]}, "start_high"),
                                      ({"goal_low": [-1, -1, -3, -1.7, -3], "goal_high": [1, 1, 3, 1.0, 3]}, "goal_low")])
def test_invalid_arguments_are_named(kw, name):
    with pytest.raises(ValueError, match=name):
        gym.make("PlateBall-v0", **kw)
