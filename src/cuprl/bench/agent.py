"""Agent benchmark (SPEC §10): the cost of one update against one encoder forward + backward.

``benchmark_update`` is what ``cuprl bench agent`` reports; ``synthetic_batch`` builds the random batch
it times (also used by the tests). Replay sampling is not timed here (:mod:`cuprl.bench.replay` does it).
"""

from __future__ import annotations

import platform
import statistics
import time
from dataclasses import dataclass
from typing import Any

import torch
from torch import Tensor

from cuprl.agents.config import ALGORITHMS, AgentConfig, algorithm_config
from cuprl.agents.sac import Agent
from cuprl.bench.machine import sync_device


@dataclass(frozen=True)
class SyntheticBatch:
    """A random batch with the fields :meth:`Agent.update` reads (the ``ReplayBatch`` ones, plus the
    range vectors of the state baseline). Stacks are contiguous tensors here, not views."""

    rgb: Tensor
    next_rgb: Tensor
    depth: Tensor
    next_depth: Tensor
    ranges: Tensor
    next_ranges: Tensor
    pose: Tensor
    next_pose: Tensor
    action: Tensor
    reward: Tensor
    done: Tensor
    weights: Tensor
    indices: Tensor

    def __len__(self) -> int:
        return self.indices.numel()


def synthetic_batch(
    cfg: AgentConfig,
    batch_size: int,
    pose_dim: int = 4,
    action_dim: int = 3,
    device: torch.device | str = "cpu",
    seed: int = 0,
) -> SyntheticBatch:
    """Random frames (uint8), poses, actions in [−1, 1], rewards, 10 % terminal, weights in (0, 1]."""
    g = torch.Generator().manual_seed(seed)
    b, k, s = batch_size, cfg.frame_stack, cfg.image_size

    def frames(channels: int) -> Tensor:
        return torch.randint(0, 256, (b, channels, s, s), generator=g, dtype=torch.uint8)

    rgb_frames, depth_frames = frames(3 * (k + 1)), frames(k + 1)
    fields = {
        "rgb": rgb_frames[:, :-3],
        "next_rgb": rgb_frames[:, 3:],
        "depth": depth_frames[:, :-1],
        "next_depth": depth_frames[:, 1:],
        "ranges": torch.rand(b, cfg.range_beams, generator=g) * 10,
        "next_ranges": torch.rand(b, cfg.range_beams, generator=g) * 10,
        "pose": torch.randn(b, pose_dim, generator=g),
        "next_pose": torch.randn(b, pose_dim, generator=g),
        "action": torch.rand(b, action_dim, generator=g) * 2 - 1,
        "reward": torch.randn(b, generator=g) * 0.1,
        "done": (torch.rand(b, generator=g) < 0.1).float(),
        "weights": torch.rand(b, generator=g).clamp_min(1e-3),
        "indices": torch.arange(b),
    }
    return SyntheticBatch(**{name: t.contiguous().to(device) for name, t in fields.items()})


def describe_device(device: torch.device) -> str:
    """The device in words, e.g. ``cuda: NVIDIA H100`` or ``cpu: x86_64 (2 threads, torch 2.13)``."""
    if device.type == "cuda":
        return f"cuda: {torch.cuda.get_device_name(device)} (torch {torch.__version__})"
    cpu = platform.processor() or platform.machine()
    return f"cpu: {cpu} ({torch.get_num_threads()} threads, torch {torch.__version__})"


def _timed(fn: Any, device: torch.device) -> float:
    sync_device(device)
    t0 = time.perf_counter()
    fn()
    sync_device(device)
    return time.perf_counter() - t0


def benchmark_update(
    algo: str = "cuprl",
    batch_size: int = 170,
    image_size: int = 100,
    device: torch.device | str = "cpu",
    repeats: int = 6,
    warmup: int = 2,
    seed: int = 0,
    **overrides: Any,
) -> dict[str, Any]:
    """Time ``repeats`` full updates of ``algo`` and ``repeats`` encoder forward + backward passes.

    Both run on the same synthetic batch and device; the encoder pass is the critic encoder's
    forward on the (cropped, when the algorithm crops) observation view plus a backward from the sum
    of its features. Updates alternate actor / no-actor steps as in training (use an even ``repeats``).
    Algorithms that crop get ``crop_size = image_size · 84 // 100`` (CURL's ratio) unless given.

    Returns:
        ``update_s`` (mean seconds per update), ``encoder_pass_s`` (mean seconds per encoder forward +
        backward; None for the state baseline, which has no encoder), ``ratio`` (update_s /
        encoder_pass_s, or None; target <= 2.0 for ``cuprl`` at the paper config), ``device`` (in
        words), and the settings: ``algo``, ``batch_size``, ``image_size``, ``encoder_px``,
        ``hidden_dim``, ``repeats``.
    """
    dev = torch.device(device)
    if ALGORITHMS.get(algo, {}).get("crop_size") is not None and "crop_size" not in overrides:
        overrides["crop_size"] = image_size * 84 // 100
    cfg = algorithm_config(algo, batch_size=batch_size, image_size=image_size, **overrides)
    agent = Agent(cfg, pose_dim=4, action_dim=3, device=dev, seed=seed)
    batch = synthetic_batch(cfg, batch_size, device=dev, seed=seed)

    step = iter(range(10**9))
    update_times = [_timed(lambda: agent.update(batch, next(step)), dev) for _ in range(warmup + repeats)]

    encoder = agent.critic.encoder
    pass_s = None
    if cfg.policy_input != "state":  # the state baseline has no encoder to compare with
        view = agent._training_views(batch, batch_size)[0]  # what the online encoder sees in the update

        def encoder_pass() -> None:
            encoder.zero_grad(set_to_none=True)
            encoder(view).sum().backward()

        pass_times = [_timed(encoder_pass, dev) for _ in range(warmup + repeats)]
        encoder.zero_grad(set_to_none=True)
        pass_s = statistics.fmean(pass_times[warmup:])
    update_s = statistics.fmean(update_times[warmup:])
    return {
        "algo": algo,
        "batch_size": batch_size,
        "image_size": image_size,
        "encoder_px": cfg.encoder_px,
        "hidden_dim": cfg.hidden_dim,
        "repeats": repeats,
        "update_s": update_s,
        "encoder_pass_s": pass_s,
        "ratio": None if pass_s is None else update_s / pass_s,
        "device": describe_device(dev),
    }


def bench_agent(
    algo: str = "cuprl",
    batch_size: int = 170,
    image_size: int = 100,
    capacity: int = 100_000,
    device: str = "auto",
    repeats: int = 4,
) -> dict[str, Any]:
    """``cuprl bench agent``: :func:`benchmark_update` and the replay's sampling (:mod:`cuprl.bench.replay`).

    Returns:
        ``update_s``, ``encoder_pass_s``, ``update_to_encoder_pass``, ``sample_ms``,
        ``bytes_per_transition``, the settings, ``device`` and ``machine``.
    """
    from cuprl.bench.machine import machine_info
    from cuprl.bench.replay import benchmark_sample
    from cuprl.envs.huauv_nav import resolve_device
    from cuprl.replay import ReplayConfig

    dev = resolve_device(device)
    agent_cfg = algorithm_config(algo)
    update = benchmark_update(algo, batch_size, image_size, dev, repeats=repeats)
    replay_cfg = ReplayConfig(
        capacity=capacity,
        prioritized=agent_cfg.prioritized,
        store_rgb=agent_cfg.reads_rgb,
        store_depth=agent_cfg.reads_depth,
    )
    ranges = agent_cfg.range_beams if agent_cfg.policy_input == "state" else 0
    sample = benchmark_sample(
        replay_cfg, (image_size, image_size), batch_size, device=dev, repeats=repeats * 5, ranges_dim=ranges
    )
    return {
        "benchmark": "agent",
        "algo": algo,
        "batch_size": batch_size,
        "image_size": image_size,
        "update_s": update["update_s"],
        "encoder_pass_s": update["encoder_pass_s"],
        "update_to_encoder_pass": update["ratio"],
        "sample_ms": sample["sample_ms"],
        "bytes_per_transition": sample["bytes_per_transition"],
        "replay_capacity": capacity,
        "prioritized": agent_cfg.prioritized,
        "device": str(dev),
        "machine": machine_info(dev),
    }
