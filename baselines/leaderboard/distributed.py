"""The leaderboard on a Ray cluster: every (env, agent, suite) cell is one Ray task.

Backend of `nonholonomic-envs leaderboard --ray [ADDRESS]` (`run_leaderboard(ray_address=...)`).

Cells are independent and seeded (every random draw of a cell comes from its spec, see
`runner.rollout`), so they map one to one onto stateless Ray tasks:

* The driver plans the run exactly as the serial runner does (`runner.plan_cells`, the same
  spec resolution, agent versions and reuse check, `runner.triage_cell`), so a distributed run
  reuses the cells of a serial one and the other way round.
* Each remaining cell is submitted as a task (1 CPU) with its resolved `CellSpec`, the agent's
  name and observation variant, and the `--plugin` list. The worker imports the package itself
  (Gymnasium's registry and the agent registry are per process), imports the plugins (after
  putting the directory each plugin was found in on its `sys.path`, as Ray does for the
  driver's script directory), and runs `runner.evaluate_cell`, the serial code.
* The driver writes each cell as its task finishes, with the serial runner's atomic cell
  writer (`runner.store_cell` -> `CellStore.save`), so an interrupted distributed run resumes
  exactly like a serial one. A worker that dies mid-cell (killed, out of memory, its node lost)
  makes Ray retry the task (`MAX_RETRIES` system-failure retries); the driver maps each result
  back to its cell key and writes it once, so no cell is lost or counted twice. A cell whose
  retries are exhausted is not written (the error is reported; a rerun computes it).
* At most as many tasks are in flight as the cluster has CPUs (read again as cells finish, so
  nodes joining mid-run are used): the progress bar's "running" count is the cells being
  evaluated, "done" the cells finished (computed or reused).

Without an address a new local Ray instance is started with the machine's CPUs (and shut
down at the end); with one ("auto", "HOST:PORT" of `ray start --head`, "ray://HOST:10001")
the driver joins that cluster. A process already connected to Ray (`ray.init()` before the
call) uses its connection. Ray is an optional dependency (the `distributed` extra); nothing in
the default install imports it.
"""

from __future__ import annotations

import os
import socket
import sys
import time
from collections import deque
from pathlib import Path
from typing import Any, Callable, Iterable

from baselines.agents import AgentEntry
from baselines.leaderboard.runner import (
    CellResult,
    CellStore,
    PlannedCell,
    RunStats,
    evaluate_cell,
    plan_cells,
    store_cell,
    triage_cell,
)
from baselines.leaderboard.suites import CellSpec, LeaderboardConfig

__all__ = ["RAY_INSTALL_HINT", "ClusterError", "require_ray", "connect", "plugin_paths", "run_leaderboard_ray", "MAX_RETRIES"]

RAY_INSTALL_HINT = 'Ray is not installed; install the distributed extra: pip install -e ".[distributed]"'
#: Ray retries of a cell whose worker died (system failures; an agent's exception is a result).
MAX_RETRIES = 3


class ClusterError(RuntimeError):
    """Cells that could not be evaluated on the cluster (their retries were exhausted)."""


def require_ray():
    """The `ray` module, or a ValueError that says how to install it."""
    try:
        import ray
    except ImportError as exc:
        raise ValueError(f"{RAY_INSTALL_HINT} ({exc})") from exc
    return ray


def _check_reachable(address: str, timeout: float = 5.0) -> None:
    """Fail fast (instead of Ray's long GCS timeout) when HOST:PORT accepts no connection."""
    target = address[len("ray://"):] if address.startswith("ray://") else address
    host, sep, port = target.rpartition(":")
    if not sep or not port.isdigit():
        raise ValueError(f"--ray address must be 'auto', HOST:PORT or ray://HOST:PORT, got {address!r}")
    try:
        with socket.create_connection((host or "127.0.0.1", int(port)), timeout=timeout):
            pass
    except OSError as exc:
        raise ValueError(f"cannot reach a Ray cluster at {address!r} ({exc}); start one with `ray start --head` "
                         f"and pass the address it prints, or omit the address to start a local instance") from exc


def connect(address: str | None = None, num_cpus: int | None = None) -> bool:
    """Connect this process to Ray; True if it started (and so owns) the instance.

    address None: a new local instance with num_cpus (default: the machine's CPUs);
    "auto" or HOST:PORT or ray://HOST:PORT: join that cluster. Already connected: no-op.
    """
    ray = require_ray()
    if ray.is_initialized():
        return False
    import logging

    quiet = dict(logging_level=logging.WARNING, log_to_driver=False)
    if address is None:
        ray.init(address="local", num_cpus=num_cpus or os.cpu_count() or 1, include_dashboard=False, **quiet)
        return True
    if address != "auto":
        _check_reachable(address)
    try:
        ray.init(address=address, **quiet)
    except (ConnectionError, RuntimeError, TimeoutError) as exc:
        raise ValueError(f"cannot connect to the Ray cluster at {address!r}: {exc}") from exc
    return False


def plugin_paths(plugins: Iterable[str]) -> list[str]:
    """The sys.path directory each (already imported) plugin module was found in."""
    out: list[str] = []
    for spec in plugins:
        name = spec.partition(":")[0]
        mod = sys.modules.get(name)
        f = getattr(mod, "__file__", None)
        if not f:
            continue
        p = Path(f).resolve()
        depth = len(name.split(".")) - (0 if p.name == "__init__.py" else 1)
        root = str(p.parents[depth])
        if root not in out:
            out.append(root)
    return out


# ----- the worker side ------------------------------------------------------------------------
_LOADED_PLUGINS: set[str] = set()


def _prepare_worker(plugins: list[str], paths: list[str]) -> None:
    """Import the package and the plugins in this worker process (once per process)."""
    for p in paths:
        if p not in sys.path and os.path.isdir(p):
            sys.path.append(p)
    import nonholonomic_envs  # noqa: F401  (registers the envs in this process)
    from baselines.cli.leaderboard import load_plugin

    for spec in plugins:
        if spec not in _LOADED_PLUGINS:
            load_plugin(spec)
            _LOADED_PLUGINS.add(spec)


def evaluate_in_worker(spec: CellSpec, agent: str, kind: str, description: str, variant: dict[str, Any],
                       plugins: list[str], paths: list[str]) -> tuple[dict[str, Any], str, dict[str, Any]]:
    """The body of a cell task: (payload, agent version, where it ran)."""
    _prepare_worker(plugins, paths)
    entry = AgentEntry(agent, (), description, kind)  # evaluate_cell reads kind and description only
    payload, version = evaluate_cell(spec, agent, entry, variant)
    return payload, version, {"pid": os.getpid(), "host": socket.gethostname()}


# ----- the driver side ------------------------------------------------------------------------
class _RayProgress:
    """One bar over the cells: done (computed or reused) and running (in flight) cells."""

    def __init__(self, total: int, enabled: bool) -> None:
        self.enabled, self.total, self.done, self.bar = enabled, total, 0, None
        if enabled:
            try:
                from tqdm.auto import tqdm

                self.bar = tqdm(total=total, desc="cells", unit="cell", file=sys.stderr)
            except ImportError:  # pragma: no cover - tqdm ships with the train extra
                self.bar = None

    def update(self, finished: int, running: int, last: str = "") -> None:
        self.done += finished
        if not self.enabled:
            return
        if self.bar is not None:
            self.bar.set_postfix_str(f"running {running}" + (f", last: {last}" if last else ""), refresh=not finished)
            self.bar.update(finished)
        elif finished:
            print(f"[{self.done}/{self.total} done, {running} running] {last}", file=sys.stderr, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _capacity(ray) -> int:
    return max(1, int(ray.cluster_resources().get("CPU", 1)))


def run_leaderboard_ray(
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
    address: str | None = None,
    plugins: Iterable[str] = (),
    num_cpus: int | None = None,
    full: bool = False,
    kinds: Iterable[str] | None = None,
) -> tuple[list[CellResult], RunStats]:
    """`runner.run_leaderboard` with each computed cell a Ray task; same results, same files."""
    t0 = time.perf_counter()
    ray = require_ray()
    plugins = list(plugins)
    paths = plugin_paths(plugins)
    cells, notes = plan_cells(config, env_ids, agent_names, suites, include_builtins, full, kinds)
    stats = RunStats(notes=notes)
    store = CellStore(out)
    store.clean_temporaries()
    versions: dict[tuple[str, str, str], str] = {}
    by_key: dict[tuple[str, str, str], CellResult] = {}
    pending: deque[tuple[PlannedCell, CellSpec, str]] = deque()
    for c in cells:
        spec, version, cached = triage_cell(c, config, episodes, store, stats, versions, force, log)
        if cached is not None:
            by_key[(c.env_id, c.agent, c.suite)] = cached
        else:
            pending.append((c, spec, version))
    bar = _RayProgress(len(cells), progress)
    bar.update(len(by_key), 0, "reused" if by_key else "")
    failed: list[str] = []
    owned = False
    inflight: dict[Any, tuple[PlannedCell, CellSpec, str]] = {}
    try:
        if pending:
            owned = connect(address, num_cpus)
            task = ray.remote(num_cpus=1, max_retries=MAX_RETRIES, retry_exceptions=False)(evaluate_in_worker)
            cap = _capacity(ray)
            while pending or inflight:
                while pending and len(inflight) < cap:
                    c, spec, version = pending.popleft()
                    ref = task.options(name=f"cell {c.env_id} {c.agent} {c.suite}").remote(
                        spec, c.agent, c.kind, c.entry.description, dict(c.variant), plugins, paths)
                    inflight[ref] = (c, spec, version)
                bar.update(0, len(inflight))
                ready, _ = ray.wait(list(inflight), num_returns=1, timeout=1.0)
                for ref in ready:
                    c, spec, version = inflight.pop(ref)
                    key = (c.env_id, c.agent, c.suite)
                    label = " ".join(key)
                    try:
                        payload, built, _where = ray.get(ref)
                    except ray.exceptions.RayError as exc:  # retries exhausted, or the task itself raised
                        lines = [ln for ln in str(exc).strip().splitlines() if ln.strip()]
                        failed.append(f"{label}: {type(exc).__name__}: {lines[-1] if lines else ''}")
                        bar.update(1, len(inflight), f"{label}: lost")
                        continue
                    if key in by_key:  # one result per key, whatever Ray retried
                        raise ClusterError(f"{label}: evaluated twice")
                    cell = by_key[key] = store_cell(store, stats, c, spec, version, payload, built)
                    bar.update(1, len(inflight), f"{label}: {payload['row']['wall_time']:.2f} s" if cell.ok else f"{label}: agent error")
                    if not cell.ok and log:
                        log(f"{label}: the agent failed: {payload['message'].splitlines()[0]}")
                if ready:
                    cap = _capacity(ray)
    except BaseException:
        for ref in inflight:
            ray.cancel(ref, force=True)
        raise
    finally:
        bar.close()
        if owned:
            ray.shutdown()
    stats.wall_time = time.perf_counter() - t0
    if failed:
        raise ClusterError(f"{len(failed)} cell(s) could not be evaluated on the cluster (the finished cells are saved; "
                           "rerun to compute the rest):\n  " + "\n  ".join(failed))
    results = [by_key[(c.env_id, c.agent, c.suite)] for c in cells]
    return results, stats
