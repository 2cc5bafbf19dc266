"""torch's CPU thread count for the length of a block: the one place cuprl changes it."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator


@contextlib.contextmanager
def torch_threads(n: int | None) -> Iterator[None]:
    """Run the block with ``n`` torch CPU threads (``n`` = 0 or None: unchanged), then restore the count.

    On the project's 2-core CPU one thread per process is usually fastest: the agents' batches are too
    small to be worth splitting, and two processes on two threads each fight over the cores.
    """
    import torch

    old = torch.get_num_threads()
    if n:
        torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(old)
