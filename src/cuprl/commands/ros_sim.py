"""``cuprl ros-sim``: the simulator as a ROS 1 robot (:mod:`cuprl.ros.sim_robot`)."""

from __future__ import annotations

import argparse

from cuprl.commands.options import add_threads, add_topic_arguments, torch_threads
from cuprl.ros.topics import STALE_AFTER_S
from cuprl.sim.water import WATER_PRESETS
from cuprl.sim.world import SCENARIOS

HELP = "the simulator as a ROS 1 robot: publishes camera and odometry, obeys cmd_vel"
DESCRIPTION = (
    "Run one simulated vehicle in --world in real time as a ROS 1 robot: every --ctrl-dt-s publish the "
    "camera image (sensor_msgs/Image rgb8), the odometry (nav_msgs/Odometry) and the goal "
    "(geometry_msgs/PointStamped, latched) on the Hydrone topics, and step with the latest cmd_vel "
    "(geometry_msgs/Twist; zero velocity when none arrived for --cmd-timeout-s). Start and goal from the "
    "world's --scenario, or --start / --goal. Needs a ROS master (ROS_MASTER_URI) and ROS 1 "
    "(bash scripts/install_ros.sh). See docs/deployment.md."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The ``cuprl ros-sim`` options."""
    parser.add_argument("--world", required=True, help="shipped world name or world file")
    parser.add_argument(
        "--scenario",
        choices=SCENARIOS,
        default="air-water",
        help="the world's start and goal (default: air-water)",
    )
    parser.add_argument(
        "--goal", nargs=3, type=float, metavar=("X", "Y", "Z"), help="goal in m (world frame) instead"
    )
    parser.add_argument(
        "--start",
        nargs=4,
        type=float,
        metavar=("X", "Y", "Z", "YAW"),
        help="start in m and rad instead of the scenario's (no jitter)",
    )
    parser.add_argument(
        "--dynamics",
        choices=("kinematic", "hydrone"),
        default="kinematic",
        help="vehicle model (default: kinematic, what cuprl train uses unless told otherwise)",
    )
    parser.add_argument("--image-size", type=int, default=100, help="camera pixels, square (default 100)")
    parser.add_argument("--water", choices=sorted(WATER_PRESETS), default="default", help="water preset")
    parser.add_argument("--ctrl-dt-s", type=float, default=0.2, help="control period in s (default 0.2)")
    parser.add_argument("--seed", type=int, default=0, help="episode seed: start jitter, disturbances")
    parser.add_argument(
        "--cmd-timeout-s",
        type=float,
        default=STALE_AFTER_S,
        help=f"zero velocity when no cmd_vel arrived for this long (default {STALE_AFTER_S})",
    )
    add_topic_arguments(parser)
    parser.add_argument("--name", default="cuprl_sim", help="ROS node name (default cuprl_sim)")
    add_threads(parser, default=1)


def run(args: argparse.Namespace) -> int:
    """Load ROS first (the likelier failure), build the robot, and serve until shutdown."""
    from cuprl.ros import _rospy
    from cuprl.ros.sim_robot import build_robot, serve

    ros = _rospy.load()
    with torch_threads(args.threads):
        return serve(ros, build_robot(args), args)
