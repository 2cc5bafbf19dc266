"""Training (SPEC §9): settings, the loop, the run directory and its logs.

- :mod:`cuprl.train.config`: :class:`RunConfig` (the run's configuration tree), its presets, dotted
  ``--set`` overrides;
- :mod:`cuprl.train.loop`: :func:`train`, the act → step → store → update → evaluate → checkpoint loop;
- :mod:`cuprl.train.rundir`: the run directory's files, atomic checkpoints, :func:`load_agent`;
- :mod:`cuprl.train.logs`: ``metrics.csv``, TensorBoard and the progress bar.

The command is ``cuprl train`` (:mod:`cuprl.commands.train`); ``cuprl bench train`` times the loop
(:mod:`cuprl.bench.training`).
"""

from cuprl._lazy import lazy_exports

__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "PRESETS": "cuprl.train.config",
        "RunConfig": "cuprl.train.config",
        "Schedule": "cuprl.train.config",
        "config_dict": "cuprl.train.config",
        "config_from_dict": "cuprl.train.config",
        "make_config": "cuprl.train.config",
        "parse_value": "cuprl.train.config",
        "TrainingDivergedError": "cuprl.train.loop",
        "train": "cuprl.train.loop",
        "load_agent": "cuprl.train.rundir",
        "read_checkpoint": "cuprl.train.rundir",
    },
)
__all__ = [
    "PRESETS",
    "RunConfig",
    "Schedule",
    "TrainingDivergedError",
    "config_dict",
    "config_from_dict",
    "load_agent",
    "make_config",
    "parse_value",
    "read_checkpoint",
    "train",
]
