"""Per-episode appearance randomization and per-step camera noise (SPEC §5.3).

An episode's look is an :class:`Appearance`: per-env tensors for the water coefficients, the sun, the
ambient light and a tint and texture-scale multiplier per distinct material. :func:`sample_appearance`
draws one from the counter-based RNG (:mod:`cuprl.sim.rng`), so row i is a pure function of key i:
the same whether env i runs alone or in a batch, and the same on every rerun. Every knob perturbs the
base look (the configured :class:`~cuprl.sim.water.WaterType`, :class:`~cuprl.sim.shading.Lighting`
and materials); a knob at its neutral setting leaves its quantity bitwise unchanged.

Each quantity owns fixed slots of the episode's uniform stream (see ``_SLOT_*``), so switching one knob
on or off never changes what another draws, and material k's draws do not depend on how many materials
follow it.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass

import torch
from torch import Tensor

from cuprl.errors import ConfigError, ShapeError
from cuprl.sim import rng
from cuprl.sim.shading import Lighting
from cuprl.sim.water import WATER_PRESETS, WaterType

Range = tuple[float, float]

# Slots of the per-episode uniform stream.
_SLOT_WATER = 0  # which preset
_SLOT_WATER_JITTER = 1  # 12 slots: beta_d, beta_b, b_inf, k_d x (R, G, B)
_SLOT_AZIMUTH = 13
_SLOT_ELEVATION = 14
_SLOT_INTENSITY = 15
_SLOT_AMBIENT = 16
_SLOT_MATERIALS = 17  # 4 slots per material: tint (R, G, B), texture scale
_WATER_FIELDS = ("beta_d", "beta_b", "b_inf", "k_d")

# Sub-streams of the per-step camera-noise key.
_NOISE_RGB = 1
_NOISE_DEPTH = 2
_CPU_BLOCK_ENVS = 8


@dataclass(frozen=True)
class RandomizationConfig:
    """What varies between episodes, and the camera's noise (ours, after SPEC §5.3).

    Ranges are ``(low, high)`` pairs drawn uniformly. A zero-width range ``(v, v)`` draws nothing and
    pins the value to ``v``; at the neutral point (a scale range of ``(1, 1)``, angles equal to the base
    lighting's, a jitter of 0, no waters) the knob is off and its quantity equals
    :func:`fixed_appearance` bitwise.

    Attributes:
        enabled: randomize the appearance per episode (ours; off in the paper presets).
        waters: water presets (:data:`cuprl.sim.water.WATER_PRESETS`) the episode's water is drawn from,
            uniformly; repeat a name to weight it. Empty keeps the base water (ours).
        water_jitter: relative multiplicative jitter of each water coefficient and channel: each is
            scaled by a factor in ``[1 - j, 1 + j]``, in [0, 1] (ours). ``b_inf`` stays <= 1.
        sun_azimuth_range_rad: rad, sun heading from +x towards +y (ours: the full circle).
        sun_elevation_range_rad: rad, sun height above the horizon, within (0, pi/2] (ours).
        sun_intensity_scale_range: multiplier (>= 0) on the base lighting's sun intensity (ours).
        ambient_scale_range: multiplier (>= 0) on the base lighting's ambient light (ours).
        color_jitter: per-material, per-channel multiplicative albedo tint in ``[1 - j, 1 + j]``, with j
            in [0, 1] (ours). A tint above 1 can push an albedo over 1: the renderer clamps.
        texture_scale_range: multiplier (> 0) on each material's texture period (ours).
        camera_noise: add noise to every rendered frame (ours; off in the paper presets).
        rgb_noise_std: standard deviation of the per-pixel, per-channel Gaussian RGB noise, in uint8
            units, in [0, 255] (ours).
        depth_noise_m_per_m2: 1/m, stereo-like depth noise: a valid pixel at depth d gets Gaussian noise
            of standard deviation ``k * d**2`` m (ours).
    """

    enabled: bool = False
    waters: tuple[str, ...] = ("clear", "default", "coastal", "turbid")
    water_jitter: float = 0.2
    sun_azimuth_range_rad: Range = (0.0, 2.0 * math.pi)
    sun_elevation_range_rad: Range = (0.35, 1.45)
    sun_intensity_scale_range: Range = (0.6, 1.4)
    ambient_scale_range: Range = (0.7, 1.3)
    color_jitter: float = 0.25
    texture_scale_range: Range = (0.6, 1.6)
    camera_noise: bool = False
    rgb_noise_std: float = 3.0
    depth_noise_m_per_m2: float = 0.01

    def __post_init__(self) -> None:
        for name in ("enabled", "camera_noise"):
            if not isinstance(getattr(self, name), bool):
                raise ConfigError(f"RandomizationConfig.{name}={getattr(self, name)!r} must be true or false")
        # TOML arrays arrive as lists; store tuples so the config stays hashable.
        waters = self.waters
        if isinstance(waters, str) or not isinstance(waters, (tuple, list)):
            raise ConfigError(
                f"RandomizationConfig.waters={waters!r} must be a list of preset names from "
                f"{', '.join(WATER_PRESETS)}"
            )
        for name in waters:
            if name not in WATER_PRESETS:
                raise ConfigError(
                    f"RandomizationConfig.waters contains {name!r}, which is not a water preset; "
                    f"choose from {', '.join(WATER_PRESETS)}"
                )
        object.__setattr__(self, "waters", tuple(waters))
        _check_number("water_jitter", self.water_jitter, 0.0, 1.0)
        _check_number("color_jitter", self.color_jitter, 0.0, 1.0)
        _check_number("rgb_noise_std", self.rgb_noise_std, 0.0, 255.0)
        _check_number("depth_noise_m_per_m2", self.depth_noise_m_per_m2, 0.0, math.inf)
        self._set_range("sun_azimuth_range_rad", -math.inf, math.inf, "finite, spanning at most 2*pi")
        low, high = self.sun_azimuth_range_rad
        if high - low > 2.0 * math.pi + 1e-9:
            raise ConfigError(
                f"RandomizationConfig.sun_azimuth_range_rad={self.sun_azimuth_range_rad!r} spans "
                f"{high - low:.4g} rad; it must span at most 2*pi (the full circle)"
            )
        self._set_range("sun_elevation_range_rad", 0.0, math.pi / 2, "within (0, pi/2]", open_low=True)
        self._set_range("sun_intensity_scale_range", 0.0, math.inf, ">= 0")
        self._set_range("ambient_scale_range", 0.0, math.inf, ">= 0")
        self._set_range("texture_scale_range", 0.0, math.inf, "> 0", open_low=True)

    def _set_range(self, name: str, lo: float, hi: float, valid: str, open_low: bool = False) -> None:
        value = getattr(self, name)
        message = f"RandomizationConfig.{name}={value!r} must be a (low, high) pair with low <= high, {valid}"
        if isinstance(value, (str, bytes)) or not hasattr(value, "__len__") or len(value) != 2:
            raise ConfigError(message)
        low, high = value
        for v in (low, high):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ConfigError(message)
        if not (low <= high and (lo < low if open_low else lo <= low) and high <= hi):
            raise ConfigError(message)
        object.__setattr__(self, name, (float(low), float(high)))


def _check_number(name: str, value, lo: float, hi: float) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not lo <= value <= hi:
        bounds = f">= {lo:g}" if hi == math.inf else f"in [{lo:g}, {hi:g}]"
        raise ConfigError(f"RandomizationConfig.{name}={value!r} must be a finite number {bounds}")


@dataclass(frozen=True)
class Appearance:
    """One episode's look per environment; every tensor has a leading N and lives on one device.

    Attributes:
        beta_d, beta_b, b_inf, k_d: (N, 3) float32 water coefficients per (R, G, B), as
            :class:`~cuprl.sim.water.WaterType` (1/m; ``b_inf`` is linear RGB).
        sun_dir: (N, 3) float32 world-frame unit vectors towards the sun.
        sun_intensity: (N,) float32 irradiance scale of the sun.
        ambient: (N,) float32 irradiance scale of the sky dome.
        tint: (N, K, 3) float32 multiplicative albedo factor per distinct material and channel (applied
            to both texture colors).
        texture_scale: (N, K) float32 multiplier on each material's texture period ``scale_m``.
    """

    beta_d: Tensor
    beta_b: Tensor
    b_inf: Tensor
    k_d: Tensor
    sun_dir: Tensor
    sun_intensity: Tensor
    ambient: Tensor
    tint: Tensor
    texture_scale: Tensor

    def __post_init__(self) -> None:
        n = self.sun_intensity.shape[0]
        k = self.texture_scale.shape[-1]
        shapes = {name: (n, 3) for name in (*_WATER_FIELDS, "sun_dir")}
        shapes.update(sun_intensity=(n,), ambient=(n,), tint=(n, k, 3), texture_scale=(n, k))
        for name, shape in shapes.items():
            if tuple(getattr(self, name).shape) != shape:
                raise ShapeError(
                    f"Appearance.{name} has shape {tuple(getattr(self, name).shape)}, need {shape}"
                )

    @property
    def num_envs(self) -> int:
        """N, the number of environments."""
        return self.sun_intensity.shape[0]

    @property
    def num_materials(self) -> int:
        """K, the number of distinct materials."""
        return self.texture_scale.shape[1]

    def _map(self, fn) -> Appearance:
        return Appearance(**{f.name: fn(f.name, getattr(self, f.name)) for f in dataclasses.fields(self)})

    def where(self, mask: Tensor, other: Appearance) -> Appearance:
        """Rows of ``other`` where ``mask`` (N,) bool is set, rows of ``self`` elsewhere."""
        if other.num_envs != self.num_envs or other.num_materials != self.num_materials:
            raise ShapeError(
                f"Appearance.where: shapes differ (N={self.num_envs}, K={self.num_materials} vs "
                f"N={other.num_envs}, K={other.num_materials})"
            )

        def pick(name: str, x: Tensor) -> Tensor:
            m = mask.reshape(-1, *([1] * (x.dim() - 1)))
            return torch.where(m, getattr(other, name), x)

        return self._map(pick)

    def __getitem__(self, rows) -> Appearance:
        """The rows ``rows`` (a slice, an index tensor or a bool mask) of every tensor."""
        if isinstance(rows, int):
            rows = slice(rows, rows + 1)
        return self._map(lambda _, x: x[rows])

    def to(self, device: torch.device | str) -> Appearance:
        """A copy on ``device``."""
        return self._map(lambda _, x: x.to(device))


def _water_rows(water: WaterType, n: int, device) -> dict[str, Tensor]:
    return {
        name: torch.tensor(getattr(water, name), dtype=torch.float32, device=device).repeat(n, 1)
        for name in _WATER_FIELDS
    }


def fixed_appearance(
    water: WaterType, lighting: Lighting, num_materials: int, n: int, device: torch.device | str = "cpu"
) -> Appearance:
    """The base look, the same in every env: ``water`` and ``lighting`` as given, tint 1, texture scale 1.

    ``sun_dir`` is ``lighting.sun_direction`` rounded to float32, as the renderer uses it.
    """
    _check_count("num_materials", num_materials)
    _check_count("n", n)
    full = lambda v: torch.full((n,), v, dtype=torch.float32, device=device)
    return Appearance(
        **_water_rows(water, n, device),
        sun_dir=torch.tensor(lighting.sun_direction, dtype=torch.float32, device=device).repeat(n, 1),
        sun_intensity=full(lighting.sun_intensity),
        ambient=full(lighting.ambient),
        tint=torch.ones(n, num_materials, 3, dtype=torch.float32, device=device),
        texture_scale=torch.ones(n, num_materials, dtype=torch.float32, device=device),
    )


def _check_count(name: str, value) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise ConfigError(f"{name}={value!r} must be an integer >= 0")


def _in_range(u: Tensor, bounds: Range) -> Tensor:
    """``low + (high - low) * u`` in u's dtype: exactly ``low`` for a zero-width range."""
    low, high = bounds
    return (high - low) * u + low


def _jitter(u: Tensor, j: float) -> Tensor:
    """Multiplicative factors in ``[1 - j, 1 + j]``: exactly 1 for ``j = 0``."""
    return (2.0 * u - 1.0) * j + 1.0


def sample_appearance(
    cfg: RandomizationConfig, water: WaterType, lighting: Lighting, num_materials: int, key: Tensor
) -> Appearance:
    """Draw one episode's look per environment.

    Args:
        cfg: what varies; with ``cfg.enabled`` false the result is :func:`fixed_appearance`.
        water: the base water: used when ``cfg.waters`` is empty, else replaced by a drawn preset.
        lighting: the base lighting the sun and ambient draws scale or replace.
        num_materials: K, distinct materials (the rows of the renderer's material table).
        key: (N,) int64, ``rng.derive_key(seed, episode, rng.RANDOMIZATION)``.

    Returns:
        An :class:`Appearance` on ``key.device``; row i depends only on ``key[i]``.
    """
    n, device = key.shape[0], key.device
    if not cfg.enabled:
        return fixed_appearance(water, lighting, num_materials, n, device)
    _check_count("num_materials", num_materials)
    u = rng.uniform(key, _SLOT_MATERIALS + 4 * num_materials)

    if cfg.waters:
        table = torch.tensor(
            [[getattr(WATER_PRESETS[name], f) for f in _WATER_FIELDS] for name in cfg.waters],
            dtype=torch.float32,
            device=device,
        )  # (W, 4, 3)
        pick = (u[:, _SLOT_WATER] * len(cfg.waters)).long().clamp_max(len(cfg.waters) - 1)
        coefs = table[pick]  # (N, 4, 3)
    else:
        coefs = torch.stack(list(_water_rows(water, n, device).values()), 1)
    jitter = u[:, _SLOT_WATER_JITTER : _SLOT_WATER_JITTER + 12].reshape(n, 4, 3)
    coefs = coefs * _jitter(jitter, cfg.water_jitter)
    waters = dict(zip(_WATER_FIELDS, coefs.unbind(1)))
    waters["b_inf"] = waters["b_inf"].clamp_max(1.0)

    (az_lo, az_hi), (el_lo, el_hi) = cfg.sun_azimuth_range_rad, cfg.sun_elevation_range_rad
    if az_lo == az_hi and el_lo == el_hi:
        # A pinned sun takes the Lighting's own formula, so pinning it at the base is bitwise the base.
        pinned = dataclasses.replace(lighting, sun_azimuth_rad=az_lo, sun_elevation_rad=el_lo)
        sun_dir = torch.tensor(pinned.sun_direction, dtype=torch.float32, device=device).repeat(n, 1)
    else:
        # float64 for the trigonometry: its last-bit differences between vectorized and scalar kernels
        # vanish in the rounding to float32, so a row is the same whatever the batch size.
        az = _in_range(u[:, _SLOT_AZIMUTH].double(), cfg.sun_azimuth_range_rad)
        el = _in_range(u[:, _SLOT_ELEVATION].double(), cfg.sun_elevation_range_rad)
        ce = torch.cos(el)
        sun_dir = torch.stack([ce * torch.cos(az), ce * torch.sin(az), torch.sin(el)], 1).float()

    base = fixed_appearance(water, lighting, 0, n, device)
    mats = u[:, _SLOT_MATERIALS:].reshape(n, num_materials, 4)
    return Appearance(
        **waters,
        sun_dir=sun_dir,
        sun_intensity=base.sun_intensity * _in_range(u[:, _SLOT_INTENSITY], cfg.sun_intensity_scale_range),
        ambient=base.ambient * _in_range(u[:, _SLOT_AMBIENT], cfg.ambient_scale_range),
        tint=_jitter(mats[..., :3], cfg.color_jitter),
        texture_scale=_in_range(mats[..., 3], cfg.texture_scale_range),
    )


def _signed32(value: int) -> int:
    """The int32 with the bit pattern of the uint32 ``value``."""
    return value - (1 << 32) if value >= 1 << 31 else value


def _lowbias32_(x: Tensor) -> Tensor:
    """The ``lowbias32`` hash of :mod:`cuprl.sim.rng` on int32 bit patterns, in place.

    Products wrap modulo 2**32 like the masked int64 ones. Half the memory traffic of the int64 version
    and one scratch buffer: hashing is most of the camera noise's cost.
    """
    tmp = torch.empty_like(x)
    for shift, factor in ((16, 0x7FEB352D), (15, 0x846CA68B), (16, None)):
        # int32 shifts are arithmetic; the mask makes them logical.
        torch.bitwise_right_shift(x, shift, out=tmp).bitwise_and_((1 << (32 - shift)) - 1)
        x.bitwise_xor_(tmp)
        if factor is not None:
            x.mul_(_signed32(factor))
    return x


def _counter_hash(n: int, device) -> Tensor:
    """(n,) int32: the per-counter half of :func:`cuprl.sim.rng.uniform`'s hash."""
    return _lowbias32_(torch.arange(n, dtype=torch.int32, device=device).add_(0x5BD1E995))


def _words(key: Tensor, counter_hash: Tensor) -> Tensor:
    """(N, n) int32: the 32-bit words behind ``rng.uniform(key, n)`` (its floats are ``word >> 8``)."""
    row = (key * 0x2545F491 % (1 << 32)).to(torch.int32)  # int64 -> int32 keeps the low 32 bits
    return _lowbias32_(torch.bitwise_xor(row[:, None], counter_hash[None, :]))


@functools.lru_cache(maxsize=1)
def _normal_quantiles() -> Tensor:
    """(65536,) float64 standard-normal quantiles at equiprobable levels, rescaled to unit variance."""
    q = (torch.arange(1 << 16, dtype=torch.float64) + 0.5) / (1 << 16)
    z = torch.special.ndtri(q)
    return z / z.square().mean().sqrt()


@functools.lru_cache(maxsize=16)
def _noise_table(std: float, rounded: bool, device: str) -> Tensor:
    """``std * z`` per 16-bit code: int16 rounded (RGB, uint8 units) or float32 (depth, unit sigma)."""
    z = _normal_quantiles() * std
    return (torch.round(z).to(torch.int16) if rounded else z.to(torch.float32)).to(device)


def _draw(key: Tensor, counter_hash: Tensor, table: Tensor, n: int) -> Tensor:
    """(N, n) Gaussian samples ``table[code]``; each 32-bit RNG word gives two 16-bit codes."""
    words = _words(key, counter_hash)  # (N, ceil(n / 2))
    codes = torch.empty(words.shape[0], 2, words.shape[1], dtype=torch.int32, device=key.device)
    torch.bitwise_and(words, 0xFFFF, out=codes[:, 0])
    torch.bitwise_right_shift(words, 16, out=codes[:, 1]).bitwise_and_(0xFFFF)
    return torch.index_select(table, 0, codes.view(-1)).view(words.shape[0], -1)[:, :n]


def add_camera_noise(
    cfg: RandomizationConfig, rgb: Tensor, depth_m: Tensor, valid: Tensor, key: Tensor, depth_max_m: float
) -> tuple[Tensor, Tensor]:
    """Add per-pixel sensor noise to one frame per environment.

    RGB: ``rgb + round(rgb_noise_std * z)`` clamped to [0, 255] (standard deviation
    ``sqrt(std**2 + 1/12)`` with the rounding). Depth: valid pixels at depth d become
    ``d + depth_noise_m_per_m2 * d**2 * z`` clamped to [0, depth_max_m] (stereo error grows with the
    square of range); invalid pixels are returned as they are. Identity when ``cfg.camera_noise`` is
    false; a zero standard deviation leaves that image untouched.

    Every ``z`` is an independent standard normal from the counter RNG: a 16-bit code from the words of
    ``rng.uniform``'s stream picks one of 65536 equiprobable normal quantiles (tails cut at 4.3 sigma),
    which costs a table lookup instead of Box-Muller's logarithm and cosine. Pixel p of env i depends
    only on ``key[i]`` and p, so the noise is reproducible and independent of the batch.

    Args:
        cfg: noise settings.
        rgb: (N, 3, H, W) uint8.
        depth_m: (N, H, W) float32 m along the optical axis.
        valid: (N, H, W) bool, pixels with a valid depth.
        key: (N,) int64, ``rng.derive_key(seed, episode, rng.CAMERA_NOISE, step)``.
        depth_max_m: m, upper end of the depth range.

    Returns:
        ``(rgb, depth_m)``: new (N, 3, H, W) uint8 and (N, H, W) float32 tensors (the inputs when
        nothing is added). Re-encode the uint8 depth with :func:`cuprl.sim.camera.encode_depth` and the
        unchanged ``valid``.
    """
    if not cfg.camera_noise:
        return rgb, depth_m
    device = key.device
    do_rgb = cfg.rgb_noise_std > 0 and rgb.numel() > 0
    do_depth = cfg.depth_noise_m_per_m2 > 0 and depth_m.numel() > 0
    n_rgb, n_depth = rgb[0].numel() if do_rgb else 0, depth_m[0].numel() if do_depth else 0
    if do_rgb:
        rgb_table = _noise_table(float(cfg.rgb_noise_std), True, str(device))
        rgb_hash = _counter_hash((n_rgb + 1) // 2, device)
        rgb_out = torch.empty_like(rgb)
    if do_depth:
        depth_table = _noise_table(1.0, False, str(device))
        depth_hash = _counter_hash((n_depth + 1) // 2, device)
        depth_out = torch.empty_like(depth_m)
    rgb_key, depth_key = rng.derive_key(key, _NOISE_RGB), rng.derive_key(key, _NOISE_DEPTH)
    # On CPU, blocks of envs keep the buffers in cache (measured at N=256, 100 x 100: 8 envs per block
    # run 1.8x faster than all at once; 4 to 16 are about as good).
    block = _CPU_BLOCK_ENVS if device.type == "cpu" else key.shape[0]
    for start in range(0, key.shape[0], block):
        rows = slice(start, start + block)
        if do_rgb:
            noise = _draw(rgb_key[rows], rgb_hash, rgb_table, n_rgb).reshape(rgb[rows].shape)
            rgb_out[rows] = noise.add_(rgb[rows]).clamp_(0, 255)
        if do_depth:
            d = depth_m[rows]
            noise = _draw(depth_key[rows], depth_hash, depth_table, n_depth).reshape(d.shape)
            noisy = noise.mul_(d * d * cfg.depth_noise_m_per_m2).add_(d).clamp_(0.0, depth_max_m)
            torch.where(valid[rows], noisy, d, out=depth_out[rows])
    return (rgb_out if do_rgb else rgb), (depth_out if do_depth else depth_m)
