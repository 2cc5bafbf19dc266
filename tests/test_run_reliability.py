"""Runs and their directories under interruption and bad input (issue 14): a start that never reached
a checkpoint does not block the next, run directories are self-contained, checkpoints load without
running code, a full disk keeps what was written, and TensorBoard keeps the checkpoint's row."""

from __future__ import annotations

import csv
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from cuprl.cli import main
from cuprl.errors import CheckpointError, ConfigError
from cuprl.train import make_config, read_checkpoint, train
from cuprl.train.rundir import RUN_WORLD, SET_ASIDE, load_tensors

pytestmark = pytest.mark.usefixtures("one_torch_thread")

TINY = [
    "env.camera.width_px=16",
    "env.camera.height_px=16",
    "schedule.eval_every_steps=20",
    "schedule.eval_episodes=2",
    "env.max_episode_steps=25",
    "schedule.random_steps=10",
    "schedule.update_after_steps=10",
    "schedule.checkpoint_every_steps=20",
    "schedule.log_every_steps=10",
    "replay.capacity=200",
    "agent.batch_size=8",
    "agent.hidden_dim=16",
]
WORLD = Path(__file__).resolve().parents[1] / "src" / "cuprl" / "worlds" / "empty.toml"


def _cfg(steps: int, world: str = "empty", algo: str = "sac"):
    return make_config("tiny", TINY, algo=algo, world=world, steps=steps, seed=0, device="cpu")


def _train_argv(run: Path, steps: int, *more: str) -> list[str]:
    """``cuprl train`` of the state sac on empty with the tiny preset, on the CPU."""
    return [
        "train",
        "--algo",
        "sac",
        "--world",
        "empty",
        "--preset",
        "tiny",
        "--steps",
        str(steps),
        "--out",
        str(run),
        "--device",
        "cpu",
        "--no-progress",
        *more,
    ]


def _steps(run: Path) -> list[int]:
    with (run / "metrics.csv").open(newline="") as f:
        return [int(r["step"]) for r in csv.DictReader(f)]


# ---------------------------------------------------------------------- unfinished starts
def test_a_start_killed_before_its_first_checkpoint_does_not_block_a_fresh_start(tmp_path):
    run = tmp_path / "run"

    def kill(step, metrics):
        raise KeyboardInterrupt  # at the first log row, before the step-20 checkpoint

    with pytest.raises(KeyboardInterrupt):
        train(_cfg(40), run, logger=kill, progress=False)
    assert (run / "config.json").exists() and not (run / "checkpoint.pt").exists()
    with pytest.raises(CheckpointError, match="start it again without --resume"):
        train(None, run, resume=True, progress=False)
    assert train(_cfg(40), run, progress=False)["step"] == 40
    aside = list(run.glob(f"{SET_ASIDE}*"))
    assert len(aside) == 1 and (aside[0] / "config.json").exists() and (aside[0] / "metrics.csv").exists()
    assert _steps(run) == [10, 20, 30, 40]


def test_kill_9_before_the_first_checkpoint_then_the_same_command_starts_afresh(tmp_path):
    run = tmp_path / "run"
    argv = _train_argv(run, 100000, "--threads", "1")
    argv += [x for item in TINY if "checkpoint" not in item for x in ("--set", item)]
    argv += ["--set", "schedule.checkpoint_every_steps=100000"]
    proc = subprocess.Popen([sys.executable, "-m", "cuprl.cli", *argv], stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 120
        while not (run / "metrics.csv").exists() or os.path.getsize(run / "metrics.csv") < 200:
            assert proc.poll() is None and time.monotonic() < deadline, "training did not start"
            time.sleep(0.2)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    assert not (run / "checkpoint.pt").exists()
    argv[argv.index("100000")] = "20"
    assert main(argv) == 0
    assert (run / "checkpoint.pt").exists() and list(run.glob(f"{SET_ASIDE}*"))


def test_a_run_with_a_checkpoint_is_still_refused_without_resume(tmp_path):
    train(_cfg(20), tmp_path / "run", progress=False)
    with pytest.raises(ConfigError, match="--resume"):
        train(_cfg(20), tmp_path / "run", progress=False)


def test_out_naming_a_file_is_one_error_line(tmp_path, capsys):
    target = tmp_path / "a_file"
    target.write_text("not a directory")
    with pytest.raises(ConfigError, match="is a file, not a directory"):
        train(_cfg(20), target, progress=False)
    argv = ["train", "--algo", "sac", "--world", "empty", "--steps", "20", "--out", str(target)]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("error:") == 1 and "Traceback" not in err and "is a file" in err


# ---------------------------------------------------------------------- self-contained run directories
def test_a_run_directory_keeps_its_world_file(tmp_path, monkeypatch):
    world = tmp_path / "mine.toml"
    shutil.copyfile(WORLD, world)
    run = tmp_path / "run"
    train(_cfg(20, world=str(world)), run, progress=False)
    assert (run / f"{RUN_WORLD}.toml").read_bytes() == WORLD.read_bytes()
    world.unlink()  # the original is gone, and we evaluate from elsewhere
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    cfg, _ = read_checkpoint(run)
    assert Path(cfg.world) == run / f"{RUN_WORLD}.toml"
    assert (
        main(["evaluate", "--run", str(run), "--episodes", "2", "--scenario", "air-water", "--device", "cpu"])
        == 0
    )
    assert train(None, run, resume=True, steps=40, progress=False)["step"] == 40


# ---------------------------------------------------------------------- checkpoints hold data only
class Foreign:
    """Stands for a class a checkpoint refers to that no longer exists (a rename)."""


def test_a_checkpoint_that_refers_to_code_is_refused_without_running_it(tmp_path, capsys):
    run = tmp_path / "run"
    train(_cfg(20), run, progress=False)
    state = torch.load(run / "checkpoint.pt", weights_only=True)
    state["agent"]["extra"] = Foreign()
    torch.save(state, run / "checkpoint.pt")
    with pytest.raises(CheckpointError, match="refers to code a safe .weights-only. load refuses"):
        read_checkpoint(run)
    assert main(["evaluate", "--run", str(run), "--episodes", "1", "--device", "cpu"]) == 2
    err = capsys.readouterr().err
    assert err.count("error:") == 1 and "Traceback" not in err and "train again" in err


def test_new_checkpoints_load_weights_only_and_format_1_numpy_state_still_reads(tmp_path):
    run = tmp_path / "run"
    train(_cfg(20), run, progress=False)
    state = torch.load(run / "checkpoint.pt", weights_only=True)  # plain torch, no allow-list
    assert state["format"] == 2 and isinstance(state["rng"]["numpy"][1], torch.Tensor)
    state["format"] = 1
    state["rng"]["numpy"] = np.random.get_state()  # noqa: NPY002  (format 1 kept the array)
    torch.save(state, run / "checkpoint.pt")
    assert load_tensors(run / "checkpoint.pt")["format"] == 1
    assert train(None, run, resume=True, steps=40, progress=False)["step"] == 40


def test_an_unknown_checkpoint_format_names_the_version_that_wrote_it(tmp_path):
    run = tmp_path / "run"
    train(_cfg(20), run, progress=False)
    state = torch.load(run / "checkpoint.pt", weights_only=True)
    state.update(format=99, cuprl_version="9.9.9")
    torch.save(state, run / "checkpoint.pt")
    with pytest.raises(CheckpointError, match=r"format 99 \(written by cuprl 9.9.9\)"):
        read_checkpoint(run)


# ---------------------------------------------------------------------- a full disk
def test_a_full_disk_at_a_checkpoint_keeps_the_previous_one(tmp_path, monkeypatch, capsys):
    run = tmp_path / "run"
    real_save, calls = torch.save, []

    def save(obj, f, *args, **kwargs):
        calls.append(f)
        if len(calls) > 2:  # checkpoint at 20 (+ best.pt), then the disk is full
            raise RuntimeError(
                "[enforce fail at inline_container.cc:664] . PytorchStreamWriter failed "
                "writing file data/3: file write failed"
            )
        return real_save(obj, f, *args, **kwargs)

    monkeypatch.setattr(torch, "save", save)
    sets = [x for item in TINY for x in ("--set", item)]
    argv = _train_argv(run, 60, *sets, "--set", "schedule.save_replay=false")
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("error:") == 1 and "Traceback" not in err and "is the disk full?" in err
    monkeypatch.setattr(torch, "save", real_save)
    assert read_checkpoint(run)[1]["step"] == 20  # the previous checkpoint is intact
    assert train(None, run, resume=True, progress=False)["step"] == 60


def test_a_full_disk_while_logging_is_a_clear_error_and_keeps_the_rows(tmp_path, monkeypatch):
    from cuprl.train import logs

    class FullDiskWriter(csv.DictWriter):
        def writerow(self, row):
            if str(row["step"]).isdigit() and int(row["step"]) >= 30:
                raise OSError(28, "No space left on device")
            return super().writerow(row)

    monkeypatch.setattr(logs.csv, "DictWriter", FullDiskWriter)
    run = tmp_path / "run"
    with pytest.raises(CheckpointError, match="No space left on device.*2 rows written before"):
        train(_cfg(40), run, progress=False)
    assert _steps(run) == [10, 20]
    assert read_checkpoint(run)[1]["step"] == 20


# ---------------------------------------------------------------------- TensorBoard on resume
def test_tensorboard_keeps_the_checkpoint_steps_row_across_a_resume(tmp_path):
    pytest.importorskip("tensorboard")
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    run = tmp_path / "run"

    def kill(step, metrics):
        if step == 30:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        train(_cfg(40), run, logger=kill, progress=False)
    train(None, run, resume=True, progress=False)
    acc = EventAccumulator(str(run / "tb"))
    acc.Reload()
    steps = sorted({e.step for e in acc.Scalars("perf/steps_per_s")})
    assert steps == _steps(run) == [10, 20, 30, 40]
