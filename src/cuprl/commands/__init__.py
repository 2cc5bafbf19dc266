"""The ``cuprl`` command line: one module per command, each with ``HELP``, ``DESCRIPTION``,
``add_arguments(parser)`` and ``run(args) -> int``.

=============== =========================================================================================
command          module
=============== =========================================================================================
``render``       :mod:`~cuprl.commands.render`: camera views, top-down maps, contact sheets of worlds
``worlds``       :mod:`~cuprl.commands.worlds`: the shipped worlds
``train``        :mod:`~cuprl.commands.train`: a training run (:func:`cuprl.train.train`), or resume one
``evaluate``     :mod:`~cuprl.commands.evaluate`: a run's checkpoint in a world's fixed scenarios
``report``       :mod:`~cuprl.commands.report`: Tables 1-2 and Figs. 5-11 from run directories
``reproduce``    :mod:`~cuprl.commands.reproduce`: the paper's grid of algorithms x seeds (resumable)
``export``       :mod:`~cuprl.commands.export`: a run's actor to ONNX / TorchScript, parity-checked
``demo``         :mod:`~cuprl.commands.demo`: train, evaluate and report a small agent beside a pilot
``bench``        :mod:`~cuprl.commands.bench`: ``sim``, ``render``, ``agent``, ``train``, ``eval``, ``memory``
``ros-node``     :mod:`~cuprl.commands.ros_node`: an exported policy on a vehicle over ROS 1
``ros-sim``      :mod:`~cuprl.commands.ros_sim`: the simulator as a ROS 1 robot
=============== =========================================================================================

Shared options are defined once (:mod:`cuprl.commands.options`); choices come from the registries
(algorithms, presets, scenarios, water presets). Building the parser imports no torch, so ``--help`` and
argument errors answer at once; a command imports what it needs when it runs. An error cuprl raises on
purpose (:class:`cuprl.errors.CuprlError`) prints one ``error: ...`` line and exits with 2.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from cuprl.errors import CuprlError

COMMANDS = (
    "render",
    "worlds",
    "train",
    "evaluate",
    "report",
    "reproduce",
    "export",
    "demo",
    "bench",
    "ros-node",
    "ros-sim",
)
"""Every ``cuprl`` command, in ``--help``'s order; command ``c`` is module ``cuprl.commands.<c with _>``."""


def command_module(name: str):
    """The module of command ``name``."""
    return importlib.import_module(f"{__name__}.{name.replace('-', '_')}")


def build_parser() -> argparse.ArgumentParser:
    """The ``cuprl`` parser with every command of :data:`COMMANDS`."""
    parser = argparse.ArgumentParser(
        prog="cuprl",
        description="Batched simulator and Gymnasium env for image-based mapless navigation of a hybrid "
        "aerial-underwater vehicle (CUPRL): train, evaluate, report, reproduce the paper, deploy.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in COMMANDS:
        module = command_module(name)
        command = sub.add_parser(name, help=module.HELP, description=module.DESCRIPTION)
        module.add_arguments(command)
        if command.get_default("func") is None:
            command.set_defaults(func=module.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``cuprl`` command line; returns the exit status (2 on a cuprl error, printed on one line)."""
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except CuprlError as exc:
        message = " ".join(str(exc).split("\n"))
        print(f"error: {message}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # Ctrl-C: what was written stays (atomic checkpoints, flushed rows)
        print("interrupted (a training run continues with --resume OUT)", file=sys.stderr)
        return 130
