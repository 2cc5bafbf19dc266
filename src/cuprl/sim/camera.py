"""The forward RGB-D camera: a batched ray caster over the world's primitives.

One :class:`Camera` renders N views at once. The pipeline per pixel is
rays -> nearest hit (geometry) -> surface shading (shading) -> medium along the path (optics),
each stage a pure tensor function, so the same code runs on CPU and CUDA and can be compiled whole.

Camera frame: pinhole at the body center looking along body +x, image rows top to bottom, columns
left to right. A positive pitch looks up. Depth is measured along the optical axis.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import torch
from torch import Tensor

from cuprl.errors import ConfigError
from cuprl.sim import optics, shading
from cuprl.sim.geometry import SKY, SceneGeometry, ray_box

GOAL_HALF_M = 0.05  # the goal marker is a 0.1 m cube (SPEC §2)
GOAL_COLOR = (0.9, 0.05, 0.05)
GOAL_SURFACE = -2.0  # surface id of the goal marker in the trace buffer


@dataclass(frozen=True)
class CameraConfig:
    """Pinhole RGB-D camera (ours, from the ref code's inferred sensor; SPEC §4).

    Attributes:
        width_px, height_px: image size.
        hfov_deg: horizontal field of view.
        depth_min_m, depth_max_m: valid depth range; outside it the depth pixel is invalid.
        water: water preset name (:data:`cuprl.sim.optics.WATER_PRESETS`).
        lighting: sun, sky and ambient light.
        render_rgb, render_depth: switch each image off to save work (an off image comes back empty).
        chunk_envs: render at most this many views at once (ours: keeps buffers cache-sized).
    """

    width_px: int = 100
    height_px: int = 100
    hfov_deg: float = 77.0
    depth_min_m: float = 0.4
    depth_max_m: float = 5.0
    water: str = "default"
    lighting: shading.Lighting = field(default_factory=shading.Lighting)
    render_rgb: bool = True
    render_depth: bool = True
    chunk_envs: int = 64

    def __post_init__(self) -> None:
        for name in ("width_px", "height_px"):
            value = getattr(self, name)
            if not isinstance(value, int) or not 8 <= value <= 2048:
                raise ConfigError(f"CameraConfig.{name}={value!r} must be an integer in [8, 2048]")
        if not 1.0 <= self.hfov_deg <= 170.0:
            raise ConfigError(f"CameraConfig.hfov_deg={self.hfov_deg} must be in [1, 170]")
        if not 0.0 <= self.depth_min_m < self.depth_max_m:
            raise ConfigError(
                f"CameraConfig depth range [{self.depth_min_m}, {self.depth_max_m}] m "
                "must satisfy 0 <= min < max"
            )
        optics.water_type(self.water)
        if not isinstance(self.chunk_envs, int) or self.chunk_envs < 1:
            raise ConfigError(f"CameraConfig.chunk_envs={self.chunk_envs!r} must be an integer >= 1")

    @property
    def focal_px(self) -> float:
        """Focal length in pixels, from the horizontal field of view."""
        return (self.width_px / 2.0) / math.tan(math.radians(self.hfov_deg) / 2.0)


def body_rays(cfg: CameraConfig, device: torch.device | str = "cpu") -> tuple[Tensor, Tensor, Tensor]:
    """Unit ray directions in the camera/body frame (x forward, y left, z up).

    Returns:
        3 x (H*W,) components, pixels in row-major order.
    """
    f = cfg.focal_px
    u = torch.arange(cfg.width_px, dtype=torch.float32, device=device) + 0.5 - cfg.width_px / 2.0
    v = torch.arange(cfg.height_px, dtype=torch.float32, device=device) + 0.5 - cfg.height_px / 2.0
    vv, uu = torch.meshgrid(v, u, indexing="ij")
    d = torch.stack([torch.full_like(uu, f), -uu, -vv], 0).reshape(3, -1)
    d = d / d.norm(dim=0, keepdim=True)
    return d[0].contiguous(), d[1].contiguous(), d[2].contiguous()


def rotate_rays(
    rays: tuple[Tensor, Tensor, Tensor], yaw: Tensor, pitch: Tensor
) -> tuple[Tensor, Tensor, Tensor]:
    """Rotate body-frame rays by pitch (about body y; positive looks up), then yaw (about z).

    Args:
        rays: 3 x (M,) body-frame components.
        yaw, pitch: (N,) rad.

    Returns:
        3 x (N, M) world-frame unit direction components.
    """
    cp, sp = torch.cos(pitch)[:, None], torch.sin(pitch)[:, None]
    cy, sy = torch.cos(yaw)[:, None], torch.sin(yaw)[:, None]
    x, y, z = rays[0][None], rays[1][None], rays[2][None]
    x1 = x * cp - z * sp  # pitch up tilts the forward axis towards +z
    z1 = x * sp + z * cp
    return x1 * cy - y * sy, x1 * sy + y * cy, z1


def encode_depth(depth_m: Tensor, valid: Tensor, depth_max_m: float) -> Tensor:
    """uint8 depth ``round(255 * clip(d, 0, max) / max)``; invalid pixels saturate at 255 (SPEC §4)."""
    code = torch.round(depth_m.clamp(0.0, depth_max_m) * (255.0 / depth_max_m))
    return torch.where(valid, code, torch.full_like(code, 255.0)).to(torch.uint8)


def to_srgb_u8(linear: Tensor) -> Tensor:
    """Linear intensity -> gamma-encoded (2.2) uint8, clamped to [0, 255]."""
    return torch.round(linear.clamp(1e-6, 1.0).pow(1.0 / 2.2) * 255.0).to(torch.uint8)


@dataclass(frozen=True)
class Frames:
    """One rendered view per environment.

    Attributes:
        rgb: (N, 3, H, W) uint8.
        depth: (N, H, W) uint8, encoded as :func:`encode_depth`.
        depth_m: (N, H, W) float32 metres along the optical axis; invalid pixels hold ``depth_max_m``.
    """

    rgb: Tensor
    depth: Tensor
    depth_m: Tensor


class Camera:
    """Renders N views of one world at once.

    Args:
        geometry: the world's geometry.
        materials: one :class:`cuprl.sim.world.Material` per surface label: the obstacles in order,
            then the wall, then the floor (see :func:`surface_materials`).
        cfg: camera configuration.
        device: where the images are rendered.
        compile: run the render stages under ``torch.compile`` (several times faster in steady state;
            tens of seconds to build the first time for each batch size).
    """

    def __init__(
        self,
        geometry: SceneGeometry,
        materials,
        cfg: CameraConfig,
        device: torch.device | str = "cpu",
        compile: bool = False,
    ):
        self.geometry = geometry
        self.cfg = cfg
        self.device = torch.device(device)
        self.water = optics.water_type(cfg.water)
        # Distinct materials become constants; each surface is labelled with its material's row.
        self.materials = tuple(dict.fromkeys(materials))
        self._labels = tuple(self.materials.index(m) for m in materials)
        if len(self._labels) != geometry.num_obstacles + 2:
            raise ValueError(f"need {geometry.num_obstacles + 2} surface materials, got {len(self._labels)}")
        self._rays = body_rays(cfg, self.device)
        compile_ = (lambda fn: torch.compile(fn, dynamic=False)) if compile else (lambda fn: fn)
        self._origins = compile_(geometry.local_origins)
        self._trace = compile_(self._trace_impl)
        self._surfaces = compile_(self._surfaces_impl)
        self._image = compile_(self._image_impl)

    @classmethod
    def for_world(
        cls, world, cfg: CameraConfig, device: torch.device | str = "cpu", compile: bool = False
    ) -> Camera:
        """A camera for a :class:`cuprl.sim.world.World`."""
        return cls(SceneGeometry.from_world(world), surface_materials(world), cfg, device, compile)

    def render(self, pos: Tensor, yaw: Tensor, goal: Tensor, pitch: Tensor | None = None) -> Frames:
        """Render the views of N cameras.

        Args:
            pos: (N, 3) m camera positions (inside the arena).
            yaw: (N,) rad headings.
            goal: (N, 3) m goal-marker centers.
            pitch: (N,) rad camera pitch (positive looks up); level if None.

        Returns:
            :class:`Frames` with N views.
        """
        if pitch is None:
            pitch = torch.zeros_like(yaw)
        # Chunks of envs keep the per-pixel intermediate buffers cache-sized (measured: 64 envs per
        # chunk render ~30% more frames/s than 256 at once on a 2-core CPU).
        chunk = self.cfg.chunk_envs
        if pos.shape[0] <= chunk:
            return Frames(*self._render_chunk(pos, yaw, pitch, goal))
        parts = [
            self._render_chunk(*args) for args in zip(*(x.split(chunk) for x in (pos, yaw, pitch, goal)))
        ]
        return Frames(*(torch.cat(outputs) for outputs in zip(*parts)))

    def _render_chunk(self, pos: Tensor, yaw: Tensor, pitch: Tensor, goal: Tensor) -> tuple[Tensor, ...]:
        origins = self._origins(tuple(pos[:, i : i + 1] for i in range(3)))  # (P, 3, N, 1)
        rays = self._trace(pos, yaw, pitch, goal, origins)
        surfaces = self._surfaces(pos, yaw, pitch, rays) if self.cfg.render_rgb else None
        return self._image(pos, yaw, pitch, rays, surfaces)

    def _trace_impl(self, pos: Tensor, yaw: Tensor, pitch: Tensor, goal: Tensor, origins: Tensor) -> Tensor:
        """Distance and surface id of every pixel's nearest hit, packed as (2, N, M).

        The goal marker is surface :data:`GOAL_SURFACE`. This stage is the search over every primitive;
        packing its two results into one buffer makes it run once under ``torch.compile`` instead of
        being recomputed by each image output.
        """
        d = rotate_rays(self._rays, yaw, pitch)  # 3 x (N, M)
        o = tuple(pos[:, i : i + 1] for i in range(3))  # 3 x (N, 1)
        t, surface = self.geometry.nearest(o, d, origins)
        half = (GOAL_HALF_M, GOAL_HALF_M, GOAL_HALF_M)
        goal_t, _ = ray_box(tuple(o[i] - goal[:, i : i + 1] for i in range(3)), d, half)
        on_goal = goal_t < t
        return torch.stack([torch.minimum(goal_t, t), torch.where(on_goal, GOAL_SURFACE, surface)])

    def _surfaces_impl(self, pos: Tensor, yaw: Tensor, pitch: Tensor, rays: Tensor) -> Tensor:
        """Normal, texture-space point and material row of every pixel's hit, packed as (7, N, M)."""
        d = rotate_rays(self._rays, yaw, pitch)
        o = tuple(pos[:, i : i + 1] for i in range(3))
        t, surface = rays[0], rays[1]
        normal, local = self.geometry.surface_frame(o, d, t, surface)
        label = torch.full_like(surface, -1.0)
        for s_id, mat_row in enumerate(self._labels):
            label = torch.where(surface == float(s_id), float(mat_row), label)
        return torch.stack([*normal, *local, label])

    def _image_impl(
        self, pos: Tensor, yaw: Tensor, pitch: Tensor, rays: Tensor, surfaces: Tensor | None
    ) -> tuple[Tensor, Tensor, Tensor]:
        cfg = self.cfg
        n, h, w = pos.shape[0], cfg.height_px, cfg.width_px
        d = rotate_rays(self._rays, yaw, pitch)
        o = tuple(pos[:, i : i + 1] for i in range(3))
        t, surface = rays[0], rays[1]
        is_sky = surface == float(SKY)

        if cfg.render_depth:
            axis = rotate_rays(self._axis, yaw, pitch)  # 3 x (N, 1)
            along_axis = t * (d[0] * axis[0] + d[1] * axis[1] + d[2] * axis[2])
            valid = ~is_sky & (along_axis >= cfg.depth_min_m) & (along_axis <= cfg.depth_max_m)
            depth_m = torch.where(valid, along_axis, cfg.depth_max_m).reshape(n, h, w)
            depth = encode_depth(along_axis, valid, cfg.depth_max_m).reshape(n, h, w)
        else:
            depth = torch.empty(n, 0, 0, dtype=torch.uint8, device=pos.device)
            depth_m = torch.empty(n, 0, 0, dtype=torch.float32, device=pos.device)

        if cfg.render_rgb:
            radiance = self._shade(o, d, t, surface, is_sky, surfaces)
            rgb = torch.stack([to_srgb_u8(c) for c in radiance], 1).reshape(n, 3, h, w)
        else:
            rgb = torch.empty(n, 0, 0, 0, dtype=torch.uint8, device=pos.device)
        return rgb, depth, depth_m

    @property
    def _axis(self) -> tuple[Tensor, Tensor, Tensor]:
        one = torch.ones(1, device=self.device)
        return one, one * 0.0, one * 0.0

    def _shade(
        self, o, d, t: Tensor, surface: Tensor, is_sky: Tensor, surfaces: Tensor
    ) -> tuple[Tensor, ...]:
        """Linear radiance (R, G, B), each (N, M), arriving at the camera along each ray."""
        lighting = self.cfg.lighting
        normal, local, label = tuple(surfaces[0:3]), tuple(surfaces[3:6]), surfaces[6]
        base = shading.albedo(label, local, self.materials)
        on_goal = surface == GOAL_SURFACE
        # The goal cube is small; light it as if it faced the sun half-way, so it stays visible.
        light = torch.where(
            on_goal, lighting.ambient + 0.5 * lighting.sun_intensity, shading.irradiance(normal, lighting)
        )
        z_hit = o[2] + t * d[2]
        dim = optics.downwelling(-z_hit, self.water)
        sky = shading.sky(d, lighting)
        radiance = tuple(
            torch.where(is_sky, sky[c], torch.where(on_goal, GOAL_COLOR[c], base[c]) * light * dim[c])
            for c in range(3)
        )
        r_w = optics.water_path_length(o[2], d[2], t)
        return optics.attenuate(radiance, r_w, self.water)


def surface_materials(world) -> tuple:
    """The material of every surface label: each obstacle in order, then the wall, then the floor."""
    names = [prim.material for prim in world.obstacles]
    names += [world.arena.wall_material, world.arena.floor_material]
    return tuple(world.materials[name] for name in names)
