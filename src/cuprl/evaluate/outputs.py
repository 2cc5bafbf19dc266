"""What an evaluation writes: ``summary.json``, ``episodes.csv`` and ``trajectories.npz`` (SPEC §9).

Layout of one evaluation directory (``RUN/eval/<world>_<scenario>/`` by default; ``cuprl report`` reads
exactly this)::

    summary.json       success / collision / timeout %, the 95% Wilson interval of the success rate,
                       final distance median / min / max, steps to goal, start, goal, timing
    episodes.csv       episode,outcome,steps,final_distance_m,path_length_m,crossings,return,seed,
                       start_x,start_y,start_z (one row per episode)
    trajectories.npz   positions (E, T+1, 3) float32 NaN-padded, lengths (E,) int64, starts (E, 3),
                       goal (3,), seeds (E,)
    videos/            episode_0000.gif ... with --video N

Every file is written to a temporary name and renamed; ``summary.json`` is written last, so a directory
with a summary holds a complete evaluation and a crash never leaves half a summary.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from cuprl.errors import ConfigError
from cuprl.evaluate.protocol import OUTCOMES
from cuprl.files import write_atomic

if TYPE_CHECKING:
    from cuprl.evaluate.episodes import EpisodeResults

SUMMARY_FILE, EPISODES_FILE, TRAJECTORIES_FILE, VIDEO_DIR = (
    "summary.json",
    "episodes.csv",
    "trajectories.npz",
    "videos",
)
CSV_COLUMNS = (
    "episode",
    "outcome",
    "steps",
    "final_distance_m",
    "path_length_m",
    "crossings",
    "return",
    "seed",
    "start_x",
    "start_y",
    "start_z",
)
Z_95 = 1.959963984540054
"""The standard normal's 97.5% quantile: two-sided 95% intervals."""


def wilson_interval(successes: int, n: int, z: float = Z_95) -> tuple[float, float]:
    """The Wilson score interval of a binomial proportion, in percent.

    Unlike the normal approximation it stays inside [0, 100] and is not empty at 0 or n successes
    (e.g. 1000 of 1000 gives [99.62, 100]).
    """
    if n < 1:
        raise ConfigError(f"wilson_interval needs n >= 1 trials, got {n}")
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return (100.0 * max(0.0, centre - half), 100.0 * min(1.0, centre + half))


def summarize(results: EpisodeResults, **meta: Any) -> dict[str, Any]:
    """The ``summary.json`` dict of ``results``; ``meta`` (run, algo, train_world, ...) is merged in.

    Keys: run, algo, train_world, world, scenario, episodes, seed, success_pct, collision_pct,
    timeout_pct, success_ci95_pct [lo, hi] (Wilson), final_distance_m {median, min, max}, steps_to_goal
    {median, mean, min, max} or None without a success, start, goal, max_steps, time_s, device; and
    counts {success, collision, timeout}, path_length_m and crossings {median, mean}, depth_rendered.
    """
    e = results.episodes
    counts = {name: results.count(name) for name in OUTCOMES}
    won = results.steps[results.outcome == "success"]
    dist = results.final_distance_m
    summary: dict[str, Any] = {
        "run": None,
        "algo": None,
        "train_world": None,
        "world": results.world,
        "scenario": results.scenario,
        "episodes": e,
        "seed": results.seed,
        "success_pct": 100.0 * counts["success"] / e,
        "collision_pct": 100.0 * counts["collision"] / e,
        "timeout_pct": 100.0 * counts["timeout"] / e,
        "success_ci95_pct": list(wilson_interval(counts["success"], e)),
        "final_distance_m": {
            "median": float(np.median(dist)),
            "min": float(dist.min()),
            "max": float(dist.max()),
        },
        "steps_to_goal": None
        if won.size == 0
        else {
            "median": float(np.median(won)),
            "mean": float(won.mean()),
            "min": int(won.min()),
            "max": int(won.max()),
        },
        "start": [float(v) for v in results.start],
        "goal": [float(v) for v in results.goal],
        "max_steps": results.max_steps,
        "time_s": results.time_s,
        "device": results.device,
        "counts": counts,
        "path_length_m": _stats(results.path_length_m),
        "crossings": _stats(results.crossings),
        "depth_rendered": results.depth_rendered,
        "policy": "deterministic",
    }
    summary.update(meta)
    return summary


def summary_text(summary: dict[str, Any]) -> str:
    """One line: who, where, success / collision / timeout %, the CI, the final distance, the time."""
    s, (lo, hi), dist = summary, summary["success_ci95_pct"], summary["final_distance_m"]
    who = s["algo"] or "policy"
    return (
        f"{who} on {s['world']} {s['scenario']}: success {s['success_pct']:.1f}% (95% CI {lo:.1f}-{hi:.1f}), "
        f"collision {s['collision_pct']:.1f}%, timeout {s['timeout_pct']:.1f}% of {s['episodes']} episodes; "
        f"final distance median {dist['median']:.2f} m (min {dist['min']:.2f}, max {dist['max']:.2f}); "
        f"{s['time_s']:.1f} s on {s['device']}"
    )


def _stats(x: np.ndarray) -> dict[str, float]:
    return {"median": float(np.median(x)), "mean": float(np.mean(x))}


def write_results(results: EpisodeResults, out_dir: str | os.PathLike, **meta: Any) -> dict[str, Any]:
    """Write the evaluation directory (module docstring) and return the summary.

    Args:
        results: from :func:`~cuprl.evaluate.episodes.evaluate`.
        out_dir: created if missing; files already there are replaced.
        meta: extra summary keys (see :func:`summarize`).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / SUMMARY_FILE).unlink(missing_ok=True)  # an old summary must not vouch for the new files
    write_atomic(out / EPISODES_FILE, _episodes_csv(results).encode())
    buf = io.BytesIO()
    np.savez_compressed(
        buf,
        positions=results.positions,
        lengths=results.lengths.astype(np.int64),
        starts=results.starts.astype(np.float32),
        goal=results.goal.astype(np.float64),
        seeds=results.seeds,
    )
    write_atomic(out / TRAJECTORIES_FILE, buf.getvalue())
    summary = summarize(results, **meta)
    write_atomic(out / SUMMARY_FILE, (json.dumps(summary, indent=2) + "\n").encode())
    return summary


def _episodes_csv(results: EpisodeResults) -> str:
    text = io.StringIO()
    writer = csv.writer(text, lineterminator="\n")
    writer.writerow(CSV_COLUMNS)
    path, crossings, starts = results.path_length_m, results.crossings, results.starts
    for i in range(results.episodes):
        # repr-exact floats, so the CSV and the summary agree to the last digit
        writer.writerow(
            [
                i,
                results.outcome[i],
                int(results.steps[i]),
                float(results.final_distance_m[i]),
                float(path[i]),
                int(crossings[i]),
                float(results.returns[i]),
                int(results.seeds[i]),
                *(float(v) for v in starts[i]),
            ]
        )
    return text.getvalue()
