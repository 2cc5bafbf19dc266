"""The ring cursor: where the next env step goes, which episodes start, and which transitions exist.

All N envs write one row per env step, so one cursor serves them all: step ``t`` (counted per env since
the buffer was made) goes to slot ``t % C``. A transition is the slot of its next observation
(:mod:`cuprl.replay.storage`); it is valid, i.e. known to the sampler, when

1. its slot is not an episode start (no transition pairs an episode's last observation with the next
   episode's first: under Gymnasium's next-step autoreset the step after a terminal or truncated step is
   the reset step, whose slot is a start), and
2. every frame its stack needs is still in the ring: with O the oldest retained step, the observation
   at T - 1 needs steps max(episode start, T - k) .. T - 1, all >= O.

Condition 2 can only fail for the k oldest slots, so each write re-checks just those.
"""

from __future__ import annotations

import torch
from torch import Tensor

from cuprl.replay.storage import FrameStorage


class RingWriter:
    """Cursor and episode bookkeeping for a :class:`FrameStorage` shared by N envs.

    Attributes:
        steps: rows written per env so far (the env-step counter; slot = steps % C).
        ended: (N,) bool: the last written step was terminal or truncated, so the env autoresets on its
            next step and that step's slot is an episode start.
    """

    def __init__(self, capacity_per_env: int, num_envs: int, device: torch.device | str = "cpu") -> None:
        self.capacity_per_env = int(capacity_per_env)
        self.num_envs = int(num_envs)
        self.device = torch.device(device)
        self.steps = 0
        self.ended = torch.zeros(self.num_envs, dtype=torch.bool, device=self.device)
        self._envs = torch.arange(self.num_envs, device=self.device)

    @property
    def size(self) -> int:
        """Slots per env that hold data (<= C)."""
        return min(self.steps, self.capacity_per_env)

    def write(
        self,
        storage: FrameStorage,
        sampler,
        fields: dict[str, Tensor | None],
        start: Tensor,
    ) -> None:
        """Write one env step (``fields`` as :meth:`FrameStorage.write`) and update the sampler's items.

        Args:
            start: (N,) bool rows whose observation begins an episode.
        """
        c, k = self.capacity_per_env, storage.frame_stack
        pos = self.steps % c
        storage.write(pos, start=start, **fields)
        # The new slot is a new item unless it starts an episode; whatever it held before is gone.
        sampler.add(pos * self.num_envs + self._envs, ~start)
        self.steps += 1
        self.ended = fields["terminated"] | fields["truncated"]
        if self.steps > c:
            self._expire_oldest(storage, sampler, pos, k)

    def _expire_oldest(self, storage: FrameStorage, sampler, pos: int, k: int) -> None:
        """Re-check the k oldest slots, the only ones whose stack can reach an overwritten frame.

        Slot O + m (m < k; O = the oldest retained step, now at ``pos + 1``) stays valid only if an
        episode starts within O .. O + m - 1, so its observation's stack stops before the lost frames.
        """
        c = self.capacity_per_env
        slots = (torch.arange(1, k + 1, device=self.device) + pos) % c  # steps O .. O + k - 1
        started = storage.start[slots].cumsum(0) > 0  # (k, N): an episode starts within O .. O + m
        keep = torch.cat([torch.zeros_like(started[:1]), started[:-1]])  # ... within O .. O + m - 1
        index = slots[:, None] * self.num_envs + self._envs
        sampler.remove(index.reshape(-1), ~keep.reshape(-1))

    def step_of(self, pos: Tensor) -> Tensor:
        """The env step (0-based, per env) whose row now sits in slot ``pos`` (any shape, int64)."""
        last = self.steps - 1
        return last - (last - pos) % self.capacity_per_env

    def state_dict(self) -> dict[str, Tensor | int]:
        return {"steps": self.steps, "ended": self.ended}

    def load_state_dict(self, state: dict[str, Tensor | int]) -> None:
        self.steps = int(state["steps"])
        self.ended = state["ended"].to(device=self.device, dtype=torch.bool).clone()
