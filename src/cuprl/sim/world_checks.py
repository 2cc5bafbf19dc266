"""Validation of world files: every field's value, and whether the vehicle can use the world at all.

Two layers, both raising a one-line :class:`~cuprl.errors.WorldFileError` that names the file, the
field path (``obstacles[3].radius``), what is wrong and the fix:

- :class:`FieldChecker` checks one value at a time while :mod:`cuprl.sim.world` assembles a world:
  types (booleans are not numbers), numbers finite in float32 (the simulator's dtype), sizes at least
  ``MIN_LENGTH_M``, table keys, and messages that echo a value cut short and on one line.
- :func:`check_world` refuses a world that parses but can never work (issue 14): a scenario start or
  goal inside an obstacle or within the collision radius of one or of a wall, a goal walled off from
  its start, obstacles so dense that the training sampler finds no start, an arena narrower or
  shallower than the task needs.

The task's numbers (collision radius, flight heights, the training sampler's clearance and candidate
count, the scenario start jitter) are a :class:`VehicleLimits`, their one home: ``TaskConfig``'s
defaults are read from it (:mod:`cuprl.sim.task` imports the world, so the limits live on this side).

Distances are exact signed distances to the world's boxes, cylinders and spheres in float64 numpy, so
loading stays torch-free (:mod:`cuprl.sim.geometry` computes the same distances in torch for the
simulator; ``tests/test_world_fuzz.py`` compares them). Two checks look at whole volumes on a lattice:

- **reachability**: a start and its goal must be joined by a path keeping the collision radius from
  every surface. The check is *sound for refusal*: a lattice node counts as possibly free when it is
  within half a cell diagonal of the collision radius, so every cell a collision-free path crosses has
  a possibly-free node, and a path moves between 26-neighbour cells. If the goal's cell is not
  26-connected to the start's through possibly-free nodes, no path exists. (A world it passes may still
  need a narrower gap than the vehicle fits through; ``tests/test_world.py`` checks the shipped worlds
  with a stricter lattice.)
- **training starts**: :func:`cuprl.sim.task.sample_positions` draws ``sample_candidates`` uniform
  candidates per start in the sampling volume and keeps the first at least ``clearance_m`` from every
  surface, else the clearest. A world is refused when the clear fraction ``f`` of either medium's volume
  is so small that all candidates miss it more often than not: ``(1 - f) ** sample_candidates > 0.5``.

Cost: each primitive is tested against the lattice nodes inside its bounding box (grown by the largest
distance that matters), so the checks cost ~O(primitives) for small primitives, not O(primitives x
nodes): ~0.2 s for 5000 primitives on the CI CPU.
"""

from __future__ import annotations

import difflib
import math
import re
import reprlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from cuprl.errors import WorldFileError

if TYPE_CHECKING:
    from cuprl.sim.world import Vec3, World

KINDS = ("box", "cylinder", "sphere")
"""The primitive kinds, in the order of :meth:`cuprl.sim.world.World.obstacle_arrays`' codes."""
FLOAT32_MAX = float(np.finfo(np.float32).max)
"""Largest finite float32, ~3.4e38: every number must be finite in the simulator's dtype."""
MIN_LENGTH_M = 1e-6
"""Smallest size (radius, half extent, ...) accepted, m (ours): a micrometre, far below what a camera
sees; smaller values make the renderer's reciprocals overflow in float32."""


# ---------------------------------------------------------------------------------------- field values
def one_line(text: str) -> str:
    """``text`` with line breaks and other control characters escaped (``\\n``): a message is one line."""
    return _CONTROL.sub(lambda m: repr(m[0])[1:-1], text)


_CONTROL = re.compile(r"[\x00-\x1f\x7f]")


class _ShortRepr(reprlib.Repr):
    """repr() cut short, for values echoed in messages (a 10 MB string or 20,000-digit int stays short)."""

    def __init__(self) -> None:
        super().__init__()
        self.maxstring = self.maxother = self.maxlong = 40
        self.maxlist = self.maxtuple = self.maxdict = self.maxset = 4
        self.maxlevel = 2

    def repr_int(self, x: int, level: int) -> str:
        if x.bit_length() > 128:  # repr() itself refuses ints of more than 4300 digits
            return f"<an integer of {x.bit_length()} bits>"
        return super().repr_int(x, level)


_SHORT_REPR = _ShortRepr()


def show(value: Any) -> str:
    """A short one-line repr of a value from a world file."""
    return one_line(_SHORT_REPR.repr(value))


def _field_key(key: str) -> str:
    """A table key as it appears in a field path: bare when it is a TOML bare key, else quoted."""
    return key if re.fullmatch(r"[A-Za-z0-9_-]{1,64}", key) else show(key)


@dataclass(frozen=True)
class FieldChecker:
    """Checks the values of one world file, each with its field path; errors name ``file``."""

    file: str

    def error(self, fieldpath: str, message: str) -> WorldFileError:
        text = f"{self.file}: {fieldpath}: {message}" if fieldpath else f"{self.file}: {message}"
        return WorldFileError(one_line(text))

    def named(self, value: Any, fieldpath: str, what: str) -> dict[str, Any]:
        """A table whose keys are names (materials, scenarios): string keys, any names."""
        if not isinstance(value, Mapping):
            raise self.error(
                fieldpath, f"expected a table of named {what}s, got {type_name(value)} {show(value)}"
            )
        for key in value:
            if not isinstance(key, str):
                raise self.error(fieldpath, f"{what} names must be strings, got {type_name(key)} {show(key)}")
        return dict(value)

    def table(self, value: Any, fieldpath: str, allowed: Sequence[str], required: Sequence[str] = ()) -> dict:
        if not isinstance(value, Mapping):
            raise self.error(fieldpath, f"expected a table, got {type_name(value)} {show(value)}")
        for key in value:
            if not isinstance(key, str):
                raise self.error(
                    fieldpath,
                    f"keys must be strings, got {type_name(key)} {show(key)}; "
                    f"valid keys: {', '.join(allowed)}",
                )
            if key not in allowed:
                hint = did_you_mean(key, allowed)
                raise self.error(
                    join_path(fieldpath, key), f"unknown key.{hint} Valid keys: {', '.join(allowed)}"
                )
        for key in required:
            if key not in value:
                raise self.error(join_path(fieldpath, key), "missing required field")
        return dict(value)

    def number(self, value: Any, fieldpath: str, positive: bool = False) -> float:
        # bool is an int subclass: `radius = true` must not load as 1.0.
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(fieldpath, f"expected a number, got {type_name(value)} {show(value)}")
        # Compare before float(): an int too large for a float raises OverflowError there. int/float
        # comparison is exact in Python.
        if isinstance(value, float) and math.isnan(value):
            raise self.error(fieldpath, f"must be finite, got {value}")
        if not abs(value) <= FLOAT32_MAX:
            raise self.error(
                fieldpath,
                f"must be finite in float32 (the simulator's dtype): |x| <= {FLOAT32_MAX:.8g}, "
                f"got {show(value)}",
            )
        x = float(value)
        if positive and not x >= MIN_LENGTH_M:
            raise self.error(
                fieldpath,
                f"must be > 0, got {x}" if x <= 0 else f"must be at least {MIN_LENGTH_M:g} m, got {x}",
            )
        return x

    def vec3(self, value: Any, fieldpath: str, positive: bool = False) -> Vec3:
        if isinstance(value, (str, bytes)) or not isinstance(value, Sequence):
            raise self.error(fieldpath, f"expected a list of 3 numbers, got {type_name(value)} {show(value)}")
        if len(value) != 3:
            raise self.error(fieldpath, f"expected 3 numbers, got {len(value)}: {show(list(value))}")
        x, y, z = (self.number(v, f"{fieldpath}[{i}]", positive) for i, v in enumerate(value))
        return (x, y, z)

    def string(self, value: Any, fieldpath: str) -> str:
        if not isinstance(value, str):
            raise self.error(fieldpath, f"expected a string, got {type_name(value)} {show(value)}")
        return value

    def color(self, value: Any, fieldpath: str) -> Vec3:
        rgb = self.vec3(value, fieldpath)
        if not all(0.0 <= c <= 1.0 for c in rgb):
            raise self.error(fieldpath, f"color components must be in [0, 1] (linear RGB), got {list(rgb)}")
        return rgb


def type_name(value: Any) -> str:
    return type(value).__name__


def did_you_mean(name: str, choices: Any) -> str:
    close = difflib.get_close_matches(name, list(choices), n=1)
    return f" Did you mean '{close[0]}'?" if close else ""


def join_path(fieldpath: str, key: str) -> str:
    return f"{fieldpath}.{_field_key(key)}" if fieldpath else _field_key(key)


# ---------------------------------------------------------------------------------------- the vehicle

REACH_CELL_M = 0.2
"""Target lattice spacing of the reachability check, m (ours): slack of half a diagonal, 0.17 m."""
START_CELL_M = 0.3
"""Target lattice spacing of the training-volume estimate, m (ours)."""
MAX_LATTICE_NODES = 400_000
"""Lattice size cap; a larger arena gets a coarser (still sound) lattice (ours)."""
MAX_SAMPLER_MISS = 0.5
"""Refuse a world whose training-start sampler misses every clear point more often than this (ours)."""
_PAIR_CHUNK = 1 << 18  # (node, primitive) pairs evaluated per numpy pass: ~20 MB of temporaries


@dataclass(frozen=True)
class VehicleLimits:
    """What the task asks of a world; the home of these numbers (``cuprl.sim.task.TaskConfig`` takes its
    defaults from here).

    Attributes:
        collision_radius_m: the vehicle collides closer than this to an obstacle or wall, m (paper).
        floor_limit_z_m, ceiling_limit_z_m: it collides below / above these heights, m (ref code).
        clearance_m: training starts and goals keep this far from every surface, m (SPEC §6).
        air_z_m, water_z_m: height ranges of training starts and goals in each medium, m (paper / SPEC §6).
        sample_candidates: candidates the training sampler draws per position (ours).
        start_jitter_m: scenario starts are jittered uniformly by up to this per axis, m (SPEC §9).
    """

    collision_radius_m: float = 0.62
    floor_limit_z_m: float = -1.1
    ceiling_limit_z_m: float = 4.8
    clearance_m: float = 1.0
    air_z_m: tuple[float, float] = (0.2, 3.9)
    water_z_m: tuple[float, float] = (-0.6, -0.2)
    sample_candidates: int = 64
    start_jitter_m: float = 0.1

    @classmethod
    def from_task(cls, task: Any) -> VehicleLimits:
        """The limits of a :class:`cuprl.sim.task.TaskConfig` (any object with its fields)."""
        return cls(
            collision_radius_m=float(task.collision_radius_m),
            floor_limit_z_m=float(task.floor_limit_z_m),
            ceiling_limit_z_m=float(task.ceiling_limit_z_m),
            clearance_m=float(task.clearance_m),
            air_z_m=(float(task.air_z_m[0]), float(task.air_z_m[1])),
            water_z_m=(float(task.water_z_m[0]), float(task.water_z_m[1])),
            sample_candidates=int(task.sample_candidates),
            start_jitter_m=float(task.start_jitter_m),
        )

    @property
    def start_margin_m(self) -> float:
        """Clearance a scenario start needs: the collision radius plus the jitter's worst case (3-D)."""
        return self.collision_radius_m + math.sqrt(3.0) * self.start_jitter_m


def check_world(world: World, limits: VehicleLimits | None = None) -> None:
    """Refuse a world the vehicle cannot start, fly or arrive in.

    Args:
        world: a parsed world (types and references already checked).
        limits: the task's limits; the default task's if None.

    Raises:
        WorldFileError: naming the file, the field, the clearance found and needed, and the fix.
    """
    lim = VehicleLimits() if limits is None else limits
    # Worlds are loaded again and again (every simulator, every test); a geometry that passed once
    # passes again. Only the geometry is the key: names, materials and the path do not matter here.
    key = (world.arena, world.obstacles, tuple(sorted(world.scenarios.items())), lim)
    if key in _PASSED:
        return
    _check_arena(world, lim)
    packed = _Packed.of(world)
    for name, sc in world.scenarios.items():
        _check_endpoint(world, packed, lim, f"scenarios.{name}.start", sc.start, lim.start_margin_m)
        _check_endpoint(world, packed, lim, f"scenarios.{name}.goal", sc.goal, lim.collision_radius_m)
    if world.scenarios and packed.count:  # without obstacles the free space is a box: connected
        _check_reachable(world, packed, lim)
    for medium, z_range in (("air", lim.air_z_m), ("water", lim.water_z_m)):
        _check_training_volume(world, packed, lim, medium, z_range)
    _PASSED[key] = None
    while len(_PASSED) > _PASSED_KEPT:
        del _PASSED[next(iter(_PASSED))]


_PASSED: dict[tuple, None] = {}  # geometries that passed, oldest first
_PASSED_KEPT = 64


def _error(world: World, fieldpath: str, message: str) -> WorldFileError:
    return WorldFileError(one_line(f"{world.path}: {fieldpath}: {message}"))


# ---------------------------------------------------------------------------------------- the checks
def _check_arena(world: World, lim: VehicleLimits) -> None:
    arena = world.arena
    if not arena.half_width_m > lim.clearance_m:
        raise _error(
            world,
            "arena.half_width_m",
            f"{arena.half_width_m} m is too small for the vehicle: training starts keep "
            f"{lim.clearance_m} m (task clearance_m) from the walls and the vehicle collides within "
            f"{lim.collision_radius_m} m of them; make it > {lim.clearance_m} m (the ref code's pool is 4.9)",
        )
    if not arena.floor_z_m <= lim.floor_limit_z_m:
        raise _error(
            world,
            "arena.floor_z_m",
            f"{arena.floor_z_m} m is above the task's floor limit z = {lim.floor_limit_z_m} m: the vehicle "
            f"would sink through the floor before it counts as a collision, and training starts are drawn "
            f"down to z = {lim.water_z_m[0]} m; set it to <= {lim.floor_limit_z_m} (the ref code's is -1.3)",
        )


def _check_endpoint(
    world: World, packed: _Packed, lim: VehicleLimits, fieldpath: str, pos: tuple, needed_m: float
) -> None:
    x, y, z = pos
    what = "start" if fieldpath.endswith("start") else "goal"
    why = (
        f"a start needs {needed_m:.2f} m: the {lim.collision_radius_m} m collision radius plus "
        f"{needed_m - lim.collision_radius_m:.2f} m of start jitter"
        if what == "start"
        else f"a goal needs the {lim.collision_radius_m} m collision radius"
    )
    # The heights are limits of the center (no radius); a start's z is jittered by up to start_jitter_m.
    margin = lim.start_jitter_m if what == "start" else 0.0
    lo, hi = lim.floor_limit_z_m + margin, lim.ceiling_limit_z_m - margin
    if not lo < z < hi:
        raise _error(
            world,
            fieldpath,
            f"z = {z} m is outside the heights the vehicle may fly at ({lo:.2f} < z < {hi:.2f} m: the task's "
            f"collision limits z = {lim.floor_limit_z_m} and {lim.ceiling_limit_z_m} m"
            + (f", less {margin:.2f} m of start jitter)" if margin else ")")
            + "; move it inside",
        )
    wall = world.arena.half_width_m - max(abs(x), abs(y))
    if wall < needed_m:
        raise _error(
            world,
            fieldpath,
            f"{list(pos)} is {wall:.2f} m from the arena wall (|x|, |y| = {world.arena.half_width_m} m); "
            f"{why}: move it {needed_m - wall:.2f} m further from the wall",
        )
    if not packed.count:
        return
    dist = packed.sdf_all(np.asarray([pos], dtype=np.float64))[0]
    k = int(np.argmin(dist))
    d = float(dist[k])
    if d < needed_m:
        where = (
            f"lies {-d:.2f} m inside obstacles[{k}] (a {KINDS[packed.kind[k]]})"
            if d < 0
            else f"is {d:.2f} m from obstacles[{k}] (a {KINDS[packed.kind[k]]})"
        )
        raise _error(
            world, fieldpath, f"{list(pos)} {where}; {why}: move it {needed_m - d:.2f} m further away"
        )


def _check_reachable(world: World, packed: _Packed, lim: VehicleLimits) -> None:
    hw = world.arena.half_width_m
    axes = (
        _cells(-hw, hw, REACH_CELL_M),
        _cells(-hw, hw, REACH_CELL_M),
        _cells(lim.floor_limit_z_m, lim.ceiling_limit_z_m, REACH_CELL_M),
    )
    axes = _cap_nodes(axes, (-hw, -hw, lim.floor_limit_z_m), (hw, hw, lim.ceiling_limit_z_m))
    steps = [ax[1] - ax[0] if len(ax) > 1 else 2 * hw for ax in axes]
    half_diagonal = 0.5 * math.sqrt(sum(s * s for s in steps))
    threshold = lim.collision_radius_m - half_diagonal
    clearance = packed.lattice_sdf(axes, cutoff=max(threshold, 0.0) + 1e-9)
    xs, ys, _ = np.meshgrid(*axes, indexing="ij", sparse=True)
    wall = hw - np.maximum(np.abs(xs), np.abs(ys))
    free = np.minimum(clearance, wall) >= threshold
    for name, sc in world.scenarios.items():
        start, goal = _node(axes, sc.start), _node(axes, sc.goal)
        if not _connected(free, start, goal):
            raise _error(
                world,
                f"scenarios.{name}.goal",
                f"{list(sc.goal)} can never be reached from the start {list(sc.start)}: obstacles and walls "
                f"close every route to within the {lim.collision_radius_m} m collision radius (checked on "
                f"a {max(steps):.2f} m lattice); open a gap of at least "
                f"{2 * lim.collision_radius_m:.2f} m or move the goal",
            )


def _check_training_volume(
    world: World, packed: _Packed, lim: VehicleLimits, medium: str, z_range: tuple[float, float]
) -> None:
    half = world.arena.half_width_m - lim.clearance_m
    lo, hi = (-half, -half, z_range[0]), (half, half, z_range[1])
    axes = _cap_nodes(tuple(_cells(a, b, START_CELL_M) for a, b in zip(lo, hi)), lo, hi)
    clear = packed.lattice_sdf(axes, cutoff=lim.clearance_m) >= lim.clearance_m
    fraction = float(clear.mean())
    miss = (1.0 - fraction) ** lim.sample_candidates
    if miss > MAX_SAMPLER_MISS:
        needed = 1.0 - MAX_SAMPLER_MISS ** (1.0 / lim.sample_candidates)
        raise _error(
            world,
            "obstacles",
            f"no room for training starts in the {medium}: obstacles leave {fraction:.2%} of the sampling "
            f"volume (|x|, |y| <= {half:g} m, {z_range[0]:g} <= z <= {z_range[1]:g} m) at least "
            f"{lim.clearance_m} m clear, so the sampler's {lim.sample_candidates} candidates all miss it "
            f"{miss:.0%} of the time and it falls back to points that may collide; remove or shrink "
            f"obstacles there until at least {needed:.1%} of it is clear",
        )


# ---------------------------------------------------------------------------------------- lattices
def _cells(lo: float, hi: float, step: float) -> np.ndarray:
    """Centres of the equal cells that partition [lo, hi], each at most ``step`` wide (>= 1 cell)."""
    n = max(1, math.ceil((hi - lo) / step - 1e-9))
    width = (hi - lo) / n
    return lo + width * (np.arange(n) + 0.5)


def _cap_nodes(axes: tuple[np.ndarray, ...], lo, hi) -> tuple[np.ndarray, ...]:
    """The same partition, coarsened uniformly so that it has at most ``MAX_LATTICE_NODES`` nodes."""
    total = math.prod(len(a) for a in axes)
    if total <= MAX_LATTICE_NODES:
        return axes
    scale = (total / MAX_LATTICE_NODES) ** (1.0 / 3.0)
    out = []
    for a, b, ax in zip(lo, hi, axes):
        width = (b - a) / len(ax) * scale
        out.append(_cells(a, b, width))
    return tuple(out)


def _node(axes: tuple[np.ndarray, ...], p) -> tuple[int, int, int]:
    """Index of the lattice cell containing ``p`` (clipped to the lattice)."""
    idx = []
    for ax, v in zip(axes, p):
        width = ax[1] - ax[0] if len(ax) > 1 else 1.0
        i = math.floor((v - (ax[0] - width / 2)) / width)
        idx.append(min(max(i, 0), len(ax) - 1))
    return (idx[0], idx[1], idx[2])


def _connected(free: np.ndarray, a: tuple[int, int, int], b: tuple[int, int, int]) -> bool:
    """Whether cells ``a`` and ``b`` are 26-connected through ``free`` cells (a flood fill from ``a``).

    A start or goal cell that is not free cannot happen for an endpoint that passed its clearance check;
    it is answered True, so that the check never refuses on a rounding.
    """
    if not (free[a] and free[b]):
        return True
    reached = np.zeros_like(free)
    reached[a] = True
    count = 1
    while not reached[b]:
        grown = _dilate(reached)
        grown &= free
        new = int(np.count_nonzero(grown))
        if new == count:
            return False
        reached, count = grown, new
    return True


def _dilate(a: np.ndarray) -> np.ndarray:
    """``a`` grown by one cell towards all 26 neighbours: a 3x3x3 box, one axis at a time."""
    x = a.copy()
    x[1:] |= a[:-1]
    x[:-1] |= a[1:]
    y = x.copy()
    y[:, 1:] |= x[:, :-1]
    y[:, :-1] |= x[:, 1:]
    z = y.copy()
    z[:, :, 1:] |= y[:, :, :-1]
    z[:, :, :-1] |= y[:, :, 1:]
    return z


# ---------------------------------------------------------------------------------------- distances
@dataclass(frozen=True)
class _Packed:
    """The obstacles as arrays (P = number of obstacles).

    kind: (P,) index into KINDS. center: (P, 3) m. rot: (P, 3, 3) local->world. size: (P, 3) m: box half
    extents, cylinder (radius, half_length, 0), sphere (radius, 0, 0). reach: (P, 3) m, half extents of
    the world-axis bounding box about ``center``.
    """

    kind: np.ndarray
    center: np.ndarray
    rot: np.ndarray
    size: np.ndarray
    reach: np.ndarray

    @property
    def count(self) -> int:
        return len(self.kind)

    @classmethod
    def of(cls, world: World) -> _Packed:
        kind, center, rot, size = world.obstacle_arrays()
        # World-axis bounding box: box sum_l |R[i, l]| h_l; cylinder |a_i| hl + r sqrt(1 - a_i^2) with
        # a = R[:, 2] its axis; sphere r.
        box_reach = np.einsum("pil,pl->pi", np.abs(rot), size)
        axis = rot[:, :, 2]
        cyl_reach = np.abs(axis) * size[:, 1:2] + size[:, 0:1] * np.sqrt(np.clip(1.0 - axis**2, 0.0, 1.0))
        reach = np.where((kind == 0)[:, None], box_reach, np.where((kind == 1)[:, None], cyl_reach, 0.0))
        reach = np.where((kind == 2)[:, None], size[:, 0:1], reach)
        return cls(kind, center, rot, size, reach)

    def sdf_pairs(self, prim: np.ndarray, points: np.ndarray) -> np.ndarray:
        """Signed distance (M,) from ``points`` (M, 3) to primitives ``prim`` (M,), m."""
        rel = points - self.center[prim]
        local = np.einsum("mjl,mj->ml", self.rot[prim], rel)  # R^T (p - c)
        size = self.size[prim]
        kind = self.kind[prim]
        out = np.empty(len(prim))
        box = kind == 0
        if box.any():
            q = np.abs(local[box]) - size[box]
            outside = np.sqrt((np.maximum(q, 0.0) ** 2).sum(-1))
            out[box] = outside + np.minimum(q.max(-1), 0.0)
        cyl = kind == 1
        if cyl.any():
            lc, sc = local[cyl], size[cyl]
            radial = np.hypot(lc[:, 0], lc[:, 1]) - sc[:, 0]
            axial = np.abs(lc[:, 2]) - sc[:, 1]
            outside = np.hypot(np.maximum(radial, 0.0), np.maximum(axial, 0.0))
            out[cyl] = outside + np.minimum(np.maximum(radial, axial), 0.0)
        sph = kind == 2
        if sph.any():
            out[sph] = np.sqrt((local[sph] ** 2).sum(-1)) - size[sph, 0]
        return out

    def sdf_all(self, points: np.ndarray) -> np.ndarray:
        """Signed distance (N, P) from every point (N, 3) to every primitive, m."""
        n, p = len(points), self.count
        prim = np.tile(np.arange(p), n)
        return self.sdf_pairs(prim, np.repeat(points, p, axis=0)).reshape(n, p)

    def lattice_sdf(self, axes: tuple[np.ndarray, ...], cutoff: float) -> np.ndarray:
        """Distance to the nearest obstacle at every lattice node, ``min(sdf, cutoff)``, (nx, ny, nz) m.

        Only the nodes inside each primitive's bounding box grown by ``cutoff`` are evaluated against
        it: every other node is at least ``cutoff`` from it.
        """
        xs, ys, zs = axes
        shape = (len(xs), len(ys), len(zs))
        out = np.full(shape, float(cutoff))
        if not self.count:
            return out
        lo = self.center - self.reach - cutoff
        hi = self.center + self.reach + cutoff
        start = np.stack([np.searchsorted(ax, lo[:, i], "left") for i, ax in enumerate(axes)], -1)
        stop = np.stack([np.searchsorted(ax, hi[:, i], "right") for i, ax in enumerate(axes)], -1)
        extent = np.maximum(stop - start, 0)
        counts = extent.prod(-1)
        prims = np.flatnonzero(counts)
        flat = out.reshape(-1)
        bounds = np.cumsum(counts[prims])
        first = 0
        while first < len(prims):
            # As many primitives as fit one chunk of pairs (at least one).
            base = bounds[first - 1] if first else 0
            last = max(int(np.searchsorted(bounds, base + _PAIR_CHUNK, "right")), first + 1)
            chunk = prims[first:last]
            c = counts[chunk]
            prim = np.repeat(chunk, c)
            k = np.arange(int(c.sum())) - np.repeat(np.cumsum(c) - c, c)
            ny, nz = extent[prim, 1], extent[prim, 2]
            ix = start[prim, 0] + k // (ny * nz)
            iy = start[prim, 1] + (k // nz) % ny
            iz = start[prim, 2] + k % nz
            points = np.stack([xs[ix], ys[iy], zs[iz]], -1)
            dist = self.sdf_pairs(prim, points)
            np.minimum.at(flat, (ix * shape[1] + iy) * shape[2] + iz, dist)
            first = last
        return out


__all__ = [
    "FLOAT32_MAX",
    "KINDS",
    "MAX_SAMPLER_MISS",
    "MIN_LENGTH_M",
    "FieldChecker",
    "VehicleLimits",
    "check_world",
    "did_you_mean",
    "join_path",
    "one_line",
    "show",
    "type_name",
]
