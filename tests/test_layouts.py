"""Random obstacle layouts (issue 15): what a layout may hold, and how the vector env swaps them.

The gap checks use the exact signed distance of :mod:`cuprl.sim.geometry` as the oracle, not the
footprint circles the sampler places obstacles by.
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
from cuprl.envs.config import EnvConfig
from cuprl.errors import ConfigError
from cuprl.sim.camera import CameraConfig
from cuprl.sim.geometry import SceneGeometry
from cuprl.sim.layouts import LayoutConfig, random_layout, side_points
from cuprl.sim.simulator import SimConfig, Simulator
from cuprl.sim.task import TaskConfig
from cuprl.sim.world import Box, Cylinder, load_world
from cuprl.sim.world_checks import check_world

POOL4 = load_world("pool4")
ON = LayoutConfig(enabled=True, base_fraction=0.0)


def drawn(seed: int, index: int, cfg: LayoutConfig = ON):
    return random_layout(POOL4, cfg, seed, index)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**40), index=st.integers(0, 10_000))
def test_drawn_obstacles_keep_the_gap_from_each_other_and_the_walls(seed, index):
    world = drawn(seed, index)
    lo, hi = ON.obstacles
    assert lo <= len(world.obstacles) <= hi
    geometry = SceneGeometry.from_world(world)
    for k, ob in enumerate(world.obstacles):
        points = torch.tensor(side_points(ob), dtype=torch.float32)
        assert float(geometry.wall_sdf(points).min()) >= ON.gap_m - 1e-4
        others = dataclasses.replace(world, obstacles=world.obstacles[:k] + world.obstacles[k + 1 :])
        free = SceneGeometry.from_world(others).obstacle_sdf(points)
        assert float(free.min()) >= ON.gap_m - 1e-4
        # Floor to top, vertical (boxes turn about z only).
        assert ob.rpy[:2] == (0.0, 0.0)
        z_lo, z_hi = geometry.primitives[k].z_range
        assert z_lo == pytest.approx(POOL4.arena.floor_z_m) and z_hi == pytest.approx(ON.top_z_m)


def test_a_layout_is_a_pure_function_of_seed_and_index():
    assert drawn(7, 3) == drawn(7, 3)
    worlds = [drawn(7, i) for i in range(6)] + [drawn(8, 3)]
    assert len({w.obstacles for w in worlds}) == len(worlds)


def test_every_drawn_layout_passes_the_world_checks_and_keeps_the_arena():
    for i in range(30):
        world = drawn(1, i)
        check_world(world)
        assert world.arena == POOL4.arena and world.scenarios == {}
        assert {"wall", "floor"} <= set(world.materials)
        kinds = {type(ob) for ob in world.obstacles}
        assert kinds <= {Box, Cylinder}
        # Each obstacle has a material of its own.
        assert len({ob.material for ob in world.obstacles}) == len(world.obstacles)


def test_base_fraction_selects_the_base_world():
    always = LayoutConfig(enabled=True, base_fraction=1.0)
    assert all(random_layout(POOL4, always, 0, i) is POOL4 for i in range(10))
    assert all(drawn(0, i) is not POOL4 for i in range(10))
    some = LayoutConfig(enabled=True, base_fraction=0.5)
    share = np.mean([random_layout(POOL4, some, 0, i) is POOL4 for i in range(400)])
    assert 0.4 < share < 0.6


@pytest.mark.parametrize(
    "field, value",
    [
        ("steps_per_layout", 0),
        ("base_fraction", 1.5),
        ("obstacles", (0, 3)),
        ("obstacles", (5, 2)),
        ("radius_m", (0.0, 1.0)),
        ("gap_m", 0.0),
    ],
)
def test_bad_layout_settings_are_refused(field, value):
    with pytest.raises(ConfigError, match=field):
        LayoutConfig(**{field: value})


def test_layouts_refuse_compile_a_scenario_and_a_gap_the_vehicle_cannot_pass():
    with pytest.raises(ConfigError, match="compile"):
        SimConfig(layouts=ON, compile=True)
    with pytest.raises(ConfigError, match="scenario"):
        SimConfig(layouts=ON, task=TaskConfig(scenario="air-water"))
    with pytest.raises(ConfigError, match="gap_m"):
        SimConfig(layouts=ON, task=TaskConfig(collision_radius_m=0.8))
    SimConfig(layouts=dataclasses.replace(ON, gap_m=1.7), task=TaskConfig(collision_radius_m=0.8))


def test_a_state_from_another_world_must_restart_every_row():
    sim = Simulator(SimConfig(camera=CameraConfig(width_px=8, height_px=8)))
    state, _ = sim.init_state(torch.arange(3))
    world = next(w for w in (drawn(0, i) for i in range(20)) if len(w.obstacles) != len(POOL4.obstacles))
    sim.set_world(world)
    with pytest.raises(ConfigError, match="another world"):
        sim.step(state, torch.zeros(3, 3))
    with pytest.raises(ConfigError, match="reset every row"):
        sim.reset(state, torch.tensor([True, False, True]))
    state, res = sim.reset(state, torch.ones(3, dtype=torch.bool))
    assert state.appearance.tint.shape[1] == sim.camera.num_materials
    assert float(sim.geometry.sdf(state.body.pos).min()) >= sim.cfg.task.clearance_m
    sim.step(state, torch.zeros(3, 3))


def layout_env(num_envs: int = 3, steps: int = 5, **layout):
    cfg = EnvConfig(
        camera=CameraConfig(width_px=8, height_px=8),
        layouts=LayoutConfig(enabled=True, steps_per_layout=steps, **layout),
        max_episode_steps=1000,
    )
    return gymnasium.make_vec(
        "cuprl/HUAUVNav-v0", num_envs=num_envs, vectorization_mode="vector_entry_point", config=cfg
    )


def test_the_vector_env_truncates_every_episode_and_restarts_all_in_the_next_layout():
    env = layout_env(steps=5, base_fraction=0.0)
    env.reset_tensor(seed=11)
    assert env.layout_index == 0 and env.sim.world == random_layout(POOL4, env.sim_config.layouts, 11, 0)
    hold = torch.tensor([[0.0, 0.0, 0.0]]).repeat(3, 1)  # hover: nothing ends by itself in 5 steps
    for _ in range(4):
        _, _, terminated, truncated, _ = env.step_tensor(hold)
        assert not bool((terminated | truncated).any())
    _, _, terminated, truncated, info = env.step_tensor(hold)
    assert bool(truncated.all()) and not bool(terminated.any())
    assert list(info["event"]) == ["timeout"] * 3
    obs, reward, terminated, truncated, _ = env.step_tensor(hold)  # every row restarts, in layout 1
    assert env.layout_index == 1
    assert env.sim.world == random_layout(POOL4, env.sim_config.layouts, 11, 1)
    assert bool(env._last.reset.all())
    assert not bool((terminated | truncated).any()) and float(reward.abs().max()) == 0.0
    # The restarted rows stand clear of the new layout's obstacles.
    state = env._state
    assert float(env.sim.geometry.sdf(state.body.pos).min()) >= env.sim_config.task.clearance_m


def test_layout_runs_repeat_exactly_under_one_seed():
    def rollout():
        env = layout_env(steps=4)
        obs, _ = env.reset_tensor(seed=5)
        gen = torch.Generator().manual_seed(0)
        frames = [obs.rgb.clone()]
        for _ in range(15):  # 4 steps per layout, and the restart step: layouts 0 .. 3
            obs, *_ = env.step_tensor(torch.rand(3, 3, generator=gen) * 2 - 1)
            frames.append(obs.rgb.clone())
        return torch.stack(frames), env.layout_index

    (a, ia), (b, ib) = rollout(), rollout()
    assert ia == ib == 3 and torch.equal(a, b)


def test_the_single_env_moves_to_the_next_layout_on_reset():
    env = gymnasium.make(
        "cuprl/HUAUVNav-v0",
        config=EnvConfig(
            camera=CameraConfig(width_px=8, height_px=8),
            layouts=LayoutConfig(enabled=True, steps_per_layout=3, base_fraction=0.0),
        ),
    )
    env.reset(seed=2)
    vec = env.unwrapped._vec
    first = vec.sim.world
    for _ in range(2):
        assert not env.step(np.zeros(3, dtype=np.float32))[3]
    assert env.step(np.zeros(3, dtype=np.float32))[3]  # truncated
    env.reset()
    assert vec.layout_index == 1 and vec.sim.world != first
    env.reset(seed=2)  # a seed starts its layout sequence over
    assert vec.layout_index == 0 and vec.sim.world == first


def test_evaluation_envs_fly_the_world_as_it_is():
    from cuprl.train import make_config

    cfg = make_config("tiny", ["env.layouts.enabled=true"], algo="sac", world="pool4", steps=800)
    assert cfg.env_config().layouts.enabled
    assert not cfg.env_config(evaluation=True).layouts.enabled


def test_a_short_training_run_on_layouts_records_them(tmp_path):
    import json

    from cuprl.train import make_config, train

    cfg = make_config(
        "tiny",
        ["env.layouts.enabled=true", "env.layouts.steps_per_layout=40", "schedule.eval_every_steps=200"],
        algo="sac",
        world="pool4",
        steps=400,
        seed=0,
        device="cpu",
    )
    train(cfg, tmp_path / "run", progress=False)
    saved = json.loads((tmp_path / "run" / "config.json").read_text())
    assert saved["env"]["layouts"]["enabled"] is True
    assert saved["env"]["layouts"]["steps_per_layout"] == 40


def test_no_drawn_material_is_red_like_the_goal_marker():
    for i in range(200):
        world = drawn(3, i)
        for ob in world.obstacles:
            material = world.materials[ob.material]
            for color in (material.color, material.secondary_color):
                assert color[0] - max(color[1], color[2]) <= 0.25


def test_a_layout_config_the_arena_cannot_hold_fails_when_the_env_is_made():
    with pytest.raises(ConfigError, match="obstacles fitted"):
        layout_env(obstacles=(12, 14))
    with pytest.raises(ConfigError, match="obstacles fitted"):
        random_layout(POOL4, dataclasses.replace(ON, obstacles=(12, 14)), 0, 0)


# ---------------------------------------------------------------- barrier layouts
BARRIERS = LayoutConfig(enabled=True, base_fraction=0.0, barrier_fraction=1.0)


def barrier_rows(world, hw: float = POOL4.arena.half_width_m):
    """The layout's rows, each as (axis the row runs along, offset across, [(low, high) extents along]),
    from the obstacles' exact shapes (pillars, and boxes that do not turn)."""
    rows: dict[tuple[int, float], list[tuple[float, float]]] = {}
    xs, ys = (
        {round(ob.center[0], 9) for ob in world.obstacles},
        {round(ob.center[1], 9) for ob in world.obstacles},
    )
    along = 1 if len(xs) <= len(ys) else 0  # a row at x = c runs along y
    for ob in world.obstacles:
        half = (ob.radius, ob.radius) if isinstance(ob, Cylinder) else ob.half_extents[:2]
        assert isinstance(ob, Cylinder) or ob.rpy == (0.0, 0.0, 0.0)
        key = (along, round(ob.center[1 - along], 9))
        rows.setdefault(key, []).append((ob.center[along] - half[along], ob.center[along] + half[along]))
        assert abs(ob.center[1 - along]) + half[1 - along] <= hw - BARRIERS.door_m[0] + 1e-9
    return [(a, c, sorted(extents)) for (a, c), extents in sorted(rows.items())]


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**40), index=st.integers(0, 10_000))
def test_barrier_rows_run_wall_to_wall_and_open_only_in_doors(seed, index):
    world = drawn(seed, index, BARRIERS)
    hw = POOL4.arena.half_width_m
    lo, hi = BARRIERS.door_m
    rows = barrier_rows(world)
    assert BARRIERS.barriers[0] <= len(rows) <= BARRIERS.barriers[1]
    for _, _, extents in rows:  # the openings: wall to the first obstacle, between them, the last to the wall
        edges = [-hw] + [e for pair in extents for e in pair] + [hw]
        doors = [b - a for a, b in zip(edges[::2], edges[1::2])]
        assert len(doors) == len(extents) + 1
        assert all(lo - 1e-6 <= d <= hi + 1e-6 for d in doors), doors
    depth = max(BARRIERS.radius_m[1], BARRIERS.box_half_m[1])
    offsets = [c for _, c, _ in rows]
    assert all(abs(a - b) >= 2 * depth + lo - 1e-9 for i, a in enumerate(offsets) for b in offsets[i + 1 :])
    check_world(world)
    geometry = SceneGeometry.from_world(world)  # the exact distances: every obstacle a door from the rest
    for k, ob in enumerate(world.obstacles):
        points = torch.tensor(side_points(ob), dtype=torch.float32)
        assert float(geometry.wall_sdf(points).min()) >= lo - 1e-4
        others = dataclasses.replace(world, obstacles=world.obstacles[:k] + world.obstacles[k + 1 :])
        assert float(SceneGeometry.from_world(others).obstacle_sdf(points).min()) >= lo - 1e-4


def test_barrier_layouts_are_a_pure_function_and_a_share_of_the_draws():
    assert drawn(3, 5, BARRIERS) == drawn(3, 5, BARRIERS)
    half = dataclasses.replace(BARRIERS, barrier_fraction=0.5)
    share = np.mean(["barrier rows" in drawn(0, i, half).description for i in range(200)])
    assert 0.4 < share < 0.6
    # Without barriers the draws are the ones of a config that never heard of them.
    other = dataclasses.replace(ON, barriers=(2, 2), door_m=(1.5, 1.6))
    assert all(drawn(4, i) == drawn(4, i, other) for i in range(10))


def test_barrier_validation_layouts_keep_the_scenarios_reachable_and_clear():
    from cuprl.sim.layouts import validation_layouts

    for world in validation_layouts(POOL4, BARRIERS, 6):
        assert world.obstacles and "barrier rows" in world.description
        check_world(world)  # each goal reachable from its start, through the doors
        ends = [p for sc in world.scenarios.values() for p in (sc.start, sc.goal)]
        clear = SceneGeometry.from_world(world).obstacle_sdf(torch.tensor(ends, dtype=torch.float32))
        assert float(clear.min()) >= BARRIERS.gap_m - 1e-4


@pytest.mark.parametrize(
    "field, value",
    [("barrier_fraction", -0.1), ("barriers", (0, 2)), ("barriers", (3, 1)), ("door_m", (0.0, 1.5))],
)
def test_bad_barrier_settings_are_refused(field, value):
    with pytest.raises(ConfigError, match=field):
        LayoutConfig(**{field: value})


def test_a_door_the_vehicle_cannot_pass_is_refused():
    narrow = dataclasses.replace(BARRIERS, door_m=(1.2, 1.6))
    with pytest.raises(ConfigError, match="door_m"):
        SimConfig(layouts=narrow)
    SimConfig(layouts=dataclasses.replace(narrow, barrier_fraction=0.0))  # no barriers: no doors


# ---------------------------------------------------------------- held-out validation layouts


def test_validation_layouts_keep_the_scenarios_clear_and_are_never_training_layouts():
    from cuprl.sim.layouts import validation_layouts

    layouts = validation_layouts(POOL4, ON, 6)
    again = validation_layouts(POOL4, dataclasses.replace(ON, base_fraction=0.7), 6)
    assert [w.obstacles for w in layouts] == [w.obstacles for w in again]  # base_fraction plays no part
    training = {drawn(seed, i).obstacles for seed in range(3) for i in range(20)}
    for i, world in enumerate(layouts):
        assert world.name == f"pool4~validation{i}"
        assert world.scenarios == POOL4.scenarios
        assert world.obstacles != POOL4.obstacles and world.obstacles not in training
        check_world(world)  # also: each goal is reachable from its start
        geometry = SceneGeometry.from_world(world)
        ends = [p for sc in world.scenarios.values() for p in (sc.start, sc.goal)]
        # Obstacles are vertical: the clearance of a start or goal is horizontal, at least gap_m.
        clear = geometry.obstacle_sdf(torch.tensor(ends, dtype=torch.float32))
        assert float(clear.min()) >= ON.gap_m - 1e-4


def test_validation_layouts_need_a_world_with_scenarios():
    from cuprl.sim.layouts import validation_layouts

    with pytest.raises(ConfigError, match="no fixed scenarios"):
        validation_layouts(dataclasses.replace(POOL4, scenarios={}), ON, 2)


@pytest.mark.parametrize(
    "overrides, match",
    [
        (["schedule.validation_layouts=2", "schedule.scenario_episodes=0"], "scenario_episodes"),
        (["schedule.select_by=validation"], "validation_layouts is 0"),
        (["schedule.validation_layouts=2", "schedule.select_by=latest"], "select_by"),
        (["schedule.validation_layouts=-1"], "validation_layouts"),
    ],
)
def test_bad_validation_settings_are_refused(overrides, match):
    from cuprl.train import make_config

    with pytest.raises(ConfigError, match=match):
        make_config("tiny", ["schedule.scenario_episodes=2", *overrides], algo="sac", world="pool4")


def test_use_world_flies_the_new_world_from_the_next_reset():
    from cuprl.sim.layouts import validation_layouts

    world = validation_layouts(POOL4, ON, 1)[0]
    env = gymnasium.make_vec(
        "cuprl/HUAUVNav-v0",
        num_envs=2,
        vectorization_mode="vector_entry_point",
        world="pool4",
        scenario="air-water",
        camera=False,
        range_sensor=True,
    )
    env.reset_tensor(seed=0)
    env.use_world(world)
    with pytest.raises(gymnasium.error.ResetNeeded):
        env.step_tensor(torch.zeros(2, 3))
    obs, info = env.reset_tensor(seed=0)
    assert env.sim.world is world
    expected = SceneGeometry.from_world(world).sdf(torch.as_tensor(info["position"], dtype=torch.float32))
    torch.testing.assert_close(torch.as_tensor(info["min_obstacle_distance"], dtype=torch.float32), expected)
    layouts_env = gymnasium.make_vec(
        "cuprl/HUAUVNav-v0",
        num_envs=1,
        vectorization_mode="vector_entry_point",
        world="pool4",
        camera=False,
        config=SimConfig(layouts=ON),
    )
    with pytest.raises(ConfigError, match="own random layouts"):
        layouts_env.use_world(world)


def test_rank_orders_evaluations_by_the_chosen_score():
    from cuprl.train.loop import rank

    def ev(aw, wa, vaw, vwa, ret=0.0):
        return {
            "eval/air-water_success": aw,
            "eval/water-air_success": wa,
            "eval/return": ret,
            "eval/validation_air-water_success": vaw,
            "eval/validation_water-air_success": vwa,
        }

    on_world, on_validation = ev(1.0, 1.0, 0.0, 0.25), ev(0.5, 0.5, 0.5, 0.5)
    assert rank(on_world) > rank(on_validation)  # no validation layouts: the world's scenarios
    assert rank(on_world, "scenarios", True) > rank(on_validation, "scenarios", True)
    assert rank(on_validation, "validation", True) > rank(on_world, "validation", True)
    assert rank(on_validation, "both", True) < rank(on_world, "both", True)  # 0.5 vs 0.5625
    assert rank(ev(1, 1, 0.5, 0.5, ret=1.0), "validation", True) > rank(
        ev(0, 0, 0.5, 0.5, 9.0), "validation", True
    )
    assert rank({"eval/success": 0.25, "eval/return": 2.0}) == (0.25, 2.0)


def test_a_training_run_logs_the_validation_layouts_and_keeps_best_by_them(tmp_path):
    import csv

    from cuprl.train import make_config, train
    from cuprl.train.rundir import BEST_FILE, load_tensors

    overrides = [
        "schedule.eval_every_steps=200",
        "schedule.scenario_episodes=1",
        "schedule.validation_layouts=2",
        "schedule.select_by=validation",
    ]
    cfg = make_config("tiny", overrides, algo="sac", world="pool4", steps=400, seed=0, device="cpu")
    train(cfg, tmp_path / "run", progress=False)
    with open(tmp_path / "run" / "metrics.csv") as f:
        rows = [r for r in csv.DictReader(f) if r.get("eval/validation_air-water_success")]
    assert len(rows) == 2
    for row in rows:
        for key in ("eval/validation_air-water_success", "eval/validation_water-air_success"):
            assert float(row[key]) in (0.0, 0.5, 1.0)  # one episode in each of two layouts
        assert 0.0 <= float(row["eval/validation_collision"]) <= 1.0
    best = load_tensors(tmp_path / "run" / BEST_FILE)
    assert len(best["best_score"]) == 3
