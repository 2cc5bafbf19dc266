"""Evaluation (SPEC §9): scenario episodes as a batch, their files and videos.

- :mod:`cuprl.evaluate.protocol`: the protocol's fixed facts (episodes per scenario, outcomes, batch);
- :mod:`cuprl.evaluate.episodes`: :func:`run_episodes`, the one episode runner (``cuprl evaluate`` and
  the training loop's evaluations), and :func:`evaluate`, any policy in a world's fixed scenario;
- :mod:`cuprl.evaluate.run`: :func:`evaluate_run` evaluates a trained run (defaults, depth off);
- :mod:`cuprl.evaluate.outputs`: ``summary.json``, ``episodes.csv``, ``trajectories.npz``;
- :mod:`cuprl.evaluate.video`: GIF / MP4 of episodes.

The command is ``cuprl evaluate`` (:mod:`cuprl.commands.evaluate`); its benchmark ``cuprl bench eval``
(:mod:`cuprl.bench.evaluation`).
"""

from cuprl._lazy import lazy_exports

__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "OUTCOMES": "cuprl.evaluate.protocol",
        "SCENARIOS": "cuprl.sim.world",
        "EpisodeResults": "cuprl.evaluate.episodes",
        "evaluate": "cuprl.evaluate.episodes",
        "run_episodes": "cuprl.evaluate.episodes",
        "summarize": "cuprl.evaluate.outputs",
        "wilson_interval": "cuprl.evaluate.outputs",
        "write_results": "cuprl.evaluate.outputs",
        "RunEvaluation": "cuprl.evaluate.run",
        "default_world": "cuprl.evaluate.run",
        "env_options": "cuprl.evaluate.run",
        "evaluate_run": "cuprl.evaluate.run",
    },
)
__all__ = [
    "EpisodeResults",
    "OUTCOMES",
    "RunEvaluation",
    "SCENARIOS",
    "default_world",
    "env_options",
    "evaluate",
    "evaluate_run",
    "run_episodes",
    "summarize",
    "wilson_interval",
    "write_results",
]
