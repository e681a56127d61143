"""Cross-validation of the space-robot models (the numbers of docs/space_robot_validation.md).

Three independent simulations of the same chain under the same piecewise-constant joint
torque sequence (held over control periods dt, zero-order hold):

* the reduced Lagrangian model of section 7.7 (`SpaceRobotDynamics.xdot`), integrated with
  solve_ivp (DOP853, rtol 1e-11) period by period;
* the Euler-Lagrange equations B(theta) thetaddot + n = P^T tau derived by sympy from the
  kinetic energy, in the absolute angles theta (no reduction, no zero-momentum constraint
  imposed), also with solve_ivp, with the work of the torques integrated alongside;
* the pymunk twin (`PymunkSpaceRobot`).

Run `python -m nonholonomic_envs.physics.validation` to print the table.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

from nonholonomic_envs.physics.space_robot import DEFAULT_ITERATIONS, DEFAULT_SUBSTEP, PymunkSpaceRobot
from nonholonomic_envs.systems.space_robot import SpaceRobot
from nonholonomic_envs.systems.space_robot_dynamics import SpaceRobotDynamics

__all__ = [
    "joint_profile",
    "kinematic_cross_check",
    "torque_sequence",
    "simulate_reduced",
    "simulate_theta",
    "simulate_pymunk",
    "CrossValidation",
    "cross_validate",
]


def joint_profile(n_bodies: int):
    """A smooth joint-velocity profile phidot(t) with a net loop in shape space (nonzero holonomy)."""
    k = np.arange(1, n_bodies)

    def u(t: float) -> np.ndarray:
        return 0.8 * np.sin(k * t + 0.3 * k) + 0.3 * np.cos(0.7 * t * k) - 0.1 * k

    return u


def kinematic_cross_check(system: SpaceRobot, q0: np.ndarray, duration: float = 5.0, substep: float = DEFAULT_SUBSTEP) -> tuple[np.ndarray, np.ndarray]:
    """(q at `duration` by (7.33) with solve_ivp, q by the pymunk chain with motors) under
    `joint_profile`. The pymunk chain starts with the joint rates phidot(h/2)."""
    u = joint_profile(system.n_bodies)
    q0 = np.asarray(q0, dtype=float)
    ref = solve_ivp(lambda t, q: system.qdot(q, u(t)), (0.0, duration), q0, rtol=1e-12, atol=1e-12, method="DOP853").y[:, -1]
    pm = PymunkSpaceRobot(system, q0, u(0.5 * substep), substep=substep, motors=True)
    pm.step_velocity(u, duration)
    return ref, pm.q()


def torque_sequence(n_bodies: int, steps: int, tau_max: float = 2.0, seed: int = 0) -> np.ndarray:
    """A seeded random torque sequence, uniform in [-tau_max, tau_max] N m, (steps, n-1)."""
    return np.random.default_rng(seed).uniform(-tau_max, tau_max, (steps, n_bodies - 1))


def simulate_reduced(dyn: SpaceRobotDynamics, x0: np.ndarray, taus: np.ndarray, dt: float) -> np.ndarray:
    """States (steps+1, 2n-1) of the reduced model (7.7) under ZOH torques, solve_ivp."""
    xs = [np.asarray(x0, dtype=float)]
    for tau in taus:
        sol = solve_ivp(lambda t, y: dyn.xdot(y, tau), (0.0, dt), xs[-1], rtol=1e-11, atol=1e-12, method="DOP853")
        xs.append(sol.y[:, -1])
    return np.array(xs)


def simulate_theta(dyn: SpaceRobotDynamics, x0: np.ndarray, taus: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(theta, thetadot) (steps+1, 2n) of the sympy Euler-Lagrange equations and the work
    W(t_k) of the torques (steps+1,), under ZOH torques, solve_ivp. The initial thetadot is
    the zero-angular-momentum one of x0."""
    n = dyn.n_bodies
    q0, v0 = dyn.configuration(x0), dyn.velocity(x0)
    rhs = dyn.theta_ode_reference()
    P = dyn.chain.P
    y = np.concatenate([dyn.chain.theta(q0), dyn.thetadot(q0, v0), [0.0]])
    ys = [y]
    for tau in taus:

        def f(t, z, tau=tau):
            d = rhs(z[:-1], tau)
            return np.concatenate([d, [tau @ (P @ z[n : 2 * n])]])  # dW/dt = tau^T phidot

        ys.append(solve_ivp(f, (0.0, dt), ys[-1], rtol=1e-11, atol=1e-12, method="DOP853").y[:, -1])
    ys = np.array(ys)
    return ys[:, :-1], ys[:, -1]


def simulate_pymunk(
    dyn: SpaceRobotDynamics, x0: np.ndarray, taus: np.ndarray, dt: float, *, substep: float = DEFAULT_SUBSTEP, iterations: int = DEFAULT_ITERATIONS
) -> tuple[np.ndarray, np.ndarray]:
    """States (steps+1, 2n-1) and total angular momentum (steps+1,) of the pymunk twin."""
    n = dyn.n_bodies
    pm = PymunkSpaceRobot(dyn.chain, np.asarray(x0[:n]), np.asarray(x0[n:]), substep=substep, iterations=iterations)
    xs, Ls = [pm.x()], [pm.angular_momentum()]
    for tau in taus:
        pm.step_torque(tau, dt)
        xs.append(pm.x())
        Ls.append(pm.angular_momentum())
    return np.array(xs), np.array(Ls)


@dataclass(frozen=True)
class CrossValidation:
    """Maxima over the trajectory (all times t_k = k dt)."""

    n_bodies: int
    duration: float
    substep: float
    theta1_diff: float  # max |theta_1 pymunk - theta_1 Lagrangian| [rad]
    phi_diff: float  # max_i |phi_i pymunk - phi_i Lagrangian| [rad]
    v_diff: float  # max |v pymunk - v Lagrangian| [rad/s]
    momentum_drift: float  # max |L pymunk(t) - L pymunk(0)| [kg m^2/s]
    momentum_scale: float  # max_k sum_i |J_i w_i| + |m_i r_i x rdot_i| (for a relative figure)
    reduced_vs_theta: float  # max |(theta_1, phi)| difference of the two Lagrangian forms [rad]
    theta_momentum: float  # max |1^T B thetadot| of the theta-form solution [kg m^2/s]
    energy_residual: float  # max |T(t) - T(0) - W(t)| of the theta form [J]
    max_kinetic_energy: float  # [J]


def _momentum_scale(dyn: SpaceRobotDynamics, xs: np.ndarray) -> float:
    chain = dyn.chain
    q, v = dyn.configuration(xs), dyn.velocity(xs)
    thd = dyn.thetadot(q, v)
    th = chain.theta(q)
    r = chain.com_positions(q)
    eperp = np.stack([-np.sin(th), np.cos(th)], axis=-1)
    rd = np.einsum("ij,...jk->...ik", chain.K, thd[..., None] * eperp)
    orbital = chain.masses * np.abs(r[..., 0] * rd[..., 1] - r[..., 1] * rd[..., 0])
    return float(np.max(np.sum(chain.inertias * np.abs(thd) + orbital, axis=-1)))


def cross_validate(
    n_bodies: int = 3,
    *,
    duration: float = 5.0,
    dt: float = 0.05,
    tau_max: float = 2.0,
    seed: int = 0,
    substep: float = DEFAULT_SUBSTEP,
    theta_form: bool = True,
) -> CrossValidation:
    """Run the three simulations from a seeded random rest configuration and compare."""
    dyn = SpaceRobotDynamics(n_bodies=n_bodies)
    steps = int(round(duration / dt))
    rng = np.random.default_rng(seed + 1000)
    x0 = dyn.join(rng.uniform(-1.0, 1.0, n_bodies))
    taus = torque_sequence(n_bodies, steps, tau_max, seed)
    xs = simulate_reduced(dyn, x0, taus, dt)
    xp, Lp = simulate_pymunk(dyn, x0, taus, dt, substep=substep)
    d = xp - xs
    if theta_form:
        th, W = simulate_theta(dyn, x0, taus, dt)
        n = n_bodies
        q_theta = dyn.chain.q_from_theta(th[:, :n])
        red_vs_theta = float(np.max(np.abs(q_theta - xs[:, :n])))
        B = dyn.chain.inertia_matrix(th[:, :n])
        thd = th[:, n:]
        L_theta = float(np.max(np.abs(np.einsum("...ij,...j->...", B, thd))))
        T = 0.5 * np.einsum("...i,...ij,...j->...", thd, B, thd)
        energy = float(np.max(np.abs(T - T[0] - W)))
    else:
        red_vs_theta = L_theta = energy = float("nan")
    return CrossValidation(
        n_bodies=n_bodies,
        duration=duration,
        substep=substep,
        theta1_diff=float(np.max(np.abs(d[:, 0]))),
        phi_diff=float(np.max(np.abs(d[:, 1:n_bodies]))),
        v_diff=float(np.max(np.abs(d[:, n_bodies:]))),
        momentum_drift=float(np.max(np.abs(Lp - Lp[0]))),
        momentum_scale=_momentum_scale(dyn, xs),
        reduced_vs_theta=red_vs_theta,
        theta_momentum=L_theta,
        energy_residual=energy,
        max_kinetic_energy=float(np.max(dyn.kinetic_energy(xs))),
    )


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n-bodies", type=int, nargs="+", default=[2, 3, 4])
    ap.add_argument("--substep", type=float, nargs="+", default=[DEFAULT_SUBSTEP, DEFAULT_SUBSTEP / 2])
    args = ap.parse_args(argv)
    print("Kinematic model (7.33) vs pymunk with motors, joint_profile, 5 s, q0 = (0.3, -0.4, 0.5, 0.2)[:n]")
    print("| n | substep [s] | |dtheta_1| at 5 s [rad] | max |dphi| at 5 s [rad] | theta_1(5 s) - theta_1(0) [rad] |")
    print("|---|---|---|---|---|")
    for n in args.n_bodies:
        s = SpaceRobot(n_bodies=n)
        q0 = np.array([0.3, -0.4, 0.5, 0.2])[:n]
        for h in args.substep:
            ref, got = kinematic_cross_check(s, q0, substep=h)
            print(f"| {n} | {h:g} | {abs(got[0] - ref[0]):.2e} | {np.max(np.abs(got[1:] - ref[1:])):.2e} | {ref[0] - q0[0]:.3f} |")
    print()
    print("Reduced Lagrangian model (7.7) vs theta-form Euler-Lagrange vs pymunk, random torques, 5 s")
    print(
        "| n | substep [s] | max dtheta_1 [rad] | max dphi [rad] | max dv [rad/s] | L drift [kg m^2/s] | L scale "
        "| reduced vs theta form [rad] | max |1^T B thetadot| | max |T - T0 - W| [J] | max T [J] |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for n in args.n_bodies:
        for h in args.substep:
            r = cross_validate(n, substep=h, theta_form=(h == args.substep[0]))
            print(
                f"| {n} | {h:g} | {r.theta1_diff:.2e} | {r.phi_diff:.2e} | {r.v_diff:.2e} | {r.momentum_drift:.2e} | {r.momentum_scale:.2f} | "
                f"{r.reduced_vs_theta:.1e} | {r.theta_momentum:.1e} | {r.energy_residual:.1e} | {r.max_kinetic_energy:.3f} |"
            )


if __name__ == "__main__":
    main()
