"""The agents (SPEC §7): one SAC core; CUPRL and the baselines are configurations of it."""

from cuprl.agents.bench import SyntheticBatch, benchmark_update, synthetic_batch
from cuprl.agents.config import ALGORITHMS, AgentConfig, algorithm_config
from cuprl.agents.contrastive import ContrastiveHead, center_crop, contrastive_logits, crop, random_crop
from cuprl.agents.networks import Actor, Critic, IdentityEncoder, PixelEncoder
from cuprl.agents.sac import Agent, critic_loss

__all__ = [
    "ALGORITHMS",
    "Actor",
    "Agent",
    "AgentConfig",
    "ContrastiveHead",
    "Critic",
    "IdentityEncoder",
    "PixelEncoder",
    "SyntheticBatch",
    "algorithm_config",
    "benchmark_update",
    "center_crop",
    "contrastive_logits",
    "critic_loss",
    "crop",
    "random_crop",
    "synthetic_batch",
]
