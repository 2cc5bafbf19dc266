"""Light in water: the revised underwater image formation model and water-type presets.

Per channel c, for a ray whose path runs ``r_w`` metres through water (Akkaynak & Treibitz 2018):

    I_c = J_c * exp(-betaD_c * r_w) + Binf_c * (1 - exp(-betaB_c * r_w))

with separate direct (``betaD``) and backscatter (``betaB``) coefficients. Light reaching a point
``depth`` metres below the surface is dimmed by ``exp(-Kd_c * depth)``. With ``r_w = 0`` the model is the
identity.

At the flat surface z = 0 (SPEC §5.2) a ray splits into a reflected and a refracted part, weighted by
Fresnel reflectance (Schlick, R0 = ((n - 1) / (n + 1))^2 ~ 0.02 for n = 1.333), and the refracted part
bends by Snell's law. From below, rays more than the critical angle asin(1 / n) = 48.6 deg from the
vertical are totally reflected, so the sky shows only inside Snell's window. Radiance n^2 factors at
the interface are left out: for diffuse surfaces lit through the surface they cancel to first order.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

from cuprl.sim.water import WaterType

V3 = tuple[Tensor, Tensor, Tensor]

WATER_INDEX = 1.333  # refractive index of water (SPEC §5.2)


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
        water: coefficients: a :class:`WaterType`, or any object with per-channel ``beta_d``, ``beta_b``,
            ``b_inf`` (floats, or tensors broadcastable with ``r_w`` for per-env water).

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


# ---------------------------------------------------------------------- the surface z = 0
def critical_angle_rad(n: float = WATER_INDEX) -> float:
    """Half-angle of Snell's window, from the vertical: ``asin(1 / n)`` (48.6 deg for water)."""
    return math.asin(1.0 / n)


def schlick_r0(n: float = WATER_INDEX) -> float:
    """Fresnel reflectance at normal incidence, ``((n - 1) / (n + 1))^2``."""
    return ((n - 1.0) / (n + 1.0)) ** 2


def surface_distance(origin_z: Tensor, dir_z: Tensor) -> tuple[Tensor, Tensor]:
    """Where rays meet z = 0, if they head for it at all.

    A camera at exactly z = 0 is in air (as :func:`water_path_length` counts it): its downward rays
    meet the surface at once, its level and upward rays never do.

    Args:
        origin_z, dir_z: (...) ray origin height (m) and vertical direction component.

    Returns:
        (s, toward): (...) m along the ray to the surface (0 where the ray never meets it), and bool,
        the ray moves towards the surface.
    """
    toward = _heads_for_surface(origin_z, dir_z)
    s = torch.where(toward, -origin_z / torch.where(toward, dir_z, 1.0), 0.0)
    return s, toward


def _heads_for_surface(origin_z: Tensor, dir_z: Tensor) -> Tensor:
    """(...) bool: the ray moves towards z = 0 (a camera at exactly z = 0 is in air)."""
    return torch.where(origin_z < 0, dir_z > 0, dir_z < 0)


def crosses_surface(origin_z: Tensor, dir_z: Tensor, t: Tensor) -> Tensor:
    """(...) bool: rays meet z = 0 before their hit at ``t`` (...) m.

    A ray heading for the surface gets there after ``|origin_z| / |dir_z|``, so it crosses before ``t``
    when ``|origin_z| < t |dir_z|``: no division needed.
    """
    return _heads_for_surface(origin_z, dir_z) & (origin_z.abs() < t * dir_z.abs())


def refract_through_surface(d: V3, from_water: Tensor, n: float = WATER_INDEX) -> tuple[V3, Tensor, Tensor]:
    """Snell's law at the horizontal surface, for unit directions ``d`` that cross it.

    Args:
        d: 3 x (...) unit directions, moving towards the surface.
        from_water: (...) bool, the ray comes from below.

    Returns:
        (d_t, total, eta): the refracted unit directions (the mirror direction where totally
        reflected, so they stay finite), (...) bool total internal reflection, and (...) the refracted
        ray's horizontal speed per unit of the incoming one's (``n_from / n_to``; 1 where reflected).
    """
    eta = torch.where(from_water, n, 1.0 / n)  # n_from / n_to
    sin2_t = eta * eta * (1.0 - d[2] * d[2])
    total = sin2_t > 1.0
    cos_t = torch.sqrt((1.0 - sin2_t).clamp_min(0.0))
    refracted = (eta * d[0], eta * d[1], torch.where(d[2] < 0, -cos_t, cos_t))
    d_t = tuple(torch.where(total, r, t) for r, t in zip(mirror(d), refracted))
    return d_t, total, torch.where(total, 1.0, eta)  # type: ignore[return-value]


def mirror(d: V3) -> V3:
    """Directions reflected by the horizontal surface."""
    return (d[0], d[1], -d[2])


def surface_reflectance(cos_air: Tensor, total: Tensor | bool = False, n: float = WATER_INDEX) -> Tensor:
    """Schlick's Fresnel reflectance of the surface.

    Args:
        cos_air: (...) cosine between the ray and the vertical on the AIR side (for a ray from below,
            that of its refracted direction; Schlick's form needs the angle in the thinner medium).
        total: (...) bool, total internal reflection (reflectance 1).

    Returns:
        (...) reflectance in [R0, 1]: R0 ~ 0.02 straight down, -> 1 at grazing.
    """
    r0 = schlick_r0(n)
    r = r0 + (1.0 - r0) * (1.0 - cos_air.abs().clamp(0.0, 1.0)) ** 5
    return torch.where(torch.as_tensor(total, device=r.device), 1.0, r)


def sun_below_surface(sun: V3, n: float = WATER_INDEX) -> tuple[V3, Tensor]:
    """The direction towards the sun seen from under water, and the sunlight fraction that gets in.

    Args:
        sun: 3 x (...) unit vector towards the sun, above the horizon.

    Returns:
        (direction, transmittance): refracted towards the vertical (Snell), and ``1 - R`` (Schlick).
    """
    horizontal2 = sun[0] * sun[0] + sun[1] * sun[1]
    cos_w = torch.sqrt((1.0 - horizontal2 * (1.0 / (n * n))).clamp_min(0.0))
    transmittance = 1.0 - surface_reflectance(sun[2], False, n)
    return (sun[0] * (1.0 / n), sun[1] * (1.0 / n), cos_w), transmittance
