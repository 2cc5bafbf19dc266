"""The observation spec (issue 13 §5): what one observation of the env holds, published by the env and
read by the replay buffer and the agent, so neither infers sizes from array shapes.

An observation (one env row) is, with k = ``frame_stack`` frames oldest first:

- ``rgb``: (3k, H, W) uint8, channels (R, G, B) per frame, when ``rgb``;
- ``depth``: (k, H, W) uint8, when ``depth``;
- ``pose``: (``pose_dim``,) float32 (:mod:`cuprl.sim.task`'s pose vector);
- ``ranges``: (``range_beams``,) float32 m, when ``range_beams`` > 0.

Actions are (``action_dim``,) in [-1, 1].
"""

from __future__ import annotations

from dataclasses import dataclass

from cuprl.errors import ConfigError

RGB_CHANNELS, DEPTH_CHANNELS = 3, 1
"""Channels of one RGB frame and of one depth frame."""


@dataclass(frozen=True)
class ObservationSpec:
    """The layout of one observation (module docstring).

    Attributes:
        frame_stack: k, frames per image stack (also set without a camera: it stacks nothing then).
        height_px, width_px: H, W of a frame; 0 without a camera.
        rgb, depth: whether the observation holds an RGB stack / a depth stack.
        pose_dim: P, length of the pose vector. range_beams: R, length of the range vector (0: none).
        action_dim: A, length of an action.
    """

    frame_stack: int
    height_px: int
    width_px: int
    rgb: bool
    depth: bool
    pose_dim: int
    range_beams: int = 0
    action_dim: int = 3

    def __post_init__(self) -> None:
        for name in ("frame_stack", "pose_dim", "action_dim"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ConfigError(f"ObservationSpec.{name}={value!r} must be an integer >= 1")
        for name in ("height_px", "width_px", "range_beams"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 0:
                raise ConfigError(f"ObservationSpec.{name}={value!r} must be an integer >= 0")
        if self.camera and not (self.height_px and self.width_px):
            raise ConfigError(
                f"ObservationSpec: {self.height_px} x {self.width_px} px images; need H, W >= 1"
            )

    @property
    def camera(self) -> bool:
        """Whether the observation holds any image stack."""
        return self.rgb or self.depth

    @property
    def image_hw(self) -> tuple[int, int]:
        """(H, W) of a frame; (0, 0) without a camera."""
        return (self.height_px, self.width_px) if self.camera else (0, 0)

    @property
    def rgb_channels(self) -> int:
        """Channels of the RGB stack, 3k (0 without one)."""
        return RGB_CHANNELS * self.frame_stack if self.rgb else 0

    @property
    def depth_channels(self) -> int:
        """Channels of the depth stack, k (0 without one)."""
        return DEPTH_CHANNELS * self.frame_stack if self.depth else 0
