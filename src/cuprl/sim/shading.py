"""Surface appearance: procedural textures, sky, and sun + ambient Lambert lighting.

Colors are linear RGB in [0, 1], passed as structure-of-arrays: a tuple of three tensors (R, G, B) of
one shape. Materials and lights are Python constants, so under ``torch.compile`` each material's
texture becomes a few fused, vectorized instructions; the camera gamma-encodes at the end.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor

from cuprl.errors import ConfigError

Color = tuple[float, float, float]
RGB = tuple[Tensor, Tensor, Tensor]


@dataclass(frozen=True)
class Lighting:
    """Sun, sky and ambient light (ours).

    Attributes:
        sun_azimuth_rad: sun direction's heading, from +x towards +y.
        sun_elevation_rad: sun height above the horizon, in (0, pi/2].
        sun_intensity: irradiance scale of the sun on a surface facing it.
        ambient: irradiance scale from the sky dome, on every surface.
        sky_horizon: sky color at the horizon.
        sky_zenith: sky color straight up.
    """

    sun_azimuth_rad: float = 0.6
    sun_elevation_rad: float = 0.9
    sun_intensity: float = 0.75
    ambient: float = 0.40
    sky_horizon: Color = (0.78, 0.86, 0.95)
    sky_zenith: Color = (0.30, 0.50, 0.85)

    def __post_init__(self) -> None:
        if not (0.0 < self.sun_elevation_rad <= math.pi / 2):
            raise ConfigError(f"Lighting.sun_elevation_rad={self.sun_elevation_rad} must be in (0, pi/2]")
        if self.sun_intensity < 0 or self.ambient < 0:
            raise ConfigError("Lighting.sun_intensity and Lighting.ambient must be >= 0")

    @property
    def sun_direction(self) -> Color:
        """Unit vector towards the sun (world)."""
        ce = math.cos(self.sun_elevation_rad)
        return (
            ce * math.cos(self.sun_azimuth_rad),
            ce * math.sin(self.sun_azimuth_rad),
            math.sin(self.sun_elevation_rad),
        )


def _parity(x: Tensor) -> Tensor:
    """0. for even integers, 1. for odd ones (float in, float out)."""
    return x - 2.0 * torch.floor(0.5 * x)


def _hash3(cx: Tensor, cy: Tensor, cz: Tensor) -> Tensor:
    """A value in [0, 1) per lattice cell, from float cell coordinates.

    Multiply-add-floor only (Dave Hoskins' sine-free hash), so it vectorizes and gives the same result
    on CPU and CUDA.
    """
    px = torch.frac(cx * 0.1031 + 0.5)
    py = torch.frac(cy * 0.1030 + 0.5)
    pz = torch.frac(cz * 0.0973 + 0.5)
    dot = px * (py + 33.33) + py * (pz + 33.33) + pz * (px + 33.33)
    px, py, pz = px + dot, py + dot, pz + dot
    return torch.frac((px + py) * pz)


def texture_mix(texture: str, local: tuple[Tensor, Tensor, Tensor], scale_m: float | Tensor) -> Tensor | None:
    """Blend factor in [0, 1] between a material's two colors at texture-space points; None if untextured.

    ``scale_m`` is the cell size: a float, or a tensor broadcastable with ``local`` (per-env scales).
    """
    if texture == "none":
        return None
    # +1e-4 keeps faces lying exactly on a cell boundary (the floor at z = -1.3) on one side.
    cells = tuple(torch.floor(c * (1.0 / scale_m) + 1e-4) for c in local)
    if texture == "checker":
        return _parity(cells[0] + cells[1] + cells[2])
    if texture == "stripes":
        return _parity(cells[2])
    if texture == "noise":
        fine = tuple(torch.floor(c * (3.0 / scale_m)) for c in local)
        return 0.65 * _hash3(*cells) + 0.35 * _hash3(fine[0] + 17.0, fine[1] + 31.0, fine[2] + 47.0)
    raise ConfigError(f"unknown texture {texture!r}; choose none, checker, stripes or noise")


def albedo(
    label: Tensor, local: tuple[Tensor, Tensor, Tensor], materials, tint=None, texture_scale=None
) -> RGB:
    """Textured albedo at hit points.

    Args:
        label: (...) float material row of each hit (rows of ``materials``; others give black).
        local: 3 x (...) texture-space hit points.
        materials: sequence of :class:`cuprl.sim.world.Material`.
        tint: optional (N, K, 3) multiplicative color factors per material row (randomization), for
            hits shaped (N, M).
        texture_scale: optional (N, K) multipliers of each material's texture cell size.
    """
    zeros = torch.zeros_like(local[0])
    out = [zeros, zeros, zeros]
    for k, mat in enumerate(materials):
        scale = mat.scale_m if texture_scale is None else mat.scale_m * texture_scale[:, k, None]
        mix = texture_mix(mat.texture, local, scale)
        here = label == float(k)
        for c in range(3):
            base, second = mat.color[c], mat.secondary_color[c]
            value = base if mix is None else base + (second - base) * mix
            if tint is not None:  # a tint can push an albedo past 1; no surface reflects more than it gets
                value = (value * tint[:, k, c, None]).clamp(0.0, 1.0)
            out[c] = torch.where(here, value, out[c])
    return tuple(out)  # type: ignore[return-value]


def sky(d: tuple[Tensor, Tensor, Tensor], lighting: Lighting, sun_dir=None, sun_intensity=None) -> RGB:
    """Sky radiance along unit directions: a horizon-to-zenith gradient and a sun glow.

    ``sun_dir`` (3 components) and ``sun_intensity`` override the lighting's own sun; floats or tensors
    broadcastable with ``d`` (per-env randomized suns).
    """
    sun = lighting.sun_direction if sun_dir is None else sun_dir
    intensity = lighting.sun_intensity if sun_intensity is None else sun_intensity
    up = d[2].clamp(0.0, 1.0).sqrt()
    glow = (d[0] * sun[0] + d[1] * sun[1] + d[2] * sun[2]).clamp_min(0.0)
    for _ in range(6):  # cos^64: a tight halo around the sun; on the water it is the sun's glint
        glow = glow * glow
    glow = glow * intensity
    return tuple(  # type: ignore[return-value]
        lighting.sky_horizon[c] + (lighting.sky_zenith[c] - lighting.sky_horizon[c]) * up + glow
        for c in range(3)
    )


def irradiance(normal: tuple[Tensor, Tensor, Tensor], sun_dir, sun_intensity, ambient) -> Tensor:
    """Lambert irradiance factor for unit normals: ``ambient + sun_intensity * max(0, n . sun_dir)``.

    The light's parameters are floats or tensors broadcastable with ``normal`` (per-env values).
    """
    cos = normal[0] * sun_dir[0] + normal[1] * sun_dir[1] + normal[2] * sun_dir[2]
    return ambient + sun_intensity * cos.clamp_min(0.0)
