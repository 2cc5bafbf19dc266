"""The task's pure functions: reward (paper eq. 3 and the ref extras), the pose vector, the collision rule
and start/goal sampling, each against a closed form or a naive oracle."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from cuprl.errors import ConfigError
from cuprl.sim import rng, task
from cuprl.sim.geometry import SceneGeometry
from cuprl.sim.task import TaskConfig
from cuprl.sim.world import load_world

PAPER = TaskConfig()
REF = TaskConfig(reward="ref")


def t(values) -> torch.Tensor:
    return torch.tensor(values, dtype=torch.float32)


def b(values) -> torch.Tensor:
    return torch.tensor(values, dtype=torch.bool)


# ------------------------------------------------------------------------------------------------ reward
def test_reward_is_plus_one_on_arrival_minus_one_on_collision_else_scaled_progress():
    prev = t([2.0, 2.0, 2.0, 2.0, 1.0])
    dist = t([0.3, 1.5, 1.9, 2.2, 1.0])
    arrived = b([True, False, False, False, False])
    crashed = b([False, True, False, False, False])
    z = t([1.0, 1.0, 1.0, 1.0, 1.0])
    r = task.reward(PAPER, prev, dist, arrived, crashed, z)
    expected = t([1.0, -1.0, 0.1 * (2.0 - 1.9), 0.1 * (2.0 - 2.2), 0.0])
    assert r.dtype == torch.float32
    torch.testing.assert_close(r, expected, rtol=0, atol=1e-6)


@pytest.mark.parametrize(
    ("z", "progress", "expected"),
    [
        (-0.10, 0.05, 0.005 + 0.01),  # in the band -0.23 < z < -0.05, positive reward
        (-0.10, -0.05, -0.005 - 0.01),  # in the band, negative reward
        (-0.10, 0.0, 0.0),  # in the band, zero reward: nothing added (ref code)
        (-0.22, 0.05, 0.015),
        (-0.06, 0.05, 0.015),
        (-0.23, 0.05, 0.005),  # band bounds are open
        (-0.05, 0.05, 0.005),
        (-0.50, 0.05, 0.005),  # between the band and the deep-water limit
        (-0.80, 0.05, -0.1),  # deeper than -0.75: the reward is replaced (ref code), not added to
        (-0.80, -0.05, -0.1),
        (1.50, 0.05, 0.005),  # in air
    ],
)
def test_ref_reward_surface_band_and_deep_water_terms(z, progress, expected):
    prev = t([2.0])
    dist = prev - progress
    no = b([False])
    paper = task.reward(PAPER, prev, dist, no, no, t([z]))
    ref = task.reward(REF, prev, dist, no, no, t([z]))
    torch.testing.assert_close(paper, t([0.1 * progress]), rtol=0, atol=1e-6)
    torch.testing.assert_close(ref, t([expected]), rtol=0, atol=1e-6)


def test_ref_shaping_leaves_arrival_and_collision_rewards_exact():
    prev, dist = t([2.0, 2.0]), t([0.3, 1.9])
    arrived, crashed = b([True, False]), b([False, True])
    r = task.reward(REF, prev, dist, arrived, crashed, t([-0.1, -0.8]))
    torch.testing.assert_close(r, t([1.0, -1.0]), rtol=0, atol=0)


def test_proximity_penalty_is_linear_from_its_start_to_the_collision_radius():
    cfg = dataclasses.replace(PAPER, proximity_penalty=0.05, proximity_m=1.0)
    clearance = t([2.0, 1.0, 0.81, 0.62, 0.5, 0.7, 0.7])
    n = clearance.numel()
    prev, dist = t([2.0] * n), t([1.9] * n)
    arrived = b([False] * 5 + [True, False])
    crashed = b([False] * 6 + [True])
    r = task.reward(cfg, prev, dist, arrived, crashed, t([1.0] * n), clearance)
    progress = 0.1 * (2.0 - 1.9)
    near = [0.0, 0.0, 0.5, 1.0, 1.0]  # (1.0 - c) / (1.0 - 0.62), clamped to [0, 1]
    expected = [progress - 0.05 * f for f in near] + [1.0, -1.0]  # arrival and collision stay exact
    torch.testing.assert_close(r, t(expected), rtol=0, atol=1e-6)
    # off, the clearance changes nothing (and need not be given)
    torch.testing.assert_close(
        task.reward(PAPER, prev, dist, arrived, crashed, t([1.0] * n)),
        task.reward(PAPER, prev, dist, arrived, crashed, t([1.0] * n), clearance),
    )
    with pytest.raises(ValueError, match="clearance"):
        task.reward(cfg, prev, dist, arrived, crashed, t([1.0] * n))


def test_step_penalty_is_paid_by_navigating_steps_only():
    cfg = dataclasses.replace(PAPER, step_penalty=0.003)
    prev, dist = t([2.0, 2.0, 2.0, 2.0]), t([1.9, 2.0, 0.3, 1.9])
    arrived, crashed = b([False, False, True, False]), b([False, False, False, True])
    r = task.reward(cfg, prev, dist, arrived, crashed, t([1.0] * 4))
    # a step forward, a hover (eq. 3 pays 0 there), arrival and collision exact
    torch.testing.assert_close(r, t([0.1 * 0.1 - 0.003, -0.003, 1.0, -1.0]), rtol=0, atol=1e-7)


@pytest.mark.parametrize(
    "changes, match",
    [
        ({"step_penalty": -0.001}, "step_penalty"),
        ({"step_penalty": float("nan")}, "step_penalty"),
        ({"proximity_penalty": -0.1}, "proximity_penalty"),
        ({"proximity_penalty": True}, "proximity_penalty"),
        ({"proximity_m": float("inf")}, "proximity_m"),
        ({"proximity_penalty": 0.05, "proximity_m": 0.5}, "exceed collision_radius_m"),
    ],
)
def test_bad_proximity_settings_are_config_errors(changes, match):
    with pytest.raises(ConfigError, match=match):
        dataclasses.replace(PAPER, **changes)


def test_paper_reward_ignores_height():
    prev, dist = t([2.0] * 4), t([1.9] * 4)
    no = b([False] * 4)
    r = task.reward(PAPER, prev, dist, no, no, t([-0.1, -0.8, 0.5, 3.0]))
    assert torch.all(r == r[0])


# ------------------------------------------------------------------------------------------------ pose
@pytest.mark.parametrize(
    ("pos", "yaw", "goal", "d", "yaw_err", "pitch"),
    [
        ((0, 0, 1), 0.0, (2, 0, 1), 2.0, 0.0, 0.0),  # straight ahead
        ((0, 0, 1), 0.0, (0, 2, 1), 2.0, math.pi / 2, 0.0),  # to the left
        ((0, 0, 1), 0.0, (0, -2, 1), 2.0, -math.pi / 2, 0.0),  # to the right
        ((0, 0, 1), math.pi / 2, (0, 2, 1), 2.0, 0.0, 0.0),  # ahead after turning left
        ((0, 0, 1), 0.0, (1, 0, 2), math.sqrt(2), 0.0, math.pi / 4),  # above at 45 deg
        ((0, 0, 1), 0.0, (1, 0, 0), math.sqrt(2), 0.0, -math.pi / 4),  # below at 45 deg
        ((0, 0, -0.5), 0.0, (0, 0, 1.5), 2.0, 0.0, math.pi / 2),  # straight up
        ((1, 1, 0.5), 0.0, (4, 5, 0.5), 5.0, math.atan2(4, 3), 0.0),
        ((0, 0, 1), 3.0, (math.cos(-3.0), math.sin(-3.0), 1), 1.0, 2 * math.pi - 6.0, 0.0),  # wraps
    ],
)
def test_pose_vector_closed_forms(pos, yaw, goal, d, yaw_err, pitch):
    out = task.pose_vector(t([pos]), t([yaw]), t([goal]), "paper")
    assert out.shape == (1, 4) and out.dtype == torch.float32
    torch.testing.assert_close(out[0], t([d, yaw_err, pitch, pos[2]]), rtol=0, atol=1e-5)


def test_pose_yaw_error_lies_in_minus_pi_pi():
    # Goal straight behind: +pi is the representative (the half-open interval (-pi, pi]).
    out = task.pose_vector(t([[0, 0, 1]]), t([0.0]), t([[-2, 0, 1]]))
    assert -math.pi < float(out[0, 1]) <= math.pi + 1e-6
    assert abs(abs(float(out[0, 1])) - math.pi) < 1e-6


def test_pose_vector_matches_a_body_frame_oracle():
    gen = np.random.default_rng(0)
    n = 2000
    pos = gen.uniform(-4, 4, (n, 3))
    goal = gen.uniform(-4, 4, (n, 3))
    yaw = gen.uniform(-math.pi, math.pi, n)
    delta = goal - pos
    # Oracle: rotate the offset into the body frame (x forward, y left) and read its angles there.
    fwd = np.cos(yaw) * delta[:, 0] + np.sin(yaw) * delta[:, 1]
    left = -np.sin(yaw) * delta[:, 0] + np.cos(yaw) * delta[:, 1]
    expected_yaw = np.arctan2(left, fwd)
    expected_pitch = np.arctan2(delta[:, 2], np.hypot(delta[:, 0], delta[:, 1]))
    out = task.pose_vector(t(pos), t(yaw), t(goal)).double().numpy()
    np.testing.assert_allclose(out[:, 0], np.linalg.norm(delta, axis=1), atol=1e-5)
    yaw_diff = np.angle(np.exp(1j * (out[:, 1] - expected_yaw)))  # compare on the circle
    np.testing.assert_allclose(yaw_diff, 0.0, atol=1e-5)
    np.testing.assert_allclose(out[:, 2], expected_pitch, atol=1e-5)
    np.testing.assert_allclose(out[:, 3], pos[:, 2], atol=1e-6)
    assert np.all((out[:, 1] > -math.pi) & (out[:, 1] <= math.pi + 1e-6))


def test_ref9_pose_layout_is_yaw_err_pitch_d_position_goal():
    pos, yaw, goal = t([[0.5, -1.0, 2.0]]), t([0.3]), t([[-1.5, 2.0, -0.4]])
    paper = task.pose_vector(pos, yaw, goal, "paper")[0]
    ref9 = task.pose_vector(pos, yaw, goal, "ref9")[0]
    assert ref9.shape == (9,) and ref9.dtype == torch.float32
    d, yaw_err, pitch, _ = paper.tolist()
    torch.testing.assert_close(ref9, t([yaw_err, pitch, d, 0.5, -1.0, 2.0, -1.5, 2.0, -0.4]))
    assert TaskConfig(pose="ref9").pose_dim == 9 and PAPER.pose_dim == 4


@settings(max_examples=60, deadline=None)
@given(
    yaw=st.floats(-math.pi, math.pi),
    vel=st.tuples(*(st.floats(-1.0, 1.0),) * 3),
    yaw_rate=st.floats(-1.0, 1.0),
)
def test_paper_vel_pose_is_the_paper_pose_and_the_body_frame_velocity(yaw, vel, yaw_rate):
    pos, goal = t([[0.5, -1.0, 2.0]]), t([[-1.5, 2.0, -0.4]])
    out = task.pose_vector(pos, t([yaw]), goal, "paper_vel", t([vel]), t([yaw_rate]))[0]
    assert out.shape == (8,) and out.dtype == torch.float32
    torch.testing.assert_close(out[:4], task.pose_vector(pos, t([yaw]), goal, "paper")[0])
    # oracle: the world velocity in the frame whose x is the heading and y its left, by a rotation matrix
    c, s = math.cos(yaw), math.sin(yaw)
    rotation = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    body = rotation.T @ np.asarray(vel)
    np.testing.assert_allclose(out[4:].numpy(), [*body, yaw_rate], rtol=0, atol=1e-6)
    assert TaskConfig(pose="paper_vel").pose_dim == 8
    low, high = task.pose_bounds("paper_vel", 5.0)
    assert np.all(np.asarray(low) <= out.numpy()) and np.all(out.numpy() <= np.asarray(high))


def test_paper_vel_pose_needs_the_velocity():
    with pytest.raises(ValueError, match="paper_vel"):
        task.pose_vector(t([[0, 0, 1]]), t([0.0]), t([[1, 0, 1]]), "paper_vel")


def test_distance_is_euclidean():
    torch.testing.assert_close(task.distance(t([[0, 0, 0], [1, 2, 3]]), t([[3, 4, 0], [1, 2, 3]])), t([5, 0]))


# ------------------------------------------------------------------------------------------------ collision
def test_collision_rule_is_clearance_below_radius_or_outside_the_z_limits():
    clearance = t([0.63, 0.61, 5.0, 5.0, 5.0, 5.0, 5.0, 5.0])
    z = t([1.0, 1.0, -1.09, -1.11, 4.79, 4.81, -0.05, 0.05])
    pos = torch.stack([torch.zeros(8), torch.zeros(8), z], -1)
    hit = task.collided(PAPER, pos, clearance)
    assert hit.tolist() == [False, True, False, True, False, True, False, False]


# ------------------------------------------------------------------------------------------------ sampling
@pytest.mark.parametrize("world", ["pool4", "maze", "pool4-test", "maze-test", "empty"])
@pytest.mark.parametrize("in_water", [False, True], ids=["air", "water"])
def test_sampled_positions_keep_clearance_and_medium_height(world, in_water):
    geometry = SceneGeometry.from_world(load_world(world))
    n = 512
    key = rng.derive_key(torch.arange(n), 0, rng.START)
    away = torch.tensor([[0.0, 0.0, 1.0]]).expand(n, 3)
    p = task.sample_positions(PAPER, geometry, key, torch.full((n,), in_water), away_from=away)
    assert p.shape == (n, 3) and p.dtype == torch.float32
    lo, hi = PAPER.water_z_m if in_water else PAPER.air_z_m
    assert bool(((p[:, 2] >= lo) & (p[:, 2] <= hi)).all())
    assert float(geometry.sdf(p).min()) >= PAPER.clearance_m
    assert float((p - away).norm(dim=-1).min()) >= PAPER.min_goal_distance_m
    # The draws spread over the arena, not a few repeated points.
    assert len({tuple(row) for row in p.tolist()}) == n


def test_sampling_is_a_pure_function_of_each_rows_key():
    geometry = SceneGeometry.from_world(load_world("maze"))
    key = rng.derive_key(torch.arange(64), 5, rng.GOAL, 0)
    water = torch.arange(64) % 2 == 0
    full = task.sample_positions(PAPER, geometry, key, water)
    perm = torch.randperm(64, generator=torch.Generator().manual_seed(0))
    assert torch.equal(task.sample_positions(PAPER, geometry, key[perm], water[perm]), full[perm])
    assert torch.equal(task.sample_positions(PAPER, geometry, key[3:4], water[3:4]), full[3:4])
