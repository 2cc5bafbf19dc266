"""argparse ``type=`` checks shared by the command-line modules: a bad value exits with a usage error."""

from __future__ import annotations

import argparse
from collections.abc import Callable


def int_in(low: int, high: int | None = None, unit: str = "") -> Callable[[str], int]:
    """A ``type=`` that parses an integer in [low, high] (no upper bound when ``high`` is None)."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
        if value < low or (high is not None and value > high):
            bounds = f">= {low}" if high is None else f"in [{low}, {high}]"
            raise argparse.ArgumentTypeError(f"{value} must be {bounds}{' ' + unit if unit else ''}")
        return value

    return parse


count = int_in(0)
"""An integer >= 0."""
positive_int = int_in(1)
"""An integer >= 1."""
