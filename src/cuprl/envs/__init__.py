"""Gymnasium environments over the batched simulator."""

from __future__ import annotations


def register_envs() -> None:
    """Register ``cuprl/HUAUVNav-v0`` (single env and native vector entry point). Idempotent."""
    import gymnasium

    if "cuprl/HUAUVNav-v0" in gymnasium.registry:
        return
    gymnasium.register(
        id="cuprl/HUAUVNav-v0",
        entry_point="cuprl.envs.huauv_nav:HUAUVNavEnv",
        vector_entry_point="cuprl.envs.huauv_nav:HUAUVNavVectorEnv",
        max_episode_steps=None,
    )
