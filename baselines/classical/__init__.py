"""Classical reference agents of chapter 7, section 7.8, registered on import.

`baselines.agents._load_plugins` imports this package, so `make_agent(name, env)` and
`nonholonomic-envs rollout ENV --agent NAME` accept every name registered below;
`nonholonomic-envs agents` shows which agents apply to which envs.

One name may have several implementations, one per system family (e.g. `samson` on the
unicycle and on the n-dimensional chained form): `add_variant` (of `baselines.agents`) adds
each as an (applies, factory) pair to the name's one registry entry, whose factory builds
the first that applies.

Unicycle (any goal, through the goal-frame error of the observation):
  samson, hybrid, rtr, polar, canudas (feedback); sinusoidal, piecewise, polynomial
  (open-loop steering in chained form, planned from the first observation).
Chained form of any n (ChainedForm-v0, whose observation is the chained error in the goal's
frame, itself a chained-form state): samson (time-varying), exponential (sigma-process;
n <= 6: for n = 7 two of 16 seeded starts leave the arena, see SigmaExponentialAgent),
sinusoidal, piecewise, polynomial.
Rear-wheel-drive car (CarLike-v0, drive="rear"), through the local chained chart of s. 7.8.1
(valid for |theta_e| < pi/2 from the goal heading, |phi| < phi_max; parks with phi = 0):
  samson (time-varying); sinusoidal, piecewise, polynomial (open loop). See `car`.
Second-order / torque-level unicycle (Unicycle-v0 with order=2, UnicycleDynamic-v0):
  dfl (dynamic feedback linearization, position stabilizer; singular at v1 = 0, guarded).
N-trailer (NTrailer-v0, any N; n = N + 4), through the flat-output chained chart of the
general (Goursat) construction [41, 56] (`trailer.TrailerChart`; the car's chart is its N = 0
case; valid for |theta_N| < pi/2, |theta_i - theta_{i-1}| < pi/2, |phi| < pi/2):
  samson, sinusoidal, piecewise, polynomial (and exponential for N = 0, n = 4). Registered but
  measured NOT to park in the 40 s episode from N = 1 (slow, the steering stop, open-loop
  instability of backing trailers); the numbers are in the agents' docstrings in `trailer`.
PPR robot under the weighted pseudoinverse (PPR-v0): holonomy (square cycle of section 7.8.2).
Three-body space robot (SpaceRobot-v0, n_bodies = 3): holonomy (two-phase feedback of 7.8.4);
at order 2 / torque level (SpaceRobotDynamic-v0, SpaceRobotPhysics-v0, SpaceRobot-v0 order=2):
holonomy+lift (computed-torque tracking of the same joint path, corrected per cycle).
Second-order / dynamic unicycle (Unicycle-v0 order=2, UnicycleDynamic-v0):
hybrid+lift, polar+lift, canudas+lift (backstepping / computed torque, section 7.6).
"""

from __future__ import annotations

from typing import Any, Callable

from baselines.agents import Agent, EnvConstants, add_variant
from baselines.classical.base import ClassicalAgent, decode_error, scale_to_bounds
from baselines.classical.car import CarOpenLoopAgent, CarSamsonAgent, is_kinematic_rear_car
from baselines.classical.chained import IdentityChart
from baselines.classical.chained_feedback import ChainedSamsonAgent, SigmaExponentialAgent
from baselines.classical.dfl import DFLAgent, is_second_order_unicycle
from baselines.classical.holonomy import HolonomyLiftAgent, HolonomyPPRAgent, HolonomySpaceRobotAgent, is_three_body_space_robot_order2
from baselines.classical.openloop import OpenLoopAgent, UnicycleChart
from baselines.classical.unicycle import CanudasAgent, HybridAgent, PolarAgent, RTRAgent, SamsonAgent

__all__ = ["ClassicalAgent", "decode_error", "scale_to_bounds", "add_variant", "is_kinematic_unicycle", "is_kinematic_chained"]

Factory = Callable[..., Agent]


def is_kinematic_unicycle(c: EnvConstants) -> bool:
    """First-order (kinematic) unicycle envs: Unicycle-v0 and its variants (not order=2)."""
    return c.system == "unicycle" and c.order == 1 and c.n == 3 and c.m == 2


def is_kinematic_chained(c: EnvConstants) -> bool:
    """First-order chained-form envs (ChainedForm-v0, any n)."""
    return c.system == "chained_form" and c.order == 1 and c.m == 2


def _open_loop(method: str, chart_factory: Callable[[EnvConstants], Any]) -> Factory:
    def factory(c: EnvConstants, **timing: Any) -> OpenLoopAgent:
        return OpenLoopAgent(c, chart_factory(c), method, **timing)

    return factory


add_variant("samson", is_kinematic_unicycle, SamsonAgent, "smooth time-varying feedback, Samson-type (ref. [65], s. 7.8.3); slow, algebraic")
add_variant("hybrid", is_kinematic_unicycle, HybridAgent, "polar law far, homogeneous time-varying near, hysteresis (in the spirit of ref. [70])")
add_variant("rtr", is_kinematic_unicycle, RTRAgent, "rotate-translate-rotate switching feedback of s. 7.8.3 (signed longitudinal error)")
add_variant("polar", is_kinematic_unicycle, PolarAgent, "discontinuous polar-coordinate feedback (Aicardi et al. 1995); exponential")
add_variant("canudas", is_kinematic_unicycle, CanudasAgent, "exponential discontinuous law along circles, Canudas de Wit-Sordalen type (ref. [64])")
add_variant(
    "sinusoidal",
    is_kinematic_unicycle,
    _open_loop("sinusoidal", lambda c: UnicycleChart()),
    "open-loop sinusoidal steering in chained form (s. 7.8.1, after ref. [54])",
)
add_variant(
    "piecewise",
    is_kinematic_unicycle,
    _open_loop("piecewise", lambda c: UnicycleChart()),
    "open-loop piecewise-constant steering in chained form (s. 7.8.1, after ref. [61])",
)
add_variant(
    "polynomial",
    is_kinematic_unicycle,
    _open_loop("polynomial", lambda c: UnicycleChart()),
    "open-loop polynomial steering in chained form (s. 7.8.1, after ref. [56])",
)

_chained = lambda c: IdentityChart(c.n)  # noqa: E731
add_variant("samson", is_kinematic_chained, lambda c, **kw: ChainedSamsonAgent(c, _chained(c), **kw), "")
add_variant(
    "exponential",
    lambda c: is_kinematic_chained(c) and c.n <= 6,
    lambda c, **kw: SigmaExponentialAgent(c, _chained(c), **kw),
    "exponential nonsmooth feedback of the chained form, sigma-process (Astolfi 1996; cf. ref. [74])",
)
for _m in ("sinusoidal", "piecewise", "polynomial"):
    add_variant(_m, is_kinematic_chained, _open_loop(_m, _chained), "")


add_variant("samson", is_kinematic_rear_car, CarSamsonAgent, "")
for _m in ("sinusoidal", "piecewise", "polynomial"):
    add_variant(_m, is_kinematic_rear_car, (lambda m: lambda c, **kw: CarOpenLoopAgent(c, m, **kw))(_m), "")


from baselines.classical.trailer import TrailerExponentialAgent, TrailerOpenLoopAgent, TrailerSamsonAgent, is_kinematic_trailer  # noqa: E402

add_variant("samson", is_kinematic_trailer, TrailerSamsonAgent, "")
add_variant("exponential", lambda c: is_kinematic_trailer(c) and c.n <= 4, TrailerExponentialAgent, "")
for _m in ("sinusoidal", "piecewise", "polynomial"):
    add_variant(_m, is_kinematic_trailer, (lambda m: lambda c, **kw: TrailerOpenLoopAgent(c, m, **kw))(_m), "")


add_variant(
    "dfl", is_second_order_unicycle, DFLAgent, "dynamic feedback linearization of the unicycle, position stabilizer (s. 7.6; De Luca-Oriolo-Vendittelli)"
)


def is_ppr_pseudoinverse(c: EnvConstants) -> bool:
    """PPR-v0 with the weighted pseudoinverse (7.37) (the holonomic inverse (7.38) cannot reconfigure)."""
    return c.system == "ppr" and c.order == 1 and c.extra.get("inverse", "pseudoinverse") == "pseudoinverse"


add_variant(
    "holonomy", is_ppr_pseudoinverse, HolonomyPPRAgent, "holonomy-angle method: square cycle with the side from the holonomy equation (s. 7.8.2 / 7.8.4)"
)


def is_three_body_space_robot(c: EnvConstants) -> bool:
    """SpaceRobot-v0 with n_bodies = 3, kinematic (the square cycle of section 7.8.4)."""
    return c.system == "space_robot" and c.order == 1 and c.n == 3


add_variant("holonomy", is_three_body_space_robot, HolonomySpaceRobotAgent, "")
add_variant(
    "holonomy+lift",
    is_three_body_space_robot_order2,
    HolonomyLiftAgent,
    "holonomy method of s. 7.8.4 at the torque level: computed-torque tracking of the shape move and square cycle, corrected per cycle (s. 7.6)",
)


from baselines.classical.lift import LiftAgent, is_unicycle_order2  # noqa: E402

for _name, _cls in (("hybrid", HybridAgent), ("polar", PolarAgent), ("canudas", CanudasAgent)):
    add_variant(
        f"{_name}+lift",
        is_unicycle_order2,
        (lambda cls: lambda c, **kw: LiftAgent(c, cls, **kw))(_cls),
        f"{_name} lifted to the second-order/dynamic unicycle by backstepping (s. 7.6; computed torque for UnicycleDynamic-v0)",
    )


# (iterative.TrailerIterativeAgent is not registered: its plans need time scales of 1.8e3 (N = 1)
# and 9.5e4 (N = 2) to respect u_max from a default start, see its docstring)
from baselines.classical.iterative import CarIterativeAgent, chained_iterative, unicycle_iterative  # noqa: E402

add_variant(
    "iterative",
    is_kinematic_unicycle,
    unicycle_iterative,
    "iterative steering: the chained-form open-loop plan (s. 7.8.1) re-planned from each measurement with homogeneous effort (Lucibello-Oriolo 2001)",
)
add_variant("iterative", is_kinematic_chained, chained_iterative, "")
add_variant("iterative", is_kinematic_rear_car, CarIterativeAgent, "")


from baselines.classical.parking import CarParkingAgent  # noqa: E402

add_variant(
    "parking",
    lambda c: c.system == "car_like" and c.order == 1 and c.m == 2,
    CarParkingAgent,
    "global parking: shortest Reeds-Shepp path at the steering stop, stop-and-steer at the joins, re-planned per segment; iterative steering near the goal",
)

from baselines.classical.trailer_parking import TrailerParkingAgent  # noqa: E402

add_variant("parking", is_kinematic_trailer, TrailerParkingAgent, "")
