"""Stereo depth (SPEC §5.4): a textured wall at a known distance reads that distance, shipped worlds in
air read within 10% of the ray-cast depth, what SGBM cannot match is invalid, the pair's geometry, the
output contract, and config errors."""

from __future__ import annotations

import importlib.util
import math
import sys

import pytest
import torch

from cuprl.errors import ConfigError
from cuprl.sim.camera import Camera, CameraConfig, body_rays, rotate_rays
from cuprl.sim.stereo import StereoConfig, StereoDepth, required_disparities
from cuprl.sim.world import load_world

needs_cv2 = pytest.mark.skipif(
    importlib.util.find_spec("cv2") is None, reason="OpenCV missing: pip install 'cuprl[stereo]'"
)
CAMERA = CameraConfig()  # the paper's 100 x 100 px, 77 degrees
# The paper camera's middle rows: the same focal length, hence the same disparities, for a third of the
# rendering (a high-resolution view costs ~0.2 s on a 2-core CPU).
STRIP = CameraConfig(height_px=32)
FAR_GOAL = torch.tensor([0.0, 0.0, -50.0])  # a goal marker out of view
WALL_X_M = 2.0  # front face of the test wall
WALL_Z_M = 2.5  # camera height in front of the test wall: every ray meets the wall above the water


pytestmark = pytest.mark.usefixtures("one_torch_thread")


def poses(rows):
    """(pos (N, 3), yaw (N,), goal (N, 3), pitch (N,)) from rows of (x, y, z, yaw, pitch)."""
    t = torch.tensor(rows, dtype=torch.float32).reshape(-1, 5)
    return t[:, :3], t[:, 3], FAR_GOAL.expand(len(t), 3), t[:, 4]


def facing_wall(distances_m):
    """Level poses looking along +x at the test wall from each distance."""
    return poses([(WALL_X_M - d, 0.0, WALL_Z_M, 0.0, 0.0) for d in distances_m])


POLE = (
    f'[[obstacles]]\ntype = "box"\ncenter = [0.0, 0.2, {WALL_Z_M}]\n'
    'half_extents = [0.1, 0.15, 2.6]\nmaterial = "paint"\n'
)


@pytest.fixture(scope="module")
def wall_world(tmp_path_factory):
    """``wall_world(texture, pole)``: a fronto-parallel wall (a box) at x = 2 m painted with ``texture``,
    and with ``pole`` a 0.3 m wide box of the same paint in front of it, x in [-0.1, 0.1] m."""
    made = {}

    def make(texture: str, pole: bool = False):
        if (texture, pole) not in made:
            path = tmp_path_factory.mktemp("worlds") / f"wall-{texture}.toml"
            path.write_text(
                'name = "wall"\ndescription = "a textured wall"\nsource = "tests"\n'
                f"[materials.paint]\ncolor = [0.9, 0.8, 0.6]\ncolor2 = [0.2, 0.25, 0.3]\n"
                f'texture = "{texture}"\nscale_m = 0.3\n'
                f'[[obstacles]]\ntype = "box"\ncenter = [{WALL_X_M + 0.5}, 0.0, {WALL_Z_M}]\n'
                'half_extents = [0.5, 3.5, 2.6]\nmaterial = "paint"\n' + (POLE if pole else "")
            )
            made[texture, pole] = load_world(path)
        return made[texture, pole]

    return make


def accuracy(world_name: str, rows, cam: CameraConfig = STRIP) -> tuple[float, float]:
    """Median |stereo - true| / true depth over the scored pixels stereo marks valid, and that share.

    Scored pixels are those whose ray-cast depth (a plain :class:`Camera` with depth on, same pose) lies in
    0.5-5 m and whose straight-line hit is on the camera's side of the water surface: across the
    surface the pair sees refracted and reflected images, whose depth is not the straight-line one.
    """
    world = load_world(world_name)
    pos, yaw, goal, pitch = poses(rows)
    truth = Camera.for_world(world, cam).render(pos, yaw, goal, pitch).depth_m
    depth, valid = StereoDepth(world, cam).estimate(pos, yaw, goal, pitch)
    d = rotate_rays(body_rays(cam), yaw, pitch)  # 3 x (N, H*W) world directions
    along_axis = rotate_rays((torch.ones(1), torch.zeros(1), torch.zeros(1)), yaw, pitch)
    cos_axis = sum(d[i] * along_axis[i] for i in range(3)).reshape(truth.shape)
    z_hit = pos[:, 2, None, None] + truth * d[2].reshape(truth.shape) / cos_axis
    same_side = (z_hit > 0) == (pos[:, 2, None, None] > 0)
    scored = (truth >= 0.5) & (truth < cam.depth_max_m - 1e-3) & same_side
    assert scored.float().mean() > 0.3, "poses should see mostly scoreable pixels"
    error = ((depth - truth).abs() / truth)[scored & valid]
    return error.median().item(), (scored & valid).sum().item() / scored.sum().item()


# --------------------------------------------------------------------------------------- accuracy
@needs_cv2
def test_fronto_parallel_textured_wall_at_distance_d_reads_d(wall_world):
    distances = (0.6, 1.0, 2.0, 3.0)
    depth, valid = StereoDepth(wall_world("noise"), STRIP).estimate(*facing_wall(distances))
    for i, d in enumerate(distances):
        # Measured: 0.6% median error (SGBM's sub-pixel estimate locks towards whole pixels) and
        # >= 94% valid at 0.6-3 m.
        assert valid[i].float().mean() >= 0.9, d
        assert (depth[i][valid[i]] / d - 1.0).abs().median() <= 0.02, d


@needs_cv2
def test_depth_is_registered_to_the_center_camera_at_occlusion_edges(wall_world):
    # The pole at 0.9 m in front of the wall at 3 m: the left eye sees it 4 px (half its disparity)
    # further right than the RGB camera at the rig's center does.
    world = wall_world("noise", pole=True)
    pos, yaw, goal, pitch = poses([(-1.0, 0.0, WALL_Z_M, 0.0, 0.0), (-0.8, -0.3, WALL_Z_M, 0.2, 0.0)])
    truth = Camera.for_world(world, STRIP).render(pos, yaw, goal, pitch).depth_m
    depth, valid = StereoDepth(world, STRIP).estimate(pos, yaw, goal, pitch)
    gross = ((depth - truth).abs() / truth > 0.25)[valid]
    # Measured: 1.4% of the valid pixels; 4.3% if left in the left eye's pixels.
    assert gross.float().mean() <= 0.025


# (x, y, z, yaw, pitch): level and pitched views of the noise-textured pillars and the checker blocks
# above the water. Not "empty": above the water it shows only the walls' horizontal stripes, which
# give a horizontal matcher nothing to match along a row (the aperture problem).
AIR_POSES = {
    "pool4": [
        (0.0, 0.0, 1.5, math.pi / 4, 0.0),
        (3.5, -3.5, 1.0, 2.356, 0.0),
        (0.5, -0.5, 2.5, -0.785, -0.2),
    ],
    "maze": [(0.0, 0.0, 1.5, math.pi / 2, 0.0), (0.0, 0.0, 2.0, -math.pi / 2, 0.1)],
}
MIN_AIR_VALID = {"pool4": 0.7, "maze": 0.7}


@needs_cv2
@pytest.mark.parametrize("world_name", sorted(AIR_POSES))
def test_air_median_relative_error_is_within_10_percent_of_the_ray_cast_depth(world_name):
    error, valid = accuracy(world_name, AIR_POSES[world_name])
    print(f"\nstereo in air, {world_name}: median |rel. error| {error:.3f}, valid {valid:.2f}")
    assert error <= 0.10
    assert valid >= MIN_AIR_VALID[world_name]


WATER_POSES = {
    "pool4": [(0.0, 0.0, -0.6, math.pi / 4, 0.0), (3.5, -3.5, -0.5, 2.356, 0.0)],
    "maze": [(0.0, 0.0, -0.6, math.pi / 2, 0.0)],
    "empty": [(3.0, -3.0, -0.6, 2.356, -0.3)],  # the checker floor
}


@needs_cv2
@pytest.mark.parametrize("world_name", sorted(WATER_POSES))
def test_under_water_error_is_finite(world_name):
    # Reported, not pinned: the water's contrast loss is the optics' business (SPEC §5.1).
    error, valid = accuracy(world_name, WATER_POSES[world_name])
    print(f"\nstereo under water, {world_name}: median |rel. error| {error:.3f}, valid {valid:.2f}")
    assert math.isfinite(error) and valid > 0


# --------------------------------------------------------------------------------------- invalid
@needs_cv2
def test_textureless_wall_is_invalid_not_a_guess(wall_world):
    _, valid = StereoDepth(wall_world("none"), STRIP).estimate(*facing_wall([1.0, 2.0]))
    assert valid.float().mean() <= 0.01


@needs_cv2
def test_walls_nearer_than_depth_min_or_beyond_depth_max_are_mostly_invalid(wall_world):
    # 0.3 m needs 100 px of disparity (the search covers 80); 6.5 m lies beyond depth_max_m = 5 m.
    depth, valid = StereoDepth(wall_world("noise"), STRIP).estimate(*facing_wall([0.3, 6.5]))
    # Measured: 1% and 7% valid (the far wall's 4.6 px disparity spreads by a pixel or so).
    assert valid[0].float().mean() <= 0.05
    assert valid[1].float().mean() <= 0.15
    assert (depth[~valid] == STRIP.depth_max_m).all()
    assert ((depth[valid] >= STRIP.depth_min_m) & (depth[valid] <= STRIP.depth_max_m)).all()


# --------------------------------------------------------------------------------------- the pair
TINY = CameraConfig(width_px=16, height_px=12)


@needs_cv2
def test_left_eye_sits_half_a_baseline_along_body_plus_y_and_pitch_leaves_it_level():
    world = load_world("pool4")
    stereo = StereoDepth(world, TINY, StereoConfig(baseline_m=0.5))
    pos, yaw, goal, pitch = poses([(0.0, 0.0, 1.5, 0.7, 0.3), (1.0, -1.0, -0.5, -2.0, -0.4)])
    pair = stereo.render_pair(pos, yaw, goal, pitch)
    offset = 0.25 * torch.stack([-torch.sin(yaw), torch.cos(yaw), torch.zeros_like(yaw)], 1)
    for eye, sign in ((0, 1.0), (1, -1.0)):
        rgb = stereo.camera.render(pos + sign * offset, yaw, goal, pitch).rgb.float()
        gray = (0.299 * rgb[:, 0] + 0.587 * rgb[:, 1] + 0.114 * rgb[:, 2]).round()
        width = pair.shape[-1]
        torch.testing.assert_close(pair[eye].float(), gray[..., :width], atol=1.0, rtol=0.0)


def test_disparity_range_is_sized_to_reach_depth_min():
    # f = 50 / tan(38.5 deg) = 62.9 px; at 4x and 0.12 m the disparity at 0.4 m is 75.5 px.
    assert required_disparities(CAMERA, StereoConfig()) == 80
    assert required_disparities(CameraConfig(depth_min_m=0.2), StereoConfig()) == 160


# --------------------------------------------------------------------------------------- contract
@needs_cv2
@pytest.mark.parametrize(
    "device",
    ["cpu", pytest.param("cuda", marks=pytest.mark.skipif(not torch.cuda.is_available(), reason="no GPU"))],
)
def test_estimate_returns_float_metres_and_a_mask_of_the_camera_shape_on_the_input_device(device):
    stereo = StereoDepth(load_world("pool4"), TINY, device=device)
    pos, yaw, goal, pitch = (x.to(device) for x in poses([(0.0, 0.0, 1.5, 0.785, 0.0)] * 3))
    depth, valid = stereo.estimate(pos, yaw, goal, pitch)
    assert depth.shape == valid.shape == (3, TINY.height_px, TINY.width_px)
    assert depth.dtype == torch.float32 and valid.dtype == torch.bool
    assert depth.device.type == valid.device.type == device
    code = stereo.encode(depth, valid)
    assert code.dtype == torch.uint8 and code.shape == depth.shape
    assert (code[~valid] == 255).all()
    depth1, _ = stereo.estimate(pos[:1], yaw[:1], goal[:1])  # pitch None: level
    torch.testing.assert_close(depth1[0], depth[0])


# --------------------------------------------------------------------------------------- errors
@pytest.mark.parametrize(
    "kwargs, words",
    [
        ({"baseline_m": 0.0}, "baseline_m"),
        ({"upscale": 0}, "upscale"),
        ({"upscale": 2.0}, "upscale"),
        ({"num_disparities": 50}, "multiple of 16"),
        ({"block_size": 4}, "odd"),
        ({"p1_factor": 32, "p2_factor": 8}, "p1"),
        ({"uniqueness_ratio": -1}, "uniqueness_ratio"),
        ({"mode": "fast"}, "hh, sgbm"),
        ({"reduction": "max"}, "mean, median"),
        ({"min_valid_fraction": 0.0}, "min_valid_fraction"),
        ({"min_valid_fraction": 1.5}, "min_valid_fraction"),
    ],
)
def test_bad_stereo_config_values_raise_config_error_naming_them(kwargs, words):
    with pytest.raises(ConfigError, match=words):
        StereoConfig(**kwargs)


@needs_cv2
def test_a_disparity_range_short_of_depth_min_or_a_zero_depth_min_is_a_config_error():
    world = load_world("empty")
    with pytest.raises(ConfigError, match=">= 80"):
        StereoDepth(world, CAMERA, StereoConfig(num_disparities=64))
    with pytest.raises(ConfigError, match="depth_min_m > 0"):
        StereoDepth(world, CameraConfig(depth_min_m=0.0))


def test_missing_opencv_names_the_install_command(monkeypatch):
    monkeypatch.setitem(sys.modules, "cv2", None)  # makes `import cv2` raise ImportError
    with pytest.raises(ConfigError, match=r"pip install 'cuprl\[stereo\]'"):
        StereoDepth(load_world("empty"), CAMERA)
