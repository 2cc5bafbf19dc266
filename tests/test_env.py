"""The Gymnasium envs: the env checker over every shipped world, seeding, the native vector env against
single envs and against the simulator, frame stacking across autoresets, info, render, the tensor path,
and CUDA against CPU."""

from __future__ import annotations

import math
import warnings

import gymnasium
import numpy as np
import pytest
import torch
from gymnasium import spaces
from gymnasium.utils.env_checker import check_env

import cuprl  # noqa: F401  (registers cuprl/HUAUVNav-v0)
from cuprl.envs.huauv_nav import HUAUVNavEnv, HUAUVNavVectorEnv
from cuprl.errors import ActionError, ConfigError
from cuprl.sim.simulator import Simulator
from cuprl.sim.task import EVENT_NAMES
from cuprl.sim.world import list_worlds

ENV_ID = "cuprl/HUAUVNav-v0"
DIVE = (-1.0, 0.0, -1.0)  # zero forward speed, straight down at 0.3 m/s


def actions(steps: int, n: int | None, seed: int = 0) -> np.ndarray:
    """Seeded actions, gentle enough that a few steps from a sampled start (1 m clearance) stay clear."""
    shape = (steps, 3) if n is None else (steps, n, 3)
    return np.random.default_rng(seed).uniform(-1.0, 1.0, shape).astype(np.float32)


def assert_obs_equal(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    for key in a:
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)


def rollout(env, seed: int, acts: np.ndarray):
    obs, info = env.reset(seed=seed)
    out = [(obs, 0.0, False, False, info)]
    for a in acts:
        out.append(env.step(a))
    return out


# ------------------------------------------------------------------------------------------------ contract
@pytest.mark.parametrize("world", list_worlds())
def test_env_checker_passes_and_seeded_rollouts_repeat_for_every_world(make_env, world):
    env = make_env(world=world)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the checker reports most problems as warnings
        check_env(env.unwrapped, skip_render_check=True)
    acts = actions(3, None, seed=7)
    first, second = rollout(env.unwrapped, 5, acts), rollout(env.unwrapped, 5, acts)
    for (oa, ra, *_), (ob, rb, *_) in zip(first, second):
        assert_obs_equal(oa, ob)
        assert ra == rb


@pytest.mark.parametrize("dynamics", ["kinematic", "hydrone"])
def test_env_checker_passes_with_both_dynamics_and_rendering(make_env, dynamics):
    env = make_env(world="pool4", dynamics=dynamics, render_mode="rgb_array")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)
    assert env.unwrapped.sim.cfg.dynamics.model == dynamics


def test_make_returns_the_single_env_with_paper_spaces():
    env = gymnasium.make(ENV_ID)  # defaults, 100 x 100; no reset, so nothing renders
    assert isinstance(env.unwrapped, HUAUVNavEnv)
    obs_space = env.observation_space
    assert isinstance(obs_space, spaces.Dict) and set(obs_space.spaces) == {"rgb", "depth", "pose"}
    assert obs_space["rgb"].shape == (9, 100, 100) and obs_space["rgb"].dtype == np.uint8
    assert obs_space["depth"].shape == (3, 100, 100) and obs_space["depth"].dtype == np.uint8
    assert obs_space["pose"].shape == (4,) and obs_space["pose"].dtype == np.float32
    assert env.action_space == spaces.Box(-1.0, 1.0, (3,), np.float32)
    env.close()


def test_make_vec_returns_the_native_vector_env_with_paper_spaces():
    env = gymnasium.make_vec(ENV_ID, num_envs=3, vectorization_mode="vector_entry_point")
    assert type(env) is HUAUVNavVectorEnv  # native, not a SyncVectorEnv of single envs
    assert env.num_envs == 3
    single = env.single_observation_space
    assert single["rgb"].shape == (9, 100, 100) and single["rgb"].dtype == np.uint8
    assert single["depth"].shape == (3, 100, 100) and single["depth"].dtype == np.uint8
    assert single["pose"].shape == (4,) and single["pose"].dtype == np.float32
    assert env.single_action_space == spaces.Box(-1.0, 1.0, (3,), np.float32)
    assert env.observation_space["rgb"].shape == (3, 9, 100, 100)
    assert env.action_space.shape == (3, 3)
    assert env.metadata["autoreset_mode"] == gymnasium.vector.AutoresetMode.NEXT_STEP
    env.close()


def test_vector_observations_lie_in_their_spaces(make_vec):
    env = make_vec(4, world="maze")
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    for a in actions(3, 4):
        obs, reward, terminated, truncated, _ = env.step(a)
        assert env.observation_space.contains(obs)
        assert reward.shape == (4,) and terminated.dtype == bool and truncated.dtype == bool


def test_pose_ref9_option_gives_nine_values(make_env):
    env = make_env(pose="ref9")
    assert env.observation_space["pose"].shape == (9,)
    obs, info = env.reset(seed=0)
    np.testing.assert_allclose(obs["pose"][3:6], info["position"], rtol=0, atol=1e-6)
    np.testing.assert_allclose(obs["pose"][6:9], info["goal"], rtol=0, atol=1e-6)


def test_pose_paper_vel_observes_the_velocity_the_kinematic_model_tracks(make_env):
    env = make_env(pose="paper_vel", dynamics="kinematic", world="empty")
    assert env.observation_space["pose"].shape == (8,)
    obs, _ = env.reset(seed=0)
    np.testing.assert_array_equal(obs["pose"][4:], 0.0)  # at rest after a reset
    full_ahead_turning_left = np.array([1.0, 1.0, 0.0], dtype=np.float32)  # 0.3 m/s, 0.3 rad/s
    for _ in range(15):  # 3 s: 15 time constants of the first-order tracking
        obs, *_ = env.step(full_ahead_turning_left)
        assert env.observation_space["pose"].contains(obs["pose"])
    forward, lateral, vertical, yaw_rate = obs["pose"][4:]
    # the world velocity lags the turning heading by the tracking's time constant: v = 0.3 m/s at an
    # angle of tau x yaw rate behind it
    lag = 0.2 * 0.3
    np.testing.assert_allclose([forward, lateral], [0.3 * math.cos(lag), -0.3 * math.sin(lag)], atol=2e-3)
    np.testing.assert_allclose([vertical, yaw_rate], [0.0, 0.3], atol=1e-4)


# ------------------------------------------------------------------------------------------------ seeding
def test_same_seed_gives_identical_observations_and_other_seeds_differ(make_env):
    a, b, c = make_env(), make_env(), make_env()
    acts = actions(4, None, seed=3)
    ra, rb, rc = rollout(a, 42, acts), rollout(b, 42, acts), rollout(c, 43, acts)
    for (oa, rwa, ta, tra, ia), (ob, rwb, tb, trb, ib) in zip(ra, rb):
        assert_obs_equal(oa, ob)
        assert (rwa, ta, tra) == (rwb, tb, trb)
        np.testing.assert_array_equal(ia["position"], ib["position"])
    for (oa, *_), (oc, *_) in zip(ra, rc):
        assert not np.array_equal(oa["pose"], oc["pose"])
        assert not np.array_equal(oa["rgb"], oc["rgb"])


def test_vector_row_i_equals_a_single_env_seeded_s_plus_i(make_vec, make_env):
    n, s = 3, 5
    vec = make_vec(n, world="pool4")
    acts = actions(5, n, seed=11)
    batch = rollout(vec, s, acts)
    for i in range(n):
        single = rollout(make_env(world="pool4").unwrapped, s + i, acts[:, i])
        for (vo, vr, vt, vtr, vi), (so, sr, st, s_tr, si) in zip(batch, single):
            assert_obs_equal({k: v[i] for k, v in vo.items()}, so)
            if isinstance(vr, np.ndarray):
                assert (vr[i], vt[i], vtr[i]) == (sr, st, s_tr)
            np.testing.assert_array_equal(vi["position"][i], si["position"])
            assert vi["event"][i] == si["event"]


# ------------------------------------------------------------------------------------------------ frame stack
def test_stack_after_reset_is_the_first_frame_repeated(make_vec):
    env = make_vec(2)
    obs, _ = env.reset(seed=0)
    rgb, depth = obs["rgb"], obs["depth"]
    for k in (1, 2):
        np.testing.assert_array_equal(rgb[:, 3 * k : 3 * k + 3], rgb[:, 0:3])
        np.testing.assert_array_equal(depth[:, k], depth[:, 0])


def test_step_pushes_the_newest_frame_last(make_vec):
    env = make_vec(2).unwrapped
    before, _ = env.reset_tensor(seed=0)
    prev_rgb, prev_depth = before.rgb.clone(), before.depth.clone()
    for a in actions(3, 2, seed=1):
        obs, *_ = env.step_tensor(a)
        assert torch.equal(obs.rgb[:, 6:9], obs.rgb_frame) and torch.equal(obs.depth[:, 2:3], obs.depth_frame)
        assert torch.equal(obs.rgb[:, 3:6], prev_rgb[:, 6:9]) and torch.equal(
            obs.rgb[:, 0:3], prev_rgb[:, 3:6]
        )
        assert torch.equal(obs.depth[:, 1], prev_depth[:, 2]) and torch.equal(
            obs.depth[:, 0], prev_depth[:, 1]
        )
        assert not torch.equal(obs.rgb_frame, prev_rgb[:, 6:9])  # the view moved
        prev_rgb, prev_depth = obs.rgb.clone(), obs.depth.clone()


def test_stack_never_crosses_an_autoreset(make_vec):
    # Kinematic model, diving from a water start (seed 1 starts its first episode under water): the
    # floor limit ends row 0's episode within ~16 steps; row 1 (seed 2) starts in air and lives on.
    env = make_vec(2, world="pool4", dynamics="kinematic")
    obs, info = env.reset(seed=1)
    assert info["medium"][0] == "water" and info["medium"][1] == "air"
    dive = np.array([DIVE, DIVE], dtype=np.float32)
    episode_frames = [obs["rgb"][0, 6:9].copy()]
    for _ in range(40):
        obs, reward, terminated, truncated, info = env.step(dive)
        episode_frames.append(obs["rgb"][0, 6:9].copy())
        if terminated[0]:
            break
    else:
        pytest.fail("row 0 never reached the floor limit")
    assert info["event"][0] == "collided" and not terminated[1]
    prev_row1 = obs["rgb"][1].copy()

    obs, reward, terminated, truncated, info = env.step(dive)  # NEXT_STEP: row 0 resets now
    first = obs["rgb"][0, 6:9]
    for k in range(3):
        np.testing.assert_array_equal(obs["rgb"][0, 3 * k : 3 * k + 3], first)
        np.testing.assert_array_equal(obs["depth"][0, k], obs["depth"][0, 2])
        for old in episode_frames:
            assert not np.array_equal(obs["rgb"][0, 3 * k : 3 * k + 3], old)
    assert reward[0] == 0.0 and not terminated[0] and not truncated[0]
    assert info["episode_step"][0] == 0 and info["event"][0] == "none"
    assert info["medium"][0] == "air"  # the next episode starts in the other medium
    np.testing.assert_array_equal(obs["rgb"][1, 0:6], prev_row1[3:9])  # row 1 just stepped


# ---------------------------------------------------------------------------------------------- info, render
def test_info_carries_position_goal_medium_distance_clearance_and_event(make_vec):
    env = make_vec(4, world="pool4")
    geometry = env.unwrapped.sim.geometry
    obs, info = env.reset(seed=0)
    steps = [info] + [env.step(a)[-1] for a in actions(3, 4, seed=2)]
    for info in steps:
        for key in ("position", "goal", "medium", "distance", "min_obstacle_distance", "event"):
            assert key in info and len(info[key]) == 4, key
        pos, goal = info["position"], info["goal"]
        assert pos.shape == (4, 3) and goal.shape == (4, 3)
        np.testing.assert_array_equal(info["medium"], np.where(pos[:, 2] < 0, "water", "air"))
        assert set(info["event"]) <= set(EVENT_NAMES)
        assert "arrived" not in set(info["event"])  # no respawn, so distance refers to this goal
        np.testing.assert_allclose(info["distance"], np.linalg.norm(goal - pos, axis=1), rtol=1e-6)
        clear = geometry.sdf(torch.as_tensor(pos)).numpy()
        np.testing.assert_allclose(info["min_obstacle_distance"], clear, rtol=1e-6)
    assert set(steps[0]["medium"]) == {"air", "water"}  # seeds alternate the starting medium


def test_single_env_info_is_per_env(make_env):
    env = make_env(world="pool4")
    _, info = env.reset(seed=2)
    assert info["position"].shape == (3,) and info["goal"].shape == (3,)
    assert info["medium"] in ("air", "water") and info["event"] == "none"
    _, _, _, _, info = env.step(np.zeros(3, dtype=np.float32))
    assert (info["medium"] == "water") == (info["position"][2] < 0)
    assert info["event"] in EVENT_NAMES


def test_render_rgb_array_returns_an_image_and_none_without_render_mode(make_env, make_vec):
    env = make_env(render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert isinstance(frame, np.ndarray) and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.dtype == np.uint8 and frame.std() > 0
    plain = make_env()
    plain.reset(seed=0)
    assert plain.render() is None
    vec = make_vec(2, render_mode="rgb_array")
    vec.reset(seed=0)
    assert vec.render().shape == frame.shape


# ------------------------------------------------------------------------------------------------ actions
def test_vector_env_rejects_non_finite_actions(make_vec):
    env = make_vec(2)
    env.reset(seed=0)
    bad = np.zeros((2, 3), dtype=np.float32)
    bad[1, 0] = np.nan
    with pytest.raises(ActionError, match="NaN"):
        env.step(bad)
    with pytest.raises(ActionError, match="shape"):
        env.step(np.zeros((3, 3), dtype=np.float32))


def test_single_env_rejects_non_finite_actions(make_env):
    env = make_env()
    env.reset(seed=0)
    with pytest.raises(ActionError, match="NaN"):
        env.step(np.array([0.0, np.inf, 0.0], dtype=np.float32))


@pytest.mark.parametrize("shape", [(2,), (6,)])
def test_single_env_wrong_action_shape_raises_action_error(make_env, shape):
    env = make_env()
    env.reset(seed=0)
    with pytest.raises(ActionError):
        env.step(np.zeros(shape, dtype=np.float32))


def test_unknown_env_argument_is_a_config_error():
    with pytest.raises(ConfigError, match="bogus"):
        gymnasium.make(ENV_ID, bogus=1)
    with pytest.raises(ConfigError, match="bogus"):
        gymnasium.make_vec(ENV_ID, num_envs=2, vectorization_mode="vector_entry_point", bogus=1)


@pytest.mark.skipif(torch.cuda.is_available(), reason="checks the message when CUDA is missing")
def test_cuda_device_without_cuda_is_a_config_error():
    with pytest.raises(ConfigError, match="CUDA"):
        HUAUVNavVectorEnv(num_envs=1, device="cuda", image_size=16)


# ------------------------------------------------------------------------------------------------ tensor path
def test_tensor_path_matches_the_numpy_api_and_the_simulator(make_vec):
    n, seed = 3, 4
    tens, nump = make_vec(n).unwrapped, make_vec(n).unwrapped
    obs_t, info_t = tens.reset_tensor(seed=seed)
    obs_n, info_n = nump.reset(seed=seed)
    sim: Simulator = tens.sim
    state, res = sim.init_state(torch.arange(n) + seed)  # the oracle: the simulator itself
    assert torch.equal(obs_t.rgb_frame, res.frames.rgb) and torch.equal(obs_t.pose, res.pose)
    for a in actions(4, n, seed=5):
        for t in (obs_t.rgb, obs_t.depth, obs_t.pose, obs_t.rgb_frame, obs_t.depth_frame):
            assert t.device == tens.device
        np.testing.assert_array_equal(obs_t.rgb.numpy(), obs_n["rgb"])
        np.testing.assert_array_equal(obs_t.depth.numpy(), obs_n["depth"])
        np.testing.assert_array_equal(obs_t.pose.numpy(), obs_n["pose"])
        np.testing.assert_array_equal(info_t["position"], info_n["position"])
        obs_t, rew_t, term_t, trunc_t, info_t = tens.step_tensor(torch.as_tensor(a))
        obs_n, rew_n, term_n, trunc_n, info_n = nump.step(a)
        for t in (rew_t, term_t, trunc_t):
            assert isinstance(t, torch.Tensor) and t.device == tens.device
        np.testing.assert_array_equal(rew_t.numpy(), rew_n.astype(np.float32))
        np.testing.assert_array_equal(term_t.numpy(), term_n)
        np.testing.assert_array_equal(trunc_t.numpy(), trunc_n)
        state, res = sim.step(state, torch.as_tensor(a))
        assert torch.equal(obs_t.rgb_frame, res.frames.rgb) and torch.equal(obs_t.pose, res.pose)


def test_step_tensor_without_info_steps_the_same_and_returns_an_empty_info(make_vec):
    with_info, without = make_vec(2).unwrapped, make_vec(2).unwrapped
    with_info.reset_tensor(seed=1), without.reset_tensor(seed=1)
    for a in actions(3, 2, seed=2):
        *out_a, info_a = with_info.step_tensor(torch.as_tensor(a))
        *out_b, info_b = without.step_tensor(torch.as_tensor(a), info=False)
        assert "position" in info_a and info_b == {}
        assert torch.equal(out_a[0].pose, out_b[0].pose) and torch.equal(out_a[0].rgb, out_b[0].rgb)
        for x, y in zip(out_a[1:], out_b[1:]):
            assert torch.equal(x, y)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_cuda_vector_env_matches_cpu():
    kwargs = dict(num_envs=3, world="pool4", image_size=32)
    cpu = HUAUVNavVectorEnv(device="cpu", **kwargs)
    gpu = HUAUVNavVectorEnv(device="cuda", **kwargs)
    obs_c, info_c = cpu.reset_tensor(seed=9)
    obs_g, info_g = gpu.reset_tensor(seed=9)
    assert obs_g.rgb.device.type == "cuda"

    def close(a, b, info_a, info_b):
        torch.testing.assert_close(b.pose.cpu(), a.pose, rtol=1e-4, atol=1e-4)
        np.testing.assert_allclose(info_b["position"], info_a["position"], rtol=0, atol=1e-4)
        for name in ("rgb", "depth"):
            x, y = getattr(a, name).int(), getattr(b, name).cpu().int()
            diff = (x - y).abs()
            assert float((diff > 3).float().mean()) < 0.01, f"{name}: too many pixels differ"

    close(obs_c, obs_g, info_c, info_g)
    for a in actions(5, 3, seed=6):
        obs_c, rew_c, term_c, _, info_c = cpu.step_tensor(torch.as_tensor(a))
        obs_g, rew_g, term_g, _, info_g = gpu.step_tensor(torch.as_tensor(a))
        assert rew_g.device.type == "cuda"
        torch.testing.assert_close(rew_g.cpu(), rew_c, rtol=1e-4, atol=1e-5)
        assert torch.equal(term_g.cpu(), term_c)
        close(obs_c, obs_g, info_c, info_g)


def test_randomized_env_passes_the_checker_and_replays_from_its_seed(make_env):
    env = make_env(world="pool4", randomize=True)
    check_env(env.unwrapped, skip_render_check=True)
    first, _ = env.reset(seed=5)
    again, _ = env.reset(seed=5)
    assert np.array_equal(first["rgb"], again["rgb"])
    other, _ = env.reset(seed=6)
    assert not np.array_equal(first["rgb"], other["rgb"])


# ---------------------------------------------------------------------- the observation spec (issue 13 §5)
@pytest.mark.parametrize(
    "kwargs",
    [
        {},
        {"rgb": False},
        {"depth": False, "frame_stack": 2},
        {"camera": False, "range_sensor": True},
        {"pose": "ref9", "range_sensor": True},
    ],
)
def test_observation_spec_describes_the_observation(kwargs) -> None:
    env = HUAUVNavVectorEnv(num_envs=2, world="empty", image_size=8, **kwargs)
    spec = env.observation_spec
    obs, _ = env.reset(seed=0)
    expected = {"pose": (2, spec.pose_dim)}
    if spec.rgb:
        expected["rgb"] = (2, spec.rgb_channels, *spec.image_hw)
    if spec.depth:
        expected["depth"] = (2, spec.depth_channels, *spec.image_hw)
    if spec.range_beams:
        expected["ranges"] = (2, spec.range_beams)
    assert {k: v.shape for k, v in obs.items()} == expected
    assert env.single_action_space.shape == (spec.action_dim,)
    assert HUAUVNavEnv(world="empty", image_size=8, **kwargs).observation_spec == spec


def test_reset_refuses_options_instead_of_dropping_them() -> None:
    env = HUAUVNavEnv(world="empty", image_size=8)
    env.reset(seed=0, options={})  # empty: nothing dropped
    with pytest.raises(ConfigError, match="takes no reset options"):
        env.reset(seed=0, options={"scenario": "air-water"})
    with pytest.raises(ConfigError, match="takes no reset options"):
        HUAUVNavVectorEnv(num_envs=1, world="empty", image_size=8).reset(options={"goal": (0, 0, 1)})


def test_a_vector_env_without_autoreset_keeps_an_ended_row_running() -> None:
    env = HUAUVNavVectorEnv(
        num_envs=1, world="empty", image_size=8, camera=False, max_episode_steps=2, autoreset=False
    )
    env.reset_tensor(seed=0)
    steps = [int(env.step_tensor(torch.zeros(1, 3))[4]["episode_step"][0]) for _ in range(3)]
    assert steps == [1, 2, 3]  # no reset after the truncation at step 2
