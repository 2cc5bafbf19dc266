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

Every error is a :class:`~cuprl.errors.WorldFileError` on one line naming the file, the field path
(``obstacles[3].radius``) and what is wrong; parse errors give ``file:line:col``. Both formats follow
the same rules (issue 14):

- A leading UTF-8 byte-order mark is accepted and ignored. An empty document (nothing, or only
  comments) is refused: a minimal world is ``name = "..."``.
- A key given twice in one table is refused (TOML's rule; the YAML loader refuses it too).
- Numbers are ints or floats, never booleans, and must be finite in float32, the simulator's dtype
  (``|x| <= FLOAT32_MAX``); sizes must be at least ``MIN_LENGTH_M``.
- At most ``MAX_OBSTACLES`` primitives, and files of at most ``MAX_FILE_BYTES``: the renderer tests
  every primitive for every ray, so load-and-render time grows linearly with their number
  (docs/benchmarks.md, "World loading at scale").
- A world the vehicle cannot use is refused: see :mod:`cuprl.sim.world_checks` (scenario starts and
  goals clear of every surface, goals reachable, room for training starts, an arena that fits).
"""

from __future__ import annotations

import functools
import os
import re
import stat
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from cuprl.errors import ShapeError, WorldFileError
from cuprl.sim.world_checks import (
    FLOAT32_MAX,
    KINDS,
    MIN_LENGTH_M,
    FieldChecker,
    check_world,
    did_you_mean,
    join_path,
    one_line,
    show,
    type_name,
)

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10
    import tomli as tomllib  # type: ignore[no-redef]

Vec3 = tuple[float, float, float]

TEXTURES = ("none", "checker", "stripes", "noise")
SCENARIOS = ("air-water", "water-air")
_SUFFIXES = (".toml", ".yaml", ".yml")

MAX_OBSTACLES = 5000
"""Most primitives a world may have. Chosen by measurement (ours, docs/benchmarks.md "World loading at
scale"): on the 2-core CI CPU, loading a world and rendering one 8 x 8 view took ~9 s at this limit and
~18 s at 10^4 primitives, ~90 % of it the render (~1.6 ms per primitive per view: the renderer tests
every primitive for every ray). A training step renders every env's view, so far fewer primitives are
practical to train with."""
MAX_FILE_BYTES = 8 * 1024 * 1024
"""Largest world file read, bytes (ours): ~15x a file of ``MAX_OBSTACLES`` primitives, so that a huge
file is refused at once instead of being parsed for minutes."""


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

    def obstacle_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The obstacles as arrays, P = ``len(obstacles)``: ``(kind, center, rot, size)``.

        kind: (P,) int64 index into ``KINDS``; center: (P, 3) m; rot: (P, 3, 3) local->world
        (:func:`rpy_to_matrix`); size: (P, 3) m: box half extents, cylinder (radius, half_length, 0),
        sphere (radius, 0, 0). All float64.
        """
        n = len(self.obstacles)
        kind = np.empty(n, dtype=np.int64)
        center = np.empty((n, 3))
        size = np.zeros((n, 3))
        rpy = np.zeros((n, 3))
        for i, ob in enumerate(self.obstacles):
            center[i] = ob.center
            if isinstance(ob, Box):
                kind[i], size[i], rpy[i] = KINDS.index("box"), ob.half_extents, ob.rpy
            elif isinstance(ob, Cylinder):
                kind[i], size[i, :2], rpy[i] = KINDS.index("cylinder"), (ob.radius, ob.half_length), ob.rpy
            else:
                kind[i], size[i, 0] = KINDS.index("sphere"), ob.radius
        return kind, center, rpy_to_matrix(rpy).reshape(n, 3, 3), size

    def scenario(self, name: str) -> Scenario:
        """The scenario ``name``; WorldFileError naming the ones this world has otherwise."""
        if name not in self.scenarios:
            raise WorldFileError(
                one_line(
                    f"{self.path}: world '{self.name}' has no scenario '{name}'; "
                    f"it has: {', '.join(sorted(self.scenarios)) or 'none'}"
                )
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
        raise ShapeError(f"rpy must have shape (..., 3), got {a.shape}")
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
        hint = did_you_mean(text, shipped)
        raise WorldFileError(
            one_line(
                f"unknown world '{text}'.{hint} Shipped worlds: {', '.join(shipped)}; "
                "or pass a path to a .toml/.yaml/.yml world file"
            )
        )
    return _load_file(Path(text), required_scenarios=())


def _load_file(path: Path, required_scenarios: Sequence[str]) -> World:
    where = one_line(str(path))
    data = _read_document(path, where)
    world = _parse(FieldChecker(where), data, default_name=path.stem, path=str(path))
    for name in required_scenarios:
        if name not in world.scenarios:
            raise WorldFileError(f"{where}: scenarios: missing required scenario '{name}'")
    return world


def _read_document(path: Path, where: str) -> Any:
    """The parsed TOML/YAML document of ``path``, or a one-line WorldFileError."""
    if path.is_dir():
        raise WorldFileError(
            f"{where}: is a directory, not a world file; "
            "pass a .toml, .yaml or .yml file (e.g. one inside it)"
        )
    if path.suffix not in _SUFFIXES:
        raise WorldFileError(
            f"{where}: unsupported world file type '{one_line(path.suffix)}'; use .toml, .yaml or .yml"
        )
    try:
        status = path.stat()
    except FileNotFoundError:
        raise WorldFileError(f"{where}: world file not found") from None
    except (OSError, ValueError) as exc:  # ValueError: a NUL in the path
        raise WorldFileError(f"{where}: cannot read world file: {one_line(str(exc))}") from exc
    if not stat.S_ISREG(status.st_mode):  # a FIFO would block the read forever
        raise WorldFileError(f"{where}: not a regular file (a device, socket or pipe); pass a world file")
    if status.st_size > MAX_FILE_BYTES:
        raise WorldFileError(
            f"{where}: the file is {status.st_size / 2**20:.1f} MiB; world files are limited to "
            f"{MAX_FILE_BYTES / 2**20:.0f} MiB (and {MAX_OBSTACLES} obstacles)"
        )
    try:
        # utf-8-sig: a leading byte-order mark (as some Windows editors write) is accepted and dropped.
        raw = path.read_bytes().decode("utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise WorldFileError(f"{where}: cannot read world file: {one_line(str(exc))}") from exc
    fmt = "TOML" if path.suffix == ".toml" else "YAML"
    try:
        data = _parse_toml(raw, where) if fmt == "TOML" else _parse_yaml(raw, where)
    except WorldFileError:
        raise
    except RecursionError:
        raise WorldFileError(
            f"{where}: not valid {fmt}: lists or tables nested too deeply for the parser; "
            "a world nests at most 3 levels"
        ) from None
    except ValueError as exc:  # e.g. an integer of more than 4300 digits, an impossible date
        if "integer string conversion" in str(exc):
            reason = "an integer has more than 4300 digits; numbers must be finite in float32 (|x| <= 3.4e38)"
        else:
            reason = one_line(str(exc))
        raise WorldFileError(f"{where}: not valid {fmt}: {reason}") from exc
    if data is None or (isinstance(data, Mapping) and not data):
        raise WorldFileError(
            f"{where}: the world file is empty; a minimal world (an arena without obstacles) is "
            + ('name = "my-world"' if fmt == "TOML" else "name: my-world")
        )
    return data


_TOML_POSITION = re.compile(r"^(.*) \(at line (\d+), column (\d+)\)$")


def _parse_toml(raw: str, where: str) -> Any:
    try:
        return tomllib.loads(raw)
    except tomllib.TOMLDecodeError as exc:
        text = one_line(str(exc))
        match = _TOML_POSITION.match(text)
        if match:
            problem, line, col = match.groups()
            raise WorldFileError(f"{where}:{line}:{col}: not valid TOML: {problem}") from exc
        raise WorldFileError(f"{where}: not valid TOML: {text}") from exc


def _parse_yaml(raw: str, where: str) -> Any:
    import yaml

    try:
        return yaml.load(raw, Loader=_yaml_loader())  # a SafeLoader subclass: no arbitrary objects
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        problem = exc.problem or exc.context or "invalid document"
        if exc.context and exc.problem and exc.context_mark is not None and exc.context_mark != mark:
            cm = exc.context_mark
            problem += f" ({exc.context} at line {cm.line + 1}, column {cm.column + 1})"
        at = f"{where}:{mark.line + 1}:{mark.column + 1}" if mark is not None else where
        raise WorldFileError(f"{at}: not valid YAML: {one_line(problem)}") from exc
    except yaml.YAMLError as exc:
        raise WorldFileError(f"{where}: not valid YAML: {one_line(str(exc))}") from exc


@functools.cache
def _yaml_loader() -> type:
    """yaml's safe loader (the C one where built) refusing repeated keys, as TOML does."""
    import yaml

    base = getattr(yaml, "CSafeLoader", yaml.SafeLoader)

    class StrictSafeLoader(base):  # type: ignore[misc, valid-type]
        def construct_mapping(self, node, deep=False):
            if isinstance(node, yaml.MappingNode):
                seen: dict[Any, Any] = {}
                for key_node, _ in node.value:
                    if key_node.tag == "tag:yaml.org,2002:merge":
                        continue  # `<<: *base` merges, and explicit keys override it: YAML's own rule
                    key = self.construct_object(key_node, deep=True)
                    try:
                        first = seen.setdefault(key, key_node)
                    except TypeError:
                        continue  # an unhashable key: the base loader refuses it
                    if first is not key_node:
                        raise yaml.constructor.ConstructorError(
                            "while constructing a mapping",
                            node.start_mark,
                            f"duplicate key {show(key)} (first given on line {first.start_mark.line + 1}); "
                            "give each key once",
                            key_node.start_mark,
                        )
            return super().construct_mapping(node, deep)

    return StrictSafeLoader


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


def _parse(ctx: FieldChecker, data: Any, default_name: str, path: str) -> World:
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


def _parse_arena(ctx: FieldChecker, value: Any) -> Arena:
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


def _parse_materials(ctx: FieldChecker, value: Any) -> dict[str, Material]:
    materials = dict(DEFAULT_MATERIALS)
    for name, spec in ctx.named(value, "materials", "material").items():
        fieldpath = join_path("materials", name)
        table = ctx.table(spec, fieldpath, ("color", "texture", "color2", "scale_m"), required=("color",))
        texture = ctx.string(table.get("texture", "none"), f"{fieldpath}.texture")
        if texture not in TEXTURES:
            hint = did_you_mean(texture, TEXTURES)
            raise ctx.error(
                f"{fieldpath}.texture",
                f"unknown texture {show(texture)}.{hint} Valid: {', '.join(TEXTURES)}",
            )
        color2 = table.get("color2")
        materials[name] = Material(
            name=name,
            color=ctx.color(table["color"], f"{fieldpath}.color"),
            texture=texture,
            color2=None if color2 is None else ctx.color(color2, f"{fieldpath}.color2"),
            scale_m=ctx.number(table.get("scale_m", 0.5), f"{fieldpath}.scale_m", positive=True),
        )
    return materials


def _parse_obstacles(ctx: FieldChecker, value: Any) -> tuple[Primitive, ...]:
    if isinstance(value, (str, bytes, Mapping)) or not isinstance(value, Sequence):
        raise ctx.error(
            "obstacles", f"expected a list of obstacle tables, got {type_name(value)} {show(value)}"
        )
    if len(value) > MAX_OBSTACLES:
        raise ctx.error(
            "obstacles",
            f"{len(value)} primitives exceed the limit of {MAX_OBSTACLES}: the renderer tests every "
            "primitive for every ray, ~1.6 ms per primitive per view on a CPU (docs/benchmarks.md, "
            "'World loading at scale'); merge small primitives into larger ones or drop some",
        )
    kinds = ", ".join(map(repr, _OBSTACLE_KEYS))
    out: list[Primitive] = []
    for i, spec in enumerate(value):
        fieldpath = f"obstacles[{i}]"
        if not isinstance(spec, Mapping):
            raise ctx.error(fieldpath, f"expected a table, got {type_name(spec)} {show(spec)}")
        if "type" not in spec:
            raise ctx.error(f"{fieldpath}.type", f"missing; choose one of {kinds}")
        kind = spec["type"]
        if not isinstance(kind, str) or kind not in _OBSTACLE_KEYS:
            got = f"{type_name(kind)} {show(kind)}" if not isinstance(kind, str) else show(kind)
            raise ctx.error(f"{fieldpath}.type", f"got {got}; choose one of {kinds}")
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


def _parse_scenarios(ctx: FieldChecker, value: Any) -> dict[str, Scenario]:
    out: dict[str, Scenario] = {}
    for name, spec in ctx.named(value, "scenarios", "scenario").items():
        fieldpath = join_path("scenarios", name)
        if name not in SCENARIOS:
            hint = did_you_mean(name, SCENARIOS)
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


def _check(ctx: FieldChecker, world: World) -> None:
    """References and media here; whether the vehicle can use the world in :mod:`.world_checks`."""
    arena = world.arena
    refs = [("arena.wall_material", arena.wall_material), ("arena.floor_material", arena.floor_material)]
    refs += [(f"obstacles[{i}].material", ob.material) for i, ob in enumerate(world.obstacles)]
    for fieldpath, name in refs:
        if name not in world.materials:
            hint = did_you_mean(name, world.materials)
            raise ctx.error(
                fieldpath,
                f"undefined material {show(name)}.{hint} Defined: {', '.join(sorted(world.materials))}",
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
    check_world(world)


__all__ = [
    "DEFAULT_MATERIALS",
    "FLOAT32_MAX",
    "MAX_FILE_BYTES",
    "MAX_OBSTACLES",
    "MIN_LENGTH_M",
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
