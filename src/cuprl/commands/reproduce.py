"""``cuprl reproduce``: the paper's grid of algorithms x seeds, trained, tested and reported.

The grid itself is :mod:`cuprl.reproduce`.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from cuprl.argtypes import positive_int
from cuprl.commands.options import add_device, add_set
from cuprl.errors import ConfigError
from cuprl.evaluate.protocol import DEFAULT_EPISODES
from cuprl.reproduce.grid import (
    GRID_FILE,
    TABLE_ALGOS,
    TABLES,
    GridSpec,
    load_spec,
    normalize_sets,
)
from cuprl.train.config import PRESETS

HELP = "train and test every algorithm of paper Table 1 or 2 over seeds, then write the report (resumable)"
DESCRIPTION = (
    "The reproduction grid (SPEC §9): train every algorithm (--algos; default the paper tables' five) with "
    "seeds 0..K-1 on the table's training world (1: pool4, 2: maze) for --steps, test each run on the test "
    "world (pool4-test, maze-test) in air-water and water-air for --episodes, and write "
    "DIR/report/report.md. "
    "Layout: DIR/grid.json (the spec), DIR/runs/<algo>_seed<k>/ (run directory, log.txt, eval/), "
    "DIR/report/. Running it again resumes it: finished runs and evaluations are kept, killed runs resume "
    "from their checkpoint; `cuprl reproduce --out DIR` alone reruns the grid in DIR, and other options must "
    "match its grid.json (except --jobs, --ray, --threads). Locally each job is one subprocess, --jobs at "
    "once; --ray ADDRESS runs them as Ray tasks (pip install 'cuprl[ray]'; a cluster needs DIR on a "
    "shared filesystem). Exits 1 if any job failed, naming it, its exit status and its log."
)


def _algos(text: str) -> tuple[str, ...]:
    return tuple(a.strip() for a in text.split(",") if a.strip())


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """``cuprl reproduce``'s arguments (defaults None: a rerun takes the unset ones from grid.json)."""
    parser.add_argument("--table", type=int, choices=tuple(TABLES), help="1: pool4 -> pool4-test; 2: maze")
    parser.add_argument("--seeds", type=positive_int, help="K: seeds 0..K-1 per algorithm (default 1)")
    parser.add_argument(
        "--steps", type=positive_int, help="training steps per run (default: the paper's, 800000 / 1000000)"
    )
    parser.add_argument("--out", help="grid directory (created; an existing grid is resumed)")
    parser.add_argument("--jobs", type=positive_int, help="jobs at once (default: 1; with --ray: all)")
    parser.add_argument(
        "--ray", metavar="ADDRESS", help="run the jobs as Ray tasks: local (start one here), auto, ray://..."
    )
    parser.add_argument(
        "--threads", type=int, default=0, help="torch threads per job (default: cores / jobs; with --ray 1)"
    )
    parser.add_argument("--preset", choices=tuple(PRESETS), help="paper (default) or tiny")
    add_set(parser, "schedule.update_ratio=0.25")
    parser.add_argument(
        "--episodes", type=positive_int, help=f"test episodes per scenario (default {DEFAULT_EPISODES})"
    )
    parser.add_argument(
        "--eval-max-steps", type=positive_int, help="test timeout in steps (default: max_episode_steps)"
    )
    parser.add_argument("--algos", type=_algos, help=f"comma-separated (default {','.join(TABLE_ALGOS)})")
    add_device(parser, None)  # None: --resume / a rerun must not be given one
    parser.add_argument("--job", metavar="RUN", help=argparse.SUPPRESS)  # one job: the grid's subprocess


def run(args: argparse.Namespace) -> int:
    """``cuprl reproduce``: build the spec (from the options, or the grid.json in --out) and run the grid."""
    from cuprl.reproduce.jobs import execute_job, run_grid

    if args.job is not None:
        return execute_job(args.job, args.threads)
    if args.out is None:
        raise ConfigError("reproduce needs --out DIR (and --table 1|2 for a new grid)")
    out = Path(args.out)
    given = {
        "table": args.table,
        "seeds": args.seeds,
        "steps": args.steps,
        "algos": args.algos,
        "preset": args.preset,
        "sets": normalize_sets(args.set) if args.set else None,
        "episodes": args.episodes,
        "eval_max_steps": args.eval_max_steps,
        "device": args.device,
    }
    if args.table is None:
        if not (out / GRID_FILE).is_file():
            raise ConfigError(f"reproduce needs --table 1|2: {out} holds no grid to resume")
        base = dataclasses.asdict(load_spec(out))
    else:
        base = {"table": args.table, "seeds": 1, "steps": TABLES[args.table][2]}
    spec = GridSpec(**{**base, **{k: v for k, v in given.items() if v is not None}})
    return run_grid(spec, out, jobs=args.jobs, threads=args.threads, ray_address=args.ray)
