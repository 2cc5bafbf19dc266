"""Which stored transitions a batch draws: uniform, or prioritized with a vectorized sum tree.

Both samplers index items by their flat storage index (``slot * N + env``, see
:mod:`cuprl.replay.storage`) and keep their own ``valid`` mask: the writer :meth:`add` s a new item
(prioritized: at the running max priority) and :meth:`remove` s one whose slot was overwritten or whose
stack is no longer complete. Every operation is a handful of batched tensor ops, no Python loop over
items, so the same code runs on CPU and CUDA.

Prioritized replay (Schaul et al. 2016; SPEC §7-8): P(i) = p_i^α / Σ_j p_j^α with p_i = |δ_i| + ε,
importance weights w_i = (n · P(i))^-β / max_batch w with n the number of valid items, and β annealed
linearly from β0 to 1 over ``beta_steps`` calls to :meth:`PrioritizedSampler.sample`.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

from cuprl.errors import CheckpointError
from cuprl.host_reads import avoids_host_reads


def combine_td_errors(td1: Tensor, td2: Tensor) -> Tensor:
    """The twin critics' TD errors as one priority input: ``(|δ1| + |δ2|) / 2``, any matching shapes.

    The mean of the absolute values, not ``|mean|``: errors of opposite sign must not cancel into a low
    priority (a defect of the ref code, SPEC §7).
    """
    return 0.5 * (td1.detach().abs() + td2.detach().abs())


class SumTree:
    """An array sum tree over ``capacity`` float64 leaves, every operation batched.

    Node 1 is the root; node j has children 2j and 2j + 1; leaf i is node ``L + i`` with L the next power
    of two >= capacity (padding leaves stay 0). Updates write many leaves and then recompute each
    level's parents from their children (never by adding deltas, so no rounding drift accumulates);
    sampling descends all levels for a whole batch at once. O(log capacity) tensor ops per call.
    """

    def __init__(self, capacity: int, device: torch.device | str = "cpu") -> None:
        self.capacity = int(capacity)
        self.depth = max(1, math.ceil(math.log2(max(self.capacity, 2))))
        self.num_leaves = 1 << self.depth
        self.nodes = torch.zeros(2 * self.num_leaves, dtype=torch.float64, device=device)

    @staticmethod
    def bytes_needed(capacity: int) -> int:
        depth = max(1, math.ceil(math.log2(max(int(capacity), 2))))
        return 2 * (1 << depth) * 8

    @property
    def total(self) -> Tensor:
        """0-d float64: the sum of all leaves."""
        return self.nodes[1]

    @property
    def leaves(self) -> Tensor:
        """(capacity,) float64 view of the leaves."""
        return self.nodes[self.num_leaves : self.num_leaves + self.capacity]

    def update(self, index: Tensor, value: Tensor) -> None:
        """Set leaves ``index`` (M,) int64 to ``value`` (M,) (>= 0). With repeated indices one value wins."""
        node = index + self.num_leaves
        self.nodes[node] = value.to(self.nodes.dtype)
        for _ in range(self.depth):
            node = node // 2
            self.nodes[node] = self.nodes[2 * node] + self.nodes[2 * node + 1]

    def find(self, mass: Tensor) -> Tensor:
        """Leaf indices (B,) whose cumulative-mass interval holds each of ``mass`` (B,) float64 in [0, total).

        Never lands on a zero leaf while the total is positive: it goes right only into a subtree with
        mass, and left only into one with mass (rounding at an interval edge picks the neighbour).
        """
        node = torch.ones_like(mass, dtype=torch.int64)
        for _ in range(self.depth):
            left = 2 * node
            left_mass = self.nodes[left]
            right_has = self.nodes[left + 1] > 0
            go_right = ((mass >= left_mass) & right_has) | (left_mass <= 0)
            mass = torch.where(go_right, mass - left_mass, mass)
            node = left + go_right.long()
        return node - self.num_leaves


class UniformSampler:
    """Every valid item equally likely, drawn independently with replacement; weights are all 1.

    Args:
        capacity: number of item slots (C * N).
        device: where the mask lives and the draws happen.
    """

    def __init__(self, capacity: int, device: torch.device | str = "cpu") -> None:
        self.capacity = int(capacity)
        self.device = torch.device(device)
        self.valid = torch.zeros(self.capacity, dtype=torch.bool, device=device)
        self.sync_free = avoids_host_reads(self.device)
        # Every item lies below this slot (the storage fills slots from 0 up; CPU only: it reads the
        # added indices on the host). Draws from [0, bound) that hit an item are uniform over the items.
        self.bound = 0

    @staticmethod
    def bytes_needed(capacity: int) -> int:
        return int(capacity)

    def __len__(self) -> int:
        return int(self.valid.sum())

    def add(self, index: Tensor, mask: Tensor | None = None) -> None:
        """Make ``index[mask]`` (M,) new items; ``index[~mask]`` are emptied (an overwritten slot)."""
        self.valid[index] = True if mask is None else mask
        if not self.sync_free and index.numel():
            self.bound = max(self.bound, int(index.max()) + 1)

    def remove(self, index: Tensor, mask: Tensor | None = None) -> None:
        """Empty ``index[mask]`` (all of ``index`` without a mask); other items are left as they are."""
        if mask is None:
            self.valid[index] = False
        else:
            self.valid[index] = self.valid[index] & ~mask

    def sample(self, batch_size: int, generator: torch.Generator | None = None) -> tuple[Tensor, Tensor]:
        """``(indices (B,) int64, weights (B,) float32 of ones)``; the caller ensures len > 0.

        ``sync_free`` (CUDA, :mod:`cuprl.host_reads`): the j-th valid item for j uniform in [0, count),
        found by a binary search of the running count, instead of listing the valid items on the host
        (``nonzero``); the same distribution, other draws.

        On the CPU: uniform slots below :attr:`bound`, those that hold an item kept (nearly all do: only
        episode starts and unfilled slots do not), one round of ~1.25 B draws as a rule: O(B) instead of
        listing every item (O(capacity): ~1.7 ms a batch at 400 000 on a 2-core CPU, docs/benchmarks.md,
        session 19). When too few hit, the items are listed after all. Either way each draw is uniform
        over the items, independently.
        """
        if self.sync_free:
            running = self.valid.cumsum(0)  # (capacity,) int64: valid items up to and including each slot
            u = torch.rand(batch_size, generator=generator, device=self.device, dtype=torch.float64)
            j = torch.minimum((u * running[-1]).long(), running[-1] - 1)  # in [0, count)
            index = torch.searchsorted(running, j + 1)  # the first slot whose running count reaches j + 1
            return index, torch.ones(batch_size, dtype=torch.float32, device=self.device)
        ones = torch.ones(batch_size, dtype=torch.float32, device=self.device)
        if self.bound > 0:
            draws = batch_size + batch_size // 4 + 8
            slot = torch.randint(self.bound, (draws,), generator=generator, device=self.device)
            hits = slot[self.valid[slot]]
            if hits.numel() >= batch_size:
                return hits[:batch_size], ones
        items = self.valid.nonzero().squeeze(1)
        pick = torch.randint(items.numel(), (batch_size,), generator=generator, device=self.device)
        return items[pick], ones

    def update_priorities(self, index: Tensor, td_abs: Tensor, keep: Tensor | None = None) -> None:
        """No-op: uniform replay has no priorities (kept so the two samplers are interchangeable)."""

    def state_dict(self) -> dict[str, Tensor]:
        return {"valid": self.valid}

    def load_state_dict(self, state: dict[str, Tensor]) -> None:
        _load_into(self.valid, state, "valid", "uniform sampler")
        self.bound = self.capacity if self.valid.any() else 0


class PrioritizedSampler:
    """Proportional prioritized replay over a :class:`SumTree` (SPEC §7-8).

    Args:
        capacity: number of item slots (C * N).
        alpha: priority exponent α (ref code: 0.6); 0 gives exactly uniform probabilities and unit weights.
        beta0: initial importance exponent β (ref code: 0.4), annealed linearly to 1.
        beta_steps: number of :meth:`sample` calls over which β reaches 1.
        eps: ε added to |δ| (after the absolute value), so no item's probability is 0.
        device: where the tree lives.

    New items enter at the running max priority: the largest ``|δ| + ε`` passed to
    :meth:`update_priorities` so far, 1.0 before the first update (ref-code defect not reproduced: the
    first item got 0 and every later one a constant 1.0).
    """

    def __init__(
        self,
        capacity: int,
        alpha: float = 0.6,
        beta0: float = 0.4,
        beta_steps: int = 100_000,
        eps: float = 1e-6,
        device: torch.device | str = "cpu",
    ) -> None:
        self.capacity = int(capacity)
        self.alpha, self.beta0, self.beta_steps, self.eps = float(alpha), float(beta0), int(beta_steps), eps
        self.device = torch.device(device)
        self.tree = SumTree(self.capacity, device)
        self.valid = torch.zeros(self.capacity, dtype=torch.bool, device=device)
        self.max_priority = torch.ones((), dtype=torch.float64, device=device)
        self.sample_calls = 0
        self.sync_free = avoids_host_reads(self.device)  # its draws read nothing on the host either way

    @staticmethod
    def bytes_needed(capacity: int) -> int:
        return SumTree.bytes_needed(capacity) + int(capacity)

    def __len__(self) -> int:
        return int(self.valid.sum())

    @property
    def beta(self) -> float:
        """β for the next :meth:`sample`: β0 + (1 - β0) · calls / beta_steps, capped at 1."""
        return min(1.0, self.beta0 + (1.0 - self.beta0) * self.sample_calls / self.beta_steps)

    @property
    def probabilities(self) -> Tensor:
        """(capacity,) float64 P(i) of every item (0 for empty slots)."""
        return self.tree.leaves / self.tree.total

    def add(self, index: Tensor, mask: Tensor | None = None) -> None:
        """Make ``index[mask]`` (M,) new items at the running max priority; ``index[~mask]`` are emptied."""
        mask = torch.ones_like(index, dtype=torch.bool) if mask is None else mask
        top = self.max_priority.pow(self.alpha)
        self.tree.update(index, torch.where(mask, top, torch.zeros_like(top)))
        self.valid[index] = mask

    def remove(self, index: Tensor, mask: Tensor | None = None) -> None:
        """Empty ``index[mask]`` (all of ``index`` without a mask); other items keep their priority."""
        drop = torch.ones_like(index, dtype=torch.bool) if mask is None else mask
        self.tree.update(index, torch.where(drop, 0.0, self.tree.leaves[index]))
        self.valid[index] = self.valid[index] & ~drop

    def sample(self, batch_size: int, generator: torch.Generator | None = None) -> tuple[Tensor, Tensor]:
        """Draw a batch, stratified: draw j falls in the j-th of B equal segments of the total mass.

        Returns:
            ``(indices (B,) int64, weights (B,) float32)`` with w = (n · P(i))^-β / max over the batch.
            Advances the β schedule by one step. The caller ensures len > 0.
        """
        beta = self.beta
        self.sample_calls += 1
        total = self.tree.total
        offsets = torch.rand(batch_size, generator=generator, device=self.device, dtype=torch.float64)
        mass = (torch.arange(batch_size, device=self.device, dtype=torch.float64) + offsets) * (
            total / batch_size
        )
        index = self.tree.find(mass)
        n = self.valid.sum().to(torch.float64)
        weights = (n * self.tree.leaves[index] / total).pow(-beta)
        return index, (weights / weights.max()).to(torch.float32)

    def update_priorities(self, index: Tensor, td_abs: Tensor, keep: Tensor | None = None) -> None:
        """Set p = |δ| + ε for ``index`` (M,) from ``td_abs`` (M,) (see :func:`combine_td_errors`).

        Empty slots are skipped (their item is gone), and so are the rows where the (M,) bool ``keep`` is
        False; the running max priority follows the new values. No host sync.
        """
        if index.numel() == 0:
            return
        priority = td_abs.detach().reshape(-1).to(device=self.device, dtype=torch.float64).abs() + self.eps
        live = self.valid[index]
        if keep is not None:
            live = live & keep.to(self.device)
        self.max_priority = torch.maximum(self.max_priority, torch.where(live, priority, 0.0).max())
        self.tree.update(index, torch.where(live, priority.pow(self.alpha), self.tree.leaves[index]))

    def state_dict(self) -> dict[str, Tensor | int]:
        return {
            "valid": self.valid,
            "nodes": self.tree.nodes,
            "max_priority": self.max_priority,
            "sample_calls": self.sample_calls,
        }

    def load_state_dict(self, state: dict[str, Tensor | int]) -> None:
        _load_into(self.valid, state, "valid", "prioritized sampler")
        _load_into(self.tree.nodes, state, "nodes", "prioritized sampler")
        self.max_priority = state["max_priority"].to(device=self.device, dtype=torch.float64).clone()
        self.sample_calls = int(state["sample_calls"])


def _load_into(dst: Tensor, state: dict, key: str, what: str) -> None:
    if key not in state:
        raise CheckpointError(f"{what} state has no {key!r} (a uniform/prioritized mismatch?)")
    src = state[key]
    if src.shape != dst.shape or src.dtype != dst.dtype:
        raise CheckpointError(
            f"{what} {key!r} has shape {tuple(src.shape)} {src.dtype} in the checkpoint, "
            f"{tuple(dst.shape)} {dst.dtype} here (capacity or num_envs differ)"
        )
    dst.copy_(src)
