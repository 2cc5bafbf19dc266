"""Frame-once ring storage for N parallel envs, and the up-front memory estimate.

## Layout
Every field is one preallocated tensor with leading dims ``(C, N)``: C = ``capacity_per_env`` slots
(ring positions) and N envs. All N envs step together, so one env step writes row ``p`` of every
field (``p = step % C``, one cursor shared by the envs; see :class:`~cuprl.replay.writer.RingWriter`).

Slot ``(p, i)`` holds what env i's step produced:

- ``rgb`` (C, N, 3, H, W) uint8 and ``depth`` (C, N, H, W) uint8: the **newest single frame** of the
  observation o_p (each frame stored once; either may be switched off).
- ``pose`` (C, N, P) float32: the pose vector of o_p.
- ``ranges`` (C, N, R) float32: the range-sensor vector of o_p, for envs with the range sensor (R = 0:
  not stored). Like the pose it is one vector per observation, never stacked.
- ``start`` (C, N) bool: o_p is the first observation of an episode (a reset).
- ``action`` (C, N, A) float32, ``reward`` (C, N) float32, ``terminated`` / ``truncated`` (C, N) bool:
  the step that *produced* o_p from o_{p-1}. Meaningless where ``start`` is set (a reset ignores the
  action).

So a transition (o_{p-1}, a, r, o_p) lives entirely at the slot of its next observation; its flat
index (what the samplers see) is ``p * N + i``. The stack of o_u is rebuilt by walking back from u one
slot at a time and stopping at an episode start, which repeats the episode's first frame exactly like
the env's own frame stack pads after a reset.
"""

from __future__ import annotations

import math
from pathlib import Path

import torch
from torch import Tensor

from cuprl.errors import CheckpointError, ConfigError

_MEMINFO = Path("/proc/meminfo")


def slot_bytes(
    image_hw: tuple[int, int],
    pose_dim: int,
    action_dim: int,
    store_rgb: bool,
    store_depth: bool,
    ranges_dim: int = 0,
) -> dict[str, int]:
    """Bytes one slot (one env step of one env) takes in :class:`FrameStorage`, per field."""
    h, w = image_hw
    return {
        "rgb": 3 * h * w if store_rgb else 0,
        "depth": h * w if store_depth else 0,
        "pose": 4 * pose_dim,
        "ranges": 4 * ranges_dim,
        "action": 4 * action_dim,
        "reward": 4,
        "flags": 3,  # start, terminated, truncated
    }


def available_bytes(device: torch.device | str) -> tuple[int | None, str]:
    """Free memory on ``device`` and where the figure came from; ``(None, why)`` where it is unknown.

    CPU: ``MemAvailable`` in /proc/meminfo (the kernel's estimate of what can be allocated without
    swapping). CUDA: the free bytes of ``torch.cuda.mem_get_info``.
    """
    device = torch.device(device)
    if device.type == "cuda":
        free, _total = torch.cuda.mem_get_info(device)
        return int(free), f"free memory on {device} (torch.cuda.mem_get_info)"
    if device.type != "cpu":
        return None, f"no memory query for device type {device.type!r}"
    try:
        for line in _MEMINFO.read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024, "MemAvailable in /proc/meminfo"
    except OSError as exc:
        return None, f"cannot read {_MEMINFO}: {exc}"
    return None, f"no MemAvailable line in {_MEMINFO}"


def check_fits(needed: int, device: torch.device | str, breakdown: str, fix: str) -> None:
    """Raise ConfigError when ``needed`` bytes do not fit in the memory available on ``device``.

    Args:
        needed: bytes to allocate.
        breakdown: what the bytes are made of (goes into the message).
        fix: what to change when it does not fit (goes into the message).
    """
    free, source = available_bytes(device)
    if free is not None and needed > free:
        raise ConfigError(
            f"replay buffer needs {_human(needed)} ({breakdown}) but only {_human(free)} is available on "
            f"{torch.device(device)} ({source}); {fix}"
        )


def _human(n: float) -> str:
    for unit in ("B", "KB", "MB", "GB", "TB"):
        if abs(n) < 1000 or unit == "TB":
            return f"{n:.1f} {unit}" if unit != "B" else f"{int(n)} B"
        n /= 1000
    raise AssertionError("unreachable")


class FrameStorage:
    """Preallocated ``(C, N, ...)`` ring tensors; see the module docstring for the layout.

    Args:
        capacity_per_env: C, ring slots per env (> frame_stack).
        num_envs: N.
        image_hw: (H, W) pixels.
        pose_dim: P. action_dim: A.
        store_rgb, store_depth: keep RGB / depth frames (off saves 3HW / HW bytes per slot).
        frame_stack: k, frames per stacked observation (paper: 3).
        device: where every tensor lives.
        ranges_dim: R, beams of the range-sensor vector (0: none stored).
    """

    def __init__(
        self,
        capacity_per_env: int,
        num_envs: int,
        image_hw: tuple[int, int],
        pose_dim: int,
        action_dim: int,
        store_rgb: bool,
        store_depth: bool,
        frame_stack: int,
        device: torch.device | str = "cpu",
        ranges_dim: int = 0,
    ) -> None:
        if capacity_per_env <= frame_stack:
            raise ConfigError(
                f"capacity_per_env={capacity_per_env} must exceed frame_stack={frame_stack}: a stacked "
                "transition needs frame_stack + 1 slots; raise the replay capacity or use fewer envs"
            )
        self.capacity_per_env = c = int(capacity_per_env)
        self.num_envs = n = int(num_envs)
        self.image_hw = h, w = tuple(int(x) for x in image_hw)
        self.pose_dim, self.action_dim = int(pose_dim), int(action_dim)
        self.ranges_dim = int(ranges_dim)
        self.frame_stack = int(frame_stack)
        self.device = torch.device(device)
        u8, f32, b = torch.uint8, torch.float32, torch.bool
        # zeros, not empty: never hand out uninitialised memory; pages are committed as they are written.
        self.rgb = torch.zeros((c, n, 3, h, w), dtype=u8, device=device) if store_rgb else None
        self.depth = torch.zeros((c, n, h, w), dtype=u8, device=device) if store_depth else None
        self.pose = torch.zeros((c, n, self.pose_dim), dtype=f32, device=device)
        self.ranges = torch.zeros((c, n, self.ranges_dim), dtype=f32, device=device) if ranges_dim else None
        self.action = torch.zeros((c, n, self.action_dim), dtype=f32, device=device)
        self.reward = torch.zeros((c, n), dtype=f32, device=device)
        self.terminated = torch.zeros((c, n), dtype=b, device=device)
        self.truncated = torch.zeros((c, n), dtype=b, device=device)
        self.start = torch.zeros((c, n), dtype=b, device=device)

    # ------------------------------------------------------------------ writing
    def write(
        self,
        pos: int,
        rgb: Tensor | None,
        depth: Tensor | None,
        pose: Tensor,
        action: Tensor,
        reward: Tensor,
        terminated: Tensor,
        truncated: Tensor,
        start: Tensor,
        ranges: Tensor | None = None,
    ) -> None:
        """Write row ``pos`` for all N envs. Shapes as the fields without the leading C."""
        if self.rgb is not None:
            self.rgb[pos].copy_(rgb)
        if self.depth is not None:
            self.depth[pos].copy_(depth)
        self.pose[pos].copy_(pose)
        if self.ranges is not None:
            self.ranges[pos].copy_(ranges)
        self.action[pos].copy_(action)
        self.reward[pos].copy_(reward)
        self.terminated[pos].copy_(terminated)
        self.truncated[pos].copy_(truncated)
        self.start[pos].copy_(start)

    # ------------------------------------------------------------------ reading
    def frame_positions(self, pos: Tensor, env: Tensor) -> Tensor:
        """Ring positions of the k + 1 frames of a transition whose next observation is at ``pos``.

        Args:
            pos, env: (B,) int64 slot of the next observation and its env; the slot must hold a valid
                transition (not an episode start, stack fully retained).

        Returns:
            (B, k + 1) int64 positions, oldest first: columns ``[:k]`` are the observation's stack,
            ``[1:]`` the next observation's (they share k - 1 frames). Walking back stops at an
            episode start, which repeats that frame (the env's reset padding).
        """
        c, k = self.capacity_per_env, self.frame_stack
        cols = [pos, (pos - 1) % c]
        for _ in range(k - 1):
            cur = cols[-1]
            cols.append(torch.where(self.start[cur, env], cur, (cur - 1) % c))
        return torch.stack(cols[::-1], dim=1)

    def gather_frames(
        self, positions: Tensor, env: Tensor, out_rgb: Tensor | None = None, out_depth: Tensor | None = None
    ) -> tuple[Tensor | None, Tensor | None]:
        """The frames at ``positions`` (B, F) of ``env`` (B,): RGB (B, F, 3, H, W), depth (B, F, H, W).

        One ``index_select`` per modality over the flattened ``(C * N)`` rows (a gather, no loop over the
        batch). ``out_*`` (same shapes, uint8, contiguous) are filled instead of allocating new tensors.
        """
        b, f = positions.shape
        flat = (positions * self.num_envs + env[:, None]).reshape(-1)
        h, w = self.image_hw
        rgb = depth = None
        if self.rgb is not None:
            src = self.rgb.view(-1, 3 * h * w)
            if out_rgb is None:
                rgb = src.index_select(0, flat).view(b, f, 3, h, w)
            else:
                torch.index_select(src, 0, flat, out=out_rgb.view(b * f, 3 * h * w))
                rgb = out_rgb
        if self.depth is not None:
            src = self.depth.view(-1, h * w)
            if out_depth is None:
                depth = src.index_select(0, flat).view(b, f, h, w)
            else:
                torch.index_select(src, 0, flat, out=out_depth.view(b * f, h * w))
                depth = out_depth
        return rgb, depth

    # ------------------------------------------------------------------ bookkeeping
    def _fields(self) -> dict[str, Tensor]:
        names = ("rgb", "depth", "pose", "ranges", "action", "reward", "terminated", "truncated", "start")
        return {name: getattr(self, name) for name in names if getattr(self, name) is not None}

    @property
    def nbytes(self) -> int:
        """Bytes held by the storage tensors."""
        return sum(t.numel() * t.element_size() for t in self._fields().values())

    def state_dict(self) -> dict[str, Tensor]:
        """The storage tensors themselves (not copies, as ``nn.Module.state_dict``)."""
        return dict(self._fields())

    def load_state_dict(self, state: dict[str, Tensor]) -> None:
        """Copy ``state`` into the preallocated tensors.

        Raises:
            CheckpointError: a field is missing, extra, or of another shape or dtype.
        """
        mine = self._fields()
        if set(state) != set(mine):
            raise CheckpointError(
                f"replay storage fields {sorted(state)} do not match this buffer's {sorted(mine)} "
                "(store_rgb / store_depth or the range sensor differ?)"
            )
        for name, dst in mine.items():
            src = state[name]
            if src.shape != dst.shape or src.dtype != dst.dtype:
                raise CheckpointError(
                    f"replay storage field {name!r} has shape {tuple(src.shape)} {src.dtype} in the "
                    f"checkpoint but {tuple(dst.shape)} {dst.dtype} here (capacity, num_envs or image "
                    "size differ)"
                )
            dst.copy_(src)


def storage_bytes(
    capacity_per_env: int,
    num_envs: int,
    image_hw: tuple[int, int],
    pose_dim: int,
    action_dim: int,
    store_rgb: bool,
    store_depth: bool,
    ranges_dim: int = 0,
) -> int:
    """Bytes a :class:`FrameStorage` of this shape allocates."""
    per_slot = sum(slot_bytes(image_hw, pose_dim, action_dim, store_rgb, store_depth, ranges_dim).values())
    return int(capacity_per_env) * int(num_envs) * per_slot


def capacity_per_env(capacity: int, num_envs: int) -> int:
    """C = ceil(capacity / N): each env's share of the ring (total slots >= capacity)."""
    return math.ceil(int(capacity) / int(num_envs))
