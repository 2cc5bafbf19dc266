"""Shared factories for the simulator and env tests: small images everywhere (rendering is the cost)."""

from __future__ import annotations

from typing import Any

import pytest
import torch

from cuprl.sim.camera import CameraConfig
from cuprl.sim.dynamics import DynamicsConfig
from cuprl.sim.simulator import SimConfig, Simulator
from cuprl.sim.task import TaskConfig

SMALL_PX = 16


@pytest.fixture(scope="module")
def one_torch_thread():
    """Run a module on one torch thread: on a busy 2-core machine two OpenMP threads ran CPU-heavy
    modules (stereo, agents, training) several times slower. Use with ``pytestmark``."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


CPU_CUPRL_STEPS = 32_000


@pytest.fixture(scope="session")
def cpu_cuprl_run(tmp_path_factory):
    """A run directory: ``cuprl``, ``cpu`` preset, ``empty``, 32 000 steps (the demo's), seed 0, one torch
    thread, evaluations (with the scenarios) every 8000 steps as the demo does (about 2-5 min on 2
    cores). Trained once per session for the learning test and the ROS closed loop."""
    from cuprl.demo import DEMO_SETS
    from cuprl.train import make_config, train

    run = tmp_path_factory.mktemp("cpu_cuprl") / "run"
    cfg = make_config(
        "cpu",
        list(DEMO_SETS),
        algo="cuprl",
        world="empty",
        steps=CPU_CUPRL_STEPS,
        seed=0,
        device="cpu",
    )
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        train(cfg, run, progress=False)
    finally:
        torch.set_num_threads(threads)
    return run


@pytest.fixture
def make_sim():
    """``make_sim(world, model, *, image_px, task=TaskConfig kwargs, **SimConfig kwargs) -> Simulator``."""

    def make(
        world: str = "pool4",
        model: str = "kinematic",
        *,
        image_px: int = SMALL_PX,
        disturbances: bool = True,
        task: dict[str, Any] | None = None,
        **cfg: Any,
    ) -> Simulator:
        config = SimConfig(
            world=world,
            dynamics=DynamicsConfig(model=model, disturbances=disturbances),
            camera=CameraConfig(width_px=image_px, height_px=image_px),
            task=TaskConfig(**(task or {})),
            **cfg,
        )
        return Simulator(config)

    return make


@pytest.fixture
def make_env():
    """``make_env(**kwargs)``: the single env with 16 x 16 images unless ``image_size`` is given."""
    import gymnasium

    import cuprl  # noqa: F401  (registers cuprl/HUAUVNav-v0)

    made = []

    def make(**kwargs: Any):
        kwargs.setdefault("image_size", SMALL_PX)
        env = gymnasium.make("cuprl/HUAUVNav-v0", **kwargs)
        made.append(env)
        return env

    yield make
    for env in made:
        env.close()


@pytest.fixture
def make_vec():
    """``make_vec(num_envs, **kwargs)``: the native vector env with 16 x 16 images unless told."""
    import gymnasium

    import cuprl  # noqa: F401

    made = []

    def make(num_envs: int = 3, **kwargs: Any):
        kwargs.setdefault("image_size", SMALL_PX)
        env = gymnasium.make_vec(
            "cuprl/HUAUVNav-v0", num_envs=num_envs, vectorization_mode="vector_entry_point", **kwargs
        )
        made.append(env)
        return env

    yield make
    for env in made:
        env.close()
