"""The export check: an exported policy must act as the PyTorch agent does, on real observations.

:func:`check_export` compares :meth:`ExportedPolicy.act <cuprl.deploy.runtime.ExportedPolicy.act>` with
``Agent.act(obs, deterministic=True)`` on observations recorded in the run's own world
(:func:`record_observations`): a few envs whose starts alternate air / water, the agent acting, so the
images cover both media. ONNX Runtime and PyTorch use different convolution kernels; on the paper's
network the actions agree to ~1e-6, and 1e-4 is the accepted difference (issue 6).
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from typing import Any

import numpy as np
import torch

from cuprl.deploy.runtime import ExportError, ParityError, load_policy

RECORD_ENVS, RECORD_STEPS = 4, 12
"""Parity observations: 4 envs (starts alternate air / water by env) for 12 steps each, plus the resets."""
RECORD_SEED_OFFSET = 300_000
"""The parity env's seed is the run's seed + this (away from the training and evaluation seeds)."""


def record_observations(
    run_dir: str | os.PathLike, steps: int = RECORD_STEPS, num_envs: int = RECORD_ENVS
) -> dict[str, np.ndarray]:
    """Observations from the run's world, with the run's agent acting deterministically.

    The envs' starts alternate air / water (simulator), so the records cover both media and a medium
    change when the agent crosses the surface.

    Returns:
        ``rgb`` (M, 3k, H, W) uint8, ``depth`` (M, k, H, W) uint8, ``pose`` (M, P) float32 and ``medium``
        (M,) ``"air"`` / ``"water"``; M = num_envs · (steps + 1) (the resets included).
    """
    from cuprl.train import load_agent

    cfg, agent, _ = load_agent(run_dir, device="cpu")
    return _record(cfg, agent, steps, num_envs)


def _record(cfg: Any, agent: Any, steps: int, num_envs: int) -> dict[str, np.ndarray]:
    import gymnasium

    import cuprl  # noqa: F401  (registers cuprl/HUAUVNav-v0)

    env = gymnasium.make_vec(
        "cuprl/HUAUVNav-v0",
        num_envs=num_envs,
        vectorization_mode="vector_entry_point",
        device="cpu",
        **cfg.env_kwargs(),
    )
    records: dict[str, list[np.ndarray]] = {"rgb": [], "depth": [], "pose": [], "medium": []}
    try:
        obs, info = env.reset_tensor(seed=cfg.seed + RECORD_SEED_OFFSET)
        for i in range(steps + 1):
            for key in ("rgb", "depth", "pose"):
                if getattr(obs, key) is not None:  # the run's env renders only what the policy reads
                    records[key].append(getattr(obs, key).numpy().copy())
            records["medium"].append(np.asarray(info["medium"]))
            if i < steps:
                obs, _, _, _, info = env.step_tensor(agent.act(obs, deterministic=True))
    finally:
        env.close()
    return {key: np.concatenate(value) for key, value in records.items() if value}


def check_export(
    run_dir: str | os.PathLike,
    path: str | os.PathLike,
    observations: Mapping[str, np.ndarray] | None = None,
    atol: float = 1e-4,
) -> float:
    """The max |exported action − ``Agent.act(obs, deterministic=True)``| over recorded observations.

    Args:
        run_dir: the run the file was exported from. path: the exported file.
        observations: batched ``rgb`` / ``depth`` / ``pose`` arrays (as the env gives them); None records
            them with :func:`record_observations`.
        atol: the largest difference accepted.

    Raises:
        ParityError: the difference exceeds ``atol``.
        ExportError: the file was exported from a run of another algorithm, image size or pose.
    """
    from cuprl.train import load_agent

    policy = load_policy(path)
    cfg, agent, step = load_agent(run_dir, device="cpu")
    meta = policy.metadata
    mine = {"algo": cfg.algo, "image_size": cfg.image_size, "pose_dim": agent.pose_dim}
    clash = {k: (meta.get(k), v) for k, v in mine.items() if meta.get(k) != v}
    if clash:
        raise ExportError(f"{path} was not exported from {run_dir}: (file, run) differ in {clash}")
    obs = observations if observations is not None else _record(cfg, agent, RECORD_STEPS, RECORD_ENVS)
    name = policy.input_name
    if name not in obs or "pose" not in obs:
        raise ExportError(f"check_export: observations need '{name}' and 'pose', got {sorted(obs)}")
    image, pose = np.asarray(obs[name]), np.asarray(obs["pose"], np.float32)
    expected = agent.act({name: torch.from_numpy(image), "pose": torch.from_numpy(pose)}, deterministic=True)
    diff = float(np.abs(policy.act(image, pose) - expected.numpy()).max())
    if not diff <= atol:
        raise ParityError(
            f"{path}: exported actions differ from the PyTorch agent's by {diff:.3g} > atol={atol:g} on "
            f"{len(pose)} observations (checkpoint step {step}); the export is not faithful"
        )
    return diff
