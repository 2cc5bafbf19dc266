"""Upright prisms stacked per kind: the range sensor's fast path, and a batch whose envs fly worlds of
their own (issue 12).

An *upright prism* is a box turned about z only or a cylinder with a vertical axis: every obstacle of
``empty``, ``pool4``, ``pool4-test`` and of every random layout (:mod:`cuprl.sim.layouts`); the mazes'
horizontal and tilted beams are not. :class:`UprightPrisms` holds a scene's prisms with their
parameters stacked along a last axis, one stack per kind, so that a ray or distance query meets every
prism of a kind in one tensor operation instead of one primitive at a time
(:class:`~cuprl.sim.geometry.SceneGeometry` loops over its primitives). The ray and distance tests are
the primitives' own (:mod:`cuprl.sim.geometry`), so both paths agree to float rounding (tests).

The stacks are either shared by every env (shape (P,)) or one per env row (shape (N, 1, P), padded to
the row with the most prisms of a kind, the padding masked out). Shared, they answer the distance
queries of a batch that flies one world (:class:`UprightScene`). :class:`RowGeometry` is the geometry of
the second kind: N worlds in one arena, which lets each env of a camera-off batch fly a random layout
of its own (``env.layouts.per_env``) instead of all N sharing one. The renderer packs one world per
batch, so a batch with the camera on keeps one world.

The same code runs on CPU and CUDA and has no host synchronisation.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch
from torch import Tensor

from cuprl.errors import ConfigError
from cuprl.sim.geometry import BIG, V3, SceneGeometry, ray_box, ray_cylinder, sdf_box, sdf_cylinder

_IDENTITY = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
# Parameters of a padding entry: a finite, well-formed prism (no NaN in its tests), always masked out.
_PAD_CYL = (0.0, 0.0, 0.0, 1.0, 1.0)
_PAD_BOX = (0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 1.0, 1.0, 1.0)


def _columns(geometry: SceneGeometry) -> tuple[list[tuple[float, ...]], list[tuple[float, ...]]] | None:
    """The scene's cylinders as (cx, cy, cz, radius, half length) and its boxes as (cx, cy, cz, r00,
    r10, r01, r11, hx, hy, hz) (the upper-left 2x2 block of the local -> world rotation), or None when
    some obstacle is not an upright prism (a sphere, a tilt)."""
    cyl, box = [], []
    for prim in geometry.primitives:
        r = prim.rot if prim.rot is not None else _IDENTITY
        if prim.kind == "sphere" or r[2] != (0.0, 0.0, 1.0) or r[0][2] != 0.0 or r[1][2] != 0.0:
            return None
        if prim.kind == "cylinder":
            cyl.append((*prim.center, prim.size[0], prim.size[1]))
        else:
            box.append((*prim.center, r[0][0], r[1][0], r[0][1], r[1][1], *prim.size))
    return cyl, box


@dataclass(frozen=True)
class UprightPrisms:
    """A scene's upright prisms, their parameters stacked per kind (module docstring).

    Attributes:
        cyl: cylinders' centre x, y, z, radius and half length; each (C,), or (N, 1, C) per env row;
            None for no cylinder.
        box: boxes' centre x, y, z, the rotation block r00, r10, r01, r11 and half extents hx, hy, hz;
            each (B,) or (N, 1, B); None for no box.
        cyl_valid, box_valid: (N, 1, C) / (N, 1, B) bool, which entries of a row are its own prisms (the
            rest pads it); None where every entry is real.
    """

    cyl: tuple[Tensor, ...] | None
    box: tuple[Tensor, ...] | None
    cyl_valid: Tensor | None = None
    box_valid: Tensor | None = None

    @classmethod
    def of(cls, geometry: SceneGeometry, device: torch.device | str) -> UprightPrisms | None:
        """One scene's stacks, shared by every ray and point; None when some obstacle is not upright."""
        columns = _columns(geometry)
        if columns is None:
            return None

        def stack(rows):
            return (
                tuple(torch.tensor(col, dtype=torch.float32, device=device) for col in zip(*rows))
                if rows
                else None
            )

        return cls(stack(columns[0]), stack(columns[1]))

    @classmethod
    def of_rows(cls, geometries: Sequence[SceneGeometry], device: torch.device | str) -> UprightPrisms:
        """Stacks of shape (N, 1, P), row i holding the prisms of ``geometries[i]``.

        Raises:
            ConfigError: some scene has an obstacle that is not an upright prism.
        """
        rows = []
        for i, geometry in enumerate(geometries):
            columns = _columns(geometry)
            if columns is None:
                raise ConfigError(
                    f"row {i}'s world has an obstacle that is not an upright box or cylinder (a sphere or a "
                    "tilt): worlds of their own per env (env.layouts.per_env) take upright prisms only; "
                    "turn env.layouts.per_env off for this world"
                )
            rows.append(columns)

        def stack(kind: int, pad: tuple[float, ...]) -> tuple[tuple[Tensor, ...] | None, Tensor | None]:
            most = max(len(r[kind]) for r in rows)
            if most == 0:
                return None, None
            table = torch.tensor(
                [r[kind] + [pad] * (most - len(r[kind])) for r in rows], dtype=torch.float32, device=device
            )  # (N, P, params)
            valid = torch.tensor(
                [[j < len(r[kind]) for j in range(most)] for r in rows], dtype=torch.bool, device=device
            )
            return tuple(table[:, None, :, k] for k in range(len(pad))), valid[:, None, :]

        (cyl, cyl_valid), (box, box_valid) = stack(0, _PAD_CYL), stack(1, _PAD_BOX)
        return cls(cyl, box, cyl_valid, box_valid)

    def _box_local(self, wx: Tensor, wy: Tensor, wz: Tensor) -> V3:
        """World offsets from the boxes' centres in their frames: local = R^T w, R turning about z only."""
        _, _, _, r00, r10, r01, r11, _, _, _ = self.box  # type: ignore[misc]
        return r00 * wx + r10 * wy, r01 * wx + r11 * wy, wz

    def nearest(self, pos: Tensor, dx: Tensor, dy: Tensor, dz: Tensor, t_min: float) -> Tensor:
        """(N, rays) distance to the nearest prism (``BIG`` for none) along the directions (dx, dy, dz)
        (N, rays) from ``pos`` (N, 3). A prism turns about z only, so a direction's z is the same in
        its frame."""
        best = torch.full_like(dx, BIG)
        px, py, pz = (pos[:, i, None, None] for i in range(3))  # (N, 1, 1)
        dx, dy, dz = dx[..., None], dy[..., None], dz[..., None]  # (N, rays, 1): the last axis: prisms
        if self.cyl is not None:
            cx, cy, cz, radius, half_length = self.cyl  # upright: the local frame is the world's, shifted
            t, _ = ray_cylinder(
                (px - cx, py - cy, pz - cz), (dx, dy, dz), radius, half_length, t_min, normal=False
            )
            if self.cyl_valid is not None:
                t = torch.where(self.cyl_valid, t, BIG)
            best = torch.minimum(best, t.amin(-1))
        if self.box is not None:
            cx, cy, cz, r00, r10, r01, r11, hx, hy, hz = self.box
            local = self._box_local(px - cx, py - cy, pz - cz)
            direction = (r00 * dx + r10 * dy, r01 * dx + r11 * dy, dz)
            t, _ = ray_box(local, direction, (hx, hy, hz), t_min, normal=False)
            if self.box_valid is not None:
                t = torch.where(self.box_valid, t, BIG)
            best = torch.minimum(best, t.amin(-1))
        return best

    def sdf(self, p: Tensor) -> Tensor:
        """(N, M) signed distance from points ``p`` (N, M, 3) to the nearest prism (inf for none); with
        per-row stacks, row i's points meet row i's prisms only. Shared stacks take points of any shape
        (..., 3) and give (...)."""
        best = torch.full(p.shape[:-1], float("inf"), device=p.device, dtype=p.dtype)
        px, py, pz = (p[..., i, None] for i in range(3))  # (N, M, 1): the last axis: prisms
        if self.cyl is not None:
            cx, cy, cz, radius, half_length = self.cyl
            dist = sdf_cylinder((px - cx, py - cy, pz - cz), radius, half_length)  # type: ignore[arg-type]
            if self.cyl_valid is not None:
                dist = torch.where(self.cyl_valid, dist, float("inf"))
            best = torch.minimum(best, dist.amin(-1))
        if self.box is not None:
            cx, cy, cz, _, _, _, _, hx, hy, hz = self.box
            dist = sdf_box(self._box_local(px - cx, py - cy, pz - cz), (hx, hy, hz))  # type: ignore[arg-type]
            if self.box_valid is not None:
                dist = torch.where(self.box_valid, dist, float("inf"))
            best = torch.minimum(best, dist.amin(-1))
        return best


class UprightScene:
    """One world of upright prisms for the distance queries of a batch that shares it: :meth:`sdf`
    meets every obstacle of a kind in one tensor operation instead of
    :meth:`SceneGeometry.sdf <cuprl.sim.geometry.SceneGeometry.sdf>`'s loop over them, with the same
    distances to the bit (the same float32 arithmetic; tests). Make one with :func:`distance_geometry`.

    Args:
        scene: the world's geometry, every obstacle an upright prism.
        device: where the stacks live.
    """

    def __init__(self, scene: SceneGeometry, device: torch.device | str = "cpu") -> None:
        prisms = UprightPrisms.of(scene, device)
        if prisms is None:
            raise ConfigError("UprightScene: the world has an obstacle that is not an upright prism")
        self.scene, self.prisms = scene, prisms
        self.half_width_m, self.floor_z_m, self.wall_top_z_m = (
            scene.half_width_m,
            scene.floor_z_m,
            scene.wall_top_z_m,
        )

    def sdf(self, p: Tensor) -> Tensor:
        """:meth:`SceneGeometry.sdf <cuprl.sim.geometry.SceneGeometry.sdf>` (...) of float32 points
        (..., 3); other dtypes go to the scene's loop."""
        if p.dtype != torch.float32:
            return self.scene.sdf(p)
        return torch.minimum(self.prisms.sdf(p), self.scene.wall_sdf(p))


def distance_geometry(
    scene: SceneGeometry, device: torch.device | str = "cpu"
) -> UprightScene | SceneGeometry:
    """What answers a shared world's distance queries (``sdf``, ``half_width_m``): an
    :class:`UprightScene` where every obstacle is an upright prism (every shipped world but the mazes),
    else the scene itself."""
    return scene if _columns(scene) is None else UprightScene(scene, device)


class RowGeometry:
    """N worlds of upright prisms in one arena, world i for env row i (module docstring).

    It answers the queries the simulator and the range sensor make of a
    :class:`~cuprl.sim.geometry.SceneGeometry` without a camera: :meth:`sdf` (clearance, collisions,
    start and goal draws), :meth:`walls_and_floor` and the arena's extent; the range sensor casts its
    rays against :attr:`prisms`.

    Args:
        geometries: one scene per env row; all share the arena (half width, floor, wall top).
        device: where the stacks live.

    Raises:
        ConfigError: no scene, scenes of different arenas, or an obstacle that is not an upright prism.
    """

    def __init__(self, geometries: Sequence[SceneGeometry], device: torch.device | str = "cpu") -> None:
        if not geometries:
            raise ConfigError("RowGeometry needs one world per env row; got none")
        arenas = {(g.half_width_m, g.floor_z_m, g.wall_top_z_m) for g in geometries}
        if len(arenas) != 1:
            raise ConfigError(
                "RowGeometry: the rows' worlds must share one arena (half width, floor, wall top); got "
                f"{sorted(arenas)}"
            )
        half_width, floor, wall_top = arenas.pop()
        self._arena = SceneGeometry((), half_width, floor, wall_top)
        self.half_width_m, self.floor_z_m, self.wall_top_z_m = half_width, floor, wall_top
        self.num_rows = len(geometries)
        self.prisms = UprightPrisms.of_rows(geometries, device)

    def sdf(self, p: Tensor) -> Tensor:
        """Distance (N, ...) from points (N, ..., 3), row i's in world i, to the nearest obstacle or wall
        surface; the floor is excluded, as in :meth:`SceneGeometry.sdf`."""
        obstacles = self.prisms.sdf(p.reshape(p.shape[0], -1, 3)).reshape(p.shape[:-1])
        return torch.minimum(obstacles, self._arena.wall_sdf(p))

    def walls_and_floor(self, o: V3, d: V3) -> tuple[Tensor, Tensor]:
        """Where rays from inside the arena leave it: :meth:`SceneGeometry.walls_and_floor`."""
        return self._arena.walls_and_floor(o, d)


__all__ = ["RowGeometry", "UprightPrisms", "UprightScene", "distance_geometry"]
