"""The Lagrangian reduction of section 7.6 ((7.39)-(7.42)) in `systems.dynamics`.

References are independent of the code under test: the chapter's printed unicycle model
(section 7.7, symbolic), the unreduced constrained Euler-Lagrange DAE derived by sympy from
the Lagrangian (`dynamics_models.constrained_lagrange_rhs`), and energy computed from B(q)
directly, all integrated with solve_ivp at tight tolerance.
"""

from functools import lru_cache

import numpy as np
import pytest
import sympy as sp
from dynamics_models import constrained_lagrange_rhs, offset_unicycle, space_robot
from scipy.integrate import solve_ivp

from nonholonomic_envs.systems.dynamics import LagrangianModel, fused_lambdify, reduce, solve_small
from nonholonomic_envs.systems.second_order import SecondOrder
from nonholonomic_envs.systems.unicycle import Unicycle
from nonholonomic_envs.systems.unicycle_dynamic import UnicycleDynamics

TOL = dict(rtol=1e-11, atol=1e-12, method="DOP853")


@lru_cache(maxsize=None)
def _offset():
    model, G = offset_unicycle()
    return model, G, reduce(model, G)


@lru_cache(maxsize=None)
def _space3():
    model, G, B_th, th, P, Tm = space_robot()
    return model, G, reduce(model, G, simplify=False), B_th, th, P, Tm


def _zero(expr):
    return sp.simplify(expr) == sp.zeros(*expr.shape)


def _tau_fn(t):
    return np.array([0.8 * np.sin(1.3 * t) + 0.3, 0.4 * np.cos(2.1 * t) - 0.1])


# ----- section 7.7: the unicycle ---------------------------------------------------------------
def test_unicycle_reduction_reproduces_section_7_7_symbolically():
    x, y, th = q = sp.symbols("x y theta", real=True)
    m, J = sp.symbols("m J", positive=True)
    G = Unicycle().symbolic().G
    S = sp.Matrix([[sp.cos(th), 0], [sp.sin(th), 0], [0, 1]])
    model = LagrangianModel(q=q, B=sp.diag(m, m, J), S=S, A=sp.Matrix([sp.sin(th), -sp.cos(th), 0]), parameters=(m, J))
    red = reduce(model, G)
    # the chapter: G = S, G^T S = I_2, G^T B Gdot = 0, so vdot = M^{-1} tau with M = diag(m, J)
    assert _zero(G - S)
    assert _zero(red.GtS - sp.eye(2))
    assert _zero(red.G.T * model.B * red.Gdot_v)
    assert _zero(red.M - sp.diag(m, J))
    assert _zero(red.m)
    t1, t2 = red.tau
    v1, v2 = red.v
    assert _zero(red.vdot - sp.Matrix([t1 / m, t2 / J]))
    # the five equations of section 7.7
    f, g = red.state_space()
    xdot = f + g * sp.Matrix(red.tau)
    expected = sp.Matrix([v1 * sp.cos(th), v1 * sp.sin(th), v2, t1 / m, t2 / J])
    assert _zero(xdot - expected)
    # tau = M u gives the partially linearized model (7.43)
    a1, a2 = red.a
    assert _zero(red.computed_torque - sp.Matrix([m * a1, J * a2]))


def test_unicycle_dynamic_plant_is_built_from_the_reduction():
    plant = UnicycleDynamics(m=2.5, J=0.4)
    red = plant.reduced
    assert _zero(red.M - sp.diag(2.5, 0.4)) and _zero(red.m) and _zero(red.GtS - sp.eye(2))
    rng = np.random.default_rng(0)
    x = rng.normal(size=(7, 5))
    tau = rng.normal(size=(7, 2))
    xd = plant.qdot(x, tau)
    th, v1, v2 = x[:, 2], x[:, 3], x[:, 4]
    closed = np.stack([v1 * np.cos(th), v1 * np.sin(th), v2, tau[:, 0] / 2.5, tau[:, 1] / 0.4], axis=-1)
    assert np.allclose(xd, closed, rtol=0, atol=1e-14)


def _bracket(f, g, x):
    """The chapter's Lie bracket (section 7.3.1): [f, g] = (dg/dx) f - (df/dx) g."""
    X = sp.Matrix(x)
    return sp.simplify(g.jacobian(X) * f - f.jacobian(X) * g)


def test_partially_linearized_unicycle_brackets_section_7_7():
    sym = SecondOrder(Unicycle()).symbolic()
    x = sym.q
    th = x[2]
    f = sym.f
    g1, g2 = sym.G[:, 0], sym.G[:, 1]
    b1 = _bracket(g1, f, x)
    b2 = _bracket(g2, f, x)
    b3 = _bracket(g2, _bracket(f, b1, x), x)
    # as printed in section 7.7
    assert _zero(b1 - sp.Matrix([sp.cos(th), sp.sin(th), 0, 0, 0]))
    assert _zero(b2 - sp.Matrix([0, 0, 1, 0, 0]))
    assert _zero(b3 - sp.Matrix([-sp.sin(th), sp.cos(th), 0, 0, 0]))
    D = sp.Matrix.hstack(g1, g2, b1, b2, b3)
    assert sp.simplify(D.det()) != 0 and abs(sp.simplify(D.det())) == 1  # rank 5 at every xi
    # Sussmann's "bad" brackets of degree <= 3 (delta^0 odd, delta^1, delta^2 even):
    # f itself (degree 1) and [g_i, [g_j, f]] with i = j. [g_i, [g_i, f]] = 0 everywhere,
    # but f vanishes only at rest (v = 0): Theorem 3 applies at the equilibria only.
    for gi in (g1, g2):
        assert _zero(_bracket(gi, _bracket(gi, f, x), x))
    assert _zero(f.subs({x[3]: 0, x[4]: 0}))


# ----- the reduction against the unreduced constrained dynamics -------------------------------
def _reduced_trajectory(red, x0, tau_fn, T):
    k = red.kernels()
    return solve_ivp(lambda t, x: k.xdot(x, tau_fn(t)), (0, T), x0, dense_output=True, **TOL)


@pytest.mark.parametrize("which", ["offset_unicycle", "space_robot_3"])
def test_reduced_model_matches_constrained_euler_lagrange(which):
    if which == "offset_unicycle":
        model, G, red = _offset()
        q0, v0 = np.array([0.3, -0.2, 0.7]), np.array([0.5, -0.8])
    else:
        model, G, red = _space3()[:3]
        q0, v0 = np.array([0.2, 0.6, -0.9]), np.array([0.7, -0.4])
    k = red.kernels()
    T = 2.0
    sol_r = _reduced_trajectory(red, np.concatenate([q0, v0]), _tau_fn, T)
    rhs, multiplier, _ = constrained_lagrange_rhs(model)
    qd0 = k.G(q0) @ v0
    sol_f = solve_ivp(lambda t, y: rhs(t, y, _tau_fn), (0, T), np.concatenate([q0, qd0]), dense_output=True, **TOL)
    n = model.n
    for t in np.linspace(0, T, 9):
        xr, yf = sol_r.sol(t), sol_f.sol(t)
        assert np.allclose(xr[:n], yf[:n], rtol=0, atol=1e-8), (t, xr[:n] - yf[:n])
        assert np.allclose(k.G(xr[:n]) @ xr[n:], yf[n:], rtol=0, atol=1e-8)
    if which == "space_robot_3":
        # zero angular momentum is conserved by internal torques: the multiplier vanishes
        assert np.max(np.abs(multiplier(sol_f.sol(1.0), _tau_fn(1.0)))) < 1e-9


def test_printed_sign_of_m_in_the_reduced_model_is_wrong():
    """Section 7.6 prints vdot = M^{-1} m + M^{-1} G^T S tau; the dynamics need -M^{-1} m."""
    model, G, red = _offset()
    k = red.kernels()
    rhs, _, _ = constrained_lagrange_rhs(model)
    q0, v0 = np.array([0.3, -0.2, 0.7]), np.array([0.5, -0.8])
    tau = _tau_fn(0.0)
    y0 = np.concatenate([q0, k.G(q0) @ v0])
    qdd = rhs(0.0, y0, lambda t: tau)[3:]
    # G^T B (qddot - Gdot v) = M vdot recovers the reference vdot
    Gdot_v = np.asarray(sp.lambdify([red.q, red.v], red.Gdot_v, "numpy")(q0, v0), dtype=float).ravel()
    vdot_ref = np.linalg.solve(k.M(q0), k.G(q0).T @ k.B(q0) @ (qdd - Gdot_v))
    M, GtS, m = k.M(q0), k.GtS(q0), k.m(q0, v0)
    assert np.allclose(k.vdot(q0, v0, tau), vdot_ref, atol=1e-10)
    assert np.allclose(np.linalg.solve(M, GtS @ tau - m), vdot_ref, atol=1e-10)
    printed = np.linalg.solve(M, m + GtS @ tau)
    assert np.max(np.abs(printed - vdot_ref)) > 0.1


# ----- computed torque (7.42) -> second-order kinematic model (7.43) --------------------------
def _a_fn(t):
    return np.array([0.6 * np.cos(1.7 * t), -0.9 * np.sin(0.8 * t) + 0.2])


@pytest.mark.parametrize("which", ["offset_unicycle", "space_robot_3"])
def test_computed_torque_turns_dynamics_into_second_order_model(which):
    if which == "offset_unicycle":
        model, G, red = _offset()
        x0 = np.array([0.3, -0.2, 0.7, 0.5, -0.8])
    else:
        model, G, red = _space3()[:3]
        x0 = np.array([0.2, 0.6, -0.9, 0.7, -0.4])
    k = red.kernels()
    n = model.n
    T = 3.0
    closed = solve_ivp(lambda t, x: k.xdot(x, k.computed_torque(x[:n], x[n:], _a_fn(t))), (0, T), x0, dense_output=True, **TOL)
    Gq = k.G

    def second_order(t, x):  # (7.43): qdot = G(q) v, vdot = a  (no dynamics at all)
        return np.concatenate([Gq(x[:n]) @ x[n:], _a_fn(t)])

    ref = solve_ivp(second_order, (0, T), x0, dense_output=True, **TOL)
    for t in np.linspace(0, T, 7):
        assert np.allclose(closed.sol(t), ref.sol(t), rtol=0, atol=1e-8)
    # and the computed torque inverts the forward dynamics pointwise
    rng = np.random.default_rng(3)
    q = rng.uniform(-1, 1, (10, n))
    v = rng.uniform(-1, 1, (10, red.dof))
    a = rng.uniform(-1, 1, (10, red.dof))
    assert np.allclose(k.vdot(q, v, k.computed_torque(q, v, a)), a, atol=1e-12)


# ----- energy balance ----------------------------------------------------------------------------
@pytest.mark.parametrize("which", ["offset_unicycle", "space_robot_3", "unicycle"])
def test_work_of_generalized_forces_equals_energy_change(which):
    if which == "offset_unicycle":
        model, G, red = _offset()
        x0 = np.array([0.3, -0.2, 0.7, 0.5, -0.8])
    elif which == "space_robot_3":
        model, G, red = _space3()[:3]
        x0 = np.array([0.2, 0.6, -0.9, 0.7, -0.4])
    else:
        plant = UnicycleDynamics(m=1.7, J=0.3)
        red, model = plant.reduced, plant.reduced.lagrangian
        x0 = np.array([0.1, 0.2, -2.0, 0.4, 1.0])
    k = red.kernels()
    n = model.n
    fB = sp.lambdify([model.q], model.B, "numpy")
    fU = sp.lambdify([model.q], model.U, "numpy")
    fS = sp.lambdify([model.q], model.S, "numpy")
    fG = sp.lambdify([model.q], red.G, "numpy")

    def energy(x):  # 1/2 qdot^T B qdot + U with qdot = G v, from B and U directly
        q = x[:n]
        qd = np.asarray(fG(q), dtype=float) @ x[n:]
        return 0.5 * qd @ np.asarray(fB(q), dtype=float) @ qd + float(fU(q))

    def aug(t, z):  # state + work W, Wdot = qdot^T S tau
        x = z[:-1]
        tau = _tau_fn(t)
        qd = np.asarray(fG(x[:n]), dtype=float) @ x[n:]
        return np.concatenate([k.xdot(x, tau), [qd @ np.asarray(fS(x[:n]), dtype=float) @ tau]])

    T = 4.0
    sol = solve_ivp(aug, (0, T), np.concatenate([x0, [0.0]]), dense_output=True, **TOL)
    E0 = energy(x0)
    for t in np.linspace(0.5, T, 8):
        z = sol.sol(t)
        assert abs(energy(z[:-1]) - E0 - z[-1]) < 1e-8, (t, energy(z[:-1]) - E0, z[-1])
    # the kernels' own energy and power agree with the direct formulas
    x = sol.sol(1.3)[:-1]
    assert np.isclose(k.kinetic_energy(x[:n], x[n:]) + k.potential(x[:n]), energy(x), atol=1e-12)


# ----- section 7.7, n-body robot: the printed reduced model --------------------------------
def test_space_robot_reduced_model_against_printed_formulas():
    model, Gq, red, B_th, th, P, Tm = _space3()
    n = len(th)
    k = red.kernels()
    fB = sp.lambdify([th], B_th, "numpy")
    rng = np.random.default_rng(7)
    Pn = np.asarray(P, dtype=float)
    ones = np.ones(n)
    Smat = np.asarray(Tm, dtype=float)[:, 1:]
    for _ in range(5):
        q = rng.uniform(-np.pi, np.pi, n)
        theta = np.asarray(Tm, dtype=float) @ q
        B = np.asarray(fB(theta), dtype=float)
        M = k.M(q)
        # thetadot_1 = -(1^T B S)/(1^T B 1) v, as printed (and as (7.33))
        assert np.allclose(k.G(q)[0], -(ones @ B @ Smat) / (ones @ B @ ones), atol=1e-12)
        # G^T S = I: the joint torques enter the reduced model directly, as printed
        assert np.allclose(k.GtS(q), np.eye(n - 1), atol=1e-12)
        # M = G^T B G is the inverse of P B^{-1} P^T, NOT the printed P B P^T
        assert np.allclose(M, np.linalg.inv(Pn @ np.linalg.inv(B) @ Pn.T), atol=1e-10)
        assert np.max(np.abs(M - Pn @ B @ Pn.T)) > 0.1
    # the printed m(phi, v) = Mdot v - 1/2 d/dphi (v^T M v) holds with the correct M
    phi = red.q[1:]
    v = sp.Matrix(red.v)
    Mdot_v = sum((red.M.diff(p) * vi for p, vi in zip(phi, red.v)), sp.zeros(n - 1, n - 1)) * v
    m_printed = Mdot_v - sp.Rational(1, 2) * sp.Matrix([(v.T * red.M * v)[0, 0]]).jacobian(sp.Matrix(phi)).T
    f_printed = fused_lambdify([m_printed], [red.q, red.v])
    for _ in range(5):
        q, vv = rng.uniform(-np.pi, np.pi, n), rng.uniform(-1, 1, n - 1)
        assert np.allclose(f_printed(q, vv)[0][:, 0], k.m(q, vv), atol=1e-10)
    # the model does not depend on theta_1 (cyclic coordinate, Chaplygin system)
    assert red.q[0] not in (red.M.free_symbols | red.m.free_symbols | red.G.free_symbols)


# ----- validation, batching --------------------------------------------------------------------------
def test_reduce_rejects_bad_input():
    x, y, th = q = sp.symbols("x y theta", real=True)
    A = sp.Matrix([sp.sin(th), -sp.cos(th), 0])
    G = sp.Matrix([[sp.cos(th), 0], [sp.sin(th), 0], [0, 1]])
    B = sp.diag(1, 1, 1)
    with pytest.raises(ValueError, match="A\\^T G"):
        reduce(LagrangianModel(q=q, B=B, S=G, A=A), sp.Matrix([[1, 0], [0, 1], [0, 0]]))
    with pytest.raises(ValueError, match="rows"):
        reduce(LagrangianModel(q=q, B=B, S=G, A=A), G[:2, :])
    with pytest.raises(ValueError, match="dimension"):
        reduce(LagrangianModel(q=q, B=B, S=G, A=A), G[:, :1])
    with pytest.raises(ValueError, match="symmetric"):
        LagrangianModel(q=q, B=sp.Matrix([[1, 1, 0], [0, 1, 0], [0, 0, 1]]), S=G, A=A)
    with pytest.raises(ValueError, match="B must be"):
        LagrangianModel(q=q, B=sp.eye(2), S=G, A=A)
    mass = sp.Symbol("mass")
    with pytest.raises(ValueError, match="mass"):
        LagrangianModel(q=q, B=mass * B, S=G, A=A)
    red = reduce(LagrangianModel(q=q, B=mass * B, S=G, A=A, parameters=(mass,)), G)
    with pytest.raises(ValueError, match="substitute"):
        red.kernels()
    # one actuator for two velocities: no computed torque (7.42)
    under = reduce(LagrangianModel(q=q, B=B, S=G[:, :1], A=A), G)
    assert not under.fully_actuated
    with pytest.raises(ValueError, match="computed-torque"):
        under.computed_torque
    assert under.kernels().vdot(np.zeros(3), np.zeros(2), np.ones(1)).shape == (2,)


def test_kernels_batched_equals_rowwise():
    model, G, red = _offset()
    k = red.kernels()
    rng = np.random.default_rng(5)
    x = rng.normal(size=(4, 3, 5))
    tau = rng.normal(size=(4, 3, 2))
    batched = k.xdot(x, tau)
    assert batched.shape == (4, 3, 5)
    rows = np.stack([np.stack([k.xdot(x[i, j], tau[i, j]) for j in range(3)]) for i in range(4)])
    assert np.allclose(batched, rows, rtol=0, atol=1e-15)
    ct = k.computed_torque(x[..., :3], x[..., 3:], tau)
    assert ct.shape == (4, 3, 2)
    assert np.allclose(ct[1, 2], k.computed_torque(x[1, 2, :3], x[1, 2, 3:], tau[1, 2]), atol=1e-15)


@pytest.mark.parametrize("k", [1, 2, 3, 4])
def test_solve_small_matches_lapack(k):
    rng = np.random.default_rng(k)
    M = rng.normal(size=(6, 5, k, k)) + 2.0 * np.eye(k)
    b = rng.normal(size=(6, 5, k))
    Bm = rng.normal(size=(6, 5, k, 3))
    assert np.allclose(solve_small(M, b), np.linalg.solve(M, b[..., None])[..., 0], rtol=1e-10, atol=1e-12)
    assert np.allclose(solve_small(M, Bm), np.linalg.solve(M, Bm), rtol=1e-10, atol=1e-12)
    assert np.allclose(solve_small(M[2, 1], b[2, 1]), solve_small(M, b)[2, 1], rtol=0, atol=1e-15)
    # a singular matrix in the batch gives non-finite entries there only (no exception)
    M[0, 0] = 0.0
    x = solve_small(M, b)
    assert not np.all(np.isfinite(x[0, 0])) and np.all(np.isfinite(x[1:]))


def test_change_of_coordinates_space_robot_theta_to_q():
    """Writing the space robot in theta (B(theta), A = B 1, S = P^T) and moving it to
    q = (theta_1, phi) gives the model built directly in q (the route for (7.31))."""
    model_q, Gq, red, B_th, th, P, Tm = _space3()
    n = len(th)
    model_th = LagrangianModel(q=th, B=B_th, S=P.T, A=B_th * sp.ones(n, 1))
    moved = model_th.in_coordinates(model_q.q, list(Tm * sp.Matrix(model_q.q)))
    rng = np.random.default_rng(11)
    parts = [(moved.B, model_q.B), (moved.S, model_q.S), (moved.A, model_q.A)]
    for a_, b_ in parts:
        fa, fb = sp.lambdify([model_q.q], a_, "numpy"), sp.lambdify([model_q.q], b_, "numpy")
        for _ in range(3):
            q = rng.uniform(-np.pi, np.pi, n)
            assert np.allclose(np.asarray(fa(q), dtype=float), np.asarray(fb(q), dtype=float), atol=1e-12)
    assert _zero(moved.S - sp.Matrix.vstack(sp.zeros(1, n - 1), sp.eye(n - 1)))
    with pytest.raises(ValueError, match="old coordinates"):
        model_th.in_coordinates(model_q.q, list(model_q.q)[:2])


def test_fused_xdot_equals_terms_and_lapack_solve():
    """`xdot` evaluates the symbolic [G v; M^{-1}(G^T S tau - m)] (sympy's inverse) as one
    expression; it equals the numeric terms with LAPACK's solve, batched and for one state."""
    model, G, red = _offset()
    k = red.kernels()
    assert k._xdot_fused is not None
    rng = np.random.default_rng(8)
    x = rng.normal(size=(7, 5))
    tau = rng.normal(size=(7, 2))
    Gq, M, GtS, mvec = k.terms(x[:, :3], x[:, 3:])
    ref = np.concatenate(
        [np.einsum("...ij,...j->...i", Gq, x[:, 3:]), np.linalg.solve(M, (np.einsum("...ij,...j->...i", GtS, tau) - mvec)[..., None])[..., 0]],
        axis=-1,
    )
    np.testing.assert_allclose(k.xdot(x, tau), ref, rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(k.xdot(x[3], tau[3]), ref[3], rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(k.xdot(x, tau[0]), k.xdot(x, np.tile(tau[0], (7, 1))), rtol=0, atol=0)


def test_dynamic_plant_qdot_is_the_reduced_model():
    """The env plant's qdot (fused) equals the kinematic G(q) v with vdot from the terms."""
    import gymnasium as gym

    from nonholonomic_envs.systems.second_order import SecondOrder

    plant = gym.make("UnicycleDynamic-v0").unwrapped.plant
    rng = np.random.default_rng(2)
    x = rng.normal(size=(9, plant.n))
    u = rng.normal(size=(9, plant.m))
    np.testing.assert_allclose(plant.qdot(x, u), SecondOrder.qdot(plant, x, u), rtol=1e-13, atol=1e-14)
