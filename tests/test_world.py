"""World files: the shipped worlds, their scenarios' geometry, the loader's errors, and rpy_to_matrix."""

from __future__ import annotations

import dataclasses
import math
import re
import subprocess
import sys
import textwrap
from functools import cache
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from cuprl.errors import WorldFileError
from cuprl.sim.task import TaskConfig
from cuprl.sim.world import (
    DEFAULT_MATERIALS,
    MAX_FILE_BYTES,
    MAX_OBSTACLES,
    SCENARIOS,
    Box,
    Cylinder,
    Material,
    Sphere,
    World,
    list_worlds,
    load_world,
    rpy_to_matrix,
)
from cuprl.sim.world_checks import VehicleLimits, check_world

SHIPPED = ["empty", "maze", "maze-test", "pool4", "pool4-test"]
TEST_WORLDS = ["pool4-test", "maze-test"]

# Collision model (SPEC §3): centre closer than 0.62 m to an obstacle or wall surface, or z outside
# (-1.1, 4.8). SPEC §2: scenario endpoints of the test worlds keep >= 1.0 m from every surface.
COLLISION_RADIUS_M = 0.62
Z_MIN_M, Z_MAX_M = -1.1, 4.8
ENDPOINT_CLEARANCE_M = 1.0
GRID_M = 0.1


def _geometry(world: World):
    geometry = pytest.importorskip("cuprl.sim.geometry")
    return geometry.SceneGeometry.from_world(world)


def _sdf(world: World, points: np.ndarray) -> np.ndarray:
    scene = _geometry(world)
    p = torch.as_tensor(np.asarray(points, dtype=np.float64))
    return torch.cat([scene.sdf(chunk) for chunk in p.split(65536)]).numpy()  # chunks stay in cache


@cache
def _free_grid(name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return _free_grid_of(load_world(name))


def _free_grid_of(world: World) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Nodes of a GRID_M lattice whose every 6-neighbour edge is collision-free.

    The sdf is 1-Lipschitz, so a node at least COLLISION_RADIUS_M + GRID_M/2 from every surface (and
    GRID_M/2 inside the z limits) guarantees that the half-edges around it are collision-free too: a
    lattice path through free nodes is a collision-free path in the continuum.
    """
    half = world.arena.half_width_m
    xs = np.arange(-half, half + 1e-9, GRID_M)
    zs = np.arange(Z_MIN_M + GRID_M / 2, Z_MAX_M - GRID_M / 2 + 1e-9, GRID_M)
    grid = np.stack(np.meshgrid(xs, xs, zs, indexing="ij"), -1)
    free = _sdf(world, grid.reshape(-1, 3)).reshape(grid.shape[:-1]) >= COLLISION_RADIUS_M + GRID_M / 2
    return free, xs, zs


def _path_exists(world: str | World, start, goal) -> bool:
    """6-connected flood fill over the free lattice between the nodes nearest ``start`` and ``goal``."""
    free, xs, zs = _free_grid(world) if isinstance(world, str) else _free_grid_of(world)

    def node(p):
        return (
            int(np.abs(xs - p[0]).argmin()),
            int(np.abs(xs - p[1]).argmin()),
            int(np.abs(zs - p[2]).argmin()),
        )

    a, b = node(start), node(goal)
    assert free[a] and free[b], "the nodes next to start and goal must be free"
    reached = np.zeros_like(free)
    reached[a] = True
    while not reached[b]:
        grown = reached.copy()
        for axis in range(3):
            lo = [slice(None)] * 3
            hi = [slice(None)] * 3
            lo[axis], hi[axis] = slice(1, None), slice(None, -1)
            grown[tuple(lo)] |= reached[tuple(hi)]
            grown[tuple(hi)] |= reached[tuple(lo)]
        grown &= free
        if (grown == reached).all():
            return False
        reached = grown
    return True


def _scenario_cases(names):
    return [(n, s) for n in names for s in SCENARIOS]


# ---------------------------------------------------------------------------------------- shipped worlds
def test_list_worlds_names_the_five_shipped_worlds():
    assert list_worlds() == SHIPPED


@pytest.mark.parametrize("name", SHIPPED)
def test_every_shipped_world_loads_with_both_scenarios_and_default_materials(name):
    world = load_world(name)
    assert world.name == name
    assert Path(world.path).name == f"{name}.toml"
    assert set(world.scenarios) == set(SCENARIOS)
    assert set(DEFAULT_MATERIALS) <= set(world.materials)
    assert world.scenario("air-water").start[2] > 0 > world.scenario("air-water").goal[2]
    assert world.scenario("water-air").start[2] < 0 < world.scenario("water-air").goal[2]


def test_maze_matches_the_spec_poses():
    world = load_world("maze")
    assert len(world.obstacles) == 15  # 7 upright boxes, 1 pole, 3 cylinder beams, 4 box beams
    first = world.obstacles[0]
    # SPEC: (-2.0, -4.4, 2.5, 0, 0, 1.57), 1.0 x 0.5 x 5.0, extended from z = 0 down to the floor.
    assert isinstance(first, Box)
    assert first.center == (-2.0, -4.4, 1.85)
    assert first.half_extents == (0.5, 0.25, 3.15)
    assert first.rpy == (0.0, 0.0, 1.57)
    beam = world.obstacles[-1]
    assert beam.center == (0.0, 2.5, 2.4) and beam.rpy == (-3.1, 1.55, 0.0)
    assert beam.half_extents == (0.5, 0.25, 2.5)


@pytest.mark.parametrize("name", SHIPPED)
def test_vertical_obstacles_reach_from_the_floor_to_z5(name):
    world = load_world(name)
    for i, ob in enumerate(world.obstacles):
        if isinstance(ob, (Box, Cylinder)) and ob.rpy[:2] == (0.0, 0.0):
            half = ob.half_extents[2] if isinstance(ob, Box) else ob.half_length
            assert ob.center[2] - half == pytest.approx(world.arena.floor_z_m), f"obstacles[{i}]"
            assert ob.center[2] + half == pytest.approx(5.0), f"obstacles[{i}]"


def test_unknown_scenario_lists_the_world_s_scenarios():
    with pytest.raises(WorldFileError, match="air-water"):
        load_world("empty").scenario("air-air")


# ---------------------------------------------------------------------------------------- scenario geometry
@pytest.mark.parametrize(("name", "scenario"), _scenario_cases(SHIPPED))
def test_scenario_endpoints_keep_clear_of_every_surface(name, scenario):
    world = load_world(name)
    sc = world.scenario(scenario)
    clearance = _sdf(world, np.array([sc.start, sc.goal]))
    assert (clearance >= ENDPOINT_CLEARANCE_M).all(), clearance
    for p in (sc.start, sc.goal):
        assert Z_MIN_M < p[2] < Z_MAX_M


@pytest.mark.parametrize(("name", "scenario"), _scenario_cases(TEST_WORLDS))
def test_straight_flight_to_the_goal_collides_in_test_worlds(name, scenario):
    world = load_world(name)
    sc = world.scenario(scenario)
    t = np.linspace(0.0, 1.0, 1001)[:, None]
    segment = np.asarray(sc.start) * (1 - t) + np.asarray(sc.goal) * t
    p = torch.as_tensor(segment)
    assert _geometry(world).obstacle_sdf(p).min().item() < COLLISION_RADIUS_M


@pytest.mark.parametrize(("name", "scenario"), _scenario_cases(SHIPPED))
def test_a_collision_free_path_joins_start_and_goal(name, scenario):
    sc = load_world(name).scenario(scenario)
    assert _path_exists(name, sc.start, sc.goal)


def test_path_check_finds_no_path_through_a_sealing_wall(tmp_path):
    # Oracle for the flood fill: a wall across the whole arena, floor to z = 5, separates start and goal.
    # The loader refuses such a world (test_world_fuzz.py), so the wall is added after loading.
    open_world = load_world(_write(tmp_path, _BASE))
    sealed = dataclasses.replace(open_world, obstacles=(Box((0.0, 0.0, 1.85), (0.1, 5.0, 3.15)),))
    sc = open_world.scenario("air-water")
    assert not _path_exists(sealed, sc.start, sc.goal)
    assert _path_exists(open_world, sc.start, sc.goal)


# ---------------------------------------------------------------------------------------- the loader
_BASE = textwrap.dedent("""\
    name = "tiny"
    description = "a test world"
    source = "tests"

    [materials.m]
    color = [0.2, 0.4, 0.6]
    texture = "stripes"
    scale_m = 0.25

    [scenarios.air-water]
    start = [3.0, -3.0, 2.0]
    start_yaw = 1.0
    goal = [-2.5, 2.5, -0.5]
    """)

_CYLINDER = textwrap.dedent("""
    [[obstacles]]
    type = "cylinder"
    center = [0.0, 0.0, 1.85]
    radius = 0.6
    half_length = 3.15
    material = "m"
    """)


def _write(tmp_path: Path, text: str, name: str = "world.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_a_small_toml_world_loads(tmp_path):
    world = load_world(_write(tmp_path, _BASE + _CYLINDER))
    assert world.obstacles == (Cylinder((0.0, 0.0, 1.85), 0.6, 3.15, (0.0, 0.0, 0.0), "m"),)
    assert world.materials["m"] == Material("m", (0.2, 0.4, 0.6), "stripes", None, 0.25)
    assert world.scenarios["air-water"].start_yaw == 1.0
    assert set(world.scenarios) == {"air-water"}  # user worlds may omit scenarios


@pytest.mark.parametrize(
    ("text", "field", "why"),
    [
        ("descripton = 'x'\n" + _BASE, "descripton", "Did you mean 'description'"),
        (_BASE + _CYLINDER.replace("radius", "radus"), "obstacles[0].radus", "Did you mean 'radius'"),
        (_BASE + _CYLINDER.replace("radius = 0.6", "radius = -0.6"), "obstacles[0].radius", "> 0"),
        (_BASE + _CYLINDER.replace("radius = 0.6", "radius = nan"), "obstacles[0].radius", "finite"),
        (_BASE + _CYLINDER.replace("[0.0, 0.0, 1.85]", "[0.0, 1.85]"), "obstacles[0].center", "3 numbers"),
        (
            _BASE + _CYLINDER.replace("[0.0, 0.0, 1.85]", "[0.0, nan, 1.85]"),
            "obstacles[0].center[1]",
            "finite",
        ),
        (
            _BASE + _CYLINDER.replace("[0.0, 0.0, 1.85]", "[0.0, '0', 1.85]"),
            "obstacles[0].center[1]",
            "number",
        ),
        (_BASE + _CYLINDER.replace('"cylinder"', '"cone"'), "obstacles[0].type", "'sphere'"),
        (_BASE + _CYLINDER.replace('"m"', '"steel"'), "obstacles[0].material", "undefined material 'steel'"),
        (_BASE.replace('"stripes"', '"stripe"'), "materials.m.texture", "Did you mean 'stripes'"),
        (_BASE.replace("[0.2, 0.4, 0.6]", "[0.2, 1.4, 0.6]"), "materials.m.color", "[0, 1]"),
        (_BASE.replace("[scenarios.air-water]", "[scenarios.air-air]"), "scenarios.air-air", "water-air"),
        (_BASE.replace("[3.0, -3.0, 2.0]", "[3.0, -3.0, -0.2]"), "scenarios.air-water.start", "z > 0"),
        (_BASE.replace("[-2.5, 2.5, -0.5]", "[-2.5, 2.5, 0.5]"), "scenarios.air-water.goal", "z < 0"),
        (_BASE.replace("[-2.5, 2.5, -0.5]", "[-5.5, 2.5, -0.5]"), "scenarios.air-water.goal", "outside"),
        (_BASE + "[arena]\nhalf_width = 4.0\n", "arena.half_width", "Did you mean 'half_width_m'"),
        (_BASE + "[arena]\nwall_material = 'brick'\n", "arena.wall_material", "undefined material"),
        # issue 14: wrong types and sizes never reach Python unchecked
        (_BASE + _CYLINDER.replace('"cylinder"', '["cylinder"]'), "obstacles[0].type", "got list"),
        (
            _BASE + _CYLINDER.replace("radius = 0.6", "radius = " + "9" * 400),
            "obstacles[0].radius",
            "float32",
        ),
        (_BASE + _CYLINDER.replace("1.85]", "1e39]"), "obstacles[0].center[2]", "finite in float32"),
        (_BASE + _CYLINDER.replace("radius = 0.6", "radius = true"), "obstacles[0].radius", "got bool True"),
        (
            _BASE + _CYLINDER.replace("0.0, 0.0, 1.85", "0.0, false, 1.85"),
            "obstacles[0].center[1]",
            "got bool",
        ),
        (
            _BASE + _CYLINDER.replace("radius = 0.6", "radius = 1e-30"),
            "obstacles[0].radius",
            "at least 1e-06 m",
        ),
        (_BASE + "[arena]\nhalf_width_m = 3.5e38\n", "arena.half_width_m", "finite in float32"),
        (  # a key with a newline stays on the message's one line
            _BASE.replace("[materials.m]", '[materials."m\\nx"]').replace("0.2, 0.4", "0.2, 1.4"),
            "materials.'m\\nx'.color",
            "[0, 1]",
        ),
    ],
)
def test_bad_field_names_the_file_and_the_field(tmp_path, text, field, why):
    path = _write(tmp_path, text)
    with pytest.raises(WorldFileError) as err:
        load_world(path)
    message = str(err.value)
    assert str(path) in message
    assert field in message
    assert why in message
    assert "\n" not in message


def _sphere(center, radius) -> str:
    return f'[[obstacles]]\ntype = "sphere"\ncenter = {list(center)}\nradius = {radius}\n'


_RADIUS = f"{TaskConfig().collision_radius_m} m collision radius"  # the task's number, not a copy


@pytest.mark.parametrize(
    ("text", "field", "why"),
    [
        # starts and goals inside an obstacle, or within the collision radius of one or of a wall
        (
            _BASE + _sphere((3.0, -3.0, 2.0), 0.5),
            "scenarios.air-water.start",
            "lies 0.50 m inside obstacles[0]",
        ),
        (_BASE + _sphere((3.0, -3.0, 2.9), 0.5), "scenarios.air-water.start", "0.40 m from obstacles[0]"),
        (_BASE + _sphere((-2.5, 2.5, -1.1), 0.3), "scenarios.air-water.goal", "0.30 m from obstacles[0]"),
        (
            _BASE.replace("[3.0, -3.0, 2.0]", "[4.5, -3.0, 2.0]"),
            "scenarios.air-water.start",
            "from the arena wall",
        ),
        (_BASE.replace("[3.0, -3.0, 2.0]", "[3.0, -3.0, 4.75]"), "scenarios.air-water.start", "heights"),
        # a goal walled off from its start: a wall across the arena, floor to z = 5
        (
            _BASE
            + '[[obstacles]]\ntype = "box"\ncenter = [0.0, 0.0, 1.85]\nhalf_extents = [0.1, 5.0, 3.15]\n',
            "scenarios.air-water.goal",
            "can never be reached",
        ),
        # a block filling the air above the pool: no training start in the air
        (
            'name = "full"\n[[obstacles]]\ntype = "box"\ncenter = [0.0, 0.0, 2.5]\n'
            "half_extents = [5.0, 5.0, 2.0]\n",
            "obstacles",
            "no room for training starts in the air",
        ),
        ('name = "narrow"\n[arena]\nhalf_width_m = 0.9\n', "arena.half_width_m", "too small for the vehicle"),
        ('name = "shallow"\n[arena]\nfloor_z_m = -0.5\n', "arena.floor_z_m", "sink through the floor"),
    ],
)
def test_world_the_vehicle_cannot_use_is_refused_with_clearance_and_fix(tmp_path, text, field, why):
    path = _write(tmp_path, text)
    with pytest.raises(WorldFileError) as err:
        load_world(path)
    message = str(err.value)
    assert message.startswith(f"{path}: {field}: ")
    assert why in message
    assert "\n" not in message
    assert re.search(r"move it|make it|set it|remove or shrink|open a gap", message), message
    if "from" in why or "inside" in why:  # the clearance found, and the one needed
        assert _RADIUS in message and "needs" in message


@settings(max_examples=15, deadline=None, database=None)
@given(gap_m=st.floats(0.3, 2.5), at_m=st.floats(-3.0, 3.0))
def test_reachability_check_refuses_only_worlds_without_a_path(tmp_path_factory, gap_m, at_m):
    # A wall across the arena at x = 0, floor to z = 5, with a full-height gap of gap_m centred on
    # y = at_m; start and goal on either side. The continuum has a path iff gap_m > 2 x 0.62 m.
    lo, hi = at_m - gap_m / 2, at_m + gap_m / 2
    walls = (
        Box((0.0, (lo - 5.0) / 2, 1.85), (0.1, (lo + 5.0) / 2, 3.15)),
        Box((0.0, (hi + 5.0) / 2, 1.85), (0.1, (5.0 - hi) / 2, 3.15)),
    )
    open_world = load_world(_write(tmp_path_factory.mktemp("gap"), _BASE))
    world = dataclasses.replace(open_world, obstacles=walls)
    sc = world.scenario("air-water")
    try:
        check_world(world)
        refused = False
    except WorldFileError as err:
        assert "can never be reached" in str(err)
        refused = True
    if _path_exists(world, sc.start, sc.goal):  # the strict lattice oracle found a path
        assert not refused
    if gap_m < 2 * COLLISION_RADIUS_M - 0.4:  # the check's slack: half a 0.2 m cell's diagonal per side
        assert refused


def test_clearance_checks_use_the_task_s_limits(tmp_path):
    # A goal 0.30 m from a sphere: refused with the default 0.62 m radius, fine for a 0.25 m vehicle.
    path = _write(tmp_path, _BASE + _sphere((-2.5, 2.5, -1.1), 0.3))
    with pytest.raises(WorldFileError, match="collision radius"):
        load_world(path)
    small = VehicleLimits(collision_radius_m=0.25)
    world = load_world(_write(tmp_path, _BASE, "open.toml"))
    check_world(dataclasses.replace(world, obstacles=(Sphere((-2.5, 2.5, -1.1), 0.3),)), small)


def test_vehicle_limits_default_to_the_task_s_defaults():
    # world_checks cannot import cuprl.sim.task (it imports the world: a cycle), so it keeps a copy.
    assert VehicleLimits() == VehicleLimits.from_task(TaskConfig())


def test_deep_nesting_is_refused_in_both_formats(tmp_path):
    deep = "[" * 20000 + "]" * 20000
    for name, text in [
        ("deep.toml", f"name = {deep}\n"),
        ("deep.yaml", f"name: {deep}\n"),
        ("block.yaml", "name:\n  " + "- " * 20000 + "x\n"),
    ]:
        path = _write(tmp_path, text, name)
        with pytest.raises(WorldFileError, match="nest") as err:
            load_world(path)
        assert str(err.value).startswith(str(path)) and "\n" not in str(err.value)


def test_yaml_refuses_a_repeated_key_with_its_position_as_toml_does(tmp_path):
    scenario = "  air-water:\n    start: [3.0, -3.0, 2.0]\n    goal: [-2.5, 2.5, -0.5]\n"
    twice = "name: t\nscenarios:\n" + scenario + scenario
    radius = "name: t\nobstacles:\n  - type: sphere\n    center: [0, 0, 0]\n    radius: 1\n    radius: 2\n"
    for text, key, line in [(twice, "air-water", 6), (radius, "radius", 6)]:
        path = _write(tmp_path, text, "world.yaml")
        with pytest.raises(WorldFileError) as err:
            load_world(path)
        assert re.fullmatch(
            rf"{re.escape(str(path))}:{line}:\d+: not valid YAML: duplicate key '{key}'.*", str(err.value)
        )
    toml_twice = _BASE + _CYLINDER.replace("radius = 0.6", "radius = 0.6\nradius = 0.7")
    with pytest.raises(WorldFileError, match="not valid TOML"):
        load_world(_write(tmp_path, toml_twice))


def test_yaml_merge_keys_still_override(tmp_path):
    # `<<` is YAML's own "copy and override": not a repeated key.
    text = (
        "name: t\nobstacles:\n  - &pillar {type: sphere, center: [0, 0, 1], radius: 0.5}\n"
        "  - {<<: *pillar, center: [1.5, 1.5, 1]}\n"
    )
    world = load_world(_write(tmp_path, text, "world.yaml"))
    assert [ob.center for ob in world.obstacles] == [(0.0, 0.0, 1.0), (1.5, 1.5, 1.0)]


@pytest.mark.parametrize("suffix", [".toml", ".yaml", ".yml"])
@pytest.mark.parametrize("text", ["", "# only a comment\n", "\n\n"])
def test_an_empty_world_file_is_refused_in_every_format(tmp_path, suffix, text):
    path = _write(tmp_path, text, f"world{suffix}")
    with pytest.raises(WorldFileError, match="the world file is empty; a minimal world") as err:
        load_world(path)
    assert str(err.value).startswith(str(path))


@pytest.mark.parametrize("suffix", [".toml", ".yaml"])
def test_a_byte_order_mark_is_accepted(tmp_path, suffix):
    text = _BASE if suffix == ".toml" else yaml.safe_dump({"name": "tiny", "scenarios": {}})
    plain = load_world(_write(tmp_path, text, f"plain{suffix}"))
    bom = tmp_path / f"bom{suffix}"
    bom.write_bytes(b"\xef\xbb\xbf" + text.encode("utf-8"))
    assert dataclasses.replace(load_world(bom), path=plain.path) == plain


def test_a_directory_is_named_as_a_directory(tmp_path):
    (tmp_path / "looks.toml").mkdir()
    for path in (tmp_path, tmp_path / "looks.toml", f"{tmp_path}/"):
        with pytest.raises(WorldFileError, match="is a directory, not a world file"):
            load_world(path)


def test_too_many_primitives_are_refused_with_the_limit(tmp_path):
    spheres = "".join(
        _sphere((0.01 * (i % 100), 4.5, -1.0 + 0.001 * i), 0.001) for i in range(MAX_OBSTACLES + 1)
    )
    path = _write(tmp_path, 'name = "crowd"\n' + spheres)
    with pytest.raises(
        WorldFileError, match=f"{MAX_OBSTACLES + 1} primitives exceed the limit of {MAX_OBSTACLES}"
    ):
        load_world(path)


def test_an_oversized_file_is_refused_without_reading_it(tmp_path):
    path = tmp_path / "huge.toml"
    with path.open("wb") as f:
        f.truncate(MAX_FILE_BYTES + 1)  # sparse: nothing written
    with pytest.raises(WorldFileError, match="world files are limited to 8 MiB"):
        load_world(path)


def test_worlds_load_without_torch():
    code = "import sys, cuprl.sim.world as w; w.load_world('maze'); assert 'torch' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True)


def test_unparsable_toml_names_the_file_line_and_column(tmp_path):
    path = _write(tmp_path, _BASE + "radius = = 3\n")
    with pytest.raises(WorldFileError) as err:
        load_world(path)
    line = len(_BASE.splitlines()) + 1
    assert str(err.value) == f"{path}:{line}:10: not valid TOML: Invalid value"


def test_unparsable_yaml_names_the_file_line_and_column_on_one_line(tmp_path):
    path = _write(tmp_path, "name: [unclosed\n", "world.yaml")
    with pytest.raises(WorldFileError) as err:
        load_world(path)
    message = str(err.value)
    assert message.startswith(f"{path}:2:1: not valid YAML: ")
    assert "flow sequence at line 1, column 7" in message and "\n" not in message


def test_missing_file_names_the_file(tmp_path):
    path = tmp_path / "nowhere.toml"
    with pytest.raises(WorldFileError, match="not found") as err:
        load_world(path)
    assert str(path) in str(err.value)


def test_unknown_world_name_lists_the_shipped_worlds():
    with pytest.raises(WorldFileError) as err:
        load_world("pool5")
    message = str(err.value)
    assert "pool5" in message and "Did you mean 'pool4'" in message
    assert all(name in message for name in SHIPPED)


def test_yaml_world_loads_like_the_same_toml_world(tmp_path):
    toml_world = load_world(_write(tmp_path, _BASE + _CYLINDER))
    data = {
        "name": "tiny",
        "description": "a test world",
        "source": "tests",
        "materials": {"m": {"color": [0.2, 0.4, 0.6], "texture": "stripes", "scale_m": 0.25}},
        "obstacles": [
            {"type": "cylinder", "center": [0, 0, 1.85], "radius": 0.6, "half_length": 3.15, "material": "m"}
        ],
        "scenarios": {"air-water": {"start": [3, -3, 2], "start_yaw": 1, "goal": [-2.5, 2.5, -0.5]}},
    }
    for suffix in ("yaml", "yml"):
        yaml_world = load_world(_write(tmp_path, yaml.safe_dump(data), f"world.{suffix}"))
        assert dataclasses.replace(yaml_world, path=toml_world.path) == toml_world


def test_unset_second_color_is_a_darker_first_color():
    assert Material("m", (0.5, 1.0, 0.0)).secondary_color == pytest.approx((0.3, 0.6, 0.0))
    assert Material("m", (0.5, 1.0, 0.0), color2=(0.1, 0.2, 0.3)).secondary_color == (0.1, 0.2, 0.3)


# ---------------------------------------------------------------------------------------- rpy_to_matrix
def _rx(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _ry(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _rz(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


_angle = st.floats(-2 * math.pi, 2 * math.pi, allow_nan=False)


@given(_angle, _angle, _angle)
def test_rpy_matrix_is_a_rotation_composed_yaw_pitch_roll(roll, pitch, yaw):
    r = rpy_to_matrix((roll, pitch, yaw))
    np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(r) == pytest.approx(1.0)
    np.testing.assert_allclose(r, _rz(yaw) @ _ry(pitch) @ _rx(roll), atol=1e-12)


def test_rpy_matrix_matches_elementary_rotations():
    a = 0.3
    np.testing.assert_allclose(rpy_to_matrix((a, 0, 0)), _rx(a), atol=1e-15)
    np.testing.assert_allclose(rpy_to_matrix((0, a, 0)), _ry(a), atol=1e-15)
    np.testing.assert_allclose(rpy_to_matrix((0, 0, a)), _rz(a), atol=1e-15)
    # Right-handed, local -> world: yaw pi/2 turns local x to world y; pitch pi/2 lays local z along world x.
    np.testing.assert_allclose(rpy_to_matrix((0, 0, math.pi / 2)) @ [1, 0, 0], [0, 1, 0], atol=1e-15)
    np.testing.assert_allclose(rpy_to_matrix((0, math.pi / 2, 0)) @ [0, 0, 1], [1, 0, 0], atol=1e-15)


def test_rpy_matrix_broadcasts_over_leading_dims():
    rpy = np.random.default_rng(0).uniform(-3, 3, size=(4, 5, 3))
    batched = rpy_to_matrix(rpy)
    assert batched.shape == (4, 5, 3, 3)
    np.testing.assert_allclose(batched[2, 3], rpy_to_matrix(rpy[2, 3]))
