"""Water optics against closed forms: the air/water split of a ray, the image formation model of
Akkaynak & Treibitz (SPEC §5.1), down-welling light, and the water presets."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from cuprl.errors import ConfigError
from cuprl.sim.optics import attenuate, downwelling, water_path_length
from cuprl.sim.water import WATER_PRESETS, WaterType, water_type

PROPERTY = settings(max_examples=100, deadline=None)
FLOOR_Z_M = -1.3


def f64(*values: float) -> torch.Tensor:
    return torch.tensor(values, dtype=torch.float64)


def floats(lo: float, hi: float):
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


# Heights and vertical directions kept out of (-1e-6, 0) U (0, 1e-6): nearly level rays skimming the
# surface have their own test.
dz_not_tiny = st.one_of(st.just(0.0), floats(1e-6, 1.0), floats(-1.0, -1e-6))
z_not_tiny = st.one_of(st.just(0.0), floats(1e-6, 5.0), floats(-2.0, -1e-6))


def r_w(z0: float, dz: float, t: float) -> float:
    return float(water_path_length(f64(z0), f64(dz), f64(t)))


# ---------------------------------------------------------------------- water_path_length
@PROPERTY
@given(z0=floats(0.01, 5.0), dz=floats(-1.0, -0.05))
def test_from_air_down_to_the_floor_the_water_part_is_t_minus_the_air_part(z0, dz):
    t_floor = (z0 - FLOOR_Z_M) / -dz  # the ray meets the floor top
    assert r_w(z0, dz, t_floor) == pytest.approx(t_floor - z0 / abs(dz), rel=1e-9)
    assert r_w(z0, dz, t_floor) == pytest.approx(-FLOOR_Z_M / abs(dz), rel=1e-9)


@PROPERTY
@given(z0=floats(-1.3, -0.01), dz=floats(0.05, 1.0), t=floats(0.0, 30.0))
def test_from_water_looking_up_the_water_part_ends_at_the_surface(z0, dz, t):
    assert r_w(z0, dz, t) == pytest.approx(min(t, -z0 / dz), rel=1e-9)


@PROPERTY
@given(z0=floats(-1.3, -0.01), dz=floats(-1.0, 0.0), t=floats(0.0, 30.0))
def test_from_water_looking_down_or_level_the_whole_segment_is_water(z0, dz, t):
    assert r_w(z0, dz, t) == pytest.approx(t, rel=1e-12)


@PROPERTY
@given(z0=floats(0.01, 5.0), dz=dz_not_tiny, t=floats(0.0, 30.0))
def test_a_segment_that_stays_in_air_has_no_water_path(z0, dz, t):
    if dz < 0:
        t = min(t, z0 / -dz)  # stop before (or at) the surface
    assert r_w(z0, dz, t) == 0.0


def test_level_rays_are_all_water_below_the_surface_and_all_air_above():
    torch.testing.assert_close(water_path_length(f64(-0.5, 0.5), f64(0.0, 0.0), f64(4.0, 4.0)), f64(4.0, 0.0))


def test_nearly_level_rays_stay_in_the_medium_they_start_in():
    # Over 10 m, a ray 1 m above the surface dipping 1e-13 m per metre meets the water 1e13 m away, so
    # it stays in air like its exactly level neighbour; a level ray 1e-13 m below the surface stays in
    # water, and one rising 1e-13 m per metre reaches the surface after 1 m. (The camera's centre row
    # under a tiny pitch; a vehicle skimming the surface.)
    assert r_w(1.0, 0.0, 10.0) == 0.0
    assert r_w(1.0, -1e-11, 10.0) == 0.0
    assert r_w(1.0, -1e-13, 10.0) == 0.0
    assert r_w(-1e-13, 0.0, 10.0) == pytest.approx(10.0)
    assert r_w(-1e-13, 1e-13, 10.0) == pytest.approx(1.0)  # rising 1e-13 per metre: surfaces after 1 m


@PROPERTY
@given(z0=z_not_tiny, dz=dz_not_tiny, t=floats(0.0, 20.0))
def test_water_path_length_matches_midpoint_sampling_of_the_segment(z0, dz, t):
    # Naive reference: the fraction of the segment's midpoint samples that lie below z = 0.
    n = 200_000
    s = (np.arange(n) + 0.5) * (t / n)
    expected = t * np.mean(z0 + s * dz < 0.0)
    assert r_w(z0, dz, t) == pytest.approx(expected, abs=2.0 * t / n + 1e-12)


# ---------------------------------------------------------------------- attenuate
colors = st.tuples(floats(0.0, 1.0), floats(0.0, 1.0), floats(0.0, 1.0))


@PROPERTY
@given(j=colors, name=st.sampled_from(sorted(WATER_PRESETS)))
def test_attenuate_over_no_water_is_the_identity(j, name):
    radiance = tuple(f64(c) for c in j)
    out = attenuate(radiance, f64(0.0), water_type(name))
    for c in range(3):
        assert float(out[c]) == j[c]


@PROPERTY
@given(j=colors, r=floats(0.0, 30.0), name=st.sampled_from(sorted(WATER_PRESETS)))
def test_attenuate_is_the_revised_image_formation_model_per_channel(j, r, name):
    water = water_type(name)
    out = attenuate(tuple(f64(c) for c in j), f64(r), water)
    for c in range(3):
        expected = j[c] * math.exp(-water.beta_d[c] * r) + water.b_inf[c] * (
            1.0 - math.exp(-water.beta_b[c] * r)
        )
        assert float(out[c]) == pytest.approx(expected, rel=1e-12, abs=1e-15)


def test_attenuate_keeps_the_shape_of_per_pixel_inputs():
    j = tuple(torch.rand(2, 5, dtype=torch.float64) for _ in range(3))
    r = torch.linspace(0.0, 8.0, 10, dtype=torch.float64).reshape(2, 5)
    out = attenuate(j, r, water_type("default"))
    assert all(o.shape == (2, 5) for o in out)
    water = water_type("default")
    torch.testing.assert_close(
        out[0],
        j[0] * torch.exp(-water.beta_d[0] * r) + water.b_inf[0] * (1 - torch.exp(-water.beta_b[0] * r)),
    )


def test_red_fades_first_in_the_default_water():
    # SPEC §5.1: red fades first. A white target loses red fastest, and red/blue drops with range.
    water = water_type("default")
    r = torch.linspace(0.5, 10.0, 20, dtype=torch.float64)
    white = (torch.ones_like(r),) * 3
    red, green, blue = attenuate(white, r, water)
    assert torch.all(red < green) and torch.all(red < blue)
    assert torch.all(torch.diff(red / blue) < 0)
    assert water.beta_d[0] > water.beta_d[1] > water.beta_d[2]


@pytest.mark.parametrize("name", sorted(WATER_PRESETS))
def test_at_long_range_the_color_tends_to_the_veiling_light(name):
    water = water_type(name)
    for j in ((0.0, 0.0, 0.0), (1.0, 1.0, 1.0), (0.9, 0.1, 0.4)):
        out = attenuate(tuple(f64(c) for c in j), f64(2000.0), water)
        np.testing.assert_allclose([float(o) for o in out], water.b_inf, atol=1e-12)


# ---------------------------------------------------------------------- downwelling
@pytest.mark.parametrize("name", sorted(WATER_PRESETS))
def test_downwelling_is_one_at_the_surface_and_decreases_with_depth(name):
    water = water_type(name)
    depth = torch.linspace(0.0, 5.0, 51, dtype=torch.float64)
    for c, fraction in enumerate(downwelling(depth, water)):
        assert float(fraction[0]) == 1.0
        assert torch.all(torch.diff(fraction) < 0)
        torch.testing.assert_close(fraction, torch.exp(-water.k_d[c] * depth))


def test_downwelling_above_the_surface_is_full_light():
    for fraction in downwelling(f64(-2.0, -0.1), water_type("turbid")):
        torch.testing.assert_close(fraction, f64(1.0, 1.0))


# ---------------------------------------------------------------------- presets
def test_presets_are_clear_default_coastal_turbid_with_the_spec_direct_attenuation():
    assert set(WATER_PRESETS) == {"clear", "default", "coastal", "turbid"}
    spec_beta_d = {  # SPEC §5.1, Jerlov I, II-like, 3C, 9C
        "clear": (0.16, 0.04, 0.02),
        "default": (0.22, 0.08, 0.06),
        "coastal": (0.34, 0.20, 0.22),
        "turbid": (0.60, 0.78, 1.24),
    }
    for name, beta_d in spec_beta_d.items():
        assert water_type(name).beta_d == pytest.approx(beta_d)
    assert water_type("default").b_inf == pytest.approx((0.05, 0.35, 0.45))


def test_unknown_water_preset_raises_config_error_naming_the_choices():
    with pytest.raises(ConfigError, match="murky") as info:
        water_type("murky")
    assert all(name in str(info.value) for name in WATER_PRESETS)


@pytest.mark.parametrize("field", ["beta_d", "beta_b", "b_inf", "k_d"])
def test_water_type_rejects_negative_or_missing_coefficients(field):
    good = dict(beta_d=(0.1, 0.1, 0.1), beta_b=(0.1, 0.1, 0.1), b_inf=(0.1, 0.1, 0.1), k_d=(0.1, 0.1, 0.1))
    with pytest.raises(ConfigError, match=field):
        WaterType(**{**good, field: (0.1, -0.1, 0.1)})
    with pytest.raises(ConfigError, match=field):
        WaterType(**{**good, field: (0.1, 0.1)})
    with pytest.raises(ConfigError, match=field):
        WaterType(**{**good, field: (0.1, float("nan"), 0.1)})
