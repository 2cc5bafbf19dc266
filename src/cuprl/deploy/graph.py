"""Writing an exported policy: the actor-only :class:`PolicyGraph` and :func:`export_run`.

Graph (both formats; B is dynamic)::

    inputs:  rgb   (B, 3k, H, W) uint8   -- ``depth`` (B, k, H, W) uint8 for the depth algorithms
             pose  (B, P) float32
    outputs: action  (B, 3) float32 in (-1, 1), the deterministic tanh(μ)
             command (B, 3) float32 [forward m/s, yaw rate rad/s, vertical m/s]

ONNX goes through ``torch.onnx.export(..., dynamo=True)``, the torch.export-based exporter (the supported
one since torch 2.9; it needs onnxscript), opset 20, one file (weights inside). TorchScript is
``torch.jit.trace``: the graph has no data-dependent control flow, so tracing is exact. torch 2.13
deprecates ``torch.jit`` (a DeprecationWarning on every trace / save / load, silenced here): the format is
kept for LibTorch (C++) deployers, ONNX is the one to prefer. The metadata
(:mod:`cuprl.deploy.metadata`) goes to ONNX ``metadata_props["cuprl"]`` or the TorchScript extra file
``cuprl.json``.
"""

from __future__ import annotations

import contextlib
import copy
import json
import logging
import os
import warnings
from pathlib import Path
from typing import Any

import torch
from torch import Tensor, nn

from cuprl.agents.contrastive import center_crop
from cuprl.deploy import FORMATS
from cuprl.deploy.metadata import OUTPUT_NAMES, policy_metadata
from cuprl.deploy.runtime import INSTALL_HINT, METADATA_FILE, METADATA_KEY, jit_quiet
from cuprl.errors import ConfigError
from cuprl.files import atomic_path
from cuprl.sim.dynamics import CommandLimits, action_to_command

ONNX_OPSET = 20


class PolicyGraph(nn.Module):
    """The agent's deterministic actor path: (B, C, H, W) uint8 image stack, (B, P) pose → action, command.

    Copies of the policy's conv trunk (the critic's, or its average with ``policy_average_tau``; its FC head
    dropped: only the actor's own head is used when acting) and of its actor; the crop is a fixed centre
    window, as :meth:`cuprl.agents.Agent.act` takes it.
    """

    def __init__(self, agent: Any) -> None:
        super().__init__()
        cfg = agent.cfg
        if cfg.policy_input not in ("rgb", "depth"):
            raise ConfigError(
                f"export: algo {cfg.algo!r} acts from policy_input={cfg.policy_input!r}; only image policies "
                "(rgb: cuprl, curl; depth: depth-cuprl, curl-depth, sac-cnn-prio) can be exported"
            )
        policy_encoder, policy_actor = agent.policy_networks()  # the averaged policy, where there is one
        encoder = copy_module(policy_encoder)
        encoder.head = nn.Identity()  # the critic's features are not on the acting path
        self.encoder, self.actor = encoder, copy_module(policy_actor)
        self.limits = CommandLimits()  # the simulator's mapping (Simulator.step uses the defaults)
        self.crop_size = cfg.crop_size
        self.eval().requires_grad_(False)

    def forward(self, image: Tensor, pose: Tensor) -> tuple[Tensor, Tensor]:
        if self.crop_size is not None:  # H, W are fixed in the graph, so the window is too
            image = center_crop(image, self.crop_size)
        h = self.encoder.forward_conv(image)  # uint8 / 255 happens here
        # Actor.forward without its sampling branch: tanh(mu), the deterministic (evaluation) action.
        mu, _ = self.actor.trunk(torch.cat([self.actor.head(h), pose], dim=-1)).chunk(2, dim=-1)
        action = torch.tanh(mu)
        return action, action_to_command(action, self.limits)


def copy_module(module: nn.Module) -> nn.Module:
    """A deep copy on the CPU (the agent itself stays untouched)."""
    return copy.deepcopy(module).cpu()


def export_run(run_dir: str | os.PathLike, fmt: str, out: str | os.PathLike) -> Path:
    """Export the actor of a ``cuprl train`` run directory to ``out`` (written atomically).

    Args:
        run_dir: the run directory (its ``checkpoint.pt`` is read). fmt: ``onnx`` or ``torchscript``.
        out: the file to write (its directory is created).

    Returns:
        The written path.

    Raises:
        ConfigError: an unknown format, an ``out`` suffix of the other format, a state-input algorithm,
            or onnx / onnxscript missing (the install command is named).
        CheckpointError: no readable checkpoint in ``run_dir``.
    """
    from cuprl.train import load_agent

    fmt, out = _check_format(fmt, out)
    cfg, agent, step = load_agent(run_dir, device="cpu")
    graph = PolicyGraph(agent)
    meta = policy_metadata(cfg, agent.pose_dim, step, fmt)
    examples = (
        torch.zeros(2, *meta["inputs"][0]["shape"][1:], dtype=torch.uint8),
        torch.zeros(2, agent.pose_dim),
    )
    out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(out) as tmp:
        if fmt == "onnx":
            _write_onnx(graph, examples, meta, tmp)
        else:
            _write_torchscript(graph, examples, meta, tmp)
    return out


def _check_format(fmt: str, out: str | os.PathLike) -> tuple[str, Path]:
    if fmt not in FORMATS:
        raise ConfigError(f"export format {fmt!r} is unknown; choose one of {', '.join(FORMATS)}")
    out = Path(out)
    suffix = out.suffix.lower()
    if (fmt == "onnx" and suffix in (".pt", ".pth", ".ts")) or (fmt == "torchscript" and suffix == ".onnx"):
        raise ConfigError(
            f"--out {str(out)!r} has the suffix of the other format for --format {fmt}; name it "
            f"{out.with_suffix('.onnx' if fmt == 'onnx' else '.pt').name}"
        )
    return fmt, out


def _write_onnx(graph: PolicyGraph, examples: tuple[Tensor, Tensor], meta: dict, path: Path) -> None:
    try:
        import onnx
        import onnxscript  # noqa: F401  (the torch.export-based exporter needs it)
    except ImportError as exc:
        raise ConfigError(
            f"ONNX export needs onnx and onnxscript ({exc.name} is missing): {INSTALL_HINT}"
        ) from None
    batch = torch.export.Dim("batch")
    image_name = meta["policy_input"]
    # torch >= 2.9: the torch.export-based ("dynamo") exporter is the supported one (the TorchScript-based
    # one is deprecated). Its progress prints and registration warnings are noise for a CLI.
    with _quiet():
        program = torch.onnx.export(
            graph,
            examples,
            input_names=[image_name, "pose"],
            output_names=list(OUTPUT_NAMES),
            dynamic_shapes={"image": {0: batch}, "pose": {0: batch}},
            opset_version=ONNX_OPSET,
            dynamo=True,
            verbose=False,
        )
    model = program.model_proto
    model.doc_string = (
        f"cuprl {meta['algo']} policy: {image_name} + pose -> action, command (see metadata 'cuprl')"
    )
    entry = model.metadata_props.add()
    entry.key, entry.value = METADATA_KEY, json.dumps(meta)
    onnx.checker.check_model(model)
    onnx.save_model(model, str(path))


def _write_torchscript(graph: PolicyGraph, examples: tuple[Tensor, Tensor], meta: dict, path: Path) -> None:
    with torch.no_grad(), jit_quiet():
        traced = torch.jit.trace(graph, examples)
        torch.jit.save(traced, str(path), _extra_files={METADATA_FILE: json.dumps(meta)})


@contextlib.contextmanager
def _quiet():
    """Silence the ONNX exporter's progress prints, logged registration notes and deprecation warnings."""
    onnx_log = logging.getLogger("torch.onnx")
    level = onnx_log.level
    onnx_log.setLevel(logging.ERROR)
    try:
        with open(os.devnull, "w") as null, contextlib.redirect_stdout(null), warnings.catch_warnings():
            warnings.simplefilter("ignore", FutureWarning)
            warnings.simplefilter("ignore", UserWarning)
            yield
    finally:
        onnx_log.setLevel(level)
