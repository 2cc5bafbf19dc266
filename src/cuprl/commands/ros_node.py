"""``cuprl ros-node``: an exported policy on a vehicle over ROS 1 (:mod:`cuprl.ros.node`)."""

from __future__ import annotations

import argparse

from cuprl.commands.options import add_threads, add_topic_arguments, torch_threads
from cuprl.ros.topics import STALE_AFTER_S

HELP = "run an exported policy on a vehicle over ROS 1: camera + odometry in, cmd_vel out"
DESCRIPTION = (
    "Run the policy file --model (cuprl export) as a ROS 1 node: subscribe to the camera image and the "
    "odometry, keep the 3-frame RGB stack, compute the pose vector towards the goal (--goal, the ~goal "
    "parameter or the goal topic) and publish geometry_msgs/Twist on the cmd_vel topic at the model's "
    "control rate. Zero velocity when the image or odometry is older than --stale-after-s, without a goal, "
    "once the goal is reached, and on shutdown. Needs a ROS master (ROS_MASTER_URI) and ROS 1 "
    "(bash scripts/install_ros.sh). See docs/deployment.md."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The ``cuprl ros-node`` options."""
    parser.add_argument(
        "--model", required=True, help="policy file written by cuprl export (ONNX or TorchScript)"
    )
    parser.add_argument(
        "--goal",
        nargs=3,
        type=float,
        metavar=("X", "Y", "Z"),
        help="goal in m, world frame (ENU); else the ~goal parameter or the goal topic",
    )
    add_topic_arguments(parser)
    parser.add_argument(
        "--rate-hz", type=float, help="control rate (default: 1 / the model's control_dt_s, 5 Hz at 0.2 s)"
    )
    parser.add_argument(
        "--stale-after-s",
        type=float,
        default=STALE_AFTER_S,
        help=f"stop when an input is older than this (default {STALE_AFTER_S})",
    )
    parser.add_argument(
        "--arrive-radius-m", type=float, default=0.4, help="goal reached within this (default 0.4, paper)"
    )
    parser.add_argument("--name", default="cuprl_policy", help="ROS node name (default cuprl_policy)")
    add_threads(parser, default=1)


def run(args: argparse.Namespace) -> int:
    """Load ROS first (a missing ROS is the likelier, cheaper failure), then the policy, and serve."""
    from cuprl.ros import _rospy
    from cuprl.ros.node import serve

    ros = _rospy.load()
    with torch_threads(args.threads):
        return serve(ros, args)
