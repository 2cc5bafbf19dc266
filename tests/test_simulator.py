"""The batched simulator: collisions, arrivals and goal respawn, truncation, resets, sampling, seeded
determinism, batch independence, action validation, and configuration errors.

Vehicles are placed by hand (``place``) and held still with the kinematic model: action [-1, 0, 0] is a
zero velocity command, so a body at rest stays exactly where it was put.
"""

from __future__ import annotations

import dataclasses
import math
import textwrap

import pytest
import torch

from cuprl.config import from_dict
from cuprl.errors import ActionError, ConfigError
from cuprl.sim import task
from cuprl.sim.camera import CameraConfig
from cuprl.sim.dynamics import BodyState, DynamicsConfig, wrap_angle
from cuprl.sim.simulator import SimConfig, SimState, Simulator
from cuprl.sim.task import EVENT_ARRIVED, EVENT_COLLIDED, EVENT_NONE, EVENT_TIMEOUT, TaskConfig
from cuprl.sim.world import load_world

HOVER = (-1.0, 0.0, 0.0)  # zero forward speed, zero yaw rate, zero vertical speed
PILLAR = (2.0, 2.0)  # pool4 cylinder axis, r = 0.6 m
PILLAR_R = 0.6
HALF_WIDTH = 4.9  # inner wall faces at x, y = +-4.9


def hover(n: int) -> torch.Tensor:
    return torch.tensor([HOVER] * n)


def place(state: SimState, pos, yaw=None, goal=None) -> SimState:
    """``state`` with every vehicle at rest at ``pos`` (N, 3) (and optionally a new goal)."""
    pos = torch.as_tensor(pos, dtype=torch.float32)
    yaw = torch.zeros(pos.shape[0]) if yaw is None else torch.as_tensor(yaw, dtype=torch.float32)
    goal = state.goal if goal is None else torch.as_tensor(goal, dtype=torch.float32)
    return dataclasses.replace(
        state, body=BodyState.at_rest(pos, yaw), goal=goal, prev_dist=task.distance(pos, goal)
    )


def states_equal(a: SimState, b: SimState) -> bool:
    nested = ("body", "appearance")
    fields = [(getattr(a, f.name), getattr(b, f.name)) for f in dataclasses.fields(a) if f.name not in nested]
    for name in nested:
        x, y = getattr(a, name), getattr(b, name)
        fields += [(getattr(x, f.name), getattr(y, f.name)) for f in dataclasses.fields(x)]
    return all(torch.equal(x, y) for x, y in fields)


def rows(state: SimState, index) -> SimState:
    """The sub-batch ``index`` of a state."""
    take = lambda x: x[index]
    body = BodyState(**{f.name: take(getattr(state.body, f.name)) for f in dataclasses.fields(state.body)})
    rest = {f.name: take(getattr(state, f.name)) for f in dataclasses.fields(state) if f.name != "body"}
    return SimState(body=body, **rest)


def results_equal(a, b) -> bool:
    tensors = [(getattr(a, f.name), getattr(b, f.name)) for f in dataclasses.fields(a) if f.name != "frames"]
    tensors += [(getattr(a.frames, f.name), getattr(b.frames, f.name)) for f in dataclasses.fields(a.frames)]
    return all(torch.equal(x, y) for x, y in tensors)


# ------------------------------------------------------------------------------------------------ collision
def test_collision_starts_closer_than_0_62_m_to_a_pillar_or_a_wall(make_sim):
    sim = make_sim("pool4")
    px, py = PILLAR
    cases = [  # (position, expected clearance, collided)
        ((px + PILLAR_R + 0.63, py, 1.0), 0.63, False),
        ((px + PILLAR_R + 0.61, py, 1.0), 0.61, True),
        ((px, py - PILLAR_R - 0.63, -0.4), 0.63, False),  # under water the pillar still counts
        ((px, py - PILLAR_R - 0.61, -0.4), 0.61, True),
        ((HALF_WIDTH - 0.63, 0.0, 2.0), 0.63, False),
        ((HALF_WIDTH - 0.61, 0.0, 2.0), 0.61, True),
        ((0.0, -(HALF_WIDTH - 0.61), -0.3), 0.61, True),
    ]
    state, _ = sim.init_state(torch.arange(len(cases)))
    far_goal = torch.tensor([[-3.0, -3.0, 3.0]] * len(cases))
    state = place(state, [c[0] for c in cases], goal=far_goal)
    state, res = sim.step(state, hover(len(cases)))
    assert torch.equal(state.body.pos, torch.tensor([c[0] for c in cases]))  # held still
    torch.testing.assert_close(res.clearance, torch.tensor([c[1] for c in cases]), rtol=0, atol=1e-5)
    expected = torch.tensor([c[2] for c in cases])
    assert torch.equal(res.terminated, expected)
    assert torch.equal(res.event, torch.where(expected, EVENT_COLLIDED, EVENT_NONE))
    assert torch.equal(res.reward[expected], torch.full((int(expected.sum()),), -1.0))


def test_floor_and_ceiling_limits_collide(make_sim):
    sim = make_sim("pool4")
    zs = [-1.11, -1.09, 4.79, 4.81]
    state, _ = sim.init_state(torch.arange(4))
    state = place(state, [[0.0, 0.0, z] for z in zs], goal=torch.tensor([[-3.0, -3.0, 2.0]] * 4))
    _, res = sim.step(state, hover(4))
    assert res.terminated.tolist() == [True, False, False, True]
    assert res.event.tolist() == [EVENT_COLLIDED, EVENT_NONE, EVENT_NONE, EVENT_COLLIDED]


def test_water_surface_is_not_an_obstacle(make_sim):
    sim = make_sim("pool4")
    zs = [-0.05, -0.01, 0.0, 0.01, 0.05]
    state, _ = sim.init_state(torch.arange(len(zs)))
    state = place(state, [[0.0, 0.0, z] for z in zs], goal=torch.tensor([[-3.0, -3.0, 2.0]] * len(zs)))
    _, res = sim.step(state, hover(len(zs)))
    assert not bool(res.terminated.any())
    assert bool((res.event == EVENT_NONE).all())
    # Clearance is the horizontal distance to the pillars, whatever the height: the surface adds nothing.
    torch.testing.assert_close(res.clearance, torch.full((len(zs),), 2 * math.sqrt(2) - PILLAR_R))


@pytest.mark.parametrize("model", ["kinematic", "hydrone"])
def test_descent_through_the_surface_collides_only_at_the_floor_limit(make_sim, model):
    sim = make_sim("empty", model)
    state, _ = sim.init_state(torch.tensor([0]))
    state = place(state, [[0.0, 0.0, 0.5]], goal=torch.tensor([[3.5, 3.5, 3.5]]))
    dive = torch.tensor([[-1.0, 0.0, -1.0]])
    heights, crossed = [], False
    for _ in range(200):
        state, res = sim.step(state, dive)
        z = float(state.body.pos[0, 2])
        crossed = crossed or z < 0.0
        if bool(res.terminated[0]):
            break
        assert z >= -1.1, "below the floor limit without a collision"
        heights.append(z)
    else:
        pytest.fail("the dive never reached the floor limit")
    assert crossed and max(heights) > 0.0 and min(heights) < -1.0  # it went through z = 0 untouched
    assert z < -1.1 and int(res.event[0]) == EVENT_COLLIDED and float(res.reward[0]) == -1.0


# ------------------------------------------------------------------------------------------------ arrival
def test_arrival_respawns_the_goal_in_the_other_medium_and_the_episode_goes_on(make_sim):
    sim = make_sim("pool4")
    cfg = sim.cfg.task
    n = 8
    state, _ = sim.init_state(torch.arange(n))
    for goals_so_far in (1, 2):  # arrive twice: the goal medium flips each time
        old_goal = state.goal.clone()
        near = old_goal + torch.tensor([0.1, 0.0, 0.0])
        state = place(state, near)
        state, res = sim.step(state, hover(n))
        assert torch.equal(res.event, torch.full((n,), EVENT_ARRIVED))
        assert torch.equal(res.reward, torch.ones(n))
        assert not bool(res.terminated.any()) and not bool(res.truncated.any())
        torch.testing.assert_close(res.distance, torch.full((n,), 0.1), rtol=0, atol=1e-5)  # old goal
        new_goal = state.goal
        assert torch.equal(new_goal[:, 2] < 0, old_goal[:, 2] >= 0)  # other medium
        in_water = new_goal[:, 2] < 0
        z = new_goal[:, 2]
        lo = torch.where(in_water, cfg.water_z_m[0], cfg.air_z_m[0])
        hi = torch.where(in_water, cfg.water_z_m[1], cfg.air_z_m[1])
        assert bool(((z >= lo) & (z <= hi)).all())
        assert float(sim.geometry.sdf(new_goal).min()) >= cfg.clearance_m
        assert float((new_goal - near).norm(dim=-1).min()) >= cfg.min_goal_distance_m
        torch.testing.assert_close(state.prev_dist, (new_goal - near).norm(dim=-1), rtol=0, atol=1e-6)
        torch.testing.assert_close(res.pose[:, 0], state.prev_dist)  # the observation sees the new goal
        assert torch.equal(state.goals, torch.full((n,), goals_so_far + 1))
        assert torch.equal(state.steps, torch.ones(n, dtype=torch.int64) * goals_so_far)

    # The step after a respawn scores progress towards the new goal (holding still: exactly 0).
    state, res = sim.step(state, hover(n))
    assert torch.equal(res.reward, torch.zeros(n))


def test_scenario_episode_terminates_on_arrival(make_sim):
    sim = make_sim("pool4", task={"scenario": "air-water"})
    goal = torch.tensor(sim.world.scenario("air-water").goal)
    state, _ = sim.init_state(torch.arange(2))
    state = place(state, goal + torch.tensor([[0.0, 0.2, 0.0], [0.0, 0.5, 0.0]]))
    state, res = sim.step(state, hover(2))
    assert res.event.tolist() == [EVENT_ARRIVED, EVENT_NONE]
    assert res.terminated.tolist() == [True, False]
    assert res.reward[0].item() == 1.0
    assert torch.equal(state.goal, goal.expand(2, 3))  # no respawn


# ------------------------------------------------------------------------------------------------ truncation
def test_truncation_at_max_episode_steps_is_not_termination(make_sim):
    sim = make_sim("empty", "hydrone", max_episode_steps=5)
    n = 4
    state, _ = sim.init_state(torch.arange(n))
    for step in range(1, 6):
        state, res = sim.step(state, hover(n))
        assert not bool(res.terminated.any())
        assert bool(res.truncated.all()) == (step == 5) and bool(res.truncated.any()) == (step == 5)
    assert torch.equal(res.event, torch.full((n,), EVENT_TIMEOUT))
    state, res = sim.step(state, hover(n), reset_mask=res.truncated)
    assert bool(res.reset.all()) and torch.equal(state.steps, torch.zeros(n, dtype=torch.int64))


def test_default_episode_truncates_at_step_1000(make_sim):
    assert SimConfig().max_episode_steps == 1000
    # One physics substep per control step keeps 1000 steps quick; truncation counts control steps only.
    sim = make_sim("empty", "kinematic", image_px=16, ctrl_dt_s=DynamicsConfig().sim_dt_s)
    state, _ = sim.init_state(torch.tensor([3]))
    still = hover(1)
    steps = 0
    while steps < 1001:
        state, res = sim.step(state, still)
        steps += 1
        if bool(res.truncated[0]) or bool(res.terminated[0]):
            break
    assert steps == 1000
    assert bool(res.truncated[0]) and not bool(res.terminated[0]) and int(res.event[0]) == EVENT_TIMEOUT


# ------------------------------------------------------------------------------------------------ resets
def _medium_ok(cfg: TaskConfig, p: torch.Tensor, in_water: torch.Tensor) -> bool:
    z = p[:, 2]
    lo = torch.where(in_water, cfg.water_z_m[0], cfg.air_z_m[0])
    hi = torch.where(in_water, cfg.water_z_m[1], cfg.air_z_m[1])
    return bool(((z >= lo) & (z <= hi)).all())


@pytest.mark.parametrize("world", ["pool4", "maze"])
def test_sampled_starts_and_goals_are_clear_and_in_alternating_media(make_sim, world):
    sim = make_sim(world)
    cfg = sim.cfg.task
    n = 64
    state, res = sim.init_state(torch.arange(n) + 100)
    previous_start_in_water = None
    for _ in range(3):  # episodes 0, 1, 2
        start, goal = state.body.pos, state.goal
        start_in_water, goal_in_water = start[:, 2] < 0, goal[:, 2] < 0
        assert torch.equal(start_in_water, ~goal_in_water)  # start and first goal in different media
        assert _medium_ok(cfg, start, start_in_water) and _medium_ok(cfg, goal, goal_in_water)
        assert float(sim.geometry.sdf(start).min()) >= cfg.clearance_m
        assert float(sim.geometry.sdf(goal).min()) >= cfg.clearance_m
        assert float((goal - start).norm(dim=-1).min()) >= cfg.min_goal_distance_m
        assert 0 < int(start_in_water.sum()) < n  # a batch starts in both media
        assert bool((start.abs()[:, :2] <= HALF_WIDTH - cfg.clearance_m).all())
        assert bool((state.body.yaw.abs() <= math.pi).all()) and float(state.body.yaw.std()) > 1.0
        if previous_start_in_water is not None:
            assert torch.equal(start_in_water, ~previous_start_in_water)  # starts alternate per episode
        torch.testing.assert_close(state.prev_dist, (goal - start).norm(dim=-1))
        assert bool(res.reset.all()) and torch.equal(state.steps, torch.zeros(n, dtype=torch.int64))
        previous_start_in_water = start_in_water
        state, res = sim.reset(state, torch.ones(n, dtype=torch.bool))


@pytest.mark.parametrize("world", ["empty", "pool4", "maze", "pool4-test", "maze-test"])
@pytest.mark.parametrize("scenario", ["air-water", "water-air"])
def test_scenario_reset_jitters_the_start_and_keeps_the_goal(make_sim, world, scenario):
    sim = make_sim(world, task={"scenario": scenario})
    scen = load_world(world).scenario(scenario)
    n = 64
    state, _ = sim.init_state(torch.arange(n))
    starts = []
    for _ in range(2):
        offset = state.body.pos - torch.tensor(scen.start)
        assert float(offset.abs().max()) <= 0.1 + 1e-5
        assert float(offset.std()) > 0.03  # jittered, not fixed
        yaw_off = wrap_angle(state.body.yaw - scen.start_yaw)
        assert float(yaw_off.abs().max()) <= math.radians(5.0) + 1e-5 and float(yaw_off.std()) > 0.02
        assert torch.equal(state.goal, torch.tensor(scen.goal).expand(n, 3))
        starts.append(state.body.pos)
        state, _ = sim.reset(state, torch.ones(n, dtype=torch.bool))
    assert not torch.equal(starts[0], starts[1])  # each episode draws its own jitter


def test_reset_redraws_only_the_masked_rows(make_sim):
    sim = make_sim("pool4", "hydrone")
    n = 4
    state, _ = sim.init_state(torch.arange(n))
    for _ in range(2):
        state, _ = sim.step(state, torch.tensor([[0.5, 0.2, 0.1]] * n))
    mask = torch.tensor([False, True, False, True])
    new, res = sim.reset(state, mask)
    assert torch.equal(res.reset, mask)
    assert states_equal(rows(new, ~mask), rows(state, ~mask))
    assert torch.equal(new.episode, state.episode + mask.long())
    assert torch.equal(new.steps, torch.where(mask, 0, state.steps))
    assert not torch.equal(new.body.pos[mask], state.body.pos[mask])


def test_reset_mask_rows_are_reset_and_the_others_stepped(make_sim):
    sim = make_sim("pool4", "hydrone")
    n = 4
    state, _ = sim.init_state(torch.arange(n) + 20)
    for _ in range(2):
        state, _ = sim.step(state, torch.tensor([[0.0, 0.3, 0.2]] * n))
    mask = torch.tensor([True, False, True, False])
    action = torch.tensor([[1.0, 1.0, 1.0], [0.5, -0.5, 0.2], [-1.0, 1.0, -1.0], [0.1, 0.0, -0.3]])
    new, res = sim.step(state, action, reset_mask=mask)
    stepped, stepped_res = sim.step(state, action)  # oracle for the other rows
    reset, reset_res = sim.reset(state, mask)  # oracle for the masked rows
    assert states_equal(rows(new, ~mask), rows(stepped, ~mask))
    assert states_equal(rows(new, mask), rows(reset, mask))
    assert torch.equal(res.reset, mask)
    assert torch.equal(res.reward[mask], torch.zeros(2))
    assert torch.equal(res.reward[~mask], stepped_res.reward[~mask])
    assert not bool(res.terminated[mask].any()) and not bool(res.truncated[mask].any())
    assert torch.equal(res.event[mask], torch.full((2,), EVENT_NONE))
    assert torch.equal(res.pose, torch.where(mask[:, None], reset_res.pose, stepped_res.pose))
    assert torch.equal(
        res.frames.rgb, torch.where(mask[:, None, None, None], reset_res.frames.rgb, stepped_res.frames.rgb)
    )
    # The masked rows' actions were ignored.
    other = action.clone()
    other[mask] = torch.tensor([0.3, -0.7, 0.9])
    again, _ = sim.step(state, other, reset_mask=mask)
    assert states_equal(rows(again, mask), rows(new, mask))


# ------------------------------------------------------------------------------------------------ RNG
def _rollout(sim: Simulator, seeds: torch.Tensor, actions: torch.Tensor):
    state, res = sim.init_state(seeds)
    out = [(state, res)]
    for a in actions:
        done = res.terminated | res.truncated
        state, res = sim.step(state, a, reset_mask=done)
        out.append((state, res))
    return out


def _actions(steps: int, n: int, seed: int = 0) -> torch.Tensor:
    return torch.rand(steps, n, 3, generator=torch.Generator().manual_seed(seed)) * 2 - 1


def test_same_seeds_and_actions_give_bitwise_identical_rollouts(make_sim):
    sims = [make_sim("pool4", "hydrone", disturbances=True) for _ in range(2)]
    seeds, actions = torch.tensor([0, 1, 2, 3]), _actions(10, 4)
    a, b = (_rollout(sim, seeds, actions) for sim in sims)
    for (sa, ra), (sb, rb) in zip(a, b):
        assert states_equal(sa, sb) and results_equal(ra, rb)
    assert float(a[-1][0].body.wind.abs().max()) > 0  # the disturbances were on
    c = _rollout(sims[0], seeds + 10, actions)
    for i in range(4):
        assert not torch.equal(c[-1][0].body.pos[i], a[-1][0].body.pos[i])
        assert not torch.equal(c[0][0].body.wind[i], a[0][0].body.wind[i])
        assert not torch.equal(c[-1][1].frames.rgb[i], a[-1][1].frames.rgb[i])


def test_an_env_in_a_batch_evolves_exactly_like_the_same_seed_alone(make_sim):
    sim = make_sim("maze", "hydrone")
    s, n, steps = 11, 4, 10
    actions = _actions(steps, n, seed=1)
    batch = _rollout(sim, torch.arange(n) + s, actions)
    for i in range(n):
        alone = _rollout(sim, torch.tensor([s + i]), actions[:, i : i + 1])
        for (sb, rb), (sa, ra) in zip(batch, alone):
            assert states_equal(rows(sb, slice(i, i + 1)), sa)
            assert torch.equal(rb.frames.rgb[i : i + 1], ra.frames.rgb)
            assert torch.equal(rb.frames.depth_m[i : i + 1], ra.frames.depth_m)
            assert torch.equal(rb.reward[i : i + 1], ra.reward) and torch.equal(rb.pose[i : i + 1], ra.pose)


# ------------------------------------------------------------------------------------------------ actions
@pytest.mark.parametrize("bad", [float("nan"), float("inf"), float("-inf")])
def test_non_finite_actions_raise_action_error(make_sim, bad):
    sim = make_sim("empty")
    state, _ = sim.init_state(torch.arange(3))
    action = hover(3)
    action[1, 2] = bad
    with pytest.raises(ActionError, match=r"NaN or inf.*\[1\]"):
        sim.step(state, action)


@pytest.mark.parametrize("shape", [(2, 2), (3, 3), (2,), (3,), (2, 3, 1)])
def test_wrong_action_shape_raises_action_error(make_sim, shape):
    sim = make_sim("empty")
    state, _ = sim.init_state(torch.arange(2))
    with pytest.raises(ActionError, match=r"shape \(2, 3\)"):
        sim.step(state, torch.zeros(shape))


def test_out_of_range_actions_are_clipped(make_sim):
    sim = make_sim("empty", "hydrone")
    state, _ = sim.init_state(torch.arange(2))
    over = torch.tensor([[5.0, 5.0, 5.0], [-5.0, -7.0, -1e6]])
    clipped = torch.tensor([[1.0, 1.0, 1.0], [-1.0, -1.0, -1.0]])
    a, b = state, state
    for _ in range(3):
        (a, ra), (b, rb) = sim.step(a, over), sim.step(b, clipped)
        assert states_equal(a, b) and results_equal(ra, rb)


def test_actions_may_come_as_numpy_or_float64(make_sim):
    sim = make_sim("empty", "hydrone")
    state, _ = sim.init_state(torch.arange(2))
    action = [[0.5, -0.2, 0.1], [0.0, 0.3, -0.4]]
    a, _ = sim.step(state, torch.tensor(action, dtype=torch.float64))
    b, _ = sim.step(state, torch.tensor(action, dtype=torch.float32))
    assert states_equal(a, b)


# ------------------------------------------------------------------------------------------------ config
def test_unknown_top_level_key_is_a_config_error_naming_the_right_one():
    with pytest.raises(ConfigError, match=r"'wrold'.*'world'"):
        from_dict(SimConfig, {"wrold": "pool4"})


def test_unknown_nested_key_is_a_config_error():
    with pytest.raises(ConfigError, match=r"task.*'rewrad'.*'reward'"):
        from_dict(SimConfig, {"task": {"rewrad": "ref"}})
    with pytest.raises(ConfigError, match="kp"):
        from_dict(SimConfig, {"dynamics": {"hydrone": {"kp": 3.0}}})


def test_plain_data_builds_the_same_config_as_the_dataclasses():
    built = from_dict(
        SimConfig, {"world": "maze", "task": {"reward": "ref"}, "dynamics": {"model": "kinematic"}}
    )
    assert built == SimConfig(
        world="maze", task=TaskConfig(reward="ref"), dynamics=DynamicsConfig(model="kinematic")
    )


def test_a_scalar_for_a_nested_table_is_a_config_error():
    with pytest.raises(ConfigError, match="task"):
        from_dict(SimConfig, {"task": "ref"})


def test_a_string_for_the_dynamics_table_is_a_config_error():
    with pytest.raises(ConfigError, match="dynamics"):
        from_dict(SimConfig, {"dynamics": "kinematic"})


def test_a_config_from_plain_data_is_hashable_like_the_defaults():
    built = from_dict(SimConfig, {"task": {"air_z_m": [0.3, 3.5], "water_z_m": [-0.5, -0.3]}})
    assert hash(built) == hash(SimConfig(task=TaskConfig(air_z_m=(0.3, 3.5), water_z_m=(-0.5, -0.3))))


@pytest.mark.parametrize("bad", ["air_water", "water", "Air-Water"])
def test_unknown_scenario_name_is_a_config_error(bad):
    with pytest.raises(ConfigError, match="air-water"):
        TaskConfig(scenario=bad)


def test_scenario_the_world_lacks_is_a_config_error(tmp_path):
    path = tmp_path / "bare.toml"
    path.write_text(textwrap.dedent('name = "bare"\n'))
    cfg = SimConfig(world=str(path), task=TaskConfig(scenario="air-water"), camera=CameraConfig(16, 16))
    with pytest.raises(ConfigError, match=r"bare.*no scenario 'air-water'"):
        Simulator(cfg)


@pytest.mark.parametrize("ctrl_dt_s", [0.015, 0.205, 0.001])
def test_control_period_must_be_a_whole_number_of_physics_steps(ctrl_dt_s):
    with pytest.raises(ConfigError, match="ctrl_dt_s"):
        SimConfig(ctrl_dt_s=ctrl_dt_s)
    with pytest.raises(ConfigError, match="ctrl_dt_s"):
        from_dict(SimConfig, {"ctrl_dt_s": ctrl_dt_s})


@pytest.mark.parametrize("steps", [0, -3, 2.5])
def test_max_episode_steps_must_be_a_positive_integer(steps):
    with pytest.raises(ConfigError, match="max_episode_steps"):
        SimConfig(max_episode_steps=steps)


def test_a_task_with_other_limits_rechecks_the_world() -> None:
    from cuprl.errors import WorldFileError

    cfg = SimConfig(world="pool4")
    Simulator(cfg)  # the default task's limits, checked when the world loaded
    wide = dataclasses.replace(cfg, task=dataclasses.replace(cfg.task, collision_radius_m=2.5))
    with pytest.raises(WorldFileError, match="scenarios"):
        Simulator(wide)
