"""The ``cuprl evaluate`` and ``cuprl bench eval`` arguments and commands (registered by :mod:`cuprl.cli`)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from cuprl.argtypes import count, positive_int
from cuprl.evaluate.episodes import DEFAULT_BATCH, SCENARIOS
from cuprl.evaluate.run import DEFAULT_EPISODES
from cuprl.evaluate.video import VIDEO_FORMATS
from cuprl.train.rundir import CHECKPOINTS

HELP = "evaluate a trained run's checkpoint in a world's fixed scenarios (summary, CSV, trajectories)"
BENCH_HELP = "seconds for evaluation episodes of an untrained agent (paper or tiny preset)"
BENCH_DESCRIPTION = (
    "Time --episodes evaluation episodes (default 1000, pool4-test air-water) of a freshly initialised "
    "--algo agent at --preset's settings, as cuprl evaluate runs them (batches of --batch-size envs, depth "
    "off for RGB policies). Env construction is excluded. Reports the time, env steps, outcomes and other "
    "processes' CPU load; --json writes the result."
)
DESCRIPTION = (
    "Evaluate a trained run (SPEC §9): the deterministic policy of --run's checkpoint flies --episodes "
    "episodes of the fixed scenario, each from its own seed (start jitter +-0.1 m, +-5 deg; wind and "
    "current with hydrone dynamics), as batches of --batch-size envs. Writes summary.json (success, "
    "collision, timeout %, 95% Wilson interval of the success rate, final distance median/min/max, steps "
    "to goal), episodes.csv (outcome, steps, final distance, path length, medium crossings, return, seed) "
    "and trajectories.npz into --out (default RUN/eval/<world>_<scenario>/). RGB policies (cuprl, curl) "
    "run with depth rendering off. Default --world: the run's world's -test counterpart (pool4 -> "
    "pool4-test, maze -> maze-test), else the run's world; default --scenario: air-water, then water-air."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The ``cuprl evaluate`` arguments."""
    parser.add_argument("--run", required=True, help="run directory written by `cuprl train`")
    parser.add_argument("--world", help="world name or file (default: the run's world's -test world)")
    parser.add_argument("--scenario", choices=SCENARIOS, help="default: both, air-water then water-air")
    parser.add_argument(
        "--episodes",
        type=positive_int,
        default=DEFAULT_EPISODES,
        help=f"per scenario (default {DEFAULT_EPISODES})",
    )
    parser.add_argument(
        "--out", help="evaluation directory of one --scenario (default: RUN/eval/<world>_<scenario>/)"
    )
    parser.add_argument("--device", choices=("auto", "cpu", "cuda"), default="auto", help="default: auto")
    parser.add_argument("--seed", type=int, default=0, help="episode i uses reset seed SEED + i (default 0)")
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
        "--checkpoint",
        choices=tuple(CHECKPOINTS),
        default="last",
        help="the run's last checkpoint (default) or best.pt, its best evaluation during training",
    )
    parser.add_argument(
        "--threads", type=int, default=0, help="torch CPU threads (default 0: torch's default)"
    )
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """``cuprl evaluate``: evaluate; print each scenario's summary and where it went as it finishes."""
    from cuprl.cli import _torch_threads
    from cuprl.evaluate.run import evaluate_run

    with _torch_threads(args.threads):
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
            log=lambda text: print(text, flush=True),
        )
    return 0


def add_bench_arguments(parser: argparse.ArgumentParser) -> None:
    """The ``cuprl bench eval`` arguments."""
    from cuprl.agents.config import ALGORITHMS
    from cuprl.train import PRESETS

    parser.add_argument("--algo", choices=tuple(ALGORITHMS), default="cuprl", help="default: cuprl")
    parser.add_argument("--preset", choices=tuple(PRESETS), default="paper", help="default: paper")
    parser.add_argument("--episodes", type=positive_int, default=1000, help="default 1000")
    parser.add_argument("--world", default="pool4-test", help="default: pool4-test")
    parser.add_argument("--scenario", choices=SCENARIOS, default="air-water", help="default: air-water")
    parser.add_argument(
        "--batch-size", type=positive_int, default=DEFAULT_BATCH, help=f"default {DEFAULT_BATCH}"
    )
    parser.add_argument(
        "--max-steps", type=positive_int, help="timeout (default: the preset's max_episode_steps)"
    )
    parser.add_argument("--device", default="cpu", help="cpu, cuda or auto (default: cpu)")
    parser.add_argument(
        "--compile", action=argparse.BooleanOptionalAction, default=False, help="torch.compile the renderer"
    )
    parser.add_argument("--seed", type=int, default=0, help="agent init and episode seeds (default 0)")
    parser.add_argument(
        "--threads", type=int, default=0, help="torch CPU threads (default 0: torch's default)"
    )
    parser.add_argument("--json", help="write the result to this JSON file")
    parser.set_defaults(func=run_bench)


def run_bench(args: argparse.Namespace) -> int:
    """``cuprl bench eval``: time the episodes and print one line."""
    from cuprl.cli import _torch_threads
    from cuprl.evaluate.bench import bench_eval

    with _torch_threads(args.threads):
        r = bench_eval(
            algo=args.algo,
            preset=args.preset,
            episodes=args.episodes,
            world=args.world,
            scenario=args.scenario,
            batch_size=args.batch_size,
            device=args.device,
            seed=args.seed,
            max_steps=args.max_steps,
            compile=args.compile,
        )
    load = r["machine"]["other_cpu_load_cores"]
    print(
        f"eval {r['algo']} ({r['preset']}, {r['image_size']} px) on {r['world']} {r['scenario']}: "
        f"{r['episodes']} episodes in {r['time_s']:.1f} s ({r['env_steps']} env steps, "
        f"{r['env_steps_per_s']:.0f}/s; {r['counts']}), batch {r['batch_size']}, {r['device']}"
        f"{', compiled' if r['compile'] else ''}, "
        f"other load {'n/a' if load is None else f'{load:.1f}'} cores"
    )
    if args.json:
        out = Path(args.json)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(r, indent=2) + "\n")
        print(f"wrote {out}")
    return 0
