"""Stereo-estimated depth (SPEC §5.4): a ZED-like pair, matched with OpenCV's StereoSGBM.

The paper proposes a stereo camera (ZED, 12 cm baseline) as the depth sensor. At the default 100 px and
77° the disparity at 5 m is only ~1.5 px, so :class:`StereoDepth` renders the pair at ``upscale``
times the resolution, matches it there (disparity at 5 m ~6 px), turns disparity into depth along the
optical axis, ``Z = f·b / disparity``, and reduces each ``upscale × upscale`` block of valid depths to
one pixel of the camera's resolution, registered to the camera at the rig's center (the RGB camera).
Across the water surface the pair sees refracted and reflected images, so stereo reads their apparent
depth, not the straight-line distance the ray-cast depth image reports.

OpenCV is optional: ``pip install 'cuprl[stereo]'``. It is imported when a :class:`StereoDepth` is built.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
import torch
from torch import Tensor

from cuprl.errors import ConfigError
from cuprl.sim.camera import Camera, CameraConfig, encode_depth
from cuprl.sim.randomization import Appearance

MODES = ("hh", "sgbm", "sgbm_3way", "hh4")
REDUCTIONS = ("mean", "median")
_GRAY = (0.299, 0.587, 0.114)  # ITU-R BT.601 luma, what cv2.cvtColor(RGB2GRAY) uses


@dataclass(frozen=True)
class StereoConfig:
    """Stereo pair and matcher (SPEC §5.4).

    Attributes:
        baseline_m: distance between the two optical centers, m. *(paper: ZED, 12 cm)*
        upscale: the pair is rendered and matched at this many times the camera's width and height.
            *(ours, SPEC §5.4 "~4×")*
        num_disparities: SGBM disparity search range, px at the high resolution, a multiple of 16; None
            sizes it to reach ``CameraConfig.depth_min_m`` (80 for the default camera). *(ours)*
        block_size: SGBM matching window, px at the high resolution, odd. *(ours)*
        p1_factor, p2_factor: SGBM smoothness penalties ``P = factor · channels · block_size²`` for
            disparity changes of 1 px and of more. *(OpenCV docs: 8 and 32)*
        uniqueness_ratio: %, margin by which the best match must beat the second. *(OpenCV docs: 5–15)*
        speckle_window_size: px, largest disparity blob removed as speckle; 0 turns the filter off.
            *(OpenCV docs: 50–200)*
        speckle_range: px, disparity variation within one blob. *(OpenCV docs: 1 or 2)*
        disp12_max_diff: px, largest left-right consistency error; -1 turns the check off. *(ours)*
        mode: OpenCV's ``"hh"`` (8 path directions), ``"sgbm"`` (5), ``"sgbm_3way"`` or ``"hh4"``.
            *(ours: on random poses in the shipped worlds "hh" made 3-7x fewer >25% errors than
            "sgbm_3way" at ~3x its matching time, which is still small next to rendering)*
        full_width: render a ``num_disparities`` px margin left and right of the high-resolution view
            so that its left columns, which SGBM cannot match without it, get a depth; costs
            ``2·num_disparities / (upscale·width_px)`` more rendering (40% for the defaults). A real ZED
            leaves that band empty (``False``). *(ours)*
        reduction: how a block's valid high-resolution depths become one pixel, ``"mean"`` or
            ``"median"``. *(ours: on random poses in the shipped worlds the mean gave 0.04-0.15
            percentage points less median error, the same share of >25% errors, and costs less)*
        min_valid_fraction: a pixel is invalid unless at least this fraction of its block matched.
            *(ours)*
    """

    baseline_m: float = 0.12
    upscale: int = 4
    num_disparities: int | None = None
    block_size: int = 5
    p1_factor: int = 8
    p2_factor: int = 32
    uniqueness_ratio: int = 10
    speckle_window_size: int = 100
    speckle_range: int = 2
    disp12_max_diff: int = 1
    mode: str = "hh"
    full_width: bool = True
    reduction: str = "mean"
    min_valid_fraction: float = 0.5

    def __post_init__(self) -> None:
        def need(ok: bool, what: str) -> None:
            if not ok:
                raise ConfigError(f"StereoConfig.{what}")

        def is_int(x) -> bool:
            return isinstance(x, int) and not isinstance(x, bool)

        need(
            self.baseline_m > 0 and math.isfinite(self.baseline_m),
            f"baseline_m={self.baseline_m} must be > 0 m",
        )
        need(
            is_int(self.upscale) and 1 <= self.upscale <= 8,
            f"upscale={self.upscale!r} must be an int in [1, 8]",
        )
        d = self.num_disparities
        need(
            d is None or (is_int(d) and d > 0 and d % 16 == 0),
            f"num_disparities={d!r} must be None (sized from the camera) or a positive multiple of 16",
        )
        bs = self.block_size
        need(is_int(bs) and bs % 2 == 1 and 1 <= bs <= 11, f"block_size={bs!r} must be odd, in [1, 11]")
        need(
            is_int(self.p1_factor) and is_int(self.p2_factor) and 0 < self.p1_factor < self.p2_factor,
            f"p1_factor={self.p1_factor!r}, p2_factor={self.p2_factor!r} must be ints with 0 < p1 < p2",
        )
        for name in ("uniqueness_ratio", "speckle_window_size", "speckle_range"):
            value = getattr(self, name)
            need(is_int(value) and value >= 0, f"{name}={value!r} must be an int >= 0")
        need(is_int(self.disp12_max_diff), f"disp12_max_diff={self.disp12_max_diff!r} must be an int")
        need(self.mode in MODES, f"mode={self.mode!r} is unknown; choose one of {', '.join(MODES)}")
        need(
            self.reduction in REDUCTIONS,
            f"reduction={self.reduction!r} is unknown; choose one of {', '.join(REDUCTIONS)}",
        )
        need(
            0.0 < self.min_valid_fraction <= 1.0,
            f"min_valid_fraction={self.min_valid_fraction} must be in (0, 1]",
        )


def required_disparities(camera: CameraConfig, stereo: StereoConfig) -> int:
    """Smallest multiple of 16 px covering the disparity at ``camera.depth_min_m`` at the high resolution."""
    if camera.depth_min_m <= 0:
        raise ConfigError(
            f"stereo depth needs CameraConfig.depth_min_m > 0 (got {camera.depth_min_m}): "
            "the disparity of a point at 0 m is unbounded"
        )
    disparity_px = camera.focal_px * stereo.upscale * stereo.baseline_m / camera.depth_min_m
    return 16 * math.ceil(disparity_px / 16.0)


def _cv2():
    try:
        import cv2
    except ImportError:
        raise ConfigError("stereo depth needs OpenCV; install it with: pip install 'cuprl[stereo]'") from None
    return cv2


class StereoDepth:
    """Depth of N views estimated from rendered stereo pairs.

    Args:
        world: a :class:`cuprl.sim.world.World`.
        camera: the camera whose resolution, field of view and depth range the output has.
        stereo: the pair and the matcher.
        device: where the pair is rendered (matching runs on the CPU).
        compile: render under ``torch.compile`` (see :class:`cuprl.sim.camera.Camera`).

    Attributes:
        camera: the high-resolution :class:`cuprl.sim.camera.Camera` that renders both eyes.
        num_disparities: the SGBM search range in use, px at the high resolution.
        focal_hi_px: focal length at the high resolution, px.

    Raises:
        ConfigError: OpenCV is missing, ``camera.depth_min_m`` is 0, or ``stereo.num_disparities`` is
            too small to reach ``camera.depth_min_m``.
    """

    def __init__(
        self,
        world,
        camera: CameraConfig,
        stereo: StereoConfig = StereoConfig(),
        device: torch.device | str = "cpu",
        compile: bool = False,
    ):
        cv2 = _cv2()
        self.cfg, self.stereo = camera, stereo
        self.device = torch.device(device)
        need = required_disparities(camera, stereo)
        disparities = stereo.num_disparities or need
        if disparities < need:
            raise ConfigError(
                f"StereoConfig.num_disparities={disparities} px cannot reach depth_min_m="
                f"{camera.depth_min_m} m at {stereo.upscale}x; use >= {need} or None"
            )
        self.num_disparities = disparities
        self.focal_hi_px = camera.focal_px * stereo.upscale
        width_hi = camera.width_px * stereo.upscale
        self._margin_px = disparities if stereo.full_width else 0
        # The margin widens the view at the same focal length; the Camera keeps the principal point
        # centered, so it is added on both sides and the right one is cut off before matching.
        hfov_hi = 2.0 * math.degrees(math.atan((width_hi / 2 + self._margin_px) / self.focal_hi_px))
        height_hi = camera.height_px * stereo.upscale
        # Camera chunks by views; a high-resolution view has many more pixels, so fewer views per chunk
        # keep its buffers as large as the camera intends (unchunked, 14 views at 400 x 560 px render
        # several times slower).
        pixel_ratio = (width_hi + 2 * self._margin_px) * height_hi / (camera.width_px * camera.height_px)
        hi = replace(
            camera,
            width_px=width_hi + 2 * self._margin_px,
            height_px=height_hi,
            hfov_deg=hfov_hi,
            chunk_envs=max(1, int(camera.chunk_envs / pixel_ratio)),
            render_rgb=True,
            render_depth=False,
        )
        self.camera = Camera.for_world(world, hi, self.device, compile)
        # One matcher for every call: creating it allocates its buffers.
        channels = 1
        self._matcher = cv2.StereoSGBM_create(
            minDisparity=0,  # beyond depth_max_m the disparity falls to ~0; those pixels must match too
            numDisparities=disparities,
            blockSize=stereo.block_size,
            P1=stereo.p1_factor * channels * stereo.block_size**2,
            P2=stereo.p2_factor * channels * stereo.block_size**2,
            disp12MaxDiff=stereo.disp12_max_diff,
            uniquenessRatio=stereo.uniqueness_ratio,
            speckleWindowSize=stereo.speckle_window_size,
            speckleRange=stereo.speckle_range,
            mode=getattr(cv2, f"StereoSGBM_MODE_{stereo.mode.upper()}"),
        )

    def render_pair(
        self,
        pos: Tensor,
        yaw: Tensor,
        goal: Tensor,
        pitch: Tensor | None = None,
        appearance: Appearance | None = None,
    ) -> Tensor:
        """Gray left and right views at the high resolution, as one batched render of 2N.

        ``appearance`` (N views, e.g. a randomized episode's look) is used by both eyes; the camera's
        configured look if None.

        Args:
            pos: (N, 3) m rig centers (the body center); yaw: (N,) rad; goal: (N, 3) m;
                pitch: (N,) rad or None (level).

        Returns:
            (2, N, H·upscale, W·upscale + margin) uint8 on ``self.device``, [0] left, [1] right; the
            right margin is already cut off.
        """
        pos, yaw, goal = (x.to(self.device, torch.float32) for x in (pos, yaw, goal))
        pitch = torch.zeros_like(yaw) if pitch is None else pitch.to(self.device, torch.float32)
        # Left eye at +b/2 along body y (left). Pitch turns about body y, so it leaves this offset alone.
        half = 0.5 * self.stereo.baseline_m
        offset = torch.stack([-torch.sin(yaw), torch.cos(yaw), torch.zeros_like(yaw)], 1) * half
        if appearance is not None:
            rows = torch.arange(pos.shape[0], device=self.device)
            appearance = appearance.to(self.device)[torch.cat([rows, rows])]
        frames = self.camera.render(
            torch.cat([pos + offset, pos - offset]),
            yaw.repeat(2),
            goal.repeat(2, 1),
            pitch.repeat(2),
            appearance=appearance,
        )
        rgb = frames.rgb.to(torch.float32)
        gray = sum(w * rgb[:, c] for c, w in enumerate(_GRAY))
        gray = gray.round().clamp(0, 255).to(torch.uint8)
        width = gray.shape[-1] - self._margin_px
        return gray[..., :width].reshape(2, -1, gray.shape[-2], width)

    def match(self, pair: Tensor) -> Tensor:
        """SGBM disparity of each left view against its right view.

        Args:
            pair: (2, N, h, w) uint8 from :meth:`render_pair`.

        Returns:
            (N, h, w) float32 px at the high resolution, in the left view's pixels, on ``pair``'s
            device; <= 0 where SGBM found no match.
        """
        left, right = pair.cpu().numpy()
        # cv2 returns fixed-point disparity x16 (int16), -16 where it found no match.
        disp = np.stack([self._matcher.compute(lt, rt) for lt, rt in zip(left, right)])
        return torch.from_numpy(disp).to(pair.device).to(torch.float32) * (1.0 / 16.0)

    def estimate(
        self,
        pos: Tensor,
        yaw: Tensor,
        goal: Tensor,
        pitch: Tensor | None = None,
        appearance: Appearance | None = None,
    ) -> tuple[Tensor, Tensor]:
        """Stereo depth of N views at the camera's resolution.

        Args:
            pos: (N, 3) m; yaw: (N,) rad; goal: (N, 3) m; pitch: (N,) rad or None (level);
            appearance: the N views' look (see :meth:`render_pair`).

        Returns:
            depth_m: (N, H, W) float32 metres along the optical axis of the left-right midpoint (the
                body center), ``depth_max_m`` where invalid (as :class:`cuprl.sim.camera.Frames`).
            valid: (N, H, W) bool: enough of the pixel's block matched and its depth lies in
                ``[depth_min_m, depth_max_m]``.
            Both on ``pos``'s device.
        """
        depth_m, valid = self.reduce(self.match(self.render_pair(pos, yaw, goal, pitch, appearance)))
        return depth_m.to(pos.device), valid.to(pos.device)

    def reduce(self, disp: Tensor) -> tuple[Tensor, Tensor]:
        """Depth at the camera's resolution from high-resolution disparity.

        Args:
            disp: (N, H·upscale, W·upscale + margin) px from :meth:`match`.

        Returns:
            depth_m, valid as :meth:`estimate`, on ``disp``'s device.
        """
        n, up = disp.shape[0], self.stereo.upscale
        h, w = self.cfg.height_px, self.cfg.width_px
        width_hi = w * up
        matched = disp > 0
        depth = self.focal_hi_px * self.stereo.baseline_m / torch.where(matched, disp, 1.0)
        # SGBM's depth sits in the left view's pixels; the RGB camera is at the rig's center, where the
        # point is seen disp/2 px further left (3.8 px at 1 m in a 100 px image). Forward-warp there, the
        # nearest depth winning where two land on one pixel (occlusion).
        column = torch.arange(disp.shape[-1], device=disp.device, dtype=torch.float32)
        target = torch.round(column - 0.5 * disp).long() - self._margin_px
        lands = matched & (target >= 0) & (target < width_hi)
        centered = torch.full((n, h * up, width_hi), torch.inf, device=disp.device)
        centered.scatter_reduce_(
            -1, target.clamp(0, width_hi - 1), torch.where(lands, depth, torch.inf), reduce="amin"
        )
        matched = centered < torch.inf

        def blocks(x: Tensor) -> Tensor:  # (N, h*up, w*up) -> (N, h, w, up*up)
            return x.reshape(n, h, up, w, up).permute(0, 1, 3, 2, 4).reshape(n, h, w, up * up)

        depth, matched = blocks(centered), blocks(matched)
        count = matched.sum(-1)
        if self.stereo.reduction == "median":
            reduced = torch.where(matched, depth, torch.nan).nanmedian(-1).values
        else:
            reduced = torch.where(matched, depth, 0.0).sum(-1) / count.clamp_min(1)
        cfg = self.cfg
        valid = (
            (count >= self.stereo.min_valid_fraction * up * up)
            & (reduced >= cfg.depth_min_m)
            & (reduced <= cfg.depth_max_m)
        )
        return torch.where(valid, reduced, cfg.depth_max_m), valid

    def encode(self, depth_m: Tensor, valid: Tensor) -> Tensor:
        """(N, H, W) uint8 depth observation of :meth:`estimate`'s output (SPEC §4 encoding)."""
        return encode_depth(depth_m, valid, self.cfg.depth_max_m)
