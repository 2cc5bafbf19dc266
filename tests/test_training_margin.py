"""The training margin (issue 12): training episodes collide ``env.task.training_margin_m`` farther from
obstacles and walls than the SPEC's 0.62 m radius; scenario episodes and every evaluation env do not.
Beside it, the proximity penalty (``env.task.proximity_penalty``) as the simulator pays it.

Simulators run with the camera off: only collisions are under test.
"""

from __future__ import annotations

import dataclasses
import math

import pytest
import torch

from cuprl.config import from_dict
from cuprl.errors import ConfigError
from cuprl.sim import task
from cuprl.sim.layouts import LayoutConfig
from cuprl.sim.simulator import SimConfig
from cuprl.sim.task import EVENT_COLLIDED, TaskConfig
from cuprl.train import make_config

N = 256
MARGIN = 0.1
PILLAR = (2.0, 2.0)  # pool4's (2, 2) pillar, radius 0.6


def ring_of_starts(sim, clearance_m: torch.Tensor):
    """Episode starts around pool4's (2, 2) pillar at the given clearances, at z = 1, facing away."""
    state, _ = sim.init_state(torch.arange(len(clearance_m)))
    angle = torch.linspace(0.0, 2.0 * math.pi, len(clearance_m) + 1)[:-1]
    reach = 0.6 + clearance_m
    pos = torch.stack(
        [PILLAR[0] + reach * angle.cos(), PILLAR[1] + reach * angle.sin(), torch.ones_like(angle)], -1
    )
    body = dataclasses.replace(state.body, pos=pos, yaw=angle)
    return dataclasses.replace(state, body=body)


def collisions_after_one_step(make_sim, clearance_m: torch.Tensor, **task_kwargs):
    sim = make_sim("pool4", camera_enabled=False, task=task_kwargs)
    state = ring_of_starts(sim, clearance_m)
    stepped, out = sim.step(state, torch.zeros(len(clearance_m), 3))
    return out.event == EVENT_COLLIDED, sim.geometry.sdf(stepped.body.pos)


def test_training_episodes_collide_inside_the_margin_and_only_there(make_sim):
    clearance = torch.linspace(0.55, 0.85, N)
    crashed, after = collisions_after_one_step(make_sim, clearance, training_margin_m=MARGIN)
    assert torch.equal(crashed, after < 0.62 + MARGIN)
    plain, plain_after = collisions_after_one_step(make_sim, clearance)
    assert torch.equal(plain, plain_after < 0.62)
    # The rows that make the difference exist: clear of 0.62 m after the step, inside 0.72 m.
    band = (after >= 0.62) & (after < 0.62 + MARGIN)
    assert int(band.sum()) > 10 and bool(crashed[band].all()) and not bool(plain[band].any())


@pytest.mark.parametrize("scenario", ["air-water", "water-air"])
def test_scenario_episodes_ignore_the_margin(make_sim, scenario):
    clearance = torch.linspace(0.55, 0.85, N)
    margin, _ = collisions_after_one_step(make_sim, clearance, scenario=scenario, training_margin_m=MARGIN)
    plain, _ = collisions_after_one_step(make_sim, clearance, scenario=scenario)
    assert torch.equal(margin, plain)


def test_the_collision_clearance_is_the_radius_plus_the_margin_in_training_only():
    assert TaskConfig(training_margin_m=0.25).collision_clearance_m == pytest.approx(0.87)
    assert TaskConfig(scenario="water-air", training_margin_m=0.25).collision_clearance_m == 0.62
    assert TaskConfig().collision_clearance_m == 0.62
    clearance = torch.tensor([0.6, 0.7, 0.9])
    pos = torch.tensor([[0.0, 0.0, 1.0]]).expand(3, 3)
    assert task.collided(TaskConfig(training_margin_m=0.25), pos, clearance).tolist() == [True, True, False]


def test_evaluation_envs_fly_under_the_spec_radius():
    cfg = make_config("cpu", ["env.task.training_margin_m=0.1"], algo="sac", world="pool4")
    assert cfg.env_config().task.training_margin_m == 0.1
    assert cfg.env_config(evaluation=True).task.training_margin_m == 0.0
    assert cfg.env_config(evaluation=True).task.collision_clearance_m == 0.62


def test_random_layouts_need_gaps_wider_than_twice_radius_plus_margin():
    layouts = LayoutConfig(enabled=True, gap_m=1.4)
    SimConfig(layouts=layouts, task=TaskConfig(training_margin_m=0.05))
    with pytest.raises(ConfigError, match=r"gap_m=1.4 m .*training_margin_m.* above 1.44"):
        SimConfig(layouts=layouts, task=TaskConfig(training_margin_m=0.1))


@pytest.mark.parametrize("bad", [-0.1, float("inf"), float("nan"), "wide", True, None])
def test_a_bad_margin_is_a_config_error(bad):
    with pytest.raises(ConfigError, match=r"task\.training_margin_m=.* must be a finite number of m >= 0"):
        TaskConfig(training_margin_m=bad)


def test_a_margin_read_from_a_table_becomes_a_float():
    cfg = from_dict(TaskConfig, {"training_margin_m": 0})
    assert cfg.training_margin_m == 0.0 and isinstance(cfg.training_margin_m, float)


def test_the_simulator_pays_the_proximity_penalty_near_obstacles(make_sim):
    # One step with zero action from clearances 0.7 to 1.2 m around the pillar: with the penalty on, each
    # reward drops by the penalty's share at the clearance after the step, and by nothing beyond 1 m.
    clearance = torch.linspace(0.7, 1.2, 16)
    rewards, after = [], None
    for penalty in (0.0, 0.05):
        sim = make_sim("pool4", camera_enabled=False, task={"proximity_penalty": penalty})
        stepped, out = sim.step(ring_of_starts(sim, clearance), torch.zeros(len(clearance), 3))
        rewards.append(out.reward)
        after = sim.geometry.sdf(stepped.body.pos)
    expected = 0.05 * ((1.0 - after) / (1.0 - 0.62)).clamp(0.0, 1.0)
    torch.testing.assert_close(rewards[0] - rewards[1], expected, rtol=0, atol=1e-5)
    assert bool((expected > 0).any()) and bool((expected == 0).any())
