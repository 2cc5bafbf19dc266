"""Water bodies: the optical coefficients of one (:class:`WaterType`) and the named presets.

Plain data, importable without torch (the command line lists the presets before loading the simulator);
:mod:`cuprl.sim.optics` applies them.
"""

from __future__ import annotations

from dataclasses import dataclass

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


@dataclass(frozen=True)
class WaterCoefficients:
    """The fields of a :class:`WaterType` as per-channel tensors (per-env water), unvalidated."""

    beta_d: tuple
    beta_b: tuple
    b_inf: tuple
    k_d: tuple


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
