"""``cuprl demo``: train a small CUPRL agent, test it beside a scripted pilot, write a report.

The demo itself is :func:`cuprl.demo.run_demo`.
"""

from __future__ import annotations

import argparse

from cuprl.argtypes import positive_int
from cuprl.commands.options import add_device, add_episodes, add_set, add_threads, torch_threads
from cuprl.demo import DEFAULT_EPISODES, DEFAULT_OUT, DEFAULT_STEPS, MANIFEST, PRESET, WORLD

HELP = "train a small CUPRL agent, test it beside a scripted pilot, write a report with GIFs"
DESCRIPTION = (
    f"The demo (about 2-5 minutes on a 2-core CPU): train cuprl with the {PRESET} preset on {WORLD} for "
    "--steps (a multiple of its 16 envs), "
    "evaluate it in both scenarios (--episodes each; a GIF of one episode per scenario, the camera beside "
    "a top view), evaluate the hand-written ScriptedPilot on the same episodes, and write "
    "OUT/report/report.md (summary, GIFs, the pilot beside the agent, world views, then `cuprl report`'s "
    "training curves, tables and trajectories). OUT/run is the run directory with its evaluations. A rerun "
    f"replaces what an earlier demo wrote in OUT (listed in OUT/{MANIFEST}) and touches nothing else."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """``cuprl demo``'s arguments."""
    parser.add_argument("--out", default=DEFAULT_OUT, help=f"output directory (default: {DEFAULT_OUT})")
    parser.add_argument(
        "--steps", type=positive_int, default=DEFAULT_STEPS, help=f"training steps (default {DEFAULT_STEPS})"
    )
    add_episodes(parser, DEFAULT_EPISODES)
    parser.add_argument(
        "--seed", type=int, default=0, help="training seed; test episode i: SEED + i (default 0)"
    )
    add_device(parser)
    add_set(parser, "agent.hidden_dim=64")
    # One thread: on the project's 2-core CPU with another process running, 400 tiny training steps took
    # 12 s on one thread and 291 s on two (measured); these batches are too small to be worth splitting.
    add_threads(parser, default=1)
    parser.add_argument("--no-progress", action="store_true", help="no training progress bar on stderr")


def run(args: argparse.Namespace) -> int:
    """``cuprl demo``: run it, print each stage, and last where the report is."""
    from cuprl.demo import run_demo

    with torch_threads(args.threads):
        done = run_demo(
            args.out,
            steps=args.steps,
            episodes=args.episodes,
            seed=args.seed,
            device=args.device,
            overrides=args.set,
            progress=not args.no_progress,
            log=lambda text: print(text, flush=True),
        )
    print(f"done in {done['total_s']:.0f} s; run directory: {done['run']}")
    print(f"report: {done['report']}")
    return 0
