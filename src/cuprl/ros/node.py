"""``cuprl ros-node``: run an exported cuprl policy on a vehicle over ROS 1.

Subscribes to the camera image and the odometry (and the goal topic), keeps the env's 3-frame RGB stack,
computes the env's pose vector towards the goal and publishes ``geometry_msgs/Twist`` on cmd_vel at the
control rate (the model's ``control_dt_s``: 5 Hz for the 0.2 s default). Topic names default to the
Hydrone ones of the original system (:mod:`cuprl.ros.contract`). The logic, safety stops included, is
:class:`cuprl.ros.contract.PolicyController`; this module only wires it to rospy.

Goal: ``--goal X Y Z``, or the private parameter ``~goal`` (``[x, y, z]``), or any message on the goal
topic (``geometry_msgs/PointStamped``, world frame; a later message replaces the goal).

Safe behaviour: zero velocity while the image or odometry is older than 0.5 s (or missing), without a
goal, once the goal is reached (until a different goal arrives), when the policy returns a non-finite
action, and on shutdown (SIGINT / SIGTERM / rosnode kill). The node's state (``acting`` or the stop
reason) is published, latched, on ``~status`` (``std_msgs/String``) whenever it changes.
"""

from __future__ import annotations

import argparse
import threading
import time

import numpy as np

from cuprl.errors import ConfigError
from cuprl.ros import contract

ACTING = "acting"


class PolicyNode:
    """The controller's ROS side: subscribers feed it, a rate loop publishes its commands.

    Args:
        ros: :func:`cuprl.ros._rospy.load`'s namespace; ``rospy.init_node`` must have been called.
        controller: the policy's logic.
        args: the ``ros-node`` options (topics and rate).
    """

    def __init__(self, ros, controller: contract.PolicyController, args: argparse.Namespace) -> None:
        self.ros, self.rospy, self.controller = ros, ros.rospy, controller
        self.rate_hz = args.rate_hz if args.rate_hz is not None else 1.0 / controller.spec.control_dt_s
        if not self.rate_hz > 0:
            raise ConfigError(f"--rate-hz={args.rate_hz} must be > 0")
        self._lock = threading.Lock()
        self._status: str | None = None
        rospy = self.rospy
        self.cmd_pub = rospy.Publisher(args.cmd_topic, ros.geometry_msgs.Twist, queue_size=1)
        self.status_pub = rospy.Publisher("~status", ros.std_msgs.String, queue_size=1, latch=True)
        rospy.Subscriber(
            args.image_topic, ros.sensor_msgs.Image, self._on_image, queue_size=1, buff_size=2**24
        )
        rospy.Subscriber(args.odom_topic, ros.nav_msgs.Odometry, self._on_odom, queue_size=1)
        rospy.Subscriber(args.goal_topic, ros.geometry_msgs.PointStamped, self._on_goal, queue_size=1)
        rospy.on_shutdown(self.stop)

    # ------------------------------------------------------------------ callbacks (rospy's threads)
    def _on_image(self, msg) -> None:
        try:
            frame = contract.image_to_frame(msg.data, msg.height, msg.width, msg.encoding, msg.step)
        except ConfigError as exc:  # the image then goes stale and the vehicle stops
            self.rospy.logerr_throttle(5.0, f"cuprl ros-node: ignoring camera image: {exc}")
            return
        with self._lock:
            self.controller.on_image(self.rospy.get_time(), frame)

    def _on_odom(self, msg) -> None:
        p, q = msg.pose.pose.position, msg.pose.pose.orientation
        v, w = msg.twist.twist.linear, msg.twist.twist.angular
        yaw = contract.yaw_from_quaternion(q.x, q.y, q.z, q.w)
        try:
            with self._lock:
                self.controller.on_odometry(self.rospy.get_time(), (p.x, p.y, p.z), yaw, (v.x, v.y, v.z), w.z)
        except ConfigError as exc:  # the odometry then goes stale and the vehicle stops
            self.rospy.logerr_throttle(5.0, f"cuprl ros-node: ignoring odometry: {exc}")

    def _on_goal(self, msg) -> None:
        goal = (msg.point.x, msg.point.y, msg.point.z)
        try:
            with self._lock:
                self.controller.set_goal(goal)
        except ConfigError as exc:
            self.rospy.logerr(f"cuprl ros-node: ignoring goal message: {exc}")

    # ------------------------------------------------------------------ the loop
    def spin(self) -> None:
        """Publish one command per control period until ROS shuts down."""
        rospy = self.rospy
        rate = rospy.Rate(self.rate_hz)
        try:
            while not rospy.is_shutdown():
                with self._lock:
                    command = self.controller.tick(rospy.get_time())
                self.cmd_pub.publish(self._twist(command.velocity))
                self._report(command)
                try:
                    rate.sleep()
                except rospy.ROSTimeMovedBackwardsException:
                    continue
        except rospy.ROSInterruptException:
            pass
        finally:
            self.stop()

    def stop(self) -> None:
        """Command zero velocity (the shutdown hook, which runs before rospy closes the topics; and on an
        error in the loop)."""
        if self.rospy.is_shutdown():
            return  # the hook has already run and the topics are closed
        self.cmd_pub.publish(self._twist(np.zeros(3)))
        time.sleep(0.1)  # let the publisher's thread send it before rospy tears the connections down

    def _twist(self, velocity: np.ndarray):
        twist = self.ros.geometry_msgs.Twist()
        twist.linear.x, twist.angular.z, twist.linear.z = (float(v) for v in velocity)
        return twist

    def _report(self, command: contract.Command) -> None:
        status = ACTING if command.stop_reason is None else command.stop_reason
        if status != self._status:
            self._status = status
            where = "" if command.distance_m is None else f" (distance to goal {command.distance_m:.2f} m)"
            self.rospy.loginfo(f"cuprl ros-node: {status}{where}")
            self.status_pub.publish(self.ros.std_msgs.String(data=status))


def _load_policy(path: str, threads: int):
    from cuprl.deploy import load_policy

    return load_policy(path, num_threads=threads if threads > 0 else None)


def serve(ros, args: argparse.Namespace) -> int:
    """``cuprl ros-node`` once ROS is loaded: load the policy, connect to the master, control until shutdown.

    Args:
        ros: :func:`cuprl.ros._rospy.load`'s namespace. args: the command's options
            (:mod:`cuprl.commands.ros_node`).
    """
    policy = _load_policy(args.model, args.threads)
    controller = contract.PolicyController(
        policy, goal=args.goal, stale_after_s=args.stale_after_s, arrive_radius_m=args.arrive_radius_m
    )
    rospy = ros.rospy
    rospy.init_node(args.name, anonymous=False)
    if rospy.has_param("~goal"):
        if args.goal is not None:
            raise ConfigError(
                f"both --goal and the ROS parameter {rospy.resolve_name('~goal')} are set; give one"
            )
        controller.set_goal(rospy.get_param("~goal"))
    node = PolicyNode(ros, controller, args)
    spec = controller.spec
    rospy.loginfo(
        f"cuprl ros-node: {args.model} ({policy.metadata.get('algo', '?')}, {spec.image_size} px, "
        f"{spec.frame_stack} frames, pose {spec.pose}) at {node.rate_hz:.3g} Hz; goal {controller.goal}"
    )
    if abs(node.rate_hz * spec.control_dt_s - 1.0) > 1e-6:
        rospy.logwarn(
            f"cuprl ros-node: --rate-hz {node.rate_hz} differs from the model's control period "
            f"{spec.control_dt_s} s; the policy was trained at {1.0 / spec.control_dt_s:.3g} Hz"
        )
    node.spin()
    return 0
