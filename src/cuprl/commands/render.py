"""``cuprl render``: camera views, top-down maps or contact sheets of worlds as PNGs."""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence
from pathlib import Path

from cuprl.argtypes import int_in, positive_int
from cuprl.errors import ConfigError
from cuprl.sim.water import WATER_PRESETS

POSE_FORMAT = "X,Y,Z,YAW[,PITCH] (m, m, m, rad[, rad]; e.g. 3.6,-3.2,2.5,2.39 or 0,0,0.15,0,-0.6)"
RENDER_WORLD = "pool4"
"""``render``'s world when --world is not given."""
VIEW_SCALE, SHEET_SCALE = 3, 2
"""``render``'s default upscale: camera views, and contact sheets (many cells, so smaller)."""
SHEET_OUT = {"worlds": "out/render/sheet_worlds.png", "water": "out/render/sheet_water.png"}
"""``render --sheet``'s output file when --out is not given."""


def _parse_numbers(
    flag: str, text: str, names: Sequence[str], n_required: int, fmt: str
) -> tuple[float, ...]:
    """Comma-separated finite floats, ``n_required`` to ``len(names)`` of them; ConfigError otherwise."""
    parts = [p.strip() for p in text.split(",")]
    if not n_required <= len(parts) <= len(names):
        raise ConfigError(f"{flag} {text!r} has {len(parts)} value(s); expected {fmt}")
    values = []
    for name, part in zip(names, parts):
        try:
            value = float(part)
        except ValueError:
            raise ConfigError(f"{flag} {text!r}: {name}={part!r} is not a number; expected {fmt}") from None
        if not math.isfinite(value):
            raise ConfigError(f"{flag} {text!r}: {name}={part!r} must be finite; expected {fmt}")
        values.append(value)
    return tuple(values)


def parse_pose(text: str) -> tuple[float, ...]:
    """``"x,y,z,yaw[,pitch]"`` -> 4 or 5 floats (m, rad).

    Raises:
        ConfigError: naming the bad value and the expected format.
    """
    values = _parse_numbers("--pose", text, ("X", "Y", "Z", "YAW", "PITCH"), 4, POSE_FORMAT)
    if len(values) == 5 and not abs(values[4]) < math.pi / 2:
        raise ConfigError(f"--pose {text!r}: PITCH={values[4]} rad must lie in (-pi/2, pi/2)")
    return values


def check_pose_in_arena(world, pose: Sequence[float]) -> None:
    """Raise ConfigError unless the camera position is inside the arena and outside every obstacle."""
    import torch

    from cuprl.sim.geometry import SceneGeometry

    x, y, z = pose[:3]
    arena = world.arena
    half = arena.half_width_m
    if not (abs(x) < half and abs(y) < half and arena.floor_z_m < z < arena.wall_top_z_m):
        raise ConfigError(
            f"--pose position ({x}, {y}, {z}) m is outside the arena of world '{world.name}': "
            f"need |x|, |y| < {half} and {arena.floor_z_m} < z < {arena.wall_top_z_m}"
        )
    inside = float(SceneGeometry.from_world(world).obstacle_sdf(torch.tensor([[x, y, z]])).item())
    if inside < 0:
        raise ConfigError(f"--pose position ({x}, {y}, {z}) m is inside an obstacle of world '{world.name}'")


_image_size = int_in(8, 1024, "pixels")

HELP = "write camera views, top-down maps or contact sheets of worlds as PNGs"
DESCRIPTION = (
    "Without --pose or --sheet: write camera views (RGB beside depth, upscaled) from an "
    "air pose, a water pose, just above the surface looking down and just below it looking up (poses "
    "from the world's scenarios), plus topdown.png / topdown_water.png maps with both scenarios, into "
    "the directory --out. With --pose: write the one view from that pose to the PNG file --out. "
    "With --sheet worlds: one PNG with every shipped world (rows) in those four views (columns), "
    f"each RGB beside depth (default --out {SHEET_OUT['worlds']}). With --sheet water: one PNG with "
    f"--world (default {RENDER_WORLD}) under every water preset (rows) in the three views that see water "
    f"(columns), RGB only (default --out {SHEET_OUT['water']}). --sheet takes neither --pose nor "
    "--goal; --sheet worlds takes no --world, --sheet water no --water."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """``cuprl render``'s arguments."""
    parser.add_argument(
        "--world",
        help=f"shipped world name or world file (default: {RENDER_WORLD}); with --sheet water, the world "
        "shown; not with --sheet worlds",
    )
    parser.add_argument(
        "--out",
        help="output directory; the PNG file with --pose or --sheet (required, except with --sheet)",
    )
    parser.add_argument(
        "--sheet",
        choices=("worlds", "water"),
        help="write one contact sheet: every shipped world x the four views, or one world x every "
        "water preset",
    )
    parser.add_argument(
        "--pose",
        help=f"render one view from this camera pose: {POSE_FORMAT}; write --pose=-1,... when X is negative",
    )
    parser.add_argument(
        "--goal", help="with --pose: goal marker position X,Y,Z in m (default: air-water goal)"
    )
    parser.add_argument(
        "--image-size", type=_image_size, default=100, help="camera pixels, square (default 100)"
    )
    parser.add_argument(
        "--water",
        choices=sorted(WATER_PRESETS),
        help="water preset (default: default); not with --sheet water",
    )
    parser.add_argument(
        "--scale",
        type=positive_int,
        help=f"nearest-neighbour upscale (default {VIEW_SCALE}; {SHEET_SCALE} with --sheet)",
    )


def run(args: argparse.Namespace) -> int:
    from cuprl import viz
    from cuprl.sim.world import load_world

    if args.sheet is not None:
        return _render_sheet(args)
    if args.out is None:
        raise ConfigError(
            "render needs --out: the output directory, or with --pose the PNG file to write "
            "(--out is optional only with --sheet worlds|water)"
        )
    world = load_world(args.world or RENDER_WORLD)
    water = args.water or "default"
    scale = args.scale or VIEW_SCALE
    if args.pose is not None:
        pose = parse_pose(args.pose)
        check_pose_in_arena(world, pose)
        out = Path(args.out)
        if out.suffix.lower() != ".png":
            raise ConfigError(f"--out {str(out)!r}: with --pose, --out is the PNG file to write (name.png)")
        goal = _parse_numbers("--goal", args.goal, "XYZ", 3, "X,Y,Z in m") if args.goal else None
        print(viz.render_pose(world, pose, out, goal, args.image_size, water, scale))
        return 0
    if args.goal:
        raise ConfigError("--goal only applies with --pose (the standard views use the scenarios' goals)")
    for path in viz.render_world(world, args.out, args.image_size, water, scale):
        print(path)
    return 0


def _render_sheet(args: argparse.Namespace) -> int:
    """``render --sheet worlds|water``: one contact-sheet PNG (see :func:`cuprl.viz.world_sheet`)."""
    from cuprl import viz
    from cuprl.sim.world import list_worlds, load_world

    given = [flag for flag, value in (("--pose", args.pose), ("--goal", args.goal)) if value is not None]
    if given:
        raise ConfigError(
            f"{' and '.join(given)} cannot be combined with --sheet: a sheet shows the standard views of "
            "its worlds; drop --sheet to render one pose"
        )
    if args.sheet == "worlds" and args.world is not None:
        raise ConfigError(
            f"--world {args.world!r} cannot be combined with --sheet worlds, which shows every shipped "
            "world; use --sheet water --world W for one world under every water preset"
        )
    if args.sheet == "water" and args.water is not None:
        raise ConfigError(
            f"--water {args.water!r} cannot be combined with --sheet water, which shows every water "
            f"preset ({', '.join(WATER_PRESETS)})"
        )
    out = Path(args.out or SHEET_OUT[args.sheet])
    if out.suffix.lower() != ".png":
        raise ConfigError(f"--out {str(out)!r}: with --sheet, --out is the PNG file to write (name.png)")
    scale = args.scale or SHEET_SCALE
    if args.sheet == "worlds":
        worlds = [load_world(name) for name in list_worlds()]
        sheet = viz.world_sheet(worlds, args.image_size, scale, args.water or "default")
    else:
        world = load_world(args.world or RENDER_WORLD)
        sheet = viz.water_sheet(world, list(WATER_PRESETS), args.image_size, scale)
    print(viz.save_png(sheet, out))
    return 0
