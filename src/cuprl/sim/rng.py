"""Counter-based random numbers, keyed per environment.

Every random draw of the simulator is a pure function of (env seed, episode, purpose, counter), so an
environment's stream does not depend on how many environments run beside it or on the device: row i
of a vector env seeded ``s + i`` sees exactly what a single env seeded ``s + i`` sees. The hash is
Chris Wellons' ``lowbias32`` on 32-bit words held in int64 (products stay below 2**63).
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

_MASK32 = 0xFFFFFFFF

# Purposes: distinct constants so streams never collide.
START = 1
GOAL = 2
JITTER = 3
DISTURBANCE = 4
CAMERA_NOISE = 5
RANDOMIZATION = 6
TRANSITION = 7  # the transition-curriculum draw (issue 15)


def _lowbias32(x: Tensor) -> Tensor:
    x = x & _MASK32
    x = x ^ (x >> 16)
    x = (x * 0x7FEB352D) & _MASK32
    x = x ^ (x >> 15)
    x = (x * 0x846CA68B) & _MASK32
    x = x ^ (x >> 16)
    return x


def derive_key(*parts: Tensor | int) -> Tensor:
    """Hash ``parts`` (int64 tensors of one shape, or Python ints) into one 32-bit key per element."""
    key: Tensor | int = 0x9E3779B9
    for part in parts:
        part_t = part if isinstance(part, Tensor) else torch.tensor(part, dtype=torch.int64)
        key = _lowbias32((torch.as_tensor(key) ^ _lowbias32(part_t.to(torch.int64) + 0x632BE5AB)) + 0x9E37)
    return torch.as_tensor(key)


def uniform(key: Tensor, n: int) -> Tensor:
    """``n`` uniform floats in [0, 1) per key.

    Args:
        key: (N,) int64 keys from :func:`derive_key`.
        n: draws per key.

    Returns:
        (N, n) float32.
    """
    counter = torch.arange(n, device=key.device, dtype=torch.int64)
    bits = _lowbias32(key[:, None] * 0x2545F491 % (1 << 32) ^ _lowbias32(counter + 0x5BD1E995)[None, :])
    # 24 high-quality bits map exactly onto float32's mantissa, so the result is < 1.
    return (bits >> 8).to(torch.float32) * (1.0 / (1 << 24))


def normal(key: Tensor, n: int) -> Tensor:
    """``n`` standard normal floats per key (Box-Muller). Returns (N, n) float32."""
    u = uniform(key, 2 * n)
    u1 = u[:, :n].clamp_min(1e-7)
    u2 = u[:, n:]
    return torch.sqrt(-2.0 * torch.log(u1)) * torch.cos(2.0 * math.pi * u2)
