"""How narrow and how blocking the random training layouts are, beside pool4-test (docs/results.md).

For the dense layouts of the layout teachers (6 to 9 obstacles, 1.3 m least gap) it prints:
- each obstacle's free width to its nearest neighbour or wall (the exact SDF), its mean, and the share
  of obstacles whose nearest gap is under 1.8 m (pool4-test's are 1.5 and 1.7 m);
- for training-like start / goal pairs (clear by the collision radius, >= 1.5 m apart, drawn uniformly
  in the arena at one height), the share whose straight segment passes within the collision radius of
  an obstacle (blocked) and through one.

Usage: .venv/bin/python scripts/layout_stats.py [LAYOUTS]   (default 30 layouts of seed 0)
"""

import dataclasses
import sys

import numpy as np
import torch

from cuprl.sim.geometry import SceneGeometry
from cuprl.sim.layouts import LayoutConfig, random_layout, side_points
from cuprl.sim.world import load_world

RADIUS = 0.62  # the SPEC's collision radius


def nearest_gaps(world) -> list[float]:
    """Each obstacle's free width to its nearest other obstacle or wall: the least SDF of the others over
    points on its side."""
    gaps = []
    for k, ob in enumerate(world.obstacles):
        others = dataclasses.replace(world, obstacles=world.obstacles[:k] + world.obstacles[k + 1 :])
        geo = SceneGeometry.from_world(others)
        pts = torch.tensor(side_points(ob, 256), dtype=torch.float32)
        gaps.append(float(torch.minimum(geo.wall_sdf(pts), geo.obstacle_sdf(pts)).min()))
    return gaps


def blocked_shares(world, pairs: int, gen: torch.Generator) -> tuple[float, float]:
    geo = SceneGeometry.from_world(world)
    half = world.arena.half_width_m - RADIUS
    p = (torch.rand(pairs, 2, 3, generator=gen) * 2 - 1) * half
    p[..., 2] = 1.0
    ok = (geo.sdf(p.reshape(-1, 3)).reshape(pairs, 2) >= RADIUS).all(1)
    ok &= (p[:, 0] - p[:, 1]).norm(dim=-1) >= 1.5
    p = p[ok]
    t = torch.linspace(0, 1, 64)[None, :, None]
    seg = p[:, :1] * (1 - t) + p[:, 1:] * t
    d = geo.obstacle_sdf(seg.reshape(-1, 3)).reshape(len(p), -1).min(1).values
    return float((d < RADIUS).float().mean()), float((d < 0).float().mean())


def main() -> None:
    count = int(sys.argv[1]) if len(sys.argv) > 1 else 30
    base = load_world("pool4")
    cfg = LayoutConfig(enabled=True, base_fraction=0.0, obstacles=(6, 9))
    gen = torch.Generator().manual_seed(0)
    gaps, within, through = [], [], []
    for i in range(count):
        world = random_layout(base, cfg, 0, i)
        gaps.append(nearest_gaps(world))
        a, b = blocked_shares(world, 4000, gen)
        within.append(a)
        through.append(b)
    flat = np.concatenate(gaps)
    print(f"{count} dense layouts (6-9 obstacles, gap >= {cfg.gap_m} m), {len(flat)} obstacles:")
    share = 100 * (flat < 1.8).mean()
    print(f"  nearest gap per obstacle: mean {flat.mean():.2f} m, under 1.8 m for {share:.0f} %")
    print(
        f"  start-goal segments within {RADIUS} m of an obstacle: {100 * np.mean(within):.0f} %, "
        f"through one: {100 * np.mean(through):.0f} %"
    )


if __name__ == "__main__":
    main()
