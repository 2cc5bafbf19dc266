"""The ROS 1 topic contract of a cuprl policy on a vehicle, and its ROS-free logic.

Everything the ``ros-node`` and ``ros-sim`` commands compute lives here as plain functions and one small
controller class, so that it is tested without ROS and shared by both ends of the contract:

- topic names (the Hydrone defaults of the original system) and message conventions;
- camera image -> the env's (3, H, W) frame, and the env's frame stack (oldest first, R, G, B per frame;
  :func:`cuprl.envs.huauv_nav._push_frame` itself);
- odometry + goal -> the env's pose vector (:func:`cuprl.sim.task.pose_vector` itself);
- action <-> velocity command (:func:`cuprl.sim.dynamics.action_to_command` and its inverse);
- the safety rules: zero velocity on stale images or odometry (> 0.5 s), without a goal, and once the
  goal is reached.

Conventions (docs/deployment.md): world frame ENU (x east, y north, z up, water surface at z = 0), SI
units, yaw about +z from +x, counter-clockwise positive, in (-pi, pi]. The body only yaws: its forward
axis is (cos yaw, sin yaw, 0) and its vertical axis is the world's z. ``geometry_msgs/Twist`` on cmd_vel
is in that body frame: ``linear.x`` forward speed (m/s, >= 0), ``linear.z`` vertical speed (m/s, up
positive), ``angular.z`` yaw rate (rad/s, counter-clockwise positive); the other fields are zero.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
import torch

from cuprl.config import check_positive
from cuprl.envs.huauv_nav import _push_frame
from cuprl.errors import ConfigError
from cuprl.ros.topics import IMAGE_ENCODINGS, STALE_AFTER_S
from cuprl.sim import task
from cuprl.sim.dynamics import CommandLimits, action_to_command, wrap_angle

# Stop reasons (the node's status); None means the policy is acting.
WAITING_IMAGE, WAITING_ODOM, STALE_IMAGE, STALE_ODOM = (
    "waiting for an image",
    "waiting for odometry",
    "image stale",
    "odometry stale",
)
NO_GOAL, GOAL_REACHED, BAD_ACTION = "no goal", "goal reached", "policy returned a non-finite action"


# ---------------------------------------------------------------------- images and the frame stack
def image_to_frame(data: bytes, height: int, width: int, encoding: str, step: int) -> np.ndarray:
    """A ``sensor_msgs/Image``'s pixels as the env's frame layout.

    Args:
        data: the message's ``data`` bytes. height, width: px. encoding: see :data:`IMAGE_ENCODINGS`.
        step: bytes per row (may exceed ``width`` x bytes per pixel for padded rows).

    Returns:
        (3, H, W) uint8, channels (R, G, B).

    Raises:
        ConfigError: an unsupported encoding or a size that does not match the data.
    """
    if encoding not in IMAGE_ENCODINGS:
        raise ConfigError(
            f"camera image encoding {encoding!r} is not supported; publish one of "
            f"{', '.join(IMAGE_ENCODINGS)}"
        )
    channels, order = IMAGE_ENCODINGS[encoding]
    if step < width * channels or len(data) < step * height:
        raise ConfigError(
            f"camera image of {len(data)} bytes does not hold {height} rows of step {step} "
            f"(width {width}, {encoding})"
        )
    rows = np.frombuffer(data, dtype=np.uint8, count=step * height).reshape(height, step)
    pixels = rows[:, : width * channels].reshape(height, width, channels)
    return np.ascontiguousarray(pixels[:, :, list(order)].transpose(2, 0, 1))


def fit_frame(frame: np.ndarray, size_px: int) -> np.ndarray:
    """Centre-crop a (3, H, W) frame to a square and area-resample it to ``size_px`` square.

    The policy was trained on square images from a 77 deg horizontal field of view (SPEC §4); a camera
    with another field of view or aspect gives images the policy has not seen, whatever the resampling.
    Frames already of the right size come back unchanged.
    """
    _, h, w = frame.shape
    if h == w == size_px:
        return frame
    from PIL import Image

    side = min(h, w)
    top, left = (h - side) // 2, (w - side) // 2
    square = np.ascontiguousarray(frame[:, top : top + side, left : left + side].transpose(1, 2, 0))
    resized = Image.fromarray(square).resize((size_px, size_px), Image.Resampling.BOX)
    return np.ascontiguousarray(np.asarray(resized).transpose(2, 0, 1))


class FrameStack:
    """The env's RGB frame stack for one vehicle: k frames, oldest first, (R, G, B) per frame.

    Uses the env's own :func:`~cuprl.envs.huauv_nav._push_frame`: the first frame after :meth:`reset` is
    repeated k times, as at an episode start.
    """

    def __init__(self, k: int) -> None:
        if not isinstance(k, int) or k < 1:
            raise ConfigError(f"frame_stack={k!r} must be an integer >= 1")
        self.k = k
        self._stack: torch.Tensor | None = None

    def reset(self) -> None:
        """Start over: the next frame fills the whole stack."""
        self._stack = None

    def push(self, frame: np.ndarray) -> np.ndarray:
        """Append ``frame`` (3, H, W) uint8 as the newest; returns the stack (3k, H, W) uint8 (a copy)."""
        new = torch.from_numpy(np.ascontiguousarray(frame, dtype=np.uint8))[None]
        if self._stack is not None and self._stack.shape[2:] != new.shape[2:]:
            self._stack = None  # the camera changed size: old frames cannot be stacked with new ones
        fresh = torch.tensor([self._stack is None])
        self._stack = _push_frame(self._stack, new, fresh, self.k)
        return self._stack[0].numpy().copy()


# ---------------------------------------------------------------------- pose and commands
def yaw_from_quaternion(x: float, y: float, z: float, w: float) -> float:
    """Yaw (rad, about +z from +x, counter-clockwise positive) of an orientation quaternion (ZYX Euler)."""
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def quaternion_from_yaw(yaw: float) -> tuple[float, float, float, float]:
    """The (x, y, z, w) quaternion of a pure rotation by ``yaw`` rad about +z."""
    return 0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw)


def pose_from_odometry(
    position: Sequence[float],
    yaw: float,
    goal: Sequence[float],
    mode: str = "paper",
    linear: Sequence[float] | None = None,
    yaw_rate: float | None = None,
) -> np.ndarray:
    """The env's pose vector for a vehicle at ``position`` (m, ENU) with ``yaw`` (rad), towards ``goal`` (m).

    Computed by :func:`cuprl.sim.task.pose_vector` itself (float32, like the simulator). ``linear`` (m/s,
    body frame: forward, left, up, as ``nav_msgs/Odometry``'s twist) and ``yaw_rate`` (rad/s) are needed by
    the ``paper_vel`` mode only.

    Returns:
        (4,) ``[d_t, yaw error, pitch to goal, z]`` for ``mode="paper"``, (9,) for ``"ref9"``, (8,) for
        ``"paper_vel"``.

    Raises:
        ConfigError: an unknown mode, or ``paper_vel`` without the twist.
    """
    if mode not in task.POSE_MODES:
        raise ConfigError(f"pose mode {mode!r} is not valid; choose one of {', '.join(task.POSE_MODES)}")
    pos = torch.tensor([list(position)], dtype=torch.float32)
    goal_t = torch.tensor([list(goal)], dtype=torch.float32)
    yaw_t = wrap_angle(torch.tensor([yaw], dtype=torch.float32))
    vel = rate = None
    if mode == "paper_vel":
        if linear is None or yaw_rate is None:
            raise ConfigError(
                "the policy's pose mode 'paper_vel' needs the vehicle's velocity: give the odometry's "
                "body-frame twist (linear and yaw rate)"
            )
        forward, left, up = (float(v) for v in linear)
        c, s = math.cos(yaw), math.sin(yaw)
        vel = torch.tensor([[c * forward - s * left, s * forward + c * left, up]], dtype=torch.float32)
        rate = torch.tensor([float(yaw_rate)], dtype=torch.float32)
    return task.pose_vector(pos, yaw_t, goal_t, mode, vel, rate)[0].numpy()


def action_to_velocity(action: np.ndarray, limits: CommandLimits | None = None) -> np.ndarray:
    """A normalized action (3,) in [-1, 1] -> [forward m/s, yaw rate rad/s, vertical m/s] as the sim maps it.

    Values outside [-1, 1] are clipped, like the simulator does.
    """
    a = torch.as_tensor(np.asarray(action, dtype=np.float32).reshape(1, 3)).clamp(-1.0, 1.0)
    return action_to_command(a, limits)[0].numpy()


def velocity_to_action(
    forward_mps: float, yaw_rate_rps: float, vertical_mps: float, limits: CommandLimits | None = None
) -> np.ndarray:
    """The inverse of :func:`action_to_velocity`: a velocity command -> the action (3,) in [-1, 1].

    Commands beyond the limits are clipped to them (a negative forward speed to 0); a non-finite value
    commands zero velocity on its axis.
    """
    lim = limits if limits is not None else CommandLimits()
    cmd = [forward_mps, yaw_rate_rps, vertical_mps]
    fwd, yaw_rate, vert = (v if math.isfinite(v) else 0.0 for v in cmd)
    action = np.array(
        [2.0 * fwd / lim.max_forward_mps - 1.0, yaw_rate / lim.max_yaw_rate_rps, vert / lim.max_vertical_mps],
        dtype=np.float32,
    )
    return np.clip(action, -1.0, 1.0)


ZERO_VELOCITY_ACTION = velocity_to_action(0.0, 0.0, 0.0)
"""The action that commands zero velocity: [-1, 0, 0] (action 0 would be 0.15 m/s forward)."""


# ---------------------------------------------------------------------- the policy controller
class Policy(Protocol):
    """What :class:`PolicyController` drives (``cuprl.deploy.load_policy`` returns one)."""

    metadata: Mapping[str, Any]

    def act(self, rgb_stack: np.ndarray, pose: np.ndarray) -> np.ndarray:
        """(3k, H, W) uint8 and (P,) float32 -> action (3,) float32 in [-1, 1]."""
        ...


@dataclass(frozen=True)
class PolicySpec:
    """What a policy expects (from its metadata): image side (px), frame stack, pose mode, control period."""

    image_size: int
    frame_stack: int
    pose: str
    control_dt_s: float

    @staticmethod
    def from_metadata(metadata: Mapping[str, Any], source: str = "the model") -> PolicySpec:
        """Raises ConfigError on a missing key or a policy that does not act from RGB."""
        missing = [k for k in ("image_size", "frame_stack", "pose", "control_dt_s") if k not in metadata]
        if missing:
            raise ConfigError(
                f"{source}: metadata lacks {', '.join(missing)}; re-export it with cuprl export"
            )
        policy_input = metadata.get("policy_input")
        if policy_input is None and "algo" in metadata:
            from cuprl.agents.config import ALGORITHMS

            policy_input = ALGORITHMS.get(str(metadata["algo"]), {}).get("policy_input")
        if policy_input not in (None, "rgb"):
            raise ConfigError(
                f"{source}: algo {metadata.get('algo')!r} acts from {policy_input!r}, but the ROS node feeds "
                "the RGB camera only; deploy an RGB policy (cuprl or curl)"
            )
        spec = PolicySpec(
            int(metadata["image_size"]),
            int(metadata["frame_stack"]),
            str(metadata["pose"]),
            float(metadata["control_dt_s"]),
        )
        if spec.pose not in task.POSE_MODES:
            raise ConfigError(f"{source}: pose mode {spec.pose!r}; valid: {', '.join(task.POSE_MODES)}")
        check_positive(f"{source}: control_dt_s", spec.control_dt_s)
        return spec


@dataclass(frozen=True)
class Command:
    """One control tick's output.

    Attributes:
        velocity: (3,) [forward m/s, yaw rate rad/s, vertical m/s]; zeros when stopped.
        stop_reason: None while the policy acts, else why the vehicle is stopped (the module constants).
        action: (3,) the policy's clipped action, or None when stopped.
        distance_m: distance to the goal, or None without odometry or goal.
    """

    velocity: np.ndarray
    stop_reason: str | None
    action: np.ndarray | None
    distance_m: float | None


class PolicyController:
    """The node's logic without ROS: latest inputs in, one velocity command per control tick out.

    Times are seconds on one clock (the node uses ROS time at message arrival). Each :meth:`tick` pushes
    the latest camera frame into the stack, so the stack holds frames one control period apart, as in the
    env, even when the camera is faster.

    Safety: the command is zero velocity while an image or the odometry is missing or older than
    ``stale_after_s``, without a goal, and from the first tick within ``arrive_radius_m`` of the goal
    until a different goal is set. The frame stack restarts after any stop, so frames from before a gap
    are never stacked with frames after it.

    Args:
        policy: see :class:`Policy`.
        goal: (3,) m world-frame goal, or None until :meth:`set_goal`.
        stale_after_s: input age limit (s). arrive_radius_m: goal radius (m; paper: 0.4).
        limits: the action -> velocity mapping's bounds (the simulator's defaults).
    """

    def __init__(
        self,
        policy: Policy,
        goal: Sequence[float] | None = None,
        stale_after_s: float = STALE_AFTER_S,
        arrive_radius_m: float = task.TaskConfig().arrive_radius_m,
        limits: CommandLimits | None = None,
    ) -> None:
        check_positive("stale_after_s", stale_after_s)
        check_positive("arrive_radius_m", arrive_radius_m)
        self.policy = policy
        self.spec = PolicySpec.from_metadata(policy.metadata)
        self.stale_after_s = stale_after_s
        self.arrive_radius_m = arrive_radius_m
        self.limits = limits if limits is not None else CommandLimits()
        self.stack = FrameStack(self.spec.frame_stack)
        self._frame: np.ndarray | None = None
        self._frame_t: float | None = None
        self._position: tuple[float, float, float] | None = None
        self._yaw = 0.0
        self._twist: tuple[float, float, float, float] | None = None
        self._odom_t: float | None = None
        self._goal: tuple[float, float, float] | None = None
        self._reached: tuple[float, float, float] | None = None
        self._stopped = True
        if goal is not None:
            self.set_goal(goal)

    @property
    def goal(self) -> tuple[float, float, float] | None:
        return self._goal

    def set_goal(self, goal: Sequence[float]) -> None:
        """A new world-frame goal (3,) m. A goal different from the reached one releases the goal-reached
        stop; the same goal again (e.g. republished) keeps it."""
        values = tuple(float(v) for v in goal)
        if len(values) != 3 or not all(math.isfinite(v) for v in values):
            raise ConfigError(f"goal={tuple(goal)!r} must be three finite numbers x, y, z in m")
        if values != self._reached:
            self._reached = None
        self._goal = values  # type: ignore[assignment]

    def on_image(self, t_s: float, frame: np.ndarray) -> None:
        """The latest camera frame (3, H, W) uint8 (R, G, B), received at ``t_s``; fitted to the policy."""
        self._frame = fit_frame(frame, self.spec.image_size)
        self._frame_t = t_s

    def on_odometry(
        self,
        t_s: float,
        position: Sequence[float],
        yaw: float,
        linear: Sequence[float] | None = None,
        yaw_rate: float | None = None,
    ) -> None:
        """The latest vehicle position (3,) m and yaw (rad), received at ``t_s``, with the body-frame
        twist (``linear`` (3,) m/s forward, left, up; ``yaw_rate`` rad/s) when the odometry has it (the
        ``paper_vel`` pose needs it).

        Raises:
            ConfigError: a non-finite value (the message is ignored; the odometry goes stale).
        """
        values = (float(position[0]), float(position[1]), float(position[2]), float(yaw))
        twist = None
        if linear is not None and yaw_rate is not None:
            twist = (float(linear[0]), float(linear[1]), float(linear[2]), float(yaw_rate))
        if not all(math.isfinite(v) for v in values + (twist or ())):
            raise ConfigError(
                f"odometry position {tuple(position)} / yaw {yaw} / twist {linear}, {yaw_rate} is not finite"
            )
        self._position, self._yaw, self._twist = values[:3], values[3], twist
        self._odom_t = t_s

    def stop_reason(self, now_s: float) -> str | None:
        """Why the vehicle must not move at ``now_s``, or None."""
        if self._frame_t is None:
            return WAITING_IMAGE
        if self._odom_t is None:
            return WAITING_ODOM
        if now_s - self._frame_t > self.stale_after_s:
            return STALE_IMAGE
        if now_s - self._odom_t > self.stale_after_s:
            return STALE_ODOM
        if self._goal is None:
            return NO_GOAL
        if self._reached == self._goal or self._distance() < self.arrive_radius_m:
            return GOAL_REACHED
        return None

    def tick(self, now_s: float) -> Command:
        """The command for the control period starting at ``now_s``."""
        reason = self.stop_reason(now_s)
        distance = self._distance() if self._position is not None and self._goal is not None else None
        if reason is None:
            if self._stopped:
                self.stack.reset()
            stack = self.stack.push(self._frame)
            linear, rate = (self._twist[:3], self._twist[3]) if self._twist else (None, None)
            pose = pose_from_odometry(self._position, self._yaw, self._goal, self.spec.pose, linear, rate)
            action = np.asarray(self.policy.act(stack, pose), dtype=np.float32).reshape(-1)
            if action.shape != (3,):
                raise ConfigError(f"the policy returned an action of shape {action.shape}; expected (3,)")
            if np.isfinite(action).all():
                action = np.clip(action, -1.0, 1.0)
                self._stopped = False
                return Command(action_to_velocity(action, self.limits), None, action, distance)
            reason = BAD_ACTION
        if reason == GOAL_REACHED:
            self._reached = self._goal  # latched: drifting back out of the radius does not restart
        self._stopped = True
        return Command(np.zeros(3, dtype=np.float32), reason, None, distance)

    def _distance(self) -> float:
        return math.dist(self._position, self._goal)
