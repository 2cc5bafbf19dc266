"""``cuprl worlds``: the shipped worlds, one line each."""

from __future__ import annotations

import argparse

HELP = "list the shipped worlds"
DESCRIPTION = "List the shipped worlds with their obstacle count and description."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """``cuprl worlds`` takes no arguments."""


def run(args: argparse.Namespace) -> int:
    from cuprl.sim.world import list_worlds, load_world

    names = list_worlds()
    width = max(len(n) for n in names)
    for name in names:
        world = load_world(name)
        print(f"{name:<{width}}  {len(world.obstacles):2d} obstacles  {world.description}")
    return 0
