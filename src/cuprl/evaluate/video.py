"""Videos of evaluation episodes: each frame the vehicle's camera beside a top view of the path so far.

Frames come from :func:`cuprl.viz.episode_frame` (camera RGB, and depth when the env rendered it, beside
a top view cut at z = 1 m in air or z = -0.5 m under water, with start, goal, path and heading). GIFs
use Pillow; MP4 needs ``imageio`` with its ffmpeg plugin (``pip install 'imageio[ffmpeg]'``).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from PIL import Image

from cuprl.errors import ConfigError

if TYPE_CHECKING:
    from cuprl.evaluate.episodes import EpisodeResults

VIDEO_FORMATS = ("gif", "mp4")
FRAME_MS = 100
"""Display time of one frame, ms: one control period (0.2 s) plays at twice real time."""
MP4_INSTALL = "pip install 'imageio[ffmpeg]' (or 'cuprl[video]')"


def episode_frames(
    results: EpisodeResults, episode: int, geometry, map_size_px: int = 200
) -> list[Image.Image]:
    """The frames of a recorded episode (``evaluate(..., record=N)``), one per position.

    Raises:
        ConfigError: the episode was not recorded.
    """
    if episode not in results.frames or not results.frames[episode]:
        raise ConfigError(
            f"episode {episode} has no recorded frames; run evaluate(..., record={episode + 1}) or more"
        )
    from cuprl import viz

    backgrounds = {
        "air": viz.top_view(geometry, map_size_px, z_m=1.0),
        "water": viz.top_view(geometry, map_size_px, z_m=-0.5),
    }
    path = results.positions[episode, : results.lengths[episode]].astype(np.float64)
    last = len(results.frames[episode]) - 1
    out = []
    for t, frame in enumerate(results.frames[episode]):
        medium = "water" if path[t, 2] < 0 else "air"
        end = f"  {results.outcome[episode]}" if t == last else ""
        caption = (
            f"{results.world} {results.scenario}  episode {episode}  step {t:4d}  {medium:5s}  "
            f"z {path[t, 2]:+.2f} m  to goal {frame['distance_m']:.2f} m{end}"
        )
        out.append(
            viz.episode_frame(
                frame["rgb"],
                frame["depth"],
                backgrounds[medium],
                path[: t + 1],
                results.goal,
                frame["yaw"],
                caption,
            )
        )
    return out


def check_video_format(fmt: str) -> None:
    """ConfigError for an unknown format, or for MP4 without imageio's ffmpeg plugin (with the install)."""
    if fmt not in VIDEO_FORMATS:
        raise ConfigError(f"video format {fmt!r}; choose one of {', '.join(VIDEO_FORMATS)}")
    if fmt == "mp4":
        try:
            import imageio.v2  # noqa: F401
            import imageio_ffmpeg  # noqa: F401
        except ImportError:
            raise ConfigError(
                f"MP4 videos need imageio with ffmpeg: {MP4_INSTALL} (or use the default GIF format)"
            ) from None


def save_video(frames: Sequence[Image.Image], path: str | os.PathLike, fmt: str = "gif") -> Path:
    """Write ``frames`` as an animated GIF (looping) or an H.264 MP4 at :data:`FRAME_MS` per frame."""
    check_video_format(fmt)
    path = Path(path)
    if fmt == "gif":
        from cuprl import viz

        return viz.save_gif(frames, path, duration_ms=FRAME_MS)
    import imageio.v2 as imageio

    # H.264 in yuv420p wants even sides; pad with white to a multiple of 16 (no rescaling blur).
    w, h = frames[0].size
    size = (-(-w // 16) * 16, -(-h // 16) * 16)
    path.parent.mkdir(parents=True, exist_ok=True)
    with imageio.get_writer(path, fps=1000 / FRAME_MS, codec="libx264", macro_block_size=16) as writer:
        for frame in frames:
            canvas = Image.new("RGB", size, (255, 255, 255))
            canvas.paste(frame.convert("RGB"), (0, 0))
            writer.append_data(np.asarray(canvas))
    return path


def write_videos(
    results: EpisodeResults, out_dir: str | os.PathLike, fmt: str = "gif", world: str | None = None
) -> list[Path]:
    """``out_dir/episode_0000.gif`` (or ``.mp4``) for every recorded episode of ``results``.

    Args:
        world: the world name or file the episodes ran in (default: ``results.world``, a shipped name).
    """
    from cuprl.sim.geometry import SceneGeometry
    from cuprl.sim.world import load_world

    check_video_format(fmt)
    geometry = SceneGeometry.from_world(load_world(world or results.world))
    written = []
    for episode in sorted(results.frames):
        frames = episode_frames(results, episode, geometry)
        written.append(save_video(frames, Path(out_dir) / f"episode_{episode:04d}.{fmt}", fmt))
    return written
