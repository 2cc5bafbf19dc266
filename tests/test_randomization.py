"""Per-episode appearance randomization and camera noise (SPEC §5.3), against closed forms: the
configured ranges and presets, the neutral settings that must give the fixed look bitwise, and the
noise's standard deviations (``sigma`` for RGB, ``k * d**2`` for depth)."""

from __future__ import annotations

import dataclasses
import math

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from cuprl.config import from_dict
from cuprl.errors import ConfigError
from cuprl.sim import randomization, rng
from cuprl.sim.randomization import (
    Appearance,
    RandomizationConfig,
    add_camera_noise,
    fixed_appearance,
    sample_appearance,
)
from cuprl.sim.shading import Lighting
from cuprl.sim.water import WATER_PRESETS, WaterType

PROPERTY = settings(max_examples=40, deadline=None)
LIGHT = Lighting()
WATER = WATER_PRESETS["default"]
K = 4  # distinct materials
FIELDS = tuple(f.name for f in dataclasses.fields(Appearance))
WATER_FIELDS = ("beta_d", "beta_b", "b_inf", "k_d")
cuda = pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")


def keys(n: int, seed: int = 0, episode: int = 0) -> torch.Tensor:
    return rng.derive_key(torch.arange(seed, seed + n), episode, rng.RANDOMIZATION)


def noise_keys(n: int, seed: int = 0, step: int = 0) -> torch.Tensor:
    return rng.derive_key(torch.arange(seed, seed + n), 0, rng.CAMERA_NOISE, step)


def neutral(lighting: Lighting = LIGHT, **knobs) -> RandomizationConfig:
    """Enabled, every knob at its neutral setting, then ``knobs`` switched on."""
    off = dict(
        enabled=True,
        waters=(),
        water_jitter=0.0,
        sun_azimuth_range_rad=(lighting.sun_azimuth_rad,) * 2,
        sun_elevation_range_rad=(lighting.sun_elevation_rad,) * 2,
        sun_intensity_scale_range=(1.0, 1.0),
        ambient_scale_range=(1.0, 1.0),
        color_jitter=0.0,
        texture_scale_range=(1.0, 1.0),
    )
    return RandomizationConfig(**{**off, **knobs})


def sample(cfg: RandomizationConfig, key: torch.Tensor, water: WaterType = WATER) -> Appearance:
    return sample_appearance(cfg, water, LIGHT, K, key)


def changed(a: Appearance, b: Appearance) -> set[str]:
    return {name for name in FIELDS if not torch.equal(getattr(a, name), getattr(b, name))}


def assert_same(a: Appearance, b: Appearance) -> None:
    assert changed(a, b) == set()


def f32(values) -> torch.Tensor:
    return torch.tensor(values, dtype=torch.float32)


# ---------------------------------------------------------------------- reproducibility
def test_same_keys_give_bitwise_same_appearance():
    cfg = RandomizationConfig(enabled=True)
    assert_same(sample(cfg, keys(16)), sample(cfg, keys(16)))


def test_different_seeds_or_episodes_differ_in_every_quantity():
    cfg = RandomizationConfig(enabled=True)
    base = sample(cfg, keys(8))
    for other in (sample(cfg, keys(8, seed=100)), sample(cfg, keys(8, episode=1))):
        for name in FIELDS:
            a, b = getattr(base, name), getattr(other, name)
            differs = (a != b).reshape(8, -1).any(1)
            assert differs.all(), name


def test_row_depends_only_on_its_own_key():
    cfg = RandomizationConfig(enabled=True)
    key = keys(13)
    batch = sample(cfg, key)
    for i in range(13):
        assert_same(sample(cfg, key[i : i + 1]), batch[i])
    order = torch.tensor([7, 2, 11, 0])
    assert_same(sample(cfg, key[order]), batch[order])


# ---------------------------------------------------------------------- neutral settings
def test_fixed_appearance_is_the_base_water_and_lighting():
    app = fixed_appearance(WATER, LIGHT, K, 5)
    assert app.num_envs == 5 and app.num_materials == K
    for name in WATER_FIELDS:
        assert torch.equal(getattr(app, name), f32(getattr(WATER, name)).expand(5, 3))
    assert torch.equal(app.sun_dir, f32(LIGHT.sun_direction).expand(5, 3))
    assert torch.equal(app.sun_intensity, torch.full((5,), LIGHT.sun_intensity))
    assert torch.equal(app.ambient, torch.full((5,), LIGHT.ambient))
    assert torch.equal(app.tint, torch.ones(5, K, 3))
    assert torch.equal(app.texture_scale, torch.ones(5, K))
    assert all(getattr(app, name).dtype == torch.float32 for name in FIELDS)


def test_disabled_randomization_gives_the_fixed_appearance():
    cfg = RandomizationConfig()  # enabled=False, every knob at its default width
    assert_same(sample(cfg, keys(6)), fixed_appearance(WATER, LIGHT, K, 6))


@pytest.mark.parametrize(
    "lighting", [LIGHT, Lighting(sun_azimuth_rad=-2.0, sun_elevation_rad=0.3, sun_intensity=1.1, ambient=0.2)]
)
def test_every_knob_at_neutral_gives_the_fixed_appearance_bitwise(lighting):
    app = sample_appearance(neutral(lighting), WATER, lighting, K, keys(9))
    assert_same(app, fixed_appearance(WATER, lighting, K, 9))


KNOBS = {
    "waters": (dict(waters=("turbid", "clear")), set(WATER_FIELDS)),
    "water_jitter": (dict(water_jitter=0.2), set(WATER_FIELDS)),
    "sun_azimuth": (dict(sun_azimuth_range_rad=(0.0, 2 * math.pi)), {"sun_dir"}),
    "sun_elevation": (dict(sun_elevation_range_rad=(0.35, 1.45)), {"sun_dir"}),
    "sun_intensity": (dict(sun_intensity_scale_range=(0.6, 1.4)), {"sun_intensity"}),
    "ambient": (dict(ambient_scale_range=(0.7, 1.3)), {"ambient"}),
    "color_jitter": (dict(color_jitter=0.25), {"tint"}),
    "texture_scale": (dict(texture_scale_range=(0.6, 1.6)), {"texture_scale"}),
}


@pytest.mark.parametrize("knob", KNOBS)
def test_each_knob_changes_what_it_says_and_nothing_else(knob):
    setting, fields = KNOBS[knob]
    app = sample(neutral(**setting), keys(32))
    fixed = fixed_appearance(WATER, LIGHT, K, 32)
    assert changed(app, fixed) == fields
    distinct = 2 if knob == "waters" else 32  # two presets to pick from; otherwise a draw per env
    for name in fields:
        assert len(torch.unique(getattr(app, name).reshape(32, -1), dim=0)) == distinct


@pytest.mark.parametrize("knob", KNOBS)
def test_a_knobs_draws_do_not_depend_on_the_other_knobs(knob):
    setting, fields = KNOBS[knob]
    if knob in ("waters", "water_jitter", "sun_azimuth", "sun_elevation"):
        # These share outputs; compare them switched on in pairs.
        pair = {"waters": "water_jitter", "water_jitter": "waters"}.get(knob)
        pair = pair or {"sun_azimuth": "sun_elevation", "sun_elevation": "sun_azimuth"}[knob]
        setting = {**setting, **KNOBS[pair][0]}
    everything = RandomizationConfig(enabled=True, **{k: v for s, _ in KNOBS.values() for k, v in s.items()})
    alone, together = sample(neutral(**setting), keys(16)), sample(everything, keys(16))
    for name in fields:
        assert torch.equal(getattr(alone, name), getattr(together, name)), name


def test_every_quantity_has_its_own_independent_draw():
    n = 4000
    app = sample(RandomizationConfig(enabled=True, waters=("default",)), keys(n))
    columns = [
        app.sun_intensity,
        app.ambient,
        torch.atan2(app.sun_dir[:, 1], app.sun_dir[:, 0]),
        torch.asin(app.sun_dir[:, 2]),
        *app.tint.reshape(n, -1).T,
        *app.texture_scale.T,
        *(getattr(app, name)[:, c] for name in WATER_FIELDS for c in range(3)),
    ]
    corr = torch.corrcoef(torch.stack(columns).double())
    off_diagonal = corr - torch.eye(len(columns), dtype=torch.float64)
    assert off_diagonal.abs().max().item() < 5 / math.sqrt(n)


def test_material_draws_do_not_depend_on_the_number_of_materials():
    cfg = RandomizationConfig(enabled=True)
    few, many = (sample_appearance(cfg, WATER, LIGHT, k, keys(8)) for k in (2, 7))
    assert torch.equal(few.tint, many.tint[:, :2]) and torch.equal(
        few.texture_scale, many.texture_scale[:, :2]
    )
    assert changed(few, many) - {"tint", "texture_scale"} == set()


def test_zero_width_range_pins_its_value():
    cfg = neutral(sun_intensity_scale_range=(1.5, 1.5), texture_scale_range=(0.5, 0.5))
    app = sample(cfg, keys(10))
    assert torch.equal(app.sun_intensity, torch.full((10,), LIGHT.sun_intensity, dtype=torch.float32) * 1.5)
    assert torch.equal(app.texture_scale, torch.full((10, K), 0.5))


# ---------------------------------------------------------------------- ranges and presets
ranges = st.tuples(st.floats(0.0, 3.0), st.floats(0.0, 3.0)).map(sorted).map(tuple)


@PROPERTY
@given(
    az=st.tuples(st.floats(-10.0, 10.0), st.floats(0.0, 2 * math.pi)).map(lambda p: (p[0], p[0] + p[1])),
    el=st.tuples(st.floats(0.01, math.pi / 2), st.floats(0.01, math.pi / 2)).map(sorted).map(tuple),
    intensity=ranges,
    ambient=ranges,
    texture=ranges.filter(lambda r: r[0] > 0),
    jitter=st.floats(0.0, 1.0),
    tint=st.floats(0.0, 1.0),
)
def test_drawn_values_lie_in_their_ranges(az, el, intensity, ambient, texture, jitter, tint):
    cfg = RandomizationConfig(
        enabled=True,
        waters=("coastal",),
        water_jitter=jitter,
        sun_azimuth_range_rad=az,
        sun_elevation_range_rad=el,
        sun_intensity_scale_range=intensity,
        ambient_scale_range=ambient,
        color_jitter=tint,
        texture_scale_range=texture,
    )
    app = sample(cfg, keys(64))
    eps = 1e-5

    def within(x, lo, hi, tol=eps):
        return bool(((x >= lo - tol * max(1.0, abs(lo))) & (x <= hi + tol * max(1.0, abs(hi)))).all())

    sun = app.sun_dir.double()
    assert torch.allclose(sun.norm(dim=1), torch.ones(64, dtype=torch.float64), atol=1e-6)
    assert within(torch.asin(sun[:, 2].clamp(-1, 1)), *el, tol=1e-3)
    heading = torch.atan2(sun[:, 1], sun[:, 0])
    if el[0] < 1.5:  # the heading of a sun near the zenith is ill-conditioned
        offset = torch.remainder(heading - az[0] + 1e-4, 2 * math.pi) - 1e-4
        assert within(offset, 0.0, az[1] - az[0], tol=1e-3)
    assert within(app.sun_intensity / LIGHT.sun_intensity, *intensity)
    assert within(app.ambient / LIGHT.ambient, *ambient)
    assert within(app.tint, 1 - tint, 1 + tint)
    assert within(app.texture_scale, *texture)
    for name in WATER_FIELDS:
        ratio = getattr(app, name) / f32(getattr(WATER_PRESETS["coastal"], name))
        assert within(ratio, 1 - jitter, 1 + jitter)


@PROPERTY
@given(waters=st.lists(st.sampled_from(sorted(WATER_PRESETS)), min_size=1, max_size=4, unique=True))
def test_water_is_drawn_only_from_the_configured_presets(waters):
    app = sample(neutral(waters=tuple(waters)), keys(200))
    drawn = torch.cat([getattr(app, name) for name in WATER_FIELDS], 1)  # (N, 12)
    presets = torch.stack(
        [torch.cat([f32(getattr(WATER_PRESETS[w], f)) for f in WATER_FIELDS]) for w in waters]
    )
    match = (drawn[:, None, :] == presets[None]).all(2)  # (N, W)
    assert (match.sum(1) >= 1).all()
    assert match.any(0).all()  # with 200 draws, every listed preset shows up


def test_presets_are_drawn_uniformly():
    waters = ("clear", "default", "coastal", "turbid")
    app = sample(neutral(waters=waters), keys(4000))
    counts = [(app.beta_d == f32(WATER_PRESETS[w].beta_d)).all(1).sum().item() for w in waters]
    # Binomial(4000, 1/4): sd 27.4, so 5 sd is 137.
    assert all(abs(c - 1000) < 137 for c in counts), counts


def test_repeated_preset_is_drawn_more_often():
    app = sample(neutral(waters=("turbid", "turbid", "turbid", "clear")), keys(4000))
    turbid = (app.beta_d == f32(WATER_PRESETS["turbid"].beta_d)).all(1).float().mean().item()
    assert abs(turbid - 0.75) < 0.04


def test_no_waters_keeps_the_base_water_under_jitter():
    murky = WaterType(beta_d=(1.0, 2.0, 3.0), beta_b=(0.5, 0.5, 0.5), b_inf=(0.9, 0.95, 0.6), k_d=(1, 1, 1))
    app = sample(neutral(water_jitter=0.5), keys(500), water=murky)
    ratio = app.beta_d / f32(murky.beta_d)
    assert ratio.min() < 0.55 and ratio.max() > 1.45 and within_closed(ratio, 0.5, 1.5)
    assert app.b_inf.max() == 1.0  # veiling light is a color: it stays <= 1


def within_closed(x: torch.Tensor, lo: float, hi: float) -> bool:
    return bool(((x >= lo - 1e-6) & (x <= hi + 1e-6)).all())


# ---------------------------------------------------------------------- Appearance
def test_where_takes_the_rows_of_other_where_the_mask_is_set():
    a = fixed_appearance(WATER, LIGHT, K, 6)
    b = sample(RandomizationConfig(enabled=True), keys(6))
    mask = torch.tensor([True, False, False, True, True, False])
    mixed = a.where(mask, b)
    assert_same(mixed[mask], b[mask])
    assert_same(mixed[~mask], a[~mask])


def test_appearance_to_device_round_trip_and_shape_checks():
    app = sample(RandomizationConfig(enabled=True), keys(3))
    assert_same(app.to("cpu"), app)
    assert app[1].num_envs == 1
    with pytest.raises(ValueError, match="tint"):
        dataclasses.replace(app, tint=torch.ones(3, K + 1, 3))
    with pytest.raises(ValueError, match="shapes differ"):
        app.where(torch.ones(3, dtype=torch.bool), fixed_appearance(WATER, LIGHT, K + 1, 3))


@cuda
def test_appearance_on_cuda_matches_cpu():
    cfg = RandomizationConfig(enabled=True)
    cpu, gpu = sample(cfg, keys(32)), sample(cfg, keys(32).cuda())
    assert gpu.sun_dir.is_cuda
    for name in FIELDS:
        assert torch.allclose(getattr(gpu, name).cpu(), getattr(cpu, name), rtol=1e-6, atol=1e-6), name


# ---------------------------------------------------------------------- camera noise
NOISE = RandomizationConfig(camera_noise=True, rgb_noise_std=3.0, depth_noise_m_per_m2=0.01)


def frame(n: int, h: int = 16, w: int = 16, gray: int = 128, depth: float = 2.0):
    rgb = torch.full((n, 3, h, w), gray, dtype=torch.uint8)
    depth_m = torch.full((n, h, w), depth)
    return rgb, depth_m, torch.ones(n, h, w, dtype=torch.bool)


def excess_kurtosis(x: torch.Tensor) -> float:
    x = x.double().flatten() - x.double().mean()
    return (x.pow(4).mean() / x.pow(2).mean() ** 2).item() - 3.0


def test_camera_noise_off_returns_the_frame_unchanged():
    rgb, depth_m, valid = frame(3)
    out_rgb, out_depth = add_camera_noise(
        dataclasses.replace(NOISE, camera_noise=False), rgb, depth_m, valid, noise_keys(3), 5.0
    )
    assert out_rgb is rgb and out_depth is depth_m


def test_zero_std_leaves_that_image_untouched():
    rgb, depth_m, valid = frame(3)
    no_rgb = dataclasses.replace(NOISE, rgb_noise_std=0.0)
    out_rgb, out_depth = add_camera_noise(no_rgb, rgb, depth_m, valid, noise_keys(3), 5.0)
    assert torch.equal(out_rgb, rgb) and not torch.equal(out_depth, depth_m)
    no_depth = dataclasses.replace(NOISE, depth_noise_m_per_m2=0.0)
    out_rgb, out_depth = add_camera_noise(no_depth, rgb, depth_m, valid, noise_keys(3), 5.0)
    assert not torch.equal(out_rgb, rgb) and torch.equal(out_depth, depth_m)


@pytest.mark.parametrize("std", [1.0, 3.0, 10.0])
def test_rgb_noise_has_the_configured_std(std):
    rgb, depth_m, valid = frame(8, 32, 32)
    out, _ = add_camera_noise(
        dataclasses.replace(NOISE, rgb_noise_std=std), rgb, depth_m, valid, noise_keys(8), 5
    )
    noise = out.double() - 128.0
    n = noise.numel()  # 24576
    # Rounding to integers adds the variance 1/12 of a uniform step.
    expected = math.sqrt(std**2 + 1.0 / 12.0)
    assert abs(noise.mean().item()) < 5 * expected / math.sqrt(n)
    assert noise.std().item() == pytest.approx(expected, rel=0.03)  # the estimate's sd is 0.45%


@pytest.mark.parametrize("depth", [1.0, 3.0])
def test_depth_noise_std_grows_as_k_times_range_squared(depth):
    k = 0.01
    rgb, depth_m, valid = frame(8, 64, 64, depth=depth)
    _, out = add_camera_noise(NOISE, rgb, depth_m, valid, noise_keys(8), 10.0)
    noise = (out - depth).double()
    n = noise.numel()  # 32768
    assert abs(noise.mean().item()) < 5 * k * depth**2 / math.sqrt(n)
    assert noise.std().item() == pytest.approx(k * depth**2, rel=0.03)
    assert abs(excess_kurtosis(noise)) < 0.15  # Gaussian (a uniform would give -1.2); its sd is 0.03


def test_noise_is_uncorrelated_across_pixels_channels_and_envs():
    rgb, depth_m, valid = frame(4, 32, 32)
    _, out = add_camera_noise(NOISE, rgb, depth_m, valid, noise_keys(4), 10.0)
    z = (out - 2.0).reshape(4, -1)
    half = z.shape[1] // 2  # pixel p and p + half share one 32-bit RNG word
    pairs = [(z[:, 1:], z[:, :-1]), (z[:, half:], z[:, :half]), (z[1:], z[:-1])]
    for a, b in pairs:
        corr = torch.corrcoef(torch.stack([a.flatten(), b.flatten()]))[0, 1].item()
        assert abs(corr) < 5 / math.sqrt(a.numel()), corr
    out_rgb, _ = add_camera_noise(NOISE, rgb, depth_m, valid, noise_keys(4), 10.0)
    channels = (out_rgb.double() - 128).transpose(0, 1).reshape(3, -1)
    corr = torch.corrcoef(channels)
    assert (corr - torch.eye(3)).abs().max().item() < 5 / math.sqrt(channels.shape[1])


def test_invalid_depth_pixels_are_untouched():
    gen = torch.Generator().manual_seed(0)
    rgb, _, _ = frame(5)
    depth_m = 0.5 + 4.0 * torch.rand(5, 16, 16, generator=gen)
    valid = torch.rand(5, 16, 16, generator=gen) > 0.3
    depth_m = torch.where(valid, depth_m, torch.where(depth_m > 2.5, 5.0, 7.5))  # out of range stays too
    _, out = add_camera_noise(NOISE, rgb, depth_m, valid, noise_keys(5), 5.0)
    assert torch.equal(out[~valid], depth_m[~valid])
    assert (out[valid] != depth_m[valid]).float().mean() > 0.99


def test_noisy_frames_keep_their_dtypes_and_ranges():
    n = 4
    rgb = torch.zeros(n, 3, 16, 16, dtype=torch.uint8)
    rgb[:, :, 8:] = 255
    depth_m = torch.linspace(0.0, 5.0, 16).expand(n, 16, 16).contiguous()
    cfg = dataclasses.replace(NOISE, rgb_noise_std=60.0, depth_noise_m_per_m2=0.5)
    out_rgb, out_depth = add_camera_noise(
        cfg, rgb, depth_m, torch.ones_like(rgb[:, 0], dtype=bool), noise_keys(n), 5.0
    )
    assert out_rgb.dtype == torch.uint8 and out_rgb.shape == rgb.shape
    assert out_depth.dtype == torch.float32 and out_depth.shape == depth_m.shape
    assert (out_rgb == 0).any() and (out_rgb == 255).any() and ((out_rgb > 0) & (out_rgb < 255)).any()
    assert out_depth.min() >= 0.0 and out_depth.max() <= 5.0
    assert (out_depth == 0.0).any() and (out_depth == 5.0).any()


@pytest.mark.parametrize("size", [(16, 16), (15, 15), (7, 10)])  # odd pixel counts split words unevenly
def test_camera_noise_is_reproducible_and_row_independent(size):
    h, w = size
    gen = torch.Generator().manual_seed(1)
    n = 20  # more than one CPU block
    rgb = torch.randint(0, 256, (n, 3, h, w), dtype=torch.uint8, generator=gen)
    depth_m = 0.4 + 4.6 * torch.rand(n, h, w, generator=gen)
    valid = torch.rand(n, h, w, generator=gen) > 0.2
    key = noise_keys(n, step=3)
    out = add_camera_noise(NOISE, rgb, depth_m, valid, key, 5.0)
    again = add_camera_noise(NOISE, rgb, depth_m, valid, key, 5.0)
    assert all(torch.equal(a, b) for a, b in zip(out, again))
    for i in (0, 9, 19):
        alone = add_camera_noise(
            NOISE, rgb[i : i + 1], depth_m[i : i + 1], valid[i : i + 1], key[i : i + 1], 5.0
        )
        assert torch.equal(alone[0][0], out[0][i]) and torch.equal(alone[1][0], out[1][i])
    next_step = add_camera_noise(NOISE, rgb, depth_m, valid, noise_keys(n, step=4), 5.0)
    assert (next_step[0] != out[0]).reshape(n, -1).any(1).all()


def test_noise_words_are_the_counter_rng_stream():
    key = noise_keys(5)
    words = randomization._words(key, randomization._counter_hash(777, "cpu"))
    as_floats = ((words.long() & 0xFFFFFFFF) >> 8).float() * (1.0 / (1 << 24))
    assert torch.equal(as_floats, rng.uniform(key, 777))


@cuda
def test_camera_noise_on_cuda_matches_cpu():
    rgb, depth_m, valid = frame(4, 32, 32)
    key = noise_keys(4)
    cpu = add_camera_noise(NOISE, rgb, depth_m, valid, key, 5.0)
    gpu = add_camera_noise(NOISE, rgb.cuda(), depth_m.cuda(), valid.cuda(), key.cuda(), 5.0)
    assert torch.equal(gpu[0].cpu(), cpu[0])  # integer hash and table lookups: exact on every device
    assert torch.allclose(gpu[1].cpu(), cpu[1], atol=1e-6)


# ---------------------------------------------------------------------- configuration
BAD = [
    ("enabled", "yes"),
    ("camera_noise", 1),
    ("waters", ("clear", "murky")),
    ("waters", "clear"),
    ("water_jitter", -0.1),
    ("water_jitter", 1.5),
    ("water_jitter", float("nan")),
    ("color_jitter", 2.0),
    ("rgb_noise_std", -1.0),
    ("rgb_noise_std", float("inf")),
    ("depth_noise_m_per_m2", -0.01),
    ("sun_azimuth_range_rad", (0.0, 7.0)),
    ("sun_azimuth_range_rad", (float("nan"), 1.0)),
    ("sun_elevation_range_rad", (0.0, 1.0)),
    ("sun_elevation_range_rad", (1.0, 0.5)),
    ("sun_elevation_range_rad", (0.3, 2.0)),
    ("sun_elevation_range_rad", (0.3,)),
    ("sun_intensity_scale_range", (-0.1, 1.0)),
    ("ambient_scale_range", (1.2, 1.0)),
    ("texture_scale_range", (0.0, 1.0)),
    ("texture_scale_range", "wide"),
]


@pytest.mark.parametrize(("field", "value"), BAD, ids=[f"{f}={v!r}" for f, v in BAD])
def test_bad_config_values_raise_naming_the_field(field, value):
    with pytest.raises(ConfigError, match=f"RandomizationConfig.{field}") as err:
        RandomizationConfig(**{field: value})
    assert "murky" in str(err.value) if value == ("clear", "murky") else "must" in str(err.value)


def test_config_from_toml_lists_is_hashable_and_rejects_unknown_keys():
    cfg = from_dict(RandomizationConfig, {"waters": ["clear"], "sun_elevation_range_rad": [0.5, 1.0]})
    assert cfg.waters == ("clear",) and cfg.sun_elevation_range_rad == (0.5, 1.0)
    hash(cfg)
    with pytest.raises(ConfigError, match="color_jitter"):
        from_dict(RandomizationConfig, {"colour_jitter": 0.1})


def test_negative_material_count_is_rejected():
    with pytest.raises(ConfigError, match="num_materials"):
        sample_appearance(RandomizationConfig(enabled=True), WATER, LIGHT, -1, keys(2))
