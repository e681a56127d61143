"""Leaderboard suites: `configs/leaderboard.yaml` resolved into fixed, hashable evaluation cells.

A *suite* is one evaluation condition (nominal, or one robustness perturbation). For each env,
the YAML fixes the env kwargs (hence the input bounds u_max and dt, the same for every agent),
the horizon, the chapter's named cases, the number of random starts and the tolerances.
`resolve(config, env_id, suite)` turns this into a `CellSpec`: the arrays of starts and goals
(drawn once with a seed derived from the config seed and the env ID, so every suite and every
agent of an env sees the same starts), the perturbation parameters, and a SHA-256 of all of it
(`CellSpec.hash`), which the runner stores in each cell file to detect stale results.

Envs without an entry in the YAML get a generic, still fixed and seeded definition
(`_FALLBACK_ENV`): the registered env's defaults, its registered episode limit as the
horizon, no named cases, and tolerances derived from the task's own pos_tol / ang_tol.
An entry with `in_default_run: false` is evaluated only when named with `--envs` or in the
full run (`--full`; for envs whose cells are too slow for the default run, e.g. the pymunk
twin); `full_run_agents: [names]` does the same for single agents of an env.
"""

from __future__ import annotations

import ast
import hashlib
import json
import math
import operator
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "LeaderboardConfig",
    "CellSpec",
    "Perturbation",
    "Tolerance",
    "TOLERANCE_LEVELS",
    "SUITE_KINDS",
    "OBSERVATION_OPTIONS",
    "load_config",
    "default_config_path",
    "resolve",
    "make_env",
    "parse_number",
]

#: Every env defines these three tolerance levels; `nominal` is the headline success rate.
TOLERANCE_LEVELS = ("coarse", "nominal", "fine")
#: The perturbation keys a suite may carry (at most one per suite).
SUITE_KINDS = ("obs_noise", "input_disturbance", "mismatch", "start_perturbation")
#: Env kwargs an observation variant may change: observation options only, never dynamics.
OBSERVATION_OPTIONS = ("clock", "clock_frequencies")
#: Bump when the meaning of a stored cell changes (metrics, rollout semantics).
EVAL_VERSION = 1

_FALLBACK_ENV: dict[str, Any] = {"env_kwargs": {}, "horizon": None, "cases": []}


def default_config_path() -> Path:
    """`configs/leaderboard.yaml` of the repository this package lives in."""
    return Path(__file__).resolve().parents[2] / "configs" / "leaderboard.yaml"


# ----- numbers written as expressions of pi ----------------------------------------------
_OPS = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul, ast.Div: operator.truediv, ast.Pow: operator.pow}


def parse_number(value: Any, name: str = "value") -> float:
    """A float from a number or an arithmetic expression of `pi` ("pi/3", "-2*pi/3")."""
    if isinstance(value, bool):
        raise ValueError(f"{name} must be a number, got {value!r}")
    if isinstance(value, (int, float)):
        return float(value)
    if not isinstance(value, str):
        raise ValueError(f"{name} must be a number or an expression of pi, got {value!r}")

    def ev(node: ast.AST) -> float:
        if isinstance(node, ast.Expression):
            return ev(node.body)
        if isinstance(node, ast.Constant) and isinstance(node.value, (int, float)) and not isinstance(node.value, bool):
            return float(node.value)
        if isinstance(node, ast.Name) and node.id == "pi":
            return math.pi
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
            v = ev(node.operand)
            return -v if isinstance(node.op, ast.USub) else v
        if isinstance(node, ast.BinOp) and type(node.op) in _OPS:
            return _OPS[type(node.op)](ev(node.left), ev(node.right))
        raise ValueError(f"{name}: {value!r} is not a number or an arithmetic expression of pi")

    try:
        tree = ast.parse(value.strip(), mode="eval")
    except SyntaxError as exc:
        raise ValueError(f"{name}: {value!r} is not a number or an arithmetic expression of pi") from exc
    out = ev(tree)
    if not math.isfinite(out):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return out


def _vector(value: Any, name: str, n: int | None = None) -> np.ndarray:
    if not isinstance(value, (list, tuple)):
        value = [value]
    arr = np.array([parse_number(v, name) for v in value], dtype=float)
    if n is not None and arr.shape != (n,):
        raise ValueError(f"{name} must have {n} entries, got {len(arr)}")
    return arr


# ----- config ------------------------------------------------------------------------------
@dataclass(frozen=True)
class Tolerance:
    """Success test: |linear part of e|_2 < pos and max |angle part of e| < ang."""

    name: str
    pos: float
    ang: float


@dataclass(frozen=True)
class Perturbation:
    """The resolved perturbation of a suite on one env (all vectors in physical units).

    kind: "none" or one of SUITE_KINDS.
    obs_std (n,): std of the noise added to the measured configuration.
    input_bias (m,), input_noise (m,): magnitude of the constant bias and std of the white
        noise added to the applied input.
    input_gain (m,): u_applied = input_gain * u (actuator calibration mismatch).
    params_scale: {field: factor}: the agent's model has field = factor * true value.
    start_std (n,): std of the offset between the planned and the true start.
    """

    kind: str = "none"
    obs_std: tuple[float, ...] | None = None
    input_bias: tuple[float, ...] | None = None
    input_noise: tuple[float, ...] | None = None
    input_gain: tuple[float, ...] | None = None
    params_scale: tuple[tuple[str, float], ...] | None = None
    start_std: tuple[float, ...] | None = None

    def describe(self) -> str:
        if self.kind == "none":
            return "none"
        parts = []
        for k in ("obs_std", "input_bias", "input_noise", "input_gain", "start_std"):
            v = getattr(self, k)
            if v is not None:
                parts.append(f"{k} = ({', '.join(f'{x:.3g}' for x in v)})")
        if self.params_scale is not None:
            parts.append("agent model: " + ", ".join(f"{f} x {s:.3g}" for f, s in self.params_scale))
        return "; ".join(parts)


@dataclass(frozen=True)
class LeaderboardConfig:
    """The parsed YAML (validated); `resolve` turns (env, suite) into a `CellSpec`."""

    seed: int
    episodes: int
    suites: dict[str, dict[str, Any]]
    envs: dict[str, dict[str, Any]]
    path: str = "<dict>"

    @property
    def suite_names(self) -> list[str]:
        return list(self.suites)

    def env_entry(self, env_id: str) -> dict[str, Any]:
        return self.envs.get(env_id, _FALLBACK_ENV)


def load_config(path: str | Path | None = None, data: dict[str, Any] | None = None) -> LeaderboardConfig:
    """Read and validate the suites YAML (or an already-parsed dict, for tests)."""
    if data is None:
        import yaml

        p = Path(path) if path is not None else default_config_path()
        if not p.exists():
            raise ValueError(f"leaderboard config {p} does not exist (pass --config FILE)")
        with open(p, encoding="utf-8") as fh:
            data = yaml.safe_load(fh)
        src = str(p)
    else:
        src = "<dict>"
    if not isinstance(data, dict):
        raise ValueError(f"{src}: the top level must be a mapping")
    unknown = set(data) - {"seed", "episodes", "suites", "envs"}
    if unknown:
        raise ValueError(f"{src}: unknown top-level key(s) {sorted(unknown)}; allowed: episodes, envs, seed, suites")
    seed = data.get("seed", 0)
    episodes = data.get("episodes", 64)
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise ValueError(f"{src}: seed must be an integer >= 0, got {seed!r}")
    if not isinstance(episodes, int) or isinstance(episodes, bool) or episodes < 0:
        raise ValueError(f"{src}: episodes must be an integer >= 0, got {episodes!r}")
    suites = data.get("suites") or {"nominal": {}}
    if not isinstance(suites, dict):
        raise ValueError(f"{src}: suites must be a mapping name -> definition")
    for name, s in suites.items():
        s = s or {}
        suites[name] = s
        kinds = [k for k in s if k in SUITE_KINDS]
        bad = set(s) - set(SUITE_KINDS) - {"description"}
        if bad:
            raise ValueError(f"{src}: suite {name!r} has unknown key(s) {sorted(bad)}; allowed: description, {', '.join(SUITE_KINDS)}")
        if len(kinds) > 1:
            raise ValueError(f"{src}: suite {name!r} combines perturbations {kinds}; give one per suite")
    envs = data.get("envs") or {}
    if not isinstance(envs, dict):
        raise ValueError(f"{src}: envs must be a mapping env_id -> definition")
    allowed_env = {"env_kwargs", "horizon", "cases", "tolerances", "driving_velocity", "mismatch", "observation_variants", "perturbations",
                   "in_default_run", "full_run_agents"}
    for env_id, e in envs.items():
        bad = set(e or {}) - allowed_env
        if bad:
            raise ValueError(f"{src}: env {env_id!r} has unknown key(s) {sorted(bad)}; allowed: {sorted(allowed_env)}")
        if not isinstance((e or {}).get("in_default_run", True), bool):
            raise ValueError(f"{src}: env {env_id!r}: in_default_run must be true or false, got {(e or {}).get('in_default_run')!r}")
        fra = (e or {}).get("full_run_agents", []) or []
        if not (isinstance(fra, list) and all(isinstance(a, str) for a in fra)):
            raise ValueError(f"{src}: env {env_id!r}: full_run_agents must be a list of agent names, got {fra!r}")
        for v in (e or {}).get("observation_variants", []) or []:
            badv = set(v) - set(OBSERVATION_OPTIONS)
            if badv:
                raise ValueError(
                    f"{src}: env {env_id!r}: observation_variants may only change {list(OBSERVATION_OPTIONS)}, got {sorted(badv)}"
                )
    return LeaderboardConfig(seed=seed, episodes=episodes, suites=suites, envs={k: (v or {}) for k, v in envs.items()}, path=src)


# ----- resolution ----------------------------------------------------------------------------
def make_env(env_id: str, env_kwargs: dict[str, Any]):
    """The unwrapped env of a cell: the suite's kwargs, episodes never end on success."""
    import gymnasium as gym

    import nonholonomic_envs  # noqa: F401  (registers the envs)

    kw = {k: _yaml_value(v) for k, v in env_kwargs.items()}
    kw["terminate_on_success"] = False
    return gym.make(env_id, **kw).unwrapped


def _yaml_value(v: Any) -> Any:
    # env kwargs may also use expressions of pi; lists become tuples (hashable, as gym likes)
    if isinstance(v, str):
        try:
            return parse_number(v)
        except ValueError:
            return v
    if isinstance(v, (list, tuple)):
        return tuple(_yaml_value(x) for x in v)
    return v


def _stable_int(text: str) -> int:
    return zlib.crc32(text.encode("utf-8"))


def _rng(seed: int, *keys: str) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([seed, *(_stable_int(k) for k in keys)]))


@dataclass(frozen=True)
class CellSpec:
    """Everything that defines the evaluation of any agent on (env_id, suite).

    starts, goals (B, n): the true episodes; names (B,): case name or "random k".
    env_kwargs: the fixed kwargs (terminate_on_success is always forced False).
    horizon: number of control steps; dt: control period (s).
    tolerances: the three `Tolerance` levels; driving: ("input"|"state", index) for reversals.
    perturbation: the suite's resolved `Perturbation`; noise_seed: seed of its random draws.
    observation_variants: alternative observation options for agents that need them.
    """

    env_id: str
    suite: str
    suite_description: str
    env_kwargs: dict[str, Any]
    horizon: int
    dt: float
    starts: np.ndarray
    goals: np.ndarray
    names: tuple[str, ...]
    tolerances: tuple[Tolerance, ...]
    driving: tuple[str, int]
    perturbation: Perturbation
    noise_seed: int
    observation_variants: tuple[dict[str, Any], ...] = ()
    u_max: tuple[float, ...] = ()
    hash: str = field(default="", compare=False)

    @property
    def episodes(self) -> int:
        return int(self.starts.shape[0])

    def tolerance(self, name: str) -> Tolerance:
        for t in self.tolerances:
            if t.name == name:
                return t
        raise KeyError(name)

    def definition(self) -> dict[str, Any]:
        """A JSON-able dict of the whole definition (what `hash` is computed from)."""
        return {
            "eval_version": EVAL_VERSION,
            "env_id": self.env_id,
            "suite": self.suite,
            "env_kwargs": {k: _jsonable(v) for k, v in sorted(self.env_kwargs.items())},
            "horizon": self.horizon,
            "dt": self.dt,
            "u_max": list(self.u_max),
            # repr of floats is exact, so a changed start distribution changes the hash
            "starts": [[repr(float(x)) for x in row] for row in self.starts],
            "goals": [[repr(float(x)) for x in row] for row in self.goals],
            "names": list(self.names),
            "tolerances": [[t.name, t.pos, t.ang] for t in self.tolerances],
            "driving": list(self.driving),
            "perturbation": {k: _jsonable(v) for k, v in self.perturbation.__dict__.items()},
            "noise_seed": self.noise_seed,
            "observation_variants": [dict(sorted(v.items())) for v in self.observation_variants],
        }


def _jsonable(v: Any) -> Any:
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, tuple):
        return [_jsonable(x) for x in v]
    if isinstance(v, list):
        return [_jsonable(x) for x in v]
    if isinstance(v, (np.floating, np.integer)):
        return v.item()
    return v


def _hash_definition(d: dict[str, Any]) -> str:
    return hashlib.sha256(json.dumps(d, sort_keys=True, separators=(",", ":")).encode("utf-8")).hexdigest()


def _per_coordinate(spec: dict[str, Any], angle_mask: tuple[bool, ...], name: str) -> tuple[float, ...]:
    """{linear: a, angle: b} or an explicit list -> one std per state coordinate."""
    if isinstance(spec, (list, tuple)):
        return tuple(_vector(spec, name, len(angle_mask)))
    if not isinstance(spec, dict) or set(spec) - {"linear", "angle"}:
        raise ValueError(f"{name} must be {{linear: s, angle: s}} or a list of {len(angle_mask)} numbers, got {spec!r}")
    lin = parse_number(spec.get("linear", 0.0), name)
    ang = parse_number(spec.get("angle", 0.0), name)
    if lin < 0 or ang < 0:
        raise ValueError(f"{name} must be >= 0, got {spec!r}")
    return tuple(ang if a else lin for a in angle_mask)


def _resolve_perturbation(kind: str | None, value: Any, env, env_entry: dict[str, Any]) -> Perturbation:
    sys = env.system
    plant = getattr(env, "plant", None) or sys
    # noise and offsets act on the configuration q; velocity states (order 2) get none
    mask = tuple(bool(a) for a in sys.angle_mask)
    m = plant.m
    u_max = np.asarray(env.u_max, dtype=float)
    if kind is None:
        return Perturbation()
    if kind == "obs_noise":
        return Perturbation(kind=kind, obs_std=_per_coordinate(value, mask, "obs_noise"))
    if kind == "start_perturbation":
        return Perturbation(kind=kind, start_std=_per_coordinate(value, mask, "start_perturbation"))
    if kind == "input_disturbance":
        if not isinstance(value, dict) or set(value) - {"bias", "noise"}:
            raise ValueError(f"input_disturbance must be {{bias: fraction, noise: fraction}}, got {value!r}")
        b = parse_number(value.get("bias", 0.0), "input_disturbance.bias")
        w = parse_number(value.get("noise", 0.0), "input_disturbance.noise")
        if b < 0 or w < 0:
            raise ValueError(f"input_disturbance fractions must be >= 0, got {value!r}")
        return Perturbation(kind=kind, input_bias=tuple(b * u_max), input_noise=tuple(w * u_max))
    if kind == "mismatch":
        # the env's own entry wins over the suite's fallback
        value = env_entry.get("mismatch", value)
        if not isinstance(value, dict) or len(value) != 1 or set(value) - {"input_gain", "params"}:
            raise ValueError(f"mismatch must be {{input_gain: [...]}} or {{params: {{field: factor}}}}, got {value!r}")
        if "input_gain" in value:
            g = value["input_gain"]
            gain = _vector(g, "mismatch.input_gain")
            if gain.shape == (1,) and m > 1:
                gain = np.full(m, gain[0])
            if gain.shape != (m,) or np.any(gain <= 0):
                raise ValueError(f"mismatch.input_gain must be {m} numbers > 0, got {g!r}")
            return Perturbation(kind=kind, input_gain=tuple(float(x) for x in gain))
        fields = type(sys.params).field_names()
        scale = []
        for f, s in value["params"].items():
            if f not in fields:
                raise ValueError(f"mismatch.params: {sys.name} has no parameter {f!r}; parameters: {list(fields)}")
            s = parse_number(s, f"mismatch.params.{f}")
            if s <= 0:
                raise ValueError(f"mismatch.params.{f} must be a factor > 0, got {s}")
            scale.append((f, s))
        return Perturbation(kind=kind, params_scale=tuple(scale))
    raise ValueError(f"unknown perturbation kind {kind!r}")


def _tolerances(entry: dict[str, Any], env) -> tuple[Tolerance, ...]:
    tol = entry.get("tolerances")
    if tol is None:
        p, a = float(env.task.pos_tol), float(env.task.ang_tol)
        tol = {"coarse": {"pos": 4 * p, "ang": 3 * a}, "nominal": {"pos": p, "ang": a}, "fine": {"pos": p / 5, "ang": a / 5}}
    if set(tol) != set(TOLERANCE_LEVELS):
        raise ValueError(f"tolerances must define exactly {list(TOLERANCE_LEVELS)}, got {sorted(tol)}")
    out = []
    for name in TOLERANCE_LEVELS:
        t = tol[name]
        pos, ang = parse_number(t.get("pos"), f"tolerances.{name}.pos"), parse_number(t.get("ang"), f"tolerances.{name}.ang")
        if pos <= 0 or ang <= 0:
            raise ValueError(f"tolerances.{name} must be > 0, got {t!r}")
        out.append(Tolerance(name, pos, ang))
    return tuple(out)


def resolve(config: LeaderboardConfig, env_id: str, suite: str, episodes: int | None = None) -> CellSpec:
    """The `CellSpec` of (env_id, suite); `episodes` overrides the number of random starts."""
    if suite not in config.suites:
        raise ValueError(f"unknown suite {suite!r}; suites in {config.path}: {config.suite_names}")
    entry = config.env_entry(env_id)
    env_kwargs = dict(entry.get("env_kwargs") or {})
    env = make_env(env_id, env_kwargs)
    try:
        sys = env.system
        n_random = config.episodes if episodes is None else int(episodes)
        if n_random < 0:
            raise ValueError(f"episodes must be >= 0, got {n_random}")
        starts, goals, names = [], [], []
        state_dim = int(np.shape(env.state)[-1])
        for c in entry.get("cases") or []:
            if set(c) - {"name", "state", "goal"} or "state" not in c:
                raise ValueError(f"{env_id}: a case is {{name, state, goal}}, got {c!r}")
            goal = env.task.validate_state(_vector(c.get("goal", env.task.goal.tolist()), "goal", sys.n), "goal")
            q0 = env.task.validate_state(_vector(c["state"], "state", sys.n), "state")
            # a case gives the configuration; plants with velocity states start at rest
            starts.append(np.concatenate([q0, np.zeros(state_dim - sys.n)]))
            goals.append(goal)
            names.append(str(c.get("name", f"case {len(names) + 1}")))
        # the same starts for every suite of the env (keys: seed, env id)
        rng = _rng(config.seed, env_id, "starts")
        for k in range(n_random):
            g, q = env.sample_reset(rng, None)
            goals.append(g)
            starts.append(q)
            names.append(f"random {k}")
        if not starts:
            raise ValueError(f"{env_id}: the suite has no episodes (no cases and episodes = 0)")
        horizon = entry.get("horizon")
        if horizon is None:
            spec = getattr(env, "spec", None)
            horizon = spec.max_episode_steps if spec is not None and spec.max_episode_steps else 400
        if not isinstance(horizon, int) or horizon < 1:
            raise ValueError(f"{env_id}: horizon must be an integer >= 1, got {horizon!r}")
        # default: the first input, or at order 2 the first velocity state (v_1 = the order-1 u_1)
        drv = entry.get("driving_velocity", {"input": 0} if getattr(env, "order", 1) == 1 else {"state": sys.n})
        if not isinstance(drv, dict) or len(drv) != 1 or set(drv) - {"input", "state"}:
            raise ValueError(f"{env_id}: driving_velocity must be {{input: i}} or {{state: i}}, got {drv!r}")
        (dkind, didx), = drv.items()
        limit = (getattr(env, "plant", None) or sys).m if dkind == "input" else state_dim
        if not isinstance(didx, int) or not 0 <= didx < limit:
            raise ValueError(f"{env_id}: driving_velocity.{dkind} must be an index in [0, {limit}), got {didx!r}")
        sdef = config.suites[suite]
        kinds = [k for k in sdef if k in SUITE_KINDS]
        kind = kinds[0] if kinds else None
        override = (entry.get("perturbations") or {}).get(suite)
        value = override if override is not None else (sdef.get(kind) if kind else None)
        pert = _resolve_perturbation(kind, value, env, entry)
        spec = CellSpec(
            env_id=env_id,
            suite=suite,
            suite_description=" ".join(str(sdef.get("description", suite)).split()),
            env_kwargs=env_kwargs,
            horizon=int(horizon),
            dt=float(env.dt),
            starts=np.asarray(starts, dtype=float),
            goals=np.asarray(goals, dtype=float),
            names=tuple(names),
            tolerances=_tolerances(entry, env),
            driving=(dkind, int(didx)),
            perturbation=pert,
            noise_seed=int(np.random.SeedSequence([config.seed, _stable_int(env_id), _stable_int(suite)]).generate_state(1)[0]),
            observation_variants=tuple(dict(v) for v in entry.get("observation_variants") or ()),
            u_max=tuple(float(x) for x in env.u_max),
        )
    finally:
        env.close()
    object.__setattr__(spec, "hash", _hash_definition(spec.definition()))
    return spec
