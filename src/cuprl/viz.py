"""Pictures for people: top-down maps, camera panels, episode frames and GIFs, world renders, contact sheets.

NumPy + Pillow only (plus the simulator's camera for :func:`render_world`, :func:`render_pose` and the
sheets :func:`world_sheet` / :func:`water_sheet`); nothing here is on the training hot path.

Top views map world (x, y) to pixels with +x to the right and +y up (see :func:`world_to_px`); the
square ``[-extent_m, extent_m]^2`` fills the image.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch
from PIL import Image, ImageDraw, ImageFont

from cuprl.errors import ConfigError
from cuprl.sim.geometry import SceneGeometry

START_COLOR = (40, 170, 60)
GOAL_COLOR = (220, 30, 30)
PATH_COLOR = (40, 80, 220)
TEXT_COLOR = (20, 20, 20)

WALL_COLOR = (70, 70, 80)
AIR_FREE_COLOR = (200, 225, 235)
WATER_FREE_COLOR = (150, 190, 225)
OBSTACLE_COLOR = (120, 110, 100)

EXTENT_M = 5.2
"""Half width of the square a top view shows, m: the arena (4.9 m) and its 0.2 m walls, with a margin."""


# ---------------------------------------------------------------------- top views
def top_view(
    geometry: SceneGeometry, size_px: int = 200, z_m: float = 1.0, extent_m: float = EXTENT_M
) -> Image.Image:
    """A top-down map of the arena: obstacles cut at height ``z_m`` in grey, walls dark.

    Free space inside the arena is pale blue in air (``z_m >= 0``) and a deeper blue under water.

    Returns:
        A (size_px, size_px) RGB image; world (x, y) maps to pixel column/row with +y up
        (see :func:`world_to_px`).
    """
    coords = (np.arange(size_px) + 0.5) / size_px * 2 * extent_m - extent_m
    xs, ys = np.meshgrid(coords, coords[::-1])
    pts = torch.tensor(np.stack([xs, ys, np.full_like(xs, z_m)], -1), dtype=torch.float32)
    obstacle = geometry.obstacle_sdf(pts).numpy() < 0
    inside = np.maximum(np.abs(xs), np.abs(ys)) < geometry.half_width_m
    img = np.zeros((size_px, size_px, 3), np.uint8)
    img[:] = WALL_COLOR
    img[inside] = WATER_FREE_COLOR if z_m < 0 else AIR_FREE_COLOR
    img[inside & obstacle] = OBSTACLE_COLOR
    return Image.fromarray(img)


def world_to_px(xy: np.ndarray, size_px: int = 200, extent_m: float = EXTENT_M) -> np.ndarray:
    """World (..., 2) m -> top-view pixel (..., 2) (column, row), continuous (pixel i spans [i, i+1))."""
    xy = np.asarray(xy, dtype=np.float64)
    col = (xy[..., 0] + extent_m) / (2 * extent_m) * size_px
    row = (extent_m - xy[..., 1]) / (2 * extent_m) * size_px
    return np.stack([col, row], -1)


def px_to_world(px: np.ndarray, size_px: int = 200, extent_m: float = EXTENT_M) -> np.ndarray:
    """Top-view pixel (..., 2) (column, row) -> world (..., 2) m; the inverse of :func:`world_to_px`."""
    px = np.asarray(px, dtype=np.float64)
    x = px[..., 0] / size_px * 2 * extent_m - extent_m
    y = extent_m - px[..., 1] / size_px * 2 * extent_m
    return np.stack([x, y], -1)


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


def draw_arrow(
    draw: ImageDraw.ImageDraw, xy, yaw: float, color, length_m: float = 0.8, size_px: int = 200
) -> None:
    """A heading arrow from ``xy`` (m) along ``yaw`` (rad), with a head of two short strokes."""
    draw_heading(draw, xy, yaw, color, length_m, size_px)
    tip = np.array([xy[0] + length_m * np.cos(yaw), xy[1] + length_m * np.sin(yaw)])
    head_m = 0.3 * length_m
    for side in (+1, -1):
        back = yaw + math.pi - side * 0.5
        end = tip + head_m * np.array([np.cos(back), np.sin(back)])
        a, b = world_to_px(tip, size_px), world_to_px(end, size_px)
        draw.line([tuple(a), tuple(b)], fill=color, width=2)


def draw_path(
    draw: ImageDraw.ImageDraw, xy: np.ndarray, color=PATH_COLOR, width: int = 2, size_px=200
) -> None:
    """A polyline through the world points ``xy`` (K, 2+) m; nothing for fewer than two points."""
    xy = np.asarray(xy, dtype=np.float64)
    if len(xy) < 2:
        return
    px = world_to_px(xy[:, :2], size_px)
    draw.line([tuple(p) for p in px], fill=color, width=width)


def scenario_map(world, size_px: int = 400, z_m: float = 1.0, geometry: SceneGeometry | None = None):
    """A top view of ``world`` cut at ``z_m`` with every scenario drawn.

    Each scenario: start as a green dot with a heading arrow, goal as a red dot, a dashed-looking thin
    line between them, and labels giving the scenario name and the start / goal heights.

    Args:
        world: a :class:`cuprl.sim.world.World`.
        geometry: its geometry, if already built.

    Returns:
        A (size_px, size_px + 24) RGB image (a title strip on top of the map).
    """
    geometry = geometry if geometry is not None else SceneGeometry.from_world(world)
    top = top_view(geometry, size_px, z_m)
    draw = ImageDraw.Draw(top)
    # Scenarios often share (x, y) and differ only in height, so their labels are stacked.
    for k, scen in enumerate(sorted(world.scenarios.values(), key=lambda s: s.name)):
        a = world_to_px(np.asarray(scen.start[:2]), size_px)
        b = world_to_px(np.asarray(scen.goal[:2]), size_px)
        draw.line([tuple(a), tuple(b)], fill=(90, 90, 90), width=1)
        draw_marker(draw, scen.start, START_COLOR, radius=5, size_px=size_px)
        draw_arrow(draw, scen.start, scen.start_yaw, START_COLOR, size_px=size_px)
        draw_marker(draw, scen.goal, GOAL_COLOR, radius=5, size_px=size_px)
        dy = 12 * k
        draw.text(_label_at(a, size_px, dy), f"{scen.name} start z={scen.start[2]:+.1f}", fill=TEXT_COLOR)
        draw.text(_label_at(b, size_px, dy), f"{scen.name} goal z={scen.goal[2]:+.1f}", fill=TEXT_COLOR)
    return with_caption(top, f"{world.name}: top view, obstacles cut at z = {z_m:+.2f} m")


def _label_at(px: np.ndarray, size_px: int, dy: int) -> tuple[float, float]:
    """Where a label near pixel ``px`` goes: right of it, or left when it would leave the image."""
    col, row = float(px[0]) + 8, float(px[1]) + 6 + dy
    if col > size_px - 150:
        col = float(px[0]) - 150
    if row > size_px - 14:
        row = float(px[1]) - 30 + dy
    return max(col, 2.0), max(row, 2.0)


# ---------------------------------------------------------------------- camera panels
def camera_panel(rgb, depth, scale: int = 3, caption: str | None = None) -> Image.Image:
    """One camera view: RGB beside depth, upscaled ``scale`` times (nearest), optional caption on top.

    Args:
        rgb: (3, H, W) or (H, W, 3) uint8 (tensor or array).
        depth: (H, W) uint8 encoded depth (255 = far or invalid); None (or empty, as a camera with
            ``render_depth=False`` gives) for the RGB view alone.
    """
    rgb = _np(rgb)
    if rgb.ndim == 3 and rgb.shape[0] == 3 and rgb.shape[-1] != 3:
        rgb = rgb.transpose(1, 2, 0)
    h, w = rgb.shape[:2]
    size = (w * scale, h * scale)
    cam = Image.fromarray(np.ascontiguousarray(rgb)).resize(size, Image.NEAREST)
    depth = None if depth is None else _np(depth)
    if depth is None or depth.size == 0:
        return with_caption(cam, caption) if caption else cam
    dep = Image.fromarray(np.repeat(depth[..., None], 3, -1)).resize(size, Image.NEAREST)
    gap = 4
    canvas = Image.new("RGB", (2 * size[0] + gap, size[1]), (255, 255, 255))
    canvas.paste(cam, (0, 0))
    canvas.paste(dep, (size[0] + gap, 0))
    return with_caption(canvas, caption) if caption else canvas


def with_caption(img: Image.Image, text: str, height_px: int = 24) -> Image.Image:
    """``img`` under a white strip holding ``text``."""
    canvas = Image.new("RGB", (img.width, img.height + height_px), (255, 255, 255))
    canvas.paste(img, (0, height_px))
    ImageDraw.Draw(canvas).text((4, 6), text, fill=TEXT_COLOR)
    return canvas


def _np(x) -> np.ndarray:
    return x.detach().cpu().numpy() if isinstance(x, torch.Tensor) else np.asarray(x)


# ---------------------------------------------------------------------- env frames and episodes
def env_frame(sim, state, result, index: int = 0, size_px: int = 200) -> np.ndarray:
    """Env ``index``'s RGB and depth views (upscaled) over a top view with vehicle and goal.

    Returns:
        (size_px * 2, size_px * 2, 3) uint8 array: top row RGB | depth (white when the camera renders
        no depth), bottom row the top view.
    """
    rgb = result.frames.rgb[index].permute(1, 2, 0).cpu().numpy()
    depth = result.frames.depth[index].cpu().numpy()
    cam = Image.fromarray(rgb).resize((size_px, size_px), Image.NEAREST)
    dep = (
        Image.fromarray(np.repeat(depth[..., None], 3, -1)).resize((size_px, size_px), Image.NEAREST)
        if depth.size
        else None
    )
    pos = state.body.pos[index].cpu().numpy()
    top = top_view(sim.geometry, size_px, z_m=float(pos[2]))
    draw = ImageDraw.Draw(top)
    draw_marker(draw, state.goal[index].cpu().numpy(), GOAL_COLOR, size_px=size_px)
    draw_marker(draw, pos, START_COLOR, size_px=size_px)
    draw_heading(draw, pos, float(state.body.yaw[index]), START_COLOR, size_px=size_px)
    canvas = Image.new("RGB", (2 * size_px, 2 * size_px), (255, 255, 255))
    canvas.paste(cam, (0, 0))
    if dep is not None:
        canvas.paste(dep, (size_px, 0))
    canvas.paste(top, (size_px // 2, size_px))
    return np.asarray(canvas)


def episode_frame(
    rgb,
    depth,
    background: Image.Image,
    path: np.ndarray,
    goal: Sequence[float],
    yaw: float,
    caption: str = "",
) -> Image.Image:
    """One GIF frame: camera RGB | depth | top view with the path so far, start, goal and heading.

    Args:
        rgb: (3, H, W) or (H, W, 3) uint8. depth: (H, W) uint8, or None for the RGB view alone.
        background: a :func:`top_view` of the world (its size sets the panel size).
        path: (K, 3) m positions so far, the first being the start, the last the vehicle now.
        goal: (3,) m. yaw: rad, the vehicle's heading now.
        caption: text for the strip on top.
    """
    size_px = background.width
    rgb = _np(rgb)
    height_px = rgb.shape[1] if rgb.shape[0] == 3 and rgb.shape[-1] != 3 else rgb.shape[0]
    scale = max(1, size_px // height_px)
    cam = camera_panel(rgb, depth, scale=scale)
    top = background.copy()
    draw = ImageDraw.Draw(top)
    path = np.asarray(path, dtype=np.float64)
    draw_path(draw, path, size_px=size_px)
    draw_marker(draw, path[0], START_COLOR, size_px=size_px)
    draw_marker(draw, goal, GOAL_COLOR, size_px=size_px)
    draw_marker(draw, path[-1], PATH_COLOR, radius=3, size_px=size_px)
    draw_heading(draw, path[-1], yaw, PATH_COLOR, size_px=size_px)
    gap = 4
    canvas = Image.new("RGB", (cam.width + gap + size_px, max(cam.height, size_px)), (255, 255, 255))
    canvas.paste(cam, (0, 0))
    canvas.paste(top, (cam.width + gap, 0))
    return with_caption(canvas, caption) if caption else canvas


def save_gif(frames: Sequence[Image.Image | np.ndarray], path: str | Path, duration_ms: int = 100) -> Path:
    """Write ``frames`` as an animated GIF that loops forever; returns the path.

    Raises:
        ValueError: if ``frames`` is empty.
    """
    if not frames:
        raise ConfigError("save_gif needs at least one frame")
    images = [f if isinstance(f, Image.Image) else Image.fromarray(np.asarray(f)) for f in frames]
    # One adaptive palette per frame keeps the water's blue-greens; GIF allows 256 colors a frame.
    images = [im.convert("RGB").quantize(colors=255, method=Image.Quantize.MEDIANCUT) for im in images]
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    images[0].save(path, save_all=True, append_images=images[1:], duration=duration_ms, loop=0, optimize=True)
    return path


# ---------------------------------------------------------------------- world renders
def _camera(world, image_size: int, water: str):
    """A CPU camera for ``world`` at ``image_size`` square pixels with the given water preset."""
    from cuprl.sim.camera import Camera, CameraConfig

    return Camera.for_world(world, CameraConfig(width_px=image_size, height_px=image_size, water=water))


def render_view(camera, pos: Sequence[float], yaw: float, pitch: float, goal: Sequence[float]):
    """One view (a batch of one) from ``pos`` (m), ``yaw``, ``pitch`` (rad), with the goal marker at ``goal``.

    Returns:
        :class:`cuprl.sim.camera.Frames` with N = 1.
    """
    return camera.render(
        torch.tensor([pos], dtype=torch.float32),
        torch.tensor([yaw], dtype=torch.float32),
        torch.tensor([goal], dtype=torch.float32),
        torch.tensor([pitch], dtype=torch.float32),
    )


def render_views(camera, views: Sequence[tuple]):
    """All ``views`` (tuples as :func:`standard_views` gives them) in one batched ``camera.render`` call.

    Returns:
        :class:`cuprl.sim.camera.Frames` with N = len(views), in the order of ``views``.
    """
    _, pos, yaw, pitch, goal = zip(*views)
    return camera.render(
        torch.tensor(pos, dtype=torch.float32),
        torch.tensor(yaw, dtype=torch.float32),
        torch.tensor(goal, dtype=torch.float32),
        torch.tensor(pitch, dtype=torch.float32),
    )


def standard_views(world) -> list[tuple[str, tuple[float, float, float], float, float, tuple]]:
    """The views :func:`render_world` draws: (name, position m, yaw rad, pitch rad, goal m).

    From the world's scenarios: the air-water start (in air), the water-air start (under water), and
    those starts moved to z = +0.15 looking down (pitch -0.6) and z = -0.15 looking up (pitch +0.6), so
    the surface is seen from both sides (Fresnel reflection above, Snell's window below).
    """
    aw, wa = world.scenario("air-water"), world.scenario("water-air")
    ax, ay, az = aw.start
    wx, wy, wz = wa.start
    return [
        ("air", (ax, ay, az), aw.start_yaw, 0.0, aw.goal),
        ("water", (wx, wy, wz), wa.start_yaw, 0.0, wa.goal),
        ("surface_above", (ax, ay, 0.15), aw.start_yaw, -0.6, aw.goal),
        ("surface_below", (wx, wy, -0.15), wa.start_yaw, 0.6, wa.goal),
    ]


def view_caption(world_name: str, name: str, pos, yaw: float, pitch: float) -> str:
    x, y, z = pos
    return (
        f"{world_name} {name}: pos ({x:.2f}, {y:.2f}, {z:+.2f}) m, yaw {yaw:.2f}, pitch {pitch:+.2f} rad"
        "   (left RGB, right depth)"
    )


def render_world(
    world, out_dir: str | Path, image_size: int = 100, water: str = "default", scale: int = 3
) -> list[Path]:
    """Write a world's standard camera views (:func:`standard_views`) and top-down maps as PNGs.

    Files: ``air.png``, ``water.png``, ``surface_above.png``, ``surface_below.png`` (RGB beside depth,
    upscaled ``scale``x nearest), ``topdown.png`` (scenarios over obstacles cut at z = 1.0 m) and
    ``topdown_water.png`` (cut at z = -0.5 m).

    Args:
        world: a :class:`cuprl.sim.world.World`.
        out_dir: created if missing.

    Returns:
        The paths written.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    camera = _camera(world, image_size, water)
    written = []
    for name, pos, yaw, pitch, goal in standard_views(world):
        frames = render_view(camera, pos, yaw, pitch, goal)
        panel = camera_panel(
            frames.rgb[0], frames.depth[0], scale, view_caption(world.name, name, pos, yaw, pitch)
        )
        written.append(_save_png(panel, out / f"{name}.png"))
    for fname, z in (("topdown.png", 1.0), ("topdown_water.png", -0.5)):
        written.append(_save_png(scenario_map(world, z_m=z, geometry=camera.geometry), out / fname))
    return written


def render_pose(
    world,
    pose: Sequence[float],
    out_file: str | Path,
    goal: Sequence[float] | None = None,
    image_size: int = 100,
    water: str = "default",
    scale: int = 3,
) -> Path:
    """Write the camera view (RGB beside depth) from ``pose`` = (x, y, z, yaw[, pitch]) (m, rad) as a PNG.

    Args:
        goal: where the goal marker is drawn; the world's air-water goal if None (hidden under the floor
            when the world has no scenarios).

    Returns:
        The path written.
    """
    x, y, z, yaw, *rest = pose
    pitch = rest[0] if rest else 0.0
    if goal is None:
        goal = world.scenarios["air-water"].goal if "air-water" in world.scenarios else (0.0, 0.0, -50.0)
    camera = _camera(world, image_size, water)
    frames = render_view(camera, (x, y, z), yaw, pitch, goal)
    caption = view_caption(world.name, "view", (x, y, z), yaw, pitch)
    return _save_png(camera_panel(frames.rgb[0], frames.depth[0], scale, caption), Path(out_file))


# ---------------------------------------------------------------------- contact sheets
SHEET_PAD_PX = 12
"""White space between cells and around the grid, px."""
SHEET_LABEL_W_PX = 110
"""Width of the row-label column, px (wider when a label needs it)."""
SHEET_HEADER_H_PX = 62
"""Height of the column-label strip (three lines), px."""
SHEET_TITLE_H_PX = 30
"""Height of the title strip on top, px."""

VIEW_TITLES = {
    "air": ("in air", "air-water start"),
    "water": ("under water", "water-air start"),
    "surface_above": ("just above the surface", "above the air-water start"),
    "surface_below": ("just below the surface", "below the water-air start"),
}
"""Column labels of the :func:`standard_views`: title, and where the camera is when rows differ in height."""

WATER_VIEWS = ("water", "surface_above", "surface_below")
"""The standard views in which the water preset changes the picture (the air view sees none)."""


def sheet_size(rows: int, cols: int, cell_px: tuple[int, int], label_w_px: int = SHEET_LABEL_W_PX):
    """(width, height) px of a contact sheet of ``rows`` x ``cols`` cells of ``cell_px`` = (w, h) each.

    Title strip, column-label strip, then the grid; a row-label column on the left; ``SHEET_PAD_PX``
    around every cell.
    """
    w, h = cell_px
    return (
        label_w_px + cols * w + (cols + 1) * SHEET_PAD_PX,
        SHEET_TITLE_H_PX + SHEET_HEADER_H_PX + rows * h + (rows + 1) * SHEET_PAD_PX,
    )


def world_sheet(worlds, image_size: int = 100, scale: int = 2, water: str = "default") -> Image.Image:
    """A contact sheet: every world in ``worlds`` (rows) in its four :func:`standard_views` (columns).

    Each cell is the camera's RGB beside its depth (:func:`camera_panel`: black near, white far or
    invalid), upscaled ``scale`` times; a world's views are rendered in one batched call.

    Args:
        worlds: :class:`cuprl.sim.world.World` objects, one row each, top to bottom.
        image_size: camera pixels, square.
        water: the water preset for every row.

    Returns:
        An RGB image of :func:`sheet_size` (len(worlds), 4, (2 * image_size * scale + 4, image_size * scale)).
    """
    worlds = list(worlds)
    if not worlds:
        raise ConfigError("world_sheet needs at least one world")
    cells, views = [], [standard_views(w) for w in worlds]
    for world, world_views in zip(worlds, views):
        camera = _camera(world, image_size, water)
        frames = render_views(camera, world_views)
        cells.append([camera_panel(frames.rgb[i], frames.depth[i], scale) for i in range(len(world_views))])
    title = (
        f"Standard views of {len(worlds)} world(s): each cell RGB | depth (black near, white at "
        f"{camera.cfg.depth_max_m:g} m or none); {image_size} px camera, water '{water}'"
    )
    return _grid(cells, [w.name for w in worlds], _view_labels(views), title)


def water_sheet(world, waters: Sequence[str], image_size: int = 100, scale: int = 2) -> Image.Image:
    """``world`` under every water preset in ``waters`` (rows) for the :data:`WATER_VIEWS` (columns).

    Cells are RGB only, upscaled ``scale`` times: the water preset changes the colours, and the depth
    images are in :func:`world_sheet`. Each preset's views are rendered in one batched call.

    Args:
        world: a :class:`cuprl.sim.world.World`.
        waters: preset names (:data:`cuprl.sim.water.WATER_PRESETS`), one row each, top to bottom.
        image_size: camera pixels, square.

    Returns:
        An RGB image of :func:`sheet_size` (len(waters), 3, (image_size * scale, image_size * scale)).
    """
    waters = list(waters)
    if not waters:
        raise ConfigError("water_sheet needs at least one water preset")
    views = [v for v in standard_views(world) if v[0] in WATER_VIEWS]
    size = (image_size * scale, image_size * scale)
    cells = []
    for water in waters:
        rgb = render_views(_camera(world, image_size, water), views).rgb.permute(0, 2, 3, 1).numpy()
        cells.append([Image.fromarray(np.ascontiguousarray(im)).resize(size, Image.NEAREST) for im in rgb])
    title = f"{world.name} under {len(waters)} water preset(s): RGB; {image_size} px camera"
    return _grid(cells, waters, _view_labels([views]), title)


def _view_labels(views_per_row: Sequence[Sequence[tuple]]) -> list[str]:
    """Three-line column labels: the view's title, its height (when all rows share it), its pitch.

    Short lines, so that they fit over a 200 px cell.
    """
    labels = []
    for column in zip(*views_per_row):
        name, pos, _, pitch, _ = column[0]
        title, start = VIEW_TITLES.get(name, (name, "varies"))
        where = f"z {pos[2]:+.2f} m" if len({round(v[1][2], 3) for v in column}) == 1 else start
        look = "level" if pitch == 0 else f"looking {'up' if pitch > 0 else 'down'} ({pitch:+.1f} rad)"
        labels.append(f"{title}\n{where}\n{look}")
    return labels


def _grid(cells: list[list[Image.Image]], row_labels, col_labels, title: str) -> Image.Image:
    """Paste equal-sized ``cells`` (rows of images) on white under a title and column labels."""
    w, h = cells[0][0].size
    small, large = _font(14), _font(17)
    probe = ImageDraw.Draw(Image.new("RGB", (1, 1)))
    label_w = max(
        SHEET_LABEL_W_PX, *(probe.textbbox((0, 0), t, font=large)[2] + 2 * SHEET_PAD_PX for t in row_labels)
    )
    canvas = Image.new("RGB", sheet_size(len(cells), len(cells[0]), (w, h), label_w), (255, 255, 255))
    draw = ImageDraw.Draw(canvas)
    draw.text((SHEET_PAD_PX, 6), title, fill=TEXT_COLOR, font=large)
    top = SHEET_TITLE_H_PX + SHEET_HEADER_H_PX
    for j, label in enumerate(col_labels):
        x = label_w + SHEET_PAD_PX + j * (w + SHEET_PAD_PX)
        for k, line in enumerate(label.split("\n")):
            line_w = probe.textbbox((0, 0), line, font=small)[2]
            # Centred over the cell, or left-aligned with it when the line is wider than the cell.
            draw.text(
                (x + max(0, (w - line_w) // 2), SHEET_TITLE_H_PX + 4 + 18 * k),
                line,
                fill=TEXT_COLOR,
                font=small,
            )
    for i, (label, row) in enumerate(zip(row_labels, cells)):
        y = top + SHEET_PAD_PX + i * (h + SHEET_PAD_PX)
        draw.text((SHEET_PAD_PX, y + h // 2 - 10), label, fill=TEXT_COLOR, font=large)
        for j, cell in enumerate(row):
            canvas.paste(cell, (label_w + SHEET_PAD_PX + j * (w + SHEET_PAD_PX), y))
    return canvas


def _font(size_px: int):
    """Pillow's built-in font at ``size_px`` (Pillow >= 10.1), else its fixed-size bitmap font."""
    try:
        return ImageFont.load_default(size=size_px)
    except TypeError:
        return ImageFont.load_default()


def save_png(img: Image.Image, path: str | Path) -> Path:
    """Write ``img`` as an optimized PNG, creating the parent directory; returns the path."""
    return _save_png(img, Path(path))


def _save_png(img: Image.Image, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    img.save(path, optimize=True)
    return path
