"""The transition curriculum (issue 15): a share of training episodes start just under the surface with
their first goal in the air; with a share of 0 every draw is what it was without the curriculum.

Simulators run with the camera off: only the reset states are under test.
"""

from __future__ import annotations

import dataclasses
import math

import pytest
import torch

from cuprl.config import from_dict
from cuprl.errors import ConfigError
from cuprl.sim import rng, task
from cuprl.sim.simulator import SimState
from cuprl.sim.task import TaskConfig

N = 512
SURFACE_BAND = (-0.18, -0.05)  # transition starts above water_z_m's top (-0.2), so each one is recognizable


def reset_twice(sim, n: int = N) -> list[SimState]:
    """The states of episodes 0 and 1 of ``n`` envs seeded 0 .. n - 1."""
    first, _ = sim.init_state(torch.arange(n))
    second, _ = sim.reset(first, torch.ones(n, dtype=torch.bool))
    return [first, second]


def states_equal(a: SimState, b: SimState) -> bool:
    pairs = [(getattr(a, f.name), getattr(b, f.name)) for f in dataclasses.fields(a)]
    tensors = []
    for x, y in pairs:
        if dataclasses.is_dataclass(x):
            tensors += [(getattr(x, f.name), getattr(y, f.name)) for f in dataclasses.fields(x)]
        else:
            tensors.append((x, y))
    return all(torch.equal(x, y) for x, y in tensors)


def test_zero_fraction_keeps_the_paper_starts_and_goals_bit_for_bit(make_sim):
    # A transition range that would show if it leaked in: deep water, disjoint from water_z_m.
    sim = make_sim("pool4", camera_enabled=False, task={"transition_start_z_m": (-1.0, -0.9)})
    default = make_sim("pool4", camera_enabled=False)
    cfg = default.cfg.task
    for state, expected in zip(reset_twice(sim), reset_twice(default)):
        assert states_equal(state, expected)
        # Oracle: the paper's sampling, air / water by episode and seed, written out without the curriculum.
        seed, episode = state.seed, state.episode
        in_water = (episode + seed) % 2 == 1
        start = task.sample_positions(
            cfg, default.geometry, rng.derive_key(seed, episode, rng.START), in_water
        )
        goal = task.sample_positions(
            cfg, default.geometry, rng.derive_key(seed, episode, rng.GOAL, 0), ~in_water, away_from=start
        )
        assert torch.equal(state.body.pos, start) and torch.equal(state.goal, goal)


def test_full_fraction_starts_every_training_episode_under_the_surface_with_an_air_goal(make_sim):
    band = (-0.4, -0.15)
    sim = make_sim(
        "pool4", camera_enabled=False, task={"transition_fraction": 1.0, "transition_start_z_m": band}
    )
    for state in reset_twice(sim):
        z = state.body.pos[:, 2]
        assert bool(((z >= band[0]) & (z <= band[1])).all())
        assert bool((state.goal[:, 2] > 0).all())
        assert float(sim.geometry.sdf(state.body.pos).min()) >= sim.cfg.task.clearance_m
        # x, y still spread over the arena as for any start.
        assert len({tuple(p) for p in state.body.pos[:, :2].tolist()}) == N


def test_half_fraction_makes_about_half_the_episodes_transition_episodes(make_sim):
    sim = make_sim(
        "pool4", camera_enabled=False, task={"transition_fraction": 0.5, "transition_start_z_m": SURFACE_BAND}
    )
    bound = 4 * math.sqrt(N * 0.5 * 0.5)  # 4 sigma of Binomial(512, 0.5): ~45
    for state in reset_twice(sim):
        z = state.body.pos[:, 2]
        transition = (z >= SURFACE_BAND[0]) & (z <= SURFACE_BAND[1])
        assert abs(int(transition.sum()) - N * 0.5) <= bound
        assert bool((state.goal[transition, 2] > 0).all())
        # The other episodes keep the paper's alternation: their media still follow episode + seed.
        paper_water = (state.episode + state.seed) % 2 == 1
        assert torch.equal((z < 0)[~transition], paper_water[~transition])


def test_scenario_episodes_ignore_the_curriculum(make_sim):
    for scenario in ("air-water", "water-air"):
        curriculum = make_sim(
            "pool4", camera_enabled=False, task={"scenario": scenario, "transition_fraction": 1.0}
        )
        plain = make_sim("pool4", camera_enabled=False, task={"scenario": scenario})
        for a, b in zip(reset_twice(curriculum, 64), reset_twice(plain, 64)):
            assert states_equal(a, b)


def test_z_range_overrides_each_rows_sampling_height():
    from cuprl.sim.geometry import SceneGeometry
    from cuprl.sim.world import load_world

    cfg = TaskConfig()
    geometry = SceneGeometry.from_world(load_world("pool4"))
    key = rng.derive_key(torch.arange(N), 0, rng.START)
    in_water = torch.arange(N) % 2 == 0
    lo = torch.where(in_water, -0.3, 1.0)
    hi = torch.where(in_water, -0.25, 1.5)
    p = task.sample_positions(cfg, geometry, key, in_water, z_range=(lo, hi))
    assert bool(((p[:, 2] >= lo) & (p[:, 2] <= hi)).all())
    assert float(geometry.sdf(p).min()) >= cfg.clearance_m
    # The medium's own range, passed explicitly, is the default.
    medium = task.medium_z_range(cfg, in_water)
    assert torch.equal(
        task.sample_positions(cfg, geometry, key, in_water, z_range=medium),
        task.sample_positions(cfg, geometry, key, in_water),
    )


@pytest.mark.parametrize("bad", [-0.1, 1.5, float("nan"), "half", True, None])
def test_transition_fraction_outside_0_1_is_a_config_error(bad):
    with pytest.raises(ConfigError, match=r"task\.transition_fraction=.* must be a number in \[0, 1\]"):
        TaskConfig(transition_fraction=bad)


@pytest.mark.parametrize(
    "bad",
    [(-0.3, 0.1), (0.1, 0.3), (-1.5, -0.2), (-0.1, -0.3), (-0.3,), "low"],
    ids=["crosses-surface", "in-air", "below-floor", "decreasing", "single", "string"],
)
def test_transition_start_z_outside_the_water_column_is_a_config_error(bad):
    with pytest.raises(ConfigError, match=r"task\.transition_start_z_m"):
        TaskConfig(transition_start_z_m=bad)


def test_transition_settings_read_from_a_table_become_a_float_and_a_tuple():
    cfg = from_dict(TaskConfig, {"transition_fraction": 1, "transition_start_z_m": [-0.3, -0.1]})
    assert cfg.transition_fraction == 1.0 and isinstance(cfg.transition_fraction, float)
    assert cfg.transition_start_z_m == (-0.3, -0.1)
    hash(cfg)  # still a hashable frozen config
