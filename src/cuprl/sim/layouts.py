"""Obstacle layouts drawn at random around a base world: training on many layouts (issue 15).

A policy trained on one layout learns that layout: every state ``sac`` trained on ``pool4`` collides in
every ``pool4-test`` episode (docs/results.md), and an image student is no better than its teacher.
:func:`random_layout` draws a new arrangement of vertical pillars and boxes in the base world's arena,
with its own random materials, so that a run can see a new layout every ``steps_per_layout`` env
steps (:class:`LayoutConfig`; the vector env swaps them, ``cuprl.envs.huauv_nav``).

The simulator's geometry is static within a layout (it is packed once, :mod:`cuprl.sim.geometry`), so a
layout is shared by all N envs of a batch and changes for all of them at once, between episodes. With
``per_env`` (camera off only) each env flies a layout of its own (:class:`cuprl.sim.prisms.RowGeometry`):
env i of a batch reset with seed s flies the layouts of seed s + i (its own env seed), so N envs meet N
times the layouts in the same steps, and still change them all at once.

Layout ``i`` of seed ``s`` is a pure function of ``(s, i)`` and the config: the same on every rerun.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from cuprl.errors import ConfigError, WorldFileError
from cuprl.sim.world import TEXTURES, Box, Cylinder, Material, World
from cuprl.sim.world_checks import VehicleLimits, check_world

Range = tuple[float, float]

_STREAM = 0x1A7  # keeps the layout draws apart from any other NumPy stream seeded with (seed, index)
_PLACE_TRIES = 200  # position draws per obstacle before a layout gives up on it
_LAYOUT_TRIES = 20  # whole layouts drawn before the config is declared too crowded
VALIDATION_SEED = 1_000_003
"""The layout seed of the held-out validation layouts (:func:`validation_layouts`). Training layouts
use the training env's reset seed (the run's seed, or a resume's seed of the form ``seed + 7919 (1 +
step)``), so their (seed, index) streams never meet this one in practice."""


@dataclass(frozen=True)
class LayoutConfig:
    """Random obstacle layouts in the base world's arena (ours, issue 15; off by default and in the
    paper presets).

    Every obstacle is vertical and spans the floor to ``top_z_m``, like the pillars of ``pool4``. Boxes
    turn by a random yaw. Each obstacle gets its own random color, second color, texture and period.

    Attributes:
        enabled: draw layouts (training envs only; evaluation envs fly the world as it is).
        steps_per_layout: env steps each env flies in one layout; then every env's episode is
            truncated and all restart in the next layout (ours: 400, one `cpu`-preset episode limit).
        base_fraction: share of the layouts that are the base world itself, in [0, 1] (ours: 0.2).
        obstacles: (fewest, most) obstacles per drawn layout (ours: 4 to 7; pool4 has 4, pool4-test 5).
        box_fraction: chance that an obstacle is a box rather than a cylinder, in [0, 1] (ours: 0.3).
        radius_m: m, range of cylinder radii (ours; pool4's pillars are 0.6).
        box_half_m: m, range of a box's horizontal half extents (ours).
        gap_m: m, the least free width between two obstacles and between an obstacle and a wall; it
            must exceed twice the collision radius, or the vehicle could not pass (ours: 1.3 against the
            SPEC's 2 x 0.62 m, so that narrow gaps, which need precise flying, are common: a first try
            with 1.4 m and 3 to 6 obstacles gave teachers that collided in pool4-test's 1.5 m gaps,
            docs/results.md).
        top_z_m: m, the obstacles' top (pool4's pillars reach 5).
        barrier_fraction: share of the drawn layouts (not the base world) that are *barrier layouts*, in
            [0, 1] (ours, issue 12; default 0: none): instead of scattered obstacles, ``barriers``
            parallel rows of pillars and boxes, each from wall to wall along x or along y, whose every
            opening (between two of its obstacles, and at each end to the wall) is a door ``door_m``
            wide. A policy trained on scattered obstacles rarely *has* to thread a narrow gap;
            between two rows it must thread two in a row, as in ``pool4-test`` (its doors: 1.5 and 1.7 m).
        barriers: (fewest, most) rows per barrier layout (ours: 1 to 2), at least an obstacle's depth
            and a door apart, and a door from the walls they run along.
        door_m: m, (narrowest, widest) opening of a barrier (ours: 1.4 to 1.8; the narrowest must
            exceed twice the collision radius, as ``gap_m``).
        per_env: each env of the batch flies a layout of its own, env i those of its own seed (module
            docstring), instead of all sharing one (ours, issue 12; default off). Only with the camera
            off (``camera_enabled=False``: the renderer packs one world per batch), and every obstacle
            of the base world must be an upright box or cylinder.
    """

    enabled: bool = False
    steps_per_layout: int = 400
    base_fraction: float = 0.2
    obstacles: tuple[int, int] = (4, 7)
    box_fraction: float = 0.3
    radius_m: Range = (0.4, 0.8)
    box_half_m: Range = (0.3, 0.7)
    gap_m: float = 1.3
    top_z_m: float = 5.0
    barrier_fraction: float = 0.0
    barriers: tuple[int, int] = (1, 2)
    door_m: Range = (1.4, 1.8)
    per_env: bool = False

    def __post_init__(self) -> None:
        for name in ("enabled", "per_env"):
            if not isinstance(getattr(self, name), bool):
                raise ConfigError(f"LayoutConfig.{name}={getattr(self, name)!r} must be true or false")
        steps = self.steps_per_layout
        if isinstance(steps, bool) or not isinstance(steps, int) or steps < 1:
            raise ConfigError(f"LayoutConfig.steps_per_layout={steps!r} must be an integer >= 1")
        for name in ("base_fraction", "box_fraction", "barrier_fraction"):
            _check_number(name, getattr(self, name), 0.0, 1.0)
        _check_number("gap_m", self.gap_m, 0.0, math.inf, open_low=True)
        _check_number("top_z_m", self.top_z_m, 0.0, math.inf, open_low=True)
        for name in ("obstacles", "barriers"):
            count = getattr(self, name)
            if (
                isinstance(count, (str, bytes))
                or not hasattr(count, "__len__")
                or len(count) != 2
                or not all(isinstance(c, int) and not isinstance(c, bool) for c in count)
                or not 1 <= count[0] <= count[1]
            ):
                raise ConfigError(
                    f"LayoutConfig.{name}={count!r} must be a (fewest, most) pair of integers, 1 <= "
                    "fewest <= most"
                )
            object.__setattr__(self, name, (int(count[0]), int(count[1])))
        for name in ("radius_m", "box_half_m", "door_m"):
            value = getattr(self, name)
            ok = not isinstance(value, (str, bytes)) and hasattr(value, "__len__") and len(value) == 2
            ok = ok and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
            if not ok or not 0 < value[0] <= value[1] < math.inf:
                raise ConfigError(
                    f"LayoutConfig.{name}={value!r} must be a (low, high) pair of lengths, 0 < low <= high"
                )
            object.__setattr__(self, name, (float(value[0]), float(value[1])))

    def check_vehicle(self, collision_radius_m: float) -> None:
        """Refuse gaps the vehicle cannot pass: ``gap_m`` must exceed twice the collision radius (in
        training, the task's radius plus its ``training_margin_m``)."""
        if self.enabled and not self.gap_m > 2.0 * collision_radius_m:
            raise ConfigError(
                f"layouts.gap_m={self.gap_m} m is not wider than twice the collision radius "
                f"(2 x {collision_radius_m:g} m, with env.task.training_margin_m): the vehicle could not "
                f"pass between two obstacles; set env.layouts.gap_m above {2.0 * collision_radius_m:g}"
            )
        if self.enabled and self.barrier_fraction > 0 and not self.door_m[0] > 2.0 * collision_radius_m:
            raise ConfigError(
                f"layouts.door_m={self.door_m} m: its narrowest door is not wider than twice the collision "
                f"radius (2 x {collision_radius_m:g} m): the vehicle could not cross a barrier; set "
                f"env.layouts.door_m above {2.0 * collision_radius_m:g}"
            )


def _check_number(name: str, value, lo: float, hi: float, open_low: bool = False) -> None:
    bad = isinstance(value, bool) or not isinstance(value, (int, float))
    if bad or not ((lo < value) if open_low else (lo <= value)) or not value <= hi:
        bounds = f"> {lo:g}" if hi == math.inf else f"in [{lo:g}, {hi:g}]"
        raise ConfigError(f"LayoutConfig.{name}={value!r} must be a number {bounds}")


def random_layout(
    base: World,
    cfg: LayoutConfig,
    seed: int,
    index: int,
    limits: VehicleLimits | None = None,
    keep_scenarios: bool = False,
) -> World:
    """Layout ``index`` of ``seed``: ``base`` itself (with chance ``cfg.base_fraction``) or a new one.

    A drawn layout keeps the base world's arena, wall and floor. Without ``keep_scenarios`` it has no
    scenarios (training episodes draw their starts and goals; the fixed scenarios belong to the base
    world). With it, it keeps the base world's scenarios and no obstacle comes within ``cfg.gap_m`` of a
    scenario's start or goal (horizontally): the base world's tasks among new obstacles, as ``pool4-test``
    is ``pool4``'s. It passes :func:`~cuprl.sim.world_checks.check_world` for ``limits``, which with
    scenarios also checks that each goal can be reached from its start.

    Raises:
        ConfigError: when ``_LAYOUT_TRIES`` draws in a row fail the world checks or fit fewer than
            ``cfg.obstacles[0]`` obstacles (the arena is too crowded for the obstacles and gaps asked for).
    """
    # Two streams: where the obstacles stand, and how they look; changing the looks moves nothing.
    gen, looks = (np.random.default_rng([_STREAM, int(seed) % 2**63, int(index), k]) for k in (0, 1))
    if gen.random() < cfg.base_fraction:
        return base
    # drawn only when barriers are asked for, so that the layouts of configs without them stay as they were
    barrier = cfg.barrier_fraction > 0 and gen.random() < cfg.barrier_fraction
    last_error = None
    keep = base.scenarios if keep_scenarios else {}
    name = f"{base.name}~layout{index}"
    for _ in range(_LAYOUT_TRIES):
        world = (_draw_barriers if barrier else _draw)(base, cfg, gen, looks, name, keep)
        if barrier and not world.obstacles:
            last_error = "no barrier row fitted"
            continue
        if not barrier and len(world.obstacles) < cfg.obstacles[0]:  # the arena filled up first
            last_error = f"only {len(world.obstacles)} of at least {cfg.obstacles[0]} obstacles fitted"
            continue
        try:
            check_world(world, limits)
        except WorldFileError as exc:  # too little free volume: draw again
            last_error = exc
            continue
        return world
    raise ConfigError(
        f"env.layouts: {_LAYOUT_TRIES} layouts in a row failed the world checks (last: {last_error}); "
        "ask for fewer obstacles (env.layouts.obstacles), smaller ones, or a narrower env.layouts.gap_m"
        + (" or env.layouts.door_m, or fewer env.layouts.barriers" if barrier else "")
    )


def _draw(
    base: World,
    cfg: LayoutConfig,
    gen: np.random.Generator,
    looks: np.random.Generator,
    name: str,
    scenarios: dict,
) -> World:
    """One arrangement: obstacles placed one by one where they keep ``gap_m`` from the walls, from
    each other (each box by its circumscribed circle) and from the start and goal of each of
    ``scenarios`` (which the layout keeps), and a material of its own for each."""
    hw = base.arena.half_width_m
    wanted = int(gen.integers(cfg.obstacles[0], cfg.obstacles[1] + 1))
    placed: list[tuple[float, float, float]] = []  # (x, y, footprint radius)
    # A scenario's start and goal stand like obstacles of footprint 0: nothing within gap_m of them.
    keep_clear = [(p[0], p[1], 0.0) for sc in scenarios.values() for p in (sc.start, sc.goal)]
    obstacles, materials = [], {}
    for _ in range(wanted * _PLACE_TRIES):
        if len(obstacles) == wanted:
            break
        is_box = gen.random() < cfg.box_fraction
        if is_box:
            hx, hy = (float(v) for v in gen.uniform(*cfg.box_half_m, size=2))
            yaw = float(gen.uniform(0.0, math.pi / 2))
            footprint = math.hypot(hx, hy)
        else:
            radius = float(gen.uniform(*cfg.radius_m))
            footprint = radius
        reach = hw - cfg.gap_m - footprint
        if reach <= 0.0:
            continue
        x, y = (float(v) for v in gen.uniform(-reach, reach, size=2))
        if any(
            math.hypot(x - px, y - py) - footprint - pr < cfg.gap_m for px, py, pr in (*placed, *keep_clear)
        ):
            continue
        placed.append((x, y, footprint))
        half = (hx, hy) if is_box else (radius, radius)
        _add_obstacle(base, cfg, looks, obstacles, materials, (x, y), half, yaw if is_box else None)
    return _layout_world(base, name, obstacles, materials, scenarios, "obstacles")


def _add_obstacle(
    base: World,
    cfg: LayoutConfig,
    looks: np.random.Generator,
    obstacles: list,
    materials: dict,
    xy: tuple[float, float],
    half: tuple[float, float],
    box_yaw: float | None,
) -> None:
    """Append a layout obstacle standing at ``xy`` from the floor to ``cfg.top_z_m``, with a look of its
    own drawn from ``looks``: a box of horizontal half extents ``half`` turned by ``box_yaw``, or (``box_yaw``
    None) a cylinder of radius ``half[0]``."""
    floor = base.arena.floor_z_m
    center, half_z = (*xy, 0.5 * (floor + cfg.top_z_m)), 0.5 * (cfg.top_z_m - floor)
    material = f"layout{len(obstacles)}"
    materials[material] = _material(material, looks)
    if box_yaw is not None:
        obstacles.append(Box(center, (*half, half_z), (0.0, 0.0, box_yaw), material))
    else:
        obstacles.append(Cylinder(center, half[0], half_z, (0.0, 0.0, 0.0), material))


def _layout_world(
    base: World, name: str, obstacles: list, materials: dict, scenarios: dict, kind: str
) -> World:
    kept = {k: m for k, m in base.materials.items() if not k.startswith("layout")}
    return dataclasses.replace(
        base,
        name=name,
        description=f"a random layout of {len(obstacles)} {kind} in {base.name}'s arena",
        source="cuprl.sim.layouts.random_layout",
        obstacles=tuple(obstacles),
        materials={**kept, **materials},
        scenarios=dict(scenarios),
    )


def _draw_barriers(
    base: World,
    cfg: LayoutConfig,
    gen: np.random.Generator,
    looks: np.random.Generator,
    name: str,
    scenarios: dict,
) -> World:
    """One barrier layout: parallel rows (all along y, or all along x) of pillars and axis-aligned boxes
    from wall to wall, every opening a door of ``cfg.door_m``; rows that would come within ``gap_m`` of
    a kept scenario's start or goal are left out."""
    hw = base.arena.half_width_m
    rows = int(gen.integers(cfg.barriers[0], cfg.barriers[1] + 1))
    along_y = bool(gen.random() < 0.5)  # rows at x = c running along y, else at y = c along x
    depth = max(cfg.radius_m[1], cfg.box_half_m[1])  # the largest half extent across a row
    reach = hw - cfg.door_m[0] - depth  # a row's offset: a door at least from the walls it runs along
    offsets: list[float] = []
    for _ in range(_PLACE_TRIES):
        if len(offsets) == rows or reach <= 0.0:
            break
        c = float(gen.uniform(-reach, reach))
        if all(abs(c - o) >= 2.0 * depth + cfg.door_m[0] for o in offsets):
            offsets.append(c)
    keep_clear = [(p[0], p[1]) for sc in scenarios.values() for p in (sc.start, sc.goal)]
    obstacles, materials = [], {}
    for c in offsets:
        row = _barrier_row(cfg, gen, 2.0 * hw)
        if row is None:
            continue
        placed = []
        for s, along, across, is_box in row:
            x, y = (c, s - hw) if along_y else (s - hw, c)
            hx, hy = (across, along) if along_y else (along, across)
            if any(math.hypot(x - px, y - py) - math.hypot(hx, hy) < cfg.gap_m for px, py in keep_clear):
                placed = None
                break
            placed.append((x, y, hx, hy, is_box))
        for x, y, hx, hy, is_box in placed or ():
            _add_obstacle(base, cfg, looks, obstacles, materials, (x, y), (hx, hy), 0.0 if is_box else None)
    return _layout_world(base, name, obstacles, materials, scenarios, "obstacles in barrier rows")


def _barrier_row(
    cfg: LayoutConfig, gen: np.random.Generator, length: float
) -> list[tuple[float, float, float, bool]] | None:
    """A row ``length`` long: obstacles and doors in turn, a door at each end, every door within
    ``cfg.door_m``. Returns (position along the row from its start, half extent along, half extent
    across, is a box) per obstacle, or None when no draw of ``_PLACE_TRIES`` fits.

    Doors and obstacles are drawn until the next pair would overflow; each then grows by one shared
    fraction of its headroom (to the widest door, the largest size) so that the row fills the length
    exactly.
    """
    lo, hi = cfg.door_m
    for _ in range(_PLACE_TRIES):
        doors = [float(gen.uniform(lo, hi))]
        items: list[tuple[float, float, float, bool]] = []  # (half along, its largest, half across, box)
        used = doors[0]
        while True:
            is_box = bool(gen.random() < cfg.box_fraction)
            size = cfg.box_half_m if is_box else cfg.radius_m
            along = float(gen.uniform(*size))
            across = float(gen.uniform(*size)) if is_box else along
            door = float(gen.uniform(lo, hi))
            if used + 2.0 * along + door > length:
                break
            items.append((along, size[1], across, is_box))
            doors.append(door)
            used += 2.0 * along + door
        if not items:
            continue
        headroom = sum(hi - d for d in doors) + sum(2.0 * (top - a) for a, top, _, _ in items)
        grow = (length - used) / headroom if headroom > 0 else math.inf
        if grow > 1.0:
            continue
        doors = [d + grow * (hi - d) for d in doors]
        row, s = [], doors[0]
        for (along, top, across, is_box), door in zip(items, doors[1:]):
            along += grow * (top - along)
            across = across if is_box else along
            row.append((s + along, along, across, is_box))
            s += 2.0 * along + door
        return row
    return None


def side_points(obstacle: Box | Cylinder, count: int = 64) -> np.ndarray:
    """(count, 3) points on a layout obstacle's side at the height of its centre: a cylinder's circle,
    or a box's four sides turned by its yaw (``count // 4`` each). For measuring gaps with the exact SDF
    (``tests/test_layouts.py``, ``scripts/layout_stats.py``)."""
    cx, cy, cz = obstacle.center
    if isinstance(obstacle, Cylinder):
        a = np.linspace(0.0, 2.0 * math.pi, count, endpoint=False)
        xy = np.stack([cx + obstacle.radius * np.cos(a), cy + obstacle.radius * np.sin(a)], 1)
    else:
        hx, hy, _ = obstacle.half_extents
        t = np.linspace(-1.0, 1.0, count // 4)
        local = np.concatenate(
            [np.stack([np.full_like(t, s * hx), t * hy], 1) for s in (-1, 1)]
            + [np.stack([t * hx, np.full_like(t, s * hy)], 1) for s in (-1, 1)]
        )
        c, s = math.cos(obstacle.rpy[2]), math.sin(obstacle.rpy[2])
        xy = local @ np.array([[c, s], [-s, c]]) + (cx, cy)
    return np.concatenate([xy, np.full((len(xy), 1), cz)], 1)


def validation_layouts(
    base: World, cfg: LayoutConfig, count: int, limits: VehicleLimits | None = None
) -> list[World]:
    """``count`` held-out layouts for choosing checkpoints: new obstacles, the base world's scenarios.

    Layout i is layout i of :data:`VALIDATION_SEED` with ``base_fraction`` 0 and ``keep_scenarios``
    (:func:`random_layout`): never the base world, never a training layout, the same for every run of
    one config. Their names are ``<base>~validation<i>``.

    Raises:
        ConfigError: ``base`` has no scenarios, or the layouts cannot be drawn (:func:`random_layout`).
    """
    if not base.scenarios:
        raise ConfigError(
            f"world '{base.name}' has no fixed scenarios; validation layouts fly a world's scenarios "
            "among new obstacles (set schedule.validation_layouts=0)"
        )
    drawn = dataclasses.replace(cfg, base_fraction=0.0)
    return [
        dataclasses.replace(
            random_layout(base, drawn, VALIDATION_SEED, i, limits, keep_scenarios=True),
            name=f"{base.name}~validation{i}",
        )
        for i in range(count)
    ]


_RED_MARGIN = 0.25  # colors whose red exceeds their green and blue by more than this are drawn again


def _material(name: str, gen: np.random.Generator) -> Material:
    """A random look: a linear-RGB color, a darker or lighter second one, a texture and its period.

    No color is markedly red, so the red goal marker stays the only red thing in view (as in the
    shipped worlds).
    """
    while True:
        color = tuple(float(c) for c in gen.uniform(0.1, 0.9, size=3))
        factor = float(gen.uniform(0.35, 1.6))
        color2 = tuple(min(1.0, c * factor) for c in color)
        if all(c[0] - max(c[1], c[2]) <= _RED_MARGIN for c in (color, color2)):
            break
    texture = TEXTURES[int(gen.integers(len(TEXTURES)))]
    return Material(name, color, texture, color2, float(gen.uniform(0.2, 0.8)))  # type: ignore[arg-type]


__all__ = ["VALIDATION_SEED", "LayoutConfig", "random_layout", "validation_layouts"]
