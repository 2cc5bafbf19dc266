"""Lazy package exports (PEP 562): a package names what it exports, and the module that defines each
name is imported on first access. ``import cuprl.agents`` then costs nothing, so the command line can
parse its arguments and report a mistake before torch is imported (issue 14)."""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from typing import Any


def lazy_exports(package: str, exports: Mapping[str, str]) -> tuple[Callable[[str], Any], Callable[[], list]]:
    """``__getattr__`` and ``__dir__`` for ``package``, whose name ``n`` is ``exports[n]``'s attribute ``n``.

    Args:
        package: the package's ``__name__``. exports: exported name -> defining module (dotted path).
    """

    def __getattr__(name: str) -> Any:
        if name not in exports:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(exports[name]), name)
        globals_of_package = importlib.import_module(package).__dict__
        globals_of_package[name] = value  # later accesses skip __getattr__
        return value

    def __dir__() -> list:
        return sorted(set(importlib.import_module(package).__dict__) | set(exports))

    return __getattr__, __dir__
