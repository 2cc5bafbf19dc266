"""The run directory: its files, opening a new or resumed run, atomic checkpoints, loading a trained agent.

A run directory holds::

    config.json      the RunConfig, written at start (the run's identity; ``--resume`` reads it)
    metrics.csv      one row per log interval: step, time_s, steps_per_s, then every metric key
    checkpoint.pt    written atomically (temp file + ``os.replace``) every ``checkpoint_every_steps``
                     and at the end of the run (the "last" checkpoint, which ``--resume`` continues)
    best.pt          the agent at the best evaluation so far (same contents; ``load_agent(which="best")``)
    replay.pt        the replay buffer at the last checkpoint (``schedule.save_replay``, when it fits)
    tb/              TensorBoard events
"""

from __future__ import annotations

import json
import os
import pickle
from pathlib import Path
from typing import Any

from cuprl.errors import CheckpointError, ConfigError
from cuprl.files import atomic_path, write_atomic
from cuprl.train.config import RunConfig, config_dict, config_from_dict, differences, with_steps

CONFIG_FILE, METRICS_FILE, CHECKPOINT_FILE = "config.json", "metrics.csv", "checkpoint.pt"
BEST_FILE, REPLAY_FILE, EVAL_DIR = "best.pt", "replay.pt", "eval"
CHECKPOINTS = {"last": CHECKPOINT_FILE, "best": BEST_FILE}
"""``load_agent(which=...)`` / ``cuprl evaluate --checkpoint``: the run's last or best-evaluated agent."""
CHECKPOINT_FORMAT = 1


def open_run(cfg: RunConfig | None, out: Path, resume: bool, steps: int | None):
    """Check and prepare ``out``; returns the config and the checkpoint state (None for a new run)."""
    config_path, ckpt_path = out / CONFIG_FILE, out / CHECKPOINT_FILE
    if not resume:
        if cfg is None:
            raise ConfigError("train: a new run needs a RunConfig (cfg=None only with resume=True)")
        if steps is not None:
            cfg = with_steps(cfg, steps)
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
        diff = differences(cfg, saved)
        if diff:
            raise CheckpointError(
                f"{ckpt_path}: the given config differs from the run's in {diff}; resume with the run's "
                "config (cfg=None) and only a new step count"
            )
        saved = with_steps(saved, cfg.schedule.steps)
    if steps is not None:
        saved = with_steps(saved, steps)
    if saved.schedule.steps < state["step"]:
        raise ConfigError(
            f"steps={saved.schedule.steps} is below the checkpoint's step {state['step']}; "
            f"pass --steps >= {state['step']}"
        )
    _write_config(config_path, saved)  # a new --steps becomes the run's total
    return saved, state


def _write_config(path: Path, cfg: RunConfig) -> None:
    """``config.json``: the tree, and the ``resumes`` history already recorded there."""
    data = config_dict(cfg)
    history = _read_resumes(path)
    if history:
        data["resumes"] = history
    write_atomic(path, json.dumps(data, indent=2) + "\n")


def _read_resumes(path: Path) -> list[dict[str, Any]]:
    try:
        return list(json.loads(path.read_text()).get("resumes", []))
    except (OSError, ValueError, AttributeError):
        return []


def record_resume(run_dir: Path, entry: dict[str, Any]) -> None:
    """Append ``entry`` (step, how the replay was restored) to ``config.json``'s ``resumes`` list."""
    path = Path(run_dir) / CONFIG_FILE
    data = json.loads(path.read_text())
    data["resumes"] = [*data.get("resumes", []), entry]
    write_atomic(path, json.dumps(data, indent=2) + "\n")


def write_checkpoint(run_dir: Path, state: dict[str, Any], name: str = CHECKPOINT_FILE) -> Path:
    """Write ``state`` to ``run_dir/name`` atomically: a crash mid-write keeps the old one."""
    path = Path(run_dir) / name
    try:
        with atomic_path(path) as tmp:
            import torch

            torch.save(state, tmp)
    except OSError as exc:
        raise CheckpointError(
            f"cannot write the checkpoint {path}: {exc} (free disk space or choose another --out); the "
            "previous checkpoint, if any, is intact"
        ) from exc
    return path


def read_checkpoint(run_dir: str | os.PathLike, which: str = "last") -> tuple[RunConfig, dict[str, Any]]:
    """The run's config and checkpoint state (tensors on the CPU).

    Args:
        which: ``last`` (``checkpoint.pt``) or ``best`` (``best.pt``, the best evaluation so far).

    Raises:
        CheckpointError: no checkpoint, an unreadable one, or another checkpoint format.
    """
    if which not in CHECKPOINTS:
        raise ConfigError(f"checkpoint {which!r}: choose one of {', '.join(CHECKPOINTS)}")
    ckpt_path = Path(run_dir) / CHECKPOINTS[which]
    if which == "best" and not ckpt_path.is_file() and (Path(run_dir) / CHECKPOINT_FILE).is_file():
        raise CheckpointError(
            f"no {BEST_FILE} in {run_dir}: the run has not finished an evaluation yet (or was trained by an "
            "older cuprl); use the last checkpoint (--checkpoint last)"
        )
    if not ckpt_path.is_file():
        hint = (
            "is it a run directory of `cuprl train`?"
            if not (Path(run_dir) / CONFIG_FILE).is_file()
            else ("the run wrote none yet (one is written every checkpoint_every_steps)")
        )
        raise CheckpointError(f"no checkpoint at {ckpt_path}: {hint}")
    try:
        import torch

        state = torch.load(ckpt_path, map_location="cpu", weights_only=False)
        saved = config_from_dict(state["config"], f"{ckpt_path}: config")
        fmt = state["format"]
    except (OSError, RuntimeError, KeyError, TypeError, EOFError, ValueError, pickle.UnpicklingError) as exc:
        raise CheckpointError(f"cannot read the checkpoint {ckpt_path}: {exc}") from exc
    if fmt != CHECKPOINT_FORMAT:
        raise CheckpointError(
            f"{ckpt_path}: checkpoint format {fmt!r}; this version reads {CHECKPOINT_FORMAT}"
        )
    return saved, state


def load_agent(run_dir: str | os.PathLike, device: str = "cpu", which: str = "last"):
    """The trained agent of a run, from its checkpoint, ready to ``act``.

    Args:
        run_dir: a ``cuprl train`` run directory.
        device: where the agent runs (``auto``, ``cpu``, ``cuda``).
        which: ``last`` or ``best`` (:data:`CHECKPOINTS`).

    Returns:
        ``(cfg, agent, step)``: the run's :class:`RunConfig`, the :class:`~cuprl.agents.Agent` with the
        checkpoint's weights, and the env step the checkpoint was taken at.

    Raises:
        CheckpointError: see :func:`read_checkpoint`.
    """
    from cuprl.agents import Agent
    from cuprl.envs.huauv_nav import resolve_device

    cfg, state = read_checkpoint(run_dir, which)
    agent_cfg = cfg.agent
    agent = Agent(agent_cfg, state["pose_dim"], state["action_dim"], resolve_device(device), seed=cfg.seed)
    agent.load_state_dict(state["agent"])
    return cfg, agent, int(state["step"])
