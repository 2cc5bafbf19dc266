"""Evaluation (SPEC §9): scenario episodes as a batch, their files, videos and ``cuprl evaluate``.

- :mod:`cuprl.evaluate.episodes`: :func:`evaluate` runs any policy's episodes on the vector env;
- :mod:`cuprl.evaluate.run`: :func:`evaluate_run` evaluates a trained run (defaults, depth off);
- :mod:`cuprl.evaluate.outputs`: ``summary.json``, ``episodes.csv``, ``trajectories.npz``;
- :mod:`cuprl.evaluate.video`: GIF / MP4 of episodes; :mod:`cuprl.evaluate.bench`: ``cuprl bench eval``;
- :mod:`cuprl.evaluate.cli`: the command-line arguments.
"""

from cuprl.evaluate.episodes import OUTCOMES, SCENARIOS, EpisodeResults, evaluate
from cuprl.evaluate.outputs import summarize, wilson_interval, write_results
from cuprl.evaluate.run import RunEvaluation, default_world, env_options, evaluate_run

__all__ = [
    "OUTCOMES",
    "SCENARIOS",
    "EpisodeResults",
    "RunEvaluation",
    "default_world",
    "env_options",
    "evaluate",
    "evaluate_run",
    "summarize",
    "wilson_interval",
    "write_results",
]
