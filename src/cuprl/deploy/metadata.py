"""The contract written into every exported policy file: what to feed it and what its outputs mean.

Schema (``format_version`` 1; every key is always present, ``crop`` may be null):

=================== ===============================================================================
key                 value
=================== ===============================================================================
format, format_version  ``"cuprl-policy"``, 1
export_format       ``onnx`` or ``torchscript``
algo, policy_input  the algorithm and its image input (``rgb`` or ``depth``; the graph input's name)
image_size          H = W of the camera frames in px (the raw frames, before any crop)
frame_stack         k, frames per stack
pose, pose_dim      the pose mode (``paper`` / ``ref9``) and P
control_dt_s        s, one control period: the policy is run, and its command held, once per period
inputs, outputs     name, shape (``"batch"`` first), dtype of each graph input and output
frame_stack_order   how the k frames and their channels are laid out in the stack
scaling, crop       the preprocessing done **inside** the graph (uint8 / 255; centre crop or null)
camera              the camera the policy was trained with (size, horizontal FOV, mount)
pose_definition     the world frame and each pose component's name, unit and meaning
policy              which action is output (deterministic tanh(μ))
action              names, units, low, high, the de-normalisation formula, frames
train_world, train_dynamics, checkpoint_step, seed   where the weights come from
cuprl_version, torch_version, exported_at            the exporting software, UTC time
=================== ===============================================================================
"""

from __future__ import annotations

import datetime
from typing import Any

import torch

from cuprl.deploy.runtime import METADATA_FORMAT, ExportError
from cuprl.sim.dynamics import action_to_command

ACTION_NAMES = ("forward_speed", "yaw_rate", "vertical_speed")
ACTION_UNITS = ("m/s", "rad/s", "m/s")
OUTPUT_NAMES = ("action", "command")

_DIST = ("d_t", "m", "Euclidean distance from the vehicle to the goal")
_YAW = (
    "yaw_error",
    "rad",
    "bearing of the goal minus the vehicle yaw, in (-pi, pi]; positive: goal to the left",
)
_PITCH = (
    "pitch_to_goal",
    "rad",
    "atan2(goal z - z, horizontal distance), in [-pi/2, pi/2]; positive: goal above",
)
_Z = ("z", "m", "vehicle height above the water surface (negative under water)")
#: The pose vector's components per mode (:func:`cuprl.sim.task.pose_vector`): (name, unit, meaning).
POSE_COMPONENTS: dict[str, tuple[tuple[str, str, str], ...]] = {
    "paper": (_DIST, _YAW, _PITCH, _Z),
    "paper_vel": (
        _DIST,
        _YAW,
        _PITCH,
        _Z,
        ("forward_speed", "m/s", "velocity along the heading (cos yaw, sin yaw, 0)"),
        ("lateral_speed", "m/s", "velocity along (-sin yaw, cos yaw, 0); positive: to the left"),
        ("vertical_speed", "m/s", "velocity along world +z (up)"),
        ("yaw_rate", "rad/s", "rate of the yaw, CCW positive"),
    ),
    "ref9": (
        _YAW,
        _PITCH,
        _DIST,
        *((axis, "m", f"vehicle position, world {axis}") for axis in "xyz"),
        *((f"goal_{axis}", "m", f"goal position, world {axis}") for axis in "xyz"),
    ),
}
WORLD_FRAME = "world ENU: x east, y north, z up, water surface at z = 0; yaw about +z from +x, CCW positive"
COMMAND_FRAME = (
    "body: forward speed along the heading (cos yaw, sin yaw, 0); yaw rate about +z, CCW positive; "
    "vertical speed along world +z (up)"
)


def command_bounds() -> tuple[list[float], list[float]]:
    """(low, high) of the velocity commands: the simulator's mapping evaluated at actions -1 and +1."""
    ends = action_to_command(torch.tensor([[-1.0, -1.0, -1.0], [1.0, 1.0, 1.0]], dtype=torch.float64))
    return ends[0].tolist(), ends[1].tolist()


def policy_metadata(cfg: Any, pose_dim: int, step: int, fmt: str) -> dict[str, Any]:
    """The JSON-able contract of an exported policy.

    Args:
        cfg: the run's :class:`~cuprl.train.RunConfig`. pose_dim: P. step: the checkpoint's env step.
        fmt: ``onnx`` or ``torchscript``.

    Returns:
        A dict; the keys ``algo``, ``policy_input``, ``image_size``, ``frame_stack``, ``pose`` (the mode
        name) and ``control_dt_s`` are the ones a deployer must honour (``cuprl.ros`` reads them).
    """
    import cuprl

    a, sim = cfg.agent, cfg.env_config()  # the training env's settings
    pose_mode, k, size, cam = sim.task.pose, a.frame_stack, cfg.image_size, sim.camera
    if len(POSE_COMPONENTS[pose_mode]) != pose_dim:
        raise ExportError(
            f"export: the checkpoint's pose has {pose_dim} values but the run's pose mode {pose_mode!r} has "
            f"{len(POSE_COMPONENTS[pose_mode])}; the run directory is inconsistent"
        )
    image = a.policy_input
    if image == "rgb":
        layout = (
            f"k = {k} camera frames one control period apart, oldest first; frame i (0 = oldest) is channels "
            "3i..3i+2 in the order R, G, B; after a reset the first frame is repeated k times"
        )
        shape, encoding = [3 * k, size, size], "RGB intensities 0..255"
    else:
        layout = f"k = {k} depth frames one control period apart, oldest first: channel i = frame i"
        shape = [k, size, size]
        d_max, surface = cam.depth_max_m, "stops at" if cam.depth_sees_surface else "sees through"
        encoding = (
            f"round(255 * clip(d, 0, {d_max:g}) / {d_max:g}), d the depth along the optical axis in m; "
            f"pixels with no hit or d outside [{cam.depth_min_m:g}, {d_max:g}] m are 255; depth {surface} "
            "the water surface"
        )
    low, high = command_bounds()
    crop = None
    if a.crop_size is not None:
        start = (size - a.crop_size) // 2
        crop = {"kind": "center", "size_px": a.crop_size, "top_px": start, "left_px": start, "in_graph": True}
    return {
        "format": "cuprl-policy",
        "format_version": METADATA_FORMAT,
        "export_format": fmt,
        "algo": cfg.algo,
        "policy_input": image,
        "image_size": size,
        "frame_stack": k,
        "pose": pose_mode,
        "pose_dim": pose_dim,
        "control_dt_s": sim.ctrl_dt_s,
        "inputs": [
            {
                "name": image,
                "shape": ["batch", *shape],
                "dtype": "uint8",
                "layout": "NCHW",
                "encoding": encoding,
            },
            {"name": "pose", "shape": ["batch", pose_dim], "dtype": "float32"},
        ],
        "outputs": [
            {"name": "action", "shape": ["batch", 3], "dtype": "float32", "range": [-1.0, 1.0]},
            {"name": "command", "shape": ["batch", 3], "dtype": "float32", "units": list(ACTION_UNITS)},
        ],
        "frame_stack_order": layout,
        "scaling": "in the graph: uint8 / 255 -> float32 in [0, 1]",
        "crop": crop,
        "camera": {
            "width_px": cam.width_px,
            "height_px": cam.height_px,
            "hfov_deg": cam.hfov_deg,
            "mount": "forward-looking pinhole at the body center",
        },
        "pose_definition": {
            "frame": WORLD_FRAME,
            "components": [{"name": n, "unit": u, "meaning": m} for n, u, m in POSE_COMPONENTS[pose_mode]],
        },
        "policy": "deterministic: tanh(mu) of the tanh-Gaussian actor",
        "action": {
            "names": list(ACTION_NAMES),
            "units": list(ACTION_UNITS),
            "low": low,
            "high": high,
            "formula": "command = low + (clip(action, -1, 1) + 1) / 2 * (high - low), per component",
            "frame": COMMAND_FRAME,
            "hold": "each command is held for control_dt_s",
        },
        "train_world": cfg.world,
        "train_dynamics": cfg.dynamics,
        "checkpoint_step": int(step),
        "seed": cfg.seed,
        "cuprl_version": cuprl.__version__,
        "torch_version": torch.__version__,
        "exported_at": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
    }
