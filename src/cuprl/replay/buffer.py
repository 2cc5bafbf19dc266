"""The replay buffer: frame-once storage + a sampler + the ring writer, for N parallel envs (SPEC §8).

Feeding it from the native vector env (Gymnasium next-step autoreset)::

    buffer = ReplayBuffer.for_env(ReplayConfig(), env, seed=0)
    obs, _ = env.reset_tensor(seed=0)
    buffer.add(obs)                                   # a reset: every row starts an episode
    while training:
        action = agent.act(obs)
        obs, reward, terminated, truncated, _ = env.step_tensor(action)
        buffer.add(obs, action, reward, terminated, truncated)
        batch = buffer.sample(170)
        td_abs = combine_td_errors(td1, td2)         # the critic update's |δ|
        buffer.update_priorities(batch.indices, td_abs, batch.sampled_at)

An env with the range sensor (``range_sensor=True``) also has its ``ranges`` vector stored per
transition, like the pose; an env without a camera (``camera=False``) needs ``store_rgb=False,
store_depth=False``, and its buffer holds vectors only.

Rows that ended on the previous ``add`` are this step's reset rows; the buffer infers it (pass
``episode_start`` to override). Their slot starts an episode and holds no transition, so no transition
spans an autoreset; a terminal or truncated step's observation is the true final one.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import torch
from torch import Tensor

from cuprl.config import check_positive
from cuprl.envs.spec import ObservationSpec
from cuprl.errors import CheckpointError, ConfigError, ReplayError, ShapeError
from cuprl.replay.sampler import PrioritizedSampler, UniformSampler
from cuprl.replay.storage import (
    FrameStorage,
    capacity_per_env,
    check_fits,
    slot_bytes,
    storage_bytes,
)
from cuprl.replay.writer import RingWriter


@dataclass(frozen=True)
class ReplayConfig:
    """Replay memory settings. Build from plain data with ``cuprl.config.from_dict(ReplayConfig, d)``.

    Attributes:
        capacity: transitions kept, over all envs (paper: 100 000); each env gets ceil(capacity / N)
            slots of the ring.
        prioritized: proportional prioritized replay (CUPRL, Depth-CUPRL, SAC-CNN-prio) or uniform (CURL).
        alpha: priority exponent α (ref code: 0.6); 0 is exactly uniform.
        beta0: initial importance-sampling exponent β (ref code: 0.4), annealed linearly to 1.
        beta_steps: ``sample`` calls over which β reaches 1 (ours: 100 000, one per update).
        eps: ε of p = |δ| + ε (ours: 1e-6).
        frame_stack: frames per stacked observation, k (paper: 3); must match the env's.
        store_rgb, store_depth: keep RGB / depth frames (ours: both; switch off what the algorithm never
            reads, e.g. RGB for the depth-only baselines: 30 KB of 40 KB per transition at 100 x 100;
            both off for an env without a camera and for the state-based ``sac``).
        n_step: n of the n-step return *(paper: 1)*: a sampled transition's reward is
            ``sum_{i<m} discount^i r_{t+i}`` and its next observation the one m steps on, m <= n the
            steps until the episode ended (terminal or truncated) or the newest stored step;
            ``ReplayBatch.discount`` is then ``discount^m``, the bootstrap's factor.
        discount: γ of the n-step sum (the agent's; unused with ``n_step = 1``).
    """

    capacity: int = 100_000
    prioritized: bool = True
    alpha: float = 0.6
    beta0: float = 0.4
    beta_steps: int = 100_000
    eps: float = 1e-6
    frame_stack: int = 3
    store_rgb: bool = True
    store_depth: bool = True
    n_step: int = 1
    discount: float = 0.99

    def __post_init__(self) -> None:
        for name in ("capacity", "beta_steps", "frame_stack", "n_step"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ConfigError(f"ReplayConfig.{name}={value!r} must be an integer >= 1")
        for name in ("prioritized", "store_rgb", "store_depth"):
            if not isinstance(getattr(self, name), bool):
                raise ConfigError(f"ReplayConfig.{name}={getattr(self, name)!r} must be true or false")
        for name in ("alpha", "beta0", "eps"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or isinstance(value, bool):
                raise ConfigError(f"ReplayConfig.{name}={value!r} must be a number")
        if not 0 <= self.alpha < float("inf"):
            raise ConfigError(f"ReplayConfig.alpha={self.alpha!r} must be a finite number >= 0 (0: uniform)")
        if not 0 <= self.beta0 <= 1:
            raise ConfigError(f"ReplayConfig.beta0={self.beta0!r} must lie in [0, 1]")
        check_positive("ReplayConfig.eps", self.eps)
        if not 0 <= self.discount <= 1:
            raise ConfigError(f"ReplayConfig.discount={self.discount!r} must lie in [0, 1]")


@dataclass(frozen=True)
class ReplayBatch:
    """A sampled batch of B transitions, on the buffer's device.

    The k + 1 distinct frames of each transition are gathered once; the stacks are views of them
    (``rgb`` and ``next_rgb`` overlap in k - 1 frames): read them, do not modify them in place. With
    n-step returns (``n_step > 1``) the two stacks are k frames each, gathered side by side (2k frames).

    Attributes:
        rgb_frames: (B, k + 1, 3, H, W) uint8, oldest first, or None without stored RGB; (B, 2k, ...)
            with n-step returns: the observation's k frames, then the next observation's.
        depth_frames: (B, k + 1, H, W) uint8, or None without stored depth; (B, 2k, H, W) as above.
        pose, next_pose: (B, P) float32.
        action: (B, A) float32. reward: (B,) float32.
        done: (B,) float32, 1 where the step was **terminal** (the bootstrap mask); time-limit
            truncation is not done.
        truncated: (B,) bool, the step hit the time limit (its next observation is the true final one).
        weights: (B,) float32 importance weights (all 1 for uniform replay).
        indices: (B,) int64 flat storage indices, for :meth:`ReplayBuffer.update_priorities`.
        sampled_at: the buffer's env-step count when sampled (lets late priority updates skip
            transitions overwritten since).
        ranges, next_ranges: (B, R) float32 m range-sensor vectors of the observation and the next one,
            or None for a buffer without them (``ranges_dim=0``).
        discount: (B,) float32 γ^m, the factor of the bootstrap term for an m-step return, or None for
            one-step transitions (the agent's γ applies).
        stack: k, the frames per stack (0: no frames); set with n-step returns, where it tells the two
            stacks apart.
    """

    rgb_frames: Tensor | None
    depth_frames: Tensor | None
    pose: Tensor
    action: Tensor
    reward: Tensor
    next_pose: Tensor
    done: Tensor
    truncated: Tensor
    weights: Tensor
    indices: Tensor
    sampled_at: int
    ranges: Tensor | None = None
    next_ranges: Tensor | None = None
    discount: Tensor | None = None
    stack: int | None = None

    @property
    def frame_stack(self) -> int:
        if self.stack is not None:
            return self.stack
        frames = self.rgb_frames if self.rgb_frames is not None else self.depth_frames
        return frames.shape[1] - 1 if frames is not None else 0

    @property
    def rgb(self) -> Tensor | None:
        """(B, 3k, H, W) uint8 observation stack, oldest frame first (the env's ``rgb``)."""
        return None if self.rgb_frames is None else self.rgb_frames[:, : self.frame_stack].flatten(1, 2)

    @property
    def next_rgb(self) -> Tensor | None:
        """(B, 3k, H, W) uint8 next-observation stack."""
        return None if self.rgb_frames is None else self.rgb_frames[:, -self.frame_stack :].flatten(1, 2)

    @property
    def depth(self) -> Tensor | None:
        """(B, k, H, W) uint8 observation depth stack (the env's ``depth``)."""
        return None if self.depth_frames is None else self.depth_frames[:, : self.frame_stack]

    @property
    def next_depth(self) -> Tensor | None:
        """(B, k, H, W) uint8 next-observation depth stack."""
        return None if self.depth_frames is None else self.depth_frames[:, -self.frame_stack :]

    def __len__(self) -> int:
        return self.indices.numel()


def bytes_needed(
    cfg: ReplayConfig,
    image_hw: tuple[int, int],
    pose_dim: int,
    action_dim: int = 3,
    num_envs: int = 1,
    ranges_dim: int = 0,
) -> int:
    """Bytes a :class:`ReplayBuffer` with these settings allocates (storage + sampler)."""
    c = capacity_per_env(cfg.capacity, num_envs)
    store = storage_bytes(
        c, num_envs, image_hw, pose_dim, action_dim, cfg.store_rgb, cfg.store_depth, ranges_dim
    )
    sampler = PrioritizedSampler if cfg.prioritized else UniformSampler
    return store + sampler.bytes_needed(c * num_envs)


def bytes_per_transition(
    cfg: ReplayConfig,
    image_hw: tuple[int, int],
    pose_dim: int,
    action_dim: int = 3,
    num_envs: int = 1,
    ranges_dim: int = 0,
) -> float:
    """:func:`bytes_needed` per stored transition (per slot of the ring)."""
    c = capacity_per_env(cfg.capacity, num_envs)
    return bytes_needed(cfg, image_hw, pose_dim, action_dim, num_envs, ranges_dim) / (c * num_envs)


class ReplayBuffer:
    """Frame-once replay for N parallel envs. See the module docstring for the feeding loop.

    Args:
        cfg: the settings.
        image_hw: (H, W) of the env's frames (unused, e.g. (0, 0), when no frames are stored).
        pose_dim: P, length of the pose vector. action_dim: A.
        num_envs: N, envs writing one row each per :meth:`add`.
        device: where storage, sampling and batches live ("cpu", "cuda", ...).
        seed: seeds the buffer's own generator (``None``: nondeterministic).
        ranges_dim: R, beams of the env's ``ranges`` vector, stored per transition (0: none).

    Raises:
        ConfigError: if the buffer cannot fit in the memory available on ``device`` (checked before
            allocating), a ring per env too short for a stack, or frames to store without an image size.
    """

    def __init__(
        self,
        cfg: ReplayConfig,
        image_hw: tuple[int, int],
        pose_dim: int,
        action_dim: int = 3,
        num_envs: int = 1,
        device: torch.device | str = "cpu",
        seed: int | None = None,
        ranges_dim: int = 0,
    ) -> None:
        if not isinstance(cfg, ReplayConfig):
            raise ConfigError(f"cfg must be a ReplayConfig, got {type(cfg).__name__}")
        if not isinstance(num_envs, int) or num_envs < 1:
            raise ConfigError(f"num_envs={num_envs!r} must be an integer >= 1")
        if not isinstance(ranges_dim, int) or isinstance(ranges_dim, bool) or ranges_dim < 0:
            raise ConfigError(f"ranges_dim={ranges_dim!r} must be an integer >= 0 (0: no range vector)")
        self.cfg = cfg
        self.device = torch.device(device)
        self.num_envs = num_envs
        self.image_hw = (int(image_hw[0]), int(image_hw[1]))
        if (cfg.store_rgb or cfg.store_depth) and min(self.image_hw) < 1:
            raise ConfigError(
                f"image_hw={self.image_hw} but ReplayConfig stores frames (store_rgb={cfg.store_rgb}, "
                f"store_depth={cfg.store_depth}): give the env's frame size or switch both off"
            )
        self.pose_dim, self.action_dim = int(pose_dim), int(action_dim)
        self.ranges_dim = ranges_dim
        c = capacity_per_env(cfg.capacity, num_envs)
        if c <= cfg.frame_stack:
            raise ConfigError(
                f"replay capacity {cfg.capacity} over {num_envs} envs leaves {c} slots per env; a "
                f"{cfg.frame_stack}-frame stack needs more than {cfg.frame_stack}: raise capacity"
            )
        self._check_memory(c)
        self.storage = FrameStorage(
            c,
            num_envs,
            self.image_hw,
            self.pose_dim,
            self.action_dim,
            cfg.store_rgb,
            cfg.store_depth,
            cfg.frame_stack,
            self.device,
            self.ranges_dim,
        )
        if cfg.prioritized:
            self.sampler: UniformSampler | PrioritizedSampler = PrioritizedSampler(
                c * num_envs, cfg.alpha, cfg.beta0, cfg.beta_steps, cfg.eps, self.device
            )
        else:
            self.sampler = UniformSampler(c * num_envs, self.device)
        self.writer = RingWriter(c, num_envs, self.device)
        self._nonempty = False  # a sample found a transition (sample's check)
        self.generator = torch.Generator(device=self.device)
        if seed is None:
            self.generator.seed()
        else:
            self.generator.manual_seed(int(seed))

    @classmethod
    def for_spec(
        cls,
        cfg: ReplayConfig,
        spec: ObservationSpec,
        num_envs: int,
        device: torch.device | str = "cpu",
        seed: int | None = None,
    ) -> ReplayBuffer:
        """A buffer for ``num_envs`` envs whose observations follow ``spec`` (the env's
        ``observation_spec``): frames of ``spec.image_hw``, its pose, action and range vectors.

        Raises:
            ConfigError: ``cfg.frame_stack`` differs from the env's, or ``cfg`` stores images the
                observation does not hold.
        """
        missing = [
            name
            for name, store, has in (("rgb", cfg.store_rgb, spec.rgb), ("depth", cfg.store_depth, spec.depth))
            if store and not has
        ]
        if missing:
            raise ConfigError(
                f"ReplayConfig stores {' and '.join(missing)} frames but the env's observation has none "
                f"(its spec: rgb={spec.rgb}, depth={spec.depth}); turn them on in the env or set "
                + " and ".join(f"store_{m}=False" for m in missing)
            )
        if spec.camera and cfg.frame_stack != spec.frame_stack:
            raise ConfigError(
                f"ReplayConfig.frame_stack={cfg.frame_stack} but the env stacks {spec.frame_stack} frames; "
                "set both to the same value"
            )
        return cls(
            cfg,
            spec.image_hw,
            spec.pose_dim,
            spec.action_dim,
            num_envs,
            device,
            seed,
            ranges_dim=spec.range_beams,
        )

    @classmethod
    def for_env(
        cls, cfg: ReplayConfig, env: Any, seed: int | None = None, device: torch.device | str | None = None
    ) -> ReplayBuffer:
        """:meth:`for_spec` for a :class:`~cuprl.envs.huauv_nav.HUAUVNavVectorEnv`, on its device."""
        base = getattr(env, "unwrapped", env)
        dev = device if device is not None else getattr(base, "device", "cpu")
        return cls.for_spec(cfg, base.observation_spec, base.num_envs, dev, seed)

    # ------------------------------------------------------------------ sizes
    @property
    def capacity_per_env(self) -> int:
        return self.storage.capacity_per_env

    @property
    def bytes_per_transition(self) -> float:
        """Bytes this buffer holds per stored transition (storage and sampler)."""
        return bytes_per_transition(
            self.cfg, self.image_hw, self.pose_dim, self.action_dim, self.num_envs, self.ranges_dim
        )

    @property
    def sync_free(self) -> bool:
        """Sample without host reads (CUDA, :mod:`cuprl.host_reads`): the sampler's setting."""
        return self.sampler.sync_free

    @sync_free.setter
    def sync_free(self, value: bool) -> None:
        self.sampler.sync_free = bool(value)

    def __len__(self) -> int:
        """Number of valid transitions: complete stacks, none spanning an episode start."""
        return len(self.sampler)

    def _check_memory(self, c: int) -> None:
        cfg = self.cfg
        needed = bytes_needed(
            cfg, self.image_hw, self.pose_dim, self.action_dim, self.num_envs, self.ranges_dim
        )
        parts = slot_bytes(
            self.image_hw, self.pose_dim, self.action_dim, cfg.store_rgb, cfg.store_depth, self.ranges_dim
        )
        per = needed / (c * self.num_envs)
        detail = ", ".join(f"{k} {v} B" for k, v in parts.items() if v)
        check_fits(
            needed,
            self.device,
            f"{c * self.num_envs} transitions x {per / 1000:.1f} KB: {detail}, plus the sampler",
            "lower ReplayConfig.capacity, use smaller images (image_size), or switch off a modality the "
            "algorithm does not read (store_rgb / store_depth = false)",
        )

    # ------------------------------------------------------------------ writing
    def add(
        self,
        obs: Any,
        action: Tensor | None = None,
        reward: Tensor | None = None,
        terminated: Tensor | None = None,
        truncated: Tensor | None = None,
        episode_start: Tensor | None = None,
    ) -> None:
        """Store one env step of all N envs: the observation it returned and the step that led there.

        Args:
            obs: the env's observation: a :class:`~cuprl.envs.huauv_nav.TensorObs` (``rgb_frame``
                (N, 3, H, W), ``depth_frame`` (N, 1, H, W) or (N, H, W), ``pose`` (N, P), ``ranges``
                (N, R) when the buffer stores them), or a mapping with those keys, or with the stacked
                ``rgb`` / ``depth`` (the newest frame is taken). Frames are read only when stored.
            action, reward, terminated, truncated: the step's (N, A), (N,), (N,), (N,); all omitted for
                the observation of ``reset`` (every row then starts an episode).
            episode_start: (N,) bool rows whose observation starts an episode. Default: all rows after a
                reset, else the rows that ended on the previous ``add`` (next-step autoreset).

        Raises:
            ShapeError: a tensor of the wrong shape. ConfigError: a first ``add`` that is not a reset.
        """
        n, dev = self.num_envs, self.device
        step = (action, reward, terminated, truncated)
        if any(x is None for x in step) and any(x is not None for x in step):
            raise ConfigError(
                "pass action, reward, terminated and truncated together (an env step) or none (a reset)"
            )
        is_reset = action is None
        if is_reset:
            action = torch.zeros(n, self.action_dim, device=dev)
            reward = torch.zeros(n, device=dev)
            terminated = truncated = torch.zeros(n, dtype=torch.bool, device=dev)
        if episode_start is None:
            start = torch.ones(n, dtype=torch.bool, device=dev) if is_reset else self.writer.ended
        else:
            start = self._check(episode_start, (n,), "episode_start").to(torch.bool)
        if self.writer.steps == 0 and not bool(start.all()):
            raise ConfigError(
                "the first add() must be the observation of a reset (every row an episode start): call "
                "add(obs) after env.reset_tensor()"
            )
        rgb, depth, pose, ranges = self._frames(obs)
        fields = {
            "rgb": rgb,
            "depth": depth,
            "pose": pose,
            "ranges": ranges,
            "action": self._check(action, (n, self.action_dim), "action").to(torch.float32),
            "reward": self._check(reward, (n,), "reward").to(torch.float32),
            "terminated": self._check(terminated, (n,), "terminated").to(torch.bool),
            "truncated": self._check(truncated, (n,), "truncated").to(torch.bool),
        }
        self.writer.write(self.storage, self.sampler, fields, start)

    def _frames(self, obs: Any) -> tuple[Tensor | None, Tensor | None, Tensor, Tensor | None]:
        """The newest RGB frame (N, 3, H, W), depth frame (N, H, W), pose (N, P) and ranges (N, R) of
        ``obs``; None for what the buffer does not store."""

        def get(key: str) -> Any:
            return obs.get(key) if isinstance(obs, Mapping) else getattr(obs, key, None)

        n, (h, w) = self.num_envs, self.image_hw
        rgb = depth = None
        if self.cfg.store_rgb:
            rgb = get("rgb_frame")
            if rgb is None and get("rgb") is not None:
                rgb = torch.as_tensor(get("rgb"))[:, -3:]
            if rgb is None:
                raise ShapeError("store_rgb is on but the observation has no 'rgb_frame' or 'rgb'")
            rgb = self._check(rgb, (n, 3, h, w), "rgb frame", torch.uint8)
        if self.cfg.store_depth:
            depth = get("depth_frame")
            if depth is None and get("depth") is not None:
                depth = torch.as_tensor(get("depth"))[:, -1:]
            if depth is None:
                raise ShapeError("store_depth is on but the observation has no 'depth_frame' or 'depth'")
            depth = torch.as_tensor(depth)
            if depth.dim() == 4 and depth.shape[1] == 1:
                depth = depth[:, 0]
            depth = self._check(depth, (n, h, w), "depth frame", torch.uint8)
        pose = get("pose")
        if pose is None:
            raise ShapeError("the observation has no 'pose'")
        ranges = None
        if self.ranges_dim:
            ranges = get("ranges")
            if ranges is None:
                raise ShapeError(
                    f"this buffer stores {self.ranges_dim} range beams but the observation has no "
                    "'ranges': build the env with range_sensor=True or the buffer with ranges_dim=0"
                )
            ranges = self._check(ranges, (n, self.ranges_dim), "ranges").to(torch.float32)
        return rgb, depth, self._check(pose, (n, self.pose_dim), "pose").to(torch.float32), ranges

    def _check(self, x: Any, shape: tuple[int, ...], name: str, dtype: torch.dtype | None = None) -> Tensor:
        t = torch.as_tensor(x, device=self.device)
        if tuple(t.shape) != shape:
            raise ShapeError(f"{name} has shape {tuple(t.shape)}; this buffer expects {shape}")
        if dtype is not None and t.dtype != dtype:
            raise ShapeError(f"{name} has dtype {t.dtype}; this buffer stores {dtype}")
        return t

    # ------------------------------------------------------------------ reading
    def sample(self, batch_size: int, out: ReplayBatch | None = None) -> ReplayBatch:
        """Draw ``batch_size`` transitions with replacement (uniform or prioritized, per the config).

        Args:
            out: a batch from an earlier call of the same size; its frame tensors are refilled instead of
                allocating new ones (the image gather is memory-bound, and fresh pages cost as much
                again on CPU). That earlier batch's images then change: use it only when done with it.

        Raises:
            ReplayError: the buffer holds no valid transition yet.
        """
        if not isinstance(batch_size, int) or batch_size < 1:
            raise ConfigError(f"batch_size={batch_size!r} must be an integer >= 1")
        # Once it holds a transition it never holds none again (slots are only ever overwritten), so it
        # counts them (a pass over the whole buffer; on CUDA a host read) only until then.
        if not self._nonempty:
            if len(self) == 0:
                raise ReplayError(
                    "the replay buffer holds no complete transition yet: add a reset and at least one step"
                )
            self._nonempty = True
        indices, weights = self.sampler.sample(batch_size, self.generator)
        return self._batch(indices, weights, out)

    def get(self, indices: Tensor) -> ReplayBatch:
        """The transitions at ``indices`` (B,) int64 flat storage indices (weights 1).

        Raises:
            ReplayError: an index is out of range or holds no valid transition.
        """
        indices = torch.as_tensor(indices, dtype=torch.int64, device=self.device).reshape(-1)
        cap = self.sampler.capacity
        if indices.numel() and (int(indices.min()) < 0 or int(indices.max()) >= cap):
            raise ReplayError(f"replay indices must lie in [0, {cap})")
        if not bool(self.sampler.valid[indices].all()):
            raise ReplayError("some indices hold no valid transition (episode start, empty or expired)")
        return self._batch(indices, torch.ones(indices.numel(), device=self.device), None)

    def _batch(self, indices: Tensor, weights: Tensor, out: ReplayBatch | None) -> ReplayBatch:
        st, n = self.storage, self.num_envs
        pos, env = indices // n, indices % n
        prev = (pos - 1) % st.capacity_per_env  # the observation's slot, just before the next one's
        reward, end, discount = st.reward[pos, env], pos, None
        if self.cfg.n_step > 1:
            reward, end, discount = self._n_step(pos, env)
        rgb = depth = None
        if st.rgb is not None or st.depth is not None:  # a state replay has no frame stacks to walk
            positions = st.frame_positions(pos, env)
            if self.cfg.n_step > 1:
                k = st.frame_stack
                positions = torch.cat([positions[:, :k], st.frame_positions(end, env)[:, 1:]], dim=1)
            out_rgb = out_depth = None
            if out is not None and out.indices.numel() == indices.numel():
                out_rgb, out_depth = out.rgb_frames, out.depth_frames
            rgb, depth = st.gather_frames(positions, env, out_rgb, out_depth)
        ranges = st.ranges
        return ReplayBatch(
            rgb_frames=rgb,
            depth_frames=depth,
            pose=st.pose[prev, env],
            action=st.action[pos, env],
            reward=reward,
            next_pose=st.pose[end, env],
            done=st.terminated[end, env].to(torch.float32),
            truncated=st.truncated[end, env],
            weights=weights,
            indices=indices,
            sampled_at=self.writer.steps,
            ranges=None if ranges is None else ranges[prev, env],
            next_ranges=None if ranges is None else ranges[end, env],
            discount=discount,
            stack=st.frame_stack if self.cfg.n_step > 1 else None,
        )

    def _n_step(self, pos: Tensor, env: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """(reward, end, discount) of the n-step returns of the transitions ending at ``pos`` (B,):
        the discounted reward sum, the slot of the bootstrap observation and γ^m (see ReplayConfig)."""
        st, c, gamma = self.storage, self.storage.capacity_per_env, self.cfg.discount
        newest = (self.writer.steps - 1) % c
        ahead = (newest - pos) % c  # later steps stored after pos (the ring never wraps onto pos)
        reward = st.reward[pos, env].clone()
        factor = torch.full_like(reward, gamma)
        end = pos
        alive = ~(st.terminated[pos, env] | st.truncated[pos, env])
        for i in range(1, self.cfg.n_step):
            nxt = (end + 1) % c
            go = alive & (ahead >= i) & ~st.start[nxt, env]
            reward = reward + torch.where(go, factor * st.reward[nxt, env], 0.0)
            factor = torch.where(go, factor * gamma, factor)
            end = torch.where(go, nxt, end)
            alive = go & ~(st.terminated[nxt, env] | st.truncated[nxt, env])
        return reward, end, factor

    def locate(self, indices: Tensor) -> tuple[Tensor, Tensor]:
        """``(env, step)`` of the next observation of each flat index: its env and its env-step number."""
        indices = torch.as_tensor(indices, dtype=torch.int64, device=self.device)
        return indices % self.num_envs, self.writer.step_of(indices // self.num_envs)

    # ------------------------------------------------------------------ priorities
    def update_priorities(self, indices: Tensor, td_abs: Tensor, sampled_at: int | None = None) -> None:
        """Set the priorities of sampled transitions to |δ| + ε (no-op for uniform replay).

        Args:
            indices: (B,) the batch's ``indices``.
            td_abs: (B,) or (B, 1) |δ| per transition, e.g. :func:`~cuprl.replay.sampler.combine_td_errors`.
            sampled_at: the batch's ``sampled_at``; transitions overwritten since then are skipped
                (without it, only ones that are no longer valid are).
        """
        if not self.cfg.prioritized:
            return
        indices = torch.as_tensor(indices, dtype=torch.int64, device=self.device).reshape(-1)
        td_abs = torch.as_tensor(td_abs, device=self.device).reshape(-1)
        if td_abs.numel() != indices.numel():
            raise ShapeError(f"td_abs has {td_abs.numel()} values for {indices.numel()} indices")
        fresh = None  # a mask, not a selection: boolean indexing would wait on the device
        if sampled_at is not None and sampled_at < self.writer.steps:
            fresh = self.writer.step_of(indices // self.num_envs) < sampled_at
        self.sampler.update_priorities(indices, td_abs, fresh)

    # ------------------------------------------------------------------ checkpoints
    def state_dict(self) -> dict[str, Any]:
        """Everything needed to resume: config, shapes, storage, sampler, writer and generator state.

        Tensors are the buffer's own (not copies); save them before the buffer changes.
        """
        return {
            "config": dataclasses.asdict(self.cfg),
            "shape": self._shape(),
            "storage": self.storage.state_dict(),
            "sampler": self.sampler.state_dict(),
            "writer": self.writer.state_dict(),
            "generator": self.generator.get_state(),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict` output into this (identically configured) buffer.

        Raises:
            CheckpointError: the checkpoint's config or shapes differ from this buffer's.
        """
        try:
            config, shape = state["config"], state["shape"]
        except (KeyError, TypeError) as exc:
            raise CheckpointError(f"not a replay buffer state (missing {exc})") from exc
        if config != dataclasses.asdict(self.cfg) or tuple(shape) != self._shape():
            raise CheckpointError(
                f"replay checkpoint was made with config {config} and shape {tuple(shape)}; this buffer "
                f"has {dataclasses.asdict(self.cfg)} and {self._shape()}"
            )
        self.storage.load_state_dict(state["storage"])
        self.sampler.load_state_dict(state["sampler"])
        self.writer.load_state_dict(state["writer"])
        self.generator.set_state(state["generator"].cpu())
        self._nonempty = False  # the loaded buffer may hold none

    def _shape(self) -> tuple[int, ...]:
        return (self.num_envs, *self.image_hw, self.pose_dim, self.action_dim, self.ranges_dim)
