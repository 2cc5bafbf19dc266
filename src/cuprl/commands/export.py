"""``cuprl export``: a trained actor as one self-describing ONNX or TorchScript file (issue 6).

The file holds the deterministic actor path only (raw uint8 image stack + pose vector -> action and
velocity command), no critics, no key encoder, and no depth input for the RGB algorithms; its metadata
is the deployment contract. The implementation and the loader are :mod:`cuprl.deploy`::

    from cuprl.deploy import load_policy
    policy = load_policy("policy.onnx")           # ONNX (onnxruntime) or TorchScript, by content
    action = policy.act(rgb_stack, pose)          # (9, 100, 100) uint8, (4,) float32 -> (3,) in [-1, 1]
    command = policy.to_command(action)           # [m/s, rad/s, m/s]
"""

from __future__ import annotations

import argparse
import time

from cuprl.deploy import FORMATS

HELP = "export a trained actor (image stack + pose -> action) to ONNX or TorchScript, and check it"
DESCRIPTION = (
    "Write the deterministic actor of the run directory --run as one --format onnx|torchscript file --out: "
    "raw uint8 image stack (rgb for cuprl and curl, no depth input; depth for the depth algorithms) and "
    "pose in, normalized action and physical velocity command out, preprocessing inside the graph. The "
    "file's metadata (ONNX metadata_props 'cuprl', TorchScript extra file cuprl.json) documents the frame "
    "stack order, scaling, crop, pose vector, action units and de-normalisation and the control period. "
    "Then, unless --no-check, the file's actions are compared with the PyTorch agent's on observations "
    "recorded in the run's world, in air and under water, and the max difference is printed (error above "
    "--atol). Load the file with cuprl.deploy.load_policy."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The ``cuprl export`` arguments."""
    parser.add_argument("--run", required=True, metavar="DIR", help="a `cuprl train` run directory")
    parser.add_argument("--format", required=True, choices=FORMATS, help="onnx (onnxruntime) or torchscript")
    parser.add_argument("--out", required=True, metavar="FILE", help="file to write (e.g. policy.onnx)")
    parser.add_argument(
        "--no-check", action="store_true", help="skip the ONNX Runtime / TorchScript vs PyTorch parity check"
    )
    parser.add_argument(
        "--atol", type=float, default=1e-4, help="largest action difference the check accepts (default 1e-4)"
    )


def run(args: argparse.Namespace) -> int:
    """``cuprl export``: write the file, print its inputs, then check parity (unless --no-check)."""
    from cuprl.deploy import check_export, export_run, load_policy, record_observations

    t0 = time.perf_counter()
    path = export_run(args.run, args.format, args.out)
    meta = load_policy(path).metadata
    inputs = ", ".join(f"{i['name']} {tuple(i['shape'])} {i['dtype']}" for i in meta["inputs"])
    size_mb, took_s = path.stat().st_size / 1e6, time.perf_counter() - t0
    print(
        f"wrote {path} ({size_mb:.2f} MB in {took_s:.1f} s): {meta['algo']} at step "
        f"{meta['checkpoint_step']}; inputs {inputs}; outputs action, command"
    )
    if args.no_check:
        return 0
    obs = record_observations(args.run)
    diff = check_export(args.run, path, obs, atol=args.atol)
    media = {m: int((obs["medium"] == m).sum()) for m in ("air", "water")}
    print(
        f"parity: max |action - PyTorch| = {diff:.2e} <= {args.atol:g} on {len(obs['pose'])} recorded "
        f"observations ({media['air']} in air, {media['water']} in water)"
    )
    return 0
