"""Replay micro-benchmark for ``cuprl bench agent``: sample latency and bytes per stored transition."""

from __future__ import annotations

import statistics
import time
from typing import Any

import torch

from cuprl.bench.machine import sync_device
from cuprl.config import replace
from cuprl.replay.buffer import ReplayBuffer, ReplayConfig
from cuprl.replay.sampler import combine_td_errors


def benchmark_sample(
    cfg: ReplayConfig | None = None,
    image_hw: tuple[int, int] = (100, 100),
    batch_size: int = 170,
    num_envs: int = 16,
    device: str | torch.device = "cpu",
    repeats: int = 30,
    episode_steps: int = 1000,
    seed: int = 0,
    ranges_dim: int = 0,
) -> dict[str, Any]:
    """Fill a buffer to capacity through :meth:`ReplayBuffer.add`, then time sampling and updates.

    Args:
        cfg: replay settings (default: the paper's, capacity 100 000, prioritized, RGB and depth).
        image_hw: frame size (paper: 100 x 100).
        batch_size: transitions per sample (ref code: 170).
        num_envs: envs writing per ``add`` (filling speed only; sampling costs the same for any N).
        device: where the buffer lives.
        repeats: timed samples (after two warm-up calls).
        episode_steps: episode length while filling (truncated every so many steps; paper: 1000).
        ranges_dim: beams of a stored range-sensor vector (20 for the state-based ``sac``; 0: none).

    Returns:
        ``sample_ms`` (median of ``repeats`` calls reusing the previous batch's frame memory via
        ``out=``), ``sample_ms_min``, ``sample_fresh_ms`` (median without ``out=``, allocating new frame
        tensors each call), ``update_ms`` (one ``update_priorities``), ``add_ms`` (one ``add`` of
        ``num_envs`` rows), ``bytes_per_transition``, ``buffer_bytes``, and the settings.
    """
    cfg = cfg if cfg is not None else ReplayConfig()
    device = torch.device(device)
    buf = ReplayBuffer(
        cfg,
        image_hw,
        pose_dim=4,
        action_dim=3,
        num_envs=num_envs,
        device=device,
        seed=seed,
        ranges_dim=ranges_dim,
    )
    gen = torch.Generator(device=device).manual_seed(seed)
    h, w = image_hw
    pool = 8  # distinct frames cycled while filling (content does not change the gather's cost)
    rgb = torch.randint(0, 256, (pool, num_envs, 3, h, w), dtype=torch.uint8, device=device, generator=gen)
    depth = torch.randint(0, 256, (pool, num_envs, 1, h, w), dtype=torch.uint8, device=device, generator=gen)
    pose = torch.randn(num_envs, 4, device=device, generator=gen)
    ranges = torch.rand(num_envs, ranges_dim, device=device, generator=gen) * 10
    action = torch.rand(num_envs, 3, device=device, generator=gen) * 2 - 1
    reward = torch.randn(num_envs, device=device, generator=gen)
    no = torch.zeros(num_envs, dtype=torch.bool, device=device)

    def obs(i: int) -> dict[str, torch.Tensor]:
        return {"rgb_frame": rgb[i % pool], "depth_frame": depth[i % pool], "pose": pose, "ranges": ranges}

    buf.add(obs(0))
    steps = buf.capacity_per_env
    add_times = []
    for i in range(1, steps):
        truncated = no | ((i % episode_steps) == 0)
        t0 = time.perf_counter()
        buf.add(obs(i), action, reward, no, truncated)
        sync_device(device)
        add_times.append(time.perf_counter() - t0)

    def timed(fn) -> list[float]:
        fn()
        fn()
        out = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            fn()
            sync_device(device)
            out.append(1e3 * (time.perf_counter() - t0))
        return out

    state = {"batch": buf.sample(batch_size)}

    def sample_reuse() -> None:
        state["batch"] = buf.sample(batch_size, out=state["batch"])

    reuse = timed(sample_reuse)
    fresh = timed(lambda: buf.sample(batch_size))
    batch = state["batch"]
    td = combine_td_errors(torch.randn(batch_size, device=device), torch.randn(batch_size, device=device))
    update = timed(lambda: buf.update_priorities(batch.indices, td, batch.sampled_at))
    return {
        "device": str(device),
        "threads": torch.get_num_threads(),
        "capacity": cfg.capacity,
        "image_hw": list(image_hw),
        "batch_size": batch_size,
        "num_envs": num_envs,
        "prioritized": cfg.prioritized,
        "store_rgb": cfg.store_rgb,
        "store_depth": cfg.store_depth,
        "transitions": len(buf),
        "sample_ms": statistics.median(reuse),
        "sample_ms_min": min(reuse),
        "sample_fresh_ms": statistics.median(fresh),
        "update_ms": statistics.median(update),
        "add_ms": 1e3 * statistics.median(add_times) if add_times else float("nan"),
        "bytes_per_transition": buf.bytes_per_transition,
        "buffer_bytes": buf.storage.nbytes,
    }


def benchmark_configs(**kwargs: Any) -> list[dict[str, Any]]:
    """:func:`benchmark_sample` for prioritized and uniform replay with the same other settings."""
    base = kwargs.pop("cfg", None) or ReplayConfig()
    return [benchmark_sample(replace(base, prioritized=p), **kwargs) for p in (True, False)]
