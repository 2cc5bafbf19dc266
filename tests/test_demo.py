"""``cuprl demo``: its whole code path on a tiny budget, its output directory rules, the scripted pilot."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest
from PIL import Image

from cuprl import demo
from cuprl.cli import main
from cuprl.demo import PilotPolicy, ScriptedPilot
from cuprl.report import linked_figures

pytestmark = pytest.mark.usefixtures("one_torch_thread")

TINY = [
    "env.camera.width_px=16",
    "env.camera.height_px=16",
    "schedule.eval_every_steps=60",
    "schedule.eval_episodes=1",
    "env.max_episode_steps=20",
    "schedule.random_steps=10",
    "schedule.update_after_steps=20",
    "schedule.checkpoint_every_steps=60",
    "schedule.log_every_steps=20",
    "replay.capacity=200",
    "agent.batch_size=8",
    "agent.hidden_dim=16",
    "schedule.num_envs=4",
    "schedule.scenario_episodes=1",
]
"""A demo budget for tests: 16 px, 20-step episodes, tiny networks (seconds instead of minutes)."""
FORMATS = {".png": "PNG", ".gif": "GIF"}


def _episode0_steps(eval_dir) -> int:
    with (eval_dir / "episodes.csv").open(newline="") as f:
        return int(next(csv.DictReader(f))["steps"])


def test_demo_trains_evaluates_and_links_only_valid_images(tmp_path, capsys):
    out = tmp_path / "demo"
    sets = [f"--set={item}" for item in TINY]
    args = ["demo", "--out", str(out), "--steps", "60", "--episodes", "2", "--device", "cpu", "--no-progress"]
    assert main(args + sets) == 0
    report = out / "report" / "report.md"
    assert capsys.readouterr().out.rstrip().splitlines()[-1] == f"report: {report}"

    figures = linked_figures(report)
    names = {p.name for p in figures}
    gifs = {f"episode_empty_{s}.gif" for s in demo.SCENARIOS}
    assert gifs | {"training_empty.png", "trajectories_empty_empty.png", "topdown.png"} <= names
    for path in figures:
        with Image.open(path) as img:
            assert img.format == FORMATS[path.suffix] and min(img.size) > 0, path
            if img.format == "GIF":  # one frame per position of episode 0: start, then every step
                scenario = path.stem.removeprefix("episode_empty_")
                assert img.n_frames == _episode0_steps(out / "run" / "eval" / f"empty_{scenario}") + 1
            img.load()

    text = report.read_text()
    manifest = json.loads((out / demo.MANIFEST).read_text())
    for scenario in demo.SCENARIOS:
        agent = json.loads((out / "run" / "eval" / f"empty_{scenario}" / "summary.json").read_text())
        pilot = json.loads((out / "baseline" / f"empty_{scenario}" / "summary.json").read_text())
        assert agent["algo"] == "cuprl" and pilot["algo"] == "scripted"
        assert agent["episodes"] == pilot["episodes"] == 2 and agent["max_steps"] == pilot["max_steps"] == 20
        for who, s in (("CUPRL (cpu)", agent), ("scripted pilot", pilot)):
            row = f"| {who} | {scenario} | 2 | {s['success_pct']:.0f} | {s['collision_pct']:.0f} |"
            assert row in text
        assert manifest["agent"][scenario]["success_pct"] == agent["success_pct"]
    assert "## Full report (`cuprl report`)" in text and "### Training curves" in text
    assert manifest["entries"] == list(demo.OWNED) and manifest["steps"] == 60


def test_a_rerun_replaces_what_the_demo_wrote_and_nothing_else(tmp_path):
    out = tmp_path / "demo"
    demo._prepare_out(out)  # as the demo's first step: writes the manifest
    for name in demo.OWNED:
        (out / name).mkdir()
        (out / name / "old.txt").write_text("old")
    (out / "notes.txt").write_text("mine")
    demo._prepare_out(out)
    assert sorted(p.name for p in out.iterdir()) == [demo.MANIFEST, "notes.txt"]


def test_demo_refuses_an_out_dir_holding_a_run_it_did_not_write(tmp_path, capsys):
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "config.json").write_text("{}")
    assert main(["demo", "--out", str(tmp_path), "--steps", "64"]) == 2
    assert "already holds run, which no cuprl demo wrote" in capsys.readouterr().err
    assert (tmp_path / "run" / "config.json").read_text() == "{}"
    assert not (tmp_path / demo.MANIFEST).exists()


def test_scripted_pilot_arrives_in_the_empty_world():
    from cuprl.evaluate import evaluate

    results = evaluate(
        PilotPolicy(2, math.radians(77), 5.0),
        "empty",
        "air-water",
        2,
        max_steps=200,
        batch_size=2,
        env_options={"image_size": 16, "dynamics": "kinematic", "frame_stack": 1},
    )
    assert list(results.outcome) == ["success", "success"]
    assert np.all(results.final_distance_m < 0.4)


def test_demo_pilot_seeks_the_goal_in_free_space():
    pilot = ScriptedPilot(math.radians(77))
    free = np.full((20, 20), np.inf)
    forward, yaw, vertical = pilot(np.array([5.0, 0.3, -0.2, 1.0]), free)
    assert yaw > 0 and vertical < 0 and forward > -1  # turns left, dives, moves
    forward, yaw, _ = pilot(np.array([5.0, 0.0, 0.0, 1.0]), free)
    assert forward == 1.0 and yaw == 0.0  # aligned: full speed straight on


def test_demo_pilot_steers_around_an_obstacle_ahead():
    pilot = ScriptedPilot(math.radians(77))
    depth = np.full((20, 20), np.inf)
    depth[:, 8:14] = 1.5  # a pillar ahead, a little right of center
    _, yaw, _ = pilot(np.array([5.0, 0.0, 0.0, 1.0]), depth)
    assert yaw > 0  # goes round on the left, the wider side
