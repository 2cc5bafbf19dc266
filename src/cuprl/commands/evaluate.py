"""``cuprl evaluate``: a trained run's checkpoint in a world's fixed scenarios.

The evaluation itself is :func:`cuprl.evaluate.evaluate_run`.
"""

from __future__ import annotations

import argparse

from cuprl.argtypes import count, positive_int
from cuprl.commands.options import add_device, add_episodes, add_seed, add_threads, torch_threads
from cuprl.evaluate.protocol import DEFAULT_BATCH, DEFAULT_EPISODES
from cuprl.evaluate.video import VIDEO_FORMATS
from cuprl.sim.water import WATER_PRESETS
from cuprl.sim.world import SCENARIOS
from cuprl.train.rundir import CHECKPOINTS

HELP = "evaluate a trained run's checkpoint in a world's fixed scenarios (summary, CSV, trajectories)"
DESCRIPTION = (
    "Evaluate a trained run (SPEC §9): the deterministic policy of --run's checkpoint flies --episodes "
    "episodes of the fixed scenario, each from its own seed (start jitter +-0.1 m, +-5 deg; wind and "
    "current with hydrone dynamics), as batches of --batch-size envs. Writes summary.json (success, "
    "collision, timeout %, 95% Wilson interval of the success rate, final distance median/min/max, steps "
    "to goal), episodes.csv (outcome, steps, final distance, path length, medium crossings, return, seed) "
    "and trajectories.npz into --out (default RUN/eval/<world>_<scenario>/). RGB policies (cuprl, curl) "
    "run with depth rendering off. --randomize draws each episode's look (water preset and its "
    "coefficients, sun, ambient light, material tints and textures; SPEC §5.3 at its default ranges) from "
    "its seed, --no-randomize keeps the world's fixed looks (also for a run trained with randomized looks); "
    "--water evaluates under one water preset instead of the run's; summary.json records both "
    "(randomize, water). Both change the RGB image only: not for sac (no camera; nor --camera-noise) "
    "or depth-only policies. "
    "Default --world: the run's world's -test counterpart (pool4 -> "
    "pool4-test, maze -> maze-test), else the run's world; default --scenario: air-water, then water-air."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The ``cuprl evaluate`` arguments."""
    parser.add_argument("--run", required=True, help="run directory written by `cuprl train`")
    parser.add_argument("--world", help="world name or file (default: the run's world's -test world)")
    parser.add_argument("--scenario", choices=SCENARIOS, help="default: both, air-water then water-air")
    add_episodes(parser, DEFAULT_EPISODES)
    parser.add_argument(
        "--out", help="evaluation directory of one --scenario (default: RUN/eval/<world>_<scenario>/)"
    )
    add_device(parser)
    add_seed(parser, "episode i uses reset seed SEED + i (default 0)")
    parser.add_argument(
        "--batch-size",
        type=positive_int,
        default=DEFAULT_BATCH,
        help=f"envs stepping together (default {DEFAULT_BATCH})",
    )
    parser.add_argument(
        "--max-steps", type=positive_int, help="timeout in steps (default: the run's max_episode_steps)"
    )
    parser.add_argument(
        "--compile",
        action=argparse.BooleanOptionalAction,
        default=False,
        help="render under torch.compile: faster for long evaluations, slow to build (default: off)",
    )
    parser.add_argument(
        "--video", type=count, default=0, metavar="N", help="save the first N episodes to <out>/videos/"
    )
    parser.add_argument(
        "--video-format",
        choices=VIDEO_FORMATS,
        default="gif",
        help="gif (default, Pillow) or mp4 (needs pip install 'imageio[ffmpeg]')",
    )
    parser.add_argument(
        "--jitter-m", type=float, help="scenario start jitter, +- m in x, y, z (default: the run's, 0.1)"
    )
    parser.add_argument(
        "--jitter-yaw-deg", type=float, help="scenario start jitter in yaw, +- deg (default: the run's, 5)"
    )
    parser.add_argument(
        "--camera-noise",
        action="store_true",
        help="per-step camera noise (RGB Gaussian, depth noise growing with range), for image policies",
    )
    parser.add_argument(
        "--randomize",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="per-episode looks: water, sun, ambient light, material tints and textures (SPEC §5.3 default "
        "ranges, seeded by the episode), for RGB policies; no camera noise (add --camera-noise). "
        "--no-randomize: the fixed looks of the run's world and water, also for a run trained with "
        "randomized looks (default: the run's own setting)",
    )
    parser.add_argument(
        "--water",
        choices=tuple(WATER_PRESETS),
        help="water preset to evaluate under, instead of the run's (env.camera.water), for RGB policies; "
        "not with --randomize, which draws the water",
    )
    parser.add_argument(
        "--checkpoint",
        choices=tuple(CHECKPOINTS),
        default="last",
        help="the run's last checkpoint (default) or best.pt, its best evaluation during training",
    )
    add_threads(parser)


def run(args: argparse.Namespace) -> int:
    """``cuprl evaluate``: evaluate; print each scenario's summary and where it went as it finishes."""
    from cuprl.evaluate.run import evaluate_run

    with torch_threads(args.threads):
        evaluate_run(
            args.run,
            world=args.world,
            scenario=args.scenario,
            episodes=args.episodes,
            out=args.out,
            device=args.device,
            seed=args.seed,
            video=args.video,
            video_format=args.video_format,
            batch_size=args.batch_size,
            max_steps=args.max_steps,
            compile=args.compile,
            checkpoint=args.checkpoint,
            jitter_m=args.jitter_m,
            jitter_yaw_deg=args.jitter_yaw_deg,
            camera_noise=args.camera_noise,
            randomize=args.randomize,
            water=args.water,
            log=lambda text: print(text, flush=True),
        )
    return 0
