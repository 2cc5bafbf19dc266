"""The RGB-D camera: pinhole rays, pose rotation, depth along the optical axis against planar closed
forms, the depth encoding (SPEC §4), the goal marker, the water's color shift, and config errors."""

from __future__ import annotations

import dataclasses
import math
from functools import cache

import numpy as np
import pytest
import torch

from cuprl.errors import ConfigError
from cuprl.sim.camera import Camera, CameraConfig, body_rays, encode_depth, rotate_rays
from cuprl.sim.geometry import SceneGeometry
from cuprl.sim.world import Sphere, list_worlds, load_world, rpy_to_matrix

SMALL = CameraConfig(width_px=32, height_px=32)
HALF_WIDTH_M = 4.9  # arena inner faces (SPEC §2)
FLOOR_Z_M = -1.3
FAR_GOAL = torch.tensor([[0.0, 0.0, -50.0]])  # a goal marker far out of view


@cache
def camera(name: str, cfg: CameraConfig = SMALL) -> Camera:
    return Camera.for_world(load_world(name), cfg)


def render(cam: Camera, pos, yaw, pitch=None, goal=None):
    pos = torch.as_tensor(pos, dtype=torch.float32).reshape(-1, 3)
    n = len(pos)
    yaw = torch.as_tensor(yaw, dtype=torch.float32).reshape(n)
    pitch = None if pitch is None else torch.as_tensor(pitch, dtype=torch.float32).reshape(n)
    goal = FAR_GOAL.expand(n, 3) if goal is None else torch.as_tensor(goal, dtype=torch.float32).reshape(n, 3)
    return cam.render(pos, yaw, goal, pitch)


def body_rays_np(cfg: CameraConfig) -> np.ndarray:
    """(H, W, 3) body-frame unit rays, float64."""
    return np.stack([c.double().numpy() for c in body_rays(cfg)], -1).reshape(cfg.height_px, cfg.width_px, 3)


# ---------------------------------------------------------------------- rays
@pytest.mark.parametrize(
    "cfg", [SMALL, CameraConfig(), CameraConfig(width_px=33, height_px=21, hfov_deg=60.0)]
)
def test_body_rays_are_unit_and_span_the_horizontal_field_of_view_between_pixel_edges(cfg):
    d = body_rays_np(cfg)
    np.testing.assert_allclose(np.linalg.norm(d, axis=-1), 1.0, atol=1e-6)
    # Reconstruct the focal length from the outermost column's centre ray (u = W/2 - 0.5 px from the
    # axis), then the angle between the outer pixel *edges* (u = +-W/2).
    u_outer = cfg.width_px / 2.0 - 0.5
    slope = d[:, 0, 1] / d[:, 0, 0]  # left column: +y
    focal = u_outer / slope
    np.testing.assert_allclose(focal, cfg.focal_px, rtol=1e-5)
    hfov = 2.0 * math.degrees(math.atan(cfg.width_px / 2.0 / focal[0]))
    assert hfov == pytest.approx(cfg.hfov_deg, abs=1e-3)


def test_default_camera_is_100_px_square_with_77_degree_hfov():
    cfg = CameraConfig()
    assert (cfg.width_px, cfg.height_px, cfg.hfov_deg) == (100, 100, 77.0)
    assert (cfg.depth_min_m, cfg.depth_max_m) == (0.4, 5.0)


def test_center_ray_looks_along_body_x_and_the_image_left_and_top_see_plus_y_and_up():
    odd = CameraConfig(width_px=33, height_px=33)
    d = body_rays_np(odd)
    np.testing.assert_allclose(d[16, 16], [1.0, 0.0, 0.0], atol=1e-7)
    even = body_rays_np(SMALL)
    mean = even[15:17, 15:17].mean(axis=(0, 1))
    np.testing.assert_allclose(mean / np.linalg.norm(mean), [1.0, 0.0, 0.0], atol=1e-7)
    assert np.all(even[:, :16, 1] > 0) and np.all(even[:, 16:, 1] < 0)  # columns left to right: +y to -y
    assert np.all(even[:16, :, 2] > 0) and np.all(even[16:, :, 2] < 0)  # rows top to bottom: up to down


def test_rotate_rays_yaw_quarter_turn_maps_forward_to_plus_y():
    x = (torch.ones(1), torch.zeros(1), torch.zeros(1))
    out = rotate_rays(x, torch.tensor([math.pi / 2]), torch.tensor([0.0]))
    np.testing.assert_allclose([float(c) for c in out], [0.0, 1.0, 0.0], atol=1e-7)


def test_rotate_rays_positive_pitch_tilts_forward_rays_up():
    x = (torch.ones(1), torch.zeros(1), torch.zeros(1))
    pitch = torch.tensor([0.3, -0.3])
    fx, fy, fz = rotate_rays(x, torch.zeros(2), pitch)
    np.testing.assert_allclose(fz[:, 0], torch.sin(pitch), atol=1e-7)
    np.testing.assert_allclose(fx[:, 0], torch.cos(pitch), atol=1e-7)
    np.testing.assert_allclose(fy[:, 0], 0.0, atol=1e-7)


def test_rotate_rays_is_pitch_about_body_y_then_yaw_about_z():
    # Oracle: R = Rz(yaw) Ry(-pitch) (right-handed; body y is left, so looking up is a negative turn).
    rng = np.random.default_rng(0)
    yaw, pitch = rng.uniform(-math.pi, math.pi, 5), rng.uniform(-1.4, 1.4, 5)
    rays = body_rays(SMALL)
    out = np.stack(
        [c.double().numpy() for c in rotate_rays(rays, torch.tensor(yaw), torch.tensor(pitch))], -1
    )
    body = np.stack([c.double().numpy() for c in rays], -1)
    for i in range(5):
        rot = rpy_to_matrix([0.0, -pitch[i], yaw[i]])
        np.testing.assert_allclose(out[i], body @ rot.T, atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(out, axis=-1), 1.0, atol=1e-6)


# ---------------------------------------------------------------------- depth
def planar_depth(cfg: CameraConfig, cam_x: float, cam_z: float) -> np.ndarray:
    """Depth along the optical axis seen from (cam_x, 0, cam_z), yaw 0, in the empty arena: the +x wall
    (x = 4.9) or the floor (z = -1.3), whichever the ray meets first; depth_max_m where out of range."""
    d = body_rays_np(cfg)
    t_wall = (HALF_WIDTH_M - cam_x) / d[..., 0]
    t_floor = np.where(d[..., 2] < 0, (FLOOR_Z_M - cam_z) / np.minimum(d[..., 2], -1e-300), np.inf)
    along = np.minimum(t_wall, t_floor) * d[..., 0]  # d[..., 0] = cos(angle to the axis)
    valid = (along >= cfg.depth_min_m) & (along <= cfg.depth_max_m)
    return np.where(valid, along, cfg.depth_max_m)


@pytest.mark.parametrize("cam_x", [0.0, -1.1, 2.0])
def test_depth_is_distance_along_the_optical_axis_to_the_wall_and_floor(cam_x):
    frames = render(camera("empty"), [cam_x, 0.0, 1.0], 0.0)
    expected = planar_depth(SMALL, cam_x, 1.0)
    np.testing.assert_allclose(frames.depth_m[0].numpy(), expected, atol=1e-4)
    # Every pixel that sees the planar wall reads the same depth: the wall's distance along the axis.
    wall = np.isclose(expected, HALF_WIDTH_M - cam_x, atol=1e-6)
    if HALF_WIDTH_M - cam_x <= SMALL.depth_max_m:
        assert wall.sum() > SMALL.width_px * 8
        np.testing.assert_allclose(frames.depth_m[0].numpy()[wall], HALF_WIDTH_M - cam_x, atol=1e-4)


def test_center_pixels_read_the_wall_distance():
    frames = render(camera("empty"), [0.0, 0.0, 1.0], 0.0)
    center = frames.depth_m[0, 15:17, 15:17]
    torch.testing.assert_close(center, torch.full_like(center, 4.9), atol=1e-4, rtol=0)
    assert torch.all(frames.depth[0, 15:17, 15:17] == round(255 * 4.9 / 5.0))


def test_wall_beyond_depth_max_is_invalid_255_and_holds_depth_max():
    frames = render(camera("empty"), [-1.1, 0.0, 1.0], 0.0)  # the +x wall 6.0 m ahead
    rows = slice(0, 20)  # the rows that see the wall, not the floor
    assert torch.all(frames.depth[0, rows] == 255)
    assert torch.all(frames.depth_m[0, rows] == SMALL.depth_max_m)


def test_odd_sized_image_center_column_and_row_see_the_wall():
    # Centre column and row rays have an exactly zero y (at yaw 0) or z component.
    cfg = CameraConfig(width_px=33, height_px=33)
    frames = render(camera("empty", cfg), [0.0, 0.0, 1.0], 0.0)
    expected = planar_depth(cfg, 0.0, 1.0)
    assert float(frames.depth_m[0, 16, 16]) == pytest.approx(4.9, abs=1e-4)
    np.testing.assert_allclose(frames.depth_m[0].numpy(), expected, atol=1e-4)


def test_encode_depth_is_round_255_d_over_5_and_invalid_saturates():
    d = torch.tensor([0.0, 0.013, 1.23, 3.3, 4.98, 5.0, 7.0, -1.0, 2.0, 0.5])
    valid = torch.tensor([True] * 8 + [False, False])
    code = encode_depth(d, valid, 5.0)
    assert code.dtype == torch.uint8
    expected = [round(255 * min(max(x, 0.0), 5.0) / 5.0) for x in d.tolist()[:8]] + [255, 255]
    assert code.tolist() == expected


def test_depth_image_is_the_encoding_of_the_float_depth():
    frames = render(camera("pool4"), [[0.0, 0.0, 1.0], [3.0, -3.0, -0.5]], [0.7, 2.4], [0.0, -0.4])
    code = torch.round(frames.depth_m.double() * 255.0 / 5.0)
    assert torch.all((code - frames.depth.double()).abs() <= 1)


# ---------------------------------------------------------------------- orientation in the image
def test_an_obstacle_up_and_to_the_left_appears_in_the_top_left_quadrant():
    world = dataclasses.replace(load_world("empty"), obstacles=(Sphere((3.0, 1.2, 2.2), 0.5),))
    cam = Camera.for_world(world, SMALL)

    def sphere_pixels(yaw: float):
        with_sphere = render(cam, [0.0, 0.0, 1.0], yaw).depth_m[0]
        without = render(camera("empty"), [0.0, 0.0, 1.0], yaw).depth_m[0]
        return torch.nonzero(with_sphere < without - 0.5, as_tuple=True)

    rows, cols = sphere_pixels(0.0)
    assert len(rows) > 10
    assert torch.all(rows < 16) and torch.all(cols < 16)
    # Turned 0.8 rad to the left (yaw > 0), the sphere (22 degrees left of +x) is now on the right.
    rows, cols = sphere_pixels(0.8)
    assert len(rows) > 10 and torch.all(rows < 16) and torch.all(cols >= 16)


# ---------------------------------------------------------------------- images
def random_free_poses(name: str, n: int, seed: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Poses inside the arena at least 0.3 m from every obstacle; some exactly on the surface z = 0,
    some at pitch +-1.2."""
    rng = np.random.default_rng(seed)
    scene = SceneGeometry.from_world(load_world(name))
    pos = torch.empty(0, 3)
    while len(pos) < n:
        cand = torch.as_tensor(
            rng.uniform([-4.5, -4.5, -1.1], [4.5, 4.5, 4.8], size=(4 * n, 3)), dtype=torch.float32
        )
        cand[::3, 2] = 0.0
        pos = torch.cat([pos, cand[scene.sdf(cand) > 0.3]])
    pos = pos[:n]
    yaw = torch.as_tensor(rng.uniform(-math.pi, math.pi, n), dtype=torch.float32)
    pitch = torch.as_tensor(rng.uniform(-1.2, 1.2, n), dtype=torch.float32)
    pitch[0::4], pitch[1::4] = 1.2, -1.2
    return pos, yaw, pitch


@pytest.mark.parametrize("name", ["pool4", "maze"])
def test_random_poses_render_finite_in_range_non_black_images(name):
    pos, yaw, pitch = random_free_poses(name, 24, seed=1)
    assert torch.any(pos[:, 2] == 0.0)
    frames = camera(name).render(pos, yaw, FAR_GOAL.expand(24, 3), pitch)
    assert frames.rgb.shape == (24, 3, 32, 32) and frames.rgb.dtype == torch.uint8
    assert frames.depth.shape == (24, 32, 32) and frames.depth.dtype == torch.uint8
    assert frames.depth_m.shape == (24, 32, 32) and frames.depth_m.dtype == torch.float32
    assert torch.isfinite(frames.depth_m).all()
    assert torch.all((frames.depth_m >= SMALL.depth_min_m) & (frames.depth_m <= SMALL.depth_max_m))
    assert torch.all(frames.rgb.flatten(1).float().mean(1) > 10.0)  # no black image


def test_render_is_deterministic():
    pos, yaw, pitch = random_free_poses("maze", 8, seed=2)
    goal = pos + torch.tensor([1.0, 0.0, 0.0])
    cam = camera("maze")
    a, b = cam.render(pos, yaw, goal, pitch), cam.render(pos, yaw, goal, pitch)
    assert torch.equal(a.rgb, b.rgb) and torch.equal(a.depth, b.depth) and torch.equal(a.depth_m, b.depth_m)


def test_goal_marker_one_metre_ahead_is_red_at_0_95_m():
    frames = render(camera("empty"), [0.0, 0.0, 1.0], 0.0, goal=[1.0, 0.0, 1.0])
    r, g, b = (frames.rgb[0, c, 15:17, 15:17].int() for c in range(3))
    assert torch.all(r > g + 60) and torch.all(r > b + 60)
    center = frames.depth_m[0, 15:17, 15:17]
    torch.testing.assert_close(center, torch.full_like(center, 0.95), atol=1e-4, rtol=0)
    # Out of the way, the same view has no marker.
    far = render(camera("empty"), [0.0, 0.0, 1.0], 0.0)
    assert torch.all(far.depth_m[0, 15:17, 15:17] > 4.0)


def test_under_water_red_fades_relative_to_blue():
    yaws = torch.linspace(-math.pi, math.pi, 8)
    n = len(yaws)
    cam = camera("pool4")

    def red_over_blue(z: float) -> torch.Tensor:
        pos = torch.tensor([0.0, 0.0, z]).expand(n, 3)
        rgb = cam.render(pos, yaws, FAR_GOAL.expand(n, 3)).rgb.float()
        return rgb[:, 0].mean((1, 2)) / rgb[:, 2].mean((1, 2))

    water, air = red_over_blue(-0.5), red_over_blue(1.0)
    assert torch.all(water < air)
    assert float(water.mean()) < 0.9 * float(air.mean())


@pytest.mark.parametrize("name", list_worlds())
def test_every_shipped_world_renders_plausible_views_from_its_scenario_starts(name):
    world = load_world(name)
    starts = [world.scenario(s) for s in ("air-water", "water-air")]
    pos = torch.tensor([s.start for s in starts], dtype=torch.float32)
    yaw = torch.tensor([s.start_yaw for s in starts], dtype=torch.float32)
    goal = torch.tensor([s.goal for s in starts], dtype=torch.float32)
    frames = camera(name).render(pos, yaw, goal)
    assert torch.isfinite(frames.depth_m).all()
    for i in range(len(starts)):
        assert frames.rgb[i].float().std() > 5.0


# ---------------------------------------------------------------------- configuration
@pytest.mark.parametrize(
    "bad",
    [
        {"width_px": 7},
        {"width_px": 2049},
        {"width_px": 32.0},
        {"height_px": 0},
        {"hfov_deg": 0.5},
        {"hfov_deg": 171.0},
        {"depth_min_m": -0.1},
        {"depth_min_m": 5.0, "depth_max_m": 5.0},
        {"depth_min_m": 2.0, "depth_max_m": 1.0},
        {"water": "murky"},
    ],
)
def test_camera_config_rejects_bad_values_with_config_error(bad):
    with pytest.raises(ConfigError):
        CameraConfig(**bad)


def test_camera_needs_one_material_per_surface():
    world = load_world("pool4")
    with pytest.raises(ValueError, match="materials"):
        Camera(SceneGeometry.from_world(world), (), SMALL)


# ---------------------------------------------------------------------- devices
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_cuda_render_matches_cpu_render():
    world = load_world("maze")
    pos, yaw, pitch = random_free_poses("maze", 16, seed=3)
    goal = pos + torch.tensor([1.0, 0.2, 0.0])
    cpu = Camera.for_world(world, SMALL).render(pos, yaw, goal, pitch)
    gpu = Camera.for_world(world, SMALL, device="cuda").render(
        pos.cuda(), yaw.cuda(), goal.cuda(), pitch.cuda()
    )
    # Rounding differs (fused multiply-adds), so a silhouette pixel may flip surface; nearly all agree.
    depth_close = (gpu.depth_m.cpu() - cpu.depth_m).abs() <= 1e-3
    rgb_close = (gpu.rgb.cpu().int() - cpu.rgb.int()).abs() <= 2
    assert depth_close.float().mean() > 0.995
    assert rgb_close.float().mean() > 0.995


# ---------------------------------------------------------------------- surface optics on the crossing pixels
@pytest.mark.parametrize("name", ["pool4", "maze"])
@pytest.mark.parametrize("depth_sees_surface", [False, True])
def test_gathered_surface_optics_render_the_dense_reference_images(name, depth_sees_surface):
    # The renderer re-shades only the pixels whose ray meets the surface; Camera._render_dense computes
    # the reflected and refracted paths of every pixel and must give the same images.
    from cuprl.sim import rng
    from cuprl.sim.camera import _LOOKS
    from cuprl.sim.randomization import RandomizationConfig, sample_appearance

    cfg = dataclasses.replace(SMALL, depth_sees_surface=depth_sees_surface, chunk_envs=16)
    cam = Camera.for_world(load_world(name), cfg)
    pos, yaw, pitch = random_free_poses(name, 40, seed=4)
    pitch[2::8], pitch[3::8] = math.pi / 2, -math.pi / 2  # straight up and down, some of them at z = 0
    pos[4::8, 2] = -0.6  # under water
    goal = pos + torch.tensor([1.0, 0.3, -0.2])
    looks = sample_appearance(
        RandomizationConfig(enabled=True),
        cam.water,
        cfg.lighting,
        cam.num_materials,
        rng.derive_key(torch.arange(40), 0, rng.RANDOMIZATION),
    )
    frames = cam.render(pos, yaw, goal, pitch, looks)
    dense = [
        cam._render_dense(*part)
        for part in zip(*(x.split(16) for x in (pos, yaw, pitch, goal, *(getattr(looks, k) for k in _LOOKS))))
    ]
    rgb, depth, depth_m = (torch.cat(images) for images in zip(*dense))
    assert torch.equal(frames.depth, depth) and torch.equal(frames.depth_m, depth_m)
    diff = (frames.rgb.int() - rgb.int()).abs()
    assert diff.max() <= 1 and (diff > 0).float().mean() < 1e-3
    # The poses exercise both kinds of pixel: those the surface optics change and those they leave.
    straight = Camera.for_world(load_world(name), dataclasses.replace(cfg, surface_optics=False))
    changed = (straight.render(pos, yaw, goal, pitch, looks).rgb != frames.rgb).any(1).float().mean()
    assert 0.1 < changed < 0.9
