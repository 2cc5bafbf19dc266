"""What the failed evaluation episodes of a run hit in their world (docs/results.md, "Three more teacher
recipes").

For each evaluation directory (``cuprl evaluate``'s ``<run>/eval/<world>_<scenario>``) it counts the
episodes by outcome; a collision is put on the obstacle (named by its type and centre) or wall within
0.64 m of the episode's last position, else on the floor or ceiling limit; a timeout on the obstacle
or wall nearest to where it ended.

Usage: .venv/bin/python scripts/pool4_test_failures.py EVAL_DIR [EVAL_DIR ...]
"""

import collections
import csv
import dataclasses
import json
import sys
from pathlib import Path

import numpy as np
import torch

from cuprl.sim.geometry import SceneGeometry
from cuprl.sim.task import TaskConfig
from cuprl.sim.world import load_world

NEAR_M = 0.64  # the collision radius (0.62 m) and the distance the last step may have covered past it


def surfaces(world) -> dict[str, SceneGeometry]:
    """One geometry per obstacle (named by type and centre), and the bare arena for the walls."""
    named = {"wall": SceneGeometry.from_world(dataclasses.replace(world, obstacles=()))}
    for ob in world.obstacles:
        x, y = ob.center[0], ob.center[1]
        named[f"{type(ob).__name__.lower()} ({x:g}, {y:g})"] = SceneGeometry.from_world(
            dataclasses.replace(world, obstacles=(ob,))
        )
    return named


def nearest(named: dict[str, SceneGeometry], p: np.ndarray) -> tuple[str, float]:
    point = torch.tensor(p, dtype=torch.float32)[None]
    dist = {
        name: float(g.wall_sdf(point)[0] if name == "wall" else g.obstacle_sdf(point)[0])
        for name, g in named.items()
    }
    name = min(dist, key=dist.get)
    return name, dist[name]


def classify(eval_dir: Path) -> collections.Counter:
    summary = json.loads((eval_dir / "summary.json").read_text())
    world = load_world(summary["world"])
    named = surfaces(world)
    limits = TaskConfig()
    traj = np.load(eval_dir / "trajectories.npz")
    outcomes = [row["outcome"] for row in csv.DictReader(open(eval_dir / "episodes.csv"))]
    counts: collections.Counter = collections.Counter()
    for positions, length, outcome in zip(traj["positions"], traj["lengths"], outcomes):
        last = positions[min(int(length), len(positions)) - 1]
        name, dist = nearest(named, last)
        if outcome == "collision":
            if dist < NEAR_M:
                counts[f"collision: {name}"] += 1
            else:
                counts[
                    "collision: floor" if last[2] < limits.floor_limit_z_m + 0.1 else "collision: ceiling"
                ] += 1
        elif outcome == "timeout":
            counts[f"timeout near {name}"] += 1
        else:
            counts[outcome] += 1
    return counts


if __name__ == "__main__":
    for arg in sys.argv[1:]:
        print(arg, dict(classify(Path(arg)).most_common()))
