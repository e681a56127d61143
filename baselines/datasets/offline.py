"""Policies learned from the expert datasets: behaviour cloning and TD3+BC, as leaderboard agents.

Library choice. `imitation` 1.0.1 pins gymnasium ~0.29 / SB3 ~2.2 and `d3rlpy` 2.8.1 pins
gymnasium 1.0.0, so neither installs beside Gymnasium 1.4 and SB3 2.9. torchrl (0.15) does,
and its maintained offline objective `torchrl.objectives.TD3BCLoss` (Fujimoto & Gu, "A
minimalist approach to offline reinforcement learning", NeurIPS 2021) trains the offline-RL
agent here. torchrl has no behaviour-cloning objective, so BC is the short supervised loop
below: the mean-squared error between the policy's action and the expert's, both in the unit
box [-1, 1]^m (a = u / u_max), the usual deterministic BC (Pomerleau 1989; Bain & Sammut 1995).

Both learn the same network: observation -> standardised (dataset mean and std) -> MLP (ReLU)
-> tanh -> unit action -> u = u_max * a. An MLP of the observation is a smooth static feedback,
which Brockett's condition (Proposition 3 of §7.8) rules out as a stabilizer of the unicycle to
a point; cloning a discontinuous (`polar`) or time-varying (`hybrid` with the clock features
of `clock=True`) law tests exactly that.

Models: `baselines/datasets/models/<ENV_ID>/<name>/` holds `policy.pt` (a torch state dict,
loaded with `weights_only=True`) and `policy.json` (architecture, observation statistics, env
kwargs, dataset, training and evaluation record); `models/MANIFEST.json` has the SHA-256 of
every file (the zoo's check, `baselines.sb3.zoo.verify_file`), and every model it lists is a
registered learned agent under its name (e.g. `bc-polar`), applicable to the env ID and
variant (clock, dt, u_max) it was trained on.

    python -m baselines.datasets.offline train --dataset nonholonomic/Unicycle-v0/polar-v0 \\
        --root baselines/datasets/data --algo bc --name bc-polar [--steps N] [--seed S]
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import json
import sys
import time
from pathlib import Path
from typing import Any, Iterator, Sequence

import numpy as np

from baselines.agents import Agent, EnvConstants, register_agent

__all__ = ["MODELS_DIR", "OfflineAgent", "transitions", "fit_mse", "train_bc", "train_td3bc", "save_model", "add_to_manifest",
           "load_model", "main"]

MODELS_DIR = Path(__file__).resolve().parent / "models"
ALGOS = ("bc", "td3bc")


# ----- the network --------------------------------------------------------------------------------
def _zoom_module():
    import torch
    import torch.nn as nn

    class ZoomInput(nn.Module):
        """The standardised observation x with, for each scale s, tanh((o_k - o0_k) / s) of its
        first `dims` raw entries o_k (o = x std + mean; o0 the observation at zero error): the
        error at the resolution of the tolerances, which the standardised input (scaled by the
        whole episode's spread) resolves poorly in the last centimetres of an approach."""

        def __init__(self, mean: Any, std: Any, origin: Any, scales: Sequence[float]) -> None:
            super().__init__()
            dims = len(origin)
            self.register_buffer("mean", torch.as_tensor(np.asarray(mean, dtype=np.float32)[:dims]))
            self.register_buffer("std", torch.as_tensor(np.asarray(std, dtype=np.float32)[:dims]))
            self.register_buffer("origin", torch.as_tensor(np.asarray(origin, dtype=np.float32)))
            self.scales = [float(v) for v in scales]

        def forward(self, x: Any) -> Any:
            d = x[..., : self.origin.shape[0]] * self.std + self.mean - self.origin
            return torch.cat([x] + [torch.tanh(d / s) for s in self.scales], dim=-1)

    return ZoomInput


def build_policy(obs_dim: int, m: int, hidden: tuple[int, ...], zoom: dict[str, Any] | None = None):
    """MLP (ReLU) -> tanh on the standardised observation; `zoom` ({"origin": o0, "scales":
    [s, ...], "mean", "std"}): the zoomed error features of `ZoomInput` in front."""
    import torch.nn as nn

    layers: list[Any] = []
    d = obs_dim
    if zoom:
        layers.append(_zoom_module()(zoom["mean"], zoom["std"], zoom["origin"], zoom["scales"]))
        d = obs_dim + len(zoom["origin"]) * len(zoom["scales"])
    for h in hidden:
        layers += [nn.Linear(d, h), nn.ReLU()]
        d = h
    layers += [nn.Linear(d, m), nn.Tanh()]
    return nn.Sequential(*layers)


@contextlib.contextmanager
def _threads(n: int | None) -> Iterator[None]:
    """torch intra-op threads for the block: these networks are small, and on a shared machine
    more threads than free cores make each step many times slower."""
    import torch

    old = torch.get_num_threads()
    if n is not None:
        torch.set_num_threads(int(n))
    try:
        yield
    finally:
        torch.set_num_threads(old)


# ----- data ----------------------------------------------------------------------------------------
def transitions(dataset: Any) -> dict[str, np.ndarray]:
    """Flat (obs, action, reward, next_obs, terminated) arrays of a MinariDataset with Box
    observations; actions are physical inputs."""
    obs, act, rew, nxt, term = [], [], [], [], []
    for ep in dataset.iterate_episodes():
        o = np.asarray(ep.observations, dtype=np.float32)
        if o.ndim != 2:
            raise ValueError(f"{dataset.spec.dataset_id}: offline training needs Box observations")
        obs.append(o[:-1])
        nxt.append(o[1:])
        act.append(np.asarray(ep.actions, dtype=np.float32))
        rew.append(np.asarray(ep.rewards, dtype=np.float32))
        term.append(np.asarray(ep.terminations, dtype=np.float32))
    return {"obs": np.concatenate(obs), "action": np.concatenate(act), "reward": np.concatenate(rew),
            "next_obs": np.concatenate(nxt), "terminated": np.concatenate(term)}


def _u_max(dataset: Any) -> np.ndarray:
    space = dataset.spec.action_space
    if not np.allclose(-space.low, space.high):
        raise ValueError(f"{dataset.spec.dataset_id}: action box must be symmetric, got {space}")
    return np.asarray(space.high, dtype=np.float32)


# ----- behaviour cloning ---------------------------------------------------------------------------
def train_bc(dataset: Any, *, steps: int = 20000, batch_size: int = 512, lr: float = 1e-3,
             hidden: tuple[int, ...] = (256, 256), seed: int = 0, threads: int | None = 1) -> tuple[Any, dict[str, Any]]:
    """Deterministic BC: minimise |pi(o) - u/u_max|^2 over the dataset's (o, u) pairs by Adam."""
    with _threads(threads):
        return _train_bc(dataset, steps, batch_size, lr, hidden, seed)


def _standardised(dataset: Any) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray, np.ndarray]:
    """(transitions, observation mean, std, expert actions in the unit box u / u_max): what both
    learners train on; the mean and std are stored with the model for inference."""
    d = transitions(dataset)
    mean, std = d["obs"].mean(0), d["obs"].std(0) + 1e-6
    return d, mean, std, np.clip(d["action"] / _u_max(dataset), -1.0, 1.0)


def fit_mse(net: Any, x: Any, y: Any, *, steps: int, batch_size: int, lr: float, rng: np.random.Generator,
            curve_every: int) -> list[list[float]]:
    """Adam on the mean-squared error |net(x) - y|^2 over minibatches drawn by `rng` (x, y
    tensors: standardised observations, unit actions), the learning rate cosine-annealed to 0
    over `steps`; returns the loss curve [[step, loss], ...] every `curve_every` steps and at
    the last. The fit of BC here and of each DAgger iteration (`baselines.datasets.dagger`)."""
    import torch

    opt = torch.optim.Adam(net.parameters(), lr=lr)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=steps)
    curve = []
    for k in range(steps):
        idx = torch.as_tensor(rng.integers(0, len(x), batch_size))
        loss = torch.mean((net(x[idx]) - y[idx]) ** 2)
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
        if k % curve_every == 0 or k == steps - 1:
            curve.append([k, float(loss.detach())])
    return curve


def _train_bc(dataset: Any, steps: int, batch_size: int, lr: float, hidden: tuple[int, ...], seed: int):
    import torch

    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    d, mean, std, unit = _standardised(dataset)
    x = torch.as_tensor((d["obs"] - mean) / std)
    y = torch.as_tensor(unit)
    net = build_policy(x.shape[1], y.shape[1], hidden)
    t0 = time.perf_counter()
    losses = fit_mse(net, x, y, steps=steps, batch_size=batch_size, lr=lr, rng=rng, curve_every=500)
    with torch.no_grad():
        full = float(torch.mean((net(x) - y) ** 2))
    return net, {"algo": "bc", "steps": steps, "batch_size": batch_size, "lr": lr, "seed": seed,
                 "wall_time_s": round(time.perf_counter() - t0, 2), "transitions": int(len(x)),
                 "final_mse_unit_actions": full, "loss_curve": losses, "obs_mean": mean.tolist(), "obs_std": std.tolist()}


# ----- TD3+BC (torchrl) ----------------------------------------------------------------------------
def train_td3bc(dataset: Any, *, steps: int = 50000, batch_size: int = 256, lr: float = 3e-4, gamma: float = 0.99,
                alpha: float = 2.5, tau: float = 0.005, policy_delay: int = 2,
                hidden: tuple[int, ...] = (256, 256), seed: int = 0, threads: int | None = 1) -> tuple[Any, dict[str, Any]]:
    """TD3+BC with torchrl's `TD3BCLoss`: actor loss -lambda Q(o, pi(o)) + |pi(o) - a|^2 with
    lambda = alpha / mean|Q|, twin critics with target smoothing, delayed actor and target
    updates (Fujimoto & Gu 2021, their defaults: alpha 2.5, tau 0.005, delay 2, standardised
    observations)."""
    with _threads(threads):
        return _train_td3bc(dataset, steps, batch_size, lr, gamma, alpha, tau, policy_delay, hidden, seed)


def _import_torchrl() -> None:
    """Import torchrl without its process-wide side effect: on import it sets multiprocessing's
    start method to 'spawn', which would break the caller's later fork-based workers (e.g.
    gymnasium's AsyncVectorEnv with envs registered in this process). Nothing here uses
    torchrl's multiprocessing, so the caller's start method is restored."""
    import multiprocessing as mp
    import sys

    if "torchrl" in sys.modules:
        return
    before = mp.get_start_method(allow_none=True)
    import torchrl  # noqa: F401

    if mp.get_start_method(allow_none=True) != before:
        mp.set_start_method(before, force=True)


def _train_td3bc(dataset: Any, steps: int, batch_size: int, lr: float, gamma: float, alpha: float, tau: float,
                 policy_delay: int, hidden: tuple[int, ...], seed: int):
    _import_torchrl()
    import torch
    from tensordict import TensorDict
    from tensordict.nn import TensorDictModule
    from torchrl.data import Bounded
    from torchrl.modules import MLP, ValueOperator
    from torchrl.objectives import SoftUpdate, TD3BCLoss

    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    d, mean, std, unit = _standardised(dataset)
    o = torch.as_tensor((d["obs"] - mean) / std)
    o2 = torch.as_tensor((d["next_obs"] - mean) / std)
    a = torch.as_tensor(unit)
    r = torch.as_tensor(d["reward"])[:, None]
    done = torch.as_tensor(d["terminated"]).bool()[:, None]
    n_obs, m = o.shape[1], a.shape[1]
    net = build_policy(n_obs, m, hidden)
    actor = TensorDictModule(net, in_keys=["observation"], out_keys=["action"])
    critic = ValueOperator(MLP(in_features=n_obs + m, out_features=1, num_cells=list(hidden)),
                           in_keys=["observation", "action"])
    loss = TD3BCLoss(actor, critic, action_spec=Bounded(-1.0, 1.0, shape=(m,)), alpha=alpha)
    loss.make_value_estimator(gamma=gamma)
    target = SoftUpdate(loss, tau=tau)
    opt_actor = torch.optim.Adam(loss.actor_network_params.flatten_keys().values(), lr=lr)
    opt_critic = torch.optim.Adam(loss.qvalue_network_params.flatten_keys().values(), lr=lr)
    t0, curve = time.perf_counter(), []
    for k in range(steps):
        idx = torch.as_tensor(rng.integers(0, len(o), batch_size))
        td = TensorDict({"observation": o[idx], "action": a[idx],
                         "next": {"observation": o2[idx], "reward": r[idx], "done": done[idx], "terminated": done[idx]}},
                        batch_size=[batch_size])
        lq, _ = loss.qvalue_loss(td)
        opt_critic.zero_grad()
        lq.backward()
        opt_critic.step()
        if k % policy_delay == 0:
            la, _ = loss.actor_loss(td)
            opt_actor.zero_grad()
            la.backward()
            opt_actor.step()
            target.step()
        if k % 1000 == 0 or k == steps - 1:
            curve.append([k, float(lq.detach())])
    return net, {"algo": "td3bc", "steps": steps, "batch_size": batch_size, "lr": lr, "gamma": gamma, "alpha": alpha,
                 "tau": tau, "policy_delay": policy_delay, "seed": seed, "transitions": int(len(o)),
                 "wall_time_s": round(time.perf_counter() - t0, 2), "critic_loss_curve": curve,
                 "obs_mean": mean.tolist(), "obs_std": std.tolist()}


# ----- the agent -----------------------------------------------------------------------------------
class OfflineAgent(Agent):
    """A policy learned from a dataset (BC or TD3+BC): u = u_max tanh(MLP((o - mean) / std)).

    Deterministic and stateless; sees only the observation."""

    kind = "learned"

    def __init__(self, constants: EnvConstants, net: Any, obs_mean: np.ndarray, obs_std: np.ndarray, *,
                 name: str = "offline", model_path: Path | None = None, digest: str = "") -> None:
        super().__init__(constants)
        self.net = net.eval()
        self.obs_mean = np.asarray(obs_mean, dtype=np.float32)
        self.obs_std = np.asarray(obs_std, dtype=np.float32)
        self.name = name
        self.model_path = model_path
        self._digest = digest

    def fingerprint(self) -> str:
        return self._digest

    def act(self, obs: np.ndarray) -> np.ndarray:
        import torch

        x = torch.as_tensor(((obs - self.obs_mean) / self.obs_std).astype(np.float32))
        with torch.no_grad():
            a = self.net(x).numpy().astype(float)
        return a * self.constants.u_max


def save_model(net: Any, record: dict[str, Any], out_dir: Path) -> Path:
    import torch

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    torch.save(net.state_dict(), out_dir / "policy.pt")
    (out_dir / "policy.json").write_text(json.dumps(record, indent=1) + "\n")
    return out_dir


def add_to_manifest(models_dir: Path, entry: dict[str, Any]) -> None:
    """List the saved model `entry` (env_id, name, algo, dir, env_kwargs) in the manifest of
    `models_dir`, replacing an entry of the same directory, and re-hash every file."""
    from baselines.sb3.zoo import write_manifest

    manifest = Path(models_dir) / "MANIFEST.json"
    models = [m for m in (json.loads(manifest.read_text())["models"] if manifest.exists() else []) if m["dir"] != entry["dir"]]
    write_manifest(Path(models_dir), models + [entry])


def load_model(model_dir: Path, constants: EnvConstants, name: str, models_dir: Path = MODELS_DIR) -> OfflineAgent:
    """Verify the model's files against the manifest, then load it (weights only)."""
    import torch

    from baselines.sb3.zoo import verify_file

    model_dir = Path(model_dir)
    pt = verify_file(model_dir / "policy.pt", models_dir)
    meta_file = verify_file(model_dir / "policy.json", models_dir)
    meta = json.loads(meta_file.read_text())
    zoom = meta.get("zoom")
    if zoom:
        zoom = {**zoom, "mean": meta["train"]["obs_mean"], "std": meta["train"]["obs_std"]}
    net = build_policy(int(meta["obs_dim"]), int(meta["m"]), tuple(meta["hidden"]), zoom)
    net.load_state_dict(torch.load(pt, weights_only=True))
    h = hashlib.sha256(pt.read_bytes() + meta_file.read_bytes()).hexdigest()
    return OfflineAgent(constants, net, np.asarray(meta["train"]["obs_mean"]), np.asarray(meta["train"]["obs_std"]),
                        name=name, model_path=pt, digest=h)


# ----- registration: every model of the manifest is an agent ---------------------------------------
def _entries(models_dir: Path = MODELS_DIR) -> list[Any]:
    from baselines.sb3.zoo import ZooEntry

    p = Path(models_dir) / "MANIFEST.json"
    if not p.exists():
        return []
    return [ZooEntry(m["env_id"], m["name"], m["algo"], m["dir"], dict(m.get("env_kwargs") or {}))
            for m in json.loads(p.read_text())["models"]]


def _register(models_dir: Path = MODELS_DIR) -> None:
    names = sorted({e.name for e in _entries(models_dir)})
    for name in names:
        def applies(c: EnvConstants, name: str = name) -> bool:
            return any(e.name == name and e.matches(c) for e in _entries(models_dir))

        def make(c: EnvConstants, name: str = name, **_: Any) -> OfflineAgent:
            for e in _entries(models_dir):
                if e.name == name and e.matches(c):
                    return load_model(Path(models_dir) / e.dir, c, name, models_dir)
            raise ValueError(f"no {name} model for {c.env_id} (clock={c.clock})")

        algo = next(e.algo for e in _entries(models_dir) if e.name == name)
        how = {"bc": "behaviour cloning of an expert dataset", "td3bc": "TD3+BC (torchrl) of an expert dataset",
               "dagger": "DAgger: imitation of a classical agent on its own visited states"}[algo]
        register_agent(name, make, applies, f"{how} (baselines/datasets/models), deterministic", kind="learned")


_register()


# ----- command line --------------------------------------------------------------------------------
def train_and_save(dataset_id: str, algo: str, name: str, *, root: Path | None, steps: int | None, seed: int,
                   alpha: float | None = None, models_dir: Path = MODELS_DIR) -> dict[str, Any]:
    """Train `algo` on the dataset, save it as model `name` of its env, evaluate it on the fixed
    set (`baselines.sb3.train.evaluate_fixed_set`), re-hash the manifest."""
    import gymnasium as gym

    import nonholonomic_envs  # noqa: F401
    from baselines.agents import constants_of
    from baselines.datasets.collect import content_digest, load
    from baselines.sb3.train import evaluate_fixed_set

    if algo not in ALGOS:
        raise ValueError(f"algo must be one of {ALGOS}, got {algo!r}")
    ds = load(dataset_id, root=root)
    env_spec = ds.spec.env_spec
    kw = {k: v for k, v in (env_spec.kwargs or {}).items() if k != "terminate_on_success"}
    kwargs: dict[str, Any] = {} if steps is None else {"steps": int(steps)}
    if alpha is not None:
        if algo != "td3bc":
            raise ValueError("alpha is a TD3+BC parameter")
        kwargs["alpha"] = float(alpha)
    net, train = (train_bc if algo == "bc" else train_td3bc)(ds, seed=seed, **kwargs)
    env = gym.make(env_spec.id, **kw)
    c = constants_of(env)
    env.close()
    rec = {"env_id": env_spec.id, "env_kwargs": kw, "algo": algo, "dataset": dataset_id,
           "dataset_digest": content_digest(ds), "obs_dim": int(ds.spec.observation_space.shape[0]), "m": int(c.m),
           "hidden": [256, 256], "train": train,
           "command": f"python -m baselines.datasets.offline train --dataset {dataset_id} --algo {algo} --name {name}"
                      + (f" --steps {steps}" if steps is not None else "")
                      + (f" --alpha {alpha}" if alpha is not None else "") + f" --seed {seed}"}
    rel = f"{env_spec.id}/{name}"
    out = save_model(net, rec, Path(models_dir) / rel)
    agent = OfflineAgent(c, net, np.asarray(train["obs_mean"]), np.asarray(train["obs_std"]), name=name)
    rec["eval"] = evaluate_fixed_set(lambda o: agent.predict(o)[0], env_spec.id, kw, 100)
    save_model(net, rec, out)
    add_to_manifest(Path(models_dir), {"env_id": env_spec.id, "name": name, "algo": algo, "dir": rel, "env_kwargs": kw})
    return rec


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m baselines.datasets.offline")
    sub = p.add_subparsers(dest="cmd", required=True)
    t = sub.add_parser("train", help="train a BC or TD3+BC policy on a dataset and add it to the models")
    t.add_argument("--dataset", required=True)
    t.add_argument("--root", type=Path, default=None, help="datasets root (MINARI_DATASETS_PATH)")
    t.add_argument("--algo", choices=ALGOS, required=True)
    t.add_argument("--name", required=True)
    t.add_argument("--steps", type=int, default=None)
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--alpha", type=float, default=None, help="TD3+BC's alpha (default 2.5)")
    args = p.parse_args(argv)
    rec = train_and_save(args.dataset, args.algo, args.name, root=args.root, steps=args.steps, seed=args.seed,
                         alpha=args.alpha)
    ev = rec["eval"]
    print(f"{args.name}: {rec['train']['wall_time_s']} s training; fixed set {100 * ev['success_rate']:.0f} % success, "
          f"median final error {ev['median_final_error']:.3g}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
