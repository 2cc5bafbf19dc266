"""The error hierarchy. Every message names the bad value, where it came from, and the fix."""

from __future__ import annotations


class CuprlError(Exception):
    """Base class of every error cuprl raises on purpose."""


class ConfigError(CuprlError, ValueError):
    """A configuration key or value is unknown, out of range, or conflicts with another."""


class WorldFileError(CuprlError, ValueError):
    """A world file is missing, unparsable, or has a bad field."""


class ActionError(CuprlError, ValueError):
    """An action is malformed (wrong shape, NaN or inf)."""


class CheckpointError(CuprlError, RuntimeError):
    """A checkpoint is missing, corrupt, or from an incompatible configuration."""


class ShapeError(CuprlError, ValueError):
    """A tensor or array handed across the sim / env / replay / agent contract has a wrong shape or dtype."""


class ReplayError(CuprlError, RuntimeError):
    """The replay buffer was asked for what it does not hold (too few transitions, invalid indices)."""


class EpisodeError(CuprlError, RuntimeError):
    """An episode ended in a way the env's contract does not allow (an internal error: please report it)."""
