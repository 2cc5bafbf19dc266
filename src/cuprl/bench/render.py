"""``cuprl bench render``: frames/s of the camera alone, with and without the water-surface optics, and
of stereo depth estimation."""

from __future__ import annotations

import functools
import time
from typing import Any

import torch

from cuprl.bench.machine import cpu_snapshot, machine_info, other_load_cores, sync_device, utc_timestamp
from cuprl.errors import ConfigError


def bench_render(
    num_envs: int,
    frames: int,
    world: str = "pool4",
    device: str = "cpu",
    compile: bool = False,
    image_size: int = 100,
    stereo: bool = False,
    seed: int = 0,
) -> dict[str, Any]:
    """Frames per second of the camera alone, with and without the surface optics (and stereo depth).

    The views are the first observations of ``num_envs`` training episodes (starts alternate air and
    water, as in training). After three untimed warm-up renders of each, blocks of ``frames`` renders
    with the optics off and on take turns, five rounds, and the fastest block of each counts: both
    settings see the same drift of the machine's speed, so their ratio compares like with like.

    Returns:
        A JSON-ready dict: ``optics_off`` and ``optics_on`` (each ``frames_per_s``, ``render_ms`` per
        batch of N, ``warmup_s``), ``optics_ratio`` (on / off time), ``stereo`` (the same for stereo
        depth estimation of the batch, with ``render_ms`` and ``match_ms`` split, or None), ``num_envs``,
        ``world``, ``device``, ``compile``, ``image_size``, ``machine``, ``timestamp``.
    """
    import dataclasses

    from cuprl.envs.huauv_nav import resolve_device
    from cuprl.sim.camera import Camera, CameraConfig
    from cuprl.sim.simulator import SimConfig, Simulator

    if not isinstance(num_envs, int) or num_envs < 1:
        raise ConfigError(f"bench render: num_envs={num_envs!r} must be an integer >= 1")
    if not isinstance(frames, int) or frames < 1:
        raise ConfigError(f"bench render: frames={frames!r} must be an integer >= 1")
    dev = resolve_device(device)
    cam_cfg = CameraConfig(width_px=image_size, height_px=image_size)
    sim = Simulator(SimConfig(world=world, camera=cam_cfg), dev)
    state, _ = sim.init_state(torch.arange(num_envs, device=dev) + seed)
    pos, yaw, goal = state.body.pos, state.body.yaw, state.goal

    def warm(render) -> float:
        t0 = time.perf_counter()
        for _ in range(3):  # builds the compiled stages, including the dynamic-size ones
            render()
        sync_device(dev)
        return time.perf_counter() - t0

    def block(render) -> float:
        t0 = time.perf_counter()
        for _ in range(frames):
            render()
        sync_device(dev)
        return time.perf_counter() - t0

    def timed(renders: dict[str, Any], rounds: int) -> dict[str, dict[str, float]]:
        """Blocks of each render in turn, ``rounds`` times; the best block of each counts. Taking turns
        exposes all of them to the same drift of the machine's speed, so their ratios hold."""
        warmup = {name: warm(render) for name, render in renders.items()}
        best = dict.fromkeys(renders, float("inf"))
        for _ in range(rounds):  # a descheduled thread only ever slows a block down
            for name, render in renders.items():
                best[name] = min(best[name], block(render))
        return {
            name: {
                "frames_per_s": num_envs * frames / best[name],
                "render_ms": 1e3 * best[name] / frames,
                "warmup_s": warmup[name],
            }
            for name in renders
        }

    load0, t_all = cpu_snapshot(), time.perf_counter()
    renders = {
        name: functools.partial(
            Camera.for_world(sim.world, dataclasses.replace(cam_cfg, surface_optics=on), dev, compile).render,
            pos,
            yaw,
            goal,
        )
        for name, on in (("optics_off", False), ("optics_on", True))
    }
    results = timed(renders, rounds=5)
    stereo_result = None
    if stereo:
        from cuprl.sim.stereo import StereoDepth

        depth = StereoDepth(sim.world, cam_cfg, device=dev, compile=compile)
        stereo_result = timed({"stereo": functools.partial(depth.estimate, pos, yaw, goal)}, rounds=3)[
            "stereo"
        ]
        pair = depth.render_pair(pos, yaw, goal)
        t0 = time.perf_counter()
        for _ in range(frames):
            depth.render_pair(pos, yaw, goal)
        sync_device(dev)
        t1 = time.perf_counter()
        for _ in range(frames):
            depth.reduce(depth.match(pair))
        t2 = time.perf_counter()
        stereo_result.update(render_ms=1e3 * (t1 - t0) / frames, match_ms=1e3 * (t2 - t1) / frames)
    others = other_load_cores(load0, time.perf_counter() - t_all)
    return {
        "benchmark": "render",
        **results,
        "optics_ratio": results["optics_on"]["render_ms"] / results["optics_off"]["render_ms"],
        "stereo": stereo_result,
        "num_envs": num_envs,
        "frames": frames,
        "world": world,
        "device": str(dev),
        "compile": bool(compile),
        "image_size": image_size,
        "torch_version": torch.__version__,
        "machine": dict(machine_info(dev), other_cpu_load_cores=others),
        "timestamp": utc_timestamp(),
    }


# ---------------------------------------------------------------------- Markdown tables
