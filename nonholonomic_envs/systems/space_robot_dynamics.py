"""Dynamic model of the free-floating planar n-body space robot, chapter 7 section 7.7.

Joint torques tau (n-1) act as the generalized forces P^T tau on the absolute angles theta
(tau_i turns body i+1 by +tau_i and body i by -tau_i; P of (7.32)). With no external
force the Euler-Lagrange equations are (section 7.7)

    B(theta) thetaddot + n(theta, thetadot) = P^T tau,
    n(theta, thetadot) = Bdot thetadot - 1/2 (d/dtheta (thetadot^T B thetadot))^T,

and the zero angular momentum 1^T B thetadot = 0 (7.30) is a first integral of them (1^T P^T
= 0 and T depends on relative angles only), not an extra constraint force. With B of
(7.31), b_jh = H_jh cos(theta_j - theta_h) + J_j delta_jh, the velocity term is the
familiar centripetal one,

    n_k = sum_h H_kh sin(theta_k - theta_h) thetadot_h^2.

Reduced state x = (theta_1, phi, v) of dimension 2n - 1 with v = phidot (section 7.7):

    theta_1dot = s(phi)^T v,   phidot = v,   vdot = M(phi)^{-1} (tau - m(phi, v)),
    M(phi) = G^T B G = (P B^{-1} P^T)^{-1},   m(phi, v) = Mdot v - 1/2 d/dphi (v^T M v),

where G = [1 S] G_q(q) is the kinematic basis (7.33) written in theta (thetadot = G v).
The chapter prints M(phi) = P B(phi) P^T, which is not the reduced inertia (see
docs/errata.md, "7.7"); with M = G^T B G the printed m(phi, v) is right. The fast kernel
below evaluates vdot as P thetaddot with thetaddot = B^{-1} (P^T tau - n): for a state with
zero angular momentum the full equations and the reduced ones coincide, because the rows of
[1 G]^{-1} below the first are P (P 1 = 0, P G = I), so P B^{-1} P^T = (G^T B G)^{-1}.

The env's compiled step (`nonholonomic_envs.kernels`) integrates the chapter-form reduction
(`SpaceRobotDynamic._build_symbolic`, sympy) with RK4; the numpy kernels here are the
reference it is tested against (`transition_reference`) and the fast `qdot` of the analysis
and the agents.

`tests/systems/test_space_robot_dynamics.py` checks the kernel against (i) the reduced model in the
chapter's form (M, m by sympy from the geometric B), (ii) the Euler-Lagrange equations
derived by sympy from the kinetic energy and integrated in theta with solve_ivp,
(iii) energy balance (work of the torques = change of kinetic energy), and (iv) the
pymunk rigid-body twin (`nonholonomic_envs.physics`).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Any, Callable, ClassVar

import numpy as np
import sympy as sp

from nonholonomic_envs.integrators import rk4_step
from nonholonomic_envs.systems.base import Params, SymbolicModel
from nonholonomic_envs.systems.second_order import SecondOrder
from nonholonomic_envs.systems.space_robot import SpaceRobot, SpaceRobotParams, _exact

__all__ = ["SpaceRobotDynamics", "SpaceRobotDynamic", "SpaceRobotDynamicParams", "SymbolicDynamics"]


@dataclass(frozen=True)
class SymbolicDynamics:
    """Sympy form of the dynamics, in the chapter's notation.

    theta, thetadot, tau: symbols; B: B(theta) (n x n) from the geometric kinetic energy;
    n_vec: n(theta, thetadot) = Bdot thetadot - 1/2 d/dtheta (thetadot^T B thetadot);
    q, v: reduced coordinates (theta_1, phi) and velocities; M: G^T B G ((n-1) x (n-1)) in phi;
    m_vec: Mdot v - 1/2 d/dphi (v^T M v); vdot: M^{-1} (tau - m_vec).
    """

    theta: tuple[sp.Symbol, ...]
    thetadot: tuple[sp.Symbol, ...]
    tau: tuple[sp.Symbol, ...]
    B: sp.Matrix
    n_vec: sp.Matrix
    q: tuple[sp.Symbol, ...]
    v: tuple[sp.Symbol, ...]
    M: sp.Matrix
    m_vec: sp.Matrix
    vdot: sp.Matrix


class SpaceRobotDynamics:
    """The n-body space robot at the torque level, reduced state x = (theta_1, phi, v).

    Batched numpy kernels (`(..., 2n-1)` states, `(..., n-1)` torques). `chain` is the
    kinematic `SpaceRobot` (geometry, B(theta), G(q)); parameters as `SpaceRobotParams`.
    """

    def __init__(self, params: SpaceRobotParams | None = None, *, chain: SpaceRobot | None = None, **kwargs: Any) -> None:
        if chain is not None and (params is not None or kwargs):
            raise ValueError("pass either a kinematic chain or parameters, not both")
        self.chain = chain if chain is not None else SpaceRobot(params, **kwargs)
        self.params = self.chain.params
        self.n_bodies = self.chain.n_bodies
        #: state dimension 2n - 1 and number of torques n - 1
        self.n = 2 * self.n_bodies - 1
        self.m = self.n_bodies - 1

    # ----- state layout ------------------------------------------------------------------------
    def configuration(self, x: np.ndarray) -> np.ndarray:
        return np.asarray(x, dtype=float)[..., : self.n_bodies]

    def velocity(self, x: np.ndarray) -> np.ndarray:
        return np.asarray(x, dtype=float)[..., self.n_bodies :]

    def join(self, q: np.ndarray, v: np.ndarray | None = None) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        v = np.zeros(q.shape[:-1] + (self.m,)) if v is None else np.asarray(v, dtype=float)
        batch = np.broadcast_shapes(q.shape[:-1], v.shape[:-1])
        return np.concatenate([np.broadcast_to(q, batch + q.shape[-1:]), np.broadcast_to(v, batch + v.shape[-1:])], axis=-1)

    # ----- kernels ----------------------------------------------------------------------------
    def thetadot(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Absolute angular velocities with zero angular momentum: [1 S] G(q) v, (..., n)."""
        return np.cumsum(self.chain.qdot(q, v), axis=-1)

    def basis(self, q: np.ndarray) -> np.ndarray:
        """G = [1 S] G_q(q): thetadot = G v, shape (..., n, n-1)."""
        return np.einsum("ij,...jk->...ik", self.chain.T, self.chain.G(q))

    def velocity_terms(self, theta: np.ndarray, thetadot: np.ndarray) -> np.ndarray:
        """n(theta, thetadot)_k = sum_h H_kh sin(theta_k - theta_h) thetadot_h^2, (..., n)."""
        theta = np.asarray(theta, dtype=float)
        diff = theta[..., :, None] - theta[..., None, :]
        return np.einsum("...kh,...h->...k", self.chain.H * np.sin(diff), np.square(thetadot))

    def theta_acceleration(self, theta: np.ndarray, thetadot: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """thetaddot = B^{-1} (P^T tau - n(theta, thetadot)), (..., n)."""
        B = self.chain.inertia_matrix(theta)
        rhs = np.einsum("ji,...j->...i", self.chain.P, np.asarray(tau, dtype=float)) - self.velocity_terms(theta, thetadot)
        return np.linalg.solve(B, rhs[..., None])[..., 0]

    def xdot(self, x: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """(theta_1dot, phidot, vdot) of the reduced model, (..., 2n-1)."""
        x = np.asarray(x, dtype=float)
        q, v = self.configuration(x), self.velocity(x)
        qdot = self.chain.qdot(q, v)
        theta, thetadot = self.chain.theta(q), np.cumsum(qdot, axis=-1)
        vdot = np.einsum("ij,...j->...i", self.chain.P, self.theta_acceleration(theta, thetadot, tau))
        return np.concatenate([qdot, vdot], axis=-1)

    def M(self, q: np.ndarray) -> np.ndarray:
        """Reduced inertia G^T B G, (..., n-1, n-1) (> 0)."""
        G = self.basis(q)
        B = self.chain.inertia_matrix(self.chain.theta(q))
        return np.einsum("...ji,...jk,...kl->...il", G, B, G)

    def kinetic_energy(self, x: np.ndarray) -> np.ndarray:
        """T = 1/2 v^T M v = 1/2 thetadot^T B thetadot [J], (...,)."""
        x = np.asarray(x, dtype=float)
        q, v = self.configuration(x), self.velocity(x)
        thd = self.thetadot(q, v)
        B = self.chain.inertia_matrix(self.chain.theta(q))
        return 0.5 * np.einsum("...i,...ij,...j->...", thd, B, thd)

    def power(self, x: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Power of the joint torques, tau^T phidot = tau^T v [W], (...,)."""
        return np.sum(np.asarray(tau, dtype=float) * self.velocity(x), axis=-1)

    def angular_momentum(self, x: np.ndarray) -> np.ndarray:
        """1^T B thetadot (zero for every reduced state, by construction), (...,)."""
        x = np.asarray(x, dtype=float)
        q, v = self.configuration(x), self.velocity(x)
        return self.chain.angular_momentum(q, self.chain.qdot(q, v))

    def flow(self, x: np.ndarray, tau: np.ndarray, dt: float, substeps: int = 10) -> np.ndarray:
        """RK4 with `substeps` substeps under constant tau over dt (angles not wrapped)."""
        tau = np.asarray(tau, dtype=float)
        return rk4_step(lambda y: self.xdot(y, tau), np.asarray(x, dtype=float), dt, substeps)

    # ----- symbolic reference ---------------------------------------------------------------------
    @cached_property
    def symbolic_lagrangian(self) -> tuple[tuple[sp.Symbol, ...], tuple[sp.Symbol, ...], sp.Matrix, sp.Matrix]:
        """(theta, thetadot, B(theta), n(theta, thetadot)) in sympy: B is the Hessian in
        thetadot of the kinetic energy of the geometric chain (`SpaceRobot.symbolic_chain`),
        n = Bdot thetadot - 1/2 d/dtheta (thetadot^T B thetadot)."""
        n = self.n_bodies
        chain = self.chain.symbolic_chain()
        p = self.params
        theta = tuple(sp.symbols(f"theta1:{n + 1}", real=True))
        thetadot = tuple(sp.Symbol(f"{t.name}_dot", real=True) for t in theta)
        # kinetic energy from the CoM positions r_i(theta) of the geometric chain
        q_of_theta = {chain.q[0]: theta[0], **{chain.q[i]: theta[i] - theta[i - 1] for i in range(1, n)}}
        T = sp.Integer(0)
        for i in range(n):
            r = chain.positions[i].subs(q_of_theta)
            rd = r.jacobian(theta) * sp.Matrix(thetadot)
            T += sp.Rational(1, 2) * _exact(p.m[i]) * rd.dot(rd) + sp.Rational(1, 2) * _exact(p.J[i]) * thetadot[i] ** 2
        T = sp.expand(T)
        thd = sp.Matrix(thetadot)
        B = sp.hessian(T, thetadot)
        Bdot = sum((B.diff(t) * td for t, td in zip(theta, thetadot)), sp.zeros(n, n))
        quad = (thd.T * B * thd)[0, 0]
        n_vec = Bdot * thd - sp.Rational(1, 2) * sp.Matrix([quad]).jacobian(sp.Matrix(theta)).T
        return theta, thetadot, B, n_vec

    @cached_property
    def symbolic(self) -> SymbolicDynamics:
        """B, n, and the reduced M, m, vdot of section 7.7 (chapter form, M = G^T B G) in sympy."""
        n = self.n_bodies
        chain = self.chain.symbolic_chain()
        theta, thetadot, B, n_vec = self.symbolic_lagrangian
        tau = tuple(sp.symbols(f"tau1:{n}", real=True)) if n > 2 else (sp.Symbol("tau1", real=True),)
        # reduced model in the chapter's form, with M = G^T B G
        q = chain.q
        v = tuple(sp.symbols(f"v1:{n}", real=True)) if n > 2 else (sp.Symbol("v1", real=True),)
        theta_of_q = {theta[i]: sum(q[: i + 1], sp.Integer(0)) for i in range(n)}
        Gq = self.chain.symbolic().G
        Gth = sp.Matrix(np.tril(np.ones((n, n))).astype(int)) * Gq
        Bq = B.subs(theta_of_q)
        M = Gth.T * Bq * Gth
        vv = sp.Matrix(v)
        phi = q[1:]
        Mdot = sum((M.diff(ph) * vi for ph, vi in zip(phi, v)), sp.zeros(n - 1, n - 1))
        vMv = (vv.T * M * vv)[0, 0]
        m_vec = Mdot * vv - sp.Rational(1, 2) * sp.Matrix([vMv]).jacobian(sp.Matrix(phi)).T
        vdot = M.LUsolve(sp.Matrix(tau) - m_vec)
        return SymbolicDynamics(theta=theta, thetadot=thetadot, tau=tau, B=B, n_vec=n_vec, q=q, v=v, M=M, m_vec=m_vec, vdot=vdot)

    def theta_ode_reference(self) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
        """(theta, thetadot) -> thetaddot from the sympy Euler-Lagrange equations (slow, exact).

        Returns f(y, tau) with y = (theta, thetadot) (2n,), giving ydot; for solve_ivp.
        """
        theta, thetadot, B_sym, n_sym = self.symbolic_lagrangian
        Bf = sp.lambdify([theta], B_sym, modules="numpy", cse=True)
        nf = sp.lambdify([theta, thetadot], n_sym, modules="numpy", cse=True)
        P = self.chain.P
        n = self.n_bodies

        def rhs(y: np.ndarray, tau: np.ndarray) -> np.ndarray:
            th, thd = y[:n], y[n:]
            B = np.asarray(Bf(tuple(th)), dtype=float)
            nv = np.asarray(nf(tuple(th), tuple(thd)), dtype=float).ravel()
            return np.concatenate([thd, np.linalg.solve(B, P.T @ np.asarray(tau, dtype=float) - nv)])

        return rhs



@dataclass(frozen=True)
class SpaceRobotDynamicParams(Params):
    """The plant adds no parameter: masses, lengths, CoM offsets and inertias are those of
    the kinematic `SpaceRobotParams` (the kinematic model (7.33) already depends on them)."""


class SpaceRobotDynamic(SecondOrder):
    """The reduced dynamic model of section 7.7 as the env's plant (`systems.second_order`).

    State x = (q, v) = (theta_1, phi_1..phi_{n-1}, v_1..v_{n-1}) (dimension 2n - 1,
    v = phidot), input tau (n - 1 joint torques [N m], bound `tau_max`):

        xdot = f(x) + g(x) tau,   f = [G_q(q) v; -M^{-1} m(phi, v)],   g = [0; M^{-1}].

    `system` is the kinematic `SpaceRobot` (the task sees its q; body parameters live in its
    params). The symbolic model (`_build_symbolic`) is the chapter-form reduction of
    `SpaceRobotDynamics.symbolic` (sympy, from the geometric chain, M = G^T B G); the fast
    kernels are `SpaceRobotDynamics.xdot`. A(x) = [a(q); 0] (from `SecondOrder`) carries
    the zero angular momentum a(q)^T qdot = 0 (7.30); A^T f = A^T g = 0 by construction.
    """

    action_bound_name: ClassVar[str] = "tau_max"
    Params = SpaceRobotDynamicParams
    #: the reduction is computed with the body parameters: the kernel lifts them into data
    kernel_numbers_as_data: ClassVar[bool] = True

    def __init__(self, params: SpaceRobotDynamicParams | None = None, *, system: SpaceRobot | None = None, **kwargs: Any) -> None:
        if params is not None and not isinstance(params, SpaceRobotDynamicParams):
            raise ValueError(f"params must be a SpaceRobotDynamicParams, got {type(params).__name__}")
        if kwargs:
            raise ValueError(f"unknown parameter(s) {sorted(kwargs)} for {type(self).__name__}; body parameters belong to the kinematic SpaceRobot")
        system = SpaceRobot() if system is None else system
        if not isinstance(system, SpaceRobot):
            raise ValueError(f"system must be a SpaceRobot, got {system!r}")
        super().__init__(system)
        self.name = "space_robot_dynamic"
        # RK4 with 5 substeps per control period: per-period error < 1e-8 at dt = 0.05 s.
        self.substeps = 5
        self.dynamics = SpaceRobotDynamics(chain=system)
        self.chain = system
        self.n_bodies = system.n_bodies

    @property
    def input_names(self) -> tuple[str, ...]:
        return tuple(f"tau{i}" for i in range(1, self.n_bodies))

    def _build_symbolic(self) -> SymbolicModel:
        # Building the reduction takes seconds; equal parameters give the same model.
        key = self.chain.params
        if key not in _SYMBOLIC_CACHE:
            _SYMBOLIC_CACHE[key] = self._reduce_symbolic()
        return _SYMBOLIC_CACHE[key]

    def _reduce_symbolic(self) -> SymbolicModel:
        sym = self.dynamics.symbolic
        ks = self.chain.symbolic()
        # one LU factorization of M for both the drift -M^{-1} m and the input matrix M^{-1}
        sol = sym.M.LUsolve(sp.Matrix.hstack(-sym.m_vec, sp.eye(self.n_bodies - 1)))
        f = sp.Matrix.vstack(ks.G * sp.Matrix(sym.v), sol[:, 0])
        g = sp.Matrix.vstack(sp.zeros(self.n_bodies, self.n_bodies - 1), sol[:, 1:])
        A = sp.Matrix.vstack(ks.A, sp.zeros(self.n_bodies - 1, 1))
        return SymbolicModel(q=tuple(sym.q) + tuple(sym.v), G=g, A=A, f=f)

    def kernel_symbolic(self) -> SymbolicModel:
        """The compiled step integrates the chapter-form reduction with the body parameters
        substituted (`symbolic()`: built once per parameter set)."""
        return self.symbolic()

    # The reference kernels are lambdified with common-subexpression elimination: the
    # reduced model's entries share M(phi) and m(phi, v), and compiling them one by one (the
    # base class default) takes minutes for n = 3.
    @cached_property
    def _ref_G(self):
        return _cached_lambdify(self.chain.params, "G", self.symbolic)

    @cached_property
    def _ref_f(self):
        return _cached_lambdify(self.chain.params, "f", self.symbolic)

    # fast kernels ----------------------------------------------------------------------
    def acceleration(self, q: np.ndarray, v: np.ndarray, u: np.ndarray) -> np.ndarray:
        """vdot = M^{-1} (tau - m(phi, v)) (section 7.7)."""
        return self.dynamics.xdot(self.join(q, v), u)[..., self.n_bodies :]

    def qdot(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return self.dynamics.xdot(x, u)

    def f(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        return self.dynamics.xdot(x, np.zeros(x.shape[:-1] + (self.n_bodies - 1,)))

    def G(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        nb = self.n_bodies
        out = np.zeros(x.shape[:-1] + (self.n, nb - 1))
        out[..., nb:, :] = np.linalg.inv(self.dynamics.M(self.configuration(x)))
        return out

    def computed_torque(self, x: np.ndarray, a: np.ndarray) -> np.ndarray:
        """The torque (7.42) giving vdot = a at x: tau = M a + m(phi, v), (..., n-1)."""
        x = np.asarray(x, dtype=float)
        M = self.dynamics.M(self.configuration(x))
        vdot0 = self.f(x)[..., self.n_bodies :]  # = -M^{-1} m
        return np.einsum("...ij,...j->...i", M, np.asarray(a, dtype=float) - vdot0)

    def energy(self, x: np.ndarray) -> np.ndarray:
        """Kinetic energy 1/2 v^T M v [J] (no potential in free space), (...,)."""
        return self.dynamics.kinetic_energy(x)


def _cse_lambdify(expr: sp.Matrix, q: tuple[sp.Symbol, ...]) -> Callable[[np.ndarray], np.ndarray]:
    """Batched (..., n) -> (..., rows, cols) evaluation of a sympy matrix, one cse'd function."""
    rows, cols = expr.shape
    flat = [expr[i, j] for i in range(rows) for j in range(cols)]
    fn = sp.lambdify(list(q), flat, modules="numpy", cse=True)

    def evaluate(qv: np.ndarray) -> np.ndarray:
        qv = np.asarray(qv, dtype=float)
        batch = qv.shape[:-1]
        vals = fn(*(qv[..., k] for k in range(qv.shape[-1])))
        out = np.empty(batch + (rows * cols,))
        for k, v in enumerate(vals):
            out[..., k] = np.broadcast_to(v, batch)
        return out.reshape(batch + (rows, cols))

    return evaluate


_SYMBOLIC_CACHE: dict = {}
_LAMBDIFY_CACHE: dict = {}


def _cached_lambdify(params: SpaceRobotParams, which: str, symbolic: Callable[[], SymbolicModel]):
    """Lambdified G or f of the plant with body parameters `params` (compiled once)."""
    key = (params, which)
    if key not in _LAMBDIFY_CACHE:
        sym = symbolic()
        _LAMBDIFY_CACHE[key] = _cse_lambdify(getattr(sym, which), sym.q)
    return _LAMBDIFY_CACHE[key]
