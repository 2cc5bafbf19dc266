"""Pictures for people: top-down maps of a world and composite env frames (camera beside a top view).

NumPy + Pillow only; nothing here is on the training hot path.
"""

from __future__ import annotations

import numpy as np
import torch
from PIL import Image, ImageDraw

from cuprl.sim.geometry import SceneGeometry

START_COLOR = (40, 170, 60)
GOAL_COLOR = (220, 30, 30)
PATH_COLOR = (40, 80, 220)


def top_view(
    geometry: SceneGeometry, size_px: int = 200, z_m: float = 1.0, extent_m: float = 5.2
) -> Image.Image:
    """A top-down map of the arena: obstacles cut at height ``z_m`` in grey, walls dark, water blue-ish.

    Returns:
        An RGB image; world (x, y) maps to pixel column/row with +y up (see :func:`world_to_px`).
    """
    coords = (np.arange(size_px) + 0.5) / size_px * 2 * extent_m - extent_m
    xs, ys = np.meshgrid(coords, coords[::-1])
    pts = torch.tensor(np.stack([xs, ys, np.full_like(xs, z_m)], -1), dtype=torch.float32)
    obstacle = geometry.obstacle_sdf(pts).numpy() < 0
    inside = np.maximum(np.abs(xs), np.abs(ys)) < geometry.half_width_m
    img = np.zeros((size_px, size_px, 3), np.uint8)
    img[:] = (70, 70, 80)
    img[inside] = (200, 225, 235)
    img[inside & obstacle] = (120, 110, 100)
    return Image.fromarray(img)


def world_to_px(xy: np.ndarray, size_px: int = 200, extent_m: float = 5.2) -> np.ndarray:
    """World (..., 2) m -> top-view pixel (..., 2) (column, row)."""
    xy = np.asarray(xy, dtype=np.float64)
    col = (xy[..., 0] + extent_m) / (2 * extent_m) * size_px
    row = (extent_m - xy[..., 1]) / (2 * extent_m) * size_px
    return np.stack([col, row], -1)


def draw_marker(draw: ImageDraw.ImageDraw, xy, color, radius: int = 4, size_px: int = 200) -> None:
    """A filled dot at world position ``xy`` (m)."""
    c, r = world_to_px(np.asarray(xy[:2]), size_px)
    draw.ellipse([c - radius, r - radius, c + radius, r + radius], fill=color, outline=(0, 0, 0))


def draw_heading(
    draw: ImageDraw.ImageDraw, xy, yaw: float, color, length_m: float = 0.6, size_px: int = 200
) -> None:
    """A short line from ``xy`` along heading ``yaw`` (rad)."""
    end = (xy[0] + length_m * np.cos(yaw), xy[1] + length_m * np.sin(yaw))
    a, b = world_to_px(np.asarray(xy[:2]), size_px), world_to_px(np.asarray(end), size_px)
    draw.line([tuple(a), tuple(b)], fill=color, width=2)


def env_frame(sim, state, result, index: int = 0, size_px: int = 200) -> np.ndarray:
    """Env ``index``'s RGB and depth views (upscaled) over a top view with vehicle and goal.

    Returns:
        (size_px * 2, size_px * 2, 3) uint8 array: top row RGB | depth, bottom row the top view.
    """
    rgb = result.frames.rgb[index].permute(1, 2, 0).cpu().numpy()
    depth = result.frames.depth[index].cpu().numpy()
    cam = Image.fromarray(rgb).resize((size_px, size_px), Image.NEAREST)
    dep = Image.fromarray(np.repeat(depth[..., None], 3, -1)).resize((size_px, size_px), Image.NEAREST)
    pos = state.body.pos[index].cpu().numpy()
    top = top_view(sim.geometry, size_px, z_m=float(pos[2]))
    draw = ImageDraw.Draw(top)
    draw_marker(draw, state.goal[index].cpu().numpy(), GOAL_COLOR, size_px=size_px)
    draw_marker(draw, pos, START_COLOR, size_px=size_px)
    draw_heading(draw, pos, float(state.body.yaw[index]), START_COLOR, size_px=size_px)
    canvas = Image.new("RGB", (2 * size_px, 2 * size_px), (255, 255, 255))
    canvas.paste(cam, (0, 0))
    canvas.paste(dep, (size_px, 0))
    canvas.paste(top, (size_px // 2, size_px))
    return np.asarray(canvas)
