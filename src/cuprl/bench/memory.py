"""``cuprl bench memory``: resident memory of the vector env over a long run (issue 14).

The env steps with random actions, the way training drives it, and the process's resident set size
(RSS, from ``/proc/self/statm``) is sampled at even intervals. A leak shows as RSS growing with the
step count after the warm-up; the result reports the samples, the growth after the first tenth of the
run, and its slope in MB per million env steps. (A training run logs the same figure as
``sys/rss_mb`` in its ``metrics.csv``.)
"""

from __future__ import annotations

import time
from typing import Any

from cuprl.bench.machine import cpu_snapshot, machine_info, other_load_cores, rss_mb, utc_timestamp
from cuprl.errors import ConfigError


def bench_memory(
    env_steps: int = 1_000_000,
    num_envs: int = 64,
    world: str = "pool4",
    device: str = "cpu",
    image_size: int = 32,
    samples: int = 20,
    seed: int = 0,
) -> dict[str, Any]:
    """Step ``num_envs`` envs for ``env_steps`` env steps in all, sampling RSS ``samples`` times.

    Returns:
        ``rss_mb`` (the samples), ``at_env_steps`` (when each was taken), ``growth_mb`` (last sample
        minus the one after the first tenth of the run), ``slope_mb_per_million`` (least-squares slope
        over the samples after that one), ``env_steps_per_s``, the settings, ``machine``, ``timestamp``.
    """
    import numpy as np
    import torch

    from cuprl.envs.huauv_nav import HUAUVNavVectorEnv

    if not isinstance(env_steps, int) or env_steps < num_envs * samples:
        raise ConfigError(f"bench memory: env_steps={env_steps!r} must be at least num_envs x samples")
    env = HUAUVNavVectorEnv(num_envs=num_envs, world=world, device=device, image_size=image_size)
    env.reset_tensor(seed=seed)
    gen = torch.Generator(device=env.device).manual_seed(seed)
    vector_steps = env_steps // num_envs
    every = max(1, vector_steps // samples)
    rss, at = [], []
    load0, t0 = cpu_snapshot(), time.perf_counter()
    for i in range(1, vector_steps + 1):
        action = torch.rand(num_envs, 3, generator=gen, device=env.device) * 2 - 1
        env.step_tensor(action)
        if i % every == 0:
            rss.append(rss_mb())
            at.append(i * num_envs)
    elapsed = time.perf_counter() - t0
    env.close()
    tail = [(a, r) for a, r in zip(at, rss) if a >= at[-1] / 10 and r is not None]
    slope = None
    if len(tail) >= 3:
        x, y = np.array([a for a, _ in tail], dtype=float), np.array([r for _, r in tail])
        slope = float(np.polyfit(x / 1e6, y, 1)[0])
    return {
        "benchmark": "memory",
        "env_steps": vector_steps * num_envs,
        "num_envs": num_envs,
        "world": world,
        "image_size": image_size,
        "device": str(env.device),
        "rss_mb": rss,
        "at_env_steps": at,
        "growth_mb": None if len(tail) < 2 else tail[-1][1] - tail[0][1],
        "slope_mb_per_million": slope,
        "env_steps_per_s": vector_steps * num_envs / elapsed,
        "machine": dict(machine_info(env.device), other_cpu_load_cores=other_load_cores(load0, elapsed)),
        "timestamp": utc_timestamp(),
    }
