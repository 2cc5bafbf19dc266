"""The ROS contract without ROS: the node's safety stops, its frame stack and pose vector against the env's,
the action <-> cmd_vel mapping against the simulator's, the image conversion, and the simulated robot."""

from __future__ import annotations

import argparse
import math

import numpy as np
import pytest
import torch

from cuprl.cli import main
from cuprl.envs.huauv_nav import HUAUVNavVectorEnv
from cuprl.errors import ConfigError
from cuprl.ros import _rospy, contract, topics
from cuprl.ros.contract import (
    BAD_ACTION,
    GOAL_REACHED,
    NO_GOAL,
    STALE_IMAGE,
    STALE_ODOM,
    WAITING_IMAGE,
    WAITING_ODOM,
    FrameStack,
    PolicyController,
)
from cuprl.ros.sim_robot import SimRobot, build_robot
from cuprl.sim import task
from cuprl.sim.dynamics import CommandLimits, action_to_command

pytestmark = pytest.mark.usefixtures("one_torch_thread")

PX = 16
GOAL = (3.0, 0.0, 1.0)


class RecordingPolicy:
    """A deterministic policy: returns ``action`` and records what it was given."""

    def __init__(self, action=(0.5, -0.25, 0.75), **metadata):
        self.metadata = {
            "image_size": PX,
            "frame_stack": 3,
            "pose": "paper",
            "control_dt_s": 0.2,
            "algo": "cuprl",
        }
        self.metadata.update(metadata)
        self.action = np.asarray(action, dtype=np.float32)
        self.calls: list[tuple[np.ndarray, np.ndarray]] = []

    def act(self, rgb_stack: np.ndarray, pose: np.ndarray) -> np.ndarray:
        self.calls.append((rgb_stack.copy(), pose.copy()))
        return self.action


def frame(value: int) -> np.ndarray:
    """A (3, PX, PX) frame whose channels are value, value + 1, value + 2 (order visible in the stack)."""
    return (np.arange(3, dtype=np.uint8)[:, None, None] + value).repeat(PX, 1).repeat(PX, 2)


def fed(controller: PolicyController, t: float, position=(0.0, 0.0, 1.0), yaw=0.0, value=10) -> None:
    controller.on_image(t, frame(value))
    controller.on_odometry(t, position, yaw)


# ---------------------------------------------------------------------- safety stops
def test_missing_or_stale_inputs_command_zero_velocity():
    policy = RecordingPolicy()
    ctl = PolicyController(policy, goal=GOAL)
    assert ctl.tick(0.0).stop_reason == WAITING_IMAGE
    ctl.on_image(0.0, frame(1))
    assert ctl.tick(0.0).stop_reason == WAITING_ODOM
    ctl.on_odometry(0.0, (0.0, 0.0, 1.0), 0.0)
    acting = ctl.tick(0.4)
    assert acting.stop_reason is None and np.abs(acting.velocity).sum() > 0
    ctl.on_odometry(0.55, (0.0, 0.0, 1.0), 0.0)  # odometry fresh, image 0.55 s old
    stale = ctl.tick(0.55)
    assert stale.stop_reason == STALE_IMAGE
    np.testing.assert_array_equal(stale.velocity, np.zeros(3))
    ctl.on_image(1.0, frame(2))  # image fresh again, odometry 0.51 s old
    assert ctl.tick(1.06).stop_reason == STALE_ODOM
    fed(ctl, 1.2)
    assert ctl.tick(1.2).stop_reason is None
    assert len(policy.calls) == 2  # the policy is never asked while stopped


def test_no_goal_stops_until_one_is_set():
    ctl = PolicyController(RecordingPolicy())
    fed(ctl, 0.0)
    assert ctl.tick(0.0).stop_reason == NO_GOAL
    ctl.set_goal(GOAL)
    assert ctl.tick(0.0).stop_reason is None
    with pytest.raises(ConfigError, match="three finite numbers"):
        ctl.set_goal((1.0, math.nan, 0.0))


def test_goal_reached_stops_and_holds_until_a_new_goal():
    ctl = PolicyController(RecordingPolicy(), goal=GOAL, arrive_radius_m=0.4)
    fed(ctl, 0.0, position=(2.5, 0.0, 1.0))  # 0.5 m away
    assert ctl.tick(0.0).stop_reason is None
    fed(ctl, 0.2, position=(2.7, 0.1, 1.0))  # 0.32 m away
    reached = ctl.tick(0.2)
    assert reached.stop_reason == GOAL_REACHED and reached.distance_m == pytest.approx(math.hypot(0.3, 0.1))
    np.testing.assert_array_equal(reached.velocity, np.zeros(3))
    fed(ctl, 0.4, position=(2.0, 0.0, 1.0))  # drifted out of the radius: still stopped
    assert ctl.tick(0.4).stop_reason == GOAL_REACHED
    ctl.set_goal(GOAL)  # the same goal again changes nothing
    assert ctl.tick(0.4).stop_reason == GOAL_REACHED
    ctl.set_goal((-3.0, 0.0, -0.5))
    assert ctl.tick(0.4).stop_reason is None
    ctl.set_goal(GOAL)  # back to the first goal, now 1 m away: a new mission, not the reached one
    assert ctl.tick(0.4).stop_reason is None


def test_non_finite_policy_action_commands_zero_velocity():
    ctl = PolicyController(RecordingPolicy(action=(0.0, math.nan, 0.0)), goal=GOAL)
    fed(ctl, 0.0)
    cmd = ctl.tick(0.0)
    assert cmd.stop_reason == BAD_ACTION
    np.testing.assert_array_equal(cmd.velocity, np.zeros(3))


def test_command_is_the_simulators_mapping_of_the_clipped_action():
    ctl = PolicyController(RecordingPolicy(action=(1.7, -0.25, 0.75)), goal=GOAL)
    fed(ctl, 0.0)
    cmd = ctl.tick(0.0)
    np.testing.assert_allclose(cmd.action, [1.0, -0.25, 0.75])
    expected = action_to_command(torch.tensor([[1.0, -0.25, 0.75]]))[0].numpy()
    np.testing.assert_allclose(cmd.velocity, expected)
    np.testing.assert_allclose(cmd.velocity, [0.3, -0.075, 0.225], atol=1e-7)


def test_stack_restarts_after_a_stop_so_frames_never_span_a_gap():
    policy = RecordingPolicy()
    ctl = PolicyController(policy, goal=GOAL)
    fed(ctl, 0.0, value=10)
    ctl.tick(0.0)
    fed(ctl, 0.2, value=20)
    ctl.tick(0.2)
    ctl.tick(1.0)  # stale: stop
    fed(ctl, 1.1, value=30)
    ctl.tick(1.1)
    second, after_gap = policy.calls[1][0], policy.calls[2][0]
    np.testing.assert_array_equal(second, np.concatenate([frame(10), frame(10), frame(20)]))
    np.testing.assert_array_equal(after_gap, np.concatenate([frame(30)] * 3))


def test_policy_metadata_is_checked():
    with pytest.raises(ConfigError, match="RGB camera only"):
        PolicyController(RecordingPolicy(algo="depth-cuprl"))
    with pytest.raises(ConfigError, match="lacks control_dt_s"):
        policy = RecordingPolicy()
        del policy.metadata["control_dt_s"]
        PolicyController(policy)
    with pytest.raises(ConfigError, match="pose mode"):
        PolicyController(RecordingPolicy(pose="euler"))


# ---------------------------------------------------------------------- frame stack and pose vs the env
@pytest.fixture
def vector_env(make_vec):
    """``vector_env(**kwargs)``: the native vector env, N = 1, on pool4 (its tensor path has the frames)."""

    def make(**kwargs) -> HUAUVNavVectorEnv:
        return make_vec(1, world="pool4", image_size=PX, dynamics="kinematic", **kwargs)

    return make


def test_frame_stack_order_equals_the_envs(vector_env):
    env = vector_env(frame_stack=3)
    obs, _ = env.reset_tensor(seed=3)
    stack = FrameStack(3)
    rng = np.random.default_rng(0)
    for step in range(6):
        newest = obs.rgb_frame[0].numpy()
        # The frame as it travels: rgb8 bytes in a sensor_msgs/Image, back to (3, H, W).
        data = np.ascontiguousarray(newest.transpose(1, 2, 0)).tobytes()
        got = stack.push(contract.image_to_frame(data, PX, PX, "rgb8", 3 * PX))
        np.testing.assert_array_equal(got, obs.rgb[0].numpy(), err_msg=f"step {step}")
        np.testing.assert_array_equal(got[-3:], newest)  # newest last, channels R, G, B
        obs, *_ = env.step_tensor(rng.uniform(-0.3, 0.3, (1, 3)).astype(np.float32))


def test_pose_vector_equals_the_envs_for_the_same_state(vector_env):
    for mode in task.POSE_MODES:
        env = vector_env(pose=mode)
        obs, info = env.reset_tensor(seed=11)
        rng = np.random.default_rng(1)
        for _ in range(5):
            body = env._state.body
            yaw = float(body.yaw[0])
            q = contract.quaternion_from_yaw(yaw)  # through the Odometry message's quaternion
            vx, vy, vz = (float(v) for v in body.vel[0])  # and its body-frame twist
            linear = (math.cos(yaw) * vx + math.sin(yaw) * vy, math.cos(yaw) * vy - math.sin(yaw) * vx, vz)
            pose = contract.pose_from_odometry(
                info["position"][0],
                contract.yaw_from_quaternion(*q),
                info["goal"][0],
                mode,
                linear,
                float(body.yaw_rate[0]),
            )
            assert pose.dtype == np.float32
            np.testing.assert_allclose(pose, obs.pose[0].numpy(), rtol=1e-5, atol=1e-5)
            obs, _, _, _, info = env.step_tensor(rng.uniform(-1, 1, (1, 3)).astype(np.float32))


def test_paper_vel_pose_without_the_twist_is_refused():
    with pytest.raises(ConfigError, match="twist"):
        contract.pose_from_odometry((0.0, 0.0, 1.0), 0.0, (2.0, 0.0, 1.0), "paper_vel")


def test_controller_passes_the_odometry_twist_to_a_paper_vel_policy():
    policy = RecordingPolicy(pose="paper_vel")
    ctl = PolicyController(policy, goal=(2.0, 0.0, 1.0))
    ctl.on_image(0.0, frame(10))
    ctl.on_odometry(0.0, (0.0, 0.0, 1.0), math.pi / 2, (0.3, -0.1, 0.05), 0.2)
    ctl.tick(0.0)
    _, pose = policy.calls[-1]
    np.testing.assert_allclose(pose[4:], [0.3, -0.1, 0.05, 0.2], rtol=0, atol=1e-6)
    with pytest.raises(ConfigError, match="not finite"):
        ctl.on_odometry(0.1, (0.0, 0.0, 1.0), 0.0, (math.nan, 0.0, 0.0), 0.0)


def test_controller_feeds_the_policy_the_envs_observation(vector_env):
    env = vector_env()
    obs, info = env.reset_tensor(seed=5)
    policy = RecordingPolicy(image_size=PX)
    ctl = PolicyController(policy, goal=info["goal"][0])
    for step in range(4):
        t = 0.2 * step
        ctl.on_image(t, obs.rgb_frame[0].numpy())
        ctl.on_odometry(t, info["position"][0], float(env._state.body.yaw[0]))
        ctl.tick(t)
        rgb, pose = policy.calls[-1]
        np.testing.assert_array_equal(rgb, obs.rgb[0].numpy())
        np.testing.assert_allclose(pose, obs.pose[0].numpy(), rtol=1e-5, atol=1e-5)
        obs, _, _, _, info = env.step_tensor(np.array([[0.0, 0.2, 0.0]], dtype=np.float32))


# ---------------------------------------------------------------------- conventions and conversions
def test_quaternion_yaw_round_trip_and_sign():
    for yaw in (-3.0, -1.0, 0.0, 0.5, 2.39, math.pi):
        assert contract.yaw_from_quaternion(*contract.quaternion_from_yaw(yaw)) == pytest.approx(yaw)
    # 90 deg counter-clockwise about +z (ENU: from east to north) is yaw +pi/2.
    s = math.sqrt(0.5)
    assert contract.yaw_from_quaternion(0.0, 0.0, s, s) == pytest.approx(math.pi / 2)


def test_positive_yaw_rate_turns_counter_clockwise_in_the_sim(make_sim):
    sim = make_sim("empty", "kinematic", disturbances=False, task={"scenario": "air-water"})
    state, _ = sim.init_state(torch.tensor([0]))
    yaw0 = float(state.body.yaw[0])
    action = contract.velocity_to_action(0.0, 0.3, 0.0)
    for _ in range(5):
        state, _ = sim.step(state, torch.from_numpy(action)[None])
    assert float(state.body.yaw[0]) > yaw0 + 0.1


def test_velocity_to_action_inverts_the_simulators_mapping():
    lim = CommandLimits()
    for velocity in ([0.0, 0.0, 0.0], [0.3, 0.3, -0.3], [0.1, -0.2, 0.05]):
        action = contract.velocity_to_action(*velocity)
        np.testing.assert_allclose(contract.action_to_velocity(action), velocity, atol=1e-7)
    np.testing.assert_array_equal(contract.ZERO_VELOCITY_ACTION, [-1.0, 0.0, 0.0])
    # Beyond the limits: clipped; backwards and non-finite: zero on that axis.
    np.testing.assert_allclose(contract.velocity_to_action(1.0, -5.0, 2.0), [1.0, -1.0, 1.0])
    np.testing.assert_allclose(contract.velocity_to_action(-0.2, math.inf, math.nan, lim), [-1.0, 0.0, 0.0])


@pytest.mark.parametrize("encoding", ["rgb8", "bgr8", "rgba8", "bgra8"])
def test_image_encodings_come_back_as_rgb_frames(encoding):
    rgb = np.random.default_rng(0).integers(0, 256, (5, 7, 3), dtype=np.uint8)
    channels = {"rgb8": rgb, "bgr8": rgb[..., ::-1]}.get(encoding)
    if channels is None:
        alpha = np.full((5, 7, 1), 255, np.uint8)
        channels = np.concatenate([rgb if encoding == "rgba8" else rgb[..., ::-1], alpha], -1)
    width_bytes = 7 * channels.shape[-1]
    padded = np.zeros((5, width_bytes + 3), np.uint8)  # rows padded beyond the pixels (step > width)
    padded[:, :width_bytes] = channels.reshape(5, -1)
    got = contract.image_to_frame(padded.tobytes(), 5, 7, encoding, width_bytes + 3)
    np.testing.assert_array_equal(got, rgb.transpose(2, 0, 1))


def test_bad_images_are_rejected_with_the_accepted_encodings():
    with pytest.raises(ConfigError, match="rgb8, bgr8"):
        contract.image_to_frame(b"\0" * 12, 2, 2, "mono8", 2)
    with pytest.raises(ConfigError, match="does not hold"):
        contract.image_to_frame(b"\0" * 11, 2, 2, "rgb8", 6)


def test_fit_frame_crops_to_square_and_area_resamples():
    tall = np.zeros((3, 8, 4), np.uint8)
    tall[:, 2:6] = 200  # the centre square
    np.testing.assert_array_equal(contract.fit_frame(tall, 2), np.full((3, 2, 2), 200, np.uint8))
    same = frame(3)
    assert contract.fit_frame(same, PX) is same
    checker = (np.indices((4, 4)).sum(0) % 2 * 200).astype(np.uint8)[None].repeat(3, 0)
    np.testing.assert_array_equal(contract.fit_frame(checker, 2), np.full((3, 2, 2), 100, np.uint8))


# ---------------------------------------------------------------------- the simulated robot (no ROS)
def robot_args(**over) -> argparse.Namespace:
    args = dict(
        world="empty",
        scenario="air-water",
        goal=None,
        start=None,
        dynamics="kinematic",
        image_size=PX,
        water="default",
        ctrl_dt_s=0.2,
        seed=0,
        cmd_timeout_s=0.5,
    )
    args.update(over)
    return argparse.Namespace(**args)


def test_sim_robot_obeys_commands_and_stops_when_they_go_stale():
    robot = build_robot(robot_args(start=(0.0, 0.0, 1.0, 0.0), goal=(3.0, 0.0, 1.0)))
    assert robot.goal == (3.0, 0.0, 1.0)
    np.testing.assert_array_equal(robot.action(0.0), contract.ZERO_VELOCITY_ACTION)  # nothing arrived yet
    robot.set_command(0.0, 0.3, 0.0, 0.0)
    for k in range(5):
        robot.step(0.2 * k)  # the command drives the steps at 0, 0.2 and 0.4 s; at 0.6 s it is stale
    x_moving = robot.odometry()["position"][0]
    assert x_moving > 0.05
    np.testing.assert_array_equal(robot.action(0.51), contract.ZERO_VELOCITY_ACTION)
    for k in range(10):
        robot.step(1.0 + 0.2 * k)
    odom = robot.odometry()
    assert abs(odom["linear"][0]) < 1e-3  # stopped
    pose = contract.pose_from_odometry(
        odom["position"], contract.yaw_from_quaternion(*odom["orientation"]), robot.goal
    )
    np.testing.assert_allclose(pose, robot.result.pose[0].numpy(), rtol=1e-5, atol=1e-5)


def test_sim_robot_twist_is_in_the_body_frame():
    robot = build_robot(robot_args(start=(0.0, 0.0, 1.0, math.pi / 2)))  # facing north (+y)
    robot.set_command(0.0, 0.3, 0.0, 0.1)
    for _ in range(5):
        robot.step(0.0)
    odom = robot.odometry()
    world_vel = robot.state.body.vel[0].numpy()
    assert world_vel[1] > 0.2 and abs(world_vel[0]) < 1e-3  # moving north
    assert odom["linear"][0] == pytest.approx(float(world_vel[1]), abs=1e-6)  # ... which is body forward
    assert odom["linear"][2] > 0.05


def test_sim_robot_restarts_after_a_collision_and_checks_its_start(vector_env):
    robot = build_robot(robot_args(start=(3.7, 0.0, 1.0, 0.0)))  # 1.2 m from the east wall, facing it
    robot.set_command(0.0, 0.3, 0.0, 0.0)
    events = []
    while "collided" not in events and len(events) < 30:
        events.append(robot.step(0.0)[0])
    assert events[-1] == "collided" and robot.collisions == 1
    np.testing.assert_allclose(robot.odometry()["position"], (3.7, 0.0, 1.0), atol=1e-6)  # back at the start
    assert robot.result.distance[0] == pytest.approx(math.dist((3.7, 0.0, 1.0), robot.goal), abs=1e-5)
    with pytest.raises(ConfigError, match="from the nearest wall"):
        build_robot(robot_args(start=(4.5, 0.0, 1.0, 0.0)))
    with pytest.raises(ConfigError, match="SimRobot needs"):
        SimRobot(vector_env().sim)


# ---------------------------------------------------------------------- import and CLI
def test_missing_ros_module_names_the_install_script():
    with pytest.raises(_rospy.RosUnavailableError, match="scripts/install_ros.sh"):
        _rospy._import("cuprl_no_such_ros_package.msg")


@pytest.mark.parametrize("command", ["ros-node", "ros-sim"])
def test_ros_commands_have_help(command, capsys):
    with pytest.raises(SystemExit) as exc:
        main([command, "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert "usage: cuprl" in out and topics.CMD_VEL_TOPIC.split("/")[-1] in out
