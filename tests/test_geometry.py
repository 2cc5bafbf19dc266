"""Ray casting and signed distance: every query checked against a closed form or a naive numpy oracle.

Oracles: the quadratic root for spheres; rays constructed to enter at a known surface point (a convex
solid is entered where the ray crosses its surface moving inwards); bisection on a numpy inside-test
for random rays; dense surface samples for the signed distance; and, for whole worlds, a per-face
plane-intersection loop written independently of the slab method. Everything runs in float64 so that
tolerances measure the algorithm, not the rounding.
"""

from __future__ import annotations

import dataclasses
import math
from functools import cache

import numpy as np
import pytest
import torch
from hypothesis import assume, example, given, settings
from hypothesis import strategies as st

from cuprl.sim.geometry import (
    BIG,
    EPS_T,
    FLOOR,
    SKY,
    WALL,
    SceneGeometry,
    ray_box,
    ray_cylinder,
    ray_sphere,
    sdf_box,
    sdf_cylinder,
    sdf_sphere,
)
from cuprl.sim.world import Box, Cylinder, Sphere, list_worlds, load_world, rpy_to_matrix

PROPERTY = settings(max_examples=80, deadline=None)
# The cap heights and wall positions pass through torch.where with Python scalars, which makes them
# float32 constants even for float64 rays: positions there are exact to ~1e-7 m, not 1e-15.
F32_CONSTANT_TOL = 1e-6

HALF_WIDTH_M = 4.9  # arena inner faces (SPEC §2)
FLOOR_Z_M = -1.3
WALL_TOP_Z_M = 5.5


# ---------------------------------------------------------------------- helpers
def v3(a) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """(..., 3) array -> 3-tuple of float64 tensors, the module's vector convention."""
    a = np.asarray(a, dtype=np.float64)
    return tuple(torch.as_tensor(a[..., i]) for i in range(3))  # type: ignore[return-value]


def np3(v) -> np.ndarray:
    """3-tuple of tensors -> (..., 3) numpy array."""
    return np.stack([np.asarray(c, dtype=np.float64) for c in v], axis=-1)


def unit(a: np.ndarray) -> np.ndarray:
    return a / np.linalg.norm(a, axis=-1, keepdims=True)


def empty_with(*obstacles):
    return dataclasses.replace(load_world("empty"), obstacles=tuple(obstacles))


@cache
def scene_of(name: str) -> SceneGeometry:
    return SceneGeometry.from_world(load_world(name))


# Numpy signed distances and inside tests in a primitive's local frame (independent of the module).
def np_sdf_box(p: np.ndarray, half) -> np.ndarray:
    h = np.asarray(half, dtype=np.float64)
    a = np.abs(p)
    outside = np.linalg.norm(a - np.clip(a, None, h), axis=-1)  # distance to the clamped point
    inside = np.min(h - a, axis=-1)  # distance to the nearest face, from inside
    return np.where(np.all(a <= h, axis=-1), -inside, outside)


def np_sdf_cylinder(p: np.ndarray, radius: float, half_length: float) -> np.ndarray:
    rho = np.hypot(p[..., 0], p[..., 1])
    dr, dz = rho - radius, np.abs(p[..., 2]) - half_length
    outside = np.hypot(np.maximum(dr, 0.0), np.maximum(dz, 0.0))
    return np.where((dr <= 0) & (dz <= 0), np.maximum(dr, dz), outside)


def np_sdf_sphere(p: np.ndarray, radius: float) -> np.ndarray:
    return np.linalg.norm(p, axis=-1) - radius


def np_sdf(kind: str, size, p: np.ndarray) -> np.ndarray:
    if kind == "box":
        return np_sdf_box(p, size)
    if kind == "cylinder":
        return np_sdf_cylinder(p, size[0], size[1])
    return np_sdf_sphere(p, size[0])


def inside(kind: str, size, p: np.ndarray) -> np.ndarray:
    """Strict containment, by coordinates alone."""
    if kind == "box":
        return np.all(np.abs(p) < np.asarray(size), axis=-1)
    if kind == "cylinder":
        return (np.hypot(p[..., 0], p[..., 1]) < size[0]) & (np.abs(p[..., 2]) < size[1])
    return np.linalg.norm(p, axis=-1) < size[0]


def extent(kind: str, size) -> np.ndarray:
    """Half extents of the primitive's local bounding box."""
    if kind == "box":
        return np.asarray(size, dtype=np.float64)
    if kind == "cylinder":
        return np.array([size[0], size[0], size[1]])
    return np.full(3, size[0])


def on_an_edge(kind: str, size, p: np.ndarray, tol: float = 1e-6) -> bool:
    """Whether local surface point p lies where two faces meet (box edges, cylinder rims)."""
    if kind == "box":
        return bool(np.sort(np.abs(p) / np.asarray(size))[1] > 1.0 - tol)
    if kind == "cylinder":
        return bool(abs(np.hypot(p[0], p[1]) - size[0]) < tol and abs(abs(p[2]) - size[1]) < tol)
    return False


def local_ray(kind: str, o: np.ndarray, d: np.ndarray, size) -> tuple[float, np.ndarray]:
    """The module's local intersection for one ray: (t, normal)."""
    if kind == "box":
        t, n = ray_box(v3(o), v3(d), tuple(size))
    elif kind == "cylinder":
        t, n = ray_cylinder(v3(o), v3(d), size[0], size[1])
    else:
        t, n = ray_sphere(v3(o), v3(d), size[0])
    return float(t), np3(n)


def min_along_ray(f, o: np.ndarray, d: np.ndarray, t_max: float) -> float:
    """min over s in [0, t_max] of f(o + s d) by golden section: exact for a convex solid's convex sdf."""
    g = (math.sqrt(5.0) - 1.0) / 2.0
    a, b = 0.0, t_max
    for _ in range(90):
        c, e = b - g * (b - a), a + g * (b - a)
        if f(o + c * d) < f(o + e * d):
            b = e
        else:
            a = c
    return float(min(f(o), f(o + t_max * d), f(o + 0.5 * (a + b) * d)))


def first_entry_by_bisection(is_inside, o: np.ndarray, d: np.ndarray, t_max: float, step: float) -> float:
    """Dense sampling along the ray for the first inside sample, then bisection on the inside test."""
    s = np.arange(0.0, t_max, step)
    hits = np.flatnonzero(is_inside(o + s[:, None] * d))
    if hits.size == 0:
        return math.inf
    lo, hi = s[hits[0] - 1], s[hits[0]]
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if is_inside(o + mid * d) else (mid, hi)
    return hi


# ---------------------------------------------------------------------- strategies
def floats(lo: float, hi: float):
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


def points(lo: float, hi: float):
    return st.tuples(floats(lo, hi), floats(lo, hi), floats(lo, hi)).map(np.array)


directions = points(-1.0, 1.0).filter(lambda a: np.linalg.norm(a) > 0.1).map(unit)
sizes = floats(0.1, 1.0)
angles = floats(-math.pi, math.pi)
rpys = st.tuples(angles, angles, angles)


@st.composite
def primitives(draw):
    """(kind, size) with the module's size convention: box half extents; (r, h, 0); (r, 0, 0)."""
    kind = draw(st.sampled_from(["box", "cylinder", "sphere"]))
    if kind == "box":
        return kind, (draw(sizes), draw(sizes), draw(sizes))
    if kind == "cylinder":
        return kind, (draw(sizes), draw(sizes), 0.0)
    return kind, (draw(sizes), 0.0, 0.0)


def world_primitive(kind: str, size, center, rpy):
    if kind == "box":
        return Box(tuple(center), tuple(size), tuple(rpy))
    if kind == "cylinder":
        return Cylinder(tuple(center), size[0], size[1], tuple(rpy))
    return Sphere(tuple(center), size[0])


# ---------------------------------------------------------------------- spheres: closed form
@PROPERTY
@given(
    radius=sizes,
    d=directions,
    e_raw=directions,
    miss_m=floats(0.0, 2.0),
    s=floats(-3.0, 5.0),
)
def test_ray_sphere_enters_at_the_smaller_quadratic_root(radius, d, e_raw, miss_m, s):
    # The ray passes its closest point m * e (|e| = 1, e ⟂ d) at parameter s: o = m e - s d.
    e = e_raw - np.dot(e_raw, d) * d
    assume(np.linalg.norm(e) > 0.1)
    e = unit(e)
    o = miss_m * e - s * d
    assume(np.linalg.norm(o) > radius + 1e-3)  # start outside, farther than EPS_T
    assume(abs(miss_m - radius) > 1e-6)  # not grazing
    t, normal = local_ray("sphere", o, d, (radius, 0.0, 0.0))
    if miss_m > radius or s <= 0.0:  # closest approach outside, or the sphere lies behind
        assert t == BIG
        return
    assert t == pytest.approx(s - math.sqrt(radius**2 - miss_m**2), abs=1e-9)
    p = o + t * d
    assert np.linalg.norm(p) == pytest.approx(radius, abs=1e-4)
    np.testing.assert_allclose(normal, p / radius, atol=1e-9)


# ---------------------------------------------------------------------- entry at a known surface point
@st.composite
def surface_points(draw, kind: str):
    """(size, point q on a face/side/cap interior, outward unit normal n at q) in the local frame."""
    u, v = draw(floats(-0.98, 0.98)), draw(floats(-0.98, 0.98))
    if kind == "box":
        half = np.array([draw(sizes), draw(sizes), draw(sizes)])
        axis, sign = draw(st.integers(0, 2)), draw(st.sampled_from([-1.0, 1.0]))
        others = [i for i in range(3) if i != axis]
        q = np.zeros(3)
        q[axis] = sign * half[axis]
        q[others[0]], q[others[1]] = u * half[others[0]], v * half[others[1]]
        n = np.zeros(3)
        n[axis] = sign
        return tuple(half), q, n
    r, h = draw(sizes), draw(sizes)
    phi = draw(angles)
    if draw(st.booleans()):  # side
        q = np.array([r * math.cos(phi), r * math.sin(phi), u * h])
        n = np.array([math.cos(phi), math.sin(phi), 0.0])
    else:  # cap
        sign = draw(st.sampled_from([-1.0, 1.0]))
        rho = 0.98 * r * (u + 1.0) / 2.0
        q = np.array([rho * math.cos(phi), rho * math.sin(phi), sign * h])
        n = np.array([0.0, 0.0, sign])
    return (r, h, 0.0), q, n


def _entering_ray(q: np.ndarray, n: np.ndarray, d_raw: np.ndarray, s: float):
    """A ray reaching q after s metres, moving inwards there (d . n <= -0.1): it enters the solid at q."""
    d = d_raw if np.dot(d_raw, n) < 0 else d_raw - 2.0 * np.dot(d_raw, n) * n
    assume(np.dot(d, n) < -0.1)
    return q - s * d, d


@PROPERTY
@given(sp=surface_points("box"), d_raw=directions, s=floats(0.01, 3.0))
def test_ray_box_enters_at_the_surface_point_it_was_aimed_through(sp, d_raw, s):
    half, q, n = sp
    o, d = _entering_ray(q, n, d_raw, s)
    t, normal = local_ray("box", o, d, half)
    assert t == pytest.approx(s, abs=1e-9)
    np.testing.assert_array_equal(normal, n)


@PROPERTY
@given(sp=surface_points("cylinder"), d_raw=directions, s=floats(0.01, 3.0))
def test_ray_cylinder_enters_through_side_or_cap_at_the_point_it_was_aimed_through(sp, d_raw, s):
    size, q, n = sp
    o, d = _entering_ray(q, n, d_raw, s)
    t, normal = local_ray("cylinder", o, d, size)
    assert t == pytest.approx(s, abs=F32_CONSTANT_TOL)
    np.testing.assert_allclose(normal, n, atol=1e-9)


@PROPERTY
@given(radius=sizes, half_length=sizes, u=floats(-0.99, 0.99), v=floats(-0.99, 0.99), above=floats(0.01, 3.0))
def test_vertical_ray_from_above_enters_the_top_cap_at_oz_minus_h(radius, half_length, u, v, above):
    scale = radius / math.sqrt(2.0)  # (u, v) inside the unit square fits inside the unit disk / sqrt 2
    oz = half_length + above
    o, down = np.array([u * scale, v * scale, oz]), np.array([0.0, 0.0, -1.0])
    t, normal = local_ray("cylinder", o, down, (radius, half_length, 0.0))
    assert t == pytest.approx(oz - half_length, abs=F32_CONSTANT_TOL)
    np.testing.assert_array_equal(normal, [0.0, 0.0, 1.0])
    # And from below, upwards, through the bottom cap.
    t_up, normal_up = local_ray("cylinder", -o, -down, (radius, half_length, 0.0))
    assert t_up == pytest.approx(oz - half_length, abs=F32_CONSTANT_TOL)
    np.testing.assert_array_equal(normal_up, [0.0, 0.0, -1.0])


# ---------------------------------------------------------------------- random rays vs bisection
@PROPERTY
@given(prim=primitives(), o=points(-3.0, 3.0), target=points(-1.3, 1.3))
def test_random_ray_entry_matches_bisection_on_the_inside_test(prim, o, target):
    kind, size = prim
    aim = target * extent(kind, size) - o  # aimed near the solid, so that about half the rays hit
    assume(np.linalg.norm(aim) > 1e-3)
    d = unit(aim)
    assume(np_sdf(kind, size, o) > 1e-2)  # start outside
    t_max = 10.0
    clearance = min_along_ray(lambda p: np_sdf(kind, size, p), o, d, t_max)
    assume(abs(clearance) > 1e-2)  # clear hit or clear miss, not grazing
    t, normal = local_ray(kind, o, d, size)
    if clearance > 0:
        assert t == BIG
        return
    t_ref = first_entry_by_bisection(lambda p: inside(kind, size, p), o, d, t_max, step=5e-3)
    assert t == pytest.approx(t_ref, abs=F32_CONSTANT_TOL)
    p = v3(o + t * d)
    on_surface = {
        "box": lambda: sdf_box(p, size),
        "cylinder": lambda: sdf_cylinder(p, size[0], size[1]),
        "sphere": lambda: sdf_sphere(p, size[0]),
    }[kind]()
    assert abs(float(on_surface)) < F32_CONSTANT_TOL
    assume(not on_an_edge(kind, size, o + t * d))  # an edge has two entry faces: pinned separately below
    assert np.linalg.norm(normal) == pytest.approx(1.0, abs=1e-9)
    assert np.dot(normal, d) < 0.0  # the entry normal opposes the ray
    if kind == "box":  # axis-aligned: exactly one component, +-1, on the face the hit point lies on
        assert sorted(np.abs(normal)) == [0.0, 0.0, 1.0]
        axis = int(np.argmax(np.abs(normal)))
        assert abs(o[axis] + t * d[axis]) == pytest.approx(size[axis], abs=1e-9)


def test_ray_box_normal_is_unit_length_when_entering_through_an_edge():
    # The diagonal ray enters the unit cube exactly through the edge x = y = 1. Either face's normal,
    # or their normalized mean, is a fair answer; the docstring promises a unit normal.
    o, d = np.array([2.0, 2.0, 0.0]), unit(np.array([-1.0, -1.0, 0.0]))
    t, normal = local_ray("box", o, d, (1.0, 1.0, 1.0))
    assert t == pytest.approx(math.sqrt(2.0))
    assert np.linalg.norm(normal) == pytest.approx(1.0)


@pytest.mark.parametrize("kind", ["box", "cylinder", "sphere"])
def test_rays_starting_inside_a_solid_report_no_entry(kind):
    size = {"box": (0.5, 0.4, 0.3), "cylinder": (0.5, 0.4, 0.0), "sphere": (0.5, 0.0, 0.0)}[kind]
    rng = np.random.default_rng(0)
    d = unit(rng.normal(size=(64, 3)))
    o = np.tile([0.05, -0.02, 0.03], (len(d), 1))
    if kind == "box":
        t, _ = ray_box(v3(o), v3(d), size)
    elif kind == "cylinder":
        t, _ = ray_cylinder(v3(o), v3(d), size[0], size[1])
    else:
        t, _ = ray_sphere(v3(o), v3(d), size[0])
    assert torch.all(t == BIG)


def test_axis_parallel_rays_hit_boxes_and_cylinders_and_never_return_nan():
    # Zero direction components make the slab/cap distances infinite (or 0 * inf = NaN in a face plane).
    t, n = local_ray("box", np.array([-2.0, 0.3, 0.1]), np.array([1.0, 0.0, 0.0]), (0.5, 0.5, 0.5))
    assert t == pytest.approx(1.5) and n.tolist() == [-1.0, 0.0, 0.0]
    t, n = local_ray("cylinder", np.array([-2.0, 0.1, 0.2]), np.array([1.0, 0.0, 0.0]), (0.5, 0.5, 0.0))
    assert t == pytest.approx(2.0 - math.sqrt(0.25 - 0.01))
    np.testing.assert_allclose(n, [-math.sqrt(0.24) / 0.5, 0.2, 0.0])
    # Rays lying exactly in a face plane, or along the rim: a hit or a miss are both fair, NaN is not.
    for kind, o in (("box", [-2.0, 0.5, 0.0]), ("box", [-2.0, 0.5, 0.5]), ("cylinder", [-2.0, 0.0, 0.5])):
        t, n = local_ray(kind, np.array(o), np.array([1.0, 0.0, 0.0]), (0.5, 0.5, 0.5))
        assert math.isfinite(t) and np.all(np.isfinite(n))


# ---------------------------------------------------------------------- signed distance
def surface_samples(kind: str, size, spacing: float) -> np.ndarray:
    """Points on the primitive's surface (local frame), no surface point farther than ``spacing`` from one."""

    def grid(lo, hi):
        return np.linspace(lo, hi, int(math.ceil((hi - lo) / spacing)) + 1)

    if kind == "box":
        h = np.asarray(size)
        faces = []
        for axis in range(3):
            i, j = [k for k in range(3) if k != axis]
            a, b = np.meshgrid(grid(-h[i], h[i]), grid(-h[j], h[j]), indexing="ij")
            for sign in (-1.0, 1.0):
                f = np.zeros((a.size, 3))
                f[:, axis], f[:, i], f[:, j] = sign * h[axis], a.ravel(), b.ravel()
                faces.append(f)
        return np.concatenate(faces)
    if kind == "cylinder":
        r, h = size[0], size[1]
        n_phi = int(math.ceil(2 * math.pi * r / spacing)) + 1
        phi = np.linspace(0.0, 2 * math.pi, n_phi, endpoint=False)
        pp, zz = np.meshgrid(phi, grid(-h, h), indexing="ij")
        side = np.stack([r * np.cos(pp), r * np.sin(pp), zz], -1).reshape(-1, 3)
        rr, pc = np.meshgrid(grid(0.0, r), phi, indexing="ij")
        caps = [
            np.stack([rr * np.cos(pc), rr * np.sin(pc), np.full_like(rr, s * h)], -1).reshape(-1, 3)
            for s in (-1, 1)
        ]
        return np.concatenate([side, *caps])
    r = size[0]
    n = int(math.ceil(4.0 * 4.0 * math.pi * r * r / spacing**2))  # Fibonacci sphere, ~spacing/2 apart
    k = np.arange(n) + 0.5
    z = 1.0 - 2.0 * k / n
    phi = math.pi * (3.0 - math.sqrt(5.0)) * k
    rho = np.sqrt(1.0 - z * z)
    return r * np.stack([rho * np.cos(phi), rho * np.sin(phi), z], -1)


@settings(max_examples=40, deadline=None)
@given(
    prim=primitives(),
    rpy=rpys,
    center=points(-2.0, 2.0),
    query=st.lists(points(-2.0, 2.0), min_size=1, max_size=8).map(np.array),
)
def test_obstacle_sdf_equals_distance_to_dense_surface_samples_negative_inside(prim, rpy, center, query):
    kind, size = prim
    spacing = 0.02
    scene = SceneGeometry.from_world(empty_with(world_primitive(kind, size, center, rpy)))
    q = center + query  # queries around the primitive
    sdf = scene.obstacle_sdf(torch.as_tensor(q)).numpy()
    rot = np.eye(3) if kind == "sphere" else rpy_to_matrix(rpy)
    samples = surface_samples(kind, size, spacing) @ rot.T + center
    brute = np.min(np.linalg.norm(q[:, None, :] - samples[None, :, :], axis=-1), axis=1)
    # Samples lie on the surface, so brute >= the true distance >= brute - spacing.
    assert np.all(np.abs(sdf) <= brute + 1e-9)
    assert np.all(np.abs(sdf) >= brute - spacing)
    is_in = inside(kind, size, (q - center) @ rot)
    clear = brute > spacing  # away from the surface the sign is unambiguous
    np.testing.assert_array_equal((sdf < 0)[clear], is_in[clear])


@PROPERTY
@given(kind=st.sampled_from(["box", "cylinder"]), data=st.data(), rpy=rpys, center=points(-2.0, 2.0))
def test_sdf_along_the_outward_normal_is_exactly_the_offset(kind, data, rpy, center):
    size, q, n = data.draw(surface_points(kind))
    offset = data.draw(floats(0.0, 2.0))
    scene = SceneGeometry.from_world(empty_with(world_primitive(kind, size, center, rpy)))
    rot = rpy_to_matrix(rpy)
    p = rot @ (q + offset * n) + center  # a convex solid's nearest point to q + offset n is q
    assert float(scene.obstacle_sdf(torch.as_tensor(p))) == pytest.approx(offset, abs=1e-9)


@PROPERTY
@given(radius=sizes, d=directions, rho=floats(0.0, 3.0), center=points(-2.0, 2.0))
def test_sphere_sdf_is_distance_to_center_minus_radius(radius, d, rho, center):
    scene = SceneGeometry.from_world(empty_with(Sphere(tuple(center), radius)))
    assert float(scene.obstacle_sdf(torch.as_tensor(center + rho * d))) == pytest.approx(
        rho - radius, abs=1e-9
    )


@pytest.mark.parametrize(
    ("prim", "expected"),
    [
        (Box((1.0, -1.0, 2.0), (0.3, 0.5, 0.7), (0.4, -0.2, 1.1)), -0.3),
        (Cylinder((1.0, -1.0, 2.0), 0.4, 0.9, (1.0, 0.5, -0.3)), -0.4),
        (Cylinder((1.0, -1.0, 2.0), 0.8, 0.25, (1.0, 0.5, -0.3)), -0.25),
        (Sphere((1.0, -1.0, 2.0), 0.6), -0.6),
    ],
)
def test_sdf_at_a_primitive_center_is_minus_its_inradius(prim, expected):
    scene = SceneGeometry.from_world(empty_with(prim))
    assert float(scene.sdf(torch.tensor([1.0, -1.0, 2.0], dtype=torch.float64))) == pytest.approx(expected)


def test_wall_sdf_and_sdf_exclude_the_floor():
    scene = scene_of("empty")
    p = torch.tensor(
        [[0.0, 0.0, -1.0], [0.0, 0.0, -1.29], [4.0, -1.0, 2.0], [-1.5, -4.5, -0.5]], dtype=torch.float64
    )
    expected = torch.tensor([4.9, 4.9, 0.9, 0.4], dtype=torch.float64)
    torch.testing.assert_close(scene.wall_sdf(p), expected)
    torch.testing.assert_close(scene.sdf(p), expected)  # no obstacles: the walls alone


def test_sdf_is_the_minimum_of_obstacle_and_wall_distance():
    scene = scene_of("pool4")  # cylinders r = 0.6 at (+-2, +-2) (SPEC §2)
    p = torch.tensor([[2.0, 0.0, 1.0], [4.5, 2.0, 1.0], [0.0, 0.0, 1.0]], dtype=torch.float64)
    torch.testing.assert_close(
        scene.sdf(p), torch.tensor([1.4, 0.4, math.sqrt(8.0) - 0.6], dtype=torch.float64)
    )


# ---------------------------------------------------------------------- rotated primitives in a scene
@PROPERTY
@given(
    prim=primitives(), rpy=rpys, center=points(-3.0, 3.0), o_raw=points(-1.0, 1.0), target=points(-1.0, 1.0)
)
def test_nearest_on_a_rotated_primitive_matches_the_local_intersection_of_the_hand_transformed_ray(
    prim, rpy, center, o_raw, target
):
    kind, size = prim
    center = center * np.array([1.0, 1.0, 0.5]) + np.array([0.0, 0.0, 2.0])  # z in [0.5, 3.5]
    # The primitive (within sqrt 3 of its center) stays clear of walls, floor and wall top; the segment
    # from the origin to it lies in the convex arena, so no arena surface comes first.
    o = o_raw * np.array([4.6, 4.6, 3.0]) + np.array([0.0, 0.0, 1.8])
    rot = np.eye(3) if kind == "sphere" else rpy_to_matrix(rpy)
    aim = center + rot @ (target * extent(kind, size)) - o
    assume(np.linalg.norm(aim) > 1e-3)
    d = unit(aim)
    # Exactly vertical or axis-aligned rays hit a separate arena bug, pinned by
    # test_axis_aligned_rays_leave_the_arena_through_a_wall_or_the_sky; keep this test about rotations.
    assume(np.all(np.abs(d[:2]) > 1e-9))
    lo, ld = rot.T @ (o - center), rot.T @ d
    assume(np_sdf(kind, size, lo) > 1e-3)
    # Clear hit or clear miss: a ray grazing an edge or corner may go either way under rounding.
    assume(abs(min_along_ray(lambda p: np_sdf(kind, size, p), lo, ld, 12.0)) > 1e-3)
    t_local, n_local = local_ray(kind, lo, ld, size)
    scene = SceneGeometry.from_world(empty_with(world_primitive(kind, size, center, rpy)))
    t, surface = scene.nearest(v3(o), v3(d))
    if t_local < BIG:
        assert float(t) == pytest.approx(t_local, abs=F32_CONSTANT_TOL)
        assert float(surface) == 0.0
        assume(not on_an_edge(kind, size, lo + t_local * ld))  # where two faces meet, either normal is fair
        normal, _ = scene.surface_frame(v3(o), v3(d), t, surface)
        np.testing.assert_allclose(np3(normal), rot @ n_local, atol=1e-6)
    else:
        assert float(surface) != 0.0


# ---------------------------------------------------------------------- whole worlds vs a naive loop
def naive_local_candidates(kind: str, size, o: np.ndarray, d: np.ndarray) -> np.ndarray:
    """(R,) smallest t > EPS_T where local rays (R, 3) cross the solid's surface (inf if none)."""
    cands = []
    with np.errstate(divide="ignore", invalid="ignore"):
        if kind == "box":
            h = np.asarray(size)
            for axis in range(3):
                others = [k for k in range(3) if k != axis]
                for sign in (-1.0, 1.0):
                    t = (sign * h[axis] - o[:, axis]) / d[:, axis]
                    p = o + t[:, None] * d
                    ok = np.all(np.abs(p[:, others]) <= h[others], axis=1)
                    cands.append(np.where(ok, t, np.inf))
        elif kind == "cylinder":
            r, h = size[0], size[1]
            a = d[:, 0] ** 2 + d[:, 1] ** 2
            b = o[:, 0] * d[:, 0] + o[:, 1] * d[:, 1]
            c = o[:, 0] ** 2 + o[:, 1] ** 2 - r * r
            disc = b * b - a * c
            for root in (-1.0, 1.0):
                t = (-b + root * np.sqrt(disc)) / a
                ok = (disc >= 0) & (np.abs(o[:, 2] + t * d[:, 2]) <= h)
                cands.append(np.where(ok, t, np.inf))
            for sign in (-1.0, 1.0):
                t = (sign * h - o[:, 2]) / d[:, 2]
                p = o + t[:, None] * d
                cands.append(np.where(p[:, 0] ** 2 + p[:, 1] ** 2 <= r * r, t, np.inf))
        else:
            r = size[0]
            b = np.sum(o * d, axis=1)
            disc = b * b - (np.sum(o * o, axis=1) - r * r)
            for root in (-1.0, 1.0):
                cands.append(np.where(disc >= 0, -b + root * np.sqrt(disc), np.inf))
    t = np.stack(cands)
    t = np.where(np.isfinite(t) & (t > EPS_T), t, np.inf)
    return t.min(axis=0)


def naive_nearest(world, o: np.ndarray, d: np.ndarray) -> np.ndarray:
    """(K, R) distance to every surface: the obstacles in order, then the walls, then the floor."""
    rows = []
    for prim in world.obstacles:
        kind = {Box: "box", Cylinder: "cylinder", Sphere: "sphere"}[type(prim)]
        size = {
            "box": lambda p: tuple(p.half_extents),
            "cylinder": lambda p: (p.radius, p.half_length, 0.0),
            "sphere": lambda p: (p.radius, 0.0, 0.0),
        }[kind](prim)
        rot = np.eye(3) if kind == "sphere" else rpy_to_matrix(prim.rpy)
        rows.append(naive_local_candidates(kind, size, (o - np.asarray(prim.center)) @ rot, d @ rot))
    hw, top = world.arena.half_width_m, world.arena.wall_top_z_m
    walls = []
    with np.errstate(divide="ignore", invalid="ignore"):
        for axis in (0, 1):
            for sign in (-1.0, 1.0):
                t = (sign * hw - o[:, axis]) / d[:, axis]
                p = o + t[:, None] * d
                ok = (t > 0) & (np.abs(p[:, 1 - axis]) <= hw) & (p[:, 2] <= top)
                walls.append(np.where(ok, t, np.inf))
        t_floor = (world.arena.floor_z_m - o[:, 2]) / d[:, 2]
        p = o + t_floor[:, None] * d
        ok = (t_floor > 0) & (np.abs(p[:, 0]) <= hw) & (np.abs(p[:, 1]) <= hw)
    rows.append(np.min(walls, axis=0))
    rows.append(np.where(ok, t_floor, np.inf))
    return np.stack(rows)


CUSTOM_OBSTACLES = (
    Sphere((1.0, 1.0, -0.6), 0.5),
    Box((-2.0, 1.5, 1.0), (0.8, 0.3, 0.5), (0.3, -0.7, 2.2)),
    Cylinder((2.5, -2.0, 2.0), 0.4, 1.5, (1.2, 0.4, -0.5)),
    Sphere((-3.0, -3.0, 4.0), 0.9),
    Box((0.0, -3.5, -0.9), (1.5, 0.4, 0.6)),
)


def random_rays(world, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Origins inside the arena and outside every obstacle, with random unit directions."""
    rng = np.random.default_rng(seed)
    o = rng.uniform([-4.8, -4.8, -1.25], [4.8, 4.8, 5.3], size=(4 * n, 3))
    clear = np.ones(len(o), dtype=bool)
    for prim in world.obstacles:
        kind = {Box: "box", Cylinder: "cylinder", Sphere: "sphere"}[type(prim)]
        size = (
            tuple(prim.half_extents)
            if kind == "box"
            else (prim.radius, getattr(prim, "half_length", 0.0), 0.0)
        )
        rot = np.eye(3) if kind == "sphere" else rpy_to_matrix(prim.rpy)
        clear &= np_sdf(kind, size, (o - np.asarray(prim.center)) @ rot) > 1e-3
    o = o[clear][:n]
    return o, unit(rng.normal(size=o.shape))


WORLDS = [*list_worlds(), "custom"]


@pytest.mark.parametrize("name", WORLDS)
def test_nearest_equals_a_naive_per_surface_minimum(name):
    world = empty_with(*CUSTOM_OBSTACLES) if name == "custom" else load_world(name)
    scene = SceneGeometry.from_world(world)
    o, d = random_rays(world, 3000, seed=WORLDS.index(name))
    t, surface = scene.nearest(v3(o), v3(d))
    # Precomputed local origins (the camera's fast path) change nothing.
    t_pre, surface_pre = scene.nearest(v3(o), v3(d), scene.local_origins(v3(o)))
    assert torch.equal(t_pre, t) and torch.equal(surface_pre, surface)
    t, surface = t.numpy(), surface.numpy()
    cand = naive_nearest(world, o, d)  # (P + 2, R)
    t_ref = cand.min(axis=0)
    is_sky = ~np.isfinite(t_ref)
    np.testing.assert_array_equal(surface[is_sky], SKY)
    assert np.all(t[is_sky] == BIG)
    np.testing.assert_allclose(t[~is_sky], t_ref[~is_sky], rtol=1e-5, atol=F32_CONSTANT_TOL)
    # The id is the nearest surface's; near-ties (within 1e-7 m) may go either way.
    ids = np.arange(len(cand))[:, None]
    P = len(world.obstacles)
    assert P + WALL == len(cand) - 2 and P + FLOOR == len(cand) - 1
    winner_ok = np.any((ids == surface[None, :]) & (cand <= t_ref[None, :] + 1e-7), axis=0)
    assert np.all(winner_ok[~is_sky])


@pytest.mark.parametrize("name", WORLDS)
def test_surface_frame_normals_are_unit_and_face_the_ray_and_vanish_for_sky(name):
    world = empty_with(*CUSTOM_OBSTACLES) if name == "custom" else load_world(name)
    scene = SceneGeometry.from_world(world)
    o, d = random_rays(world, 3000, seed=100 + WORLDS.index(name))
    hit = scene.cast_aos(torch.as_tensor(o), torch.as_tensor(d))
    n, sky = np3(hit.normal), hit.surface.numpy() == SKY
    assert sky.any() and (~sky).any()
    np.testing.assert_array_equal(n[sky], 0.0)
    np.testing.assert_allclose(np.linalg.norm(n[~sky], axis=1), 1.0, atol=1e-9)
    assert np.all(np.sum(n[~sky] * d[~sky], axis=1) < 0.0)
    # Hit points lie on the surface found: walls at |x| or |y| = 4.9, the floor at z = -1.3.
    p = o + hit.t.numpy()[:, None] * d
    P = len(world.obstacles)
    on_wall, on_floor = hit.surface.numpy() == P + WALL, hit.surface.numpy() == P + FLOOR
    np.testing.assert_allclose(np.max(np.abs(p[on_wall, :2]), axis=1), HALF_WIDTH_M, atol=F32_CONSTANT_TOL)
    np.testing.assert_allclose(p[on_floor, 2], FLOOR_Z_M, atol=F32_CONSTANT_TOL)


# ---------------------------------------------------------------------- the arena, case by case
def _nearest_one(name: str, o, d) -> tuple[float, float]:
    t, s = scene_of(name).nearest(
        v3(np.asarray(o, dtype=np.float64)), v3(unit(np.asarray(d, dtype=np.float64)))
    )
    return float(t), float(s)


def test_level_ray_meets_the_inner_wall_face():
    t, s = _nearest_one("empty", (0.0, 0.0, 1.0), (0.6, 0.8, 0.0))
    assert (t, s) == (pytest.approx(HALF_WIDTH_M / 0.8), 0.0 + WALL)


def test_downward_ray_meets_the_floor_top():
    d = unit(np.array([0.1, -0.2, -1.0]))
    t, s = _nearest_one("empty", (0.5, 0.5, 1.0), d)
    assert (t, s) == (pytest.approx(2.3 / -d[2]), 0.0 + FLOOR)


def test_ray_rising_over_the_wall_top_sees_the_sky_and_just_below_it_the_wall():
    # From (0, 0, 1) towards +x: the wall at x = 4.9 is reached at z = 1 + 4.9 * slope.
    over = (1.0, 0.3, (WALL_TOP_Z_M - 1.0) / HALF_WIDTH_M + 0.01)
    under = (1.0, 0.3, (WALL_TOP_Z_M - 1.0) / HALF_WIDTH_M - 0.01)
    assert _nearest_one("empty", (0.0, 0.0, 1.0), over) == (BIG, SKY)
    t, s = _nearest_one("empty", (0.0, 0.0, 1.0), under)
    assert s == WALL and t == pytest.approx(HALF_WIDTH_M * np.linalg.norm(under))


def test_surface_ids_number_obstacles_then_wall_then_floor():
    # pool4: four cylinders (P = 4); one ray into the (2, 2) pillar, one to the wall, one to the floor.
    world = load_world("pool4")
    P = len(world.obstacles)
    pillar = next(i for i, ob in enumerate(world.obstacles) if np.allclose(ob.center[:2], (2.0, 2.0)))
    assert _nearest_one("pool4", (0.0, 0.0, 1.0), (1.0, 1.0, 0.01)) == (
        pytest.approx(math.sqrt(8) - 0.6, abs=1e-2),
        pillar,
    )
    assert _nearest_one("pool4", (0.0, 0.0, 1.0), (1.0, 0.1, 0.01))[1] == P + WALL
    assert _nearest_one("pool4", (0.0, 0.0, 1.0), (0.1, 0.1, -1.0))[1] == P + FLOOR


def test_axis_aligned_rays_leave_the_arena_through_a_wall_or_the_sky():
    # Directions with an exactly zero (or tiny negative) horizontal component are common: the centre
    # column of an odd-width image at yaw 0, a straight-up ray. They must not differ from their
    # slightly tilted neighbours.
    d = np.array(
        [
            [1.0, 0.0, 0.0],
            [-1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, -1.0, 0.0],
            [1.0, -1e-13, 0.0],
            [0.0, 0.0, 1.0],
        ]
    )
    t, s = scene_of("empty").nearest(v3(np.array([0.0, 0.0, 1.0])), v3(d))
    np.testing.assert_allclose(t.numpy(), [4.9, 4.9, 4.9, 4.9, 4.9, BIG])
    np.testing.assert_array_equal(s.numpy(), [WALL, WALL, WALL, WALL, WALL, SKY])
    # And an obstacle straight ahead on such a ray is seen.
    scene = SceneGeometry.from_world(empty_with(Box((2.0, 0.0, 1.0), (0.5, 0.5, 0.5))))
    t, s = scene.nearest(v3(np.array([0.0, 0.0, 1.0])), v3(np.array([1.0, 0.0, 0.0])))
    assert (float(t), float(s)) == (pytest.approx(1.5), 0.0)


# ---------------------------------------------------------------------- half-space culling
@settings(max_examples=40, deadline=None)
@given(prim=primitives(), rpy=rpys, center=points(-2.0, 2.0))
@example(prim=("cylinder", (1.0, 1.0, 0.0)), rpy=(0.0, 5e-9, 0.0), center=np.zeros(3))  # 1 - cos^2 = 0
def test_z_range_is_the_lowest_and_highest_point_of_the_surface(prim, rpy, center):
    kind, size = prim
    spacing = 0.01
    scene = SceneGeometry.from_world(empty_with(world_primitive(kind, size, center, rpy)))
    rot = np.eye(3) if kind == "sphere" else rpy_to_matrix(rpy)
    z = (surface_samples(kind, size, spacing) @ rot.T + center)[:, 2]
    lo, hi = scene.primitives[0].z_range
    # The samples lie on the surface and come within a spacing of its extreme points.
    assert lo <= z.min() + 1e-9 and hi >= z.max() - 1e-9
    assert lo >= z.min() - spacing and hi <= z.max() + spacing


@pytest.mark.parametrize("name", ["pool4", "maze"])
@pytest.mark.parametrize("side", [1, -1])
def test_rays_leaving_the_surface_hit_the_same_thing_against_only_the_primitives_on_their_side(name, side):
    # The surface optics trace the rays that leave z = 0 against the primitives reaching their side.
    scene = scene_of(name)
    kept = scene.in_half_space(side)
    assert 0 < len(kept) <= scene.num_obstacles
    g = np.random.default_rng(5 if side > 0 else 6)
    n = 4000
    o = np.zeros((n, 3))
    o[:, :2] = g.uniform(-4.8, 4.8, (n, 2))
    o = o[scene.obstacle_sdf(torch.as_tensor(o)).numpy() > 1e-3]  # on the surface, outside the obstacles
    d = unit(g.normal(size=(len(o), 3)))
    d[:, 2] = side * np.abs(d[:, 2])
    full = scene.nearest(v3(o), v3(d))
    culled = scene.nearest(v3(o), v3(d), half_space=side)
    assert torch.equal(full[0], culled[0]) and torch.equal(full[1], culled[1])
    hits = full[1] >= 0
    assert hits.float().mean() > 0.5
    normal, local = scene.surface_frame(v3(o), v3(d), full[0], full[1])
    normal_c, local_c = scene.surface_frame(v3(o), v3(d), full[0], full[1], half_space=side)
    assert all(torch.equal(a, b) for a, b in zip((*normal, *local), (*normal_c, *local_c)))


def test_maze_beams_are_culled_below_the_surface():
    scene = scene_of("maze")
    below = scene.in_half_space(-1)
    assert len(below) == 8  # the seven upright boxes and the pole reach the floor; the beams do not
    assert set(scene.in_half_space(1)) == set(range(scene.num_obstacles))
    with pytest.raises(ValueError, match="half_space"):
        scene.in_half_space(0)
