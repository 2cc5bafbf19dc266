"""Helpers for the typed, frozen configuration dataclasses.

Every physical or learning parameter lives in a frozen dataclass. ``from_dict`` builds one from plain
data (a TOML table, ``--set`` overrides) and rejects unknown keys, naming the valid ones.
"""

from __future__ import annotations

import dataclasses
import difflib
import typing
from collections.abc import Mapping
from typing import Any, TypeVar

from cuprl.errors import ConfigError

T = TypeVar("T")


def from_dict(cls: type[T], data: Mapping[str, Any], where: str = "config") -> T:
    """Build the frozen dataclass ``cls`` from ``data``; nested dataclass fields take nested mappings.

    Raises:
        ConfigError: on an unknown key (with the closest valid name) or a value of the wrong kind.
    """
    if not isinstance(data, Mapping):
        raise ConfigError(f"{where}: expected a table of keys, got {type(data).__name__}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    hints = typing.get_type_hints(cls)
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        if key not in fields:
            close = difflib.get_close_matches(key, fields, n=1)
            hint = f" Did you mean '{close[0]}'?" if close else ""
            raise ConfigError(f"{where}: unknown key '{key}'.{hint} Valid keys: {', '.join(sorted(fields))}")
        hint_t = hints[key]
        if dataclasses.is_dataclass(hint_t) and isinstance(value, Mapping):
            value = from_dict(hint_t, value, f"{where}.{key}")
        elif isinstance(value, list) and _is_tuple(hint_t):  # JSON and TOML give lists
            value = _as_tuples(value)
        kwargs[key] = value
    try:
        return cls(**kwargs)
    except ConfigError:
        raise
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{where}: {exc}") from exc


def _is_tuple(hint: Any) -> bool:
    if typing.get_origin(hint) is tuple:
        return True
    return any(_is_tuple(h) for h in typing.get_args(hint)) if typing.get_origin(hint) is not None else False


def _as_tuples(value: Any) -> Any:
    return tuple(_as_tuples(v) for v in value) if isinstance(value, list) else value


def replace(obj: T, where: str = "config", **changes: Any) -> T:
    """``dataclasses.replace`` with the unknown-key check of :func:`from_dict`."""
    merged = {f.name: getattr(obj, f.name) for f in dataclasses.fields(obj)}
    for key in changes:
        if key not in merged:
            close = difflib.get_close_matches(key, merged, n=1)
            hint = f" Did you mean '{close[0]}'?" if close else ""
            raise ConfigError(f"{where}: unknown key '{key}'.{hint} Valid keys: {', '.join(sorted(merged))}")
    return dataclasses.replace(obj, **changes)


def check_choice(name: str, value: Any, choices: typing.Iterable[Any]) -> None:
    """Raise ConfigError unless ``value`` is one of ``choices``."""
    choices = tuple(choices)
    if value not in choices:
        raise ConfigError(f"{name}={value!r} is not valid; choose one of {', '.join(map(repr, choices))}")


def check_positive(name: str, value: float) -> None:
    """Raise ConfigError unless ``value`` is a finite number > 0."""
    if not isinstance(value, (int, float)) or not value > 0 or value != value or value == float("inf"):
        raise ConfigError(f"{name}={value!r} must be a finite number > 0")
