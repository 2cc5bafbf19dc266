"""Pictures: top views agree with the geometry, pixel mapping round-trips, composites and GIFs are valid."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from PIL import Image, ImageDraw

from cuprl import viz
from cuprl.sim.camera import CameraConfig
from cuprl.sim.geometry import SceneGeometry
from cuprl.sim.simulator import SimConfig, Simulator
from cuprl.sim.world import load_world


@pytest.fixture(scope="module")
def pool4():
    world = load_world("pool4")
    return world, SceneGeometry.from_world(world)


def _pixel(img: Image.Image, xy, size_px: int) -> tuple[int, int, int]:
    col, row = viz.world_to_px(np.asarray(xy, dtype=float), size_px)
    return img.getpixel((int(col), int(row)))


def test_top_view_marks_obstacles_where_the_sdf_says(pool4):
    world, geometry = pool4
    size = 200
    img = viz.top_view(geometry, size, z_m=1.0)
    assert img.size == (size, size)
    for prim in world.obstacles:  # pool4's pillar centers
        assert _pixel(img, prim.center[:2], size) == viz.OBSTACLE_COLOR
    assert _pixel(img, (0.0, 0.0), size) == viz.AIR_FREE_COLOR  # arena center is free
    assert _pixel(img, (5.1, 5.1), size) == viz.WALL_COLOR  # outside the inner wall faces
    # Every pixel agrees with the signed distance at its center.
    px = np.stack(np.meshgrid(np.arange(size) + 0.5, np.arange(size) + 0.5), -1).reshape(-1, 2)
    xy = viz.px_to_world(px, size)
    pts = torch.tensor(np.concatenate([xy, np.ones((len(xy), 1))], 1), dtype=torch.float32)
    inside = (np.abs(xy) < geometry.half_width_m).all(1)
    expect = inside & (geometry.obstacle_sdf(pts).numpy() < 0)
    got = (np.asarray(img).reshape(-1, 3) == viz.OBSTACLE_COLOR).all(1)
    assert np.array_equal(got, expect)


def test_top_view_under_water_is_tinted(pool4):
    _, geometry = pool4
    img = viz.top_view(geometry, 100, z_m=-0.5)
    assert _pixel(img, (0.0, 0.0), 100) == viz.WATER_FREE_COLOR


def test_world_to_px_round_trip():
    rng = np.random.default_rng(0)
    xy = rng.uniform(-5.2, 5.2, size=(50, 2))
    for size in (64, 200, 401):
        np.testing.assert_allclose(viz.px_to_world(viz.world_to_px(xy, size), size), xy, atol=1e-9)
    assert np.allclose(viz.world_to_px(np.zeros(2), 200), [100, 100])
    # +x to the right, +y up.
    col, row = viz.world_to_px(np.array([1.0, 1.0]), 200)
    assert col > 100 and row < 100


def test_draw_path_and_markers_change_pixels(pool4):
    _, geometry = pool4
    img = viz.top_view(geometry, 200)
    draw = ImageDraw.Draw(img)
    viz.draw_path(draw, np.array([[-3.0, 0.0, 1.0], [3.0, 0.0, 1.0]]))
    viz.draw_marker(draw, (0.0, 3.0), viz.GOAL_COLOR)
    viz.draw_arrow(draw, (0.0, -3.0), 0.0, viz.START_COLOR)
    assert _pixel(img, (0.0, 0.0), 200) == viz.PATH_COLOR
    assert _pixel(img, (0.0, 3.0), 200) == viz.GOAL_COLOR
    assert _pixel(img, (0.3, -3.0), 200) == viz.START_COLOR


def test_scenario_map_draws_start_and_goal(pool4):
    world, _ = pool4
    img = viz.scenario_map(world, size_px=200)
    assert img.size == (200, 224)  # map under a 24 px caption
    scen = world.scenarios["air-water"]
    col, row = viz.world_to_px(np.asarray(scen.goal[:2]), 200)
    assert img.getpixel((int(col), int(row) + 24)) == viz.GOAL_COLOR
    col, row = viz.world_to_px(np.asarray(scen.start[:2]), 200)
    assert img.getpixel((int(col), int(row) + 24)) == viz.START_COLOR


def test_camera_panel_puts_rgb_beside_upscaled_depth():
    rgb = np.zeros((3, 8, 10), np.uint8)
    rgb[0] = 200
    depth = np.full((8, 10), 77, np.uint8)
    panel = viz.camera_panel(torch.from_numpy(rgb), depth, scale=3)
    assert panel.size == (2 * 30 + 4, 24)
    assert panel.getpixel((0, 0)) == (200, 0, 0)
    assert panel.getpixel((34 + 29, 23)) == (77, 77, 77)
    assert viz.camera_panel(rgb, depth, scale=2, caption="x").size == (44, 16 + 24)


def test_save_gif_writes_an_animated_looping_gif(tmp_path):
    frames = [np.full((20, 30, 3), v, np.uint8) for v in (0, 120, 240)]
    path = viz.save_gif(frames, tmp_path / "a" / "x.gif", duration_ms=50)
    with Image.open(path) as gif:
        assert gif.format == "GIF" and gif.n_frames == 3 and gif.info.get("loop") == 0
    with pytest.raises(ValueError):
        viz.save_gif([], tmp_path / "empty.gif")


def test_env_frame_keeps_its_signature():
    cfg = SimConfig(world="empty", camera=CameraConfig(width_px=16, height_px=16))
    sim = Simulator(cfg)
    state, result = sim.init_state(torch.tensor([0, 1]))
    frame = viz.env_frame(sim, state, result, index=1, size_px=64)
    assert frame.shape == (128, 128, 3) and frame.dtype == np.uint8


def test_episode_frame_layout(pool4):
    _, geometry = pool4
    bg = viz.top_view(geometry, 64)
    path = np.array([[3.0, -3.0, 1.0], [2.0, -2.5, 0.5]])
    img = viz.episode_frame(
        np.zeros((16, 16, 3), np.uint8),
        np.zeros((16, 16), np.uint8),
        bg,
        path,
        (-3.0, 3.0, -0.4),
        2.4,
        caption="step 1",
    )
    assert img.size == (2 * 64 + 4 + 4 + 64, 64 + 24)


# ---------------------------------------------------------------------- contact sheets
def _cell(sheet: Image.Image, row: int, col: int, cell_px: tuple[int, int]) -> Image.Image:
    """The cell at (row, col) of a sheet laid out as viz.sheet_size documents (default label width)."""
    w, h = cell_px
    pad = viz.SHEET_PAD_PX
    x = viz.SHEET_LABEL_W_PX + pad + col * (w + pad)
    y = viz.SHEET_TITLE_H_PX + viz.SHEET_HEADER_H_PX + pad + row * (h + pad)
    return sheet.crop((x, y, x + w, y + h))


def test_render_views_matches_one_view_at_a_time():
    world = load_world("pool4")
    camera = viz._camera(world, 16, "default")
    views = viz.standard_views(world)
    batch = viz.render_views(camera, views)
    assert batch.rgb.shape == (4, 3, 16, 16) and batch.depth.shape == (4, 16, 16)
    for i, (_, pos, yaw, pitch, goal) in enumerate(views):
        one = viz.render_view(camera, pos, yaw, pitch, goal)
        assert (batch.rgb[i].int() - one.rgb[0].int()).abs().max() <= 1
        assert (batch.depth[i].int() - one.depth[0].int()).abs().max() <= 1


def test_sheet_size_is_the_grid_plus_labels_and_padding():
    pad = viz.SHEET_PAD_PX
    w, h = viz.sheet_size(5, 4, (36, 16))
    assert w == viz.SHEET_LABEL_W_PX + 4 * 36 + 5 * pad
    assert h == viz.SHEET_TITLE_H_PX + viz.SHEET_HEADER_H_PX + 5 * 16 + 6 * pad


def test_world_sheet_has_a_cell_per_world_and_standard_view(tmp_path):
    worlds = [load_world("empty"), load_world("pool4")]
    cell = (2 * 16 + 4, 16)  # RGB | depth at scale 1, 4 px apart
    sheet = viz.world_sheet(worlds, image_size=16, scale=1)
    assert sheet.size == viz.sheet_size(2, 4, cell)
    # Row 1, column 3 is pool4 just below the surface, exactly the panel of that view.
    frames = viz.render_views(viz._camera(worlds[1], 16, "default"), viz.standard_views(worlds[1]))
    expect = viz.camera_panel(frames.rgb[3], frames.depth[3], scale=1)
    assert np.array_equal(np.asarray(_cell(sheet, 1, 3, cell)), np.asarray(expect))
    path = viz.save_png(sheet, tmp_path / "sheets" / "worlds.png")
    with Image.open(path) as img:
        assert img.format == "PNG" and img.size == sheet.size


def test_water_sheet_has_a_row_per_preset_and_the_views_that_see_water(tmp_path):
    world = load_world("pool4")
    sheet = viz.water_sheet(world, ["clear", "turbid"], image_size=16, scale=2)
    assert sheet.size == viz.sheet_size(2, len(viz.WATER_VIEWS), (32, 32))
    views = [v for v in viz.standard_views(world) if v[0] in viz.WATER_VIEWS]
    assert [v[0] for v in views] == ["water", "surface_above", "surface_below"]
    for row, water in enumerate(["clear", "turbid"]):
        rgb = viz.render_views(viz._camera(world, 16, water), views).rgb[0].permute(1, 2, 0).numpy()
        expect = np.repeat(np.repeat(rgb, 2, 0), 2, 1)  # nearest 2x upscale
        assert np.array_equal(np.asarray(_cell(sheet, row, 0, (32, 32))), expect)
    # The presets differ under water.
    assert not np.array_equal(
        np.asarray(_cell(sheet, 0, 0, (32, 32))), np.asarray(_cell(sheet, 1, 0, (32, 32)))
    )
    path = viz.save_png(sheet, tmp_path / "water.png")
    with Image.open(path) as img:
        assert img.format == "PNG" and img.size == sheet.size


def test_sheets_need_at_least_one_row():
    with pytest.raises(ValueError, match="at least one world"):
        viz.world_sheet([], image_size=16)
    with pytest.raises(ValueError, match="at least one water"):
        viz.water_sheet(load_world("empty"), [], image_size=16)
