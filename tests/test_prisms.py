"""Worlds of their own per env row (cuprl.sim.prisms, ``env.layouts.per_env``): the stacked prisms
against the primitives one at a time, the simulator's rows against simulators of one world each, and
the vector env's layouts per env."""

from __future__ import annotations

import dataclasses
import math

import gymnasium
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

import cuprl  # noqa: F401  (registers cuprl/HUAUVNav-v0)
from cuprl.envs.config import EnvConfig
from cuprl.errors import ConfigError
from cuprl.sim.geometry import SceneGeometry
from cuprl.sim.layouts import LayoutConfig, random_layout
from cuprl.sim.prisms import RowGeometry, UprightScene, distance_geometry
from cuprl.sim.range_sensor import RangeSensor, RangeSensorConfig
from cuprl.sim.simulator import SimConfig, Simulator
from cuprl.sim.world import Box, Sphere, load_world

POOL4 = load_world("pool4")
BOXES = LayoutConfig(enabled=True, base_fraction=0.0, box_fraction=0.6)


def scenes(seed: int) -> list:
    """Worlds of different obstacle counts and kinds: the empty arena, pool4 (cylinders only) and
    layouts with boxes and cylinders."""
    empty = dataclasses.replace(POOL4, obstacles=())
    boxes_only = dataclasses.replace(
        POOL4, obstacles=(Box((2.0, -3.0, 2.0), (0.5, 0.3, 3.0), (0, 0, 0.4), "pillar"),)
    )
    return [empty, POOL4, boxes_only, *(random_layout(POOL4, BOXES, seed, i) for i in range(4))]


def points(n: int, m: int, seed: int) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    hw = POOL4.arena.half_width_m
    xy = (torch.rand(n, m, 2, generator=g) * 2 - 1) * (hw - 0.05)
    z = torch.rand(n, m, 1, generator=g) * 5.5 - 1.5
    return torch.cat([xy, z], -1)


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2**32))
def test_row_distances_are_each_worlds_own(seed):
    worlds = scenes(seed)
    geometries = [SceneGeometry.from_world(w) for w in worlds]
    rows = RowGeometry(geometries)
    p = points(len(worlds), 40, seed)
    expected = torch.stack([g.sdf(p[i]) for i, g in enumerate(geometries)])  # the per-primitive search
    torch.testing.assert_close(rows.sdf(p), expected, rtol=0, atol=1e-5)
    torch.testing.assert_close(rows.sdf(p[:, 0]), expected[:, 0], rtol=0, atol=1e-5)  # (N, 3) points


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2**32))
def test_a_shared_world_of_upright_prisms_gives_the_per_primitive_distances_to_the_bit(seed):
    # The simulator asks an UprightScene for a shared world's distances: the same numbers as the scene's
    # loop over its primitives, so that no seeded run changes; points of any leading shape (float64
    # goes to the loop). A world with a sphere keeps the scene itself.
    p = points(3, 40, seed)
    for world in scenes(seed):
        geometry = SceneGeometry.from_world(world)
        distances = distance_geometry(geometry)
        assert isinstance(distances, UprightScene)
        for q in (p, p[0], p.double()):
            assert torch.equal(distances.sdf(q), geometry.sdf(q))
    sphere = dataclasses.replace(POOL4, obstacles=(*POOL4.obstacles, Sphere((2.0, 2.0, 1.0), 0.5, "ball")))
    assert isinstance(distance_geometry(SceneGeometry.from_world(sphere)), SceneGeometry)


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2**32), rays=st.sampled_from([1, 3]))
def test_row_ranges_are_each_worlds_own(seed, rays):
    worlds = scenes(seed)
    geometries = [SceneGeometry.from_world(w) for w in worlds]
    cfg = RangeSensorConfig(
        enabled=True, beams=24, fov_deg=360.0, elevations_deg=(0.0, -20.0), rays_per_beam=rays
    )
    pos = points(len(worlds), 1, seed)[:, 0]
    yaw = (torch.rand(len(worlds), generator=torch.Generator().manual_seed(seed)) * 2 - 1) * math.pi
    together = RangeSensor(RowGeometry(geometries), cfg).read(pos, yaw)
    alone = torch.cat(
        [RangeSensor(g, cfg).read(pos[i : i + 1], yaw[i : i + 1]) for i, g in enumerate(geometries)]
    )
    torch.testing.assert_close(together, alone, rtol=0, atol=1e-4)


def test_rows_need_upright_prisms_in_one_arena():
    sphere = dataclasses.replace(POOL4, obstacles=(*POOL4.obstacles, Sphere((0.0, 3.0, 1.0), 0.5, "pillar")))
    with pytest.raises(ConfigError, match="row 1's world .* not an upright box or cylinder"):
        RowGeometry([SceneGeometry.from_world(w) for w in (POOL4, sphere)])
    wide = dataclasses.replace(POOL4, arena=dataclasses.replace(POOL4.arena, half_width_m=9.0))
    with pytest.raises(ConfigError, match="share one arena"):
        RowGeometry([SceneGeometry.from_world(w) for w in (POOL4, wide)])
    with pytest.raises(ConfigError, match="one world per env row"):
        RowGeometry([])


def camera_off(**changes) -> SimConfig:
    ranges = RangeSensorConfig(enabled=True)
    return SimConfig(camera_enabled=False, range_sensor=ranges, max_episode_steps=1000, **changes)


def test_each_row_flies_as_a_simulator_of_its_world_alone():
    worlds = scenes(7)[1:]
    seeds = torch.arange(len(worlds)) + 40
    sim = Simulator(camera_off())
    sim.set_worlds(worlds)
    state, res = sim.init_state(seeds)
    alone = []
    for i, world in enumerate(worlds):
        single = Simulator(camera_off(), world=world)
        alone.append([single, *single.init_state(seeds[i : i + 1])])
    gen = torch.Generator().manual_seed(3)
    for step in range(40):
        for i, (_, _, r) in enumerate(alone):
            torch.testing.assert_close(res.ranges[i : i + 1], r.ranges, rtol=0, atol=1e-5)
            torch.testing.assert_close(res.pose[i : i + 1], r.pose, rtol=0, atol=1e-5)
            assert int(res.event[i]) == int(r.event[0]), (step, i)
        action = torch.rand(len(worlds), 3, generator=gen) * 2 - 1
        ended = res.terminated | res.truncated
        state, res = sim.step(state, action, ended)
        for i, entry in enumerate(alone):
            single, s, r = entry
            entry[1], entry[2] = single.step(s, action[i : i + 1], r.terminated | r.truncated)


def test_worlds_per_row_need_the_camera_off_and_one_world_per_row():
    with pytest.raises(ConfigError, match="camera_enabled=False"):
        Simulator(SimConfig()).set_worlds([POOL4, POOL4])
    sim = Simulator(camera_off())
    sim.set_worlds([POOL4, POOL4])
    with pytest.raises(ConfigError, match="3 env rows but set_worlds gave 2"):
        sim.init_state(torch.arange(3))
    state, _ = sim.init_state(torch.arange(2))
    sim.set_world(POOL4)  # back to one world for every row, of any number
    assert sim.worlds is None and isinstance(sim.geometry, SceneGeometry)
    sim.init_state(torch.arange(3))


def per_env_env(num_envs: int = 3, steps: int = 5, per_env: bool = True, **changes):
    layouts = LayoutConfig(enabled=True, steps_per_layout=steps, per_env=per_env, box_fraction=0.6)
    fields = dict(camera_enabled=False, range_sensor=RangeSensorConfig(enabled=True), max_episode_steps=1000)
    cfg = EnvConfig(layouts=layouts, **{**fields, **changes})
    return gymnasium.make_vec(
        "cuprl/HUAUVNav-v0", num_envs=num_envs, vectorization_mode="vector_entry_point", config=cfg
    )


def test_env_j_flies_the_layouts_of_its_own_seed():
    env = per_env_env(steps=4)
    env.reset_tensor(seed=11)
    layouts = env.sim_config.layouts
    hold = torch.zeros(3, 3)
    for index in range(3):
        if index:  # the restart step: every row starts again, each clear of its own new layout's obstacles
            env.step_tensor(hold)
            assert float(env.sim.geometry.sdf(env._state.body.pos).min()) >= env.sim_config.task.clearance_m
        assert env.layout_index == index
        assert env.sim.worlds == tuple(random_layout(POOL4, layouts, 11 + j, index) for j in range(3))
        for _ in range(4):
            *_, truncated, _ = env.step_tensor(hold)
        assert bool(truncated.all())


def test_one_env_per_env_is_the_shared_layout_run():
    def rollout(per_env: bool):
        env = per_env_env(num_envs=1, steps=6, per_env=per_env)
        obs, _ = env.reset_tensor(seed=5)
        gen = torch.Generator().manual_seed(0)
        seen = [obs.ranges.clone()]
        for _ in range(20):
            obs, *_ = env.step_tensor(torch.rand(1, 3, generator=gen) * 2 - 1)
            seen.append(obs.ranges.clone())
        return torch.stack(seen)

    torch.testing.assert_close(rollout(True), rollout(False), rtol=0, atol=1e-5)


def test_per_env_layouts_are_refused_with_the_camera_on():
    with pytest.raises(ConfigError, match="per_env with the camera on"):
        per_env_env(camera_enabled=True)
    from cuprl.train import make_config

    with pytest.raises(ConfigError, match="image algorithm 'cuprl'"):
        make_config(
            "tiny", ["env.layouts.enabled=true", "env.layouts.per_env=true"], algo="cuprl", world="pool4"
        )
    cfg = make_config(
        "tiny", ["env.layouts.enabled=true", "env.layouts.per_env=true"], algo="sac", world="pool4"
    )
    assert cfg.env_config().layouts.per_env and not cfg.env_config().camera_enabled
