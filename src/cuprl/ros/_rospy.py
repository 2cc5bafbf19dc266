"""Import ROS 1 (rospy and the message modules) from the operating system's packages.

Debian ships rospy for the system Python in ``/usr/lib/python3/dist-packages``; cuprl usually runs in a
virtual environment that does not see it. :func:`load` tries a normal import first, then appends that one
directory to the *end* of ``sys.path`` (so the environment's own packages, numpy and torch included, keep
precedence) and imports again. Nothing here runs at ``import cuprl`` time: only the ROS commands call it.
"""

from __future__ import annotations

import importlib
import sys
from types import ModuleType, SimpleNamespace

from cuprl.errors import CuprlError

SYSTEM_ROS_PATH = "/usr/lib/python3/dist-packages"
"""Where Debian's ``python3-rospy`` and ``python3-*-msgs`` packages put their modules."""

INSTALL_HINT = "bash scripts/install_ros.sh (as root; it runs apt-get install ros-core python3-rospy ...)"

_MODULES = ("rospy", "std_msgs.msg", "geometry_msgs.msg", "sensor_msgs.msg", "nav_msgs.msg")
_loaded: SimpleNamespace | None = None


class RosUnavailableError(CuprlError, ImportError):
    """ROS 1 (rospy or a message package) cannot be imported."""


def load() -> SimpleNamespace:
    """rospy and the message modules the cuprl ROS nodes use, imported once.

    Returns:
        A namespace with ``rospy``, ``std_msgs``, ``geometry_msgs``, ``sensor_msgs`` and ``nav_msgs``
        (the ``.msg`` modules, e.g. ``ros.geometry_msgs.Twist``).

    Raises:
        RosUnavailableError: a module is missing, with the install command.
    """
    global _loaded
    if _loaded is None:
        modules = {name.split(".")[0]: _import(name) for name in _MODULES}
        _loaded = SimpleNamespace(**modules)
    return _loaded


def available() -> tuple[bool, str]:
    """``(True, "")`` when :func:`load` succeeds, else ``(False, why)``; for tests that skip without ROS."""
    try:
        load()
    except RosUnavailableError as exc:
        return False, str(exc)
    return True, ""


def _import(name: str) -> ModuleType:
    try:
        return importlib.import_module(name)
    except ImportError:
        pass
    if SYSTEM_ROS_PATH not in sys.path:
        sys.path.append(SYSTEM_ROS_PATH)
        importlib.invalidate_caches()
    try:
        return importlib.import_module(name)
    except ImportError as exc:
        raise RosUnavailableError(
            f"cannot import {name} ({exc}), needed by the cuprl ROS 1 nodes; looked in this Python's "
            f"path and {SYSTEM_ROS_PATH}. Install ROS 1 with: {INSTALL_HINT}"
        ) from exc
