"""Training (SPEC §9): settings, the loop, the run directory and its logs.

- :mod:`cuprl.train.config`: :class:`RunConfig` (the run's configuration tree), its presets, dotted
  ``--set`` overrides;
- :mod:`cuprl.train.loop`: :func:`train`, the act → step → store → update → evaluate → checkpoint loop;
- :mod:`cuprl.train.rundir`: the run directory's files, atomic checkpoints, :func:`load_agent`;
- :mod:`cuprl.train.logs`: ``metrics.csv``, TensorBoard and the progress bar.
"""

from cuprl.train.config import (
    PRESETS,
    RunConfig,
    Schedule,
    config_dict,
    config_from_dict,
    make_config,
    parse_value,
)
from cuprl.train.loop import TrainingDivergedError, evaluate_episodes, train
from cuprl.train.rundir import load_agent, read_checkpoint

__all__ = [
    "PRESETS",
    "RunConfig",
    "Schedule",
    "TrainingDivergedError",
    "config_dict",
    "config_from_dict",
    "evaluate_episodes",
    "load_agent",
    "make_config",
    "parse_value",
    "read_checkpoint",
    "train",
]
