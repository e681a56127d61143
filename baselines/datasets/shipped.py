"""The datasets shipped in `baselines/datasets/data/` (a Minari datasets root), and how to
regenerate them bit for bit: every one is a batched recording (`collect.record`) of a
deterministic classical agent from seeded starts, so the same code gives the same arrays.

    python -m baselines.datasets.shipped [DIR]      # rewrite them under DIR (default: data/)

`tests/learned/test_datasets.py` regenerates them and compares their content digests (every array and
the reference scores) with the shipped files.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

__all__ = ["DATA_DIR", "SHIPPED", "Shipped", "regenerate"]

DATA_DIR = Path(__file__).resolve().parent / "data"


@dataclass(frozen=True)
class Shipped:
    env_id: str
    agent: str
    episodes: int
    seed: int
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    name: str | None = None

    @property
    def dataset_id(self) -> str:
        from baselines.datasets.collect import dataset_id

        return dataset_id(self.env_id, self.name or self.agent)

    @property
    def command(self) -> str:
        kw = " ".join(f"{k}={v}" for k, v in self.env_kwargs.items())
        return (f"nonholonomic-envs dataset {self.env_id} --agent {self.agent} --episodes {self.episodes} "
                f"--seed {self.seed}" + (f" --env-kwargs {kw}" if kw else "") + (f" --name {self.name}" if self.name else ""))


# Seeds from 10000 on: disjoint from the leaderboard's suites (their own seeded draws) and from
# the zoo's fixed evaluation set (seeds 1000000 + k). Episodes do not end on success, so the
# expert's behaviour at the goal is in the data.
_KW = {"terminate_on_success": False}
SHIPPED = (
    Shipped("Unicycle-v0", "polar", 100, 10000, _KW),
    Shipped("Unicycle-v0", "hybrid", 100, 10000, {**_KW, "clock": True}, name="hybrid-clock"),
    Shipped("SpaceRobot-v0", "holonomy", 50, 10000, _KW),
    Shipped("CarLike-v0", "parking", 100, 10000, _KW),
    Shipped("UnicycleDynamic-v0", "polar+lift", 200, 10000, _KW, name="polar-lift"),
)


def regenerate(item: Shipped, root: str | Path = DATA_DIR) -> Any:
    from baselines.datasets.collect import record, write_dataset

    rec = record(item.env_id, item.agent, item.episodes, seed=item.seed, env_kwargs=dict(item.env_kwargs))
    return write_dataset(rec, root=root, name=item.name)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    root = Path(argv[0]) if argv else DATA_DIR
    for item in SHIPPED:
        ds = regenerate(item, root)
        print(f"{item.dataset_id}: {ds.total_episodes} episodes, {ds.total_steps} steps  ({item.command})")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
