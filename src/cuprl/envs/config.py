"""The environment's settings: :class:`EnvConfig`, the simulator's :class:`SimConfig` plus the frame stack.

A run's configuration tree (``cuprl.train.RunConfig``) holds one ``EnvConfig`` under ``env``, so every
simulator leaf is settable by a dotted key (``env.task.progress_scale``, ``env.camera.water``,
``env.dynamics.model``, ``env.frame_stack``).
"""

from __future__ import annotations

from dataclasses import dataclass

from cuprl.errors import ConfigError
from cuprl.sim.simulator import SimConfig


@dataclass(frozen=True)
class EnvConfig(SimConfig):
    """A :class:`~cuprl.sim.simulator.SimConfig` and what the Gymnasium env adds on top of it.

    Attributes:
        frame_stack: k, camera frames per observation, oldest first *(paper: 3)*.
    """

    frame_stack: int = 3

    def __post_init__(self) -> None:
        super().__post_init__()
        if (
            not isinstance(self.frame_stack, int)
            or isinstance(self.frame_stack, bool)
            or self.frame_stack < 1
        ):
            raise ConfigError(f"EnvConfig.frame_stack={self.frame_stack!r} must be an integer >= 1")

    @property
    def image_size(self) -> int:
        """Side in px of the square camera image the agents read.

        Raises:
            ConfigError: the camera is not square (``camera.width_px != camera.height_px``).
        """
        cam = self.camera
        if cam.width_px != cam.height_px:
            raise ConfigError(
                f"env.camera.width_px={cam.width_px} and height_px={cam.height_px}: the agents' encoders "
                "read square images; set both to the same value"
            )
        return cam.width_px
