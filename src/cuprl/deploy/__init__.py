"""Deploying a trained policy (issue 6): export the actor to ONNX or TorchScript, load and run the file.

- :mod:`cuprl.deploy.graph`: :class:`PolicyGraph` (the actor-only graph) and :func:`export_run`;
- :mod:`cuprl.deploy.metadata`: the contract written into the file (:func:`policy_metadata`);
- :mod:`cuprl.deploy.runtime`: :func:`load_policy` → :class:`ExportedPolicy` (numpy in, numpy out);
- :mod:`cuprl.deploy.parity`: :func:`check_export`, exported vs PyTorch actions on recorded observations.

The command is ``cuprl export`` (:mod:`cuprl.commands.export`).
"""

from cuprl._lazy import lazy_exports

FORMATS = ("onnx", "torchscript")
"""The policy file formats :func:`export_run` writes and :func:`load_policy` reads."""

__getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "PolicyGraph": "cuprl.deploy.graph",
        "export_run": "cuprl.deploy.graph",
        "POSE_COMPONENTS": "cuprl.deploy.metadata",
        "command_bounds": "cuprl.deploy.metadata",
        "policy_metadata": "cuprl.deploy.metadata",
        "check_export": "cuprl.deploy.parity",
        "record_observations": "cuprl.deploy.parity",
        "ExportedPolicy": "cuprl.deploy.runtime",
        "ExportError": "cuprl.deploy.runtime",
        "ParityError": "cuprl.deploy.runtime",
        "load_policy": "cuprl.deploy.runtime",
    },
)
__all__ = [
    "ExportError",
    "ExportedPolicy",
    "FORMATS",
    "POSE_COMPONENTS",
    "ParityError",
    "PolicyGraph",
    "check_export",
    "command_bounds",
    "export_run",
    "load_policy",
    "policy_metadata",
    "record_observations",
]
