"""The ROS 1 topic names, frames, message encodings and the staleness limit of the cuprl contract.

Plain constants (no torch, no ROS), so the command line can show them as defaults at once; the logic
that uses them is :mod:`cuprl.ros.contract`.
"""

from __future__ import annotations

NAMESPACE = "/hydrone_aerial_underwater"
IMAGE_TOPIC = f"{NAMESPACE}/camera/rgb/image_raw"
"""``sensor_msgs/Image``, rgb8 (bgr8, rgba8, bgra8 accepted), row 0 at the top, column 0 at the left."""
ODOM_TOPIC = f"{NAMESPACE}/ground_truth/odometry"
"""``nav_msgs/Odometry``: pose in the ENU world frame; twist in the body frame (child_frame_id)."""
CMD_VEL_TOPIC = f"{NAMESPACE}/cmd_vel"
"""``geometry_msgs/Twist`` in the body frame (module docstring)."""
GOAL_TOPIC = f"{NAMESPACE}/goal"
"""``geometry_msgs/PointStamped`` in the world frame, latched (ours: the original system had none)."""
WORLD_FRAME, BODY_FRAME, CAMERA_FRAME = "world", "base_link", "camera_link"

STALE_AFTER_S = 0.5
"""Inputs older than this stop the vehicle (issue 6)."""

IMAGE_ENCODINGS = {
    "rgb8": (3, (0, 1, 2)),
    "bgr8": (3, (2, 1, 0)),
    "rgba8": (4, (0, 1, 2)),
    "bgra8": (4, (2, 1, 0)),
}
"""Accepted ``sensor_msgs/Image`` encodings: bytes per pixel and the positions of R, G, B."""
