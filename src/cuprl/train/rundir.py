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
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from cuprl import __version__
from cuprl.errors import CheckpointError, ConfigError
from cuprl.files import atomic_path, write_atomic
from cuprl.train.config import (
    RunConfig,
    config_dict,
    config_from_dict,
    differences,
    with_changes,
    with_steps,
)

CONFIG_FILE, METRICS_FILE, CHECKPOINT_FILE = "config.json", "metrics.csv", "checkpoint.pt"
BEST_FILE, REPLAY_FILE, EVAL_DIR = "best.pt", "replay.pt", "eval"
CHECKPOINTS = {"last": CHECKPOINT_FILE, "best": BEST_FILE}
"""``load_agent(which=...)`` / ``cuprl evaluate --checkpoint``: the run's last or best-evaluated agent."""
CHECKPOINT_FORMAT = 2
"""2: tensors and plain data only (read with ``weights_only=True``); 1 (before 2026-12-17) kept NumPy's
RNG state as an array, which is read with NumPy's array constructors allowed and nothing else."""
READABLE_FORMATS = (1, 2)
RUN_WORLD = "world"
"""A run trained on a world *file* keeps a copy, ``RUN_WORLD`` + its suffix, in the run directory; every
reader of the run uses the copy, so the directory is self-contained (``config.json`` keeps the path as
given, for the record)."""
SET_ASIDE = "aborted-"
"""Prefix of the folder an unfinished start's files are moved to when a fresh start reuses ``--out``."""


def open_run(
    cfg: RunConfig | None,
    out: Path,
    resume: bool,
    steps: int | None,
    changes: Mapping[str, Any] | Sequence[str] = (),
):
    """Check and prepare ``out``; returns the config, the checkpoint state (None for a new run) and the
    changes applied, ``{dotted key: value}`` (empty but for a resume with ``changes``).

    A resume takes the run's own config, with ``steps`` and the :data:`~cuprl.train.config.RESUME_SETTABLE`
    ``changes`` applied (what the third value holds, for ``config.json``'s ``resumes``).

    A new run refuses a directory with a checkpoint (resume it instead). A directory with a run's files
    but no checkpoint (a start that failed or was killed before its first checkpoint) does not block a
    fresh start: those files are moved, not deleted, to ``out/aborted-<UTC time>/``.
    """
    config_path, ckpt_path = out / CONFIG_FILE, out / CHECKPOINT_FILE
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out} is a file, not a directory: choose a directory for the run")
    if not resume:
        if changes:
            raise ConfigError("train: changes= applies to a resume; give a new run its whole config")
        if cfg is None:
            raise ConfigError("train: a new run needs a RunConfig (cfg=None only with resume=True)")
        if steps is not None:
            cfg = with_steps(cfg, steps)
        if ckpt_path.exists():
            raise ConfigError(
                f"{out} already holds a run ({CHECKPOINT_FILE}); continue it with --resume {out} "
                "(train(..., resume=True)) or choose a new --out directory"
            )
        _set_aside_unfinished(out)
        out.mkdir(parents=True, exist_ok=True)
        _write_config(config_path, cfg)
        _keep_world(cfg, out)
        return cfg, None, {}
    saved, state = read_checkpoint(out, resolve_world=False)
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
    changed: dict[str, Any] = {}
    if changes:
        saved, changed = with_changes(saved, changes)
    if saved.schedule.steps < state["step"]:
        raise ConfigError(
            f"steps={saved.schedule.steps} is below the checkpoint's step {state['step']}; "
            f"pass --steps >= {state['step']}"
        )
    _write_config(config_path, saved)  # a new --steps becomes the run's total
    return saved, state, changed


def _set_aside_unfinished(out: Path) -> None:
    """Move the files of a start without a checkpoint into ``out/aborted-<time>/``."""
    names = (CONFIG_FILE, METRICS_FILE, BEST_FILE, REPLAY_FILE, "tb")
    found = [out / n for n in names if (out / n).exists()]
    if not found:
        return
    import datetime

    stamp = datetime.datetime.now(datetime.timezone.utc).strftime("%Y%m%dT%H%M%S.%fZ")
    aside = out / f"{SET_ASIDE}{stamp}"
    aside.mkdir()
    for path in found:
        os.replace(path, aside / path.name)


def _is_world_file(world: str) -> bool:
    from cuprl.sim.world import list_worlds

    return world not in list_worlds()


def _keep_world(cfg: RunConfig, out: Path) -> None:
    """Copy a world file into the run directory (:data:`RUN_WORLD`)."""
    if _is_world_file(cfg.world):
        import shutil

        from cuprl.sim.world import load_world

        load_world(cfg.world)  # a broken world file fails here, with the world error, not mid-run
        source = Path(cfg.world)
        shutil.copyfile(source, out / f"{RUN_WORLD}{source.suffix}")


def run_world(cfg: RunConfig, run_dir: Path) -> str:
    """The world the run in ``run_dir`` flies: its directory's copy of a world file, else ``cfg.world``."""
    return _use_run_world(cfg, run_dir).world


def _use_run_world(cfg: RunConfig, run_dir: Path) -> RunConfig:
    """``cfg`` with its world file replaced by the run directory's copy, where there is one."""
    if not _is_world_file(cfg.world):
        return cfg
    copies = sorted(Path(run_dir).glob(f"{RUN_WORLD}.*"))
    if not copies:
        return cfg  # a run trained before run directories kept their world: the path as given
    import dataclasses

    return dataclasses.replace(cfg, env=dataclasses.replace(cfg.env, world=str(copies[0])))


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
    """Write ``state`` to ``run_dir/name`` atomically: a crash mid-write keeps the old one. The file also
    records the ``cuprl_version`` that wrote it."""
    path = Path(run_dir) / name
    try:
        with atomic_path(path) as tmp:
            import torch

            torch.save({**state, "cuprl_version": __version__}, tmp)
    except (OSError, RuntimeError) as exc:  # torch.save's writer reports a full disk as a RuntimeError
        raise CheckpointError(
            f"cannot write the checkpoint {path}: {_first_line(exc)} (is the disk full? free space or "
            "choose another --out, then --resume); the previous checkpoint, if any, is intact"
        ) from exc
    return path


def read_checkpoint(
    run_dir: str | os.PathLike, which: str = "last", resolve_world: bool = True
) -> tuple[RunConfig, dict[str, Any]]:
    """The run's config and checkpoint state (tensors on the CPU).

    The file is read with ``torch.load(weights_only=True)``: tensors and plain data only, so reading a
    checkpoint never runs code from it.

    Args:
        which: ``last`` (``checkpoint.pt``) or ``best`` (``best.pt``, the best evaluation so far).
        resolve_world: give the config the run directory's copy of its world file (:data:`RUN_WORLD`).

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
            else (
                "the run stopped before its first checkpoint (one is written every "
                "checkpoint_every_steps); start it again without --resume: the unfinished start's files "
                "are set aside"
            )
        )
        raise CheckpointError(f"no checkpoint at {ckpt_path}: {hint}")
    state = load_tensors(ckpt_path)
    try:
        fmt = state["format"]
        if fmt not in READABLE_FORMATS:
            writer = state.get("cuprl_version", "?")
            readable = ", ".join(map(str, READABLE_FORMATS))
            raise CheckpointError(
                f"{ckpt_path}: checkpoint format {fmt!r} (written by cuprl {writer}); this cuprl "
                f"({__version__}) reads formats {readable}: evaluate it with the cuprl that wrote it, or "
                "train again"
            )
        saved = config_from_dict(state["config"], f"{ckpt_path}: config")
    except (KeyError, TypeError, AttributeError) as exc:
        raise CheckpointError(f"cannot read the checkpoint {ckpt_path}: missing or malformed {exc}") from exc
    return (_use_run_world(saved, Path(run_dir)) if resolve_world else saved), state


def load_tensors(path: Path, map_location: Any = "cpu") -> dict[str, Any]:
    """A file written by :func:`write_checkpoint`, read with ``weights_only=True``.

    NumPy's array constructors are allowed too (format-1 checkpoints hold NumPy's RNG state as an
    array); no other class or function is.

    Raises:
        CheckpointError: unreadable, truncated, or referring to code (a class or function) that a
            weights-only load refuses, e.g. a checkpoint pickled by another program or an older cuprl.
    """
    import numpy as np
    import torch

    core = getattr(np, "_core", None) or np.core  # NumPy 2 / NumPy 1 (the package allows both)
    numpy_data = [np.ndarray, np.dtype, type(np.dtype(np.uint32)), core.multiarray._reconstruct]
    try:
        with torch.serialization.safe_globals(numpy_data):
            state = torch.load(path, map_location=map_location, weights_only=True)
    except pickle.UnpicklingError as exc:
        found = re.search(r"GLOBAL (\S+)", str(exc))
        if found is None:  # not a pickle torch can read: truncated, or not a checkpoint at all
            reason = [line.strip() for line in str(exc).splitlines() if line.strip()]
            detail = next((r for r in reason if r.startswith("Unsupported")), reason[-1] if reason else "")
            raise CheckpointError(f"cannot read the checkpoint {path}: {detail[:200]}") from exc
        raise CheckpointError(
            f"{path} refers to code a safe (weights-only) load refuses ({found.group(1)}): it was not "
            f"written by this cuprl ({__version__}); evaluate it with the cuprl that wrote it, or train again"
        ) from exc
    except (OSError, RuntimeError, EOFError, ValueError) as exc:
        raise CheckpointError(f"cannot read the checkpoint {path}: {_first_line(exc)}") from exc
    if not isinstance(state, dict):
        raise CheckpointError(f"{path} is not a cuprl checkpoint (it holds a {type(state).__name__})")
    return state


def _first_line(exc: BaseException) -> str:
    """The first line of an exception's message (torch's run to pages), or its type's name."""
    return str(exc).splitlines()[0] if str(exc) else type(exc).__name__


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
