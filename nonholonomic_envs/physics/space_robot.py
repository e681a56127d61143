"""pymunk twin of the planar free-floating n-body space robot (section 7.5.2, 7.7).

The chain is simulated as rigid bodies, independently of the chapter's equations:

* body i is a pymunk `Body(m_i, J_i)` (mass and central moment of inertia of the
  configured `SpaceRobotParams`; the bodies have no shapes, so they never collide - the
  chapter's planar model ignores self-collision too), its position the body's centre of
  mass and its angle theta_i;
* a `PivotJoint` at each hinge (joint i joins bodies i and i+1 at distance l_i - d_i from
  the centre of mass of body i and d_{i+1} from that of body i+1);
* zero gravity, no damping (`space.damping = 1`), no external force.

Two drives:

* **torque** (`step_torque`): the joint torque tau_i acts as +tau_i on body i+1 and -tau_i on
  body i (generalized force P^T tau of section 7.7), set before every substep (pymunk
  clears body torques after each step);
* **velocity** (`step_velocity`): a `SimpleMotor` per joint enforces the relative angular
  velocity phidot_i. Chipmunk's motor drives w_a - w_b to `rate`, so rate = -phidot_i.

Substepping and timing. `space.step(h)` first moves the positions with the current
velocities and then solves the velocities (forces, then constraint impulses) at the new
positions, so positions and velocities are staggered by half a substep (a leapfrog /
symplectic-Euler scheme). The velocity drive therefore sets, in the call that advances
time from t to t + h, the motor rate of the *next* position update, i.e. phidot(t + 3h/2),
and the initial body velocities are those of phidot(h/2): the joint angles then follow the
midpoint rule (second order in h). Defaults: substep h = 1e-3 s, 50 solver iterations.

Under the torque drive the same staggering makes the scheme symplectic Euler: the first
position update uses v(0) instead of v(h/2), so the angles converge to the Lagrangian model
at first order in h (the difference halves when h halves).

Copies. chipmunk keeps solver state that pymunk neither exposes nor restores (the joints'
accumulated impulses, which warm-start the next substep), so a pymunk space copied body by
body does not continue like the original. A `PymunkSpaceRobot` is therefore pickled (and
deep-copied) as its recipe: the construction arguments and the log of everything applied
since (`set_state` calls, the torques or motor rates of every substep); loading rebuilds the
space and replays the log. chipmunk is deterministic, so the copy is bitwise the original
(tests/envs/test_pickle.py), at the cost of re-simulating the episode so far (a copy of
`SpaceRobotPhysics-v0` at step 585 of an episode took 0.95 s, measured on a loaded 2-core
machine).

Measured accuracy (tests/systems/test_space_robot.py, tests/systems/test_space_robot_dynamics.py,
docs/space_robot_validation.md), substep h = 1e-3 s, 5 s of simulated time:
* velocity drive vs the kinematic model (7.33): |theta_1 difference| ~3e-5 rad, first order
  in h (the hinge drift of the iterative solver makes the pivot impulses act at slightly
  different points, a small internal couple that lets the angular momentum drift by O(h));
* torque drive vs the Lagrangian model of section 7.7: |theta_1|, |phi| differences
  ~3e-4 to 6e-4 rad, first order in h; angular momentum drift ~2e-6 kg m^2/s (n = 3).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, ClassVar

import numpy as np
import pymunk

from nonholonomic_envs.pickling import Rebuildable
from nonholonomic_envs.systems.base import Params, param
from nonholonomic_envs.systems.space_robot import SpaceRobot
from nonholonomic_envs.systems.space_robot_dynamics import SpaceRobotDynamic

__all__ = ["PymunkSpaceRobot", "SpaceRobotPhysics", "SpaceRobotPhysicsParams", "DEFAULT_SUBSTEP", "DEFAULT_ITERATIONS"]

DEFAULT_SUBSTEP = 1e-3
DEFAULT_ITERATIONS = 50


class PymunkSpaceRobot(Rebuildable):
    """The n-body chain in a pymunk space, started at configuration q with joint rates v.

    q = (theta_1, phi_1, ..., phi_{n-1}); v = phidot (n-1 joint velocities). The initial
    body velocities are those of zero linear and angular momentum (the chapter's setting):
    thetadot = [1 S] G(q) v, rdot_i = sum_j k_ij thetadot_j e_j^perp. The system centre of
    mass is at the origin. Pickled as its recipe and replayed (module docstring, Copies).
    """

    #: the pymunk objects: rebuilt from `_recipe` and `_log` on loading
    _derived = ("space", "bodies", "joints", "motors")

    def __init__(
        self,
        system: SpaceRobot,
        q: np.ndarray,
        v: np.ndarray | None = None,
        *,
        substep: float = DEFAULT_SUBSTEP,
        iterations: int = DEFAULT_ITERATIONS,
        motors: bool = False,
    ) -> None:
        if not (np.isfinite(substep) and substep > 0):
            raise ValueError(f"substep must be a finite number > 0, got {substep!r}")
        if int(iterations) < 1:
            raise ValueError(f"iterations must be an integer >= 1, got {iterations!r}")
        self.system = system
        self.n = system.n_bodies
        q = np.asarray(q, dtype=float)
        v = np.zeros(self.n - 1) if v is None else np.asarray(v, dtype=float)
        if q.shape != (self.n,) or v.shape != (self.n - 1,):
            raise ValueError(f"q must have shape ({self.n},) and v shape ({self.n - 1},), got {q.shape}, {v.shape}")
        self._recipe = (q.copy(), v.copy(), float(substep), int(iterations), bool(motors))
        self._build()

    def _build(self) -> None:
        """The space, bodies and joints of `_recipe`, at time 0 with an empty log."""
        q, v, substep, iterations, motors = self._recipe
        system = self.system
        self.substep = substep
        #: what was applied since construction, replayed by `_rebuild`
        self._log: list[tuple] = []
        self.space = pymunk.Space()
        self.space.gravity = (0.0, 0.0)
        self.space.damping = 1.0
        self.space.iterations = int(iterations)
        self.bodies: list[pymunk.Body] = []
        for i in range(self.n):
            b = pymunk.Body(float(system.masses[i]), float(system.inertias[i]))
            self.space.add(b)
            self.bodies.append(b)
        self._place(q, v, build_constraints=True, motors=motors)
        self.t = 0.0

    def _rebuild(self) -> None:
        """Rebuild the space from the recipe and replay the log (bitwise the original)."""
        log = self._log
        self._build()
        for kind, h, data in log:
            self.substep = h
            if kind == "state":
                self.set_state(*data)
            elif kind == "torque":
                self._run_torque(*data)
            else:
                self._run_velocity(data)
        self.substep = log[-1][1] if log else self._recipe[2]
        self._log = log

    # ----- state -----------------------------------------------------------------------------
    def set_state(self, q: np.ndarray, v: np.ndarray) -> None:
        """Place the bodies at q with zero-momentum velocities of joint rates v."""
        q, v = np.array(q, dtype=float), np.array(v, dtype=float)
        self._place(q, v)
        self._log.append(("state", self.substep, (q, v)))

    def _place(self, q: np.ndarray, v: np.ndarray, *, build_constraints: bool = False, motors: bool = False) -> None:
        sysm = self.system
        q = np.asarray(q, dtype=float)
        v = np.asarray(v, dtype=float)
        th = sysm.theta(q)
        thd = sysm.theta(sysm.qdot(q, v))
        r = sysm.com_positions(q)
        eperp = np.stack([-np.sin(th), np.cos(th)], axis=-1)
        rd = sysm.K @ (thd[:, None] * eperp)
        for i, b in enumerate(self.bodies):
            b.position = (float(r[i, 0]), float(r[i, 1]))
            b.angle = float(th[i])
            b.velocity = (float(rd[i, 0]), float(rd[i, 1]))
            b.angular_velocity = float(thd[i])
        if build_constraints:
            pts = sysm.joint_positions(q)
            self.joints = []
            self.motors = []
            for i in range(self.n - 1):
                a, b = self.bodies[i], self.bodies[i + 1]
                # anchors in body coordinates: joint i+1 at +(l_i - d_i) along body i, -d_{i+1} along body i+1
                j = pymunk.PivotJoint(a, b, (float(sysm.lengths[i] - sysm.com_offsets[i]), 0.0), (-float(sysm.com_offsets[i + 1]), 0.0))
                self.space.add(j)
                self.joints.append(j)
                if motors:
                    mo = pymunk.SimpleMotor(a, b, 0.0)
                    self.space.add(mo)
                    self.motors.append(mo)
            ends = [self.bodies[i].local_to_world((float(sysm.lengths[i] - sysm.com_offsets[i]), 0.0)) for i in range(self.n - 1)]
            assert np.allclose(ends, pts[1:-1], atol=1e-12)

    @property
    def theta(self) -> np.ndarray:
        return np.array([b.angle for b in self.bodies])

    @property
    def omega(self) -> np.ndarray:
        return np.array([b.angular_velocity for b in self.bodies])

    def q(self) -> np.ndarray:
        """(theta_1, phi) from the body angles (unwrapped)."""
        return self.system.q_from_theta(self.theta)

    def v(self) -> np.ndarray:
        """Joint velocities phidot = P omega."""
        return np.diff(self.omega)

    def x(self) -> np.ndarray:
        """The reduced state (theta_1, phi, v) of section 7.7, v = phidot (angles unwrapped).

        Velocities lag the angles by half a substep (see the module docstring)."""
        return np.concatenate([self.q(), self.v()])

    def angular_momentum(self) -> float:
        """sum_i J_i w_i + m_i (r_i - r_c) x rdot_i about the system centre of mass."""
        m = self.system.masses
        p = np.array([tuple(b.position) for b in self.bodies])
        vel = np.array([tuple(b.velocity) for b in self.bodies])
        c = (m[:, None] * p).sum(0) / m.sum()
        vc = (m[:, None] * vel).sum(0) / m.sum()
        rel, vrel = p - c, vel - vc
        return float(np.sum(self.system.inertias * self.omega) + np.sum(m * (rel[:, 0] * vrel[:, 1] - rel[:, 1] * vrel[:, 0])))

    def linear_momentum(self) -> np.ndarray:
        return np.sum([b.mass * np.array(tuple(b.velocity)) for b in self.bodies], axis=0)

    def kinetic_energy(self) -> float:
        return float(sum(b.kinetic_energy for b in self.bodies))

    def hinge_error(self) -> float:
        """max distance between the two anchors of a pivot (solver drift), metres."""
        errs = [np.hypot(*(j.a.local_to_world(j.anchor_a) - j.b.local_to_world(j.anchor_b))) for j in self.joints]
        return float(max(errs, default=0.0))

    # ----- drives --------------------------------------------------------------------------------
    def step_torque(self, tau: np.ndarray, duration: float) -> None:
        """Advance by `duration` (a whole number of substeps) under constant joint torques tau."""
        tau = np.asarray(tau, dtype=float)
        body_torque = np.zeros(self.n)
        body_torque[1:] += tau  # +tau_i on body i+1
        body_torque[:-1] -= tau  # -tau_i on body i
        k = self._substeps(duration)
        self._log.append(("torque", self.substep, (body_torque, k)))
        self._run_torque(body_torque, k)

    def _run_torque(self, body_torque: np.ndarray, k: int) -> None:
        for _ in range(k):
            for b, tq in zip(self.bodies, body_torque):
                b.torque = float(tq)
            self.space.step(self.substep)
            self.t += self.substep

    def step_velocity(self, phidot: Callable[[float], np.ndarray], duration: float) -> None:
        """Advance by `duration` with the joint velocities prescribed by phidot(t) (motors).

        Requires `motors=True` at construction. The motor rate set in the call advancing
        t -> t + h is phidot(t + 3h/2) (see the module docstring), so start the chain with
        v = phidot(h/2).
        """
        if not self.motors:
            raise ValueError("step_velocity needs a PymunkSpaceRobot built with motors=True")
        h = self.substep
        rates = []
        for _ in range(self._substeps(duration)):
            rate = np.array(phidot(self.t + 1.5 * h), dtype=float)
            rates.append(rate)
            self._run_velocity([rate])
        self._log.append(("velocity", h, rates))

    def _run_velocity(self, rates: list[np.ndarray]) -> None:
        """One substep per row of motor rates."""
        h = self.substep
        for rate in rates:
            for mo, r in zip(self.motors, rate):
                mo.rate = -float(r)
            self.space.step(h)
            self.t += h

    def _substeps(self, duration: float) -> int:
        k = int(round(duration / self.substep))
        if k < 1 or abs(k * self.substep - duration) > 1e-9 * max(1.0, duration):
            raise ValueError(f"duration {duration!r} must be a positive multiple of the substep {self.substep!r}")
        return k


@dataclass(frozen=True)
class SpaceRobotPhysicsParams(Params):
    """Simulation parameters of the pymunk twin (the bodies are the kinematic SpaceRobotParams).

    substep: largest pymunk time step [s]; a control period dt is split into
    ceil(dt / substep) equal steps (default 1e-3 s: 50 steps per period of 0.05 s).
    iterations: pymunk solver iterations per step (integer >= 1, default 50).
    """

    substep: float = param(DEFAULT_SUBSTEP, 0.0, 0.01, closed=(False, True), doc="largest pymunk step [s]")
    iterations: int = param(DEFAULT_ITERATIONS, 1, 1000, doc="solver iterations per step (integer)")

    def validate(self) -> None:
        super().validate()
        if isinstance(self.iterations, bool) or not float(self.iterations).is_integer():
            raise ValueError(f"iterations must be an integer in [1, 1000], got {self.iterations!r}")


class SpaceRobotPhysics(SpaceRobotDynamic):
    """The dynamic space robot whose `step` is simulated by pymunk (the physics twin).

    Same state x = (theta_1, phi, v), torque inputs, names and (for analysis and the generic
    kernel tests) the same nominal model `qdot`/`flow`/symbolic model as
    `SpaceRobotDynamic`; only `step` differs: it advances a `PymunkSpaceRobot` by dt with
    the joint torques held, in ceil(dt / substep) equal pymunk steps.

    The pymunk space persists between calls: when `step(x, tau, dt)` is called with the
    state it returned last, the simulation simply continues (keeping pymunk's own velocity
    staggering); any other x (a reset, or a batch row that changed) re-creates the chain at
    x with zero linear and angular momentum. Batched x (..., 2n-1) are simulated row by row,
    one space per row.
    """

    Params = SpaceRobotPhysicsParams
    #: pymunk steps this plant, not a formula: the env runs the numpy methods around it
    #: (`kernels.binding`); the compiled step would integrate the nominal model instead.
    compiled: ClassVar[bool] = False
    #: Documented agreement of `step` with the nominal model over 5 s (100 periods) of
    #: simulated time, on every state coordinate [rad, rad/s]: pymunk is not the model, it
    #: approximates the same physics (measured <= 4.2e-4 rad, docs/space_robot_validation.md).
    model_tolerance: float = 1e-3

    def __init__(self, params: SpaceRobotPhysicsParams | None = None, *, system: SpaceRobot | None = None, **kwargs) -> None:
        if params is None:
            unknown = set(kwargs) - set(SpaceRobotPhysicsParams.field_names())
            if unknown:
                raise ValueError(f"unknown parameter(s) {sorted(unknown)} for SpaceRobotPhysics; allowed: {list(SpaceRobotPhysicsParams.field_names())}")
            params = SpaceRobotPhysicsParams(**kwargs)
        elif kwargs:
            raise ValueError("pass either a SpaceRobotPhysicsParams or keyword parameters, not both")
        super().__init__(system=system)
        self.name = "space_robot_physics"
        self.physics_params = params
        self.substep = float(params.substep)
        self.iterations = int(params.iterations)
        self._sims: dict[int, tuple[PymunkSpaceRobot, np.ndarray]] = {}

    def _sim_for(self, row: int, x: np.ndarray, h: float) -> PymunkSpaceRobot:
        entry = self._sims.get(row)
        if entry is not None and np.array_equal(entry[1], x):
            sim = entry[0]
            sim.substep = h
            return sim
        nb = self.n_bodies
        sim = PymunkSpaceRobot(self.chain, x[:nb], x[nb:], substep=h, iterations=self.iterations)
        self._sims[row] = (sim, x.copy())
        return sim

    #: Most pymunk substeps per control period: a larger dt would stall the simulation
    #: (the env rejects it at make time through `max_dt`).
    max_substeps: int = 100_000

    @property
    def max_dt(self) -> float:
        """The largest control period this plant integrates: max_substeps * substep [s]."""
        return self.max_substeps * self.substep

    def step(self, x: np.ndarray, u: np.ndarray, dt: float) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        u = np.asarray(u, dtype=float)
        if not dt <= self.max_dt:
            raise ValueError(f"dt must be in (0, {self.max_dt:g}] s for the pymunk twin ({self.max_substeps} substeps of {self.substep:g} s), got {dt!r}")
        k = max(1, int(np.ceil(dt / self.substep - 1e-9)))
        h = dt / k
        batch = np.broadcast_shapes(x.shape[:-1], u.shape[:-1])
        xb = np.broadcast_to(x, batch + x.shape[-1:]).reshape(-1, x.shape[-1])
        ub = np.broadcast_to(u, batch + u.shape[-1:]).reshape(-1, u.shape[-1])
        out = np.empty_like(xb)
        for r in range(xb.shape[0]):
            sim = self._sim_for(r, xb[r], h)
            sim.step_torque(ub[r], k * h)
            out[r] = self.wrap(sim.x())
            if np.all(np.isfinite(out[r])):
                self._sims[r] = (sim, out[r].copy())
            else:
                self._sims.pop(r, None)
        return out.reshape(batch + x.shape[-1:])
