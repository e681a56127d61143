"""The leaderboard runner: batched, resumable evaluation of (env, agent, suite) cells.

One *cell* is the evaluation of one agent on one env under one suite: all its episodes run
as one batch through the env's batched `observe` / `transition` (the kernels the single and
the vector env share, `envs/core.py`) and the agent's batched `predict`, over a fixed horizon
(no early termination on success, so final errors mean something).

Perturbations are evaluation options applied *outside* the agent, which sees only
observations (and its `EnvConstants`):
* obs_noise: the observation is formed from a noisy measurement of the true state;
* input_disturbance / input_gain: the input applied to the env differs from the agent's;
* params mismatch: the agent is built with `EnvConstants.params` scaled in one field;
* start_perturbation: the first observation is that of the nominal (planned) start, the true
  start is offset.
All random draws are made up front from the cell spec's `noise_seed`, so every agent of a
suite faces the same noise sequence.

Crash safety: each finished cell is one JSON file in `OUT/cells/`, written to a temporary file
and moved into place with `os.replace` (atomic on POSIX), carrying the suite hash, the agent
version and a SHA-256 of its payload. On a rerun, a cell whose file parses, matches the key,
the suite hash and the agent version and whose checksum verifies is reused; anything else
(missing, truncated, edited, stale) is recomputed.

Agent version: SHA-256 over the sources of the agent's package (every .py file in the
directory of the module defining its class, plus `baselines/agents.py`), the class's
`version` attribute if any, the factory kwargs, and the agent's `fingerprint()` if it defines
one (learned agents: the SHA-256 of their model file; an agent with a `model_path` attribute
that is a file gets that file hashed automatically), and the simulation code the cell ran on
(`simulation_version`: every .py file of the `nonholonomic_envs` package), so that a change to
an env, system or task also makes its old cells stale.

Distributed runs (`run_leaderboard(ray_address=...)`, `leaderboard --ray`) plan, reuse and
write cells with the same functions (`triage_cell`, `store_cell`) and evaluate each remaining
cell as a Ray task with `evaluate_cell` (`distributed.py`).
"""

from __future__ import annotations

import copy
import functools
import hashlib
import inspect
import json
import os
import sys
import tempfile
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable

import numpy as np

from baselines.agents import AgentEntry, EnvConstants, agents_for, constants_of, make_agent
from baselines.leaderboard import metrics as M
from baselines.leaderboard.suites import TOLERANCE_LEVELS, CellSpec, LeaderboardConfig, make_env, resolve

__all__ = [
    "Rollout",
    "CellResult",
    "CellStore",
    "RunStats",
    "rollout",
    "evaluate_cell",
    "agent_version",
    "plan_cells",
    "run_leaderboard",
    "triage_cell",
    "store_cell",
    "CELL_FORMAT",
]

CELL_FORMAT = "nonholonomic-envs leaderboard cell"
CELL_FORMAT_VERSION = 1
#: Subsampling of what a cell stores for the plots.
CURVE_POINTS = 201
TRAJ_POINTS = 401
TRAJ_RANDOM = 4


# ----- the batched rollout ------------------------------------------------------------------
@dataclass
class Rollout:
    """Recorded batch (see `metrics` for the shapes); end_reason: (B,) '' or why it ended."""

    t: np.ndarray
    q: np.ndarray
    e: np.ndarray
    u: np.ndarray
    alive: np.ndarray
    end_reason: np.ndarray


def _pad(v: tuple[float, ...] | None, size: int) -> np.ndarray | None:
    if v is None:
        return None
    a = np.zeros(size)
    a[: len(v)] = v
    return a


def plant_of(env):
    """The model the env integrates: `env.plant` (order-2 and dynamic envs) or `env.system`."""
    return getattr(env, "plant", None) or env.system


def configuration(env, x: np.ndarray) -> np.ndarray:
    """The configuration q of plant states x (x itself for kinematic envs)."""
    plant = plant_of(env)
    return plant.configuration(x) if hasattr(plant, "configuration") else np.asarray(x, dtype=float)


def _scaled(value: Any, factor: float) -> Any:
    """factor * value for a number or, elementwise, for a tuple (e.g. the space robot's masses)."""
    if isinstance(value, (tuple, list)):
        return tuple(float(v) * factor for v in value)
    return value * factor


def agent_constants(env, spec: CellSpec) -> EnvConstants:
    """The constants an agent gets on this cell (the suite may give it a mismatched model)."""
    c = constants_of(env)
    p = spec.perturbation
    if p.params_scale:
        changes = {f: _scaled(getattr(c.params, f), s) for f, s in p.params_scale}
        c = c.replace(params=c.params.replace(**changes))
    return c


def rollout(env, agent, spec: CellSpec, progress: Callable[[int], None] | None = None) -> Rollout:
    """Run all episodes of `spec` as one batch with `agent` on the unwrapped `env`.

    The agent's first `predict` call has episode_start all True; episodes never end on success.
    An episode ends (its state is frozen, it fails at every tolerance) when it leaves the
    arena, reaches a model singularity, faults numerically or gets a non-finite action.
    """
    system = env.system
    plant = plant_of(env)
    B, T = spec.episodes, spec.horizon
    p = spec.perturbation
    rng = np.random.default_rng(spec.noise_seed)
    goals = spec.goals.copy()
    nominal = spec.starts.copy()
    size = nominal.shape[-1]
    m = plant.m
    # every random draw up front: identical for every agent (common random numbers)
    start_std = _pad(p.start_std, size)
    true_start = nominal if start_std is None else plant.wrap(nominal + rng.normal(size=(B, size)) * start_std)
    obs_std = _pad(p.obs_std, size)
    obs_noise = None if obs_std is None else rng.normal(size=(T, B, size)) * obs_std
    gain = None if p.input_gain is None else np.asarray(p.input_gain, dtype=float)
    bias = None
    u_noise = None
    if p.input_bias is not None:
        bias = rng.choice([-1.0, 1.0], size=(B, m)) * np.asarray(p.input_bias)
        u_noise = rng.normal(size=(T, B, m)) * np.asarray(p.input_noise)

    t = np.arange(T + 1) * env.dt
    q = np.empty((B, T + 1, size))
    u_rec = np.zeros((B, T, m))
    alive = np.ones((B, T + 1), dtype=bool)
    reason = np.array([""] * B, dtype=object)
    state = true_start.copy()
    q[:, 0] = state
    # a perturbed true start can itself be outside the arena or singular
    q0 = configuration(env, state)
    bad0 = np.asarray(env.task.out_of_bounds(q0)) | np.asarray(plant.singular(state))
    alive[:, 0] = ~bad0
    reason[bad0] = "invalid start"
    live = alive[:, 0].copy()
    start_flags = np.ones(B, dtype=bool)
    no_start = np.zeros(B, dtype=bool)
    for k in range(T):
        measured = nominal if (k == 0 and start_std is not None) else state
        if obs_noise is not None:
            measured = plant.wrap(measured + obs_noise[k])
        obs = env.observe(measured, goals, t[k])
        a, _ = agent.predict(obs, episode_start=start_flags if k == 0 else no_start, deterministic=True)
        a = np.asarray(a, dtype=float).reshape(B, m)
        finite = np.all(np.isfinite(a), axis=-1)
        if not finite.all():
            newly = live & ~finite
            reason[newly] = "non-finite action"
            live &= finite
        a = env.clip_action(np.where(finite[:, None], a, 0.0))
        a = np.where(live[:, None], a, 0.0)
        u_rec[:, k] = a
        applied = a
        if gain is not None:
            applied = applied * gain
        if bias is not None:
            applied = applied + np.where(live[:, None], bias + u_noise[k], 0.0)
        tr = env.transition(state, goals, t[k], applied)
        state = np.where(live[:, None], tr.state, state)
        ended = live & np.asarray(tr.terminated)
        if ended.any():
            for flag, label in ((tr.out_of_bounds, "out of bounds"), (tr.singular, system.singular_reason()), (tr.fault, "numerical fault")):
                hit = ended & np.asarray(flag) & (reason == "")
                reason[hit] = label
            live &= ~ended
        q[:, k + 1] = state
        alive[:, k + 1] = live
        if progress is not None:
            progress(1)
    e = np.asarray(env.task.error(configuration(env, q), goals[:, None, :]))
    return Rollout(t=t, q=q, e=e, u=u_rec, alive=alive, end_reason=reason)


# ----- metrics of a rollout -----------------------------------------------------------------
def _trail_points(env, q: np.ndarray) -> np.ndarray:
    """Drawer trail points (the path the renderer traces) for q (B, T+1, n) -> (B, T+1, d).

    Drawers define `trail_point(system, q)` for one configuration q (n,). Written with
    `q[..., i]` it also takes a batch (N, n); written with `q[i]` (as most are) it takes the
    coordinate-first batch (n, N) and returns (d, N). Either batched form is used when it
    reproduces the one-by-one result on a probe of rows; otherwise the drawer is called per row.
    """
    drawer = env.drawer
    B, T1, n = q.shape
    flat = q.reshape(-1, n)
    if drawer is None:
        return flat[:, :2].reshape(B, T1, -1)
    probe = flat[np.linspace(0, flat.shape[0] - 1, min(7, flat.shape[0])).astype(int)]
    one = np.asarray([np.asarray(drawer.trail_point(env.system, r), dtype=float) for r in probe])
    for call in (lambda x: drawer.trail_point(env.system, x), lambda x: np.asarray(drawer.trail_point(env.system, x.T)).T):
        try:
            got = np.asarray(call(probe), dtype=float)
        except Exception:  # a drawer written for one configuration only
            continue
        if got.shape == one.shape and np.array_equal(got, one):
            return np.asarray(call(flat), dtype=float).reshape(B, T1, -1)
    out = np.empty((flat.shape[0], one.shape[-1]))
    for i in range(flat.shape[0]):
        out[i] = drawer.trail_point(env.system, flat[i])
    return out.reshape(B, T1, -1)


def _success(env, x: np.ndarray, e: np.ndarray, mask: tuple[bool, ...], tol) -> np.ndarray:
    """The task's own success test (`is_success`, which a task may override) at tolerance `tol`.

    Tasks read their tolerances from `pos_tol` / `ang_tol`; a shallow copy with those replaced
    evaluates the same test at the suite's levels. Without them, the generic test of
    `metrics.within_tolerance` is used. At order 2 the env also requires the system at rest
    (`task.velocity_settled`, the env's own vel_tol at every level), as `transition` does.
    """
    task = env.task
    if hasattr(task, "pos_tol") and hasattr(task, "ang_tol"):
        t = copy.copy(task)
        t.pos_tol, t.ang_tol = tol.pos, tol.ang
        ok = np.asarray(t.is_success(e), dtype=bool)
    else:
        ok = M.within_tolerance(e, mask, tol.pos, tol.ang)
    plant = plant_of(env)
    if getattr(env, "order", 1) == 2 and hasattr(task, "velocity_settled") and hasattr(plant, "velocity"):
        ok = ok & np.asarray(task.velocity_settled(plant.velocity(x)), dtype=bool)
    return ok


def _finite_or_none(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


def cell_metrics(env, spec: CellSpec, ro: Rollout) -> tuple[dict[str, Any], dict[str, Any]]:
    """(scalar metrics for the CSV row, per-episode arrays / curves / trajectories for plots)."""
    system = env.system
    mask = tuple(bool(a) for a in system.angle_mask)
    qc = configuration(env, ro.q)
    err = np.asarray(env.task.error_norm(ro.e), dtype=float)  # (B, T+1), as info["error"]
    final_alive = ro.alive[:, -1]
    final_err = np.where(final_alive, err[:, -1], np.inf)
    ok = {tol.name: _success(env, ro.q, ro.e, mask, tol) & ro.alive for tol in spec.tolerances}
    success = {name: ok[name][:, -1] for name in ok}
    ttt = M.time_to_tolerance(ok["nominal"], ro.t)
    effort = M.control_effort(ro.u, env.dt)
    points = _trail_points(env, qc)
    plen = M.path_length(points)
    dk, di = spec.driving
    v = ro.u[..., di] if dk == "input" else ro.q[:, 1:, di]
    scale = spec.u_max[di] if dk == "input" else 1.0
    rev = M.motion_reversals(v, 1e-3 * scale)
    peak = M.peak_input(ro.u)
    resid = M.constraint_residual(system, qc, env.dt, ro.alive)
    sat = np.mean(np.any(np.abs(ro.u) >= np.asarray(spec.u_max) * (1 - 1e-9), axis=-1) & ro.alive[:, 1:]) if ro.u.size else 0.0
    init_err = err[:, 0]
    row = {
        "episodes": int(spec.episodes),
        "success_rate": float(np.mean(success["nominal"])),
        "success_rate_coarse": float(np.mean(success["coarse"])),
        "success_rate_fine": float(np.mean(success["fine"])),
        "final_error_median": M.quantile(final_err, 0.5),
        "final_error_p90": M.quantile(final_err, 0.9),
        "time_to_tol_median": M.quantile(ttt, 0.5),
        "effort_mean": float(np.mean(effort)),
        "path_length_mean": float(np.mean(plen)),
        "reversals_mean": float(np.mean(rev)),
        "peak_input": float(np.max(peak)) if peak.size else 0.0,
        "constraint_residual_max": float(np.max(resid)) if resid.size else 0.0,
        "saturation_frac": float(sat),
        "ended_early": float(np.mean(~final_alive)),
        "initial_error_median": M.quantile(init_err, 0.5),
        "horizon_s": float(spec.horizon * env.dt),
    }
    # plot data: error quantiles over time (failed episodes count at their frozen error)
    idx = np.unique(np.linspace(0, ro.t.size - 1, min(CURVE_POINTS, ro.t.size)).round().astype(int))
    e_sub = err[:, idx]
    curves = {
        "t": ro.t[idx].round(6).tolist(),
        "p10": np.quantile(e_sub, 0.1, axis=0).tolist(),
        "p50": np.quantile(e_sub, 0.5, axis=0).tolist(),
        "p90": np.quantile(e_sub, 0.9, axis=0).tolist(),
    }
    named = [i for i, nm in enumerate(spec.names) if not nm.startswith("random ")]
    rand = [i for i, nm in enumerate(spec.names) if nm.startswith("random ")][:TRAJ_RANDOM]
    tidx = np.unique(np.linspace(0, ro.t.size - 1, min(TRAJ_POINTS, ro.t.size)).round().astype(int))
    goal_pts = _trail_points(env, configuration(env, spec.goals)[:, None, :])[:, 0]
    trajectories = [
        {
            "name": spec.names[i],
            "points": np.round(points[i, tidx], 4).tolist(),
            "goal": np.round(goal_pts[i], 4).tolist(),
            "final_error": _finite_or_none(final_err[i]),
            "success": bool(success["nominal"][i]),
        }
        for i in named + rand
    ]
    reasons: dict[str, int] = {}
    for r in ro.end_reason:
        if r:
            reasons[r] = reasons.get(r, 0) + 1
    episodes = {
        "names": list(spec.names),
        "final_error": [_finite_or_none(x) for x in final_err],
        "time_to_tol": [_finite_or_none(x) for x in ttt],
        **{f"success_{name}": [bool(x) for x in success[name]] for name in TOLERANCE_LEVELS},
        "effort": effort.tolist(),
        "path_length": plen.tolist(),
        "reversals": rev.tolist(),
        "end_reasons": reasons,
    }
    return row, {"curves": curves, "trajectories": trajectories, "episodes": episodes}


# ----- agent versions -----------------------------------------------------------------------
_AGENTS_FILE = Path(inspect.getsourcefile(make_agent) or "")


def _sha_file(path: Path, h: "hashlib._Hash") -> None:
    h.update(str(path.name).encode())
    h.update(path.read_bytes())


@functools.lru_cache(maxsize=1)
def simulation_version() -> str:
    """SHA-256 (hex, 16 chars) of the sources of the `nonholonomic_envs` package (systems,
    tasks, envs, integrators, compiled kernels): what every cell's rollouts ran on."""
    import nonholonomic_envs

    root = Path(inspect.getsourcefile(nonholonomic_envs) or "").parent
    h = hashlib.sha256()
    for f in sorted(root.rglob("*.py")):
        h.update(str(f.relative_to(root)).encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


def agent_version(agent: Any, factory_kwargs: dict[str, Any] | None = None) -> str:
    """SHA-256 (hex, 16 chars) identifying the agent's code and data (see module docstring)."""
    h = hashlib.sha256()
    cls = type(agent)
    src = inspect.getsourcefile(cls)
    if src:
        p = Path(src)
        mod = sys.modules.get(cls.__module__)
        is_pkg_member = mod is not None and "." in cls.__module__ and (p.parent / "__init__.py").exists()
        files = sorted(p.parent.glob("*.py")) if is_pkg_member else [p]
        for f in files:
            _sha_file(f, h)
    if _AGENTS_FILE.is_file():
        _sha_file(_AGENTS_FILE, h)
    h.update(f"{cls.__module__}.{cls.__qualname__}".encode())
    h.update(str(getattr(agent, "version", "")).encode())
    h.update(json.dumps(factory_kwargs or {}, sort_keys=True, default=str).encode())
    fp = getattr(agent, "fingerprint", None)
    if callable(fp):
        h.update(str(fp()).encode())
    mp = getattr(agent, "model_path", None)
    if mp is not None and Path(str(mp)).is_file():
        _sha_file(Path(str(mp)), h)
    h.update(simulation_version().encode())
    return h.hexdigest()[:16]


# ----- cell files ---------------------------------------------------------------------------
def _safe(text: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "._+-" else "_" for ch in text)


def _checksum(payload: dict[str, Any]) -> str:
    return hashlib.sha256(json.dumps(payload, sort_keys=True, separators=(",", ":")).encode("utf-8")).hexdigest()


@dataclass
class CellResult:
    """One finished cell: key, hashes, and the payload (row, plot data, status)."""

    env_id: str
    agent: str
    suite: str
    suite_hash: str
    agent_version: str
    payload: dict[str, Any]

    @property
    def row(self) -> dict[str, Any]:
        return self.payload["row"]

    @property
    def ok(self) -> bool:
        return self.payload.get("status") == "ok"


class CellStore:
    """The `cells/` directory: one JSON file per (env, agent, suite), written atomically."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root) / "cells"

    def path(self, env_id: str, agent: str, suite: str) -> Path:
        return self.root / f"{_safe(env_id)}__{_safe(agent)}__{_safe(suite)}.json"

    def load(self, env_id: str, agent: str, suite: str, suite_hash: str, version: str) -> tuple[CellResult | None, str]:
        """(the cell, "") if a valid current cell exists, else (None, why it is not reused)."""
        p = self.path(env_id, agent, suite)
        if not p.exists():
            return None, "missing"
        try:
            d = json.loads(p.read_text(encoding="utf-8"))
            if d.get("format") != CELL_FORMAT or d.get("format_version") != CELL_FORMAT_VERSION:
                return None, "unknown format"
            if d.get("key") != {"env_id": env_id, "agent": agent, "suite": suite}:
                return None, "wrong key"
            if _checksum(d["payload"]) != d.get("checksum"):
                return None, "corrupt (checksum mismatch)"
        except (OSError, ValueError, KeyError, TypeError, AttributeError):
            return None, "corrupt (unreadable)"
        if d.get("suite_hash") != suite_hash:
            return None, "stale (suite definition changed)"
        if d.get("agent_version") != version:
            return None, "stale (agent or simulation code changed)"
        return CellResult(env_id, agent, suite, suite_hash, version, d["payload"]), ""

    def save(self, cell: CellResult) -> Path:
        self.root.mkdir(parents=True, exist_ok=True)
        p = self.path(cell.env_id, cell.agent, cell.suite)
        doc = {
            "format": CELL_FORMAT,
            "format_version": CELL_FORMAT_VERSION,
            "key": {"env_id": cell.env_id, "agent": cell.agent, "suite": cell.suite},
            "suite_hash": cell.suite_hash,
            "agent_version": cell.agent_version,
            "checksum": _checksum(cell.payload),
            "payload": cell.payload,
        }
        fd, tmp = tempfile.mkstemp(prefix=p.name + ".", suffix=".tmp", dir=self.root)
        try:
            with os.fdopen(fd, "w", encoding="utf-8") as fh:
                # json.dumps (C encoder) then one write: json.dump streams through the
                # pure-Python encoder, ~10x slower on a cell's plot data
                fh.write(json.dumps(doc, sort_keys=True, separators=(",", ":")))
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, p)
        except BaseException:
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise
        return p

    def clean_temporaries(self) -> int:
        """Remove temporary files left by a run killed while writing; returns how many."""
        if not self.root.exists():
            return 0
        n = 0
        for f in self.root.glob("*.tmp"):
            f.unlink(missing_ok=True)
            n += 1
        return n


# ----- one cell -------------------------------------------------------------------------------
def _variant_label(variant: dict[str, Any]) -> str:
    return ",".join(f"{k}={v}" for k, v in sorted(variant.items()))


def evaluate_cell(spec: CellSpec, agent_name: str, entry: AgentEntry, variant: dict[str, Any],
                  progress: Callable[[int], None] | None = None) -> tuple[dict[str, Any], str]:
    """(payload, agent version) of one cell; an exception inside the agent is recorded, not raised."""
    env = make_env(spec.env_id, {**spec.env_kwargs, **variant})
    t0 = time.perf_counter()
    c0 = time.process_time()
    version = "unbuilt"
    row: dict[str, Any] = {}
    extra: dict[str, Any] = {}
    try:
        agent = make_agent(agent_name, agent_constants(env, spec))
        version = agent_version(agent)
        ro = rollout(env, agent, spec, progress)
        row, extra = cell_metrics(env, spec, ro)
        status, message = "ok", ""
    except Exception as exc:  # the agent (or its interaction with the env) failed: record it
        row, extra = {}, {}
        status = "error"
        message = f"{type(exc).__name__}: {exc}\n" + traceback.format_exc(limit=8)
    finally:
        env.close()
    wall = time.perf_counter() - t0
    cpu = time.process_time() - c0
    payload = {
        "status": status,
        "message": message,
        "kind": entry.kind,
        "description": entry.description,
        "obs_variant": _variant_label(variant),
        "perturbation": spec.perturbation.describe(),
        "suite_description": spec.suite_description,
        "row": {**row, "wall_time": wall, "cpu_time": cpu},
        **extra,
    }
    return payload, version


# ----- planning a run -------------------------------------------------------------------------
@dataclass(frozen=True)
class PlannedCell:
    env_id: str
    agent: str
    suite: str
    kind: str
    entry: AgentEntry
    variant: dict[str, Any]


def _registered_env_ids() -> list[str]:
    from nonholonomic_envs.envs.registry import ENVS

    return [e.id for e in ENVS]


def applicable_agents(config: LeaderboardConfig, env_id: str) -> list[tuple[AgentEntry, dict[str, Any]]]:
    """(agent entry, observation variant) for every agent that applies to env_id.

    An agent is tried on the suite's env kwargs first, then on each observation variant
    (e.g. clock=True for a policy trained with clock features).
    """
    entry = config.env_entry(env_id)
    base = dict(entry.get("env_kwargs") or {})
    variants = [{}] + [dict(v) for v in entry.get("observation_variants") or []]
    found: dict[str, tuple[AgentEntry, dict[str, Any]]] = {}
    for v in variants:
        env = make_env(env_id, {**base, **v})
        try:
            c = constants_of(env)
        finally:
            env.close()
        for a in agents_for(c):
            found.setdefault(a.name, (a, v))
    return [found[k] for k in sorted(found)]


def plan_cells(
    config: LeaderboardConfig,
    env_ids: Iterable[str] | None = None,
    agent_names: Iterable[str] | None = None,
    suites: Iterable[str] | None = None,
    include_builtins: bool = False,
    full: bool = False,
    kinds: Iterable[str] | None = None,
) -> tuple[list[PlannedCell], list[str]]:
    """(cells to evaluate, notes). Defaults: every registered env with an applicable
    non-builtin agent, every applicable non-builtin agent, every suite of the config.

    The default run leaves out the envs with `in_default_run: false` and, on each env, the
    agents its `full_run_agents` lists (cells too slow for the default run's budget); `full`
    takes both in, naming such an env (`env_ids`) takes it in, naming such an agent
    (`agent_names`) takes the agent in. `kinds` keeps only agents of those kinds (e.g.
    ("classical",): the default run's classical cells)."""
    from baselines.agents import agent_names as all_agent_names

    notes: list[str] = []
    suites = list(suites) if suites else config.suite_names
    for s in suites:
        if s not in config.suites:
            raise ValueError(f"unknown suite {s!r}; suites in {config.path}: {config.suite_names}")
    registered = _registered_env_ids()
    explicit_envs = bool(env_ids)
    if env_ids:
        env_ids = list(env_ids)
        for e in env_ids:
            if e not in registered:
                raise ValueError(f"unknown env id {e!r}; registered: {registered}")
    else:
        env_ids = registered
    wanted = list(agent_names) if agent_names else None
    if wanted:
        known = all_agent_names()
        for a in wanted:
            if a not in known:
                raise ValueError(f"unknown agent {a!r}; available: {known}")
    cells: list[PlannedCell] = []
    used: set[str] = set()
    for env_id in env_ids:
        if not (explicit_envs or full) and not config.env_entry(env_id).get("in_default_run", True):
            notes.append(f"{env_id}: in_default_run is false in {config.path}; skipped (name it with --envs, or run --full)")
            continue
        try:
            apps = applicable_agents(config, env_id)
        except Exception as exc:  # an env that cannot be built with the suite's kwargs
            if explicit_envs:
                raise ValueError(f"{env_id} cannot be evaluated: {type(exc).__name__}: {exc}") from exc
            notes.append(f"{env_id}: cannot be built with the suite's env kwargs ({type(exc).__name__}: {exc}); skipped")
            continue
        if wanted:
            chosen = [(a, v) for a, v in apps if a.name in wanted]
        else:
            chosen = [(a, v) for a, v in apps if include_builtins or a.kind != "builtin"]
            slow = set(config.env_entry(env_id).get("full_run_agents") or ())
            if slow and not full:
                left = sorted({a.name for a, _ in chosen} & slow)
                chosen = [(a, v) for a, v in chosen if a.name not in slow]
                if left:
                    notes.append(f"{env_id}: {', '.join(left)} only in the full run (full_run_agents in {config.path}; run --full or name them with --agents)")
        if kinds is not None:
            chosen = [(a, v) for a, v in chosen if a.kind in set(kinds)]
        if not chosen:
            notes.append(f"{env_id}: no applicable agent selected; skipped")
            continue
        for a, v in chosen:
            used.add(a.name)
            for s in suites:
                cells.append(PlannedCell(env_id, a.name, s, a.kind, a, v))
    for a in wanted or []:
        if a not in used:
            notes.append(f"agent {a!r} applies to none of the selected envs")
    return cells, notes


# ----- the whole run --------------------------------------------------------------------------
@dataclass
class RunStats:
    computed: list[tuple[str, str, str]] = field(default_factory=list)
    reused: list[tuple[str, str, str]] = field(default_factory=list)
    recomputed: dict[tuple[str, str, str], str] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    wall_time: float = 0.0
    #: the resolved spec of every (env_id, suite) of the run
    specs: dict[tuple[str, str], CellSpec] = field(default_factory=dict)


class _Progress:
    """tqdm bars over cells and over the steps of the current cell's batch (plain fallback)."""

    def __init__(self, total: int, enabled: bool) -> None:
        self.enabled = enabled
        self.total = total
        self.done = 0
        self.tqdm = None
        if enabled:
            try:
                from tqdm.auto import tqdm

                self.tqdm = tqdm
            except ImportError:  # pragma: no cover - tqdm ships with the train extra
                self.tqdm = None
        self.outer = self.tqdm(total=total, desc="cells", unit="cell", position=0, file=sys.stderr) if self.tqdm else None

    def cell(self, label: str, steps: int, episodes: int):
        if not self.enabled:
            return None
        if self.tqdm is not None:
            bar = self.tqdm(total=steps, desc=f"{label} ({episodes} episodes)", unit="step", leave=False, position=1, file=sys.stderr, mininterval=0.5)
            return bar
        print(f"[{self.done + 1}/{self.total}] {label}: {episodes} episodes x {steps} steps ...", file=sys.stderr, flush=True)
        return None

    def finish_cell(self, bar, label: str, status: str) -> None:
        self.done += 1
        if not self.enabled:
            return
        if bar is not None:
            bar.close()
        if self.outer is not None:
            self.outer.set_postfix_str(f"{label}: {status}")
            self.outer.update(1)
        else:
            print(f"[{self.done}/{self.total}] {label}: {status}", file=sys.stderr, flush=True)

    def close(self) -> None:
        if self.outer is not None:
            self.outer.close()


def run_leaderboard(
    config: LeaderboardConfig,
    out: str | Path,
    env_ids: Iterable[str] | None = None,
    agent_names: Iterable[str] | None = None,
    suites: Iterable[str] | None = None,
    episodes: int | None = None,
    include_builtins: bool = False,
    progress: bool = True,
    force: bool = False,
    log: Callable[[str], None] | None = None,
    ray_address: str | None | bool = False,
    plugins: Iterable[str] = (),
    full: bool = False,
    kinds: Iterable[str] | None = None,
) -> tuple[list[CellResult], RunStats]:
    """Evaluate (or reuse) every planned cell; return the cells in plan order and statistics.

    ray_address: False (default) runs the cells one after another in this process; None
    runs each cell as a Ray task on a local Ray instance (or on the one this process is
    already connected to); an address ("auto", "host:port") joins that cluster. `plugins`
    (MODULE or MODULE:FUNCTION) are what the workers import before evaluating a cell; see
    `baselines.leaderboard.distributed`. `full`: also the cells the default run leaves out
    (`plan_cells`).
    """
    if ray_address is not False:
        from baselines.leaderboard.distributed import run_leaderboard_ray

        return run_leaderboard_ray(
            config,
            out,
            env_ids=env_ids,
            agent_names=agent_names,
            suites=suites,
            episodes=episodes,
            include_builtins=include_builtins,
            progress=progress,
            force=force,
            log=log,
            address=ray_address,
            plugins=plugins,
            full=full,
        )
    t0 = time.perf_counter()
    cells, notes = plan_cells(config, env_ids, agent_names, suites, include_builtins, full, kinds)
    stats = RunStats(notes=notes)
    store = CellStore(out)
    store.clean_temporaries()
    versions: dict[tuple[str, str, str], str] = {}
    results: list[CellResult] = []
    bar = _Progress(len(cells), progress)
    try:
        for c in cells:
            spec, version, cached = triage_cell(c, config, episodes, store, stats, versions, force, log)
            label = f"{c.env_id} {c.agent} {c.suite}"
            if cached is not None:
                results.append(cached)
                bar.finish_cell(None, label, "cached")
                continue
            cbar = bar.cell(label, spec.horizon, spec.episodes)
            payload, built = evaluate_cell(spec, c.agent, c.entry, c.variant, cbar.update if cbar is not None else None)
            cell = store_cell(store, stats, c, spec, version, payload, built)
            results.append(cell)
            bar.finish_cell(cbar, label, f"{payload['row']['wall_time']:.2f} s" if cell.ok else "agent error")
            if not cell.ok and log:
                log(f"{label}: the agent failed: {payload['message'].splitlines()[0]}")
    finally:
        bar.close()
    stats.wall_time = time.perf_counter() - t0
    return results, stats


def triage_cell(
    c: PlannedCell,
    config: LeaderboardConfig,
    episodes: int | None,
    store: CellStore,
    stats: RunStats,
    versions: dict[tuple[str, str, str], str],
    force: bool,
    log: Callable[[str], None] | None,
) -> tuple[CellSpec, str, CellResult | None]:
    """(spec, agent version, the reusable cell or None) of a planned cell; records reuse in stats."""
    key = (c.env_id, c.agent, c.suite)
    spec = stats.specs.get((c.env_id, c.suite))
    if spec is None:
        spec = stats.specs[(c.env_id, c.suite)] = resolve(config, c.env_id, c.suite, episodes)
    version = _agent_version_for(c, spec, versions)
    if not force:
        cached, why = store.load(c.env_id, c.agent, c.suite, spec.hash, version)
        if cached is not None:
            stats.reused.append(key)
            return spec, version, cached
        if why != "missing":
            stats.recomputed[key] = why
            if log:
                log(f"{c.env_id} {c.agent} {c.suite}: {why}; recomputing")
    return spec, version, None


def store_cell(store: CellStore, stats: RunStats, c: PlannedCell, spec: CellSpec, version: str, payload: dict[str, Any], built: str) -> CellResult:
    """Write a computed cell atomically and record it in stats; returns it."""
    if built != version:  # the agent's code changed during the run: keep the new one
        version = built
    cell = CellResult(c.env_id, c.agent, c.suite, spec.hash, version, payload)
    store.save(cell)
    stats.computed.append((c.env_id, c.agent, c.suite))
    return cell


def _agent_version_for(c: PlannedCell, spec: CellSpec, cache: dict[tuple[str, str, str], str]) -> str:
    """The agent version without running it: build the agent once per (env, agent, model)."""
    key = (c.env_id, c.agent, _variant_label(c.variant) + "|" + spec.perturbation.describe())
    if key not in cache:
        env = make_env(c.env_id, {**spec.env_kwargs, **c.variant})
        try:
            agent = make_agent(c.agent, agent_constants(env, spec))
            cache[key] = agent_version(agent)
        except Exception:  # an agent that cannot be built: its cell records the error
            cache[key] = "unbuilt"
        finally:
            env.close()
    return cache[key]
