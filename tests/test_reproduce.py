"""``cuprl reproduce``: a tiny grid end to end, resume after a kill, spec changes, failing jobs, Ray."""

from __future__ import annotations

import dataclasses
import os
import signal
import subprocess
import sys
import time

import pytest

from cuprl.cli import main
from cuprl.errors import ConfigError
from cuprl.reproduce import GridSpec, job_state, prepare, run_grid
from cuprl.reproduce.grid import normalize_sets
from cuprl.train import read_checkpoint, train
from cuprl.train.config import with_steps

pytestmark = pytest.mark.usefixtures("one_torch_thread")

SETS = (
    "env.camera.width_px=16",
    "env.camera.height_px=16",
    "schedule.eval_episodes=2",
    "env.max_episode_steps=20",
    "schedule.random_steps=10",
    "schedule.update_after_steps=20",
    "schedule.eval_every_steps=40",
    "schedule.log_every_steps=20",
    "schedule.checkpoint_every_steps=20",
    "replay.capacity=200",
    "agent.hidden_dim=32",
    "agent.batch_size=16",
)
TINY = ["--preset", "tiny", "--device", "cpu", "--steps", "40", "--episodes", "2", "--eval-max-steps", "10"]
TINY += [arg for item in SETS for arg in ("--set", item)]
SCENARIOS = ("air-water", "water-air")


def _spec(*algos: str) -> GridSpec:
    """The grid of ``TINY`` with ``algos``, one seed."""
    return GridSpec(
        table=1,
        seeds=1,
        steps=40,
        algos=algos,
        preset="tiny",
        sets=normalize_sets(list(SETS)),
        episodes=2,
        eval_max_steps=10,
        device="cpu",
    )


def _argv(out, algos: str, *extra: str) -> list[str]:
    return ["reproduce", "--table", "1", "--seeds", "1", "--algos", algos, "--out", str(out), *TINY, *extra]


def _summaries(run) -> list:
    return [run / "eval" / f"pool4-test_{s}" / "summary.json" for s in SCENARIOS]


def test_grid_resumes_after_a_kill_without_redoing_finished_runs(tmp_path, capsys):
    out = tmp_path / "grid"
    argv = _argv(out, "cuprl,curl", "--jobs", "1", "--threads", "1")
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    # Its own session, so the kill reaches the grid and the job it runs, as a Ctrl-C or a lost node would.
    grid = subprocess.Popen(
        [sys.executable, "-m", "cuprl.cli", *argv],
        start_new_session=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env=env,
    )
    first, second = out / "runs" / "cuprl_seed0", out / "runs" / "curl_seed0"
    try:
        deadline = time.monotonic() + 150
        while not all(p.exists() for p in _summaries(first)):
            assert grid.poll() is None, f"the grid exited ({grid.returncode}) before its first job finished"
            assert time.monotonic() < deadline, "the first job did not finish in 150 s"
            time.sleep(0.05)
    finally:
        os.killpg(grid.pid, signal.SIGKILL)
        grid.wait()
    spec = _spec("cuprl", "curl")
    assert job_state(spec, spec.job("cuprl_seed0"), first).status == "done"
    assert job_state(spec, spec.job("curl_seed0"), second).status != "done"
    kept = [first / n for n in ("checkpoint.pt", "config.json", "metrics.csv", "log.txt")] + _summaries(first)
    kept += [p.with_name("episodes.csv") for p in _summaries(first)]
    before = {p: p.stat().st_mtime_ns for p in kept}

    # `--out DIR` alone reruns the grid recorded there; --jobs may differ from the first invocation
    assert main(["reproduce", "--out", str(out), "--jobs", "2", "--threads", "1"]) == 0
    printed = capsys.readouterr().out
    assert {p: p.stat().st_mtime_ns for p in kept} == before
    assert "  1 done, 1 " in printed  # then new or partial, as the kill found the second job
    assert "cuprl_seed0" not in printed  # neither planned nor run again
    assert "[1/1] curl_seed0 done" in printed
    assert job_state(spec, spec.job("curl_seed0"), second).status == "done"
    assert read_checkpoint(second)[1]["step"] == 40
    report = (out / "report" / "report.md").read_text()
    assert "cuprl_seed0" in report and "curl_seed0" in report
    assert f"report (2 of 2 runs): {out / 'report' / 'report.md'}" in printed


def test_partial_run_resumes_and_a_failing_job_is_reported_without_stopping_others(tmp_path, capsys):
    spec = _spec("cuprl", "curl")
    out = tmp_path / "grid"
    prepare(spec, out)
    partial, broken = out / "runs" / "cuprl_seed0", out / "runs" / "curl_seed0"
    train(with_steps(spec.config(spec.job("cuprl_seed0")), 20), partial, progress=False)
    rows = (partial / "metrics.csv").read_text().splitlines()
    assert job_state(spec, spec.job("cuprl_seed0"), partial).step == 20
    broken.mkdir(parents=True)
    (broken / "checkpoint.pt").write_bytes(b"not a checkpoint")
    assert job_state(spec, spec.job("curl_seed0"), broken).status == "broken"

    assert run_grid(spec, out, jobs=2, threads=1) == 1
    captured = capsys.readouterr()
    assert "cuprl_seed0: resume training from step 20" in captured.out
    assert "FAILED curl_seed0 (exit 2): error: cannot read the checkpoint" in captured.err
    assert f"log {broken / 'log.txt'}" in captured.err
    assert job_state(spec, spec.job("cuprl_seed0"), partial).status == "done"
    assert read_checkpoint(partial)[1]["step"] == 40
    assert (partial / "metrics.csv").read_text().splitlines()[: len(rows)] == rows
    report = (out / "report" / "report.md").read_text()
    assert "cuprl_seed0" in report and "curl_seed0" not in report
    assert "report (1 of 2 runs)" in captured.out


def test_help():
    with pytest.raises(SystemExit) as exc:
        main(["reproduce", "--help"])
    assert exc.value.code == 0


def test_a_changed_spec_in_the_same_dir_fails_naming_the_keys(tmp_path, capsys):
    spec = _spec("cuprl")
    prepare(spec, tmp_path)
    prepare(spec, tmp_path)  # the same spec again: accepted
    changed = dataclasses.replace(spec, steps=80, episodes=3)
    with pytest.raises(ConfigError, match=r"steps: 40 there, 80 now; episodes: 2 there, 3 now"):
        prepare(changed, tmp_path)
    with pytest.raises(ConfigError, match=r"sets: .* there"):
        prepare(dataclasses.replace(spec, sets=("agent.hidden_dim=24",)), tmp_path)
    with pytest.raises(
        ConfigError, match="the grid sets algo, env.world, schedule.steps, seed, device itself"
    ):
        dataclasses.replace(spec, sets=("seed=3",))
    with pytest.raises(ConfigError, match="unknown algorithm 'nope'"):
        dataclasses.replace(spec, algos=("nope",))
    assert main(["reproduce", "--out", str(tmp_path / "empty")]) == 2  # no grid there to resume
    assert "reproduce needs --table 1|2" in capsys.readouterr().err


def test_ray_missing_names_the_install_command(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray now raises ImportError
    with pytest.raises(ConfigError, match=r"--ray needs Ray: pip install 'cuprl\[ray\]'"):
        run_grid(_spec("cuprl"), tmp_path, ray_address="local")


def test_ray_runs_the_same_jobs_on_a_local_instance(tmp_path, capsys):
    pytest.importorskip("ray", reason="Ray is optional: pip install 'cuprl[ray]'")
    out = tmp_path / "grid"
    assert main(_argv(out, "sac-cnn-prio", "--ray", "local", "--threads", "1")) == 0
    printed = capsys.readouterr().out
    run = out / "runs" / "sac-cnn-prio_seed0"
    spec = _spec("sac-cnn-prio")
    assert job_state(spec, spec.job("sac-cnn-prio_seed0"), run).status == "done"
    assert "[1/1] sac-cnn-prio_seed0 done" in printed
    assert "sac-cnn-prio_seed0: done" in (run / "log.txt").read_text()  # the task's output went to its log
    assert (out / "report" / "report.md").is_file()
