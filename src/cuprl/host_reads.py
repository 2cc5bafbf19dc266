"""Reading device values on the host, on the training loop's hot path (issue 12 §1).

On CUDA, anything that brings a tensor's value to the host — ``bool(t.any())``, ``.item()``, ``.tolist()``,
``nonzero()`` (its output size depends on the data) — waits until the device has finished all the work
queued before it, so the host cannot queue the next kernels meanwhile. On CPU such a read costs no more
than the computation itself.

So the components on the loop's path (the simulator, the vector env's frame stacks, the replay buffer
and its uniform sampler) keep their CPU shortcuts — skip the work when no row needs it, which is the
common case — and their exact results on CPU, and take a path without host reads when built for a CUDA
device (:func:`avoids_host_reads`). Each has a ``sync_free`` attribute that tests set on CPU to run the
CUDA path, where :class:`HostReads` checks that a training step reads nothing back.

Left on the path: the camera's re-shading of the pixels whose rays cross the water surface
(``nonzero`` over the crossing pixels, RGB rendering only), and the agent's update metrics, averaged
in one read per log row (:mod:`cuprl.train.loop`).
"""

from __future__ import annotations

import collections
import os
import traceback

import torch
from torch.utils._python_dispatch import TorchDispatchMode

from cuprl.errors import ConfigError

READ_OPS = frozenset({"aten::_local_scalar_dense", "aten::nonzero", "aten::is_nonzero", "aten::equal"})
"""ATen ops whose result needs a device value on the host: ``_local_scalar_dense`` is behind
``item()``, ``bool()`` and ``tolist()``; ``nonzero`` sizes its output by the data."""


ENV_VAR = "CUPRL_HOST_READS"
"""``avoid`` or ``allow`` overrides :func:`avoids_host_reads` for every device (unset: by device). The
sync-free paths do more work per step (they resample goals and starts for every row and keep the rows
that needed it), so on a GPU they are a trade that a benchmark must decide:
``CUPRL_HOST_READS=allow cuprl bench train --device cuda`` against the default."""


def avoids_host_reads(device: torch.device | str) -> bool:
    """Whether components on ``device`` take their paths without host reads: CUDA yes, CPU no, unless
    :data:`ENV_VAR` says otherwise.

    Raises:
        ConfigError: :data:`ENV_VAR` is set to something else than ``avoid`` or ``allow``.
    """
    choice = os.environ.get(ENV_VAR, "").strip().lower()
    if choice not in ("", "avoid", "allow"):
        raise ConfigError(f"{ENV_VAR}={os.environ[ENV_VAR]!r}: set it to avoid or allow, or unset it")
    if choice:
        return choice == "avoid"
    return torch.device(device).type == "cuda"


class HostReads(TorchDispatchMode):
    """Records every op of :data:`READ_OPS` run inside it, with the cuprl line that ran it.

    Usage::

        with HostReads() as reads:
            env.step_tensor(action)
        assert not reads.counts, reads.counts

    Attributes:
        counts: ``Counter`` of ``(op, "module.py:line function")``.
    """

    def __init__(self) -> None:
        super().__init__()
        self.counts: collections.Counter[tuple[str, str]] = collections.Counter()

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):
        name = func._schema.name
        if name in READ_OPS:
            frames = [f for f in traceback.extract_stack()[:-1] if "/cuprl/" in f.filename]
            where = "?"
            if frames:
                f = frames[-1]
                where = f"{f.filename.rsplit('/cuprl/', 1)[-1]}:{f.lineno} {f.name}"
            self.counts[(name, where)] += 1
        return func(*args, **(kwargs or {}))


__all__ = ["ENV_VAR", "READ_OPS", "HostReads", "avoids_host_reads"]
