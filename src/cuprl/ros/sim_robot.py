"""``cuprl ros-sim``: the simulator as a ROS 1 robot, so the policy node runs in closed loop without Gazebo.

Each control period (``--ctrl-dt-s``, 0.2 s) it publishes the current state on the topics of
:mod:`cuprl.ros.contract`, then steps the simulator (:class:`~cuprl.sim.simulator.Simulator`, N = 1) once
with the latest ``cmd_vel`` (converted back to the normalized action; zero velocity when none arrived
within 0.5 s):

- the camera image, ``sensor_msgs/Image`` rgb8, H x W (``--image-size``);
- the odometry, ``nav_msgs/Odometry``: world-frame (ENU) position and yaw quaternion, body-frame twist
  (``linear`` = velocity rotated by -yaw, ``angular.z`` = yaw rate);
- the goal, ``geometry_msgs/PointStamped``, latched, whenever it changes.

Time: wall-clock ROS time, real time (no ``/clock``, leave ``/use_sim_time`` unset). Messages are
stamped with the time the step's outputs were published. If a step takes longer than the control
period, the simulator runs slower than real time and says so once.

Goal: the world's ``--scenario`` (start and goal from the world file, start jittered as in the
evaluation protocol) or ``--goal X Y Z`` (with the scenario's start, or ``--start X Y Z YAW``). A
collision restarts the episode at the start; an arrival is logged and the vehicle stays where it is.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import time
from collections.abc import Sequence

import numpy as np
import torch

from cuprl.errors import ConfigError
from cuprl.ros import contract, topics
from cuprl.sim.dynamics import BodyState, CommandLimits
from cuprl.sim.simulator import SimState, Simulator, StepResult
from cuprl.sim.task import EVENT_ARRIVED, EVENT_COLLIDED

EPISODE_STEPS = 2**62
"""The robot never times out; episodes end only by collision."""


class SimRobot:
    """One simulated vehicle with a velocity-command interface (no ROS: :func:`run` wires it up).

    Args:
        sim: a simulator whose config has a task scenario (start and goal).
        seed: the episode seed (start jitter, disturbances).
        goal: (3,) m world-frame goal instead of the scenario's.
        start: (x, y, z, yaw) m, rad, instead of the scenario's (jittered) start.
        cmd_timeout_s: a command older than this is replaced by zero velocity.

    Raises:
        ConfigError: a start or goal outside the arena or too close to an obstacle.
    """

    def __init__(
        self,
        sim: Simulator,
        seed: int = 0,
        goal: Sequence[float] | None = None,
        start: Sequence[float] | None = None,
        cmd_timeout_s: float = contract.STALE_AFTER_S,
    ) -> None:
        if sim.cfg.task.scenario is None:
            raise ConfigError("SimRobot needs a simulator with a task scenario (air-water or water-air)")
        self.sim = sim
        self.cmd_timeout_s = cmd_timeout_s
        self.limits = CommandLimits()
        self._goal = None if goal is None else torch.tensor([list(map(float, goal))])
        self._start = None if start is None else tuple(map(float, start))
        if self._goal is not None:
            self._check_point("goal", self._goal, 0.0)
        if self._start is not None:
            self._check_point("start", torch.tensor([self._start[:3]]), sim.cfg.task.collision_radius_m)
        self.state = self._override(sim.init_state(torch.tensor([seed]))[0])
        self.result = self._observe(self.state)
        self._command = np.zeros(3)
        self._command_t: float | None = None
        self.collisions = 0
        self.arrivals = 0
        self._inside_goal = False

    # ------------------------------------------------------------------ inputs
    def set_command(self, t_s: float, forward_mps: float, yaw_rate_rps: float, vertical_mps: float) -> None:
        """The latest velocity command (body frame, :mod:`cuprl.ros.contract`), received at ``t_s``."""
        self._command = np.array([forward_mps, yaw_rate_rps, vertical_mps], dtype=np.float64)
        self._command_t = t_s

    def action(self, now_s: float) -> np.ndarray:
        """The normalized action (3,) the next step uses: the latest command, or zero velocity if stale."""
        if self._command_t is None or now_s - self._command_t > self.cmd_timeout_s:
            return contract.ZERO_VELOCITY_ACTION.copy()
        return contract.velocity_to_action(*self._command, limits=self.limits)

    # ------------------------------------------------------------------ stepping
    def step(self, now_s: float) -> tuple[str, StepResult]:
        """Advance one control period; returns the step's event name and outputs (after any restart)."""
        state, res = self.sim.step(self.state, torch.from_numpy(self.action(now_s))[None])
        event = int(res.event[0])
        if event == EVENT_COLLIDED:
            self.collisions += 1
            state = self._override(self.sim.reset(state, torch.ones(1, dtype=torch.bool))[0])
            res = self._observe(state)
        arrived = event == EVENT_ARRIVED
        # A vehicle holding still inside the goal radius "arrives" every step; count the first one only.
        first_arrival, self._inside_goal = arrived and not self._inside_goal, arrived
        self.arrivals += int(first_arrival)
        self.state, self.result = state, res
        return ("collided" if event == EVENT_COLLIDED else "arrived" if first_arrival else "none"), res

    # ------------------------------------------------------------------ outputs
    @property
    def goal(self) -> tuple[float, float, float]:
        return tuple(float(v) for v in self.state.goal[0])

    def image(self) -> np.ndarray:
        """The camera image after the last step, (H, W, 3) uint8 RGB (row 0 at the top)."""
        return np.ascontiguousarray(self.result.frames.rgb[0].permute(1, 2, 0).numpy())

    def odometry(self) -> dict[str, tuple[float, ...]]:
        """Position (m), quaternion (x, y, z, w), body-frame velocity (m/s) and yaw rate (rad/s)."""
        body = self.state.body
        yaw = float(body.yaw[0])
        vx, vy, vz = (float(v) for v in body.vel[0])
        c, s = math.cos(yaw), math.sin(yaw)
        return {
            "position": tuple(float(v) for v in body.pos[0]),
            "orientation": contract.quaternion_from_yaw(yaw),
            "linear": (c * vx + s * vy, -s * vx + c * vy, vz),
            "angular": (0.0, 0.0, float(body.yaw_rate[0])),
        }

    # ------------------------------------------------------------------ internals
    def _override(self, state: SimState) -> SimState:
        """The state with ``--start`` / ``--goal`` applied to a freshly reset episode."""
        if self._start is not None:
            x, y, z, yaw = self._start
            body = BodyState.at_rest(torch.tensor([[x, y, z]]), torch.tensor([yaw]))
            body = dataclasses.replace(body, wind=state.body.wind, current=state.body.current)
            state = dataclasses.replace(state, body=body)
        if self._goal is not None:
            state = dataclasses.replace(state, goal=self._goal.clone())
        dist = (state.goal - state.body.pos).norm(dim=-1)
        return dataclasses.replace(state, prev_dist=dist)

    def _observe(self, state: SimState) -> StepResult:
        """The outputs (camera, pose, distance) of ``state`` as it is (a reset of no row renders them)."""
        return self.sim.reset(state, torch.zeros(1, dtype=torch.bool))[1]

    def _check_point(self, name: str, point: torch.Tensor, clearance_m: float) -> None:
        clear = float(self.sim.geometry.sdf(point)[0])
        if not clear > clearance_m:
            where = tuple(round(float(v), 3) for v in point[0])
            raise ConfigError(
                f"--{name} {where} is {clear:.2f} m from the nearest wall or obstacle of world "
                f"'{self.sim.world.name}'; it must be more than {clearance_m} m away and inside the arena"
            )


# ---------------------------------------------------------------------- the command
def build_robot(args: argparse.Namespace) -> SimRobot:
    """The :class:`SimRobot` the ``ros-sim`` options describe."""
    from cuprl.envs.huauv_nav import build_config
    from cuprl.sim.simulator import SimConfig

    base = SimConfig(ctrl_dt_s=args.ctrl_dt_s, max_episode_steps=EPISODE_STEPS)
    cfg = build_config(
        base,
        args.world,
        dynamics=args.dynamics,
        scenario=args.scenario,
        image_size=args.image_size,
        water=args.water,
    )
    return SimRobot(
        Simulator(cfg), args.seed, goal=args.goal, start=args.start, cmd_timeout_s=args.cmd_timeout_s
    )


def serve(ros, robot: SimRobot, args: argparse.Namespace) -> int:
    """``cuprl ros-sim`` once ROS is loaded: publish camera, odometry and goal at the control rate; obey
    cmd_vel until shutdown.

    Args:
        ros: :func:`cuprl.ros._rospy.load`'s namespace. robot: :func:`build_robot`'s. args: the command's
            options (:mod:`cuprl.commands.ros_sim`).
    """
    rospy = ros.rospy
    rospy.init_node(args.name, anonymous=False)
    image_pub = rospy.Publisher(args.image_topic, ros.sensor_msgs.Image, queue_size=1)
    odom_pub = rospy.Publisher(args.odom_topic, ros.nav_msgs.Odometry, queue_size=1)
    goal_pub = rospy.Publisher(args.goal_topic, ros.geometry_msgs.PointStamped, queue_size=1, latch=True)

    def on_cmd(msg) -> None:
        robot.set_command(rospy.get_time(), msg.linear.x, msg.angular.z, msg.linear.z)

    rospy.Subscriber(args.cmd_topic, ros.geometry_msgs.Twist, on_cmd, queue_size=1)
    goal = ", ".join(f"{v:.3f}" for v in robot.goal)
    rospy.loginfo(
        f"cuprl ros-sim: world {robot.sim.world.name}, {args.dynamics} dynamics, goal ({goal}) m, "
        f"{1.0 / args.ctrl_dt_s:.3g} Hz"
    )
    rate = rospy.Rate(1.0 / args.ctrl_dt_s)
    published_goal = None
    behind = False
    while not rospy.is_shutdown():
        stamp = rospy.Time.now()
        if robot.goal != published_goal:
            published_goal = robot.goal
            goal_pub.publish(_point(ros, stamp, published_goal))
        image_pub.publish(_image(ros, stamp, robot.image()))
        odom_pub.publish(_odometry(ros, stamp, robot.odometry()))
        started = time.perf_counter()
        event, res = robot.step(rospy.get_time())
        if event == "collided":
            rospy.logwarn("cuprl ros-sim: collision; restarting at the start (%d so far)", robot.collisions)
        elif event == "arrived":
            rospy.loginfo("cuprl ros-sim: arrived at the goal (distance %.2f m)", float(res.distance[0]))
        if not behind and time.perf_counter() - started > args.ctrl_dt_s:
            behind = True
            rospy.logwarn(
                "cuprl ros-sim: a step took longer than the control period; running slower than real time"
            )
        try:
            rate.sleep()
        except rospy.ROSInterruptException:
            break
    return 0


def _header(ros, stamp, frame_id: str):
    header = ros.std_msgs.Header()
    header.stamp, header.frame_id = stamp, frame_id
    return header


def _image(ros, stamp, rgb: np.ndarray):
    msg = ros.sensor_msgs.Image()
    msg.header = _header(ros, stamp, topics.CAMERA_FRAME)
    msg.height, msg.width = int(rgb.shape[0]), int(rgb.shape[1])
    msg.encoding, msg.is_bigendian, msg.step = "rgb8", 0, 3 * int(rgb.shape[1])
    msg.data = rgb.tobytes()
    return msg


def _odometry(ros, stamp, odom: dict[str, tuple[float, ...]]):
    msg = ros.nav_msgs.Odometry()
    msg.header = _header(ros, stamp, topics.WORLD_FRAME)
    msg.child_frame_id = topics.BODY_FRAME
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    p.x, p.y, p.z = odom["position"]
    q.x, q.y, q.z, q.w = odom["orientation"]
    lin, ang = msg.twist.twist.linear, msg.twist.twist.angular
    lin.x, lin.y, lin.z = odom["linear"]
    ang.x, ang.y, ang.z = odom["angular"]
    return msg


def _point(ros, stamp, xyz: Sequence[float]):
    msg = ros.geometry_msgs.PointStamped()
    msg.header = _header(ros, stamp, topics.WORLD_FRAME)
    msg.point.x, msg.point.y, msg.point.z = xyz
    return msg
