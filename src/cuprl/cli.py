"""The ``cuprl`` console entry point; the commands are :mod:`cuprl.commands`."""

from __future__ import annotations

import sys

from cuprl.commands import main

__all__ = ["main"]

if __name__ == "__main__":
    sys.exit(main())
