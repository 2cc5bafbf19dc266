"""The evaluation protocol's fixed facts (SPEC §9), importable without torch.

The scenario names are the worlds' (:data:`cuprl.sim.world.SCENARIOS`); what is here is how they are
flown and scored: the episodes per scenario, the outcomes, and how many env rows step together.
"""

from __future__ import annotations

DEFAULT_EPISODES = 1000
"""Test episodes per run and scenario *(paper)*."""
OUTCOMES = ("success", "collision", "timeout")
"""Episode outcomes, from the env's last event: arrived, collided, timeout."""
OUTCOME_OF_EVENT = {"arrived": "success", "collided": "collision", "timeout": "timeout"}
"""The outcome of an episode that ended on each env event (``info["event"]``)."""
DEFAULT_BATCH = 128
"""Env rows stepping together (ours): two of the camera's 64-view chunks (``CameraConfig.chunk_envs``), so
a compiled renderer sees one shape; on the 2-core CPU throughput is flat beyond N ~ 64, raise it on a GPU."""
