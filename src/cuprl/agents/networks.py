"""The agents' networks (SPEC §7, = CURL): pixel encoder, tanh-Gaussian actor, twin Q critics.

Layout as CURL (Laskin et al. 2020) and its ref code: the **critic** owns the encoder (conv trunk, then
FC → LayerNorm → 50 features); the **actor** reuses the critic's conv trunk through detached features
and has its own FC → LayerNorm head, so the actor's loss trains its head and MLP but never the conv
weights. The pose vector is concatenated after the encoder, for the actor and for both critics.

Encoders are pluggable: :class:`PixelEncoder` for image stacks, :class:`IdentityEncoder` for the
state-only ``sac`` baseline (pose + range-sensor vector). Both expose the same two-stage interface,
``forward_conv(obs) -> h`` (the shared trunk) and ``head(h) -> z`` (the owner's features).
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from cuprl.errors import ShapeError

LOG_STD_MIN, LOG_STD_MAX = -10.0, 2.0  # CURL's log-std bounds


def weight_init(m: nn.Module) -> None:
    """CURL / SAC-AE init: orthogonal linear layers, delta-orthogonal convolutions, zero biases."""
    if isinstance(m, nn.Linear):
        nn.init.orthogonal_(m.weight.data)
        if m.bias is not None:
            m.bias.data.fill_(0.0)
    elif isinstance(m, nn.Conv2d):
        m.weight.data.fill_(0.0)
        m.bias.data.fill_(0.0)
        mid = m.weight.size(2) // 2
        nn.init.orthogonal_(m.weight.data[:, :, mid, mid], nn.init.calculate_gain("relu"))


class FeatureHead(nn.Module):
    """FC → LayerNorm: flattened conv features (B, flat_dim) → (B, feature_dim). No tanh (CURL's
    ``output_logits=True`` for the SAC encoders)."""

    def __init__(self, flat_dim: int, feature_dim: int) -> None:
        super().__init__()
        self.fc = nn.Linear(flat_dim, feature_dim)
        self.ln = nn.LayerNorm(feature_dim)

    def forward(self, h: Tensor) -> Tensor:
        return self.ln(self.fc(h))


class PixelEncoder(nn.Module):
    """CURL's encoder: ``num_layers`` conv 3×3 with ``num_filters`` filters (first stride 2, ReLU after
    each), flatten, FC → LayerNorm → ``feature_dim``.

    Args:
        in_channels: C of the input stack (9 for a 3-frame RGB stack, 3 for a 3-frame depth stack).
        image_px: side of the square input the encoder sees (after any crop).
        channels_last: run the convolutions in ``channels_last`` memory format (SPEC §10: 0.24 s vs
            0.36 s per forward at batch 170 on the reference CPU).

    Input: (B, C, S, S) uint8 frames (scaled to [0, 1] here) or float already in [0, 1].
    ``flat_dim`` (the conv output size) is inferred with a dummy forward pass.
    """

    is_pixel = True

    def __init__(
        self,
        in_channels: int,
        image_px: int,
        feature_dim: int = 50,
        num_layers: int = 4,
        num_filters: int = 32,
        channels_last: bool = True,
    ) -> None:
        super().__init__()
        self.in_channels, self.image_px = int(in_channels), int(image_px)
        self.channels_last = channels_last
        layers = [nn.Conv2d(in_channels, num_filters, 3, stride=2)]
        layers += [nn.Conv2d(num_filters, num_filters, 3, stride=1) for _ in range(num_layers - 1)]
        self.convs = nn.ModuleList(layers)
        with torch.no_grad():
            dummy = torch.zeros(1, in_channels, image_px, image_px, dtype=torch.uint8)
            self.flat_dim = int(self.forward_conv(dummy).shape[1])
        self.feature_dim = int(feature_dim)
        self.head = FeatureHead(self.flat_dim, feature_dim)

    def forward_conv(self, obs: Tensor, repeat: int = 1) -> Tensor:
        """(B, C, S, S) frames → (B, flat_dim) flattened conv features (the trunk the actor shares).

        Args:
            repeat: each channel of ``obs`` stands for ``repeat`` consecutive input channels (C ·
                repeat = ``in_channels``), as a depth stack read by the RGB encoder with each frame
                repeated to 3 channels (ref code). The first convolution then sums its weights over
                each group of ``repeat``: the same features as on the repeated stack, without building
                it, at 1 / ``repeat`` of the first layer's multiply-adds.
        """
        fmt = torch.channels_last if self.channels_last else torch.contiguous_format
        if obs.dtype == torch.uint8:
            # Reordered while still uint8, then converted: 30 % faster than converting and reordering
            # in one copy (0.40 against 0.58 ms for 64 stacks of 9 x 32 x 32 on the reference CPU).
            x = obs.contiguous(memory_format=fmt).to(torch.float32).mul_(1.0 / 255.0)
        else:
            x = obs.to(torch.float32).contiguous(memory_format=fmt)
        first = self.convs[0]
        if repeat == 1:
            x = first(x).relu_()
        else:
            if obs.shape[1] * repeat != self.in_channels:
                raise ShapeError(
                    f"{obs.shape[1]} channels repeated {repeat} times are not the encoder's "
                    f"{self.in_channels} input channels"
                )
            w = first.weight
            w = w.view(w.shape[0], obs.shape[1], repeat, *w.shape[2:]).sum(2)
            x = F.conv2d(x, w, first.bias, first.stride).relu_()
        for conv in self.convs[1:]:
            x = conv(x).relu_()  # in place: conv backward needs its input, not its output
        # Flattened in (H, W, C) order: a free view of a channels_last output (no 40 MB copy per pass at
        # the paper config); the FC layer simply learns its weights in that order.
        return x.permute(0, 2, 3, 1).flatten(1)

    def forward(self, obs: Tensor) -> Tensor:
        """(B, C, S, S) frames → (B, feature_dim)."""
        return self.head(self.forward_conv(obs))


class IdentityEncoder(nn.Module):
    """The state-only encoder: the input vector times a constant, no parameters (``sac`` baseline).

    Args:
        state_dim: length of the input vector.
        scale: constant factor applied to the input, e.g. ``1 / max_m`` to bring range-sensor beams in
            metres to (0, 1] (the pixel encoders likewise scale uint8 to [0, 1]).

    Input: (B, state_dim) float (e.g. the 20 range-sensor beams); ``flat_dim = feature_dim = state_dim``.
    """

    is_pixel = False

    def __init__(self, state_dim: int, scale: float = 1.0) -> None:
        super().__init__()
        self.flat_dim = self.feature_dim = int(state_dim)
        self.scale = float(scale)
        self.head = nn.Identity()

    def forward_conv(self, obs: Tensor) -> Tensor:
        """(B, state_dim) → (B, state_dim) float32, scaled."""
        return obs.to(torch.float32).reshape(obs.shape[0], -1) * self.scale

    def forward(self, obs: Tensor) -> Tensor:
        return self.forward_conv(obs)


def mlp(in_dim: int, hidden_dim: int, out_dim: int) -> nn.Sequential:
    """Two hidden ReLU layers of ``hidden_dim`` (CURL's actor trunk and Q functions)."""
    return nn.Sequential(
        nn.Linear(in_dim, hidden_dim),
        nn.ReLU(inplace=True),
        nn.Linear(hidden_dim, hidden_dim),
        nn.ReLU(inplace=True),
        nn.Linear(hidden_dim, out_dim),
    )


def squash_log_prob(noise: Tensor, log_std: Tensor, pi: Tensor) -> Tensor:
    """log π(tanh(u)) of a reparameterized Gaussian sample u = μ + σ·noise, (B, A) → (B, 1).

    The tanh correction uses ``log(1 − tanh²u) = 2(log 2 − u − softplus(−2u))`` (exact and stable;
    CURL's ``log(relu(1 − tanh²) + 1e-6)`` clips near |u| large).
    """
    a = noise.shape[-1]
    gauss = (-0.5 * noise.pow(2) - log_std).sum(-1, keepdim=True) - 0.5 * math.log(2 * math.pi) * a
    correction = (2.0 * (math.log(2.0) - pi - F.softplus(-2.0 * pi))).sum(-1, keepdim=True)
    return gauss - correction


class Actor(nn.Module):
    """Tanh-Gaussian policy over shared conv features.

    Args:
        flat_dim: size of the shared trunk's output h. feature_dim: size of the actor's own head output.
        pixel: True: own FC → LayerNorm head on h (CURL); False: h is used as is (state input).
        pose_dim, action_dim, hidden_dim: P, A, and the trunk width (ref code: 1024).
    """

    def __init__(
        self,
        flat_dim: int,
        feature_dim: int,
        pose_dim: int,
        action_dim: int,
        hidden_dim: int,
        pixel: bool = True,
        log_std_min: float = LOG_STD_MIN,
        log_std_max: float = LOG_STD_MAX,
    ) -> None:
        super().__init__()
        self.head: nn.Module = FeatureHead(flat_dim, feature_dim) if pixel else nn.Identity()
        in_dim = (feature_dim if pixel else flat_dim) + pose_dim
        self.trunk = mlp(in_dim, hidden_dim, 2 * action_dim)
        self.log_std_min, self.log_std_max = float(log_std_min), float(log_std_max)

    def forward(
        self,
        h: Tensor,
        pose: Tensor,
        generator: torch.Generator | None = None,
        compute_log_pi: bool = True,
        sample: bool = True,
    ) -> tuple[Tensor, Tensor | None, Tensor | None, Tensor]:
        """Policy on trunk features ``h`` (B, flat_dim) and ``pose`` (B, P).

        Args:
            sample: draw the sample (and its log π); False draws nothing from ``generator``, so that
                deterministic actions (evaluation, a teacher's labels) leave the training's stream alone.

        Returns:
            ``(mu, pi, log_pi, log_std)``: the deterministic action tanh(μ) (B, A) in (−1, 1), a
            reparameterized sample tanh(μ + σ·ε) (B, A) with ε drawn from ``generator`` (None without
            ``sample``), its log probability (B, 1) (None unless ``sample`` and ``compute_log_pi``), and
            log σ (B, A) in [min, max].
        """
        mu, log_std = self.trunk(torch.cat([self.head(h), pose], dim=-1)).chunk(2, dim=-1)
        log_std = torch.tanh(log_std)
        log_std = self.log_std_min + 0.5 * (self.log_std_max - self.log_std_min) * (log_std + 1)
        if not sample:
            return torch.tanh(mu), None, None, log_std
        noise = torch.randn(mu.shape, generator=generator, device=mu.device, dtype=mu.dtype)
        u = mu + noise * log_std.exp()
        log_pi = squash_log_prob(noise, log_std, u) if compute_log_pi else None
        return torch.tanh(mu), torch.tanh(u), log_pi, log_std


class Critic(nn.Module):
    """Twin Q functions on the critic's encoder features: Q_i(z, pose, action[, privileged]), i = 1, 2.

    Owns the encoder (trained by the critic loss, and by the contrastive loss where there is one).

    Args:
        privileged_dim: length of a privileged vector the Q functions also read (asymmetric
            actor-critic, issue 15; 0: none). The actor never sees it.
    """

    def __init__(
        self, encoder: nn.Module, pose_dim: int, action_dim: int, hidden_dim: int, privileged_dim: int = 0
    ) -> None:
        super().__init__()
        self.encoder = encoder
        self.privileged_dim = int(privileged_dim)
        in_dim = encoder.feature_dim + pose_dim + action_dim + self.privileged_dim
        self.q1 = mlp(in_dim, hidden_dim, 1)
        self.q2 = mlp(in_dim, hidden_dim, 1)

    def q(
        self, z: Tensor, pose: Tensor, action: Tensor, privileged: Tensor | None = None
    ) -> tuple[Tensor, Tensor]:
        """(B, feature_dim), (B, P), (B, A)[, (B, privileged_dim)] → two (B, 1) Q values."""
        parts = [z, pose, action] if privileged is None else [z, pose, action, privileged]
        x = torch.cat(parts, dim=-1)
        return self.q1(x), self.q2(x)

    def q_parameters(self) -> list[nn.Parameter]:
        return [*self.q1.parameters(), *self.q2.parameters()]

    def forward(
        self, obs: Tensor, pose: Tensor, action: Tensor, privileged: Tensor | None = None
    ) -> tuple[Tensor, Tensor]:
        return self.q(self.encoder(obs), pose, action, privileged)


@torch.no_grad()
def soft_update(
    source: nn.Module | list[nn.Parameter], target: nn.Module | list[nn.Parameter], tau: float
) -> None:
    """Polyak average ``target ← (1 − τ)·target + τ·source`` over matching parameter lists."""
    src = list(source.parameters()) if isinstance(source, nn.Module) else list(source)
    tgt = list(target.parameters()) if isinstance(target, nn.Module) else list(target)
    if src:
        torch._foreach_lerp_(tgt, src, tau)
