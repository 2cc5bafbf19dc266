"""Evaluation (SPEC §9): scripted policies with known outcomes, batch independence, the files, the CLI.

Oracles: a policy that flies straight at pool4-test's central column collides in every episode; a
waypoint pilot on a hand-made collision-free route around it arrives in every episode; medium crossings
and path lengths are recomputed from the trajectories; the Wilson interval is checked against its
closed form and published values.
"""

from __future__ import annotations

import csv
import json
import math
import sys
import textwrap

import numpy as np
import pytest
import torch
from PIL import Image

from cuprl.cli import main
from cuprl.errors import CheckpointError, ConfigError
from cuprl.evaluate import default_world, evaluate, evaluate_run, wilson_interval, write_results
from cuprl.evaluate.outputs import CSV_COLUMNS

pytestmark = pytest.mark.usefixtures("one_torch_thread")

PX = 16
KINEMATIC = {"image_size": PX, "dynamics": "kinematic", "depth": False}

# A collision-free route through pool4-test (x, y in m): from the air-water start between the central
# column and the pillars at (0, -2.6) and (-2.6, 0), then to the goal; every leg keeps >= 0.75 m from
# every surface (collision below 0.62 m).
ROUTE = np.array([(3.6, -3.2), (1.5, -1.5), (0.0, -1.25), (-1.25, -1.25), (-1.25, 1.3), (-2.65, 2.65)])


def full_ahead(obs):
    """Full forward speed, no turn, no climb: from the start it meets the central column head on."""
    action = torch.zeros(obs.pose.shape[0], 3)
    action[:, 0] = 1.0
    return action


def hover(obs):
    """Zero forward speed (action -1), no turn, no climb: never arrives, never collides."""
    action = torch.zeros(obs.pose.shape[0], 3)
    action[:, 0] = -1.0
    return action


def waypoint_pilot(obs):
    """Follows ``ROUTE`` from the ``ref9`` pose vector [yaw err, pitch, d, x, y, z, gx, gy, gz], statelessly:
    it heads for the end of the route segment nearest to it, and for the goal's height all the way."""
    out = np.zeros((obs.pose.shape[0], 3), np.float32)
    a, ab = ROUTE[:-1], np.diff(ROUTE, axis=0)
    for i, (yaw_err, _, _, x, y, z, gx, gy, gz) in enumerate(obs.pose.double().numpy()):
        yaw = math.atan2(gy - y, gx - x) - yaw_err
        t = np.clip(((np.array([x, y]) - a) * ab).sum(1) / (ab * ab).sum(1), 0.0, 1.0)
        seg = int(np.argmin(np.linalg.norm(a + t[:, None] * ab - [x, y], axis=1)))
        tx, ty = ROUTE[seg + 1]
        err = math.remainder(math.atan2(ty - y, tx - x) - yaw, 2 * math.pi)
        forward = 1.0 if abs(err) < 0.3 else -1.0  # turn on the spot, then go
        out[i] = (forward, np.clip(err / 0.2, -1, 1), np.clip((gz - z) / 0.4, -1, 1))
    return torch.from_numpy(out)


def _csv(path):
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def waypoint_results():
    options = {**KINEMATIC, "pose": "ref9"}
    return evaluate(waypoint_pilot, "pool4-test", "air-water", 3, 0, max_steps=400, env_options=options)


# ---------------------------------------------------------------------- known outcomes
def test_flying_straight_into_the_column_collides_every_time():
    r = evaluate(full_ahead, "pool4-test", "air-water", 5, seed=0, batch_size=3, env_options=KINEMATIC)
    assert list(r.outcome) == ["collision"] * 5
    # 0.06 m per step: the column's face (minus the 0.62 m collision radius) is ~3.5-3.9 m ahead.
    assert np.all((r.steps > 50) & (r.steps < 70))
    assert r.count("collision") + r.count("success") + r.count("timeout") == 5
    assert len(set(r.steps.tolist())) > 1  # the seeded start jitter makes the episodes differ


def test_hand_made_collision_free_route_arrives_every_time(waypoint_results, tmp_path):
    r = waypoint_results
    assert list(r.outcome) == ["success"] * 3
    assert np.all(r.final_distance_m < 0.4)
    assert np.all(r.crossings == 1)  # dives once through the surface, from z = 2.5 to the goal at -0.4
    summary = write_results(r, tmp_path)
    assert summary["success_pct"] == 100.0 and summary["collision_pct"] == summary["timeout_pct"] == 0.0
    steps = summary["steps_to_goal"]
    assert steps["min"] == r.steps.min() and steps["max"] == r.steps.max()
    assert steps["median"] == float(np.median(r.steps)) and steps["mean"] == pytest.approx(r.steps.mean())


def test_hovering_times_out_and_trajectories_are_nan_padded():
    r = evaluate(hover, "empty", "water-air", 3, seed=5, max_steps=7, batch_size=2, env_options=KINEMATIC)
    assert list(r.outcome) == ["timeout"] * 3 and list(r.steps) == [7, 7, 7]
    assert r.positions.shape == (3, 8, 3) and list(r.lengths) == [8, 8, 8]
    assert not np.isnan(r.positions).any()
    assert np.all(r.crossings == 0) and list(r.seeds) == [5, 6, 7]


def test_results_do_not_depend_on_the_batch_size():
    # hydrone: the seeded wind and current act too; the policy reacts to the pose, so paths differ.
    def pilot(obs):
        action = torch.zeros(obs.pose.shape[0], 3)
        action[:, 0] = 1.0
        action[:, 1] = torch.clamp(obs.pose[:, 1] / 0.2, -1, 1)
        return action

    options = {"image_size": 8, "dynamics": "hydrone", "depth": False}
    runs = [
        evaluate(pilot, "pool4-test", "water-air", 3, 11, max_steps=12, batch_size=b, env_options=options)
        for b in (1, 2, 3)
    ]
    for other in runs[1:]:
        np.testing.assert_array_equal(other.positions, runs[0].positions)
        np.testing.assert_array_equal(other.outcome, runs[0].outcome)
        np.testing.assert_array_equal(other.returns, runs[0].returns)
    assert not np.array_equal(runs[0].positions[0], runs[0].positions[1])


# ---------------------------------------------------------------------- the files
def test_csv_json_and_trajectories_agree(tmp_path):
    # 61 steps: some episodes meet the column by then (collision), others not yet (timeout).
    r = evaluate(
        full_ahead, "pool4-test", "air-water", 6, 3, max_steps=61, batch_size=4, env_options=KINEMATIC
    )
    summary = write_results(r, tmp_path, run="scripted", algo="full-ahead")
    assert {"collision", "timeout"} <= set(r.outcome)
    saved = json.loads((tmp_path / "summary.json").read_text())
    assert saved == summary and saved["algo"] == "full-ahead" and saved["episodes"] == 6
    rows = _csv(tmp_path / "episodes.csv")
    assert tuple(rows[0]) == CSV_COLUMNS and [int(row["episode"]) for row in rows] == list(range(6))
    outcomes = [row["outcome"] for row in rows]
    counts = {name: outcomes.count(name) for name in ("success", "collision", "timeout")}
    assert saved["counts"] == counts and sum(counts.values()) == saved["episodes"]
    for name in counts:
        assert saved[f"{name}_pct"] == pytest.approx(100.0 * counts[name] / 6)
    assert saved["success_ci95_pct"] == list(wilson_interval(counts["success"], 6))
    dist = [float(row["final_distance_m"]) for row in rows]
    assert saved["final_distance_m"] == {"median": np.median(dist), "min": min(dist), "max": max(dist)}
    assert saved["steps_to_goal"] is None  # no success
    assert saved["start"] == [3.6, -3.2, 2.5] and saved["goal"] == [-2.65, 2.65, -0.4]
    assert saved["max_steps"] == 61 and saved["seed"] == 3 and saved["device"] == "cpu"

    npz = np.load(tmp_path / "trajectories.npz")
    pos, lengths = npz["positions"], npz["lengths"]
    assert pos.dtype == np.float32 and pos.shape == (6, 62, 3) and lengths.dtype == np.int64
    np.testing.assert_array_equal(lengths, [int(row["steps"]) + 1 for row in rows])
    np.testing.assert_array_equal(npz["goal"], [-2.65, 2.65, -0.4])
    for i, row in enumerate(rows):
        path = pos[i, : lengths[i]].astype(np.float64)
        assert not np.isnan(path).any() and np.isnan(pos[i, lengths[i] :]).all()
        assert float(row["path_length_m"]) == pytest.approx(
            np.linalg.norm(np.diff(path, axis=0), axis=1).sum()
        )
        np.testing.assert_allclose(npz["starts"][i], [float(row[f"start_{c}"]) for c in "xyz"])
        assert int(row["crossings"]) == 0 and int(row["seed"]) == 3 + i
        # the start jitter is +-0.1 m around the scenario's start
        assert np.abs(path[0] - [3.6, -3.2, 2.5]).max() <= 0.1 + 1e-6


def test_wilson_interval_matches_its_closed_form():
    assert wilson_interval(50, 100) == pytest.approx((40.383, 59.617), abs=1e-3)  # Wilson (1927) tables
    lo, hi = wilson_interval(0, 20)
    z2 = 1.959963984540054**2
    assert lo == 0.0 and hi == pytest.approx(100 * z2 / (20 + z2))
    lo, hi = wilson_interval(1000, 1000)
    assert hi == 100.0 and lo == pytest.approx(100 * 1000 / (1000 + z2))


# ---------------------------------------------------------------------- env: depth off, reseeding
def test_depth_off_env_has_no_depth_and_the_same_rgb():
    from cuprl.envs.huauv_nav import HUAUVNavVectorEnv

    on = HUAUVNavVectorEnv(2, world="pool4-test", scenario="air-water", image_size=PX)
    off = HUAUVNavVectorEnv(2, world="pool4-test", scenario="air-water", image_size=PX, depth=False)
    assert (
        "depth" not in off.single_observation_space.spaces and "depth" in on.single_observation_space.spaces
    )
    (obs_on, _), (obs_off, _) = on.reset_tensor(seed=4), off.reset_tensor(seed=4)
    for _ in range(2):
        obs_on, *_ = on.step_tensor(full_ahead(obs_on))
        obs_off, *_ = off.step_tensor(full_ahead(obs_off))
    assert obs_off.depth is None and obs_off.depth_frame is None
    assert torch.equal(obs_off.rgb, obs_on.rgb) and torch.equal(obs_off.pose, obs_on.pose)
    assert "depth" not in off.step(np.zeros((2, 3), np.float32))[0]


def test_a_reseeded_row_runs_exactly_the_fresh_env_of_that_seed():
    from cuprl.envs.huauv_nav import HUAUVNavVectorEnv

    batch = HUAUVNavVectorEnv(2, world="pool4-test", scenario="water-air", image_size=8, dynamics="hydrone")
    alone = HUAUVNavVectorEnv(1, world="pool4-test", scenario="water-air", image_size=8, dynamics="hydrone")
    obs, _ = batch.reset_tensor(seed=0)
    batch.step_tensor(full_ahead(obs))
    batch.reseed_rows(torch.tensor([False, True]), torch.tensor([0, 42]))
    obs, *_, info = batch.step_tensor(full_ahead(obs))  # row 1 restarts here
    ref, ref_info = alone.reset_tensor(seed=42)
    for _ in range(3):
        assert torch.equal(obs.rgb[1], ref.rgb[0]) and np.array_equal(
            info["position"][1], ref_info["position"][0]
        )
        obs, *_, info = batch.step_tensor(full_ahead(obs))
        ref, *_, ref_info = alone.step_tensor(full_ahead(ref))


def test_an_rgb_policy_runs_without_depth_and_a_depth_policy_cannot():
    from cuprl.agents import Agent
    from cuprl.agents.config import algorithm_config

    depth_agent = Agent(algorithm_config("sac-cnn-prio", image_size=PX, hidden_dim=16), 4, 3, seed=0)
    with pytest.raises(ValueError, match="no 'depth'"):
        evaluate(lambda o: depth_agent.act(o, True), "empty", "air-water", 1, env_options=KINEMATIC)


# ---------------------------------------------------------------------- trained runs
def tiny_config(algo):
    """A 40-step ``tiny`` run of ``algo`` on ``empty``, 16 px images."""
    from cuprl.train import make_config

    overrides = {
        "env.camera.width_px": PX,
        "env.camera.height_px": PX,
        "schedule.eval_every_steps": 40,
        "schedule.eval_episodes": 1,
        "env.max_episode_steps": 20,
        "schedule.random_steps": 10,
        "schedule.update_after_steps": 20,
        "schedule.checkpoint_every_steps": 40,
        "schedule.log_every_steps": 20,
        "replay.capacity": 200,
        "agent.batch_size": 8,
        "agent.hidden_dim": 16,
    }
    return make_config("tiny", overrides, algo=algo, world="empty", steps=40, seed=0, device="cpu")


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    from cuprl.train import train

    run = tmp_path_factory.mktemp("eval") / "run"
    train(tiny_config("cuprl"), run, progress=False)
    return run


@pytest.fixture(scope="module")
def tiny_state_run(tmp_path_factory):
    from cuprl.train import train

    run = tmp_path_factory.mktemp("eval_sac") / "run"
    train(tiny_config("sac"), run, progress=False)
    return run


def test_evaluate_run_acts_from_rgb_alone_and_writes_the_default_layout(tiny_run):
    done = evaluate_run(tiny_run, episodes=3, device="cpu", batch_size=2, max_steps=4)
    assert [d.out_dir for d in done] == [tiny_run / "eval" / f"empty_{s}" for s in ("air-water", "water-air")]
    for d in done:
        s = json.loads((d.out_dir / "summary.json").read_text())
        assert s["depth_rendered"] is False  # the agent never saw a depth image: there was none
        assert (s["run"], s["algo"], s["train_world"], s["world"]) == (
            str(tiny_run),
            "cuprl",
            "empty",
            "empty",
        )
        assert s["episodes"] == 3 and s["max_steps"] == 4 and s["checkpoint_step"] == 40
        assert len(_csv(d.out_dir / "episodes.csv")) == 3 and (d.out_dir / "trajectories.npz").is_file()
    assert not list(tiny_run.glob("eval/*/.*.tmp"))


def test_default_world_is_the_test_counterpart():
    assert default_world("pool4") == "pool4-test" and default_world("maze") == "maze-test"
    assert default_world("empty") == "empty" and default_world("pool4-test") == "pool4-test"


def test_clear_errors(tiny_run, tmp_path, monkeypatch):
    with pytest.raises(CheckpointError, match="no such directory"):
        evaluate_run(tmp_path / "missing")
    with pytest.raises(CheckpointError, match="no checkpoint"):
        evaluate_run(tmp_path)
    with pytest.raises(ConfigError, match="choose one of air-water, water-air"):
        evaluate_run(tiny_run, scenario="air-air")
    with pytest.raises(ConfigError, match="--scenario"):
        evaluate_run(tiny_run, out=tmp_path / "out")
    with pytest.raises(ConfigError, match="--video"):
        evaluate_run(tiny_run, scenario="air-water", episodes=2, video=3)
    world = tmp_path / "one_scenario.toml"
    world.write_text(
        textwrap.dedent("""\
        name = "one-scenario"
        description = "a test world with air-water only"
        source = "tests"

        [scenarios.air-water]
        start = [3.0, -3.0, 2.0]
        start_yaw = 2.356
        goal = [-2.5, 2.5, -0.5]
        """)
    )
    with pytest.raises(ConfigError, match="has no scenario 'water-air'"):
        evaluate_run(tiny_run, world=str(world), scenario="water-air", episodes=1)
    monkeypatch.setitem(sys.modules, "imageio", None)  # as if imageio were not installed
    with pytest.raises(ConfigError, match=r"pip install 'imageio\[ffmpeg\]'"):
        evaluate_run(tiny_run, scenario="air-water", episodes=1, video=1, video_format="mp4")


def test_cli_evaluate_writes_summary_and_a_gif(tiny_run, tmp_path, capsys):
    out = tmp_path / "ev"
    args = ["evaluate", "--run", str(tiny_run), "--world", "pool4-test", "--scenario", "air-water"]
    args += ["--episodes", "2", "--max-steps", "3", "--video", "1", "--out", str(out), "--device", "cpu"]
    assert main(args) == 0
    text = capsys.readouterr().out
    assert "cuprl on pool4-test air-water: success 0.0% (95% CI 0.0-" in text and str(out) in text
    gif = Image.open(out / "videos" / "episode_0000.gif")
    steps = int(_csv(out / "episodes.csv")[0]["steps"])
    assert gif.format == "GIF" and gif.n_frames == steps + 1
    assert json.loads((out / "summary.json").read_text())["videos"] == ["videos/episode_0000.gif"]
    assert main(["evaluate", "--run", str(tmp_path / "nope")]) == 2
    assert "error: --run" in capsys.readouterr().err


def test_cli_bench_eval_writes_json(tmp_path, capsys):
    path = tmp_path / "bench.json"
    args = ["bench", "eval", "--preset", "tiny", "--episodes", "3", "--batch-size", "2", "--max-steps", "3"]
    assert main([*args, "--world", "empty", "--json", str(path)]) == 0
    r = json.loads(path.read_text())
    assert r["episodes"] == 3 and r["env_steps"] == sum(r["counts"].values()) * r["mean_steps"]
    assert r["depth_rendered"] is False and r["time_s"] > 0 and "other_cpu_load_cores" in r["machine"]
    assert "3 episodes in" in capsys.readouterr().out


def test_mp4_video_has_one_frame_per_position(tiny_run, tmp_path):
    imageio = pytest.importorskip("imageio.v2", reason="MP4 needs pip install 'imageio[ffmpeg]'")
    pytest.importorskip("imageio_ffmpeg", reason="MP4 needs pip install 'imageio[ffmpeg]'")
    out = tmp_path / "eval"
    evaluate_run(
        tiny_run, scenario="air-water", episodes=1, out=out, video=1, video_format="mp4", max_steps=8
    )
    (video,) = (out / "videos").glob("*.mp4")
    frames = imageio.mimread(video)
    steps = int(np.load(out / "trajectories.npz")["lengths"][0])
    assert len(frames) == steps and frames[0].ndim == 3


# ---------------------------------------------------------------------- looks: --water, --randomize
def _first_frames(tiny_run, out, **looks):
    """The summary and each episode's first RGB frame (3, H, W) of 3 water-air episodes with no start
    jitter: the runs' scenario starts are then identical, so only the look can tell episodes apart."""
    (done,) = evaluate_run(
        tiny_run,
        scenario="water-air",
        episodes=3,
        out=out,
        video=3,
        max_steps=1,
        jitter_m=0.0,
        jitter_yaw_deg=0.0,
        **looks,
    )
    summary = json.loads((out / "summary.json").read_text())
    return summary, [done.results.frames[i][0]["rgb"] for i in range(3)]


def test_a_water_preset_changes_the_rgb_the_policy_sees(tiny_run, tmp_path):
    base, default = _first_frames(tiny_run, tmp_path / "default")
    summary, turbid = _first_frames(tiny_run, tmp_path / "turbid", water="turbid")
    assert (base["water"], base["randomize"]) == ("default", False)
    assert (summary["water"], summary["randomize"]) == ("turbid", False)
    for frames in (default, turbid):  # one look for every episode
        assert all(np.array_equal(frames[0], f) for f in frames)
    # Turbid water (Jerlov 9C) absorbs blue fastest and its veiling light has a third of default's blue.
    assert turbid[0][2].mean() < default[0][2].mean() - 20


def test_randomize_draws_a_seeded_look_per_episode(tiny_run, tmp_path):
    summary, frames = _first_frames(tiny_run, tmp_path / "a", randomize=True)
    assert summary["randomize"] is True and summary["water"] is None  # each episode draws its water
    assert summary["camera_noise"] is False
    assert not any(np.array_equal(frames[i], frames[j]) for i, j in ((0, 1), (0, 2), (1, 2)))
    again, frames_again = _first_frames(tiny_run, tmp_path / "b", randomize=True)
    assert all(np.array_equal(f, g) for f, g in zip(frames, frames_again))
    assert (tmp_path / "a" / "episodes.csv").read_text() == (tmp_path / "b" / "episodes.csv").read_text()
    assert again["success_pct"] == summary["success_pct"]


def test_randomize_sets_the_default_ranges_and_leaves_the_camera_noise():
    from cuprl.evaluate.run import env_options
    from cuprl.sim.randomization import RandomizationConfig

    cfg = tiny_config("cuprl")
    looks = env_options(cfg, randomize=True)["config"].randomization
    assert looks == RandomizationConfig(enabled=True)
    noisy = env_options(cfg, camera_noise=True, randomize=True)["config"].randomization
    assert noisy == RandomizationConfig(enabled=True, camera_noise=True)
    assert env_options(cfg, water="clear")["config"].camera.water == "clear"
    with pytest.raises(ConfigError, match="--water or --randomize, not both"):
        env_options(cfg, randomize=True, water="clear")
    with pytest.raises(ConfigError, match="choose"):
        env_options(cfg, water="murky")


def test_no_randomize_gives_a_run_trained_under_randomized_looks_the_fixed_ones():
    import dataclasses

    from cuprl.evaluate.run import env_options
    from cuprl.sim.randomization import RandomizationConfig

    plain = tiny_config("cuprl")
    cfg = dataclasses.replace(
        plain, env=dataclasses.replace(plain.env, randomization=RandomizationConfig(True))
    )
    assert env_options(cfg)["config"].randomization.enabled  # by default the run's own looks
    fixed = env_options(cfg, randomize=False)["config"]
    assert fixed.randomization == RandomizationConfig(enabled=False)
    assert fixed == env_options(plain)["config"]  # the looks of a run trained without randomization
    noisy = env_options(cfg, randomize=False, camera_noise=True)["config"].randomization
    assert noisy == RandomizationConfig(enabled=False, camera_noise=True)
    assert env_options(cfg, randomize=False, water="turbid")["config"].camera.water == "turbid"
    with pytest.raises(ConfigError, match="the run's randomization .* leave --water out"):
        env_options(cfg, water="turbid")


def test_cli_no_randomize_reaches_the_evaluation(tiny_run, tmp_path):
    out = tmp_path / "fixed"
    assert (
        main(
            [
                "evaluate",
                "--run",
                str(tiny_run),
                "--scenario",
                "air-water",
                "--episodes",
                "1",
                "--max-steps",
                "2",
                "--out",
                str(out),
                "--no-randomize",
            ]
        )
        == 0
    )
    assert json.loads((out / "summary.json").read_text())["randomize"] is False


@pytest.mark.parametrize("algo, reads", [("sac", "no camera"), ("curl-depth", "rendered depth alone")])
def test_looks_are_refused_for_a_policy_that_reads_no_rgb(algo, reads):
    from cuprl.evaluate.run import env_options

    cfg = tiny_config(algo)
    with pytest.raises(ConfigError, match=f"--randomize: the {algo} policy reads {reads}"):
        env_options(cfg, randomize=True)
    with pytest.raises(ConfigError, match=f"--water turbid: the {algo} policy reads {reads}"):
        env_options(cfg, water="turbid")


@pytest.mark.parametrize("option", [["--randomize"], ["--water", "clear"]])
def test_cli_refuses_looks_for_a_state_policy_in_one_line(tiny_state_run, tmp_path, option, capsys):
    args = ["evaluate", "--run", str(tiny_state_run), "--episodes", "1", "--out", str(tmp_path / "ev")]
    assert main([*args, "--scenario", "air-water", *option]) == 2
    err = capsys.readouterr().err
    assert err.count("error:") == 1 and err.startswith(f"error: {option[0]}") and "reads no camera" in err
    assert not (tmp_path / "ev").exists()


def test_cli_rejects_an_unknown_water_preset(tiny_run, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["evaluate", "--run", str(tiny_run), "--water", "murky"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if "error:" in line]
    assert len(lines) == 1 and "invalid choice: 'murky'" in lines[0] and "turbid" in lines[0]
