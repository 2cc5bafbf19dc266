"""The training loop's hot path without host reads (issue 12 §1, :mod:`cuprl.host_reads`).

The CUDA paths run here on CPU by setting the components' ``sync_free``: they must read no device value
on the host (the oracle: :class:`HostReads`, which sees every ``item`` / ``bool`` / ``nonzero``) and give
the CPU paths' results exactly, or, for the sampler's draws, the same distribution.
"""

from __future__ import annotations

import dataclasses

import gymnasium
import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

import cuprl  # noqa: F401  (registers cuprl/HUAUVNav-v0)
from cuprl.agents import Agent, algorithm_config
from cuprl.errors import ActionError, ConfigError, ReplayError
from cuprl.host_reads import ENV_VAR, HostReads, avoids_host_reads
from cuprl.replay import ReplayBuffer, ReplayConfig
from cuprl.replay.sampler import UniformSampler
from cuprl.sim.simulator import ACTION_CHECK_EVERY

CAMERA_RESHADE = "sim/camera.py"  # the one read left on the path, RGB rendering only (module docstring)


def seek(pose: torch.Tensor, noise: torch.Tensor) -> torch.Tensor:
    """A goal seeker from the pose vector [d, yaw error, pitch to goal, z] with some noise: it arrives
    often (goal respawns) and collides sometimes (resets), so both masked paths run."""
    yaw_err, pitch = pose[:, 1], pose[:, 2]
    forward = torch.where(yaw_err.abs() < 0.6, 1.0, -1.0)
    action = torch.stack([forward, (2.0 * yaw_err).clamp(-1, 1), (3.0 * torch.sin(pitch)).clamp(-1, 1)], 1)
    return (action + noise).clamp(-1, 1)


def make(world: str, sync_free: bool | None, device: str = "cpu", **kwargs):
    """The vector env of 6 rows; ``sync_free`` None: the device's own choice."""
    env = gymnasium.make_vec(
        "cuprl/HUAUVNav-v0",
        num_envs=6,
        vectorization_mode="vector_entry_point",
        world=world,
        device=device,
        **kwargs,
    )
    if sync_free is not None:
        env.sim.sync_free = sync_free
    return env


def rollout(env, steps: int, seed: int = 3):
    g = torch.Generator().manual_seed(seed)
    obs, _ = env.reset_tensor(seed=seed)
    out = []
    for _ in range(steps):
        action = seek(obs.pose, 0.2 * torch.randn(obs.pose.shape[0], 3, generator=g))
        obs, reward, terminated, truncated, _ = env.step_tensor(action)
        out.append((obs, reward, terminated, truncated))
    return out


@pytest.mark.parametrize(
    "world, kwargs",
    [
        ("empty", {"range_sensor": True, "camera": False, "max_episode_steps": 90}),
        ("pool4", {"image_size": 16, "max_episode_steps": 90}),
    ],
)
def test_the_sync_free_env_gives_the_cpu_paths_results_exactly(world, kwargs):
    a, b = (rollout(make(world, flag, **kwargs), 200) for flag in (False, True))
    events = torch.stack([torch.cat([t, u]) for _, _, t, u in a])
    assert bool(events.any()), "the rollout must end episodes, or the masked paths are not exercised"
    rewards = torch.stack([r for _, r, _, _ in a])
    assert bool((rewards > 0.5).any()), "the rollout must reach goals, or the respawn path is not exercised"
    for (oa, ra, ta, ua), (ob, rb, tb, ub) in zip(a, b):
        for name in ("rgb", "depth", "pose", "ranges"):
            x, y = getattr(oa, name), getattr(ob, name)
            assert (x is None and y is None) or torch.equal(x, y), name
        assert torch.equal(ra, rb) and torch.equal(ta, tb) and torch.equal(ua, ub)


def _one_training_step(algo: str, env_kwargs: dict, batch: int = 16, device: str = "cpu"):
    """env, replay and agent as the loop builds them, sync-free; yields the reads of each phase."""
    env = make("pool4", True if device == "cpu" else None, device, **env_kwargs)
    spec = env.observation_spec
    small = {"batch_size": batch, "hidden_dim": 32}
    if spec.camera:
        small.update(image_size=spec.image_hw[0], num_conv_layers=1, num_filters=8)
    else:
        small.update(range_beams=spec.range_beams)
    cfg = dataclasses.replace(algorithm_config(algo), **small)
    agent = Agent.for_spec(cfg, spec, device, seed=0)
    stores = {"store_rgb": spec.rgb, "store_depth": spec.depth}
    replay_cfg = ReplayConfig(capacity=400, prioritized=cfg.prioritized, **stores)
    replay = ReplayBuffer.for_spec(replay_cfg, spec, 6, device, seed=0)
    if device == "cpu":
        replay.sync_free = True
    obs, _ = env.reset_tensor(seed=0)
    replay.add(obs)
    for step in range(12):
        phases = {}
        with HostReads() as phases["act"]:
            action = agent.act(obs)
        with HostReads() as phases["env_step"]:
            obs, reward, terminated, truncated, _ = env.step_tensor(action)
        with HostReads() as phases["replay_add"]:
            replay.add(obs, action, reward, terminated, truncated)
        if step == 4:
            replay.sample(batch)  # the first sample reads the count once (the buffer's empty check)
        if step >= 4:
            with HostReads() as phases["replay_sample"]:
                sampled = replay.sample(batch)
            with HostReads() as phases["update"]:
                agent.update(sampled, step, buffer=replay, sync=False)
        yield phases


def test_a_state_agent_training_step_reads_nothing_on_the_host():
    kwargs = {"range_sensor": True, "camera": False, "max_episode_steps": 5}
    for phases in _one_training_step("sac", kwargs):  # episodes of 5 steps: resets on the path too
        for name, reads in phases.items():
            assert not reads.counts, (name, dict(reads.counts))


def test_an_image_agent_training_step_reads_only_the_cameras_surface_reshade():
    for phases in _one_training_step("cuprl", {"image_size": 16, "max_episode_steps": 5}):
        for name, reads in phases.items():
            left = {key: n for key, n in reads.counts.items() if not key[1].startswith(CAMERA_RESHADE)}
            assert not left, (name, left)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
@pytest.mark.parametrize("algo", ["sac", "cuprl"])
def test_on_cuda_a_training_step_reads_nothing_but_the_cameras_reshade(algo, monkeypatch):
    monkeypatch.delenv("CUPRL_HOST_READS", raising=False)
    kwargs = {"image_size": 16} if algo == "cuprl" else {"range_sensor": True, "camera": False}
    for phases in _one_training_step(algo, {**kwargs, "max_episode_steps": 5}, device="cuda"):
        for name, reads in phases.items():
            left = {key: n for key, n in reads.counts.items() if not key[1].startswith(CAMERA_RESHADE)}
            assert not left, (name, left)


def test_without_sync_free_the_cpu_shortcuts_read_as_before():
    """The oracle sees the CPU paths' reads: the check above is not vacuous."""
    env = make("pool4", False, range_sensor=True, camera=False)
    obs, _ = env.reset_tensor(seed=0)
    with HostReads() as reads:
        env.step_tensor(torch.zeros(6, 3))
    assert sum(reads.counts.values()) >= 3  # the action check, the respawn and the reset checks


def test_only_cuda_avoids_host_reads_unless_the_environment_says_otherwise(monkeypatch, make_sim):
    monkeypatch.delenv(ENV_VAR, raising=False)
    assert avoids_host_reads("cuda") and avoids_host_reads(torch.device("cuda", 0))
    assert not avoids_host_reads("cpu") and not make_sim("empty").sync_free
    monkeypatch.setenv(ENV_VAR, "avoid")
    assert avoids_host_reads("cpu") and make_sim("empty").sync_free
    assert UniformSampler(4).sync_free
    monkeypatch.setenv(ENV_VAR, "Allow")
    assert not avoids_host_reads("cuda")
    monkeypatch.setenv(ENV_VAR, "sometimes")
    with pytest.raises(ConfigError, match=f"{ENV_VAR}='sometimes'"):
        avoids_host_reads("cpu")


@settings(max_examples=30, deadline=None)
@given(valid=st.lists(st.booleans(), min_size=1, max_size=60).filter(any), seed=st.integers(0, 2**31))
def test_sync_free_uniform_draws_only_valid_items_each_as_often(valid, seed):
    sampler = UniformSampler(len(valid))
    sampler.valid[:] = torch.tensor(valid)
    sampler.sync_free = True
    g = torch.Generator().manual_seed(seed)
    index, weights = sampler.sample(4000, g)
    assert bool(sampler.valid[index].all()) and torch.equal(weights, torch.ones(4000))
    counts = torch.bincount(index, minlength=len(valid))[torch.tensor(valid)].double()
    expected = 4000 / sum(valid)
    # each count ~ Binomial(4000, 1/m): within 5 standard deviations
    assert bool(((counts - expected).abs() <= 5 * np.sqrt(expected) + 1).all()), counts.tolist()


def test_a_sync_free_simulator_raises_a_nan_action_within_the_check_window(make_sim):
    sim = make_sim("pool4")
    sim.sync_free = True
    state, _ = sim.init_state(torch.arange(4))
    action = torch.zeros(4, 3)
    action[2, 1] = float("nan")
    with pytest.raises(ActionError, match=r"rows \[2\]"):
        for _ in range(ACTION_CHECK_EVERY):
            state, res = sim.step(state, action)
            assert bool(torch.isfinite(state.body.pos).all())  # the bad row flew zero action meanwhile
    state, _ = sim.init_state(torch.arange(4))
    state, _ = sim.step(state, action)  # flagged, not yet raised
    with pytest.raises(ActionError, match="NaN or inf"):
        sim.reset(state, torch.ones(4, dtype=torch.bool))


def test_a_sync_free_buffer_still_refuses_to_sample_before_it_holds_a_transition():
    replay = ReplayBuffer(ReplayConfig(capacity=50), (8, 8), pose_dim=4, num_envs=2, seed=0)
    replay.sync_free = True
    with pytest.raises(ReplayError, match="no complete transition"):
        replay.sample(4)
    frames = torch.zeros(2, 9, 8, 8, dtype=torch.uint8)
    obs = {"rgb": frames, "depth": frames[:, :3], "pose": torch.zeros(2, 4)}
    replay.add(obs)
    replay.add(
        obs,
        torch.zeros(2, 3),
        torch.zeros(2),
        torch.zeros(2, dtype=torch.bool),
        torch.zeros(2, dtype=torch.bool),
    )
    with HostReads() as first:
        replay.sample(4)
    with HostReads() as later:
        replay.sample(4)
    assert first.counts and not later.counts
    empty = ReplayBuffer(ReplayConfig(capacity=50), (8, 8), pose_dim=4, num_envs=2, seed=0)
    replay.load_state_dict(empty.state_dict())
    with pytest.raises(ReplayError, match="no complete transition"):
        replay.sample(4)
