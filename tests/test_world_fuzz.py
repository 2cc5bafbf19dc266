"""World files under fuzzing (issue 14): whatever a world document holds, in TOML or YAML, valid or broken,
``load_world`` returns a World or raises a one-line WorldFileError naming the file; never another
exception, never a hang. Plus the loader's numpy distances against the simulator's torch geometry."""

from __future__ import annotations

import dataclasses
import math
import re
from datetime import timedelta

import numpy as np
import pytest
import torch
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cuprl.errors import WorldFileError
from cuprl.sim.geometry import SceneGeometry
from cuprl.sim.world import Box, Cylinder, Sphere, World, load_world
from cuprl.sim.world_checks import _Packed

# Bounded: ~300 loads in all, each well under the deadline.
FUZZ = settings(
    max_examples=150,
    deadline=timedelta(seconds=5),
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)

# ---------------------------------------------------------------------------------------- documents
BIG_INT = st.integers(10**300, 10**400) | st.integers(-(10**400), -(10**300))
JUNK = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**6), 10**6),
    BIG_INT,
    st.floats(allow_nan=True, allow_infinity=True),  # 1e39 and 1e308 among them
    st.sampled_from([1e39, -1e39, 3.4e38, 1e-40, 0.0, -0.0, float("nan"), float("inf")]),
    st.text(max_size=8),
    st.lists(st.integers(-3, 3), max_size=4),
    st.dictionaries(st.text(max_size=4), st.integers(-3, 3), max_size=2),
    st.recursive(st.integers(-3, 3), lambda inner: st.lists(inner, max_size=2), max_leaves=6),
)


COORD = st.floats(-6.0, 6.0)
SIZE = st.floats(0.01, 3.0) | st.sampled_from([1e-5, 1e30, 3.4e38])
ANGLE = st.floats(-7.0, 7.0)
UNIT = st.floats(0.0, 1.0)


def _vec3(component: st.SearchStrategy) -> st.SearchStrategy:
    return st.lists(component, min_size=3, max_size=3)


@st.composite
def _table(draw, required: dict[str, st.SearchStrategy], optional: dict[str, st.SearchStrategy]) -> dict:
    out = {key: draw(value) for key, value in required.items()}
    out.update({key: draw(value) for key, value in optional.items() if draw(st.booleans())})
    return out


OBSTACLES = {
    "box": ({"center": _vec3(COORD), "half_extents": _vec3(SIZE)}, {"rpy": _vec3(ANGLE)}),
    "cylinder": ({"center": _vec3(COORD), "radius": SIZE, "half_length": SIZE}, {"rpy": _vec3(ANGLE)}),
    "sphere": ({"center": _vec3(COORD), "radius": SIZE}, {}),
}


def _obstacle() -> st.SearchStrategy:
    def one(kind: str) -> st.SearchStrategy:
        required, optional = OBSTACLES[kind]
        extra = {"material": st.sampled_from(["default", "m", "wall"])}
        return _table({"type": st.just(kind), **required}, {**optional, **extra})

    return st.sampled_from(sorted(OBSTACLES)).flatmap(one)


AIR_Z, WATER_Z = st.floats(0.1, 5.0), st.floats(-1.5, -0.1)
SCENARIO_Z = {"air-water": (AIR_Z, WATER_Z), "water-air": (WATER_Z, AIR_Z)}


def _scenario(name: str) -> st.SearchStrategy:
    start_z, goal_z = SCENARIO_Z[name]
    xy = st.floats(-5.0, 5.0)
    return _table(
        {"start": st.tuples(xy, xy, start_z).map(list), "goal": st.tuples(xy, xy, goal_z).map(list)},
        {"start_yaw": ANGLE},
    )


ARENA = {
    "half_width_m": st.floats(0.5, 12.0),
    "wall_thickness_m": SIZE,
    "wall_top_z_m": st.floats(0.5, 8.0),
    "floor_z_m": st.floats(-3.0, -0.5),
    "wall_material": st.sampled_from(["wall", "m"]),
}
MATERIAL = (
    {"color": _vec3(UNIT)},
    {
        "texture": st.sampled_from(["none", "checker", "stripes", "noise"]),
        "color2": _vec3(UNIT),
        "scale_m": SIZE,
    },
)


def valid_documents() -> st.SearchStrategy:
    """Documents whose every field has the right type and range (the world may still be refused)."""
    return _table(
        {},
        {
            "name": st.text(max_size=10),
            "description": st.text(max_size=10),
            "source": st.text(max_size=10),
            "arena": _table({}, ARENA),
            "materials": st.dictionaries(st.sampled_from(["m", "wall", "x"]), _table(*MATERIAL), max_size=2),
            "obstacles": st.lists(_obstacle(), max_size=4),
            "scenarios": st.lists(st.sampled_from(sorted(SCENARIO_Z)), unique=True).flatmap(
                lambda names: st.fixed_dictionaries({n: _scenario(n) for n in names})
            ),
        },
    )


def _places(value, into: list) -> list:
    """Every (container, key) of a document, depth first: the places a mutation can hit."""
    items = value.items() if isinstance(value, dict) else enumerate(value) if isinstance(value, list) else ()
    for key, child in items:
        into.append((value, key))
        _places(child, into)
    return into


@st.composite
def documents(draw) -> dict:
    """A valid document with 0-3 mutations: a value replaced by anything, a key dropped or added, deep
    nesting."""
    doc = draw(valid_documents())
    for _ in range(draw(st.integers(0, 3))):
        places = _places(doc, [])
        action = draw(st.sampled_from(["replace", "drop", "add", "nest"]))
        if action == "add" or not places:
            container = draw(st.sampled_from([doc] + [c for c, _ in places if isinstance(c, dict)]))
            container[draw(st.text(max_size=6))] = draw(JUNK)
            continue
        container, key = draw(st.sampled_from(places))
        if action == "replace":
            container[key] = draw(JUNK)
        elif action == "drop":
            del container[key]
        else:  # nesting far deeper than a world's (see _NESTED)
            container[key] = f"@@nest{draw(st.integers(2, 30000))}@@"
    return doc


# A placeholder the writers replace by `depth` nested flow lists, the same text in TOML and YAML (the
# emitters would recurse as deep as the nesting).
_NESTED = re.compile(r"""["']?@@nest(\d+)@@["']?""")


def _expand_nesting(text: str) -> str:
    return _NESTED.sub(lambda m: "[" * int(m[1]) + "1.0" + "]" * int(m[1]), text)


# ---------------------------------------------------------------------------------------- writers
def to_toml(doc: dict) -> str:
    """A TOML text for ``doc``: one line per top-level key, inline tables and arrays below it.

    TOML has no null; None becomes an empty inline table (a wrong type, which is what it is for).
    """
    return _expand_nesting("".join(f"{_toml_key(k)} = {_toml_value(v)}\n" for k, v in doc.items()))


def _toml_key(key) -> str:
    return _toml_string(str(key))


def _toml_string(text: str) -> str:
    """A TOML basic string: quote, backslash and control characters escaped, the rest as is."""
    out = []
    for c in text:
        if c in '\\"':
            out.append("\\" + c)
        elif ord(c) < 0x20 or ord(c) == 0x7F:
            out.append(f"\\u{ord(c):04x}")
        else:
            out.append(c)
    return '"' + "".join(out) + '"'


def _toml_value(v) -> str:
    if v is None:
        return "{}"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, str):
        return _toml_string(v)
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_toml_key(k)} = {_toml_value(x)}" for k, x in v.items()) + "}"
    return "[" + ", ".join(_toml_value(x) for x in v) + "]"


def to_yaml(doc: dict) -> str:
    return _expand_nesting(yaml.safe_dump(doc, sort_keys=False))


WRITERS = {".toml": to_toml, ".yaml": to_yaml}


# ---------------------------------------------------------------------------------------- the contract
@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    return tmp_path_factory.mktemp("fuzz")


def _loads_or_refuses(path) -> World | None:
    """The contract: a World, or a one-line WorldFileError naming the file. Anything else fails."""
    try:
        return load_world(path)
    except WorldFileError as err:
        message = str(err)
        assert "\n" not in message and "\r" not in message, message
        assert message.startswith(str(path)), message
        return None


@FUZZ
@given(doc=documents(), suffix=st.sampled_from(sorted(WRITERS)))
def test_generated_world_documents_load_or_raise_world_file_error(workdir, doc, suffix):
    path = workdir / f"world{suffix}"
    path.write_text(WRITERS[suffix](doc), encoding="utf-8", errors="surrogatepass")
    world = _loads_or_refuses(path)
    if world is not None:  # what loads is what the simulator can use
        assert all(math.isfinite(c) for ob in world.obstacles for c in ob.center)


@settings(FUZZ, max_examples=100)
@given(
    doc=documents(),
    suffix=st.sampled_from(sorted(WRITERS)),
    at=st.integers(0, 400),
    cut=st.integers(0, 20),
    insert=st.text(max_size=6) | st.sampled_from(["[" * 20000, "\ufeff", "\n-", ":", "{", "\x00", "\t"]),
)
def test_mangled_world_text_loads_or_raises_world_file_error(workdir, doc, suffix, at, cut, insert):
    text = WRITERS[suffix](doc)
    at = min(at, len(text))
    path = workdir / f"mangled{suffix}"
    path.write_text(text[:at] + insert + text[at + cut :], encoding="utf-8", errors="surrogatepass")
    _loads_or_refuses(path)


@settings(FUZZ, max_examples=60)
@given(data=st.binary(max_size=64), suffix=st.sampled_from([".toml", ".yaml", ".yml"]))
def test_arbitrary_bytes_load_or_raise_world_file_error(workdir, data, suffix):
    path = workdir / f"bytes{suffix}"
    path.write_bytes(data)
    _loads_or_refuses(path)


# ---------------------------------------------------------------------------------------- distances
def _primitives() -> st.SearchStrategy:
    center = st.tuples(*[st.floats(-3.0, 3.0)] * 3)
    size = st.floats(0.05, 2.0)
    rpy = st.tuples(*[st.floats(-3.2, 3.2)] * 3)
    return st.one_of(
        st.builds(Box, center, st.tuples(size, size, size), rpy),
        st.builds(Cylinder, center, size, size, rpy),
        st.builds(Sphere, center, size),
    )


@settings(max_examples=60, deadline=None, database=None)
@given(prims=st.lists(_primitives(), min_size=1, max_size=4), seed=st.integers(0, 2**16))
def test_loader_distances_match_the_simulator_geometry(prims, seed):
    # Oracle: cuprl.sim.geometry's torch signed distance, which the simulator collides with.
    world = dataclasses.replace(load_world("empty"), obstacles=tuple(prims))
    points = np.random.default_rng(seed).uniform(-4.0, 4.0, size=(64, 3))
    packed = _Packed.of(world)
    truth = SceneGeometry.from_world(world).obstacle_sdf(torch.as_tensor(points)).numpy()
    np.testing.assert_allclose(packed.sdf_all(points).min(1), truth, atol=1e-9)
    # The lattice version culls primitives far from a node: exact up to its cutoff, capped beyond.
    axes = (np.linspace(-4, 4, 9), np.linspace(-4, 4, 7), np.linspace(-1, 4, 6))
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1)
    exact = SceneGeometry.from_world(world).obstacle_sdf(torch.as_tensor(grid)).numpy()
    np.testing.assert_allclose(packed.lattice_sdf(axes, cutoff=0.8), np.minimum(exact, 0.8), atol=1e-9)
