"""The run directory: its files, opening a new or resumed run, atomic checkpoints, loading a trained agent.

A run directory holds::

    config.json      the TrainConfig, written at start (the run's identity; ``--resume`` reads it)
    metrics.csv      one row per log interval: step, time_s, steps_per_s, then every metric key
    checkpoint.pt    written atomically (temp file + ``os.replace``) every ``checkpoint_every_steps``
                     and at the end of the run
    tb/              TensorBoard events
"""

from __future__ import annotations

import dataclasses
import json
import os
import pickle
from pathlib import Path
from typing import Any

import torch

from cuprl.config import from_dict
from cuprl.errors import CheckpointError, ConfigError
from cuprl.files import atomic_path, write_atomic
from cuprl.train.config import TrainConfig, config_dict

CONFIG_FILE, METRICS_FILE, CHECKPOINT_FILE = "config.json", "metrics.csv", "checkpoint.pt"
CHECKPOINT_FORMAT = 1


def open_run(cfg: TrainConfig | None, out: Path, resume: bool, steps: int | None):
    """Check and prepare ``out``; returns the config and the checkpoint state (None for a new run)."""
    config_path, ckpt_path = out / CONFIG_FILE, out / CHECKPOINT_FILE
    if not resume:
        if cfg is None:
            raise ConfigError("train: a new run needs a TrainConfig (cfg=None only with resume=True)")
        if steps is not None:
            cfg = dataclasses.replace(cfg, steps=steps)
        existing = [p.name for p in (config_path, ckpt_path, out / METRICS_FILE) if p.exists()]
        if existing:
            raise ConfigError(
                f"{out} already holds a run ({', '.join(existing)}); continue it with --resume {out} "
                "(train(..., resume=True)) or choose a new --out directory"
            )
        out.mkdir(parents=True, exist_ok=True)
        _write_config(config_path, cfg)
        return cfg, None
    saved, state = read_checkpoint(out)
    if cfg is not None:
        mine, theirs = config_dict(cfg), config_dict(saved)
        diff = sorted(key for key in mine if key != "steps" and mine[key] != theirs[key])
        if diff:
            raise CheckpointError(
                f"{ckpt_path}: the given config differs from the run's in {diff}; resume with the run's "
                "config (cfg=None) and only a new step count"
            )
        saved = dataclasses.replace(saved, steps=cfg.steps)
    if steps is not None:
        saved = dataclasses.replace(saved, steps=steps)
    if saved.steps < state["step"]:
        raise ConfigError(
            f"steps={saved.steps} is below the checkpoint's step {state['step']}; "
            f"pass --steps >= {state['step']}"
        )
    _write_config(config_path, saved)  # a new --steps becomes the run's total
    return saved, state


def _write_config(path: Path, cfg: TrainConfig) -> None:
    write_atomic(path, json.dumps(config_dict(cfg), indent=2) + "\n")


def write_checkpoint(run_dir: Path, state: dict[str, Any]) -> Path:
    """Write ``state`` to ``run_dir/checkpoint.pt`` atomically: a crash mid-write keeps the old one."""
    path = Path(run_dir) / CHECKPOINT_FILE
    try:
        with atomic_path(path) as tmp:
            torch.save(state, tmp)
    except OSError as exc:
        raise CheckpointError(
            f"cannot write the checkpoint {path}: {exc} (free disk space or choose another --out); the "
            "previous checkpoint, if any, is intact"
        ) from exc
    return path


def read_checkpoint(run_dir: str | os.PathLike) -> tuple[TrainConfig, dict[str, Any]]:
    """The run's config and checkpoint state (tensors on the CPU).

    Raises:
        CheckpointError: no checkpoint, an unreadable one, or another checkpoint format.
    """
    ckpt_path = Path(run_dir) / CHECKPOINT_FILE
    if not ckpt_path.is_file():
        hint = (
            "is it a run directory of `cuprl train`?"
            if not (Path(run_dir) / CONFIG_FILE).is_file()
            else ("the run wrote none yet (one is written every checkpoint_every_steps)")
        )
        raise CheckpointError(f"no checkpoint at {ckpt_path}: {hint}")
    try:
        state = torch.load(ckpt_path, map_location="cpu", weights_only=False)
        saved = from_dict(TrainConfig, state["config"], f"{ckpt_path}: config")
        fmt = state["format"]
    except (OSError, RuntimeError, KeyError, TypeError, EOFError, ValueError, pickle.UnpicklingError) as exc:
        raise CheckpointError(f"cannot read the checkpoint {ckpt_path}: {exc}") from exc
    if fmt != CHECKPOINT_FORMAT:
        raise CheckpointError(
            f"{ckpt_path}: checkpoint format {fmt!r}; this version reads {CHECKPOINT_FORMAT}"
        )
    return saved, state


def load_agent(run_dir: str | os.PathLike, device: str | torch.device = "cpu"):
    """The trained agent of a run, from its checkpoint, ready to ``act``.

    Args:
        run_dir: a ``cuprl train`` run directory.
        device: where the agent runs (``auto``, ``cpu``, ``cuda``).

    Returns:
        ``(cfg, agent, step)``: the run's :class:`TrainConfig`, the :class:`~cuprl.agents.Agent` with the
        checkpoint's weights, and the env step the checkpoint was taken at.

    Raises:
        CheckpointError: see :func:`read_checkpoint`.
    """
    from cuprl.agents import Agent
    from cuprl.envs.huauv_nav import resolve_device

    cfg, state = read_checkpoint(run_dir)
    agent_cfg = cfg.agent_config()
    agent = Agent(agent_cfg, state["pose_dim"], state["action_dim"], resolve_device(device), seed=cfg.seed)
    agent.load_state_dict(state["agent"])
    return cfg, agent, int(state["step"])
