"""The water surface and the medium in rendered images, against closed forms (SPEC §5.1-§5.3)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from cuprl.sim import optics
from cuprl.sim.camera import _LOOKS, Camera, CameraConfig, _Looks, _split, body_rays, rotate_rays
from cuprl.sim.randomization import RandomizationConfig
from cuprl.sim.shading import Lighting
from cuprl.sim.simulator import SimConfig, Simulator
from cuprl.sim.water import water_type
from cuprl.sim.world import load_world

HIDDEN_GOAL = (0.0, 0.0, -50.0)  # below the floor: the marker never shows

PLAIN_WORLD = """
name = "plain"
description = "untextured grey walls and floor"
source = "tests"
[arena]
half_width_m = {half_width}
[materials.wall]
color = [0.6, 0.6, 0.6]
[materials.floor]
color = [0.3, 0.3, 0.3]
"""


@pytest.fixture
def plain_world(tmp_path):
    def make(half_width: float = 4.9):
        path = tmp_path / f"plain_{half_width}.toml"
        path.write_text(PLAIN_WORLD.format(half_width=half_width))
        return load_world(str(path))

    return make


def render(camera: Camera, pos, yaw=0.0, pitch=0.0):
    n = len(pos)
    return camera.render(
        torch.tensor(pos, dtype=torch.float32),
        torch.full((n,), float(yaw)),
        torch.tensor([HIDDEN_GOAL] * n, dtype=torch.float32),
        torch.full((n,), float(pitch)),
    )


def srgb(linear: float) -> int:
    return round(min(max(linear, 1e-6), 1.0) ** (1.0 / 2.2) * 255.0)


def directions_from_below(theta_deg: np.ndarray):
    th = np.radians(theta_deg)
    d = tuple(torch.tensor(v, dtype=torch.float64) for v in (np.sin(th), np.zeros_like(th), np.cos(th)))
    return d, torch.ones(len(theta_deg), dtype=torch.bool)


# ---------------------------------------------------------------------- closed forms
def test_snells_window_edge_is_48_6_degrees_from_the_vertical():
    assert math.degrees(optics.critical_angle_rad()) == pytest.approx(48.6, abs=0.05)
    theta = np.linspace(0.0, 89.0, 891)
    d, from_water = directions_from_below(theta)
    _, total, _ = optics.refract_through_surface(d, from_water)
    edge = math.degrees(optics.critical_angle_rad())
    assert not total[torch.from_numpy(theta < edge - 1e-6)].any()
    assert total[torch.from_numpy(theta > edge + 1e-6)].all()


@settings(max_examples=60, deadline=None)
@given(theta=st.floats(0.0, 89.0), phi=st.floats(-math.pi, math.pi), from_water=st.booleans())
def test_refraction_obeys_snells_law(theta, phi, from_water):
    th = math.radians(theta)
    dz = math.cos(th) if from_water else -math.cos(th)
    d = tuple(
        torch.tensor([v], dtype=torch.float64)
        for v in (math.sin(th) * math.cos(phi), math.sin(th) * math.sin(phi), dz)
    )
    d_t, total, eta = optics.refract_through_surface(d, torch.tensor([from_water]))
    if bool(total):
        assert from_water and theta > math.degrees(optics.critical_angle_rad()) - 1e-9
        assert torch.allclose(torch.stack(d_t), torch.stack(optics.mirror(d)))
        return
    n_from, n_to = (optics.WATER_INDEX, 1.0) if from_water else (1.0, optics.WATER_INDEX)
    sin_in = math.sin(th)
    sin_out = math.hypot(float(d_t[0]), float(d_t[1]))
    assert n_from * sin_in == pytest.approx(n_to * sin_out, rel=1e-6, abs=1e-7)  # eta is float32
    assert float(sum(c * c for c in d_t)) == pytest.approx(1.0, abs=1e-6)
    assert (float(d_t[2]) > 0) == from_water  # keeps going the same way through the surface
    assert float(eta) == pytest.approx(n_from / n_to)


def test_fresnel_reflectance_is_0_02_straight_on_and_tends_to_1_at_grazing():
    cos = torch.linspace(0.0, 1.0, 101, dtype=torch.float64)
    r = optics.surface_reflectance(cos)
    assert float(r[-1]) == pytest.approx(0.02, abs=0.001)
    assert float(r[-1]) == pytest.approx(((1.333 - 1) / (1.333 + 1)) ** 2)
    assert float(r[0]) == pytest.approx(1.0)
    assert bool((r[:-1] >= r[1:]).all())  # more reflection the more grazing
    assert float(optics.surface_reflectance(torch.tensor([0.9]), torch.tensor([True]))) == 1.0


def test_sun_under_water_is_steeper_and_dimmer():
    sun = Lighting().sun_direction
    d_w, transmittance = optics.sun_below_surface(tuple(torch.tensor([v]) for v in sun))
    assert float(d_w[2]) > sun[2]
    sin_air, sin_water = math.hypot(sun[0], sun[1]), math.hypot(float(d_w[0]), float(d_w[1]))
    assert sin_air == pytest.approx(optics.WATER_INDEX * sin_water, rel=1e-6)
    assert 0.9 < float(transmittance) < 1.0


# ---------------------------------------------------------------------- rendered images
def test_sky_shows_from_below_only_inside_snells_window(plain_world):
    # Far walls, so that nearly every ray inside the window reaches the sky.
    world = plain_world(half_width=400.0)
    cfg = CameraConfig(width_px=121, height_px=121, hfov_deg=150.0)
    other_sky = dataclasses.replace(cfg.lighting, sky_zenith=(0.9, 0.2, 0.1), sky_horizon=(0.8, 0.1, 0.6))
    pose = [(0.0, 0.0, -0.6)]
    a = render(Camera.for_world(world, cfg), pose, pitch=math.pi / 2).rgb[0]
    b = render(
        Camera.for_world(world, dataclasses.replace(cfg, lighting=other_sky)), pose, pitch=math.pi / 2
    ).rgb[0]
    sees_sky = (a != b).any(0).flatten().numpy()
    off_axis = np.degrees(np.arccos(body_rays(cfg)[0].numpy()))  # angle from the optical axis = vertical
    assert sees_sky.sum() > 100
    assert off_axis[sees_sky].max() == pytest.approx(48.6, abs=1.0)
    assert not sees_sky[off_axis > 49.6].any()
    assert sees_sky[off_axis < 45.0].all()


def test_a_flat_grey_wall_under_water_has_the_formula_color(plain_world):
    world = plain_world()
    cfg = CameraConfig(width_px=11, height_px=11, water="coastal")
    frames = render(Camera.for_world(world, cfg), [(0.0, 0.0, -0.6)])  # facing the +x wall, 4.9 m away
    water, light = water_type("coastal"), cfg.lighting
    sun_w, transmittance = optics.sun_below_surface(tuple(torch.tensor([v]) for v in light.sun_direction))
    cos_sun = max(0.0, -float(sun_w[0]))  # the wall faces -x
    for c in range(3):
        dim = math.exp(-water.k_d[c] * 0.6)
        j = 0.6 * (light.ambient + light.sun_intensity * float(transmittance) * cos_sun) * dim
        r = 4.9
        i = j * math.exp(-water.beta_d[c] * r) + water.b_inf[c] * (1 - math.exp(-water.beta_b[c] * r))
        assert abs(int(frames.rgb[0, c, 5, 5]) - srgb(i)) <= 1, c
    assert float(frames.depth_m[0, 5, 5]) == pytest.approx(4.9, abs=1e-4)


def test_the_same_wall_in_air_is_lambert_lit_without_water(plain_world):
    world = plain_world()
    cfg = CameraConfig(width_px=11, height_px=11)
    frames = render(Camera.for_world(world, cfg), [(0.0, 0.0, 1.5)])
    light = cfg.lighting
    j = 0.6 * (light.ambient + light.sun_intensity * max(0.0, -light.sun_direction[0]))
    assert [int(v) for v in frames.rgb[0, :, 5, 5]] == [srgb(j)] * 3


def test_red_fades_faster_than_blue_with_distance_under_water(plain_world):
    world = plain_world()
    cfg = CameraConfig(width_px=11, height_px=11)
    frames = render(Camera.for_world(world, cfg), [(x, 0.0, -0.6) for x in (3.5, 1.0, -2.0)])
    red, blue = frames.rgb[:, 0, 5, 5].double(), frames.rgb[:, 2, 5, 5].double()
    ratio = red / blue
    assert bool((ratio[1:] < ratio[:-1]).all()), ratio


def test_rays_that_never_meet_the_surface_render_as_without_surface_optics():
    world = load_world("pool4")
    pose = [(3.6, -3.2, 2.0), (0.0, 3.0, 1.2)]
    with_optics = render(Camera.for_world(world, CameraConfig(width_px=24, height_px=24)), pose, pitch=0.7)
    without = render(
        Camera.for_world(world, CameraConfig(width_px=24, height_px=24, surface_optics=False)),
        pose,
        pitch=0.7,
    )
    assert torch.equal(with_optics.rgb, without.rgb)
    assert torch.equal(with_optics.depth, without.depth)


def test_depth_sees_the_surface_only_when_asked(plain_world):
    world = plain_world()
    pose = [(0.0, 0.0, 1.0)]
    plain = render(Camera.for_world(world, CameraConfig(width_px=11, height_px=11)), pose, pitch=-math.pi / 2)
    gazebo = render(
        Camera.for_world(world, CameraConfig(width_px=11, height_px=11, depth_sees_surface=True)),
        pose,
        pitch=-math.pi / 2,
    )
    assert float(plain.depth_m[0, 5, 5]) == pytest.approx(2.3, abs=1e-4)  # the floor at z = -1.3
    assert float(gazebo.depth_m[0, 5, 5]) == pytest.approx(1.0, abs=1e-4)  # the water plane
    assert torch.equal(plain.rgb, gazebo.rgb)


def linear_radiance(camera: Camera, pos, yaw, pitch, goal) -> tuple[torch.Tensor, ...]:
    """The renderer's radiance before gamma and quantization: the straight ray's, or where the ray
    crosses the surface, that of the two rays it splits into there."""
    looks = [getattr(camera.fixed_appearance(pos.shape[0]), name) for name in _LOOKS]
    o, d = _split(pos), rotate_rays(camera._rays, yaw, pitch)
    rays = camera._trace_impl(pos, yaw, pitch, goal, camera.geometry.local_origins(o))
    straight = camera._straight_radiance(
        o, d, rays, camera._surfaces_impl(pos, yaw, pitch, rays), _Looks(*looks)
    )
    split = camera._dense_split_radiance(pos, yaw, pitch, goal, *looks)
    crosses = optics.crosses_surface(o[2], d[2], rays[0])
    return tuple(torch.where(crosses, b, a) for a, b in zip(straight, split))


@pytest.mark.parametrize("world_name", ["pool4", "maze"])
def test_radiance_is_finite_and_bounded_for_random_poses_including_the_surface(world_name):
    world = load_world(world_name)
    camera = Camera.for_world(world, CameraConfig(width_px=20, height_px=20))
    g = torch.Generator().manual_seed(3)
    n = 48
    pos = torch.empty(n, 3)
    pos[:, :2] = torch.rand(n, 2, generator=g) * 9.6 - 4.8
    pos[:, 2] = torch.rand(n, generator=g) * 6.0 - 1.2
    pos[::4, 2] = 0.0  # exactly on the surface
    pos[1::8, 2] = -1e-7
    yaw = torch.rand(n, generator=g) * 2 * math.pi
    pitch = (torch.rand(n, generator=g) - 0.5) * math.pi
    pitch[::5] = math.pi / 2
    pitch[1::5] = -math.pi / 2
    pitch[2::5] = 0.0
    goal = pos + torch.tensor([0.5, 0.0, 0.0])
    for channel in linear_radiance(camera, pos, yaw, pitch, goal):
        assert torch.isfinite(channel).all()
        assert (channel >= 0).all() and (channel <= 3.0).all()
    frames = camera.render(pos, yaw, goal, pitch)
    assert frames.rgb.dtype == torch.uint8 and torch.isfinite(frames.depth_m).all()


# ---------------------------------------------------------------------- randomization in the simulator
def sim_with(randomization: RandomizationConfig) -> Simulator:
    cfg = SimConfig(
        world="pool4", camera=CameraConfig(width_px=16, height_px=16), randomization=randomization
    )
    return Simulator(cfg)


def test_randomized_episodes_are_reproducible_from_the_seed_and_differ_between_episodes():
    cfg = RandomizationConfig(enabled=True, camera_noise=True)
    seeds = torch.arange(4)
    a_state, a_obs = sim_with(cfg).init_state(seeds)
    b_state, b_obs = sim_with(cfg).init_state(seeds)
    assert torch.equal(a_obs.frames.rgb, b_obs.frames.rgb)
    assert torch.equal(a_obs.frames.depth, b_obs.frames.depth)
    assert torch.equal(a_state.appearance.beta_d, b_state.appearance.beta_d)
    assert not torch.equal(a_state.appearance.sun_dir[0], a_state.appearance.sun_dir[1])
    sim = sim_with(cfg)
    state, _ = sim.init_state(seeds)
    state2, _ = sim.reset(state, torch.ones(4, dtype=torch.bool))
    assert not torch.equal(state.appearance.tint, state2.appearance.tint)


def test_randomization_off_renders_the_configured_look():
    seeds = torch.arange(3)
    _, plain = sim_with(RandomizationConfig()).init_state(seeds)
    sim = sim_with(RandomizationConfig())
    state, _ = sim.init_state(seeds)
    body = state.body
    direct = sim.camera.render(body.pos, body.yaw, state.goal)
    assert torch.equal(plain.frames.rgb, direct.rgb)


def test_camera_noise_changes_the_frames_and_nothing_else():
    seeds = torch.arange(3)
    clean_state, clean = sim_with(RandomizationConfig()).init_state(seeds)
    noisy_state, noisy = sim_with(RandomizationConfig(camera_noise=True)).init_state(seeds)
    assert not torch.equal(clean.frames.rgb, noisy.frames.rgb)
    assert (clean.frames.rgb.int() - noisy.frames.rgb.int()).abs().float().mean() < 6.0
    assert torch.equal(clean_state.body.pos, noisy_state.body.pos)
    invalid = clean.frames.depth == 255
    assert torch.equal(noisy.frames.depth[invalid], clean.frames.depth[invalid])


def test_stereo_depth_source_replaces_the_depth_observation_and_keeps_the_rgb():
    pytest.importorskip("cv2")
    cam = CameraConfig(width_px=24, height_px=24)
    seeds = torch.arange(2)
    base = Simulator(SimConfig(world="pool4", camera=cam))
    stereo = Simulator(SimConfig(world="pool4", camera=cam, depth_source="stereo"))
    _, plain = base.init_state(seeds)
    _, est = stereo.init_state(seeds)
    assert torch.equal(plain.frames.rgb, est.frames.rgb)
    assert est.frames.depth.shape == plain.frames.depth.shape and est.frames.depth.dtype == torch.uint8
    assert not torch.equal(plain.frames.depth, est.frames.depth)
    both = (plain.frames.depth < 255) & (est.frames.depth < 255)
    rel = (est.frames.depth_m[both] / plain.frames.depth_m[both] - 1).abs()
    assert both.float().mean() > 0.3 and float(rel.median()) < 0.15


def test_an_unknown_depth_source_is_a_config_error():
    from cuprl.errors import ConfigError

    with pytest.raises(ConfigError, match="depth_source"):
        SimConfig(depth_source="lidar")
