"""The SAC core shared by every algorithm (SPEC §7): twin Q, tanh-Gaussian actor, learned temperature,
with an optional contrastive head (paper eq. 2) and importance-weighted critic loss for prioritized replay.

Usage with the replay buffer (the training loop is ``cuprl.train``'s job)::

    cfg = algorithm_config("cuprl")
    agent = Agent(cfg, pose_dim=4, action_dim=3, device="cpu", seed=0)
    replay = ReplayBuffer(ReplayConfig(prioritized=cfg.prioritized), (100, 100), pose_dim=4)
    ...
    batch = replay.sample(cfg.batch_size)
    metrics = agent.update(batch, step, buffer=replay)   # also writes the new priorities
    action = agent.act({"rgb": rgb, "pose": pose}, deterministic=True)   # cuprl: no depth needed

**One update, in order** (``update_with_priorities``; B = batch, F = one encoder forward on B):

1. *Views* (no network): crops drawn from the agent's generator — the query/critic view of s, the key
   view, and s'. ``cuprl``: the RGB stack of s and the depth stack of the same step (one shared window
   when cropping); same-modality pairs: two independent crops of the stack of s.
2. *Target and key, forward only* (``no_grad``): the target encoder runs on s' and on the key view
   (same weights: as in CURL the key encoder *is* the target critic's encoder), once on their
   concatenation for same-modality pairs; for ``cuprl`` the depth stack stands for its frames
   repeated to the RGB-shaped 9 channels (ref code), which the first convolution folds into its
   weights instead of building the repeated stack (``PixelEncoder.forward_conv``'s ``repeat``). From its trunk
   output on s': the target Q heads and — **reordering 1** (``next_action_features="target"``) — the
   actor's next action a' ~ π(·|s'), computed on the *target* trunk instead of a second, online pass on
   s' (CURL). The target conv is the online one lagged by Polyak averaging (τ_enc = 0.05). Cost: 2F
   (1F without a contrastive key; +1F with ``next_action_features="online"``).
3. *Online encoder, once, with grad*: trunk h and features z of s. z feeds the critic loss (Q_i vs
   y = r + γ(1 − done)(min Q̄ − α log π(a'|s')), weighted per sample by the importance weights) **and**
   is the contrastive query. **Reordering 2**: CURL steps the critic (encoder inside) and then the
   contrastive loss in a second backward with a second optimizer over the same encoder (CURL issues
   #20 / #28: two Adam steps per update, one stale). Here ``critic_loss + λ·contrastive_loss`` has
   **one backward and one step** of the encoder optimizer; the Q heads step in the critic optimizer,
   W with the encoder. Cost: 1F forward + ≈1.8F backward.
4. *Actor and α* (every ``actor_update_every``): **reordering 3**: on ``h.detach()`` and
   ``z.detach()`` of step 3 (no extra encoder pass; CURL re-encodes s after the critic step). The conv
   trunk is therefore the pre-step one, the Q heads the post-step ones. The actor loss backpropagates
   into the actor's parameters only (``backward(inputs=...)``), so it can never train the encoder.
   With ``policy_average_tau`` > 0 the averaged policy (conv trunk and actor) then takes a Polyak step.
5. *Targets* (every ``target_update_every``): Polyak Q heads (τ 0.01) and encoder (τ 0.05).
6. *Priorities*: ``combine_td_errors(δ1, δ2)`` = (|δ1| + |δ2|) / 2, no sign cancellation; the buffer
   adds ε.

Pass-equivalents (P = one encoder forward + backward ≈ 2.8F on the reference CPU, SPEC §10):
``cuprl`` / ``curl`` / ``depth-cuprl`` / ``curl-depth`` ≈ 2F + 2.8F = 4.8F ≈ **1.7 P** (ref code ≈ 3.5 P);
``sac-cnn-prio`` ≈ 3.8F ≈ 1.35 P; ``next_action_features="online"`` adds 1F (≈ 2.05 P);
``key_encoder="separate"`` adds a depth-encoder forward + backward (≈ +1 P).
Counted in multiply-adds per sample at the paper config (conv forward C ≈ 62 M, FC head H ≈ 3 M,
P ≈ 190 M): convs 2C + P, heads 5H (target on s' and key, actor on s' and s, actor backward), hidden-1024
MLPs ≈ 18 M: ≈ 347 M ≈ **1.83 P** for ``cuprl``. The image-independent part (heads, MLPs, fused Adam,
Polyak) weighs more at small scale: ≈ 2.0 P by count at batch 32, 64 px.

Priorities: :meth:`Agent.update` writes them when given the buffer; :meth:`update_with_priorities`
returns them instead.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from collections.abc import Mapping
from typing import Any, NamedTuple

import torch
from torch import Tensor, nn

from cuprl.agents.config import AgentConfig
from cuprl.agents.contrastive import (
    ContrastiveHead,
    center_crop,
    crop,
    crop_offsets,
    random_crop,
    random_shift,
    shift,
    shift_offsets,
)
from cuprl.agents.networks import Actor, Critic, IdentityEncoder, PixelEncoder, soft_update, weight_init
from cuprl.agents.optim import FastAdam
from cuprl.envs.spec import ObservationSpec
from cuprl.errors import CheckpointError, ConfigError, ShapeError
from cuprl.replay import combine_td_errors

STATE_FORMAT = 1
BC_LOG_STD_WEIGHT = 0.01
"""Weight of the log σ error beside the mean-action error in the behaviour-cloning term (log σ spans
[−10, 2], the actions (−1, 1)); it keeps the student's exploration noise near the teacher's for RL
fine-tuning."""


class PolicyLabels(NamedTuple):
    """A policy's output on a batch, the distillation target (:meth:`Agent.policy_labels`).

    Attributes:
        action: (B, A) deterministic action tanh(μ) in (−1, 1). log_std: (B, A) log σ.
    """

    action: Tensor
    log_std: Tensor


def critic_loss(q1: Tensor, q2: Tensor, target: Tensor, weights: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """Importance-weighted twin-critic loss: ``mean(w·δ1²) + mean(w·δ2²)``, δ_i = Q_i − y.

    Args:
        q1, q2, target: (B, 1). weights: (B,) importance weights (1 for uniform replay, which gives
            CURL's ``mse(Q1, y) + mse(Q2, y)``).

    Returns:
        ``(loss, td1, td2)``: the scalar loss and the detached TD errors (B, 1).
    """
    w = weights.reshape(-1, 1).to(q1.dtype)
    td1, td2 = q1 - target, q2 - target
    loss = (w * td1.pow(2)).mean() + (w * td2.pow(2)).mean()
    return loss, td1.detach(), td2.detach()


def _get(source: Any, key: str) -> Any:
    return source.get(key) if isinstance(source, Mapping) else getattr(source, key, None)


class Agent:
    """SAC with plugged-in encoder input, contrastive pair and replay weighting (see module docstring).

    Args:
        cfg: the settings (:func:`~cuprl.agents.config.algorithm_config`).
        pose_dim: P, length of the pose vector. action_dim: A (the actions lie in [−1, 1]^A).
        device: where networks and batches live.
        seed: seeds the network init and the agent's own generator (crops, policy noise); None: random.

    Attributes:
        critic, critic_target, actor: the networks; ``critic_target.encoder`` is also the contrastive key
            encoder (CURL). depth_encoder, depth_encoder_target: the ``key_encoder="separate"`` pair,
            else None. contrastive: the W head, or None.
        log_alpha: scalar log temperature. generator: the agent's ``torch.Generator``.
    """

    def __init__(
        self,
        cfg: AgentConfig,
        pose_dim: int,
        action_dim: int = 3,
        device: torch.device | str = "cpu",
        seed: int | None = None,
    ) -> None:
        if not isinstance(cfg, AgentConfig):
            raise ConfigError(f"cfg must be an AgentConfig, got {type(cfg).__name__}")
        for name, value in (("pose_dim", pose_dim), ("action_dim", action_dim)):
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ConfigError(f"Agent: {name}={value!r} must be an integer >= 1")
        self.cfg, self.pose_dim, self.action_dim = cfg, pose_dim, action_dim
        self.device = torch.device(device)
        self.target_entropy = -float(action_dim)  # SAC / CURL: −|A|

        with torch.random.fork_rng(devices=[]):
            if seed is not None:
                torch.manual_seed(int(seed))
            self._build_networks()
        self.generator = torch.Generator(device=self.device)
        if seed is None:
            self.generator.seed()
        else:
            self.generator.manual_seed(int(seed) + 1)
        self._build_optimizers()

    # ------------------------------------------------------------------ construction

    @classmethod
    def for_spec(
        cls,
        cfg: AgentConfig,
        spec: ObservationSpec,
        device: torch.device | str = "cpu",
        seed: int | None = None,
    ) -> Agent:
        """An agent for an env whose observations follow ``spec`` (the env's ``observation_spec``).

        Raises:
            ConfigError: the observation lacks an input the agent reads, or the agent's image size, frame
                stack or range beams differ from the observation's (naming both values).
        """
        reads = {"rgb": cfg.reads_rgb, "depth": cfg.reads_depth}
        lacking = [name for name, needed in reads.items() if needed and not getattr(spec, name)]
        if lacking:
            raise ConfigError(
                f"agent {cfg.algo!r} reads {' and '.join(lacking)} but the env's observation has none; make "
                f"the env render {' and '.join(lacking)}"
            )
        if cfg.policy_input != "state" and spec.camera:
            got = {"image_size": spec.image_hw, "frame_stack": spec.frame_stack}
            want = {"image_size": (cfg.image_size, cfg.image_size), "frame_stack": cfg.frame_stack}
            for name in got:
                if got[name] != want[name]:
                    raise ConfigError(
                        f"AgentConfig.{name}={want[name]} but the env's observation has {got[name]}; set the "
                        "agent from the env (RunConfig derives it)"
                    )
        if (cfg.policy_input == "state" or cfg.privileged_critic) and cfg.range_beams != spec.range_beams:
            raise ConfigError(
                f"AgentConfig.range_beams={cfg.range_beams} but the env's observation has {spec.range_beams} "
                "range beams; turn the range sensor on or set range_beams to match"
            )
        return cls(cfg, spec.pose_dim, spec.action_dim, device, seed)

    def _make_encoder(self, in_channels: int) -> nn.Module:
        cfg = self.cfg
        return PixelEncoder(
            in_channels,
            cfg.encoder_px,
            cfg.feature_dim,
            cfg.num_conv_layers,
            cfg.num_filters,
            cfg.channels_last,
        )

    def _build_networks(self) -> None:
        cfg, p, a = self.cfg, self.pose_dim, self.action_dim
        if cfg.policy_input == "state":
            # Ranges in metres, scaled to (0, 1] as the pixel encoders scale uint8 frames.
            encoder: nn.Module = IdentityEncoder(cfg.range_beams, scale=1.0 / cfg.range_max_m)
        else:
            encoder = self._make_encoder(cfg.in_channels)
        privileged = cfg.range_beams if cfg.privileged_critic else 0
        self.critic = Critic(encoder, p, a, cfg.hidden_dim, privileged_dim=privileged)
        self.actor = Actor(
            encoder.flat_dim,
            cfg.feature_dim,
            p,
            a,
            cfg.hidden_dim,
            encoder.is_pixel,
            cfg.log_std_min,
            cfg.log_std_max,
        )
        self.contrastive = ContrastiveHead(cfg.feature_dim) if cfg.contrastive != "none" else None
        self.depth_encoder = None
        if cfg.key_encoder == "separate" and cfg.contrastive == "rgb-depth":
            self.depth_encoder = self._make_encoder(cfg.frame_stack)
        for module in (self.critic, self.actor, self.depth_encoder):
            if module is not None:
                module.apply(weight_init)
        self.critic_target = copy.deepcopy(self.critic)
        self.depth_encoder_target = copy.deepcopy(self.depth_encoder)
        # policy_average_tau > 0: the averaged policy (conv trunk and actor), frozen, following the online
        # one after every actor step; the deterministic actions come from it
        self.average_encoder = self.average_actor = None
        if cfg.policy_average_tau > 0:
            self.average_encoder = copy.deepcopy(self.critic.encoder)
            self.average_actor = copy.deepcopy(self.actor)
        frozen = (self.critic_target, self.depth_encoder_target, self.average_encoder, self.average_actor)
        for module in frozen:
            if module is not None:
                module.requires_grad_(False)
        fmt = torch.channels_last if cfg.channels_last else torch.contiguous_format
        for module in self._modules().values():
            module.to(self.device, memory_format=fmt)

    def _modules(self) -> dict[str, nn.Module]:
        mods = {"critic": self.critic, "critic_target": self.critic_target, "actor": self.actor}
        optional = ("contrastive", "depth_encoder", "depth_encoder_target")
        for name in (*optional, "average_encoder", "average_actor"):
            if getattr(self, name) is not None:
                mods[name] = getattr(self, name)
        return mods

    def _build_optimizers(self) -> None:
        cfg = self.cfg
        # Fused Adam: one kernel per step instead of ~10 memory-bound passes per tensor (4x faster on CPU
        # for the ~9 M parameters of the paper config, where the for-loop Adam costs ~0.25 encoder passes),
        # with its per-step Python bookkeeping done once (FastAdam: ~30-55 us less per step at the `cpu`
        # preset's sizes).
        adam = FastAdam if self.device.type in ("cpu", "cuda") else torch.optim.Adam
        self.log_alpha = torch.tensor(math.log(cfg.init_temperature), device=self.device, requires_grad=True)
        self.actor_opt = adam(self.actor.parameters(), cfg.actor_lr, betas=(cfg.actor_beta1, 0.999))
        self.critic_opt = adam(self.critic.q_parameters(), cfg.critic_lr, betas=(cfg.critic_beta1, 0.999))
        # The encoder's one optimizer (CURL #20/#28): its parameters are in no other optimizer.
        self.encoder_params = list(self.critic.encoder.parameters())
        for module in (self.contrastive, self.depth_encoder):
            if module is not None:
                self.encoder_params += list(module.parameters())
        self.encoder_opt = (
            adam(self.encoder_params, cfg.encoder_lr, betas=(0.9, 0.999)) if self.encoder_params else None
        )
        self.alpha_opt = adam([self.log_alpha], cfg.alpha_lr, betas=(cfg.alpha_beta1, 0.999))

    def set_lr_scale(self, scale: float) -> None:
        """Set every optimizer's learning rate to ``scale`` times its configured one (``actor_lr``,
        ``critic_lr``, ``encoder_lr``, ``alpha_lr``): a decaying schedule (``schedule.lr_decay_from``)."""
        cfg = self.cfg
        base = {
            "actor": cfg.actor_lr,
            "critic": cfg.critic_lr,
            "alpha": cfg.alpha_lr,
            "encoder": cfg.encoder_lr,
        }
        for name, opt in self.optimizers().items():
            for group in opt.param_groups:
                group["lr"] = base[name] * scale

    def optimizers(self) -> dict[str, torch.optim.Optimizer]:
        """The agent's optimizers by name (``encoder`` absent for the state baseline)."""
        opts = {"actor": self.actor_opt, "critic": self.critic_opt, "alpha": self.alpha_opt}
        if self.encoder_opt is not None:
            opts["encoder"] = self.encoder_opt
        return opts

    def policy_networks(self, averaged: bool = True) -> tuple[nn.Module, Actor]:
        """(encoder, actor) of the policy: the averaged copies when ``policy_average_tau`` > 0 and
        ``averaged``, else the online ones. The actor reads the encoder's ``forward_conv`` output."""
        if averaged and self.average_actor is not None:
            assert self.average_encoder is not None
            return self.average_encoder, self.average_actor
        return self.critic.encoder, self.actor

    def update_policy_average(self) -> None:
        """Polyak step of the averaged policy towards the online one (τ = ``policy_average_tau``); a
        no-op when averaging is off."""
        if self.average_actor is None:
            return
        tau = self.cfg.policy_average_tau
        soft_update(self.critic.encoder, self.average_encoder, tau)
        soft_update(self.actor, self.average_actor, tau)

    @property
    def alpha(self) -> Tensor:
        """The temperature α = exp(log α), detached scalar."""
        return self.log_alpha.detach().exp()

    # ------------------------------------------------------------------ acting
    @torch.no_grad()
    def act(self, obs: Any, deterministic: bool = False) -> Tensor:
        """Actions for a batch of observations.

        Args:
            obs: a mapping (or an object with attributes, e.g. ``TensorObs``) holding ``pose`` (B, P) and
                the policy input only: ``rgb`` (B, 3k, H, W) uint8 for RGB policies — ``depth`` is never
                read, so ``cuprl`` acts from RGB and pose alone (paper §5) —, ``depth`` (B, k, H, W)
                uint8 for depth policies, ``ranges`` (B, R) float metres for ``sac`` (the env's
                ``range_sensor=True`` observation; scaled by ``1 / range_max_m`` inside the networks).
            deterministic: tanh(μ) (evaluation), drawing nothing from the agent's generator, instead of a
                sample drawn from it; with ``policy_average_tau`` > 0 that of the averaged policy.

        Returns:
            (B, A) float32 actions in (−1, 1), on the agent's device.
        """
        mu, pi, _ = self._policy(obs, sample=not deterministic)
        return mu if deterministic else pi

    @torch.no_grad()
    def policy_labels(self, obs: Any) -> PolicyLabels:
        """The policy's deterministic action and log σ on ``obs`` (read as :meth:`act` reads it): what a
        teacher gives its student to imitate."""
        mu, _, log_std = self._policy(obs, sample=False)
        return PolicyLabels(mu, log_std)

    def _policy(self, obs: Any, sample: bool = True) -> tuple[Tensor, Tensor | None, Tensor]:
        """(tanh μ, a sample or None, log σ) of the policy on an observation (centre-cropped where it
        crops); without ``sample`` nothing is drawn from the agent's generator."""
        pose = self._tensor(_get(obs, "pose"), "pose").to(torch.float32)
        x = self._policy_obs(obs, next_obs=False, batch=pose.shape[0])
        if self.cfg.crop_size is not None:
            x = center_crop(x, self.cfg.crop_size)
        encoder, actor = self.policy_networks(averaged=not sample)
        h = encoder.forward_conv(x)
        mu, pi, _, log_std = actor(h, pose, self.generator, compute_log_pi=False, sample=sample)
        return mu, pi, log_std

    def _tensor(self, x: Any, name: str) -> Tensor:
        if x is None:
            raise ShapeError(
                f"the observation or batch has no '{name}' (policy_input={self.cfg.policy_input!r})"
            )
        return torch.as_tensor(x, device=self.device)

    def _policy_obs(self, source: Any, next_obs: bool, batch: int) -> Tensor:
        """The policy input of ``source`` (an obs or a batch): rgb / depth stack or the range vector."""
        kind = self.cfg.policy_input
        if kind == "state":
            if self.cfg.range_beams == 0:
                return torch.zeros(batch, 0, device=self.device)
            kind = "ranges"
        key = f"next_{kind}" if next_obs else kind
        return self._ranges(source, key) if kind == "ranges" else self._tensor(_get(source, key), key)

    def _ranges(self, source: Any, key: str) -> Tensor:
        """The (B, range_beams) range vector ``key`` (``ranges`` or ``next_ranges``) of ``source``."""
        x = self._tensor(_get(source, key), key)
        if x.dim() != 2 or x.shape[1] != self.cfg.range_beams:
            raise ShapeError(
                f"'{key}' has shape {tuple(x.shape)}; this agent expects (B, {self.cfg.range_beams}) "
                "(AgentConfig.range_beams, the env's range-sensor beams)"
            )
        return x

    # ------------------------------------------------------------------ learning
    def update(
        self,
        batch: Any,
        step: int,
        buffer: Any | None = None,
        teacher: PolicyLabels | None = None,
        sync: bool = True,
    ) -> dict[str, float] | dict[str, Tensor]:
        """One SAC (+ contrastive) update; with ``buffer``, also writes the batch's new priorities.

        Args:
            batch: a :class:`~cuprl.replay.ReplayBatch` (or any object with its fields; ``ranges`` and
                ``next_ranges`` (B, R) for ``sac``).
            step: the update's index; the actor / α and the targets update when it is a multiple of
                ``actor_update_every`` / ``target_update_every``.
            buffer: a :class:`~cuprl.replay.ReplayBuffer`: ``buffer.update_priorities(batch.indices,
                td_abs, batch.sampled_at)`` is called (a no-op for uniform replay).
            teacher: a teacher's :class:`PolicyLabels` for the batch's observations (distillation): the
                actor then learns by behaviour cloning (``bc_weight``, through the encoder too) instead
                of the SAC actor loss, and α is held.
            sync: return floats (one device sync); False returns detached 0-d tensors on the agent's
                device instead, so that a training loop can average them without waiting on the device.

        Returns:
            Namespaced float metrics: ``train/critic_loss``, ``train/q_mean``, ``train/target_q_mean``,
            ``train/td_abs_mean``, ``train/alpha``; with a contrastive pair ``train/contrastive_loss``,
            ``train/contrastive_acc``; on actor steps ``train/actor_loss``, ``train/alpha_loss``,
            ``train/entropy`` (−log π mean); with a teacher ``train/bc_loss`` and its mean-action part
            ``train/bc_action_mse``.
        """
        metrics, td_abs = self.update_with_priorities(batch, step, teacher, sync)
        if buffer is not None:
            buffer.update_priorities(batch.indices, td_abs, getattr(batch, "sampled_at", None))
        return metrics

    def update_with_priorities(
        self, batch: Any, step: int, teacher: PolicyLabels | None = None, sync: bool = True
    ) -> tuple[dict[str, float] | dict[str, Tensor], Tensor]:
        """:meth:`update` without the buffer: returns ``(metrics, td_abs)``, td_abs (B,) the combined
        |δ| of the twin critics for ``buffer.update_priorities``."""
        cfg = self.cfg
        pose = batch.pose.to(self.device, torch.float32)
        next_pose = batch.next_pose.to(self.device, torch.float32)
        action = batch.action.to(self.device, torch.float32)
        reward = batch.reward.to(self.device, torch.float32).reshape(-1, 1)
        not_done = 1.0 - batch.done.to(self.device, torch.float32).reshape(-1, 1)
        weights = batch.weights.to(self.device, torch.float32)
        obs, next_obs, key_obs = self._training_views(batch, pose.shape[0])
        priv, next_priv = self._privileged(batch)
        out: dict[str, Tensor] = {}

        # 2. target and key: forward only
        with torch.no_grad():
            h_next, k = self._target_and_key(next_obs, key_obs)
            h_act = (
                self.critic.encoder.forward_conv(next_obs) if cfg.next_action_features == "online" else h_next
            )
            _, next_action, next_log_pi, _ = self.actor(h_act, next_pose, generator=self.generator)
            z_next = self.critic_target.encoder.head(h_next)
            tq1, tq2 = self.critic_target.q(z_next, next_pose, next_action, next_priv)
            discount = getattr(batch, "discount", None)  # n-step returns: γ^m per transition
            gamma = (
                cfg.discount if discount is None else discount.to(self.device, torch.float32).reshape(-1, 1)
            )
            target_q = reward + not_done * gamma * (torch.min(tq1, tq2) - self.alpha * next_log_pi)

        # 3. online encoder once: critic loss + contrastive loss, one backward, one encoder step
        h = self.critic.encoder.forward_conv(obs)
        z = self.critic.encoder.head(h)
        q1, q2 = self.critic.q(z, pose, action, priv)
        loss, td1, td2 = critic_loss(q1, q2, target_q, weights)
        out["train/critic_loss"] = loss.detach()
        if self.contrastive is not None:
            c_loss, c_acc = self._contrastive_loss(z, k, key_obs)
            loss = loss + cfg.contrastive_weight * c_loss
            out["train/contrastive_loss"], out["train/contrastive_acc"] = c_loss.detach(), c_acc
        if teacher is not None:  # distillation: the actor imitates, through the encoder's trunk h
            bc, action_error = self._bc_loss(h, pose, teacher)
            loss = loss + cfg.bc_weight * bc
            out["train/bc_loss"], out["train/bc_action_mse"] = bc.detach(), action_error
            self.actor_opt.zero_grad(set_to_none=True)
        self.critic_opt.zero_grad(set_to_none=True)
        if self.encoder_opt is not None:
            self.encoder_opt.zero_grad(set_to_none=True)
        loss.backward()
        self.critic_opt.step()
        if self.encoder_opt is not None:
            self.encoder_opt.step()

        # 4. actor and temperature on the detached features of step 3 (the teacher's labels instead)
        if teacher is not None:
            self.actor_opt.step()
            self.update_policy_average()
        elif step % cfg.actor_update_every == 0:
            out.update(self._update_actor_and_alpha(h.detach(), z.detach(), pose, priv))

        # 5. Polyak targets
        if step % cfg.target_update_every == 0:
            self.update_targets()

        td_abs = combine_td_errors(td1, td2).reshape(-1)
        out["train/q_mean"] = q1.detach().mean()
        out["train/target_q_mean"] = target_q.mean()
        out["train/td_abs_mean"] = td_abs.mean()
        out["train/alpha"] = self.alpha
        with torch.no_grad():  # one stack, no detach per metric (each is a 0-d float32 as a rule)
            values = torch.stack(
                [
                    v if v.dim() == 0 and v.dtype == torch.float32 else v.reshape(()).float()
                    for v in out.values()
                ]
            )
        return dict(zip(out, values.tolist() if sync else values.unbind())), td_abs  # tolist: one sync

    def _privileged(self, batch: Any) -> tuple[Tensor | None, Tensor | None]:
        """The critics' privileged vectors of s and s' (scaled ranges), or (None, None)."""
        if not self.cfg.privileged_critic:
            return None, None
        scale = 1.0 / self.cfg.range_max_m
        ranges, next_ranges = (
            self._ranges(batch, key).to(torch.float32) * scale for key in ("ranges", "next_ranges")
        )
        return ranges, next_ranges

    def _bc_loss(self, h: Tensor, pose: Tensor, teacher: PolicyLabels) -> tuple[Tensor, Tensor]:
        """Behaviour cloning: squared error of the actor's tanh(μ) and log σ (on trunk ``h``, with grad)
        to the teacher's; also the detached mean-action part alone."""
        mu, _, _, log_std = self.actor(h, pose, generator=self.generator, compute_log_pi=False)
        action = teacher.action.to(self.device, torch.float32)
        teacher_log_std = teacher.log_std.to(self.device, torch.float32)
        if action.shape != mu.shape or teacher_log_std.shape != log_std.shape:
            raise ShapeError(
                f"teacher labels have shapes {tuple(action.shape)}, {tuple(teacher_log_std.shape)}; the "
                f"student's actions are {tuple(mu.shape)}"
            )
        err = (mu - action).pow(2).mean()
        return err + BC_LOG_STD_WEIGHT * (log_std - teacher_log_std).pow(2).mean(), err.detach()

    def _training_views(self, batch: Any, b: int) -> tuple[Tensor, Tensor, Tensor | None]:
        """(obs view, next-obs view, key view or None), cropped (and shifted) with the agent's generator."""
        cfg, g = self.cfg, self.generator
        obs = self._policy_obs(batch, next_obs=False, batch=b)
        next_obs = self._policy_obs(batch, next_obs=True, batch=b)
        c = cfg.crop_size
        key = None
        if cfg.contrastive == "rgb-depth":
            key = self._tensor(_get(batch, "depth"), "depth")  # the same step's depth stack
            if c is not None:  # one window for both: the pair stays pixel-aligned
                top, left = crop_offsets(b, obs.shape[-1], c, g, self.device)
                obs, key = crop(obs, top, left, c), crop(key, top, left, c)
        elif cfg.contrastive in ("rgb-rgb", "depth-depth"):  # two independent crops (CURL)
            anchor = random_crop(obs, c, g)
            key, obs = random_crop(obs, c, g), anchor
        elif c is not None:
            obs = random_crop(obs, c, g)
        if c is not None:
            next_obs = random_crop(next_obs, c, g)
        if cfg.augment == "shift":  # DrQ: s and s' shifted independently; a depth key shares s's shift
            pad = cfg.shift_px
            top, left = shift_offsets(b, pad, g, self.device)
            obs, next_obs = shift(obs, top, left, pad), random_shift(next_obs, pad, g)
            if key is not None:
                aligned = cfg.contrastive == "rgb-depth"
                key = shift(key, top, left, pad) if aligned else random_shift(key, pad, g)
        return obs, next_obs, key

    def _target_and_key(self, next_obs: Tensor, key_obs: Tensor | None) -> tuple[Tensor, Tensor | None]:
        """Target-encoder trunk on s' (B, flat) and the keys (B, F) — one batched forward when the key
        encoder is the target encoder."""
        encoder = self.critic_target.encoder
        if key_obs is None:
            return encoder.forward_conv(next_obs), None
        if self.depth_encoder_target is not None:
            return encoder.forward_conv(next_obs), self.depth_encoder_target(key_obs)
        if self.cfg.contrastive == "rgb-depth":  # ref code: each depth frame repeated to 3 channels,
            # which the first convolution folds into its weights (PixelEncoder.forward_conv's repeat)
            return encoder.forward_conv(next_obs), encoder.head(encoder.forward_conv(key_obs, repeat=3))
        b = next_obs.shape[0]
        h = encoder.forward_conv(torch.cat([next_obs, key_obs], dim=0))
        return h[:b], encoder.head(h[b:])

    def _contrastive_loss(self, q: Tensor, k: Tensor, key_obs: Tensor) -> tuple[Tensor, Tensor]:
        assert self.contrastive is not None
        loss, acc = self.contrastive(q, k)
        if self.depth_encoder is not None:  # separate key encoder: train it by the mirrored term
            mirrored, _ = self.contrastive(self.depth_encoder(key_obs), q.detach())
            loss = 0.5 * (loss + mirrored)
        return loss, acc

    def _update_actor_and_alpha(
        self, h: Tensor, z: Tensor, pose: Tensor, privileged: Tensor | None = None
    ) -> dict[str, Tensor]:
        """Actor and α steps on detached trunk features ``h`` and critic features ``z`` (no encoder grad);
        ``privileged``: the asymmetric critic's extra input (the actor never reads it)."""
        _, pi, log_pi, _ = self.actor(h, pose, generator=self.generator)
        aq1, aq2 = self.critic.q(z, pose, pi, privileged)
        actor_loss = (self.alpha * log_pi - torch.min(aq1, aq2)).mean()
        self.actor_opt.zero_grad(set_to_none=True)
        actor_loss.backward(inputs=list(self.actor.parameters()))  # never the critic or the encoder
        self.actor_opt.step()
        self.update_policy_average()
        alpha_loss = (self.log_alpha.exp() * (-log_pi - self.target_entropy).detach()).mean()
        self.alpha_opt.zero_grad(set_to_none=True)
        alpha_loss.backward()
        self.alpha_opt.step()
        return {
            "train/actor_loss": actor_loss.detach(),
            "train/alpha_loss": alpha_loss.detach(),
            "train/entropy": -log_pi.detach().mean(),
        }

    def update_targets(self) -> None:
        """Polyak: target Q heads at τ = critic_tau, target (= key) encoder and the separate depth
        encoder's copy at τ = encoder_tau."""
        cfg = self.cfg
        soft_update(self.critic.q_parameters(), self.critic_target.q_parameters(), cfg.critic_tau)
        soft_update(self.critic.encoder, self.critic_target.encoder, cfg.encoder_tau)
        if self.depth_encoder is not None:
            soft_update(self.depth_encoder, self.depth_encoder_target, cfg.encoder_tau)

    # ------------------------------------------------------------------ checkpoints
    def state_dict(self) -> dict[str, Any]:
        """Networks, targets (incl. the key encoder), W, log α, every optimizer and the generator."""
        return {
            "format": STATE_FORMAT,
            "config": dataclasses.asdict(self.cfg),
            "dims": (self.pose_dim, self.action_dim),
            "modules": {name: m.state_dict() for name, m in self._modules().items()},
            "log_alpha": self.log_alpha.detach().clone(),
            "optimizers": {name: opt.state_dict() for name, opt in self.optimizers().items()},
            "generator": self.generator.get_state(),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore :meth:`state_dict` output into this identically configured agent.

        Raises:
            CheckpointError: not an agent state, or one made with another config or dimensions.
        """
        try:
            fmt, config, dims = state["format"], state["config"], tuple(state["dims"])
        except (KeyError, TypeError) as exc:
            raise CheckpointError(f"not an agent state (missing {exc})") from exc
        if fmt != STATE_FORMAT:
            raise CheckpointError(f"agent state format {fmt!r}; this version reads {STATE_FORMAT}")
        mine = dataclasses.asdict(self.cfg)
        # Keys added since the checkpoint was written take their defaults, which keep the old behaviour.
        added = {f.name: f.default for f in dataclasses.fields(AgentConfig) if f.name not in config}
        config = {**added, **config}
        if config != mine or dims != (self.pose_dim, self.action_dim):
            diff = sorted(k for k in mine if config.get(k) != mine[k])
            raise CheckpointError(
                f"agent checkpoint differs from this agent in {diff or 'dims'}: checkpoint "
                f"{ {k: config.get(k) for k in diff} } dims {dims}; this agent "
                f"{ {k: mine[k] for k in diff} } dims {(self.pose_dim, self.action_dim)}"
            )
        for name, module in self._modules().items():
            module.load_state_dict(state["modules"][name])
        with torch.no_grad():
            self.log_alpha.copy_(state["log_alpha"])
        for name, opt in self.optimizers().items():
            opt.load_state_dict(state["optimizers"][name])
        self.generator.set_state(state["generator"].cpu())
