"""The agent interface shared by classical controllers and learned policies, and the registry.

Every agent implements Stable-Baselines3's

    predict(observation, state=None, episode_start=None, deterministic=True) -> (action, state)

on *batched* observations (shape (n_envs, obs_dim); a single unbatched observation is also
accepted and gives an unbatched action), so `stable_baselines3.common.evaluation.evaluate_policy`
runs a classical agent unchanged.

Agents see only the observation plus the env's documented constants (`EnvConstants`: dt,
action bounds, system parameters, observation layout), captured once at construction -
never the simulator's state. Stateful agents keep per-env state (a clock, a mode, a plan)
and reset it where `episode_start` is True.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

__all__ = ["Agent", "EnvConstants", "AgentEntry", "register_agent", "add_variant", "agent_entry", "make_agent", "agent_names", "agents_for",
           "constants_of"]


@dataclass(frozen=True)
class EnvConstants:
    """What an agent may know about an env besides its observations.

    env_id: registered ID (e.g. "Unicycle-v0"); system: the system's name; params: the
    system's parameter dataclass (the agent's *model*: a robustness suite may hand it a
    mismatched copy); dt: control period; u_max: action bounds; n, m: dimensions;
    angle_mask: which configuration coordinates are angles (cos/sin encoded in the
    observation); clock: whether clock features are appended, with their frequencies;
    order: 1 (kinematic) or 2 (second-order / dynamic); plant_params: the parameters of the
    simulated plant when they differ from the kinematic system's (the mass and inertia of a
    dynamic env, needed by computed-torque agents; None otherwise); extra: env-specific
    documented constants (e.g. the goal for envs whose observation is not goal-relative).
    """

    env_id: str
    system: str
    params: Any
    dt: float
    u_max: np.ndarray
    n: int
    m: int
    angle_mask: tuple[bool, ...]
    clock: bool = False
    clock_frequencies: tuple[float, ...] = ()
    order: int = 1
    #: the env's observations are goal-env Dicts (goal_conditioned=True): only agents that
    #: read Dict observations (the learned ones) apply
    goal_conditioned: bool = False
    plant_params: Any = None
    extra: dict[str, Any] = dataclasses.field(default_factory=dict)

    def replace(self, **changes: Any) -> "EnvConstants":
        return dataclasses.replace(self, **changes)


def constants_of(env: Any) -> EnvConstants:
    """Extract the documented constants from a (possibly wrapped) env or vector env."""
    base = env
    # gymnasium VectorEnv / SB3 VecEnv adapters expose a prototype single env
    for attr in ("prototype", "single_env"):
        if hasattr(base, attr):
            base = getattr(base, attr)
    base = getattr(base, "unwrapped", base)
    spec = getattr(base, "spec", None)
    sys = base.system
    plant = getattr(base, "plant", sys)
    plant_params = getattr(plant, "params", None)
    if plant_params is sys.params or plant_params == sys.params:
        plant_params = None
    return EnvConstants(
        env_id=spec.id if spec is not None else type(base).__name__,
        system=sys.name,
        params=sys.params,
        dt=float(base.dt),
        u_max=np.asarray(base.u_max, dtype=float).copy(),
        n=int(sys.n),
        m=int(sys.m),
        angle_mask=tuple(bool(a) for a in sys.angle_mask),
        clock=bool(getattr(base, "clock", False)),
        clock_frequencies=tuple(getattr(base, "clock_frequencies", ())),
        order=int(getattr(base, "order", 1)),
        goal_conditioned=getattr(base, "goal_mode", None) is not None,
        plant_params=plant_params,
        extra=dict(getattr(base, "agent_constants", lambda: {})()),
    )


class Agent:
    """Base class: batched `predict` with per-env state reset on `episode_start`.

    Subclasses implement `act(obs_batch) -> actions (B, m)` and, if stateful,
    `reset_envs(mask)` (mask: (B,) bool of envs whose episode starts).
    """

    kind: str = "classical"  # "classical", "learned" or "builtin"
    name: str = "agent"

    def __init__(self, constants: EnvConstants) -> None:
        self.constants = constants
        self.n_envs: int | None = None

    # stateful hooks ----------------------------------------------------------------------
    def allocate(self, n_envs: int) -> None:
        """(Re)allocate per-env state for a batch of n_envs; called on a batch-size change."""
        self.n_envs = n_envs

    def reset_envs(self, mask: np.ndarray) -> None:
        """Reset per-env state where mask is True."""

    def act(self, obs: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    # SB3 interface -------------------------------------------------------------------------
    def predict(self, observation, state=None, episode_start=None, deterministic: bool = True):
        obs = np.asarray(observation, dtype=float)
        single = obs.ndim == 1
        if single:
            obs = obs[None]
        b = obs.shape[0]
        if self.n_envs != b:
            self.allocate(b)
            self.reset_envs(np.ones(b, dtype=bool))
        if episode_start is not None:
            start = np.asarray(episode_start, dtype=bool).reshape(-1)
            if start.shape == (1,) and b > 1:
                start = np.repeat(start, b)
            if start.any():
                self.reset_envs(start)
        u = np.asarray(self.act(obs), dtype=float)
        u = np.clip(u, -self.constants.u_max, self.constants.u_max).astype(np.float32)
        return (u[0] if single else u), state

    def reset(self) -> None:
        """Forget all per-env state (the next predict starts every episode afresh)."""
        self.n_envs = None


class ZeroAgent(Agent):
    """u = 0: the system stays where it starts (every configuration is an equilibrium)."""

    kind = "builtin"
    name = "zero"

    def act(self, obs: np.ndarray) -> np.ndarray:
        return np.zeros((obs.shape[0], self.constants.m))


class RandomAgent(Agent):
    """Uniform random actions in [-u_max, u_max], from its own seeded generator."""

    kind = "builtin"
    name = "random"

    def __init__(self, constants: EnvConstants, seed: int | None = 0) -> None:
        super().__init__(constants)
        self.rng = np.random.default_rng(seed)

    def act(self, obs: np.ndarray) -> np.ndarray:
        um = self.constants.u_max
        return self.rng.uniform(-um, um, size=(obs.shape[0], self.constants.m))


Applies = Callable[[EnvConstants], bool]
Factory = Callable[..., Agent]


@dataclass(frozen=True)
class AgentEntry:
    """A registered agent: one name, one description and kind, and its implementations.

    `variants` are (applies, factory) pairs, one per family of envs (e.g. `samson` on the
    unicycle, the chained form, the car, the N-trailer); the agent applies where any of them
    does, and `factory` builds the first one that applies.
    """

    name: str
    variants: tuple[tuple[Applies, Factory], ...]
    description: str
    kind: str = "classical"

    def applies(self, c: EnvConstants) -> bool:
        return any(ok(c) for ok, _ in self.variants)

    def factory(self, c: EnvConstants, **kwargs: Any) -> Agent:
        for ok, fac in self.variants:
            if ok(c):
                return fac(c, **kwargs)
        raise ValueError(f"agent {self.name!r} does not apply to {c.env_id}")


_REGISTRY: dict[str, AgentEntry] = {}


def register_agent(name: str, factory: Factory, applies: Applies, description: str, kind: str = "classical") -> None:
    """Register an agent under `name` (e.g. "samson", "polar+lift"), replacing any entry of that name."""
    _REGISTRY[name] = AgentEntry(name, ((applies, factory),), description, kind)


def add_variant(name: str, applies: Applies, factory: Factory, description: str = "", kind: str = "classical") -> None:
    """Register agent `name`, or give the registered one another implementation, for the envs
    `applies` accepts. The description and kind are the first registration's."""
    e = _REGISTRY.get(name)
    if e is None:
        _REGISTRY[name] = AgentEntry(name, ((applies, factory),), description, kind)
        return
    if kind != e.kind:
        raise ValueError(f"agent {name!r} is {e.kind}, a variant cannot be {kind}")
    _REGISTRY[name] = dataclasses.replace(e, variants=e.variants + ((applies, factory),))


def agent_entry(name: str) -> AgentEntry:
    """The registry entry of agent `name` (ValueError listing the names if there is none)."""
    _load_plugins()
    if name not in _REGISTRY:
        raise ValueError(f"unknown agent {name!r}; available: {sorted(_REGISTRY)}")
    return _REGISTRY[name]


def _load_plugins() -> None:
    # Modules that register agents on import; missing optional parts are skipped quietly
    # only when the module itself does not exist yet (never to hide an error inside it).
    import importlib
    import importlib.util

    for mod in ("baselines.classical", "baselines.sb3.zoo", "baselines.datasets.offline"):
        try:
            found = importlib.util.find_spec(mod) is not None
        except ModuleNotFoundError:
            found = False
        if found:
            importlib.import_module(mod)


def agent_names() -> list[str]:
    _load_plugins()
    return sorted(_REGISTRY)


def _applies(e: AgentEntry, c: EnvConstants) -> bool:
    # classical and built-in agents act on Box observations (the goal-frame error); a
    # goal-conditioned env's Dict observation is for the learned (MultiInput) policies
    if c.goal_conditioned and e.kind != "learned":
        return False
    return bool(e.applies(c))


def agents_for(constants: EnvConstants) -> list[AgentEntry]:
    _load_plugins()
    return [e for e in _REGISTRY.values() if _applies(e, constants)]


def make_agent(name: str, env: Any, **kwargs: Any) -> Agent:
    """Build agent `name` for `env` (a gym env, vector env, or an `EnvConstants`)."""
    e = agent_entry(name)
    c = env if isinstance(env, EnvConstants) else constants_of(env)
    if not _applies(e, c):
        ok = [a.name for a in agents_for(c)]
        raise ValueError(f"agent {name!r} does not apply to {c.env_id}; agents for it: {ok}")
    return e.factory(c, **kwargs)


register_agent("zero", ZeroAgent, lambda c: True, "u = 0 (baseline: no motion)", kind="builtin")
register_agent("random", RandomAgent, lambda c: True, "uniform random actions in the action bounds", kind="builtin")
