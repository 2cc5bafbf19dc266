"""Training loop: run directory, CSV rows, checkpoints, resume, config errors, CLI (tiny settings)."""

from __future__ import annotations

import csv
import json
import os
import threading

import pytest
import torch
from hypothesis import example, given, settings
from hypothesis import strategies as st

from cuprl.cli import main
from cuprl.errors import CheckpointError, ConfigError
from cuprl.train import make_config, train
from cuprl.train.config import Schedule

TINY = [
    "env.camera.width_px=16",
    "env.camera.height_px=16",
    "schedule.eval_every_steps=40",
    "schedule.eval_episodes=2",
    "env.max_episode_steps=25",
    "schedule.random_steps=10",
    "schedule.update_after_steps=20",
    "schedule.checkpoint_every_steps=20",
    "schedule.log_every_steps=10",
    "replay.capacity=500",
    "agent.batch_size=16",
    "agent.hidden_dim=32",
]


pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _cfg(steps: int, **kw):
    return make_config("tiny", TINY, algo="cuprl", world="empty", steps=steps, seed=0, device="cpu", **kw)


def _rows(path):
    with (path / "metrics.csv").open(newline="") as f:
        return list(csv.DictReader(f))


def test_short_run_writes_run_directory(tmp_path):
    summary = train(_cfg(60), tmp_path / "run", progress=False)
    run = tmp_path / "run"
    assert summary["step"] == 60
    assert json.loads((run / "config.json").read_text())["schedule"]["steps"] == 60
    ckpt = torch.load(run / "checkpoint.pt", weights_only=False)
    assert ckpt["step"] == 60 and ckpt["csv_rows"] == 6
    rows = _rows(run)
    assert [int(r["step"]) for r in rows] == list(range(10, 61, 10))
    assert rows[0].keys() >= {"step", "time_s", "steps_per_s", "eval/return", "eval/success"}
    assert rows[3]["eval/success"] != "" and rows[-1]["train/critic_loss"] != ""
    assert 0.0 <= summary["metrics"]["eval/success"] <= 1.0


def test_a_nan_loss_stops_the_run_with_the_row_written_and_a_checkpoint_from_before(tmp_path, monkeypatch):
    from cuprl.agents.sac import Agent
    from cuprl.train import TrainingDivergedError

    real_update = Agent.update
    seen = []

    def diverging(self, batch, step, **kw):  # update 12 and every later one report a NaN critic loss
        metrics = real_update(self, batch, step, **kw)
        seen.append((step, kw.get("sync", True)))
        return {**metrics, "train/critic_loss": torch.tensor(float("nan"))} if step >= 12 else metrics

    monkeypatch.setattr(Agent, "update", diverging)
    run = tmp_path / "run"
    with pytest.raises(TrainingDivergedError, match=r"non-finite loss by step \d+ .*critic_loss.*critic_lr"):
        train(_cfg(200), run, progress=False)
    assert not seen[0][1]  # the loop asks for tensors: no sync per update
    rows = _rows(run)
    assert rows[-1]["train/critic_loss"] == "nan"  # the diverged row is kept
    assert all(r["train/critic_loss"] != "nan" for r in rows[:-1])
    checkpoint = torch.load(run / "checkpoint.pt", weights_only=False)
    assert checkpoint["step"] < int(rows[-1]["step"])  # written before the divergence, never after
    assert checkpoint["updates"] <= 12


def test_resume_after_kill_keeps_each_row_once(tmp_path):
    run = tmp_path / "run"

    def kill(step, metrics):
        if step == 50:  # after the step-40 checkpoint, before the step-60 one
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        train(_cfg(80), run, logger=kill, progress=False)
    assert torch.load(run / "checkpoint.pt", weights_only=False)["step"] == 40
    assert int(_rows(run)[-1]["step"]) == 50  # a row written after the checkpoint, to be dropped
    summary = train(None, run, resume=True, progress=False)
    assert summary["step"] == 80
    assert [int(r["step"]) for r in _rows(run)] == list(range(10, 81, 10))
    with pytest.raises(ConfigError, match="below the checkpoint"):
        train(None, run, resume=True, steps=40, progress=False)


def test_config_errors(tmp_path):
    with pytest.raises(ConfigError, match="Valid keys|valid keys"):
        make_config("tiny", ["agent.hiden_dim=3"], algo="cuprl", world="empty", steps=10)
    with pytest.raises(ConfigError, match="Valid keys"):
        make_config("tiny", ["nope=3"], algo="cuprl", world="empty", steps=10)
    with pytest.raises(ConfigError, match="preset"):
        make_config("huge", algo="cuprl", world="empty", steps=10)
    with pytest.raises(ConfigError, match="algorithm"):
        make_config("tiny", algo="ppo", world="empty", steps=10)
    with pytest.raises(CheckpointError, match="checkpoint.pt"):
        train(None, tmp_path / "nothing", resume=True, progress=False)
    train(_cfg(20), tmp_path / "run", progress=False)
    with pytest.raises(ConfigError, match="--resume"):
        train(_cfg(20), tmp_path / "run", progress=False)


def test_seeded_runs_are_identical(tmp_path):
    a = train(_cfg(40), tmp_path / "a", progress=False)["metrics"]
    b = train(_cfg(40), tmp_path / "b", progress=False)["metrics"]
    assert a == b


def test_evaluations_leave_the_training_as_it_was(tmp_path):
    """More or fewer evaluation episodes, or none, change the eval/ columns only: deterministic actions
    draw nothing from the agent's generator (a check that some of them differ keeps this honest)."""
    runs = {}
    for name, sets in (
        ("none", ["schedule.eval_every_steps=1000"]),
        ("few", []),
        ("many", ["schedule.eval_episodes=6", "schedule.scenario_episodes=3"]),
    ):
        cfg = make_config(
            "tiny",
            [*TINY, "schedule.eval_every_steps=20", *sets],
            algo="cuprl",
            world="empty",
            steps=80,
            seed=0,
            device="cpu",
        )
        train(cfg, tmp_path / name, progress=False)
        runs[name] = _rows(tmp_path / name)
    training = lambda rows: [  # noqa: E731
        {k: v for k, v in r.items() if k.startswith(("train/", "episode/")) or k == "step"} for r in rows
    ]
    assert training(runs["few"]) == training(runs["many"]) == training(runs["none"])
    assert any(r["train/critic_loss"] for r in runs["few"])
    evals = lambda rows: [r.get("eval/return") for r in rows]  # noqa: E731
    assert evals(runs["few"]) != evals(runs["many"])


def test_the_overlapped_env_step_is_seeded_and_stores_after_the_updates(tmp_path, monkeypatch):
    """``schedule.overlap_env_step``: the envs step in a second thread (``"process"``: a second
    process); the run equals one that steps them in the loop's own thread in the same order
    (updates, then store), and differs from the paper's order (store, then update), whose updates sample
    the newest transitions."""
    from concurrent.futures import Future

    from cuprl.train import env_worker, loop

    threads, processes = [], []
    real_executor, real_process = env_worker.ThreadPoolExecutor, env_worker.EnvProcess

    class Recording(real_executor):
        def submit(self, fn, /, *args, **kwargs):
            return super().submit(lambda: (threads.append(threading.current_thread().name), fn(*args))[1])

    class Inline(real_executor):  # the same order, no thread
        def submit(self, fn, /, *args, **kwargs):
            future = Future()
            future.set_result(fn(*args, **kwargs))
            return future

    class Counted(real_process):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            processes.append(self._process.pid)

    monkeypatch.setattr(loop, "EnvProcess", Counted)
    runs = {}
    cases = (("thread", Recording, "true"), ("inline", Inline, "true"), ("process", None, "process"))
    for name, executor, overlap in (*cases, ("paper", None, "false")):
        monkeypatch.setattr(env_worker, "ThreadPoolExecutor", executor or real_executor)
        sets = [*TINY, f"schedule.overlap_env_step={overlap}"]
        cfg = make_config("tiny", sets, algo="cuprl", world="empty", steps=60, seed=0, device="cpu")
        train(cfg, tmp_path / name, progress=False)
        runs[name] = [
            {k: v for k, v in r.items() if k.startswith(("train/", "eval/", "episode/"))}
            for r in _rows(tmp_path / name)
        ]
    assert threads and all(name.startswith("cuprl-env") for name in threads)
    assert len(processes) == 1 and processes[0] != os.getpid()
    assert runs["thread"] == runs["inline"] == runs["process"]
    assert any(r["train/critic_loss"] for r in runs["thread"])
    assert runs["thread"] != runs["paper"]


def test_cli_train_and_resume(tmp_path, capsys):
    out = str(tmp_path / "cli")
    base = ["train", "--algo", "sac-cnn-prio", "--world", "empty", "--seed", "1", "--out", out]
    sets = [x for item in TINY for x in ("--set", item)]
    assert main([*base, "--steps", "20", "--preset", "tiny", "--device", "cpu", "--no-progress", *sets]) == 0
    assert "trained 20 steps" in capsys.readouterr().out
    assert main([*base, "--steps", "20", "--no-progress"]) == 2
    assert "--resume" in capsys.readouterr().err
    assert main(["train", "--resume", out, "--steps", "40", "--no-progress"]) == 0
    assert "trained 40 steps" in capsys.readouterr().out
    assert [int(r["step"]) for r in _rows(tmp_path / "cli")] == [10, 20, 30, 40]
    assert main(["train", "--resume", str(tmp_path / "none"), "--no-progress"]) == 2


def test_a_resume_may_change_the_learning_rate_schedule_and_records_it(tmp_path, capsys):
    out = tmp_path / "run"
    train(
        make_config("tiny", TINY, algo="sac", world="empty", steps=40, seed=0, device="cpu"),
        out,
        progress=False,
    )
    before = json.loads((out / "config.json").read_text())
    # what the run stores or learns with stays fixed: refused, naming the keys a resume may set
    assert main(["train", "--resume", str(out), "--set", "agent.hidden_dim=64", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "agent.hidden_dim" in err and "schedule.lr_decay_from" in err
    assert json.loads((out / "config.json").read_text()) == before  # the refused resume changed nothing
    sets = ["--set", "schedule.lr_decay_from=0.5", "--set", "schedule.lr_final_scale=0.25"]
    assert main(["train", "--resume", str(out), "--steps", "80", *sets, "--no-progress"]) == 0
    data = json.loads((out / "config.json").read_text())
    assert (data["schedule"]["lr_decay_from"], data["schedule"]["lr_final_scale"]) == (0.5, 0.25)
    assert data["resumes"][-1]["set"] == {"schedule.lr_decay_from": 0.5, "schedule.lr_final_scale": 0.25}
    assert data["resumes"][-1]["step"] == 40
    agent = torch.load(out / "checkpoint.pt", weights_only=False)["agent"]
    assert agent["optimizers"]["actor"]["param_groups"][0]["lr"] == pytest.approx(
        0.25 * data["agent"]["actor_lr"]
    )
    # a later plain resume keeps the schedule the run now has
    assert main(["train", "--resume", str(out), "--steps", "100", "--no-progress"]) == 0
    assert json.loads((out / "config.json").read_text())["schedule"]["lr_decay_from"] == 0.5


def test_tensorboard_events_and_load_agent(tmp_path):
    from cuprl.train import load_agent

    run = tmp_path / "run"
    train(_cfg(40), run, progress=False)
    assert list((run / "tb").glob("events.out.tfevents.*")), "no TensorBoard event file"
    cfg, agent, step = load_agent(run, device="cpu")
    assert (cfg.algo, step) == ("cuprl", 40)
    saved = torch.load(run / "checkpoint.pt", weights_only=False)["agent"]
    obs = {"pose": torch.zeros(2, 4), "rgb": torch.zeros(2, 9, 16, 16, dtype=torch.uint8)}
    again = load_agent(run)[1]
    assert torch.equal(agent.act(obs, deterministic=True), again.act(obs, deterministic=True))
    assert saved.keys() == agent.state_dict().keys()
    with pytest.raises(CheckpointError, match="no checkpoint"):
        load_agent(tmp_path / "nowhere")


def test_update_ratio_below_one_updates_every_kth_env_step_across_envs(tmp_path):
    # 4 envs, 80 steps, updates after step 20 at 0.25 per env step: (80 - 20) * 0.25 = 15 updates.
    cfg = make_config(
        "tiny",
        [*TINY, "schedule.num_envs=4", "schedule.update_ratio=0.25", "schedule.log_every_steps=20"],
        algo="sac",
        world="empty",
        steps=80,
        seed=0,
        device="cpu",
    )
    summary = train(cfg, tmp_path / "run", progress=False)
    assert (summary["step"], summary["updates"]) == (80, 15)


@settings(max_examples=60, deadline=None)
@given(
    steps=st.integers(1, 10_000),
    start=st.floats(0.0, 1.0),
    final=st.floats(1e-3, 1.0),
    at=st.floats(0.0, 1.5),
)
@example(steps=2, start=1.0, final=1.0, at=1.5)  # constant rates, a step past steps: no division by 0
def test_lr_scale_is_one_then_linear_to_the_final_scale(steps, start, final, at):
    s = Schedule(steps=steps, lr_decay_from=start, lr_final_scale=final)
    step = int(at * steps)
    begin = start * steps
    if step <= begin or start == 1.0:  # 1.0: constant, past steps too
        expected = 1.0
    else:  # a naive reference: the line through (begin, 1) and (steps, final), held after steps
        expected = 1.0 + (final - 1.0) * (min(step, steps) - begin) / (steps - begin)
    assert s.lr_scale(step) == pytest.approx(expected, rel=1e-9, abs=1e-12)
    assert final - 1e-12 <= s.lr_scale(step) <= 1.0
    assert s.lr_decays == (start < 1.0)


@pytest.mark.parametrize(
    "key, value",
    [
        ("lr_decay_from", 1.5),
        ("lr_decay_from", -0.1),
        ("lr_final_scale", 0.0),
        ("lr_final_scale", 2),
        ("lr_decay_from", True),
    ],
)
def test_lr_schedule_config_errors(key, value):
    with pytest.raises(ConfigError, match=f"schedule.{key}"):
        Schedule(**{key: value})


def test_learning_rates_fall_after_lr_decay_from_and_stay_without_it(tmp_path):
    def run(name, *sets):
        cfg = make_config("tiny", [*TINY, *sets], algo="sac", world="empty", steps=80, seed=0, device="cpu")
        train(cfg, tmp_path / name, progress=False)
        agent = torch.load(tmp_path / name / "checkpoint.pt", weights_only=False)["agent"]
        lrs = {name: opt["param_groups"][0]["lr"] for name, opt in agent["optimizers"].items()}
        return cfg.agent, lrs, _rows(tmp_path / name)

    agent_cfg, lrs, rows = run("constant")
    assert lrs == {"actor": agent_cfg.actor_lr, "critic": agent_cfg.critic_lr, "alpha": agent_cfg.alpha_lr}
    assert "train/lr_scale" not in rows[-1]
    # from step 40 on the rates fall; the last updates (at step 80) run at 0.2 of each configured rate
    agent_cfg, lrs, rows = run("decay", "schedule.lr_decay_from=0.5", "schedule.lr_final_scale=0.2")
    expected = {"actor": agent_cfg.actor_lr, "critic": agent_cfg.critic_lr, "alpha": agent_cfg.alpha_lr}
    assert lrs == pytest.approx({k: 0.2 * v for k, v in expected.items()})
    logged = {int(r["step"]): float(r["train/lr_scale"]) for r in rows if r.get("train/lr_scale")}
    assert logged[40] == 1.0 and logged[80] < logged[60] < 1.0 and logged[80] >= 0.2


def test_scenario_evaluation_is_logged_and_the_best_checkpoint_kept(tmp_path):
    from cuprl.train import load_agent

    cfg = make_config(
        "tiny",
        [*TINY, "schedule.scenario_episodes=2"],
        algo="cuprl",
        world="empty",
        steps=80,
        seed=0,
        device="cpu",
    )
    run = tmp_path / "run"
    summary = train(cfg, run, progress=False)
    for key in ("eval/air-water_success", "eval/water-air_success", "eval/water-air_collision"):
        assert 0.0 <= summary["metrics"][key] <= 1.0
    best = torch.load(run / "best.pt", weights_only=False)
    assert best["step"] in (40, 80) and best["best_score"] is not None
    _, agent, step = load_agent(run, which="best")
    assert step == best["step"]
    with pytest.raises(ConfigError, match="choose one of"):
        load_agent(run, which="middle")


def test_bench_train_reports_rates_and_phase_shares():
    from cuprl.bench.training import PHASES, bench_train

    r = bench_train("sac", "tiny", seconds=1.0, sets=TINY, world="empty", device="cpu")
    assert r["env_steps"] > 0 and r["env_steps_per_s"] > 0 and r["updates_per_s"] > 0
    assert set(r["shares"]) == {*PHASES, "other"}
    assert sum(r["shares"].values()) == pytest.approx(1.0, abs=0.05)
    assert r["shares"]["update"] > 0 and r["shares"]["env_step"] > 0


@pytest.mark.parametrize("save_replay", [True, False])
def test_resume_restores_the_saved_replay_or_records_the_refill(tmp_path, save_replay):
    run = tmp_path / "run"
    sets = [*TINY, f"schedule.save_replay={str(save_replay).lower()}"]
    cfg = make_config("tiny", sets, algo="cuprl", world="empty", steps=40, seed=0, device="cpu")
    train(cfg, run, progress=False)
    assert (run / "replay.pt").is_file() == save_replay
    saved = torch.load(run / "replay.pt", weights_only=False) if save_replay else None
    train(None, run, resume=True, steps=60, progress=False)
    resumes = json.loads((run / "config.json").read_text())["resumes"]
    assert resumes[0]["step"] == 40
    if save_replay:
        assert resumes[0]["replay"] == "restored" and saved["step"] == 40
    else:
        assert resumes[0]["replay"] == "refilled with 20 random-action transitions"
