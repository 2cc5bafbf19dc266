"""The options several ``cuprl`` commands share, each defined once, and the helpers their ``run`` uses.

Runtime options: ``--threads`` (torch CPU threads), ``--device``, ``--seed``, ``--json``, ``--set`` (a
dotted leaf of the run's configuration tree), and the ROS topic names of ``ros-node`` and ``ros-sim``.
Nothing here imports torch until a command runs.
"""

from __future__ import annotations

import argparse
import inspect
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

from cuprl.argtypes import count
from cuprl.threads import torch_threads

__all__ = [
    "DEVICES",
    "add_device",
    "add_episodes",
    "add_json",
    "add_seed",
    "add_set",
    "add_threads",
    "add_topic_arguments",
    "call_with_args",
    "torch_threads",
    "write_json",
]

DEVICES = ("auto", "cpu", "cuda")
"""``--device`` choices: ``auto`` is CUDA when available, else CPU."""


def add_threads(parser: argparse.ArgumentParser, default: int = 0) -> None:
    """``--threads N``: torch CPU threads while the command runs (0: torch's default)."""
    parser.add_argument(
        "--threads",
        type=count,
        default=default,
        help=f"torch CPU threads (default {default}; 0: torch's default)",
    )


def add_device(parser: argparse.ArgumentParser, default: str | None = "auto") -> None:
    """``--device auto|cpu|cuda``; ``default`` None leaves it unset (``auto`` unless a saved run says
    otherwise)."""
    parser.add_argument("--device", choices=DEVICES, default=default, help=f"default: {default or 'auto'}")


def add_seed(parser: argparse.ArgumentParser, help: str, default: int | None = 0) -> None:
    """``--seed N`` with what it seeds in ``help``."""
    parser.add_argument("--seed", type=int, default=default, help=help)


def add_episodes(parser: argparse.ArgumentParser, default: int) -> None:
    """``--episodes N``: evaluation episodes per scenario."""
    from cuprl.argtypes import positive_int

    parser.add_argument(
        "--episodes", type=positive_int, default=default, help=f"per scenario (default {default})"
    )


def add_json(parser: argparse.ArgumentParser) -> None:
    """``--json FILE``: write the result there as well."""
    parser.add_argument("--json", metavar="FILE", help="write the result to this JSON file")


def add_set(parser: argparse.ArgumentParser, example: str = "") -> None:
    """``--set KEY=VALUE`` (repeatable): a dotted leaf of the run's configuration tree."""
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="set a leaf of the run's configuration tree (cuprl.train.config) by its dotted key"
        + (f", e.g. {example}" if example else "")
        + "; repeatable; an unknown key is an error naming the valid ones",
    )


def add_topic_arguments(parser: argparse.ArgumentParser) -> None:
    """The topic-name options ``ros-node`` and ``ros-sim`` share (defaults: the Hydrone topics)."""
    from cuprl.ros import topics

    parser.add_argument(
        "--image-topic", default=topics.IMAGE_TOPIC, help="camera image topic (default: %(default)s)"
    )
    parser.add_argument(
        "--odom-topic", default=topics.ODOM_TOPIC, help="odometry topic (default: %(default)s)"
    )
    parser.add_argument(
        "--cmd-topic", default=topics.CMD_VEL_TOPIC, help="velocity command topic (default: %(default)s)"
    )
    parser.add_argument("--goal-topic", default=topics.GOAL_TOPIC, help="goal topic (default: %(default)s)")


def call_with_args(fn: Callable[..., Any], args: argparse.Namespace, **given: Any) -> Any:
    """``fn(**kwargs)`` with each of its parameters taken from the option of the same name (``given``
    first): the benchmarks' and commands' keyword names are their options' names."""
    names = inspect.signature(fn).parameters
    kwargs = {name: getattr(args, name) for name in names if hasattr(args, name)}
    return fn(**{**kwargs, **given})


def write_json(path: str, result: Any) -> None:
    """Write a result (a dict or a list of them) as indented JSON, creating the directory; say where."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2, default=str) + "\n")
    print(f"wrote {out}")
