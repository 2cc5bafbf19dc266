"""``cuprl bench eval``: how long evaluation episodes take, with an untrained agent of a preset.

The agent is freshly initialised (seeded), so the number measures the evaluation machinery (rendering
what the policy reads, the policy's forward pass, the batch bookkeeping), not a trained policy's episode
lengths: episodes last as long as that untrained deterministic policy survives, and the result reports
how many env steps that was, so per-step costs can be compared across presets.
"""

from __future__ import annotations

import time
from typing import Any

from cuprl.evaluate.episodes import check_count, evaluate
from cuprl.evaluate.protocol import DEFAULT_BATCH
from cuprl.evaluate.run import env_options


def bench_eval(
    algo: str = "cuprl",
    preset: str = "paper",
    episodes: int = 1000,
    world: str = "pool4-test",
    scenario: str = "air-water",
    batch_size: int = DEFAULT_BATCH,
    device: str = "cpu",
    seed: int = 0,
    max_steps: int | None = None,
    compile: bool = False,
) -> dict[str, Any]:
    """Time ``episodes`` evaluation episodes of an untrained ``algo`` agent at ``preset``'s settings.

    Everything :func:`~cuprl.evaluate.evaluate_run` does per scenario except loading a checkpoint and
    writing files: the env as evaluation builds it (depth off for RGB policies), a batch of
    ``batch_size`` rows, the deterministic policy. Env construction is not timed; with ``compile`` the
    kernels are built inside the timed run (part of what an evaluation costs).

    Returns:
        A JSON-ready dict: ``time_s`` (wall clock of the episodes), ``episodes_per_s``, ``env_steps``
        (sum of episode lengths), ``env_steps_per_s``, ``counts`` (success / collision / timeout),
        ``mean_steps``, the settings, ``machine`` (:func:`cuprl.bench.machine.machine_info` plus
        ``other_cpu_load_cores`` during the run) and ``timestamp``.
    """
    from cuprl.agents import Agent
    from cuprl.bench.machine import cpu_snapshot, machine_info, other_load_cores, sync_device, utc_timestamp
    from cuprl.envs.huauv_nav import resolve_device
    from cuprl.train import make_config

    check_count("episodes", episodes)
    cfg = make_config(preset, algo=algo, world=world, seed=seed)
    dev = resolve_device(device)
    agent = Agent(cfg.agent, pose_dim=4, action_dim=3, device=dev, seed=seed)
    max_steps = cfg.max_episode_steps if max_steps is None else max_steps

    def policy(obs):
        return agent.act(obs, deterministic=True)

    sync_device(dev)
    load0, t0 = cpu_snapshot(), time.perf_counter()
    results = evaluate(
        policy,
        world,
        scenario,
        episodes,
        seed,
        max_steps=max_steps,
        batch_size=batch_size,
        device=dev,
        env_options=env_options(cfg, compile=compile),
    )
    sync_device(dev)
    wall_s = time.perf_counter() - t0
    env_steps = int(results.steps.sum())
    machine = machine_info(dev)
    machine["other_cpu_load_cores"] = other_load_cores(load0, wall_s)
    return {
        "benchmark": "eval",
        "algo": algo,
        "preset": preset,
        "world": world,
        "scenario": scenario,
        "episodes": episodes,
        "batch_size": min(batch_size, episodes),
        "max_steps": max_steps,
        "image_size": cfg.image_size,
        "dynamics": cfg.dynamics,
        "depth_rendered": results.depth_rendered,
        "compile": compile,
        "time_s": results.time_s,
        "wall_s_with_env": wall_s,
        "episodes_per_s": episodes / results.time_s,
        "env_steps": env_steps,
        "env_steps_per_s": env_steps / results.time_s,
        "mean_steps": env_steps / episodes,
        "counts": {name: results.count(name) for name in ("success", "collision", "timeout")},
        "device": str(dev),
        "machine": machine,
        "timestamp": utc_timestamp(),
    }
