"""Running an exported policy: :func:`load_policy` → :class:`ExportedPolicy`, numpy in, numpy out.

This is the deployment side (a ROS node, a microcontroller bridge): it needs numpy and, for ONNX files,
onnxruntime (``pip install 'cuprl[export]'``); TorchScript files run on torch alone. Nothing here loads a
run directory or the simulator.
"""

from __future__ import annotations

import contextlib
import json
import os
import warnings
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import torch

from cuprl.errors import ActionError, ConfigError, CuprlError
from cuprl.threads import torch_threads

METADATA_KEY = "cuprl"
"""ONNX ``metadata_props`` key holding the metadata JSON."""
METADATA_FILE = "cuprl.json"
"""TorchScript extra file holding the metadata JSON."""
METADATA_FORMAT = 1
"""Version of the metadata schema (:func:`cuprl.deploy.metadata.policy_metadata`)."""
INSTALL_HINT = "pip install 'cuprl[export]'"


@contextlib.contextmanager
def jit_quiet():
    """Silence torch >= 2.13's DeprecationWarning on ``torch.jit`` calls (TorchScript is asked for here)."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=r"`torch\.jit\.", category=DeprecationWarning)
        yield


class ExportError(CuprlError, ValueError):
    """A policy file is missing or not a cuprl export, or a policy input is malformed."""


class ParityError(ExportError):
    """The exported policy's actions differ from the PyTorch agent's by more than the tolerance."""


class ExportedPolicy:
    """A loaded export (:func:`load_policy`): numpy in, numpy out, the same for ONNX and TorchScript.

    Attributes:
        metadata: the file's metadata dict (:func:`cuprl.deploy.metadata.policy_metadata`).
        path: the file. fmt: ``onnx`` or ``torchscript``.
        input_name: ``rgb`` or ``depth``, the image input. image_shape: its (C, H, W).
        pose_dim: P, the pose vector's length.
    """

    def __init__(self, path: Path, fmt: str, metadata: dict[str, Any], runner: Any) -> None:
        self.path, self.fmt, self.metadata = path, fmt, metadata
        self.input_name = str(metadata["policy_input"])
        self.image_shape = tuple(int(d) for d in metadata["inputs"][0]["shape"][1:])
        self.pose_dim = int(metadata["pose_dim"])
        self._run = runner
        self._low = np.asarray(metadata["action"]["low"], np.float32)
        self._high = np.asarray(metadata["action"]["high"], np.float32)

    def act(self, image_stack: np.ndarray, pose: np.ndarray) -> np.ndarray:
        """Deterministic actions.

        Args:
            image_stack: (C, H, W) or (B, C, H, W) uint8, the ``input_name`` stack as the env builds it
                (``metadata["frame_stack_order"]``; C = 3k for rgb, k for depth).
            pose: (P,) or (B, P) float (cast to float32), the pose vector (``metadata["pose_definition"]``).

        Returns:
            (3,) or (B, 3) float32 actions in (-1, 1), batched as the inputs were.

        Raises:
            ExportError: a wrong dtype, shape or batch size, or a non-finite pose.
        """
        image = np.asarray(image_stack)
        single = image.ndim == len(self.image_shape)
        if image.dtype != np.uint8:
            raise ExportError(
                f"{self.input_name} stack has dtype {image.dtype}; the policy takes the raw uint8 stack "
                "(it scales by 1/255 itself)"
            )
        if single:
            image = image[None]
        if image.ndim != 4 or image.shape[1:] != self.image_shape:
            raise ExportError(
                f"{self.input_name} stack has shape {np.shape(image_stack)}; expected {self.image_shape} or "
                f"(B, {', '.join(map(str, self.image_shape))})"
            )
        p = np.asarray(pose, dtype=np.float32)
        p = p[None] if p.ndim == 1 else p
        if p.ndim != 2 or p.shape[1] != self.pose_dim or p.shape[0] != image.shape[0]:
            raise ExportError(
                f"pose has shape {np.shape(pose)} for {image.shape[0]} image stack(s); expected "
                f"({image.shape[0]}, {self.pose_dim})" + (f" or ({self.pose_dim},)" if single else "")
            )
        if not np.isfinite(p).all():
            raise ExportError(f"pose holds NaN or inf: {p.tolist()}")
        action = self._run(np.ascontiguousarray(image), np.ascontiguousarray(p))
        return action[0] if single else action

    def to_command(self, action: np.ndarray) -> np.ndarray:
        """Physical commands of actions, by ``metadata["action"]["formula"]`` (the simulator's mapping).

        Args:
            action: (3,) or (B, 3); clipped to [-1, 1] as the simulator does.

        Returns:
            The same shape, float32 [forward m/s, yaw rate rad/s, vertical m/s].

        Raises:
            ActionError: a wrong shape, or NaN / inf.
        """
        a = np.asarray(action, dtype=np.float32)
        if a.shape[-1:] != (3,) or a.ndim > 2:
            raise ActionError(f"action has shape {a.shape}; expected (3,) or (B, 3)")
        if not np.isfinite(a).all():
            raise ActionError(f"action holds NaN or inf: {a.tolist()}")
        return self._low + (np.clip(a, -1.0, 1.0) + 1.0) * 0.5 * (self._high - self._low)

    def __repr__(self) -> str:
        m = self.metadata
        return (
            f"ExportedPolicy({str(self.path)!r}, {self.fmt}, algo={m['algo']!r}, {self.input_name} "
            f"{self.image_shape}, pose {m['pose']!r} ({self.pose_dim}), control_dt_s={m['control_dt_s']})"
        )


def load_policy(path: str | os.PathLike, num_threads: int | None = None) -> ExportedPolicy:
    """Load a ``cuprl export`` file, ONNX or TorchScript (told apart by content: TorchScript is a zip).

    Args:
        path: the exported file.
        num_threads: CPU threads of the runtime (None: its default).

    Raises:
        ExportError: no such file, or a file that is not a cuprl export.
        ConfigError: an ONNX file and onnxruntime missing (the install command is named).
    """
    path = Path(path)
    if not path.is_file():
        raise ExportError(f"no policy file at {path}: write one with `cuprl export --run DIR --out {path}`")
    if zipfile.is_zipfile(path):
        return _load_torchscript(path, num_threads)
    return _load_onnx(path, num_threads)


def _parse_metadata(text: str | None, path: Path, where: str) -> dict[str, Any]:
    if not text:
        raise ExportError(f"{path} has no {where}: it was not written by `cuprl export`; re-export the run")
    try:
        meta = json.loads(text)
    except ValueError as exc:
        raise ExportError(f"{path}: the {where} is not valid JSON ({exc}); re-export the run") from None
    if not isinstance(meta, dict) or meta.get("format") != "cuprl-policy":
        raise ExportError(f"{path}: the {where} is not a cuprl policy description; re-export the run")
    if meta.get("format_version") != METADATA_FORMAT:
        raise ExportError(
            f"{path}: metadata format {meta.get('format_version')!r}; this cuprl reads {METADATA_FORMAT}"
        )
    return meta


def _load_torchscript(path: Path, num_threads: int | None) -> ExportedPolicy:
    extra = {METADATA_FILE: ""}
    try:
        with jit_quiet():
            module = torch.jit.load(str(path), map_location="cpu", _extra_files=extra)
    except RuntimeError as exc:
        reason = str(exc).split(". ")[0]
        raise ExportError(
            f"{path} is a zip file but not a TorchScript module ({reason}); if it is a run's checkpoint.pt, "
            "export the run with `cuprl export --run DIR --format torchscript --out FILE`"
        ) from None
    meta = _parse_metadata(extra[METADATA_FILE], path, f"extra file {METADATA_FILE}")

    def run(image: np.ndarray, pose: np.ndarray) -> np.ndarray:
        with torch_threads(num_threads), torch.no_grad():
            action, _ = module(torch.from_numpy(image), torch.from_numpy(pose))
        return action.numpy()

    return ExportedPolicy(path, "torchscript", meta, run)


def _load_onnx(path: Path, num_threads: int | None) -> ExportedPolicy:
    try:
        import onnxruntime as ort
    except ImportError:
        raise ConfigError(f"running an ONNX policy needs onnxruntime: {INSTALL_HINT}") from None
    options = ort.SessionOptions()
    if num_threads is not None:
        options.intra_op_num_threads = options.inter_op_num_threads = int(num_threads)
    try:
        session = ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
    except Exception as exc:  # onnxruntime raises its own untyped errors for a file it cannot parse
        raise ExportError(
            f"{path} is neither TorchScript nor a loadable ONNX model ({type(exc).__name__}: "
            f"{str(exc).splitlines()[0][:200]}); is it a `cuprl export` file?"
        ) from None
    meta = _parse_metadata(
        session.get_modelmeta().custom_metadata_map.get(METADATA_KEY),
        path,
        f"metadata_props[{METADATA_KEY!r}]",
    )
    image_name = meta["policy_input"]

    def run(image: np.ndarray, pose: np.ndarray) -> np.ndarray:
        return session.run(["action"], {image_name: image, "pose": pose})[0]

    return ExportedPolicy(path, "onnx", meta, run)
