"""Light in water: the revised underwater image formation model and water-type presets.

Per channel c, for a ray whose path runs ``r_w`` metres through water (Akkaynak & Treibitz 2018):

    I_c = J_c * exp(-betaD_c * r_w) + Binf_c * (1 - exp(-betaB_c * r_w))

with separate direct (``betaD``) and backscatter (``betaB``) coefficients. Light reaching a point
``depth`` metres below the surface is dimmed by ``exp(-Kd_c * depth)``. With ``r_w = 0`` the model is the
identity. The surface itself (Fresnel, Snell's window) is the job of the renderer's surface stage.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from cuprl.config import check_choice
from cuprl.errors import ConfigError

Color = tuple[float, float, float]


@dataclass(frozen=True)
class WaterType:
    """Optical properties of one water body, per (R, G, B) channel, in 1/m (ours, after SPEC §5.1).

    Attributes:
        beta_d: direct-signal attenuation.
        beta_b: backscatter coefficient.
        b_inf: veiling light (backscatter at infinite range), linear RGB in [0, 1].
        k_d: diffuse down-welling attenuation of ambient and sun light with depth.
    """

    beta_d: Color
    beta_b: Color
    b_inf: Color
    k_d: Color

    def __post_init__(self) -> None:
        for name in ("beta_d", "beta_b", "b_inf", "k_d"):
            value = getattr(self, name)
            if len(value) != 3 or any(not (v >= 0) for v in value):
                raise ConfigError(f"WaterType.{name}={value!r} must be three numbers >= 0 (R, G, B)")


# Jerlov-like presets. beta_d from SPEC §5.1; beta_b, b_inf and k_d are ours, chosen so that the
# veiling light is blue-green in clear water and greener, brighter and closer in coastal/turbid water.
WATER_PRESETS: dict[str, WaterType] = {
    "clear": WaterType(  # Jerlov I, clear ocean
        beta_d=(0.16, 0.04, 0.02), beta_b=(0.10, 0.03, 0.02), b_inf=(0.02, 0.25, 0.45), k_d=(0.14, 0.03, 0.02)
    ),
    "default": WaterType(  # Jerlov II-like
        beta_d=(0.22, 0.08, 0.06), beta_b=(0.15, 0.06, 0.05), b_inf=(0.05, 0.35, 0.45), k_d=(0.20, 0.07, 0.05)
    ),
    "coastal": WaterType(  # Jerlov 3C
        beta_d=(0.34, 0.20, 0.22), beta_b=(0.25, 0.18, 0.20), b_inf=(0.08, 0.35, 0.30), k_d=(0.30, 0.18, 0.20)
    ),
    "turbid": WaterType(  # Jerlov 9C
        beta_d=(0.60, 0.78, 1.24), beta_b=(0.50, 0.65, 1.00), b_inf=(0.20, 0.30, 0.15), k_d=(0.55, 0.70, 1.10)
    ),
}


def water_type(name: str) -> WaterType:
    """The preset ``name`` (one of :data:`WATER_PRESETS`)."""
    check_choice("water", name, WATER_PRESETS)
    return WATER_PRESETS[name]


def water_path_length(origin_z: Tensor, dir_z: Tensor, t: Tensor) -> Tensor:
    """Length (...) of the straight segment ``origin + s * dir, s in [0, t]`` that lies below z = 0.

    Args:
        origin_z: (...) m, ray origin heights.
        dir_z: (...) vertical component of the unit direction.
        t: (...) m, segment length along the ray.
    """
    going_up, going_down = dir_z > 0, dir_z < 0
    # Where the ray meets z = 0; only used when it moves towards the surface, so a level ray (dir_z = 0)
    # never divides by zero and stays in the medium it starts in.
    s_cross = (-origin_z / torch.where(going_up | going_down, dir_z, 1.0)).clamp_min(0.0)
    # Starting below: in water until the crossing (if going up) or for the whole segment.
    from_below = torch.where(going_up, torch.minimum(t, s_cross), t)
    # Starting above: in water after the crossing, if going down.
    from_above = torch.where(going_down, (t - s_cross).clamp_min(0.0), torch.zeros_like(t))
    return torch.where(origin_z < 0, from_below, from_above)


def attenuate(radiance: tuple[Tensor, ...], r_w: Tensor, water: WaterType) -> tuple[Tensor, ...]:
    """Apply the image formation model over ``r_w`` (...) metres of water.

    Args:
        radiance: (R, G, B) tensors of shape (...): linear radiance ``J`` leaving the surface.
        r_w: (...) m of water along the path.
        water: coefficients.

    Returns:
        (R, G, B): the radiance ``I`` arriving at the camera.
    """
    return tuple(
        j * torch.exp(-water.beta_d[c] * r_w) + water.b_inf[c] * (1.0 - torch.exp(-water.beta_b[c] * r_w))
        for c, j in enumerate(radiance)
    )


def downwelling(depth_m: Tensor, water: WaterType) -> tuple[Tensor, Tensor, Tensor]:
    """Fraction (R, G, B) of surface light that reaches ``depth_m`` (...) metres below the surface."""
    depth = depth_m.clamp_min(0.0)
    return tuple(torch.exp(-water.k_d[c] * depth) for c in range(3))  # type: ignore[return-value]
