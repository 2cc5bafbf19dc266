"""Deploying a trained policy (issue 6): export the actor to ONNX or TorchScript, load and run the file.

- :mod:`cuprl.deploy.graph`: :class:`PolicyGraph` (the actor-only graph) and :func:`export_run`;
- :mod:`cuprl.deploy.metadata`: the contract written into the file (:func:`policy_metadata`);
- :mod:`cuprl.deploy.runtime`: :func:`load_policy` → :class:`ExportedPolicy` (numpy in, numpy out);
- :mod:`cuprl.deploy.parity`: :func:`check_export`, exported vs PyTorch actions on recorded observations.

The command is ``cuprl export`` (:mod:`cuprl.export`, which also re-exports this API).
"""

from cuprl.deploy.graph import FORMATS, PolicyGraph, export_run
from cuprl.deploy.metadata import POSE_COMPONENTS, command_bounds, policy_metadata
from cuprl.deploy.parity import check_export, record_observations
from cuprl.deploy.runtime import ExportedPolicy, ExportError, ParityError, load_policy

__all__ = [
    "FORMATS",
    "POSE_COMPONENTS",
    "ExportError",
    "ExportedPolicy",
    "ParityError",
    "PolicyGraph",
    "check_export",
    "command_bounds",
    "export_run",
    "load_policy",
    "policy_metadata",
    "record_observations",
]
