"""Agent settings and the algorithm registry (SPEC §7): one SAC core, six configurations.

=============== ============ ====================== =========== =========================
algorithm        policy input contrastive pair       replay      crop (default)
=============== ============ ====================== =========== =========================
``cuprl``        RGB stack    RGB / depth, same step prioritized none (paper: unmodified)
``depth-cuprl``  depth stack  depth / depth, 2 crops prioritized 100 → 84 (CURL)
``curl-depth``   depth stack  depth / depth, 2 crops uniform     100 → 84 (CURL)
``curl``         RGB stack    RGB / RGB, 2 crops     uniform     100 → 84 (CURL)
``sac-cnn-prio`` depth stack  none                   prioritized none
``sac``          state        none                   uniform     (no images)
``cuprl-priv``   RGB stack    RGB / depth, same step prioritized none; critics also see the ranges
=============== ============ ====================== =========== =========================

``sac`` is the state baseline *(ours, after Grando et al.)*: pose + a 20-beam range-sensor vector,
no images, uniform replay.

``cuprl-priv`` *(ours, issue 15)* is ``cuprl`` with an **asymmetric critic** (Pinto et al. 2017): the
twin Q functions (and their targets) also read the privileged 20-beam range vector, which only the
simulator has; the actor still sees RGB and pose only, so the deployed / exported policy is ``cuprl``'s.

Two more training options apply to any image algorithm (documented ``--set`` switches, not new names):
``agent.augment="shift"`` (DrQ's random shift of every training view, beside or instead of the
contrastive loss: ``agent.contrastive_weight=0``) and distillation from a state teacher
(``cuprl train --teacher RUN``, :mod:`cuprl.train.teacher`), whose behaviour-cloning term weighs
``agent.bc_weight``.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
from dataclasses import dataclass
from typing import Any

from cuprl.config import check_choice, check_positive
from cuprl.errors import ConfigError

POLICY_INPUTS = ("rgb", "depth", "state")
CONTRASTIVE_PAIRS = ("none", "rgb-depth", "depth-depth", "rgb-rgb")
KEY_ENCODERS = ("replicated", "separate")
AUGMENTATIONS = ("none", "shift")
NEXT_ACTION_FEATURES = ("target", "online")

#: name → (policy_input, contrastive, prioritized, privileged_critic, default crop_size at image_size 100)
ALGORITHMS: dict[str, dict[str, Any]] = {
    name: dict(zip(("policy_input", "contrastive", "prioritized", "privileged_critic", "crop_size"), row))
    for name, row in {
        "cuprl": ("rgb", "rgb-depth", True, False, None),
        "depth-cuprl": ("depth", "depth-depth", True, False, 84),
        "curl-depth": ("depth", "depth-depth", False, False, 84),
        "curl": ("rgb", "rgb-rgb", False, False, 84),
        "sac-cnn-prio": ("depth", "none", True, False, None),
        "sac": ("state", "none", False, False, None),
        "cuprl-priv": ("rgb", "rgb-depth", True, True, None),
    }.items()
}
# What makes an algorithm that algorithm:
_IDENTITY = ("policy_input", "contrastive", "prioritized", "privileged_critic")
ALGORITHM_LABELS = {
    "cuprl": "CUPRL",
    "depth-cuprl": "Depth-CUPRL",
    "curl-depth": "CURL (Depth)",
    "curl": "CURL (Classic)",
    "sac-cnn-prio": "SAC (CNN prio.)",
    "sac": "SAC (state)",
    "cuprl-priv": "CUPRL + privileged critic",
}
"""Each algorithm's name in the paper's tables (``sac`` and ``cuprl-priv``, ours, are not in them); the
registry's order is the tables' row order."""
PAPER_ALGORITHMS = ("cuprl", "depth-cuprl", "curl-depth", "curl", "sac-cnn-prio")
"""The five algorithms of the paper's Tables 1-2, in its order."""


@dataclass(frozen=True)
class AgentConfig:
    """One SAC agent's settings. Build with :func:`algorithm_config`; defaults are ``cuprl``'s.

    Attributes:
        algo: a registered name (see the module table) or ``"custom"`` (any consistent combination).
        policy_input: what actor and critics see: ``rgb`` (3k-channel stack), ``depth`` (k channels) or
            ``state`` (pose + range beams).
        contrastive: the contrastive pair (query / key), ``none`` for no contrastive loss (paper eq. 2).
        prioritized: proportional prioritized replay; the replay buffer must be built to match
            (``ReplayConfig(prioritized=cfg.prioritized)``).
        privileged_critic: asymmetric actor-critic *(ours, issue 15)*: the Q functions also read the
            range vector (``ranges / range_max_m``, ``range_beams`` long), the actor does not. The
            training env must have the range sensor on (RunConfig does it); acting needs no ranges.
        key_encoder: for ``rgb-depth`` only. ``replicated`` *(ref code, faithful default)*: the depth
            stack, each frame repeated 3×, goes through the RGB-shaped momentum (target) encoder.
            ``separate`` *(ours)*: a depth encoder of its own whose Polyak copy gives the keys; it is
            trained by the mirrored term (depth query vs. the detached RGB features).
        next_action_features: the conv features the actor's next action a' ~ π(·|s') is computed from
            in the critic target. ``target`` *(ours, the default)*: the target encoder's trunk output on
            s', already computed for Q̄(s', a'): saves one encoder forward per update. ``online``
            *(CURL)*: one more online-encoder forward on s'.
        discount: γ *(ref code: 0.99)*. init_temperature: initial α *(ref code: 0.1)*.
        alpha_lr, alpha_beta1: temperature Adam lr and β1 *(ref code: 1e-4, 0.5)*.
        actor_lr, actor_beta1, critic_lr, critic_beta1, encoder_lr: Adam settings *(ref code: 1e-3,
            0.9, 1e-3, 0.9, 1e-3)*; the encoder (and W) have their own optimizer.
        actor_update_every: actor and α step every this many updates *(ref code: 2)*.
        target_update_every: Polyak target update every this many updates *(ref code: 2)*.
        critic_tau, encoder_tau: Polyak rates of the Q heads and of the encoder *(ref code: 0.01, 0.05)*.
        batch_size: transitions per update *(ref code: 170)*.
        hidden_dim: width of the actor trunk and of each Q function's two hidden layers *(ref code: 1024)*.
        feature_dim: encoder output size *(paper / CURL: 50)*.
        num_conv_layers, num_filters: the conv trunk *(paper / CURL: 4, 32)*.
        image_size: side in px of the env's frames *(paper: 100)*.
        frame_stack: frames per stack, k *(paper: 3)*.
        crop_size: side in px of the random crop the encoder sees in training (centre crop when
            acting), None for no crop. Required (< image_size) for same-modality pairs, whose two views
            are two random crops of the same stack *(CURL: 100 → 84)*; with ``rgb-depth`` the query and
            key share the crop window, so the pair stays pixel-aligned.
        log_std_min, log_std_max: the actor's log σ bounds *(CURL: −10, 2)*.
        contrastive_weight: weight of the contrastive loss in the summed encoder loss *(CURL: 1)*.
        range_beams: length of the range-sensor vector of the ``state`` input *(ref code: 20)*; 0 gives a
            pose-only state. The env must match: ``range_sensor=True`` (20 beams by default).
        range_max_m: m, the ``state`` input's ranges are divided by it before the networks, so beams in
            [0.5, 10] m reach them in [0.05, 1] *(ours; the range sensor's ``max_m``, ref code: 10)*.
        channels_last: convolutions in ``channels_last`` memory format *(ours, SPEC §10)*.
        augment: ``shift`` *(DrQ, Kostrikov et al. 2021; ours for this paper, issue 15)*: every training
            view (s, s' and the key) is shifted by up to ``shift_px`` px with edge replication, drawn per
            sample (s and its depth key share the shift, so the pair stays aligned); ``none``: no shift.
        shift_px: the largest shift of ``augment="shift"`` *(DrQ: 4 at 84 px)*.
        bc_weight: weight of the behaviour-cloning term when an update is given a teacher's labels
            (distillation, :mod:`cuprl.train.teacher`): the squared error of the actor's mean action and
            log σ to the teacher's, back-propagated into the actor *and* the encoder. While labels are
            given the actor learns from them only (no SAC actor loss, α is held).
        policy_average_tau: 0 (the default: off), or the Polyak rate of an averaged copy of the policy
            (the actor, and for image inputs the conv trunk it reads) that follows the online one after
            every actor step *(ours; weight averaging, Nikishin et al. 2018)*. Deterministic actions —
            evaluation, ``best.pt``'s selection, a teacher's labels, the ONNX export — then come from the
            average; exploration and the critic target keep the online actor. 1/τ is the averaging
            horizon in actor steps.
    """

    algo: str = "cuprl"
    policy_input: str = "rgb"
    contrastive: str = "rgb-depth"
    prioritized: bool = True
    key_encoder: str = "replicated"
    next_action_features: str = "target"
    discount: float = 0.99
    init_temperature: float = 0.1
    alpha_lr: float = 1e-4
    alpha_beta1: float = 0.5
    actor_lr: float = 1e-3
    actor_beta1: float = 0.9
    critic_lr: float = 1e-3
    critic_beta1: float = 0.9
    encoder_lr: float = 1e-3
    actor_update_every: int = 2
    target_update_every: int = 2
    critic_tau: float = 0.01
    encoder_tau: float = 0.05
    batch_size: int = 170
    hidden_dim: int = 1024
    feature_dim: int = 50
    num_conv_layers: int = 4
    num_filters: int = 32
    image_size: int = 100
    frame_stack: int = 3
    crop_size: int | None = None
    log_std_min: float = -10.0
    log_std_max: float = 2.0
    contrastive_weight: float = 1.0
    range_beams: int = 20
    range_max_m: float = 10.0
    channels_last: bool = True
    privileged_critic: bool = False
    augment: str = "none"
    shift_px: int = 4
    bc_weight: float = 1.0
    policy_average_tau: float = 0.0

    def __post_init__(self) -> None:
        check_choice("AgentConfig.algo", self.algo, (*ALGORITHMS, "custom"))
        check_choice("AgentConfig.policy_input", self.policy_input, POLICY_INPUTS)
        check_choice("AgentConfig.contrastive", self.contrastive, CONTRASTIVE_PAIRS)
        check_choice("AgentConfig.key_encoder", self.key_encoder, KEY_ENCODERS)
        check_choice("AgentConfig.next_action_features", self.next_action_features, NEXT_ACTION_FEATURES)
        check_choice("AgentConfig.augment", self.augment, AUGMENTATIONS)
        for name in ("prioritized", "channels_last", "privileged_critic"):
            if not isinstance(getattr(self, name), bool):
                raise ConfigError(f"AgentConfig.{name}={getattr(self, name)!r} must be true or false")
        ints = ("actor_update_every", "target_update_every", "batch_size", "hidden_dim", "feature_dim")
        ints += ("num_conv_layers", "num_filters", "image_size", "frame_stack", "shift_px")
        for name in ints:
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ConfigError(f"AgentConfig.{name}={value!r} must be an integer >= 1")
        if (
            not isinstance(self.range_beams, int)
            or isinstance(self.range_beams, bool)
            or self.range_beams < 0
        ):
            raise ConfigError(f"AgentConfig.range_beams={self.range_beams!r} must be an integer >= 0")
        for name in ("init_temperature", "alpha_lr", "actor_lr", "critic_lr", "encoder_lr", "range_max_m"):
            check_positive(f"AgentConfig.{name}", getattr(self, name))
        unit = ("discount", "alpha_beta1", "actor_beta1", "critic_beta1", "critic_tau", "encoder_tau")
        for name in (*unit, "policy_average_tau"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or isinstance(value, bool) or not 0 <= value <= 1:
                raise ConfigError(f"AgentConfig.{name}={value!r} must be a number in [0, 1]")
        if not self.log_std_min < self.log_std_max:
            raise ConfigError(
                f"AgentConfig.log_std_min={self.log_std_min} must be below log_std_max={self.log_std_max}"
            )
        for name in ("contrastive_weight", "bc_weight"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 <= value < math.inf:
                raise ConfigError(f"AgentConfig.{name}={value!r} must be a finite number >= 0")
        self._check_consistency()

    def _check_consistency(self) -> None:
        if self.algo != "custom":
            row = ALGORITHMS[self.algo]
            clash = [
                f"{k}={getattr(self, k)!r} (the algorithm's: {row[k]!r})"
                for k in _IDENTITY
                if getattr(self, k) != row[k]
            ]
            if clash:
                raise ConfigError(
                    f"AgentConfig: algo={self.algo!r} conflicts with {', '.join(clash)}; use the "
                    "algorithm's values or algo='custom' for a new combination"
                )
        needs = {"rgb-depth": "rgb", "rgb-rgb": "rgb", "depth-depth": "depth"}
        if self.contrastive != "none" and needs[self.contrastive] != self.policy_input:
            raise ConfigError(
                f"AgentConfig: contrastive={self.contrastive!r} needs policy_input="
                f"{needs[self.contrastive]!r}, got {self.policy_input!r}"
            )
        if self.key_encoder == "separate" and self.contrastive != "rgb-depth":
            raise ConfigError(
                f"AgentConfig: key_encoder='separate' applies to the rgb-depth pair only (contrastive="
                f"{self.contrastive!r}); use key_encoder='replicated'"
            )
        if self.privileged_critic and (self.policy_input == "state" or self.range_beams < 1):
            raise ConfigError(
                "AgentConfig: privileged_critic gives image critics the range vector; it needs an image "
                f"policy_input (got {self.policy_input!r}) and range_beams >= 1 (got {self.range_beams})"
            )
        if self.augment != "none" and self.policy_input == "state":
            raise ConfigError("AgentConfig: augment applies to image inputs; set it to 'none' for 'state'")
        if self.crop_size is not None:
            if self.policy_input == "state":
                raise ConfigError(
                    "AgentConfig: crop_size applies to image inputs; set it to None for 'state'"
                )
            if not isinstance(self.crop_size, int) or isinstance(self.crop_size, bool) or self.crop_size < 1:
                raise ConfigError(f"AgentConfig.crop_size={self.crop_size!r} must be an integer >= 1 or None")
            if self.crop_size > self.image_size:
                raise ConfigError(
                    f"AgentConfig.crop_size={self.crop_size} exceeds image_size={self.image_size}"
                )
        if self.contrastive in ("rgb-rgb", "depth-depth"):
            if self.crop_size is None or self.crop_size >= self.image_size:
                raise ConfigError(
                    f"AgentConfig: contrastive={self.contrastive!r} contrasts two random crops of one stack: "
                    f"set crop_size below image_size={self.image_size} (CURL: 84 of 100), got "
                    f"{self.crop_size!r}"
                )

    @property
    def encoder_px(self) -> int:
        """Side in px of what the encoder sees: the crop if any, else the frame."""
        return self.crop_size if self.crop_size is not None else self.image_size

    @property
    def reads_rgb(self) -> bool:
        """The updates read RGB frames (policy input or contrastive pair): the replay must store them."""
        return self.policy_input != "state" and (self.policy_input == "rgb" or "rgb" in self.contrastive)

    @property
    def reads_depth(self) -> bool:
        """The updates read depth frames (policy input or contrastive pair): the replay must store them."""
        return self.policy_input != "state" and (self.policy_input == "depth" or "depth" in self.contrastive)

    @property
    def in_channels(self) -> int:
        """Channels of the policy input stack (3k for RGB, k for depth; 0 for state)."""
        return {"rgb": 3 * self.frame_stack, "depth": self.frame_stack, "state": 0}[self.policy_input]


def check_algorithm(name: Any) -> str:
    """``name`` if it is a registered algorithm; ConfigError with the closest one and the list otherwise."""
    if name not in ALGORITHMS:
        close = difflib.get_close_matches(str(name), ALGORITHMS, n=1)
        hint = f" Did you mean '{close[0]}'?" if close else ""
        raise ConfigError(f"unknown algorithm {name!r}.{hint} Valid algorithms: {', '.join(ALGORITHMS)}")
    return name


def algorithm_config(name: str, **overrides: Any) -> AgentConfig:
    """The :class:`AgentConfig` of a registered algorithm, with ``overrides`` applied.

    Raises:
        ConfigError: an unknown algorithm (listing the registered ones), an unknown key (listing the valid
            ones), or an override that conflicts with the algorithm (e.g. ``policy_input`` for ``cuprl``).
    """
    check_algorithm(name)
    fields = {f.name for f in dataclasses.fields(AgentConfig)} - {"algo"}
    for key in overrides:
        if key not in fields:
            close = difflib.get_close_matches(key, fields, n=1)
            hint = f" Did you mean '{close[0]}'?" if close else ""
            raise ConfigError(
                f"algorithm_config({name!r}): unknown key '{key}'.{hint} "
                f"Valid keys: {', '.join(sorted(fields))}"
            )
    return AgentConfig(algo=name, **{**ALGORITHMS[name], **overrides})
