"""The forward RGB-D camera: a batched ray caster over the world's primitives.

One :class:`Camera` renders N views at once. The pipeline per pixel is
rays -> nearest hit (geometry) -> reflection and refraction at the water surface (optics) -> surface
shading (shading) -> water along each path (optics), each stage a pure tensor function, so the same
code runs on CPU and CUDA and can be compiled.

Camera frame: pinhole at the body center looking along body +x, image rows top to bottom, columns
left to right. A positive pitch looks up. Depth is measured along the optical axis.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import torch
from torch import Tensor

from cuprl.errors import ConfigError, ShapeError
from cuprl.sim import optics, shading
from cuprl.sim.geometry import EPS_T, SKY, SceneGeometry, ray_box
from cuprl.sim.randomization import Appearance, fixed_appearance
from cuprl.sim.water import WaterCoefficients, water_type

GOAL_HALF_M = 0.05  # the goal marker is a 0.1 m cube (SPEC §2)
GOAL_COLOR = (0.9, 0.05, 0.05)
GOAL_SURFACE = -2.0  # surface id of the goal marker in the trace buffer
# Inductor fuses at most 64 nodes into one kernel by default; a stage here is hundreds of elementwise
# nodes per pixel, and cut into 64-node kernels it passes dozens of intermediate buffers through memory.
# Measured on maze (N = 256, 2 threads, before the half-space culling): the render with surface optics
# went from 2.44x to 1.79x the optics-off time.
_INDUCTOR = {"max_fusion_size": 1024}


@dataclass(frozen=True)
class CameraConfig:
    """Pinhole RGB-D camera (ours, from the ref code's inferred sensor; SPEC §4).

    Attributes:
        width_px, height_px: image size.
        hfov_deg: horizontal field of view.
        depth_min_m, depth_max_m: valid depth range; outside it the depth pixel is invalid.
        water: water preset name (:data:`cuprl.sim.water.WATER_PRESETS`).
        lighting: sun, sky and ambient light.
        render_rgb, render_depth: switch each image off to save work (an off image comes back empty).
        surface_optics: reflect and refract rays at the water surface (SPEC §5.2); off, rays pass straight
            through it and only the water along the straight path counts (cheaper; for comparisons).
        depth_sees_surface: the depth image stops at the water surface, as Gazebo's depth camera does
            (SPEC §5.2; default off: depth is the straight-line distance to the nearest solid surface).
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
    surface_optics: bool = True
    depth_sees_surface: bool = False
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
        water_type(self.water)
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
        rays: 3 x (M,) body-frame components shared by the N views, or 3 x (N, M) one set per view.
        yaw, pitch: (N,) rad.

    Returns:
        3 x (N, M) world-frame unit direction components.
    """
    cp, sp = torch.cos(pitch)[:, None], torch.sin(pitch)[:, None]
    cy, sy = torch.cos(yaw)[:, None], torch.sin(yaw)[:, None]
    x, y, z = (r if r.dim() == 2 else r[None] for r in rays)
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

    Stages (each a pure tensor function, compiled separately when ``compile`` is set):

    1. ``trace``: the nearest hit of every primary ray.
    2. ``surfaces``: normal, texture point and material of every primary hit.
    3. ``image``: depth from the primary ray; radiance of the primary hit, attenuated over the water
       along the straight ray. This is the whole picture without surface optics, and for every pixel
       whose ray stays in its medium with them.
    4. With surface optics and RGB on, the pixels whose ray meets the water surface z = 0 before its hit
       (typically 30-50% of them) are gathered into a flat list of one-pixel views and re-shaded there:
       ``split`` traces the upward and downward rays leaving the crossing point (reflected and
       refracted), each against the primitives on its side of the surface only; ``paint`` frames both
       hits and mixes their radiance by Fresnel reflectance, each attenuated over its own water length
       (SPEC §5), and the result overwrites those pixels. These two stages are compiled for any number
       of pixels.

    :meth:`_render_dense` computes the split for every pixel with no primitive culled, uncompiled: the
    plain reference that the gathered rendering must reproduce.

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
        self.water = water_type(cfg.water)
        # Distinct materials become constants; each surface is labelled with its material's row.
        self.materials = tuple(dict.fromkeys(materials))
        self._labels = tuple(self.materials.index(m) for m in materials)
        if len(self._labels) != geometry.num_obstacles + 2:
            raise ConfigError(f"need {geometry.num_obstacles + 2} surface materials, got {len(self._labels)}")
        self._rays = body_rays(cfg, self.device)
        self._bounces = cfg.surface_optics and cfg.render_rgb
        self._fixed: dict[int, Appearance] = {}
        compile_ = (
            (lambda fn: torch.compile(fn, dynamic=False, options=_INDUCTOR)) if compile else (lambda fn: fn)
        )
        self._origins = compile_(geometry.local_origins)
        self._trace = compile_(self._trace_impl)
        self._surfaces = compile_(self._surfaces_impl)
        self._image = compile_(self._image_impl)
        # The number of crossing pixels changes with every render; the renderer marks it dynamic (and
        # only it: ``dynamic=True`` would also turn the scene's constants into inputs, 2x slower).
        compile_any = (lambda fn: torch.compile(fn, options=_INDUCTOR)) if compile else (lambda fn: fn)
        self._split_at = compile_any(self._split_at_impl)
        self._paint_at = compile_any(self._paint_at_impl)

    @classmethod
    def for_world(
        cls, world, cfg: CameraConfig, device: torch.device | str = "cpu", compile: bool = False
    ) -> Camera:
        """A camera for a :class:`cuprl.sim.world.World`."""
        return cls(SceneGeometry.from_world(world), surface_materials(world), cfg, device, compile)

    @property
    def num_materials(self) -> int:
        """Distinct materials (K): the rows of an :class:`~cuprl.sim.randomization.Appearance`'s tint."""
        return len(self.materials)

    def fixed_appearance(self, n: int) -> Appearance:
        """The configured water and lighting, untinted, for ``n`` views (cached per ``n``)."""
        if n not in self._fixed:
            self._fixed[n] = fixed_appearance(
                self.water, self.cfg.lighting, self.num_materials, n, self.device
            )
        return self._fixed[n]

    def render(
        self,
        pos: Tensor,
        yaw: Tensor,
        goal: Tensor,
        pitch: Tensor | None = None,
        appearance: Appearance | None = None,
    ) -> Frames:
        """Render the views of N cameras.

        Args:
            pos: (N, 3) m camera positions (inside the arena).
            yaw: (N,) rad headings.
            goal: (N, 3) m goal-marker centers.
            pitch: (N,) rad camera pitch (positive looks up); level if None.
            appearance: per-view water, sun and material colors (randomization, SPEC §5.3); the
                configured ones if None.

        Returns:
            :class:`Frames` with N views.
        """
        n = pos.shape[0]
        if pitch is None:
            pitch = torch.zeros_like(yaw)
        if appearance is None:
            appearance = self.fixed_appearance(n)
        elif appearance.num_envs != n or appearance.tint.shape[1] != self.num_materials:
            raise ShapeError(
                f"appearance is for {appearance.num_envs} views and {appearance.tint.shape[1]} materials; "
                f"this render has {n} views of {self.num_materials} materials"
            )
        looks = tuple(getattr(appearance, name) for name in _LOOKS)
        # Chunks of envs keep the per-pixel intermediate buffers cache-sized (measured: 64 envs per
        # chunk render ~30% more frames/s than 256 at once on a 2-core CPU).
        chunk = self.cfg.chunk_envs
        if n <= chunk:
            return Frames(*self._render_chunk(pos, yaw, pitch, goal, *looks))
        parts = [
            self._render_chunk(*args)
            for args in zip(*(x.split(chunk) for x in (pos, yaw, pitch, goal, *looks)))
        ]
        return Frames(*(torch.cat(outputs) for outputs in zip(*parts)))

    def _render_chunk(
        self, pos: Tensor, yaw: Tensor, pitch: Tensor, goal: Tensor, *looks
    ) -> tuple[Tensor, ...]:
        origins = self._origins(_split(pos))  # (P, 3, N, 1)
        rays = self._trace(pos, yaw, pitch, goal, origins)
        surfaces = self._surfaces(pos, yaw, pitch, rays) if self.cfg.render_rgb else None
        rgb, depth, depth_m, crosses = self._image(pos, yaw, pitch, rays, surfaces, *looks)
        if self._bounces:
            pixels = crosses.nonzero()  # (K, 2) (view, pixel) indices into (N, M)
            # Nothing to re-shade (a view from above the water, looking up) is common; it also keeps
            # the compiled stages from building a variant for zero pixels.
            if pixels.numel() > 0:
                torch._dynamo.maybe_mark_dynamic(pixels, 0)  # one build for every count (K >= 2)
                split = self._split_at(pixels, pos, yaw, pitch, goal)
                self._paint_at(rgb, pixels, pos, yaw, pitch, split, *looks)
        return rgb, depth, depth_m

    def _render_dense(
        self, pos: Tensor, yaw: Tensor, pitch: Tensor, goal: Tensor, *looks
    ) -> tuple[Tensor, ...]:
        """:meth:`_render_chunk` with the surface optics computed for every pixel (the plain reference).

        Every pixel's ray is split at the surface as if it crossed there, with no primitive culled,
        and the crossing pixels take the result. For tests and benchmarks; not compiled.
        """
        rays = self._trace_impl(pos, yaw, pitch, goal, self.geometry.local_origins(_split(pos)))
        surfaces = self._surfaces_impl(pos, yaw, pitch, rays) if self.cfg.render_rgb else None
        rgb, depth, depth_m, crosses = self._image_impl(pos, yaw, pitch, rays, surfaces, *looks)
        if self._bounces:
            n, h, w = rgb.shape[0], self.cfg.height_px, self.cfg.width_px
            colors = torch.stack(
                [to_srgb_u8(c) for c in self._dense_split_radiance(pos, yaw, pitch, goal, *looks)], 1
            )
            rgb = torch.where(crosses.reshape(n, 1, h, w) > 0, colors.reshape(n, 3, h, w), rgb)
        return rgb, depth, depth_m

    def _dense_split_radiance(self, pos: Tensor, yaw: Tensor, pitch: Tensor, goal: Tensor, *looks) -> tuple:
        """Linear (R, G, B), each (N, M): every pixel's ray split at the surface (meaningful where it
        crosses it), traced against every primitive. The reference for the gathered stages."""
        d = rotate_rays(self._rays, yaw, pitch)
        split = self._split_impl(pos, d, goal, cull=False)
        return self._split_radiance(pos, d, split, _Looks(*looks), cull=False)

    # ------------------------------------------------------------------ stages
    def _cast(
        self, o, d, goal: Tensor, origins: Tensor | None, t_min, half_space: int | None = None
    ) -> tuple[Tensor, Tensor]:
        """Nearest hit among the world and the goal marker: (t, surface id), each (N, M)."""
        t, surface = self.geometry.nearest(o, d, origins, t_min, half_space)
        half = (GOAL_HALF_M, GOAL_HALF_M, GOAL_HALF_M)
        goal_t, _ = ray_box(tuple(o[i] - goal[:, i : i + 1] for i in range(3)), d, half, t_min, normal=False)
        on_goal = goal_t < t
        return torch.minimum(goal_t, t), torch.where(on_goal, GOAL_SURFACE, surface)

    def _trace_impl(self, pos: Tensor, yaw: Tensor, pitch: Tensor, goal: Tensor, origins: Tensor) -> Tensor:
        """Distance and surface id of every pixel's nearest hit, packed as (2, N, M).

        The goal marker is surface :data:`GOAL_SURFACE`. This stage is the search over every primitive;
        packing its two results into one buffer makes it run once under ``torch.compile`` instead of
        being recomputed by each image output.
        """
        d = rotate_rays(self._rays, yaw, pitch)  # 3 x (N, M)
        return torch.stack(self._cast(_split(pos), d, goal, origins, EPS_T))

    def _surfaces_impl(self, pos: Tensor, yaw: Tensor, pitch: Tensor, rays: Tensor) -> Tensor:
        """(7, N, M) normal, texture-space point and material row of every pixel's primary hit."""
        d = rotate_rays(self._rays, yaw, pitch)
        return torch.stack(self._surface(_split(pos), d, rays[0], rays[1]))

    def _surface(self, o, d, t: Tensor, surface: Tensor, half_space: int | None = None) -> list[Tensor]:
        normal, local = self.geometry.surface_frame(o, d, t, surface, half_space)
        label = torch.full_like(surface, -1.0)
        for s_id, mat_row in enumerate(self._labels):
            label = torch.where(surface == float(s_id), float(mat_row), label)
        return [*normal, *local, label]

    def _image_impl(
        self,
        pos: Tensor,
        yaw: Tensor,
        pitch: Tensor,
        rays: Tensor,
        surfaces: Tensor | None,
        *looks: Tensor,
    ) -> tuple[Tensor, Tensor, Tensor, Tensor | None]:
        """Depth and RGB images along the straight primary rays, and which pixels cross the surface.

        Args:
            rays: (2, N, M) primary hits.
            surfaces: (7, N, M) from :meth:`_surfaces_impl`; None without RGB.
            looks: the :class:`Appearance` fields, in :data:`_LOOKS` order.

        Returns:
            (rgb, depth, depth_m, crosses): :class:`Frames` fields, and (N, M) float32, 1 for the pixels
            whose primary ray meets the surface before its hit, else 0 (None without surface optics or
            RGB). With surface optics the RGB of those pixels is still the straight ray's: the crossing
            stages overwrite it.
        """
        cfg = self.cfg
        n, h, w = pos.shape[0], cfg.height_px, cfg.width_px
        d = rotate_rays(self._rays, yaw, pitch)
        o = _split(pos)
        t, surface = rays[0], rays[1]
        crosses = None
        if cfg.depth_sees_surface or self._bounces:
            crosses = optics.crosses_surface(o[2], d[2], t)

        if cfg.render_depth:
            visible = surface != float(SKY)
            if cfg.depth_sees_surface:  # the Gazebo behaviour: the water plane is a depth surface
                t = torch.where(crosses, optics.surface_distance(o[2], d[2])[0], t)
                visible = visible | crosses
            axis = rotate_rays(self._axis, yaw, pitch)  # 3 x (N, 1)
            along_axis = t * (d[0] * axis[0] + d[1] * axis[1] + d[2] * axis[2])
            valid = visible & (along_axis >= cfg.depth_min_m) & (along_axis <= cfg.depth_max_m)
            depth_m = torch.where(valid, along_axis, cfg.depth_max_m).reshape(n, h, w)
            depth = encode_depth(along_axis, valid, cfg.depth_max_m).reshape(n, h, w)
        else:
            depth = torch.empty(n, 0, 0, dtype=torch.uint8, device=pos.device)
            depth_m = torch.empty(n, 0, 0, dtype=torch.float32, device=pos.device)

        if cfg.render_rgb:
            radiance = self._straight_radiance(o, d, rays, surfaces, _Looks(*looks))
            rgb = torch.stack([to_srgb_u8(c) for c in radiance], 1).reshape(n, 3, h, w)
        else:
            rgb = torch.empty(n, 0, 0, 0, dtype=torch.uint8, device=pos.device)
        # A float mask: stored as bool, it made this fused stage ~25% slower (measured on pool4).
        return rgb, depth, depth_m, (crosses.float() if self._bounces else None)

    def _straight_radiance(self, o, d, rays: Tensor, surfaces: Tensor, looks) -> tuple:
        """Linear (R, G, B), each (N, M), along the straight primary rays: the primary hit's radiance
        over the water the ray passes through (by geometry)."""
        j = self._shade(o, d, rays[0], rays[1], surfaces, looks)
        return optics.attenuate(j, optics.water_path_length(o[2], d[2], rays[0]), looks.water)

    # ------------------------------------------------------------------ the crossing pixels
    # Where a primary ray meets the surface z = 0 it splits into an upward and a downward ray, both
    # starting at the crossing point (SPEC §5.2): from air, the reflection goes up and the refraction
    # down; from water, the refraction goes up (or nowhere, past Snell's window) and the reflection
    # down. Each stays on its side of the surface, so it is traced against only the primitives that
    # reach that side (``cull``): in maze, the beams are all above the water.
    def _split_impl(self, pos: Tensor, d, goal: Tensor, cull: bool = True) -> Tensor:
        """Hits of the upward and downward rays, packed as (4, N, M): (t, surface) each, t in m from
        the crossing point.

        Args:
            pos, goal: (N, 3) the views, as in :meth:`render`.
            d: 3 x (N, M) world directions of their primary rays.
            cull: trace each ray against the primitives on its side only. Exact for the pixels that
                cross the surface; the rows of the others are placeholders.
        """
        path = _SurfacePaths(_split(pos), d)
        up = self._cast(path.point, path.up, goal, None, EPS_T, 1 if cull else None)
        down = self._cast(path.point, path.down, goal, None, EPS_T, -1 if cull else None)
        return torch.stack([*up, *down])

    def _split_radiance(self, pos: Tensor, d, split: Tensor, looks, cull: bool = True) -> tuple:
        """Linear (R, G, B), each (N, M), arriving at the camera from the two rays of
        :meth:`_split_impl`, mixed by the surface's Fresnel reflectance, each attenuated over its own
        water length (SPEC §5)."""
        path = _SurfacePaths(_split(pos), d)
        colors = []
        for d_i, t, surface, side in ((path.up, split[0], split[1], 1), (path.down, split[2], split[3], -1)):
            frame = self._surface(path.point, d_i, t, surface, side if cull else None)
            colors.append(self._shade(path.point, d_i, t, surface, frame, looks))
        # Water before the split: the camera's own leg, if it is under water. The upward ray then runs
        # in air; the downward one adds its whole length.
        before = torch.where(path.from_water, path.s, 0.0)
        i_up = optics.attenuate(colors[0], before, looks.water)
        i_down = optics.attenuate(colors[1], before + split[2], looks.water)
        w_up = path.up_weight
        return tuple(w_up * a + (1.0 - w_up) * b for a, b in zip(i_up, i_down))

    # Each gathered stage takes ``pixels`` (K, 2) int64, (view, pixel) indices into the (N, M) images,
    # and the per-view inputs of the whole chunk; it gathers one one-pixel view per crossing pixel
    # (shapes (K, 1)) and runs the dense code on them.
    def _pixel_views(self, pixels: Tensor, yaw: Tensor, pitch: Tensor, *per_view: Tensor) -> tuple:
        """(env, pix, d, *gathered): (K,) view and pixel indices, 3 x (K, 1) world ray directions, and
        each ``per_view`` tensor's rows for the K pixels."""
        env, pix = pixels[:, 0], pixels[:, 1]
        body = tuple(r[pix, None] for r in self._rays)
        return (env, pix, rotate_rays(body, yaw[env], pitch[env]), *(x[env] for x in per_view))

    def _split_at_impl(self, pixels: Tensor, pos: Tensor, yaw: Tensor, pitch: Tensor, goal: Tensor) -> Tensor:
        """(4, K, 1) :meth:`_split_impl` of the K crossing pixels."""
        _, _, d, pos, goal = self._pixel_views(pixels, yaw, pitch, pos, goal)
        return self._split_impl(pos, d, goal)

    def _paint_at_impl(
        self,
        rgb: Tensor,
        pixels: Tensor,
        pos: Tensor,
        yaw: Tensor,
        pitch: Tensor,
        split: Tensor,
        *looks: Tensor,
    ) -> None:
        """Overwrite the K pixels of ``rgb`` (N, 3, H, W) uint8 with :meth:`_split_radiance`, in place."""
        env, pix, d, pos, *looks = self._pixel_views(pixels, yaw, pitch, pos, *looks)
        radiance = self._split_radiance(pos, d, split, _Looks(*looks))
        # One (K, 3) scatter: a scatter per channel would make inductor compute the radiance three times.
        colors = torch.stack([to_srgb_u8(c[:, 0]) for c in radiance], 1)
        rgb.view(rgb.shape[0], 3, -1)[env, :, pix] = colors

    @property
    def _axis(self) -> tuple[Tensor, Tensor, Tensor]:
        one = torch.ones(1, device=self.device)
        return one, one * 0.0, one * 0.0

    # ------------------------------------------------------------------ shading
    def _shade(self, o, d, t: Tensor, surface: Tensor, frame, looks) -> tuple[Tensor, ...]:
        """Radiance (R, G, B) leaving each hit towards the ray (before the water along the way).

        ``frame``: the 7 rows of :meth:`_surface` (a (7, ...) tensor or a list)."""
        normal, local, label = tuple(frame[0:3]), tuple(frame[3:6]), frame[6]
        base = shading.albedo(label, local, self.materials, looks.tint, looks.texture_scale)
        is_sky = surface == float(SKY)
        on_goal = surface == GOAL_SURFACE
        z_hit = o[2] + t * d[2]
        under = z_hit < 0
        # Under water the sun shines through the surface: refracted towards the vertical, less what the
        # surface reflects, and dimmed with depth (SPEC §5.1).
        sun_w, sun_in = optics.sun_below_surface(looks.sun_dir)
        sun_dir = tuple(torch.where(under, sw, sa) for sw, sa in zip(sun_w, looks.sun_dir))
        sun_power = torch.where(under, looks.sun_intensity * sun_in, looks.sun_intensity)
        # The goal cube is small; light it as if it faced the sun half-way, so it stays visible.
        light = torch.where(
            on_goal,
            looks.ambient + 0.5 * sun_power,
            shading.irradiance(normal, sun_dir, sun_power, looks.ambient),
        )
        dim = optics.downwelling(-z_hit, looks.water)
        sky = shading.sky(d, self.cfg.lighting, looks.sun_dir, looks.sun_intensity)
        return tuple(
            torch.where(is_sky, sky[c], torch.where(on_goal, GOAL_COLOR[c], base[c]) * light * dim[c])
            for c in range(3)
        )


def _split(pos: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """(N, 3) positions as three (N, 1) columns, to broadcast against (N, M) rays."""
    return pos[:, 0:1], pos[:, 1:2], pos[:, 2:3]


class _SurfacePaths:
    """Where each ray meets the water surface, and the two rays that leave it there (SPEC §5.2).

    Pure arithmetic on the primary rays, cheap enough to recompute in every stage instead of passing
    it between them. Rays that never meet the surface get placeholders.

    Attributes:
        from_water: the camera is under water.
        s: m along the ray to the surface (0 where it never gets there).
        point: where it meets the surface (z = 0 exactly).
        up, down: directions of the upward and downward rays from there.
        up_weight: the upward ray's share of the light (Fresnel; the downward one has the rest).
    """

    def __init__(self, o, d):
        self.from_water = o[2] < 0
        self.s, _ = optics.surface_distance(o[2], d[2])
        d_t, total, _ = optics.refract_through_surface(d, self.from_water)
        self.point = (o[0] + self.s * d[0], o[1] + self.s * d[1], torch.zeros_like(self.s))
        # From water past Snell's window there is no refracted ray: its placeholder goes straight up,
        # so that it stays on its side (it carries no light).
        up_refracted = (
            torch.where(total, 0.0, d_t[0]),
            torch.where(total, 0.0, d_t[1]),
            torch.where(total, 1.0, d_t[2]),
        )
        reflected = optics.mirror(d)
        fw = self.from_water
        self.up = tuple(torch.where(fw, a, b) for a, b in zip(up_refracted, reflected))
        self.down = tuple(torch.where(fw, b, a) for a, b in zip(d_t, reflected))
        cos_air = torch.where(fw, d_t[2], d[2])
        reflectance = optics.surface_reflectance(cos_air, total)
        self.up_weight = torch.where(fw, 1.0 - reflectance, reflectance)


_LOOKS = ("beta_d", "beta_b", "b_inf", "k_d", "sun_dir", "sun_intensity", "ambient", "tint", "texture_scale")


class _Looks:
    """Per-view appearance as tensors shaped to broadcast against (N, M) pixels."""

    def __init__(self, beta_d, beta_b, b_inf, k_d, sun_dir, sun_intensity, ambient, tint, texture_scale):
        self.water = WaterCoefficients(
            *(tuple(x[:, c, None] for c in range(3)) for x in (beta_d, beta_b, b_inf, k_d))
        )
        self.sun_dir = tuple(sun_dir[:, c, None] for c in range(3))
        self.sun_intensity = sun_intensity[:, None]
        self.ambient = ambient[:, None]
        self.tint = tint
        self.texture_scale = texture_scale


def surface_materials(world) -> tuple:
    """The material of every surface label: each obstacle in order, then the wall, then the floor."""
    names = [prim.material for prim in world.obstacles]
    names += [world.arena.wall_material, world.arena.floor_material]
    return tuple(world.materials[name] for name in names)
