"""The 20-beam range sensor and the state-only observation of the ``sac`` baseline.

The sensor against closed forms (walls of the empty arena for every beam, a cylinder, a rotated box,
clipping, the beam order; tilted rows of beams against walls, floor, sky and overhead obstacles),
batched against single rows; the simulator and env with the sensor on and the
camera off (the env checker, the spaces, conflicting options); the replay storing ``ranges`` against the
env's own observations; and ``sac`` updates on batches from that replay.
"""

from __future__ import annotations

import dataclasses
import math
import warnings

import numpy as np
import pytest
import torch
from gymnasium import spaces
from gymnasium.utils.env_checker import check_env
from hypothesis import given, settings
from hypothesis import strategies as st

from cuprl.agents import Agent, algorithm_config
from cuprl.envs.huauv_nav import HUAUVNavVectorEnv
from cuprl.errors import ConfigError
from cuprl.replay import ReplayBuffer, ReplayConfig, bytes_needed
from cuprl.sim.geometry import SceneGeometry
from cuprl.sim.range_sensor import RangeSensor, RangeSensorConfig
from cuprl.sim.simulator import SimConfig
from cuprl.sim.world import Box, Cylinder, load_world

pytestmark = pytest.mark.usefixtures("one_torch_thread")

HALF_WIDTH = 4.9  # the empty arena's inner wall faces (worlds/empty.toml)
STATE_ONLY = {"range_sensor": True, "camera": False}
NO_FRAMES = ReplayConfig(capacity=64, prioritized=False, store_rgb=False, store_depth=False)


def sensor(world: str = "empty", *obstacles, **cfg) -> RangeSensor:
    w = load_world(world)
    if obstacles:
        w = dataclasses.replace(w, obstacles=tuple(obstacles))
    return RangeSensor(SceneGeometry.from_world(w), RangeSensorConfig(**cfg))


def read(s: RangeSensor, x: float, y: float, z: float, yaw: float) -> np.ndarray:
    return s.read(torch.tensor([[x, y, z]]), torch.tensor([yaw]))[0].numpy()


def wall_distance(x: float, y: float, heading: float) -> float:
    """Distance from (x, y) inside the square arena to its wall along ``heading`` (the oracle)."""
    c, s = math.cos(heading), math.sin(heading)
    exits = [(HALF_WIDTH * math.copysign(1.0, d) - p) / d for p, d in ((x, c), (y, s)) if abs(d) > 1e-12]
    return min(exits)


# ---------------------------------------------------------------------- configuration and beam angles
def test_default_config_is_the_ref_code_laser():
    cfg = RangeSensorConfig()
    assert (cfg.beams, cfg.fov_deg, cfg.min_m, cfg.max_m, cfg.enabled) == (20, 270.0, 0.5, 10.0, False)
    assert cfg.elevations_deg == (0.0,) and cfg.readings == 20


def test_beams_span_the_fov_from_right_to_left_centred_on_the_heading():
    angles = np.degrees(RangeSensorConfig().beam_angles_rad())
    np.testing.assert_allclose(angles, -135.0 + np.arange(20) * 270.0 / 19, atol=1e-9)
    np.testing.assert_allclose(angles, -angles[::-1], atol=1e-9)  # symmetric about the heading
    assert RangeSensorConfig(beams=1).beam_angles_rad() == (0.0,)
    np.testing.assert_allclose(
        RangeSensorConfig(beams=3, fov_deg=90).beam_angles_rad(), [-math.pi / 4, 0, math.pi / 4]
    )


@pytest.mark.parametrize(
    "changes, match",
    [
        ({"beams": 0}, "beams"),
        ({"beams": 2.0}, "beams"),
        ({"fov_deg": 400}, "fov_deg"),
        ({"min_m": 3.0, "max_m": 2.0}, "min_m"),
        ({"max_m": float("inf")}, "max_m"),
        ({"enabled": 1}, "enabled"),
        ({"elevations_deg": ()}, "elevations_deg"),
        ({"elevations_deg": (0.0, 95.0)}, "elevations_deg"),
        ({"elevations_deg": ("up",)}, "elevations_deg"),
        ({"elevations_deg": 10.0}, "elevations_deg"),
        ({"rays_per_beam": 0}, "rays_per_beam"),
        ({"rays_per_beam": True}, "rays_per_beam"),
    ],
)
def test_bad_sensor_settings_are_config_errors(changes, match):
    with pytest.raises(ConfigError, match=match):
        RangeSensorConfig(**changes)


# ---------------------------------------------------------------------- rays per beam (a sector minimum)
def test_the_rays_of_a_beam_spread_evenly_over_its_sector():
    cfg = RangeSensorConfig(beams=3, fov_deg=90, rays_per_beam=3)
    step = math.pi / 4
    expected = [a + o for a in (-step, 0.0, step) for o in (-step / 3, 0.0, step / 3)]
    np.testing.assert_allclose(cfg.ray_angles_rad(), expected, atol=1e-12)
    assert cfg.readings == 3  # the reading stays a beam long
    assert RangeSensorConfig().ray_angles_rad() == RangeSensorConfig().beam_angles_rad()


@settings(max_examples=25, deadline=None)
@given(x=st.floats(-3.8, 3.8), y=st.floats(-3.8, 3.8), yaw=st.floats(-math.pi, math.pi), k=st.integers(2, 5))
def test_a_beam_reads_the_nearest_of_its_rays_against_single_rays(x, y, yaw, k):
    # The naive reference: one single-ray sensor per ray, turned to the ray's angle.
    world = "pool4-test"  # boxes and cylinders
    many = sensor(world, rays_per_beam=k)
    single = sensor(world, beams=1)
    reading = read(many, x, y, 1.0, yaw)
    rays = np.array([read(single, x, y, 1.0, yaw + a)[0] for a in many.cfg.ray_angles_rad()])
    np.testing.assert_allclose(reading, rays.reshape(20, k).min(axis=1), atol=1e-4)
    if k % 2:  # an odd count keeps the beam's own ray: never farther than the plain laser
        assert np.all(reading <= read(sensor(world), x, y, 1.0, yaw) + 1e-5)


def test_a_corner_between_two_beams_is_seen_by_the_beams_rays():
    # A 1 m box whose corner points at the sensor 1.5 m ahead, between beams 9 and 10 (-7.1 / +7.1 deg):
    # the plain beams pass beside the corner and read the faces behind it; 9 rays per beam see it.
    corner = Box(
        center=(1.5 + 0.5 * math.sqrt(2), 0.0, 1.85),
        half_extents=(0.5, 0.5, 3.15),
        rpy=(0.0, 0.0, math.pi / 4),
    )
    plain = read(sensor("empty", corner), 0.0, 0.0, 1.0, 0.0)
    fine = read(sensor("empty", corner, rays_per_beam=9), 0.0, 0.0, 1.0, 0.0)
    assert plain[9:11].min() > 1.6
    np.testing.assert_allclose(fine[9:11].min(), 1.5, atol=0.03)  # the nearest ray: 0.8 deg off


# ---------------------------------------------------------------------- closed forms
# A sensor pose inside the empty arena, as hypothesis strategies.
POSES = {
    "x": st.floats(-4.3, 4.3),
    "y": st.floats(-4.3, 4.3),
    "z": st.floats(-1.2, 5.0),
    "yaw": st.floats(-math.pi, math.pi),
}


@settings(max_examples=40, deadline=None)
@given(
    **POSES,
    beams=st.integers(1, 25),
    fov=st.floats(0.0, 360.0),
)
def test_every_beam_reads_the_empty_arenas_wall_along_its_angle(x, y, z, yaw, beams, fov):
    s = sensor(beams=beams, fov_deg=fov)
    step = math.radians(fov) / (beams - 1) if beams > 1 else 0.0
    start = -math.radians(fov) / 2 if beams > 1 else 0.0
    expected = [min(max(wall_distance(x, y, yaw + start + i * step), 0.5), 10.0) for i in range(beams)]
    np.testing.assert_allclose(read(s, x, y, z, yaw), expected, rtol=1e-5, atol=1e-5)


def test_centre_beam_reads_the_distance_to_the_wall_it_faces():
    s = sensor(beams=21)  # odd: beam 10 points straight ahead
    for d, yaw, (x, y) in [(1.3, 0.0, (HALF_WIDTH - 1.3, 0.7)), (6.2, math.pi / 2, (-1.0, HALF_WIDTH - 6.2))]:
        assert read(s, x, y, 1.0, yaw)[10] == pytest.approx(d, abs=1e-5)


def test_beam_order_is_right_to_left():
    s = sensor(beams=19)  # 15 deg apart: beam 3 at -90 deg (right), beam 15 at +90 deg (left)
    ranges = read(s, 0.0, -HALF_WIDTH + 1.0, 1.0, 0.0)  # facing +x, 1 m from the -y wall on the right
    assert ranges[3] == pytest.approx(1.0, abs=1e-5)
    assert ranges[15] == pytest.approx(2 * HALF_WIDTH - 1.0, abs=1e-5)


def test_a_cylinder_ahead_reads_its_surface_distance():
    s = sensor("empty", Cylinder((3.0, 0.0, 1.0), 0.5, 3.0), beams=21)
    ranges = read(s, 0.0, 0.0, 1.0, 0.0)
    assert ranges[10] == pytest.approx(2.5, abs=1e-5)
    # 13.5 deg off the axis a beam passes 3 sin(13.5 deg) = 0.70 m from it: it sees the wall behind.
    assert ranges[9] == pytest.approx(HALF_WIDTH / math.cos(math.radians(13.5)), abs=1e-4)
    # Seen from behind its top, at z above the cylinder, it is gone.
    assert read(s, 0.0, 0.0, 4.5, 0.0)[10] == pytest.approx(HALF_WIDTH, abs=1e-5)


def test_a_box_turned_45_degrees_reads_its_slanted_face():
    # Its corner points at the sensor; 0.1 m beside the corner the face is 0.1 m further (45 deg slope).
    s = sensor("empty", Box((0.0, 2.0, 1.0), (0.5, 0.5, 1.0), (0.0, 0.0, math.pi / 4)), beams=1)
    expected = 2.0 - 0.5 * math.sqrt(2.0) + 0.1
    assert read(s, 0.1, 0.0, 1.0, math.pi / 2)[0] == pytest.approx(expected, abs=1e-5)


def test_readings_are_clipped_to_the_sensor_range():
    s = sensor(beams=21)
    assert read(s, HALF_WIDTH - 0.3, 0.0, 1.0, 0.0)[10] == 0.5  # closer than min_m
    assert read(s, -4.5, -4.5, 1.0, math.pi / 4)[10] == 10.0  # the far corner is 13.3 m away
    assert (read(s, 0.0, 0.0, 5.8, 0.3) == 10.0).all()  # above the walls' top (5.5 m) nothing is hit


def test_the_water_surface_is_not_an_obstacle():
    s = sensor("pool4")
    for yaw in (0.0, 1.0, -2.5):
        above, below = read(s, 0.3, -0.2, 0.05, yaw), read(s, 0.3, -0.2, -0.05, yaw)
        np.testing.assert_array_equal(above, below)
        np.testing.assert_array_equal(above, read(s, 0.3, -0.2, 1.5, yaw))  # pillars span every height


# ---------------------------------------------------------------------- rows of tilted beams
ARENA = load_world("empty").arena


@settings(max_examples=40, deadline=None)
@given(
    **POSES,
    rows=st.lists(st.floats(-90.0, 90.0), min_size=1, max_size=4),
)
def test_tilted_rows_read_the_empty_arenas_walls_floor_and_sky_along_their_slope(x, y, z, yaw, rows):
    s = sensor(beams=7, fov_deg=180.0, elevations_deg=rows)
    expected = []
    for e in map(math.radians, rows):
        for a in (-math.pi / 2 + i * math.pi / 6 for i in range(7)):
            t_wall = wall_distance(x, y, yaw + a) / math.cos(e) if math.cos(e) > 1e-6 else math.inf
            if z + t_wall * math.sin(e) > ARENA.wall_top_z_m:  # over the wall: the sky
                t_wall = math.inf
            t_floor = (ARENA.floor_z_m - z) / math.sin(e) if math.sin(e) < -1e-6 else math.inf
            expected.append(min(max(min(t_wall, t_floor), 0.5), 10.0))
    got = read(s, x, y, z, yaw)
    assert got.shape == (7 * len(rows),)
    np.testing.assert_allclose(got, expected, rtol=1e-4, atol=1e-4)


def test_a_level_row_among_tilted_ones_reads_what_the_planar_sensor_reads():
    g = torch.Generator().manual_seed(1)
    pos = (torch.rand(9, 3, generator=g) * 2 - 1) * torch.tensor([4.0, 4.0, 2.0]) + torch.tensor([0, 0, 1.0])
    yaw = (torch.rand(9, generator=g) * 2 - 1) * math.pi
    for world in ("pool4", "maze"):  # the upright-prism path and the general search
        rows = sensor(world, elevations_deg=(-20.0, 0.0, 15.0)).read(pos, yaw)
        assert rows.shape == (9, 60)
        torch.testing.assert_close(rows[:, 20:40], sensor(world).read(pos, yaw), rtol=0, atol=0)


def test_a_row_tilted_up_sees_an_overhead_obstacle_the_level_row_passes_under():
    # From (0, 0, 1) facing +x at 45 deg up, the ray meets z = 2.8 after 1.8 m in x and in z.
    overhead = sensor("empty", Box((2.0, 0.0, 3.0), (0.5, 0.5, 0.2)), beams=1, elevations_deg=(0.0, 45.0))
    level, up = read(overhead, 0.0, 0.0, 1.0, 0.0)
    assert overhead._prisms is not None  # an upright box: the batched path
    assert level == pytest.approx(HALF_WIDTH, abs=1e-5)
    assert up == pytest.approx(1.8 * math.sqrt(2.0), abs=1e-5)
    # A horizontal pole (axis along y) whose axis the 45 deg ray crosses at (2, 0, 3): the entry is its
    # radius before the crossing. Not upright: the general search.
    horizontal = Cylinder((2.0, 0.0, 3.0), 0.3, 3.0, (math.pi / 2, 0.0, 0.0))
    pole = sensor("empty", horizontal, beams=1, elevations_deg=(0.0, 45.0))
    level, up = read(pole, 0.0, 0.0, 1.0, 0.0)
    assert pole._prisms is None
    assert level == pytest.approx(HALF_WIDTH, abs=1e-5)
    assert up == pytest.approx(2.0 * math.sqrt(2.0) - 0.3, abs=1e-5)


def test_batched_reading_equals_each_row_alone_and_repeats():
    s = sensor("pool4-test")
    g = torch.Generator().manual_seed(0)
    pos = (torch.rand(7, 3, generator=g) * 2 - 1) * torch.tensor([4.0, 4.0, 2.0]) + torch.tensor([0, 0, 1.0])
    yaw = (torch.rand(7, generator=g) * 2 - 1) * math.pi
    batch = s.read(pos, yaw)
    assert batch.shape == (7, 20) and batch.dtype == torch.float32
    for i in range(7):
        assert torch.equal(batch[i : i + 1], s.read(pos[i : i + 1], yaw[i : i + 1]))
    assert torch.equal(batch, s.read(pos, yaw))


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no GPU")
def test_cuda_readings_match_cpu():
    world = load_world("pool4")
    cpu = RangeSensor.for_world(world, RangeSensorConfig())
    gpu = RangeSensor.for_world(world, RangeSensorConfig(), "cuda")
    pos = torch.tensor([[0.0, 0.0, 1.0], [3.0, -1.0, -0.5], [-2.0, 3.5, 4.0]])
    yaw = torch.tensor([0.3, -2.0, 3.1])
    torch.testing.assert_close(
        gpu.read(pos.cuda(), yaw.cuda()).cpu(), cpu.read(pos, yaw), atol=1e-4, rtol=1e-5
    )


# ---------------------------------------------------------------------- simulator
def test_simulator_reads_the_sensor_at_the_body_and_renders_nothing_with_the_camera_off(make_sim):
    sim = make_sim("pool4", camera_enabled=False, range_sensor=RangeSensorConfig(enabled=True))
    state, res = sim.init_state(torch.arange(3))
    state, res = sim.step(state, torch.full((3, 3), 0.5))
    assert res.frames is None
    assert torch.equal(res.ranges, sim.range_sensor.read(state.body.pos, state.body.yaw))


def test_switching_the_camera_off_changes_no_dynamics_or_reward(make_sim):
    on, off = make_sim("pool4"), make_sim("pool4", camera_enabled=False)
    (s_on, r_on), (s_off, r_off) = on.init_state(torch.arange(2)), off.init_state(torch.arange(2))
    g = torch.Generator().manual_seed(3)
    for _ in range(4):
        a = torch.rand(2, 3, generator=g) * 2 - 1
        (s_on, r_on), (s_off, r_off) = on.step(s_on, a), off.step(s_off, a)
        assert torch.equal(r_on.pose, r_off.pose) and torch.equal(r_on.reward, r_off.reward)
    assert r_on.ranges.shape == (2, 0) and r_off.frames is None


@pytest.mark.parametrize(
    "changes, match",
    [
        ({"depth_source": "stereo"}, "stereo"),
        ({"randomization": {"enabled": True}}, "randomization.enabled"),
        ({"randomization": {"camera_noise": True}}, "camera_noise"),
        ({"camera_enabled": "no"}, "camera_enabled"),
    ],
)
def test_camera_off_with_an_image_option_is_a_config_error(changes, match):
    from cuprl.sim.randomization import RandomizationConfig

    if "randomization" in changes:
        changes = {"randomization": RandomizationConfig(**changes["randomization"])}
    with pytest.raises(ConfigError, match=match):
        SimConfig(**{"camera_enabled": False, **changes})


# ---------------------------------------------------------------------- env
@pytest.mark.parametrize(
    "kwargs, keys",
    [
        ({"range_sensor": True}, {"rgb", "depth", "pose", "ranges"}),
        (STATE_ONLY, {"pose", "ranges"}),
        ({"camera": False}, {"pose"}),
    ],
)
def test_env_checker_passes_with_the_range_sensor_and_without_the_camera(make_env, kwargs, keys):
    env = make_env(world="pool4", **kwargs)
    space = env.observation_space
    assert set(space.spaces) == keys
    if "ranges" in keys:
        assert space["ranges"] == spaces.Box(0.5, 10.0, (20,), np.float32)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=True)
    obs, _ = env.reset(seed=4)
    assert set(obs) == keys


def test_env_ranges_are_the_sensor_at_the_vehicle_and_repeat_from_a_seed(make_vec):
    env = make_vec(2, world="pool4-test", **STATE_ONLY)
    obs, info = env.reset(seed=9)
    state = env.unwrapped._state
    expected = env.unwrapped.sim.range_sensor.read(state.body.pos, state.body.yaw).numpy()
    np.testing.assert_array_equal(obs["ranges"], expected)
    again, _ = env.reset(seed=9)
    np.testing.assert_array_equal(obs["ranges"], again["ranges"])
    assert env.observation_space["ranges"].contains(obs["ranges"])


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"camera": False, "render_mode": "rgb_array"}, "render_mode"),
        ({"camera": False, "randomize": True}, "randomization"),
        ({"camera": False, "depth_source": "stereo"}, "stereo"),
        ({"range_sensor": "on"}, "range_sensor"),
    ],
)
def test_env_rejects_options_that_conflict_with_the_camera_off(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        HUAUVNavVectorEnv(world="empty", image_size=16, **kwargs)


# ---------------------------------------------------------------------- replay and agent
def fill(env, buffer: ReplayBuffer, steps: int, seed: int = 0) -> list:
    obs, _ = env.reset_tensor(seed=seed)
    buffer.add(obs)
    seen, gen = [obs], torch.Generator().manual_seed(seed)
    for _ in range(steps):
        action = torch.rand(env.num_envs, 3, generator=gen) * 2 - 1
        obs, reward, terminated, truncated, _ = env.step_tensor(action)
        buffer.add(obs, action, reward, terminated, truncated)
        seen.append(obs)
    return seen


def test_replay_round_trip_gives_the_envs_ranges_and_next_ranges():
    env = HUAUVNavVectorEnv(num_envs=2, world="pool4", max_episode_steps=4, **STATE_ONLY)
    buffer = ReplayBuffer.for_env(NO_FRAMES, env, seed=0)
    assert buffer.ranges_dim == 20 and buffer.storage.rgb is None and buffer.storage.depth is None
    seen = fill(env, buffer, 11)
    idx = buffer.sampler.valid.nonzero().flatten()
    env_i, step = buffer.locate(idx)
    batch = buffer.get(idx)
    assert batch.rgb_frames is None and batch.depth_frames is None and batch.frame_stack == 0
    for j, (i, t) in enumerate(zip(env_i.tolist(), step.tolist())):
        assert torch.equal(batch.ranges[j], seen[t - 1].ranges[i])
        assert torch.equal(batch.next_ranges[j], seen[t].ranges[i])
        assert torch.equal(batch.next_pose[j], seen[t].pose[i])
    assert len(buffer) == 2 * 11 - 2 * 2  # the two autoreset steps (after steps 4 and 8) hold no transition
    sampled = buffer.sample(16)
    assert sampled.ranges.shape == (16, 20) and sampled.next_ranges.shape == (16, 20)


def test_replay_of_a_camera_less_env_counts_its_bytes_honestly():
    env = HUAUVNavVectorEnv(num_envs=2, world="empty", **STATE_ONLY)
    buffer = ReplayBuffer.for_env(NO_FRAMES, env, seed=0)
    slots = 2 * 32
    # pose 4, ranges 20, action 3 float32; reward float32; 3 flags; the uniform sampler's validity byte
    assert buffer.bytes_per_transition == 4 * 4 + 4 * 20 + 4 * 3 + 4 + 3 + 1
    allocated = buffer.storage.nbytes + buffer.sampler.valid.nbytes
    assert bytes_needed(NO_FRAMES, (0, 0), 4, 3, 2, ranges_dim=20) == allocated == slots * 116
    with pytest.raises(ConfigError, match="store_rgb=False"):
        ReplayBuffer.for_env(ReplayConfig(capacity=64), env)


def test_replay_without_ranges_in_the_observation_names_the_fix():
    buffer = ReplayBuffer(NO_FRAMES, (0, 0), 4, ranges_dim=20)
    with pytest.raises(ValueError, match="range_sensor=True"):
        buffer.add({"pose": torch.zeros(1, 4)})


def test_sac_acts_and_updates_on_batches_from_the_state_only_env():
    env = HUAUVNavVectorEnv(num_envs=2, world="pool4", max_episode_steps=6, **STATE_ONLY)
    buffer = ReplayBuffer.for_env(NO_FRAMES, env, seed=0)
    seen = fill(env, buffer, 12)
    cfg = algorithm_config("sac", hidden_dim=32, batch_size=16)
    assert (cfg.policy_input, cfg.range_beams) == ("state", 20)
    agent = Agent(cfg, pose_dim=4, action_dim=3, seed=0)
    action = agent.act(seen[-1])
    assert action.shape == (2, 3) and bool((action.abs() < 1).all())
    before = [p.detach().clone() for p in agent.critic.parameters()]
    for step in range(4):
        metrics = agent.update(buffer.sample(cfg.batch_size), step, buffer=buffer)
        assert all(math.isfinite(v) for v in metrics.values()), metrics
    assert any(not torch.equal(a, b) for a, b in zip(before, agent.critic.parameters()))


def test_sac_reads_every_row_of_a_tilted_sensor(tmp_path):
    from cuprl.train import make_config, train

    rows = {"env.range_sensor.elevations_deg": [-30.0, 0.0, 30.0], "env.range_sensor.beams": 8}
    cfg = make_config("tiny", rows, algo="sac", world="maze", steps=48, seed=0, device="cpu")
    assert cfg.agent.range_beams == 24 and cfg.env.range_sensor.readings == 24
    env = HUAUVNavVectorEnv(2, **cfg.env_kwargs(False), world="maze")
    assert env.single_observation_space["ranges"].shape == (24,)
    train(cfg, tmp_path / "run", progress=False)
    assert (tmp_path / "run" / "checkpoint.pt").exists()


def test_sac_scales_ranges_into_the_unit_interval_and_checks_their_length():
    agent = Agent(algorithm_config("sac", hidden_dim=8), pose_dim=4, seed=0)
    ranges = torch.full((1, 20), 10.0)
    assert torch.equal(agent.critic.encoder.forward_conv(ranges), torch.ones(1, 20))
    with pytest.raises(ValueError, match="range_beams"):
        agent.act({"pose": torch.zeros(1, 4), "ranges": torch.zeros(1, 19)})


@settings(max_examples=30, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    index=st.integers(0, 500),
    world=st.sampled_from(["pool4", "pool4-test", "maze", "maze-test"]),
    rows=st.sampled_from([(0.0,), (-25.0, 0.0, 30.0)]),
)
def test_the_upright_prism_path_reads_what_the_general_ray_search_reads(seed, index, world, rows):
    """The pool worlds and every random layout (yawed boxes, cylinders) are upright: the batched 2-D path
    must agree with the camera's general 3-D search, beam for beam. The mazes' horizontal beams are not:
    they take the general search."""
    from cuprl.sim.layouts import LayoutConfig, random_layout

    base = load_world(world)
    scene = (
        random_layout(base, LayoutConfig(enabled=True, base_fraction=0.25), seed, index) if index else base
    )
    sensor = RangeSensor(
        SceneGeometry.from_world(scene), RangeSensorConfig(beams=36, fov_deg=360.0, elevations_deg=rows)
    )
    if scene is base and world.startswith("maze"):  # index 0, or a layout that is the base itself
        assert sensor._prisms is None
        return
    assert sensor._prisms is not None
    g = torch.Generator().manual_seed(seed)
    hw = scene.arena.half_width_m - 0.3
    pos = torch.cat(
        [(torch.rand(64, 2, generator=g) * 2 - 1) * hw, torch.rand(64, 1, generator=g) * 5 - 1], 1
    )
    yaw = (torch.rand(64, generator=g) * 2 - 1) * math.pi
    fast = sensor.read(pos, yaw)
    sensor._prisms = None  # the general path
    torch.testing.assert_close(fast, sensor.read(pos, yaw), rtol=0, atol=1e-4)


def test_a_scene_with_a_sphere_or_a_tilt_takes_the_general_path():
    from cuprl.sim.world import Sphere

    base = load_world("pool4")
    for extra in (
        Sphere((0.0, 3.0, 1.0), 0.5, "pillar"),
        Box((3.0, 0.0, 1.0), (0.3, 0.3, 0.3), (0.2, 0.0, 0.0), "pillar"),
    ):
        scene = dataclasses.replace(base, obstacles=(*base.obstacles, extra))
        assert RangeSensor(SceneGeometry.from_world(scene), RangeSensorConfig())._prisms is None
