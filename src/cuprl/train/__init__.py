"""Training (SPEC §9): settings, the loop, the run directory and its logs.

- :mod:`cuprl.train.config`: :class:`TrainConfig`, the ``paper`` / ``tiny`` presets, ``--set`` overrides;
- :mod:`cuprl.train.loop`: :func:`train`, the act → step → store → update → evaluate → checkpoint loop;
- :mod:`cuprl.train.rundir`: the run directory's files, atomic checkpoints, :func:`load_agent`;
- :mod:`cuprl.train.logs`: ``metrics.csv``, TensorBoard and the progress bar.
"""

from cuprl.train.config import PRESETS, TrainConfig, config_dict, make_config, parse_value
from cuprl.train.loop import TrainingDivergedError, evaluate_episodes, train
from cuprl.train.rundir import load_agent, read_checkpoint

__all__ = [
    "PRESETS",
    "TrainConfig",
    "TrainingDivergedError",
    "config_dict",
    "evaluate_episodes",
    "load_agent",
    "make_config",
    "parse_value",
    "read_checkpoint",
    "train",
]
