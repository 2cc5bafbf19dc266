"""Exact, batched ray intersection and signed distance for the world's primitives.

A world is packed once into :class:`SceneGeometry`. Its primitives are few (a dozen or so) and static,
so each query loops over them in Python with their parameters as Python constants, and every step
is an elementwise tensor operation over all rays (or points) at once. Under ``torch.compile`` the
whole loop fuses into one vectorized kernel with the scene baked in; in eager mode it is plain,
readable PyTorch. The same code runs on CPU and CUDA.

Conventions: ENU world frame, z up. A primitive's local frame is ``world = R @ local + center``;
cylinders have their axis along local z. Vectors are passed as ``(x, y, z)`` tuples of tensors of
one broadcast shape ``(...)`` inside this module, to keep every operation elementwise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from cuprl.errors import ConfigError

# Surface ids beyond the obstacles' own indices (0..P-1) are P + WALL and P + FLOOR; misses are SKY.
SKY = -1
WALL = 0
FLOOR = 1

EPS_T = 1e-4  # m: hits closer than this along the ray are ignored (self-intersection guard)
# m: a primitive counts as reaching a half-space z >= 0 or z <= 0 if it comes this close to it, so that
# rounding at the water surface never culls a primitive a ray can touch there.
HALF_SPACE_SLACK_M = 1e-3
BIG = 1e6  # m: stands for "no hit"; finite so that sums and products stay NaN-free

V3 = tuple[Tensor, Tensor, Tensor]


def _safe_inv(x: Tensor) -> Tensor:
    return 1.0 / torch.where(x.abs() < 1e-12, torch.full_like(x, 1e-12), x)


@dataclass(frozen=True)
class Primitive:
    """One static obstacle, with Python-float parameters.

    Attributes:
        kind: "box" | "cylinder" | "sphere".
        index: position in the world's obstacle list.
        center: m, world.
        rot: local->world rotation, row-major 3x3; None for the identity.
        size: box half extents; cylinder (radius, half_length, 0); sphere (radius, 0, 0). m.
    """

    kind: str
    index: int
    center: tuple[float, float, float]
    rot: tuple[tuple[float, float, float], ...] | None
    size: tuple[float, float, float]

    def point_to_local(self, p: V3) -> V3:
        rel = (p[0] - self.center[0], p[1] - self.center[1], p[2] - self.center[2])
        return self.dir_to_local(rel)

    def dir_to_local(self, d: V3) -> V3:
        if self.rot is None:
            return d
        r = self.rot  # local_l = sum_j R[j][l] * d_j
        return tuple(_dot3(d, (r[0][col], r[1][col], r[2][col])) for col in range(3))  # type: ignore[return-value]

    def dir_to_world(self, d: V3) -> V3:
        if self.rot is None:
            return d
        return tuple(_dot3(d, row) for row in self.rot)  # type: ignore[return-value]

    @property
    def z_range(self) -> tuple[float, float]:
        """(lowest, highest) world z of the primitive, m (exact for its shape and orientation)."""
        axis = (0.0, 0.0, 1.0) if self.rot is None else self.rot[2]  # world z in local axes
        if self.kind == "box":
            half = sum(abs(a) * h for a, h in zip(axis, self.size))
        elif self.kind == "cylinder":
            radius, half_length = self.size[0], self.size[1]
            # sin of the axis's tilt from the unit vector's other two components: 1 - cos^2 loses a
            # tilt of 1e-8 rad entirely.
            half = abs(axis[2]) * half_length + radius * math.hypot(axis[0], axis[1])
        else:
            half = self.size[0]
        return self.center[2] - half, self.center[2] + half


def _dot3(v: V3, coeffs: tuple[float, float, float]) -> Tensor:
    """sum_j coeffs[j] * v[j], skipping exact zeros (most scenes are axis-aligned)."""
    terms = [v[j] * c for j, c in enumerate(coeffs) if c != 0.0]
    if not terms:
        return torch.zeros_like(v[0])
    out = terms[0]
    for term in terms[1:]:
        out = out + term
    return out


# ---------------------------------------------------------------------- primitives in their own frame
def ray_box(
    o: V3, d: V3, half: tuple[float, float, float], t_min: Tensor | float = EPS_T, normal: bool = True
) -> tuple[Tensor, V3 | None]:
    """Entry of local rays into an axis-aligned box centred at the origin (slab test).

    Uses plain IEEE reciprocals: an axis-parallel ray gets +-inf slab distances, and the NaN of a ray
    lying exactly in a slab plane fails the hit test, so no guard is needed (and none is paid for).

    Args:
        t_min: (...) or scalar m; entries at or before it are ignored. A ray that starts part-way along
            a line (a reflection traced from a mirrored origin) passes where it really starts.
        normal: False: skip the normal (None), for callers that need the distance only.

    Returns:
        (t, normal): t (...) m to the entry point, ``BIG`` on a miss or from inside; the local unit
        normal of the entry face.
    """
    t_near, t_far, per_axis = None, None, []
    for o_i, d_i, h in zip(o, d, half):
        inv = 1.0 / d_i
        t1 = (-h - o_i) * inv
        t2 = (h - o_i) * inv
        lo, hi = torch.minimum(t1, t2), torch.maximum(t1, t2)
        per_axis.append(lo)
        t_near = lo if t_near is None else torch.maximum(t_near, lo)
        t_far = hi if t_far is None else torch.minimum(t_far, hi)
    hit = (t_near <= t_far) & (t_near > t_min)
    t = torch.where(hit, t_near, BIG)
    if not normal:
        return t, None
    # The entry face is the axis whose slab was entered last; its normal opposes the ray. Through an
    # edge or corner several slabs tie: the first of them is taken, so the normal stays unit length.
    faces, taken = [], None
    for lo, d_i in zip(per_axis, d):
        this = lo == t_near if taken is None else (lo == t_near) & ~taken
        faces.append(torch.where(this, -torch.sign(d_i), 0.0))
        taken = this if taken is None else taken | this
    return t, tuple(faces)  # type: ignore[return-value]


def ray_cylinder(
    o: V3, d: V3, radius: float, half_length: float, t_min: Tensor | float = EPS_T, normal: bool = True
) -> tuple[Tensor, V3 | None]:
    """Entry of local rays into a finite cylinder (axis local z, centred at the origin): (t, normal).

    ``t_min`` and ``normal`` as in :func:`ray_box`.
    """
    ox, oy, oz = o
    dx, dy, dz = d
    a = dx * dx + dy * dy
    b = ox * dx + oy * dy
    c = ox * ox + oy * oy - radius * radius
    disc = b * b - a * c
    t_side = (-b - torch.sqrt(disc.clamp_min(0.0))) / a
    # The side and cap tests meet at the rim; a relative slack of 1e-6 there keeps a ray aimed exactly
    # at the rim from failing both by one rounding.
    rim_h, rim_r2 = half_length * (1.0 + 1e-6), radius * radius * (1.0 + 2e-6)
    side_ok = (disc >= 0) & (a > 1e-12) & (t_side > t_min) & ((oz + t_side * dz).abs() <= rim_h)
    # The cap a ray can enter through faces its origin: -h for upward rays, +h for downward ones.
    cap_z = torch.where(dz > 0, -half_length, half_length)
    t_cap = (cap_z - oz) / dz
    cx = ox + t_cap * dx
    cy = oy + t_cap * dy
    cap_ok = (t_cap > t_min) & (cx * cx + cy * cy <= rim_r2) & (dz.abs() > 1e-12)
    big = torch.full_like(t_side, BIG)
    t_side = torch.where(side_ok, t_side, big)
    t_cap = torch.where(cap_ok, t_cap, big)
    t = torch.minimum(t_side, t_cap)
    if not normal:
        return t, None
    on_side = t_side <= t_cap
    inv_r = 1.0 / radius
    zero = torch.zeros_like(t)
    return t, (
        torch.where(on_side, (ox + t * dx) * inv_r, zero),
        torch.where(on_side, (oy + t * dy) * inv_r, zero),
        torch.where(on_side, zero, -torch.sign(dz)),
    )


def ray_sphere(o: V3, d: V3, radius: float, t_min: Tensor | float = EPS_T) -> tuple[Tensor, V3]:
    """Entry of local rays into a sphere centred at the origin: (t, normal); ``t_min`` as in ray_box."""
    b = o[0] * d[0] + o[1] * d[1] + o[2] * d[2]
    c = o[0] * o[0] + o[1] * o[1] + o[2] * o[2] - radius * radius
    disc = b * b - c
    t = -b - torch.sqrt(disc.clamp_min(0.0))
    hit = (disc >= 0) & (t > t_min)
    t = torch.where(hit, t, torch.full_like(t, BIG))
    inv_r = 1.0 / radius
    normal = tuple((o_i + t * d_i) * inv_r for o_i, d_i in zip(o, d))
    return t, normal  # type: ignore[return-value]


def sdf_box(p: V3, half: tuple[float, float, float]) -> Tensor:
    """Exact signed distance from local points to a box with half extents ``half``."""
    q = [p_i.abs() - h for p_i, h in zip(p, half)]
    outside = torch.sqrt(sum(q_i.clamp_min(0.0) ** 2 for q_i in q))
    inside = torch.maximum(torch.maximum(q[0], q[1]), q[2]).clamp_max(0.0)
    return outside + inside


def sdf_cylinder(p: V3, radius: float, half_length: float) -> Tensor:
    """Exact signed distance from local points to a finite cylinder (axis local z)."""
    radial = torch.sqrt(p[0] * p[0] + p[1] * p[1]) - radius
    axial = p[2].abs() - half_length
    outside = torch.sqrt(radial.clamp_min(0.0) ** 2 + axial.clamp_min(0.0) ** 2)
    inside = torch.maximum(radial, axial).clamp_max(0.0)
    return outside + inside


def sdf_sphere(p: V3, radius: float) -> Tensor:
    """Exact signed distance from local points to a sphere."""
    return torch.sqrt(p[0] * p[0] + p[1] * p[1] + p[2] * p[2]) - radius


def ray_aabb(o: Tensor, d: Tensor, center: Tensor, half: float) -> Tensor:
    """Entry distance (...) of world rays (..., 3) into axis-aligned cubes at ``center`` (..., 3)."""
    rel = o - center
    t, _ = ray_box(rel.unbind(-1), d.unbind(-1), (half, half, half), normal=False)
    return t


# ---------------------------------------------------------------------- the scene
@dataclass(frozen=True)
class Hit:
    """The nearest surface along each ray, as structure-of-arrays (one tensor per component).

    Attributes:
        t: (...) m along the ray; ``BIG`` for sky.
        surface: (...) float32 surface id, an exact small integer: the obstacles 0..P-1, then
            ``P + WALL`` and ``P + FLOOR``; ``SKY`` for a miss. (Float, so that fused kernels keep one
            vector width.)
        normal: 3 x (...) unit world normal facing the ray (zeros for sky).
        local: 3 x (...) hit point in the surface's own frame (world frame for the arena), for textures.
    """

    t: Tensor
    surface: Tensor
    normal: V3
    local: V3


class SceneGeometry:
    """A world's static geometry, ready for batched ray and distance queries.

    Args:
        primitives: the obstacles.
        half_width_m: inner faces of the arena walls at x, y = +-half_width_m.
        floor_z_m: top of the floor.
        wall_top_z_m: height of the walls (no ceiling; rays above the walls see the sky).
    """

    def __init__(
        self, primitives: tuple[Primitive, ...], half_width_m: float, floor_z_m: float, wall_top_z_m: float
    ) -> None:
        self.primitives = tuple(primitives)
        self.half_width_m = float(half_width_m)
        self.floor_z_m = float(floor_z_m)
        self.wall_top_z_m = float(wall_top_z_m)

    @property
    def num_obstacles(self) -> int:
        return len(self.primitives)

    @classmethod
    def from_world(cls, world) -> SceneGeometry:
        """Pack a :class:`cuprl.sim.world.World`'s obstacles and arena."""
        from cuprl.sim.world import Box, Cylinder, Sphere, rpy_to_matrix

        prims = []
        for i, prim in enumerate(world.obstacles):
            if isinstance(prim, Box):
                kind, size, rpy = "box", tuple(prim.half_extents), prim.rpy
            elif isinstance(prim, Cylinder):
                kind, size, rpy = "cylinder", (prim.radius, prim.half_length, 0.0), prim.rpy
            elif isinstance(prim, Sphere):
                kind, size, rpy = "sphere", (prim.radius, 0.0, 0.0), (0.0, 0.0, 0.0)
            else:
                raise ConfigError(f"unknown primitive {prim!r}")
            rot = None
            if any(a != 0.0 for a in rpy):
                m = np.asarray(rpy_to_matrix(rpy), dtype=np.float64)
                rot = tuple(tuple(float(x) for x in row) for row in m)
            center = tuple(float(c) for c in prim.center)
            prims.append(Primitive(kind, i, center, rot, tuple(float(s) for s in size)))  # type: ignore[arg-type]
        arena = world.arena
        return cls(tuple(prims), arena.half_width_m, arena.floor_z_m, arena.wall_top_z_m)

    # ------------------------------------------------------------------ signed distance
    def obstacle_sdf(self, p: Tensor) -> Tensor:
        """Signed distance (...) from world points (..., 3) to the nearest obstacle surface (inf if none),
        one primitive at a time (the simulator asks :class:`~cuprl.sim.prisms.UprightScene` instead
        where every obstacle is an upright prism)."""
        pw = p.unbind(-1)
        best = torch.full(p.shape[:-1], float("inf"), device=p.device, dtype=p.dtype)
        for prim in self.primitives:
            loc = prim.point_to_local(pw)
            if prim.kind == "box":
                dist = sdf_box(loc, prim.size)
            elif prim.kind == "cylinder":
                dist = sdf_cylinder(loc, prim.size[0], prim.size[1])
            else:
                dist = sdf_sphere(loc, prim.size[0])
            best = torch.minimum(best, dist)
        return best

    def wall_sdf(self, p: Tensor) -> Tensor:
        """Signed distance (...) from world points to the nearest arena wall's inner face (floor excluded)."""
        return self.half_width_m - torch.maximum(p[..., 0].abs(), p[..., 1].abs())

    def sdf(self, p: Tensor) -> Tensor:
        """Distance (...) to the nearest obstacle or wall surface. The floor is excluded: it is a z limit."""
        return torch.minimum(self.obstacle_sdf(p), self.wall_sdf(p))

    # ------------------------------------------------------------------ rays
    def local_origins(self, o: V3) -> Tensor:
        """Ray origins in every primitive's frame, stacked as (P, 3, ...).

        Camera rays of one env share an origin; transforming it once per env (instead of once per
        pixel inside the fused search kernel) is a large saving. Pass the result to :meth:`nearest`.
        """
        if not self.primitives:
            return torch.zeros((0, 3, *o[0].shape), device=o[0].device, dtype=o[0].dtype)
        return torch.stack([torch.stack(prim.point_to_local(o)) for prim in self.primitives])

    def in_half_space(self, half_space: int | None) -> tuple[int, ...]:
        """Indices of the primitives that reach into z >= 0 (``half_space`` +1) or z <= 0 (-1); all if None.

        A ray that stays on one side of the water surface can only hit these: the surface optics'
        secondary rays all start on the surface and move away from it.
        """
        if half_space is None:
            return tuple(range(self.num_obstacles))
        if half_space not in (1, -1):
            raise ConfigError(f"half_space must be +1 (z >= 0), -1 (z <= 0) or None, got {half_space!r}")
        slack = HALF_SPACE_SLACK_M
        return tuple(
            k
            for k, prim in enumerate(self.primitives)
            if (prim.z_range[1] > -slack if half_space > 0 else prim.z_range[0] < slack)
        )

    def nearest(
        self,
        o: V3,
        d: V3,
        local_origins: Tensor | None = None,
        t_min: Tensor | float = EPS_T,
        half_space: int | None = None,
    ) -> tuple[Tensor, Tensor]:
        """Distance and id of the nearest surface along world rays.

        Args:
            o: ray origins, 3 tensors (x, y, z) broadcastable to one shape (...), inside the arena.
            d: unit ray directions, 3 tensors broadcastable with ``o``.
            local_origins: ``local_origins(o)``, if already computed.
            t_min: (...) or scalar m: hits at or before it are ignored (see :func:`ray_box`). The arena
                is always left beyond it, since every ray starts inside.
            half_space: +1 or -1 if every ray (from ``t_min`` on) stays in z >= 0 or z <= 0: only the
                primitives reaching that side are tested (:meth:`in_half_space`). The caller vouches.

        Returns:
            (t, surface), each (...): see :class:`Hit`.
        """
        best_t, best_s = self.walls_and_floor(o, d)
        for k in self.in_half_space(half_space):
            prim = self.primitives[k]
            lo = prim.point_to_local(o) if local_origins is None else tuple(local_origins[k])
            ld = prim.dir_to_local(d)
            if prim.kind == "box":
                t, _ = ray_box(lo, ld, prim.size, t_min, normal=False)
            elif prim.kind == "cylinder":
                t, _ = ray_cylinder(lo, ld, prim.size[0], prim.size[1], t_min, normal=False)
            else:
                t, _ = ray_sphere(lo, ld, prim.size[0], t_min)
            closer = t < best_t
            best_t = torch.where(closer, t, best_t)
            best_s = torch.where(closer, float(prim.index), best_s)
        return best_t, best_s

    def surface_frame(
        self, o: V3, d: V3, t: Tensor, surface: Tensor, half_space: int | None = None
    ) -> tuple[V3, V3]:
        """Normal and texture-space point where each ray meets the surface :meth:`nearest` found.

        Recomputing these for the one winning surface is far cheaper than carrying them through the
        search over every primitive. ``half_space`` as given to :meth:`nearest`: only those primitives
        can be the surface.

        Returns:
            (normal, local): 3 x (...) unit world normals facing the ray (zeros for sky), and hit points
            in the surface's own frame (world frame for the arena).
        """
        P = self.num_obstacles
        point = tuple(o_i + t * d_i for o_i, d_i in zip(o, d))
        zeros = torch.zeros_like(t)
        # Arena: walls face inwards, the floor faces up.
        on_floor = surface == float(P + FLOOR)
        on_wall = surface == float(P + WALL)
        x_wall = point[0].abs() >= point[1].abs()
        normal = [
            torch.where(on_wall & x_wall, -torch.sign(point[0]), zeros),
            torch.where(on_wall & ~x_wall, -torch.sign(point[1]), zeros),
            torch.where(on_floor, 1.0, zeros),
        ]
        local = list(point)
        for k in self.in_half_space(half_space):
            prim = self.primitives[k]
            here = surface == float(prim.index)
            lp = prim.point_to_local(point)
            n_local = _surface_normal(prim, lp)
            for i, (n_w, l_i) in enumerate(zip(prim.dir_to_world(n_local), lp)):
                normal[i] = torch.where(here, n_w, normal[i])
                local[i] = torch.where(here, l_i, local[i])
        return tuple(normal), tuple(local)  # type: ignore[return-value]

    def cast(self, o: V3, d: V3) -> Hit:
        """:meth:`nearest` and :meth:`surface_frame` together, for rays given as 3-tuples of tensors."""
        t, surface = self.nearest(o, d)
        normal, local = self.surface_frame(o, d, t, surface)
        return Hit(t=t, surface=surface, normal=normal, local=local)

    def cast_aos(self, o: Tensor, d: Tensor) -> Hit:
        """:meth:`cast` for rays given as (..., 3) tensors."""
        return self.cast(o.unbind(-1), d.unbind(-1))

    def walls_and_floor(self, o: V3, d: V3) -> tuple[Tensor, Tensor]:
        """Where rays from inside the arena leave it: (t, surface id), each (...)."""
        hw = self.half_width_m
        P = self.num_obstacles
        ox, oy, oz = o
        dx, dy, dz = d
        # Slab exits: the larger of the two face distances per axis. A zero component gives +-inf for
        # the two faces (the origin is strictly inside), so the exit is +inf, whatever the zero's sign.
        tx = torch.maximum((hw - ox) / dx, (-hw - ox) / dx)
        ty = torch.maximum((hw - oy) / dy, (-hw - oy) / dy)
        t_wall = torch.minimum(tx, ty)
        # Above the wall top the ray flies out to the sky.
        t_wall = torch.where(oz + t_wall * dz <= self.wall_top_z_m, t_wall, BIG)
        t_floor = torch.where(dz < -1e-12, (self.floor_z_m - oz) * _safe_inv(dz), BIG)
        t = torch.minimum(t_wall, t_floor)
        surface = torch.where(t_floor < t_wall, float(P + FLOOR), float(P + WALL))
        return t, torch.where(t >= BIG, float(SKY), surface)


def _surface_normal(prim: Primitive, p: V3) -> V3:
    """Outward unit normal, in the primitive's frame, at local points ``p`` on its surface."""
    if prim.kind == "sphere":
        inv_r = 1.0 / prim.size[0]
        return (p[0] * inv_r, p[1] * inv_r, p[2] * inv_r)
    zeros = torch.zeros_like(p[0])
    if prim.kind == "cylinder":
        r, h = prim.size[0], prim.size[1]
        # On a cap when the axial coordinate is relatively closer to its limit than the radial one.
        radial = torch.sqrt(p[0] * p[0] + p[1] * p[1])
        cap = (p[2].abs() - h) * (1.0 / h) > (radial - r) * (1.0 / r)
        inv = 1.0 / radial.clamp_min(1e-9)
        return (
            torch.where(cap, zeros, p[0] * inv),
            torch.where(cap, zeros, p[1] * inv),
            torch.where(cap, torch.sign(p[2]), zeros),
        )
    # Box: the face whose normalised coordinate is largest.
    ax, ay, az = (p[i].abs() * (1.0 / prim.size[i]) for i in range(3))
    on_x = (ax >= ay) & (ax >= az)
    on_y = ~on_x & (ay >= az)
    on_z = ~on_x & ~on_y
    return (
        torch.where(on_x, torch.sign(p[0]), zeros),
        torch.where(on_y, torch.sign(p[1]), zeros),
        torch.where(on_z, torch.sign(p[2]), zeros),
    )
