"""The agents (SPEC §7): one SAC core; CUPRL and the baselines are configurations of it."""

from cuprl._lazy import lazy_exports

__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "ALGORITHMS": "cuprl.agents.config",
        "AgentConfig": "cuprl.agents.config",
        "algorithm_config": "cuprl.agents.config",
        "ContrastiveHead": "cuprl.agents.contrastive",
        "center_crop": "cuprl.agents.contrastive",
        "contrastive_logits": "cuprl.agents.contrastive",
        "crop": "cuprl.agents.contrastive",
        "random_crop": "cuprl.agents.contrastive",
        "Actor": "cuprl.agents.networks",
        "Critic": "cuprl.agents.networks",
        "IdentityEncoder": "cuprl.agents.networks",
        "PixelEncoder": "cuprl.agents.networks",
        "Agent": "cuprl.agents.sac",
        "critic_loss": "cuprl.agents.sac",
    },
)
__all__ = [
    "ALGORITHMS",
    "Actor",
    "Agent",
    "AgentConfig",
    "ContrastiveHead",
    "Critic",
    "IdentityEncoder",
    "PixelEncoder",
    "algorithm_config",
    "center_crop",
    "contrastive_logits",
    "critic_loss",
    "crop",
    "random_crop",
]
