"""``cuprl train``: a training run (:func:`cuprl.train.train`) into a run directory, or resume one."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from cuprl.agents.config import ALGORITHMS
from cuprl.argtypes import positive_int
from cuprl.commands.options import add_device, add_set, add_threads, torch_threads
from cuprl.errors import ConfigError
from cuprl.train.config import PRESETS, RESUME_SETTABLE

HELP = "train an agent (SPEC §9): CSV/TensorBoard logs, evaluations, atomic checkpoints, resume"
DESCRIPTION = (
    "Train --algo on --world for --steps env steps and write the run directory --out: config.json (the "
    "whole configuration tree), metrics.csv (one row per log interval: step, time_s, steps_per_s and every "
    "metric), checkpoint.pt (atomic; every checkpoint_every_steps and at the end), best.pt (the checkpoint "
    "of the best evaluation), replay.pt (the replay buffer, with schedule.save_replay) and tb/ "
    "(TensorBoard: tensorboard --logdir OUT/tb). num_envs envs step together; random uniform actions for "
    "the first random_steps, then schedule.update_ratio updates per env step after update_after_steps; "
    "every eval_every_steps, eval_episodes deterministic episodes from random starts and scenario_episodes "
    "of each fixed scenario (eval/return, eval/success, eval/<scenario>_success). --resume DIR continues a "
    "stopped run from its last checkpoint (optionally to a new --steps): the agent, counters and RNG states "
    "are restored, CSV rows written after the checkpoint are dropped, and the replay buffer is restored "
    "from replay.pt when it is of the checkpoint's step, else refilled with update_after_steps random-action "
    "transitions (recorded in config.json's resumes). With --resume, --set may change only when the run "
    "learns from there on, evaluates, logs and saves (schedule.lr_decay_from, lr_final_scale, "
    "eval_every_steps, log_every_steps, checkpoint_every_steps; also recorded in resumes), e.g. to branch a "
    "copy of a run with falling learning rates. --out must not hold a run with a checkpoint; the "
    "files of a start that never reached one are moved to OUT/aborted-<time>/. A world given as a file is "
    "copied into the run directory (world.toml), which every later reader uses. Checkpoints hold tensors "
    "and plain data only (read with torch.load(weights_only=True)). A full disk stops the run with one "
    "error line; the last checkpoint and the rows written before are kept."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """``cuprl train``'s arguments (defaults None where --resume must not be given them)."""
    parser.add_argument("--algo", choices=tuple(ALGORITHMS), help="algorithm (required unless --resume)")
    parser.add_argument("--world", help="world name or file (required unless --resume)")
    parser.add_argument(
        "--steps", type=positive_int, help="total env steps (required; with --resume: a new total)"
    )
    parser.add_argument("--seed", type=int, help="seed of env, agent, replay and random actions (default 0)")
    parser.add_argument("--out", help="run directory to create (required unless --resume)")
    add_device(parser, None)  # None: --resume / a rerun must not be given one
    parser.add_argument(
        "--num-envs",
        type=positive_int,
        help="parallel training envs (default: the preset's; step counts must be multiples of it)",
    )
    parser.add_argument(
        "--preset",
        choices=tuple(PRESETS),
        help="paper (default: SPEC settings, 100 px, kinematic dynamics), cpu (the recipe that learns on "
        "a 2-core CPU: 32 px, 16 envs, 3-step returns, one update per 16 env steps), cpu-layouts (sac "
        "only: cpu trained on random obstacle layouts, each env its own, with a cost near obstacles; "
        "480 000 steps fly pool4-test) or tiny (tests); see cuprl.train.config.PRESETS and "
        "docs/results.md",
    )
    add_set(
        parser,
        "env.task.progress_scale=1.0, env.camera.width_px=64, replay.alpha=0.6, schedule.update_ratio=0.25",
    )
    parser.add_argument(
        "--teacher",
        metavar="RUN",
        help="distil from the state agent of run directory RUN (a `cuprl train --algo sac` run) into the "
        "image --algo: DAgger's mixture acts, every update clones the teacher's actions (issue 15; "
        "teacher.* settings: checkpoint, mix_start, mix_steps, bc_steps); sets teacher.run",
    )
    parser.add_argument("--resume", metavar="DIR", help="continue the run in DIR from its checkpoint")
    add_threads(parser)
    parser.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")


def run(args: argparse.Namespace) -> int:
    """``cuprl train``: train (or resume) and print the last evaluation and the run directory."""
    from cuprl.train import make_config, train

    if args.resume is not None:
        given = [
            f"--{k.replace('_', '-')}"
            for k in ("algo", "world", "seed", "out", "device", "num_envs", "preset", "teacher")
            if getattr(args, k) is not None
        ]
        if given:
            raise ConfigError(
                f"--resume continues a run with its own config.json; drop {', '.join(given)} (only --steps "
                f"and --set of {', '.join(RESUME_SETTABLE)} may change)"
            )
        with torch_threads(args.threads):
            summary = train(
                None,
                args.resume,
                resume=True,
                steps=args.steps,
                progress=not args.no_progress,
                changes=list(args.set or []),
            )
    else:
        missing = [f"--{k}" for k in ("algo", "world", "steps", "out") if getattr(args, k) is None]
        if missing:
            raise ConfigError(f"train needs {', '.join(missing)} (or --resume DIR to continue a run)")
        overrides = list(args.set or [])
        if args.teacher is not None:  # absolute: config.json must name it from any working directory
            overrides.append(f"teacher.run={json.dumps(str(Path(args.teacher).resolve()))}")
        cfg = make_config(
            args.preset or "paper",
            overrides,
            algo=args.algo,
            world=args.world,
            steps=args.steps,
            seed=args.seed,
            device=args.device,
            num_envs=args.num_envs,
        )
        with torch_threads(args.threads):
            summary = train(cfg, args.out, progress=not args.no_progress)
    metrics = summary["metrics"]
    evals = ", ".join(f"{k} {metrics[k]:.3g}" for k in ("eval/return", "eval/success") if k in metrics)
    print(
        f"trained {summary['step']} steps ({summary['updates']} updates) in {summary['time_s']:.1f} s"
        + (f"; last {evals}" if evals else "")
    )
    print(f"run directory: {summary['out_dir']}")
    return 0
