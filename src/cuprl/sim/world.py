"""Worlds: the static scene a HUAUV flies in, as a data model and a validating TOML/YAML loader.

A world is the arena (four walls and a floor, SPEC §2), a list of static primitives (oriented boxes,
finite cylinders, spheres), the materials the renderer paints them with, and the named scenarios
(fixed start pose and goal) used for evaluation. Frame: ENU, z up, water surface at z = 0 (z < 0 is
water); SI units, angles in radians.

File format (TOML shown; YAML with the same structure loads identically)::

    name = "pool4"
    description = "..."
    source = "..."
    [arena]                      # optional overrides of the Arena defaults
    [materials.pillar]           # name -> Material fields other than `name`
    color = [0.9, 0.45, 0.1]
    [[obstacles]]
    type = "cylinder"            # "box" | "cylinder" | "sphere"
    center = [2.0, 2.0, 1.85]
    radius = 0.6
    half_length = 3.15
    material = "pillar"
    [scenarios.air-water]        # "air-water" | "water-air"
    start = [3.6, -3.2, 2.5]
    start_yaw = 2.36
    goal = [-3.2, 3.2, -0.4]

Every error is a :class:`~cuprl.errors.WorldFileError` naming the file, the field path
(``obstacles[3].radius``) and what is wrong.
"""

from __future__ import annotations

import difflib
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from cuprl.errors import WorldFileError

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib  # type: ignore[no-redef]

Vec3 = tuple[float, float, float]

TEXTURES = ("none", "checker", "stripes", "noise")
SCENARIOS = ("air-water", "water-air")
_SUFFIXES = (".toml", ".yaml", ".yml")


@dataclass(frozen=True)
class Material:
    """How the renderer paints a surface.

    Attributes:
        name: the key the primitives refer to.
        color: linear RGB, each in [0, 1].
        texture: procedural texture, one of ``TEXTURES``.
        color2: the texture's second color (linear RGB); None means ``0.6 * color``.
        scale_m: texture period, m.
    """

    name: str
    color: Vec3
    texture: str = "none"
    color2: Vec3 | None = None
    scale_m: float = 0.5

    @property
    def secondary_color(self) -> Vec3:
        """The texture's second color: ``color2``, or ``0.6 * color`` when unset."""
        if self.color2 is not None:
            return self.color2
        r, g, b = self.color
        return (0.6 * r, 0.6 * g, 0.6 * b)


@dataclass(frozen=True)
class Box:
    """Oriented box: ``center`` (m), ``half_extents`` along its local axes (m), orientation ``rpy`` (rad)."""

    center: Vec3
    half_extents: Vec3
    rpy: Vec3 = (0.0, 0.0, 0.0)
    material: str = "default"


@dataclass(frozen=True)
class Cylinder:
    """Finite solid cylinder along its local z axis: ``radius`` and ``half_length`` in m, ``rpy`` in rad."""

    center: Vec3
    radius: float
    half_length: float
    rpy: Vec3 = (0.0, 0.0, 0.0)
    material: str = "default"


@dataclass(frozen=True)
class Sphere:
    """Solid sphere: ``center`` and ``radius`` in m."""

    center: Vec3
    radius: float
    material: str = "default"


Primitive = Box | Cylinder | Sphere


@dataclass(frozen=True)
class Arena:
    """The pool: four walls and a floor. The water surface is z = 0 everywhere inside. *(ref code)*"""

    half_width_m: float = 4.9
    """Inner faces of the walls at x, y = ±half_width_m, m. *(ref code)*"""
    wall_thickness_m: float = 0.2
    """Wall thickness, m. *(ref code)*"""
    wall_top_z_m: float = 5.5
    """Top of the walls, m; above the z = 4.8 ceiling limit, and there is no ceiling. *(ref code)*"""
    floor_z_m: float = -1.3
    """Top of the floor, m: the pool is 1.3 m deep. *(ref code)*"""
    wall_material: str = "wall"
    floor_material: str = "floor"


@dataclass(frozen=True)
class Scenario:
    """A fixed evaluation task: ``start`` position (m), ``start_yaw`` (rad), ``goal`` position (m)."""

    name: str
    start: Vec3
    start_yaw: float
    goal: Vec3


@dataclass(frozen=True)
class World:
    """A loaded, validated world. ``materials`` always holds the defaults (see ``DEFAULT_MATERIALS``)."""

    name: str
    description: str
    source: str
    arena: Arena
    obstacles: tuple[Primitive, ...]
    materials: dict[str, Material]
    scenarios: dict[str, Scenario]
    path: str

    def scenario(self, name: str) -> Scenario:
        """The scenario ``name``; WorldFileError naming the ones this world has otherwise."""
        if name not in self.scenarios:
            raise WorldFileError(
                f"{self.path}: world '{self.name}' has no scenario '{name}'; "
                f"it has: {', '.join(sorted(self.scenarios)) or 'none'}"
            )
        return self.scenarios[name]


DEFAULT_MATERIALS: dict[str, Material] = {
    # (ours) Colors chosen to read well in both air and (blue-green, red-absorbing) water.
    "default": Material("default", (0.80, 0.45, 0.15)),
    "wall": Material("wall", (0.70, 0.72, 0.75), texture="stripes", color2=(0.45, 0.48, 0.52), scale_m=1.0),
    "floor": Material("floor", (0.60, 0.58, 0.50), texture="checker", color2=(0.35, 0.34, 0.30), scale_m=0.5),
    "goal": Material("goal", (1.0, 0.0, 0.0)),
}


def rpy_to_matrix(rpy: Sequence[float] | np.ndarray) -> np.ndarray:
    """Rotation matrix of roll-pitch-yaw angles (rad), URDF/SDF fixed-axis convention.

    ``R = Rz(yaw) @ Ry(pitch) @ Rx(roll)``; ``R @ p_local + center`` maps local to world coordinates.

    Args:
        rpy: shape (..., 3), [roll, pitch, yaw] in rad.
    Returns:
        float64 array of shape (..., 3, 3).
    """
    a = np.asarray(rpy, dtype=np.float64)
    if a.shape[-1:] != (3,):
        raise ValueError(f"rpy must have shape (..., 3), got {a.shape}")
    cr, cp, cy = np.cos(a[..., 0]), np.cos(a[..., 1]), np.cos(a[..., 2])
    sr, sp, sy = np.sin(a[..., 0]), np.sin(a[..., 1]), np.sin(a[..., 2])
    rows = [
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ]
    return np.stack([np.stack(row, axis=-1) for row in rows], axis=-2)


# ----------------------------------------------------------------------------------------------------------
# Loading


def _worlds_dir() -> Path:
    return Path(str(resources.files("cuprl") / "worlds"))


def list_worlds() -> list[str]:
    """Names of the worlds shipped as package data, sorted."""
    return sorted(p.stem for p in _worlds_dir().glob("*.toml"))


def load_world(name_or_path: str | os.PathLike) -> World:
    """Load and validate a world: a shipped name (see :func:`list_worlds`) or a .toml/.yaml/.yml path.

    Raises:
        WorldFileError: on a missing file, an unknown world name, unparsable text, or a bad field.
    """
    text = os.fspath(name_or_path)
    shipped = list_worlds()
    is_path = isinstance(name_or_path, os.PathLike) or text.endswith(_SUFFIXES) or os.sep in text
    if not is_path and text in shipped:
        return _load_file(_worlds_dir() / f"{text}.toml", required_scenarios=SCENARIOS)
    if not is_path and not os.path.exists(text):
        hint = _did_you_mean(text, shipped)
        raise WorldFileError(
            f"unknown world '{text}'.{hint} Shipped worlds: {', '.join(shipped)}; "
            "or pass a path to a .toml/.yaml/.yml world file"
        )
    return _load_file(Path(text), required_scenarios=())


def _load_file(path: Path, required_scenarios: Sequence[str]) -> World:
    where = str(path)
    if path.suffix not in _SUFFIXES:
        raise WorldFileError(
            f"{where}: unsupported world file type '{path.suffix}'; use .toml, .yaml or .yml"
        )
    try:
        raw = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise WorldFileError(f"{where}: world file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise WorldFileError(f"{where}: cannot read world file: {exc}") from exc
    if path.suffix == ".toml":
        try:
            data = tomllib.loads(raw)
        except tomllib.TOMLDecodeError as exc:
            raise WorldFileError(f"{where}: not valid TOML: {exc}") from exc
    else:
        import yaml

        try:
            data = yaml.safe_load(raw)
        except yaml.YAMLError as exc:
            raise WorldFileError(f"{where}: not valid YAML: {exc}") from exc
    world = _parse(_Ctx(where), data, default_name=path.stem, path=where)
    for name in required_scenarios:
        if name not in world.scenarios:
            raise WorldFileError(f"{where}: scenarios: missing required scenario '{name}'")
    return world


# ----------------------------------------------------------------------------------------------------------
# Parsing: structure and types, with the field path of every value


@dataclass(frozen=True)
class _Ctx:
    file: str

    def error(self, fieldpath: str, message: str) -> WorldFileError:
        return WorldFileError(
            f"{self.file}: {fieldpath}: {message}" if fieldpath else f"{self.file}: {message}"
        )

    def table(self, value: Any, fieldpath: str, allowed: Sequence[str], required: Sequence[str] = ()) -> dict:
        if not isinstance(value, Mapping):
            raise self.error(fieldpath, f"expected a table, got {type(value).__name__}")
        for key in value:
            if key not in allowed:
                hint = _did_you_mean(str(key), allowed)
                raise self.error(
                    _join(fieldpath, str(key)), f"unknown key.{hint} Valid keys: {', '.join(allowed)}"
                )
        for key in required:
            if key not in value:
                raise self.error(_join(fieldpath, key), "missing required field")
        return dict(value)

    def number(self, value: Any, fieldpath: str, positive: bool = False) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(fieldpath, f"expected a number, got {type(value).__name__} {value!r}")
        x = float(value)
        if not math.isfinite(x):
            raise self.error(fieldpath, f"must be finite, got {x}")
        if positive and not x > 0:
            raise self.error(fieldpath, f"must be > 0, got {x}")
        return x

    def vec3(self, value: Any, fieldpath: str, positive: bool = False) -> Vec3:
        if isinstance(value, (str, bytes)) or not isinstance(value, Sequence):
            raise self.error(fieldpath, f"expected a list of 3 numbers, got {type(value).__name__} {value!r}")
        if len(value) != 3:
            raise self.error(fieldpath, f"expected 3 numbers, got {len(value)}: {list(value)!r}")
        x, y, z = (self.number(v, f"{fieldpath}[{i}]", positive) for i, v in enumerate(value))
        return (x, y, z)

    def string(self, value: Any, fieldpath: str) -> str:
        if not isinstance(value, str):
            raise self.error(fieldpath, f"expected a string, got {type(value).__name__} {value!r}")
        return value

    def color(self, value: Any, fieldpath: str) -> Vec3:
        rgb = self.vec3(value, fieldpath)
        if not all(0.0 <= c <= 1.0 for c in rgb):
            raise self.error(fieldpath, f"color components must be in [0, 1] (linear RGB), got {list(rgb)}")
        return rgb


def _did_you_mean(name: str, choices: Any) -> str:
    close = difflib.get_close_matches(name, list(choices), n=1)
    return f" Did you mean '{close[0]}'?" if close else ""


def _join(fieldpath: str, key: str) -> str:
    return f"{fieldpath}.{key}" if fieldpath else key


_TOP_KEYS = ("name", "description", "source", "arena", "materials", "obstacles", "scenarios")
_OBSTACLE_KEYS = {
    "box": ("type", "center", "half_extents", "rpy", "material"),
    "cylinder": ("type", "center", "radius", "half_length", "rpy", "material"),
    "sphere": ("type", "center", "radius", "material"),
}
_OBSTACLE_REQUIRED = {
    "box": ("center", "half_extents"),
    "cylinder": ("center", "radius", "half_length"),
    "sphere": ("center", "radius"),
}


def _parse(ctx: _Ctx, data: Any, default_name: str, path: str) -> World:
    top = ctx.table(data, "", _TOP_KEYS)
    world = World(
        name=ctx.string(top.get("name", default_name), "name"),
        description=ctx.string(top.get("description", ""), "description"),
        source=ctx.string(top.get("source", ""), "source"),
        arena=_parse_arena(ctx, top.get("arena", {})),
        obstacles=_parse_obstacles(ctx, top.get("obstacles", [])),
        materials=_parse_materials(ctx, top.get("materials", {})),
        scenarios=_parse_scenarios(ctx, top.get("scenarios", {})),
        path=path,
    )
    _check(ctx, world)
    return world


def _parse_arena(ctx: _Ctx, value: Any) -> Arena:
    names = tuple(f.name for f in fields(Arena))
    table = ctx.table(value, "arena", names)
    kwargs: dict[str, Any] = {}
    for key, v in table.items():
        fieldpath = f"arena.{key}"
        if key.endswith("_material"):
            kwargs[key] = ctx.string(v, fieldpath)
        elif key in ("half_width_m", "wall_thickness_m"):
            kwargs[key] = ctx.number(v, fieldpath, positive=True)
        else:
            kwargs[key] = ctx.number(v, fieldpath)
    arena = Arena(**kwargs)
    if not arena.floor_z_m < 0.0:
        raise ctx.error(
            "arena.floor_z_m", f"the floor must lie below the water surface z = 0, got {arena.floor_z_m}"
        )
    if not arena.wall_top_z_m > 0.0:
        raise ctx.error("arena.wall_top_z_m", f"the walls must rise above z = 0, got {arena.wall_top_z_m}")
    return arena


def _parse_materials(ctx: _Ctx, value: Any) -> dict[str, Material]:
    if not isinstance(value, Mapping):
        raise ctx.error("materials", f"expected a table of named materials, got {type(value).__name__}")
    materials = dict(DEFAULT_MATERIALS)
    for name, spec in value.items():
        fieldpath = f"materials.{name}"
        table = ctx.table(spec, fieldpath, ("color", "texture", "color2", "scale_m"), required=("color",))
        texture = ctx.string(table.get("texture", "none"), f"{fieldpath}.texture")
        if texture not in TEXTURES:
            hint = _did_you_mean(texture, TEXTURES)
            raise ctx.error(
                f"{fieldpath}.texture", f"unknown texture '{texture}'.{hint} Valid: {', '.join(TEXTURES)}"
            )
        color2 = table.get("color2")
        materials[str(name)] = Material(
            name=str(name),
            color=ctx.color(table["color"], f"{fieldpath}.color"),
            texture=texture,
            color2=None if color2 is None else ctx.color(color2, f"{fieldpath}.color2"),
            scale_m=ctx.number(table.get("scale_m", 0.5), f"{fieldpath}.scale_m", positive=True),
        )
    return materials


def _parse_obstacles(ctx: _Ctx, value: Any) -> tuple[Primitive, ...]:
    if isinstance(value, (str, bytes, Mapping)) or not isinstance(value, Sequence):
        raise ctx.error("obstacles", f"expected a list of obstacle tables, got {type(value).__name__}")
    out: list[Primitive] = []
    for i, spec in enumerate(value):
        fieldpath = f"obstacles[{i}]"
        if not isinstance(spec, Mapping):
            raise ctx.error(fieldpath, f"expected a table, got {type(spec).__name__}")
        kind = spec.get("type")
        if "type" not in spec:
            raise ctx.error(
                f"{fieldpath}.type", f"missing; choose one of {', '.join(map(repr, _OBSTACLE_KEYS))}"
            )
        if kind not in _OBSTACLE_KEYS:
            raise ctx.error(
                f"{fieldpath}.type", f"got {kind!r}; choose one of {', '.join(map(repr, _OBSTACLE_KEYS))}"
            )
        t = ctx.table(spec, fieldpath, _OBSTACLE_KEYS[kind], _OBSTACLE_REQUIRED[kind])
        center = ctx.vec3(t["center"], f"{fieldpath}.center")
        material = ctx.string(t.get("material", "default"), f"{fieldpath}.material")
        rpy = ctx.vec3(t.get("rpy", (0.0, 0.0, 0.0)), f"{fieldpath}.rpy")
        if kind == "box":
            half = ctx.vec3(t["half_extents"], f"{fieldpath}.half_extents", positive=True)
            out.append(Box(center, half, rpy, material))
        elif kind == "cylinder":
            radius = ctx.number(t["radius"], f"{fieldpath}.radius", positive=True)
            half_length = ctx.number(t["half_length"], f"{fieldpath}.half_length", positive=True)
            out.append(Cylinder(center, radius, half_length, rpy, material))
        else:
            out.append(
                Sphere(center, ctx.number(t["radius"], f"{fieldpath}.radius", positive=True), material)
            )
    return tuple(out)


def _parse_scenarios(ctx: _Ctx, value: Any) -> dict[str, Scenario]:
    if not isinstance(value, Mapping):
        raise ctx.error("scenarios", f"expected a table of named scenarios, got {type(value).__name__}")
    out: dict[str, Scenario] = {}
    for name, spec in value.items():
        fieldpath = f"scenarios.{name}"
        if name not in SCENARIOS:
            hint = _did_you_mean(str(name), SCENARIOS)
            raise ctx.error(fieldpath, f"unknown scenario name.{hint} Valid: {', '.join(SCENARIOS)}")
        t = ctx.table(spec, fieldpath, ("start", "start_yaw", "goal"), required=("start", "goal"))
        out[name] = Scenario(
            name=name,
            start=ctx.vec3(t["start"], f"{fieldpath}.start"),
            start_yaw=ctx.number(t.get("start_yaw", 0.0), f"{fieldpath}.start_yaw"),
            goal=ctx.vec3(t["goal"], f"{fieldpath}.goal"),
        )
    return out


# ----------------------------------------------------------------------------------------------------------
# Semantic checks on the assembled world


def _check(ctx: _Ctx, world: World) -> None:
    arena = world.arena
    refs = [("arena.wall_material", arena.wall_material), ("arena.floor_material", arena.floor_material)]
    refs += [(f"obstacles[{i}].material", ob.material) for i, ob in enumerate(world.obstacles)]
    for fieldpath, name in refs:
        if name not in world.materials:
            hint = _did_you_mean(name, world.materials)
            raise ctx.error(
                fieldpath, f"undefined material '{name}'.{hint} Defined: {', '.join(sorted(world.materials))}"
            )
    for name, sc in world.scenarios.items():
        # air-water starts above the surface and ends below it; water-air the reverse.
        start_air = name == "air-water"
        for key, pos, in_air in (("start", sc.start, start_air), ("goal", sc.goal, not start_air)):
            fieldpath = f"scenarios.{name}.{key}"
            x, y, z = pos
            if max(abs(x), abs(y)) >= arena.half_width_m:
                raise ctx.error(
                    fieldpath, f"{list(pos)} lies outside the arena walls |x|, |y| < {arena.half_width_m}"
                )
            if not arena.floor_z_m < z < arena.wall_top_z_m:
                raise ctx.error(
                    fieldpath,
                    f"z = {z} lies outside the arena ({arena.floor_z_m} < z < {arena.wall_top_z_m})",
                )
            if in_air and not z > 0.0:
                raise ctx.error(fieldpath, f"a '{name}' {key} must be in the air (z > 0), got z = {z}")
            if not in_air and not z < 0.0:
                raise ctx.error(fieldpath, f"a '{name}' {key} must be under water (z < 0), got z = {z}")


__all__ = [
    "DEFAULT_MATERIALS",
    "SCENARIOS",
    "TEXTURES",
    "Arena",
    "Box",
    "Cylinder",
    "Material",
    "Primitive",
    "Scenario",
    "Sphere",
    "Vec3",
    "World",
    "list_worlds",
    "load_world",
    "rpy_to_matrix",
]
