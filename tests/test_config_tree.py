"""The run's configuration tree (issue 13 §1): dotted keys, derived leaves, config.json round trips."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from cuprl.agents.config import ALGORITHMS
from cuprl.errors import ConfigError
from cuprl.train.config import (
    DERIVED,
    PRESETS,
    STATE_ONLY_PRESETS,
    RunConfig,
    config_dict,
    config_from_dict,
    differences,
    make_config,
    with_steps,
)


def _leaves(node, prefix=""):
    if not isinstance(node, dict):
        yield prefix, node
        return
    for key, value in node.items():
        yield from _leaves(value, f"{prefix}.{key}" if prefix else key)


@pytest.mark.parametrize("algo", list(ALGORITHMS))
@pytest.mark.parametrize("preset", list(PRESETS))
def test_config_json_round_trips_for_every_algorithm_and_preset(algo, preset):
    if preset in STATE_ONLY_PRESETS and ALGORITHMS[algo]["policy_input"] != "state":
        with pytest.raises(ConfigError, match=f"preset {preset!r} is for the state agent"):
            make_config(preset, algo=algo, world="empty", steps=1600)
        return
    cfg = make_config(preset, algo=algo, world="empty", steps=1600)
    data = json.loads(json.dumps(config_dict(cfg)))
    assert data["format"] == 2
    assert config_from_dict(data) == cfg


def test_every_leaf_of_config_json_is_settable_and_no_derived_one_is_written():
    cfg = make_config("cpu", algo="cuprl", world="empty")
    leaves = dict(_leaves(config_dict(cfg)))
    del leaves["format"]
    assert not set(leaves) & set(DERIVED)
    # Setting every leaf to the value it already has gives the same config back.
    again = make_config("cpu", {k: list(v) if isinstance(v, tuple) else v for k, v in leaves.items()})
    assert again == cfg


def test_the_cpu_preset_gives_the_state_agent_its_own_batch_and_update_ratio():
    from cuprl.train.config import STATE_PRESETS

    state, image = make_config("cpu", algo="sac"), make_config("cpu", algo="cuprl")
    assert (state.agent.batch_size, state.schedule.update_ratio) == (256, 0.0625)
    assert (image.agent.batch_size, image.schedule.update_ratio) == (64, 0.0625)
    # the image agents' env step runs beside their update, in a second process; the state agent's
    # recipes were measured without the overlap
    assert image.schedule.overlap_env_step == "process" and not state.schedule.overlap_env_step
    # --set still wins, and "algo" given as a --set item selects the state settings too.
    cfg = make_config("cpu", ["agent.batch_size=64"], algo="sac")
    assert (cfg.agent.batch_size, cfg.schedule.update_ratio) == (64, 0.0625)
    assert make_config("cpu", ["algo=sac"]).agent.batch_size == 256
    assert "tiny" not in STATE_PRESETS and make_config("tiny", algo="sac").agent.batch_size == 64


MEASURED_LAYOUT_RUNS = [
    *(("teacher_layouts_avg3k_replay400k_vel_boxes_perenv_prox", 320_000, seed) for seed in range(6)),
    *(("cpu_layouts_480k_fresh", 480_000, seed) for seed in range(6)),
]


@pytest.mark.parametrize("group, steps, seed", MEASURED_LAYOUT_RUNS)
def test_the_cpu_layouts_preset_is_the_measured_recipe(group, steps, seed):
    """``--preset cpu-layouts`` builds exactly the config of the runs docs/results.md reports: the six
    per-env layout teachers with the proximity cost (320 000 steps), whose last checkpoints solved
    pool4-test, and the preset's own six runs of 480 000 steps."""
    path = Path(__file__).parents[1] / "docs/results/runs" / group / f"seed{seed}/config.json"
    measured = config_from_dict(json.loads(path.read_text()))
    cfg = make_config("cpu-layouts", algo="sac", world="pool4", steps=steps, seed=seed, device="cpu")
    assert differences(measured, cfg) == []
    assert cfg.env.layouts.per_env and cfg.env.task.proximity_penalty == 0.05


def test_dotted_set_reaches_nested_leaves():
    cfg = make_config(
        "tiny",
        [
            "env.task.progress_scale=1.0",
            "env.camera.water=turbid",
            "env.dynamics.model=hydrone",
            "replay.alpha=0.5",
            "agent.hidden_dim=64",
            "schedule.update_ratio=0.25",
            "env.frame_stack=2",
        ],
        algo="cuprl",
        world="empty",
        steps=400,
    )
    assert cfg.env.task.progress_scale == 1.0 and cfg.env.camera.water == "turbid"
    assert cfg.dynamics == "hydrone" and cfg.replay.alpha == 0.5 and cfg.agent.hidden_dim == 64
    assert cfg.schedule.update_ratio == 0.25
    # derived: the agent and the replay follow the env's frame stack and image size
    assert cfg.agent.frame_stack == cfg.replay.frame_stack == 2
    assert cfg.agent.image_size == 32


@pytest.mark.parametrize("key", sorted(DERIVED))
def test_a_derived_leaf_cannot_be_set(key):
    with pytest.raises(ConfigError, match="follows from"):
        make_config("tiny", [f"{key}=1"], algo="cuprl", world="empty")


def test_unknown_keys_name_the_valid_ones():
    with pytest.raises(
        ConfigError, match=r"Did you mean 'env.task.progress_scale'\?.*Valid keys of env.task"
    ):
        make_config("tiny", ["env.task.progres_scale=1"])
    with pytest.raises(
        ConfigError, match="Valid keys of the run: agent, algo, device, env, replay, schedule"
    ):
        make_config("tiny", ["world=empty"])
    with pytest.raises(ConfigError, match="a table, not a value"):
        make_config("tiny", ["env.task=1"])
    with pytest.raises(ConfigError, match="is a value, not a table"):
        make_config("tiny", ["env.world.name=1"])
    with pytest.raises(ConfigError, match="derived"):
        RunConfig(algo="sac", agent=make_config("paper", algo="cuprl").agent)


def test_format_1_config_json_still_loads():
    old = {
        "algo": "curl",
        "world": "empty",
        "steps": 300,
        "seed": 1,
        "num_envs": 1,
        "device": "cpu",
        "eval_every_steps": 100,
        "eval_episodes": 2,
        "random_steps": 50,
        "update_after_steps": 100,
        "updates_per_step": 1,
        "log_every_steps": 25,
        "checkpoint_every_steps": 100,
        "image_size": 32,
        "dynamics": "kinematic",
        "max_episode_steps": 200,
        "replay_capacity": 5000,
        "agent": {"hidden_dim": 128, "image_size": 32},
    }
    cfg = config_from_dict(old)
    assert (cfg.algo, cfg.world, cfg.schedule.steps, cfg.image_size, cfg.replay.capacity) == (
        "curl",
        "empty",
        300,
        32,
        5000,
    )
    assert cfg.agent.hidden_dim == 128 and cfg.agent.crop_size == 27  # CURL's 84 % of the frame
    with pytest.raises(ConfigError, match="format 7"):
        config_from_dict({"format": 7})


def test_roles_render_only_what_the_algorithm_reads():
    sac = make_config("tiny", algo="sac", world="empty")
    assert not sac.env_config().camera_enabled and sac.env_config().range_sensor.enabled
    depth = make_config("tiny", algo="depth-cuprl", world="empty").env_config()
    assert not depth.camera.render_rgb and depth.camera.render_depth
    cuprl = make_config("tiny", algo="cuprl", world="empty")
    assert (
        cuprl.env_config().camera.render_depth and not cuprl.env_config(evaluation=True).camera.render_depth
    )
    curl = make_config("tiny", algo="curl", world="empty").env_config()
    assert curl.camera.render_rgb and not curl.camera.render_depth


def test_differences_ignore_the_step_count_only():
    a = make_config("tiny", algo="cuprl", world="empty", steps=400)
    assert differences(with_steps(a, 800), a) == []
    b = make_config("tiny", ["replay.alpha=0.3"], algo="cuprl", world="empty", steps=400)
    assert differences(a, b) == ["replay.alpha"]
    assert with_steps(a, 800).replay.beta_steps > a.replay.beta_steps  # β anneals over the whole run
