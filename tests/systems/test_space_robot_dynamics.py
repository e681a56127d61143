"""The n-body space robot at the torque level (section 7.7) and its pymunk twin.

References, each independent of the fast kernel `SpaceRobotDynamics.xdot`:
* the reduced model in the chapter's form (M, m(phi, v) by sympy from the geometric B);
* the Euler-Lagrange equations in the absolute angles theta, derived by sympy from the
  kinetic energy of the geometric chain, integrated with solve_ivp (nothing reduced, the
  zero angular momentum not imposed);
* energy balance: the work of the torques equals the change of kinetic energy;
* pymunk rigid bodies with pivot joints and equal-and-opposite joint torques.
Measured figures: docs/space_robot_validation.md.
"""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp
from scipy.integrate import solve_ivp

from nonholonomic_envs.physics.validation import cross_validate, simulate_pymunk, simulate_reduced, torque_sequence
from nonholonomic_envs.systems.space_robot_dynamics import SpaceRobotDynamics

#: pymunk (substep 1e-3 s) vs the Lagrangian model, max over 5 s of |theta_1| and |phi_i|
#: differences [rad]; measured 2.6e-4 .. 3.7e-4 rad for n = 2, 3, 4 (first order in the substep).
TWIN_ANGLE_TOL = 1e-3
#: drift of pymunk's total angular momentum over 5 s [kg m^2/s]; measured <= 3.9e-6 (n = 3,
#: against a momentum scale sum_i |J_i w_i| + |m_i r_i x rdot_i| of ~1.7).
TWIN_MOMENTUM_TOL = 2e-5


@pytest.mark.parametrize("n", [2, 3])
def test_kernel_matches_chapter_reduced_model(n):
    """vdot = M^{-1} (tau - m(phi, v)), M = G^T B G, m = Mdot v - 1/2 d/dphi (v^T M v)."""
    dyn = SpaceRobotDynamics(n_bodies=n)
    sym = dyn.symbolic
    f = sp.lambdify([sym.q, sym.v, sym.tau], sym.vdot, modules="numpy", cse=True)
    rng = np.random.default_rng(n)
    for _ in range(6):
        q = rng.uniform(-np.pi, np.pi, n)
        v, tau = rng.normal(size=n - 1), rng.normal(size=n - 1)
        ref = np.asarray(f(tuple(q), tuple(v), tuple(tau)), dtype=float).ravel()
        got = dyn.xdot(dyn.join(q, v), tau)
        assert np.allclose(got[n:], ref, rtol=1e-10, atol=1e-12)
        assert np.allclose(got[:n], dyn.chain.qdot(q, v), rtol=1e-14)


@pytest.mark.parametrize("n", [2, 3])
def test_velocity_terms_match_euler_lagrange(n):
    """n_k = sum_h H_kh sin(theta_k - theta_h) thetadot_h^2 equals sympy's Bdot thetadot - 1/2 d/dtheta(...)."""
    dyn = SpaceRobotDynamics(n_bodies=n)
    theta, thetadot, B, n_vec = dyn.symbolic_lagrangian
    nf = sp.lambdify([theta, thetadot], n_vec, modules="numpy")
    Bf = sp.lambdify([theta], B, modules="numpy")
    rng = np.random.default_rng(0)
    for _ in range(5):
        th, thd = rng.uniform(-np.pi, np.pi, n), rng.normal(size=n)
        assert np.allclose(dyn.velocity_terms(th, thd), np.asarray(nf(tuple(th), tuple(thd)), float).ravel(), atol=1e-12)
        assert np.allclose(dyn.chain.inertia_matrix(th), np.asarray(Bf(tuple(th)), float), atol=1e-12)


@pytest.mark.parametrize("n", [2, 3, 4])
def test_reduced_inertia_is_GtBG_not_PBPt(n):
    """Erratum (section 7.7): M(phi) = P B P^T as printed is not the reduced inertia; the
    kinetic energy is 1/2 v^T (G^T B G) v, and G^T B G = (P B^{-1} P^T)^{-1}."""
    dyn = SpaceRobotDynamics(n_bodies=n)
    rng = np.random.default_rng(n)
    for _ in range(5):
        q = rng.uniform(-np.pi, np.pi, n)
        v = rng.normal(size=n - 1)
        B = dyn.chain.inertia_matrix(dyn.chain.theta(q))
        P = dyn.chain.P
        M = dyn.M(q)
        assert 0.5 * v @ M @ v == pytest.approx(float(dyn.kinetic_energy(dyn.join(q, v))), rel=1e-12)
        assert np.allclose(M, np.linalg.inv(P @ np.linalg.inv(B) @ P.T), rtol=1e-10)
        assert not np.allclose(P @ B @ P.T, M, rtol=1e-2)


def test_energy_balance_of_reduced_model():
    """Work of the torques = change of kinetic energy, along the reduced model (n = 3, 4)."""
    for n in (3, 4):
        dyn = SpaceRobotDynamics(n_bodies=n)
        taus = torque_sequence(n, 100, seed=n)
        x = dyn.join(np.random.default_rng(n).uniform(-1, 1, n))
        y = np.concatenate([x, [0.0]])
        T0 = float(dyn.kinetic_energy(x))
        worst = Tmax = 0.0
        for tau in taus:
            y = solve_ivp(lambda t, z: np.concatenate([dyn.xdot(z[:-1], tau), [dyn.power(z[:-1], tau)]]), (0, 0.05), y,
                          rtol=1e-11, atol=1e-12, method="DOP853").y[:, -1]
            T = float(dyn.kinetic_energy(y[:-1]))
            worst, Tmax = max(worst, abs(T - T0 - y[-1])), max(Tmax, T)
        assert Tmax > 0.1  # the torques did work
        assert worst < 1e-9
        assert abs(float(dyn.angular_momentum(y[:-1]))) < 1e-12


def test_reduced_and_theta_forms_agree_and_conserve_momentum_and_energy():
    """The theta-form Euler-Lagrange solution (sympy, no reduction) keeps 1^T B thetadot = 0,
    balances energy, and matches the reduced model; pymunk matches both (n = 3, 5 s)."""
    r = cross_validate(3)
    assert r.reduced_vs_theta < 1e-8
    assert r.theta_momentum < 1e-9 * r.momentum_scale
    assert r.energy_residual < 1e-9
    assert r.max_kinetic_energy > 0.1
    assert r.theta1_diff < TWIN_ANGLE_TOL and r.phi_diff < TWIN_ANGLE_TOL
    assert r.momentum_drift < TWIN_MOMENTUM_TOL


@pytest.mark.parametrize("n", [2, 4])
def test_pymunk_twin_matches_lagrangian_model(n):
    r = cross_validate(n, theta_form=False)
    assert r.theta1_diff < TWIN_ANGLE_TOL and r.phi_diff < TWIN_ANGLE_TOL, r
    assert r.momentum_drift < TWIN_MOMENTUM_TOL, r


def test_pymunk_twin_difference_is_first_order_in_substep():
    dyn = SpaceRobotDynamics(n_bodies=3)
    taus = torque_sequence(3, 100, seed=5)
    x0 = dyn.join(np.array([0.4, -0.7, 0.9]))
    ref = simulate_reduced(dyn, x0, taus, 0.05)
    e = []
    for h in (1e-3, 5e-4):
        xp, L = simulate_pymunk(dyn, x0, taus, 0.05, substep=h)
        e.append(np.max(np.abs(xp[:, :3] - ref[:, :3])))
    assert e[0] < TWIN_ANGLE_TOL
    assert 1.7 < e[0] / e[1] < 2.3, e
    assert np.max(np.abs(ref[:, 0] - ref[0, 0])) > 0.05  # theta_1 moved


def test_torques_are_internal():
    """Joint torques never change the pymunk chain's linear momentum or move its CoM."""
    dyn = SpaceRobotDynamics(n_bodies=4)
    from nonholonomic_envs.physics import PymunkSpaceRobot

    pm = PymunkSpaceRobot(dyn.chain, np.array([0.1, 0.5, -0.5, 1.0]))
    for tau in torque_sequence(4, 20, seed=1):
        pm.step_torque(tau, 0.05)
    m = dyn.chain.masses
    com = sum(mi * np.array(tuple(b.position)) for mi, b in zip(m, pm.bodies)) / m.sum()
    assert np.allclose(pm.linear_momentum(), 0.0, atol=1e-10)
    assert np.allclose(com, 0.0, atol=1e-10)
    assert pm.kinetic_energy() > 0.01


# ----- the plant's flow and the computed torque ------------------------------------------------
def _plant(n):
    from nonholonomic_envs.systems.space_robot import SpaceRobot
    from nonholonomic_envs.systems.space_robot_dynamics import SpaceRobotDynamic

    return SpaceRobotDynamic(system=SpaceRobot(n_bodies=n))


def _random_states(plant, rng, batch):
    nb = plant.n_bodies
    q = rng.uniform(-np.pi, np.pi, batch + (nb,))
    return np.concatenate([q, rng.normal(scale=1.5, size=batch + (nb - 1,))], axis=-1), rng.normal(scale=2.0, size=batch + (nb - 1,))


@pytest.mark.parametrize("n", [2, 3, pytest.param(4, marks=pytest.mark.slow)])
def test_flow_integrates_the_sympy_model(n):
    """`flow` (RK4 of the numpy kernel `SpaceRobotDynamics.xdot`) against solve_ivp of the
    chapter-form sympy reduction f + g tau at tight tolerance, to the RK4 error. (n = 4: the
    sympy reduction takes ~15 s, so slow.)"""
    plant = _plant(n)
    rng = np.random.default_rng(10 + n)
    x, tau = _random_states(plant, rng, (3,))
    got = plant.flow(x, tau, 0.05)
    assert got.shape == x.shape
    for i in range(3):
        ivp = solve_ivp(lambda t, y: plant.f_reference(y) + plant.G_reference(y) @ tau[i], (0, 0.05), x[i], rtol=1e-12, atol=1e-13, method="DOP853")
        np.testing.assert_allclose(got[i], ivp.y[:, -1], rtol=0, atol=1e-8)
        np.testing.assert_allclose(plant.flow(x[i], tau[i], 0.05), got[i], rtol=1e-14, atol=1e-14)


@pytest.mark.parametrize("n", [2, 3, pytest.param(4, marks=pytest.mark.slow)])
def test_computed_torque_matches_the_sympy_model(n):
    """tau = M a + m(phi, v) (7.42) against the chapter-form sympy M and m; and the reduced
    model under that torque has vdot = a."""
    plant = _plant(n)
    sym = plant.dynamics.symbolic
    Mf = sp.lambdify([sym.q], sym.M, modules="numpy", cse=True)
    mf = sp.lambdify([sym.q, sym.v], sym.m_vec, modules="numpy", cse=True)
    rng = np.random.default_rng(20 + n)
    for batch in [(), (5,), (2, 2)]:
        x, a = _random_states(plant, rng, batch)
        got = plant.computed_torque(x, a)
        assert got.shape == batch + (n - 1,)
        nb = plant.n_bodies
        vdot = plant.dynamics.xdot(x, got)[..., nb:]
        np.testing.assert_allclose(vdot, a, rtol=1e-10, atol=1e-10)
        for xi, ai, ti in zip(x.reshape(-1, plant.n), a.reshape(-1, n - 1), got.reshape(-1, n - 1)):
            q, v = tuple(xi[:nb]), tuple(xi[nb:])
            ref = np.asarray(Mf(q), dtype=float) @ ai + np.asarray(mf(q, v), dtype=float).ravel()
            np.testing.assert_allclose(ti, ref, rtol=1e-10, atol=1e-10)
