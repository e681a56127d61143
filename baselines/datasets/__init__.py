"""Expert datasets (Minari) recorded from the suite's agents, and the policies learned from them.

`record` / `write_dataset` / `load`: see `baselines.datasets.collect`; behaviour cloning and
offline RL on those datasets: `baselines.datasets.offline`.
"""

from baselines.datasets.collect import DatasetError, Episodes, dataset_id, load, record, write_dataset

__all__ = ["DatasetError", "Episodes", "dataset_id", "load", "record", "write_dataset"]
