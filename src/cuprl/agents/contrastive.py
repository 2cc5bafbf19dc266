"""The contrastive head (paper eq. 2, CURL) and the image crops and shifts that make its views.

Eq. 2 is InfoNCE with a bilinear similarity: for a batch of queries q (B, F) and keys k (B, F), the
logits are ``q W kᵀ`` (B, B); the positive of row i is column i (the key of the same transition), every
other column a negative. The row max is subtracted before the softmax (CURL; cross-entropy is
invariant to it, it only keeps ``exp`` in range).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn


class ContrastiveHead(nn.Module):
    """The bilinear W (F, F) of eq. 2, initialised uniform in [0, 1) as CURL."""

    def __init__(self, feature_dim: int) -> None:
        super().__init__()
        self.W = nn.Parameter(torch.rand(feature_dim, feature_dim))

    def logits(self, q: Tensor, k: Tensor) -> Tensor:
        """(B, F) queries, (B, F) keys → (B, B) logits ``q W kᵀ`` minus each row's max."""
        return contrastive_logits(q, k, self.W)

    def forward(self, q: Tensor, k: Tensor) -> tuple[Tensor, Tensor]:
        """Returns ``(loss, accuracy)``: the cross-entropy with the diagonal as positives (scalar) and
        the fraction of rows whose largest logit is the positive (scalar, detached)."""
        logits = self.logits(q, k)
        labels = torch.arange(logits.shape[0], device=logits.device)
        acc = (logits.detach().argmax(dim=1) == labels).float().mean()
        return F.cross_entropy(logits, labels), acc


def contrastive_logits(q: Tensor, k: Tensor, W: Tensor) -> Tensor:
    """``q W kᵀ`` (B, B) with each row's max subtracted (CURL ``compute_logits``)."""
    logits = q @ (W @ k.T)
    return logits - logits.max(dim=1, keepdim=True).values


def crop_offsets(
    batch: int, image_px: int, crop_px: int, generator: torch.Generator | None, device: torch.device
) -> tuple[Tensor, Tensor]:
    """Random top-left corners (B,), (B,) int64 in ``[0, image_px − crop_px]`` inclusive.

    Every valid window is reachable: CURL drew from ``[0, image_px − crop_px)`` and never used the last
    row and column of offsets (CURL issue #11).
    """
    span = image_px - crop_px + 1
    off = torch.randint(0, span, (2, batch), generator=generator, device=device)
    return off[0], off[1]


def crop(x: Tensor, top: Tensor, left: Tensor, crop_px: int) -> Tensor:
    """Per-sample windows of (B, C, H, W) ``x``: (B, C, crop_px, crop_px), same dtype, one gather."""
    b, c, _, w = x.shape
    ar = torch.arange(crop_px, device=x.device)
    rows = (top[:, None] + ar)[:, :, None]
    cols = (left[:, None] + ar)[:, None, :]
    flat = (rows * w + cols).reshape(b, 1, crop_px * crop_px).expand(b, c, crop_px * crop_px)
    return x.reshape(b, c, -1).gather(2, flat).reshape(b, c, crop_px, crop_px)


def random_crop(x: Tensor, crop_px: int, generator: torch.Generator | None) -> Tensor:
    """Independent random ``crop_px`` windows of each sample of (B, C, H, W) ``x``."""
    top, left = crop_offsets(x.shape[0], x.shape[-1], crop_px, generator, x.device)
    return crop(x, top, left, crop_px)


def center_crop(x: Tensor, crop_px: int) -> Tensor:
    """The central ``crop_px`` window of (B, C, H, W) ``x`` (CURL's evaluation crop)."""
    h, w = x.shape[-2:]
    top, left = (h - crop_px) // 2, (w - crop_px) // 2
    return x[..., top : top + crop_px, left : left + crop_px]


def shift(x: Tensor, top: Tensor, left: Tensor, pad_px: int) -> Tensor:
    """Per-sample shifts of (B, C, H, W) ``x`` by (top − pad_px, left − pad_px) px with edge replication:
    DrQ's "pad by ``pad_px`` (replicate), crop back to H × W", as one gather that keeps the dtype (uint8
    stays uint8). ``top``, ``left``: (B,) int64 in [0, 2·pad_px]."""
    b, c, h, w = x.shape
    rows = (top[:, None] - pad_px + torch.arange(h, device=x.device)).clamp_(0, h - 1)
    cols = (left[:, None] - pad_px + torch.arange(w, device=x.device)).clamp_(0, w - 1)
    flat = (rows[:, :, None] * w + cols[:, None, :]).reshape(b, 1, h * w).expand(b, c, h * w)
    return x.reshape(b, c, -1).gather(2, flat).reshape(b, c, h, w)


def shift_offsets(
    batch: int, pad_px: int, generator: torch.Generator | None, device: torch.device
) -> tuple[Tensor, Tensor]:
    """Random (top, left) of :func:`shift`, each (B,) int64 uniform in [0, 2·pad_px] inclusive."""
    off = torch.randint(0, 2 * pad_px + 1, (2, batch), generator=generator, device=device)
    return off[0], off[1]


def random_shift(x: Tensor, pad_px: int, generator: torch.Generator | None) -> Tensor:
    """Independent random :func:`shift` of each sample of (B, C, H, W) ``x`` (DrQ)."""
    top, left = shift_offsets(x.shape[0], pad_px, generator, x.device)
    return shift(x, top, left, pad_px)
