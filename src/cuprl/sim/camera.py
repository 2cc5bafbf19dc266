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

from cuprl.errors import ConfigError
from cuprl.sim import optics, shading
from cuprl.sim.geometry import EPS_T, SKY, SceneGeometry, ray_box
from cuprl.sim.randomization import Appearance, fixed_appearance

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
       ``bounce`` traces their reflected ray (from the camera mirrored in z = 0, so it shares one origin
       per env) and refracted ray (from the crossing point); ``surfaces`` frames both hits; ``colors``
       mixes their radiance by Fresnel reflectance, each attenuated over its own water length (SPEC §5),
       and the result overwrites those pixels. These stages are compiled for any number of pixels.

    :meth:`_render_dense` runs the same stages with every pixel as a crossing candidate: the plain
    reference that the gathered rendering must reproduce.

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
        self._bounces = cfg.surface_optics and cfg.render_rgb
        self._fixed: dict[int, Appearance] = {}
        compile_ = (lambda fn: torch.compile(fn, dynamic=False)) if compile else (lambda fn: fn)
        self._origins = compile_(geometry.local_origins)
        self._trace = compile_(self._trace_impl)
        self._surfaces = compile_(self._surfaces_impl)
        self._image = compile_(self._image_impl)
        self._bounce = compile_(self._bounce_impl)  # every pixel's bounces: the dense reference only
        # The number of crossing pixels changes with every render; the renderer marks it dynamic (and
        # only it: ``dynamic=True`` would also turn the scene's constants into inputs, 2x slower).
        compile_any = torch.compile if compile else (lambda fn: fn)
        self._bounce_at = compile_any(self._bounce_at_impl)
        self._surfaces_at = compile_any(self._surfaces_at_impl)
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
            raise ValueError(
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
            pixels = crosses.flatten().nonzero().squeeze(1)  # (K,) flat indices into (N, M)
            # Nothing to re-shade (a view from above the water, looking up) is common; it also keeps
            # the compiled stages from building a variant for zero pixels.
            if pixels.numel() > 0:
                torch._dynamo.maybe_mark_dynamic(pixels, 0)  # one build for every count (K >= 2)
                paths = self._bounce_at(pixels, pos, yaw, pitch, goal, rays)
                surfaces = self._surfaces_at(pixels, pos, yaw, pitch, paths)
                self._paint_at(rgb, pixels, pos, yaw, pitch, paths, surfaces, *looks)
        return rgb, depth, depth_m

    def _render_dense(
        self, pos: Tensor, yaw: Tensor, pitch: Tensor, goal: Tensor, *looks
    ) -> tuple[Tensor, ...]:
        """:meth:`_render_chunk` with the surface optics computed for every pixel (the plain reference).

        The reflected and refracted rays of the pixels that do not cross the surface are placeholders
        that the shading weighs out. For tests and benchmarks.
        """
        rays = self._trace(pos, yaw, pitch, goal, self._origins(_split(pos)))
        if self._bounces:
            mirrored = self._origins(_split(pos * torch.tensor([1.0, 1.0, -1.0], device=pos.device)))
            rays = torch.cat([rays, self._bounce(pos, yaw, pitch, goal, rays, mirrored)])
        surfaces = self._surfaces(pos, yaw, pitch, rays) if self.cfg.render_rgb else None
        return self._image(pos, yaw, pitch, rays, surfaces, *looks)[:3]

    # ------------------------------------------------------------------ stages
    def _cast(self, o, d, goal: Tensor, origins: Tensor | None, t_min) -> tuple[Tensor, Tensor]:
        """Nearest hit among the world and the goal marker: (t, surface id), each (N, M)."""
        t, surface = self.geometry.nearest(o, d, origins, t_min)
        half = (GOAL_HALF_M, GOAL_HALF_M, GOAL_HALF_M)
        goal_t, _ = ray_box(tuple(o[i] - goal[:, i : i + 1] for i in range(3)), d, half, t_min)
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

    def _bounce_impl(
        self,
        pos: Tensor,
        yaw: Tensor,
        pitch: Tensor,
        goal: Tensor,
        rays: Tensor,
        mirrored_origins: Tensor | None,
        body=None,
    ) -> Tensor:
        """Hits of the reflected and refracted rays at the surface, packed as (4, N, M).

        Args:
            pos, yaw, pitch, goal: the views, as in :meth:`render`.
            rays: (2, N, M) primary hits (:meth:`_trace_impl`).
            mirrored_origins: (P, 3, N, 1) the mirrored cameras in every primitive's frame, or None to
                transform them per pixel.
            body: 3 x (N, M) body-frame rays, one set per view; the camera's pixels if None.

        Rows: reflected (t, surface), t counted from the camera, so it is the whole path length;
        refracted (t, surface), t counted from the crossing point. Rows of pixels whose ray stays in its
        medium are placeholders that the image stage ignores.
        """
        d = rotate_rays(self._rays if body is None else body, yaw, pitch)
        o = _split(pos)
        path = _SurfacePaths(o, d, rays[0])
        # The reflection of a ray is the straight line from the camera's mirror image through the
        # crossing point, so it shares one origin per env (cheap local transforms); it starts at s.
        o_m = (o[0], o[1], -o[2])
        t_min = torch.where(path.crosses, path.s, EPS_T)
        reflected = self._cast(o_m, optics.mirror(d), goal, mirrored_origins, t_min)
        refracted = self._cast(path.point, path.d_t, goal, None, EPS_T)
        return torch.stack([*reflected, *refracted])

    def _surfaces_impl(self, pos: Tensor, yaw: Tensor, pitch: Tensor, rays: Tensor, body=None) -> Tensor:
        """Normal, texture-space point and material row of the hits each pixel sees.

        Args:
            rays: (2, N, M) primary hits, or (6, N, M) with the bounced ones (:meth:`_bounce_impl`).
            body: 3 x (N, M) body-frame rays, one set per view; the camera's pixels if None.

        Returns:
            (7, N, M) for the primary hit alone, or (14, N, M) with surface optics: the transmitted path
            (the primary hit where the ray stays in its medium, else the refracted hit), then the
            reflected path.
        """
        d = rotate_rays(self._rays if body is None else body, yaw, pitch)
        o = _split(pos)
        if rays.shape[0] == 2:
            return torch.stack(self._surface(o, d, rays[0], rays[1]))
        path = _SurfacePaths(o, d, rays[0])
        o_a, d_a, t_a, s_a = path.transmitted(rays)
        o_m = (o[0], o[1], -o[2])
        return torch.stack(
            [*self._surface(o_a, d_a, t_a, s_a), *self._surface(o_m, optics.mirror(d), rays[2], rays[3])]
        )

    def _surface(self, o, d, t: Tensor, surface: Tensor) -> list[Tensor]:
        normal, local = self.geometry.surface_frame(o, d, t, surface)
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
        """Depth and RGB images, and which pixels cross the water surface.

        Args:
            rays: (2, N, M) primary hits, or (6, N, M) with the bounced ones.
            surfaces: (7 or 14, N, M) from :meth:`_surfaces_impl`; None without RGB.
            looks: the :class:`Appearance` fields, in :data:`_LOOKS` order.

        Returns:
            (rgb, depth, depth_m, crosses): :class:`Frames` fields, and (N, M) bool, the pixels whose
            primary ray meets the surface before its hit (None without surface optics or RGB).
        """
        cfg = self.cfg
        n, h, w = pos.shape[0], cfg.height_px, cfg.width_px
        d = rotate_rays(self._rays, yaw, pitch)
        o = _split(pos)
        t, surface = rays[0], rays[1]
        crosses = None
        if cfg.depth_sees_surface or self._bounces:
            s, crosses = optics.surface_crossing(o[2], d[2], t)

        if cfg.render_depth:
            visible = surface != float(SKY)
            if cfg.depth_sees_surface:  # the Gazebo behaviour: the water plane is a depth surface
                t = torch.where(crosses, s, t)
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
            radiance = self._radiance(o, d, rays, surfaces, _Looks(*looks))
            rgb = torch.stack([to_srgb_u8(c) for c in radiance], 1).reshape(n, 3, h, w)
        else:
            rgb = torch.empty(n, 0, 0, 0, dtype=torch.uint8, device=pos.device)
        return rgb, depth, depth_m, (crosses if self._bounces else None)

    # ------------------------------------------------------------------ the crossing pixels
    # Each stage takes ``pixels`` (K,) int64, flat indices into the (N, M) images, and the per-view
    # inputs of the whole chunk; it gathers one one-pixel view per crossing pixel (shapes (K, 1)) and
    # runs the dense stage's code on them.
    def _pixel_views(self, pixels: Tensor, *per_view: Tensor) -> tuple:
        """(env, pix, body, *gathered): (K,) view and pixel indices, 3 x (K, 1) body rays, and each
        ``per_view`` tensor's rows for the K pixels."""
        m = self._rays[0].shape[0]
        env, pix = pixels // m, pixels % m
        body = tuple(r[pix, None] for r in self._rays)
        return (env, pix, body, *(x[env] for x in per_view))

    def _bounce_at_impl(
        self,
        pixels: Tensor,
        pos: Tensor,
        yaw: Tensor,
        pitch: Tensor,
        goal: Tensor,
        rays: Tensor,
    ) -> Tensor:
        """Primary, reflected and refracted hits of the K pixels, packed as (6, K, 1) (:meth:`_bounce_impl`).

        ``rays`` is the chunk's (2, N, M) primary trace. The mirrored camera's position in each
        primitive's frame is recomputed per pixel: a few multiply-adds, measured cheaper than gathering
        the per-view table (maze: 421 -> 326 ms per 256 views).
        """
        env, pix, body, pos, yaw, pitch, goal = self._pixel_views(pixels, pos, yaw, pitch, goal)
        primary = rays[:, env, pix, None]
        bounced = self._bounce_impl(pos, yaw, pitch, goal, primary, None, body)
        return torch.cat([primary, bounced])

    def _surfaces_at_impl(
        self, pixels: Tensor, pos: Tensor, yaw: Tensor, pitch: Tensor, paths: Tensor
    ) -> Tensor:
        """(14, K, 1) surface frames of the K pixels' two paths (:meth:`_surfaces_impl`)."""
        _, _, body, pos, yaw, pitch = self._pixel_views(pixels, pos, yaw, pitch)
        return self._surfaces_impl(pos, yaw, pitch, paths, body)

    def _paint_at_impl(
        self,
        rgb: Tensor,
        pixels: Tensor,
        pos: Tensor,
        yaw: Tensor,
        pitch: Tensor,
        paths: Tensor,
        surfaces: Tensor,
        *looks: Tensor,
    ) -> None:
        """Overwrite the K pixels of ``rgb`` (N, 3, H, W) uint8 with their reflection and refraction mixed
        (:meth:`_radiance`), in place."""
        env, pix, body, pos, yaw, pitch, *looks = self._pixel_views(pixels, pos, yaw, pitch, *looks)
        radiance = self._radiance(_split(pos), rotate_rays(body, yaw, pitch), paths, surfaces, _Looks(*looks))
        colors = torch.stack([to_srgb_u8(c[:, 0]) for c in radiance], 1)  # (K, 3)
        rgb.view(rgb.shape[0], 3, -1)[env, :, pix] = colors

    @property
    def _axis(self) -> tuple[Tensor, Tensor, Tensor]:
        one = torch.ones(1, device=self.device)
        return one, one * 0.0, one * 0.0

    # ------------------------------------------------------------------ shading
    def _radiance(self, o, d, rays: Tensor, surfaces: Tensor, looks) -> tuple:
        """Linear radiance (R, G, B), each (N, M), arriving at the camera along each pixel's ray."""
        in_water = o[2] < 0
        if rays.shape[0] == 2:  # straight rays through the surface: one path, water length by geometry
            r_w = optics.water_path_length(o[2], d[2], rays[0])
            j = self._shade(o, d, rays[0], rays[1], surfaces[0:7], looks)
            return optics.attenuate(j, r_w, looks.water)
        path = _SurfacePaths(o, d, rays[0])
        o_a, d_a, t_a, s_a = path.transmitted(rays)
        # Water along each path: the transmitted one is in water before the surface (camera below) or
        # after it (camera above); the reflected one stays in the camera's medium all the way.
        r_a = torch.where(
            in_water, torch.where(path.crosses, path.s, t_a), torch.where(path.crosses, t_a, 0.0)
        )
        r_b = torch.where(in_water, rays[2], 0.0)
        j_a = self._shade(o_a, d_a, t_a, s_a, surfaces[0:7], looks)
        o_m = (o[0], o[1], -o[2])
        j_b = self._shade(o_m, optics.mirror(d), rays[2], rays[3], surfaces[7:14], looks)
        i_a = optics.attenuate(j_a, r_a, looks.water)
        i_b = optics.attenuate(j_b, r_b, looks.water)
        reflect = torch.where(path.crosses, path.reflectance, 0.0)
        return tuple(a + reflect * (b - a) for a, b in zip(i_a, i_b))

    def _shade(self, o, d, t: Tensor, surface: Tensor, frame: Tensor, looks) -> tuple[Tensor, ...]:
        """Radiance (R, G, B) leaving each hit towards the ray (before the water along the way)."""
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
    """Where each primary ray meets the water surface, and what becomes of it there (SPEC §5.2).

    Pure arithmetic on the primary rays, cheap enough to recompute in every stage instead of passing
    it between them.

    Args:
        o, d: the primary rays.
        t: their primary hit distances, if known (then ``crosses`` and ``reflectance`` are set).
    """

    def __init__(self, o, d, t: Tensor | None = None):
        self.o, self.d = o, d
        self.from_water = o[2] < 0
        self.s, toward = optics.surface_distance(o[2], d[2])  # s is 0 where the ray never gets there
        d_t, self.total, eta = optics.refract_through_surface(d, self.from_water)
        # Rays that never meet the surface keep their own direction as a placeholder refracted ray.
        self.d_t = tuple(torch.where(toward, a, b) for a, b in zip(d_t, d))
        self.eta = torch.where(toward, eta, 1.0)
        s = self.s
        self.point = (o[0] + s * d[0], o[1] + s * d[1], torch.where(toward, 0.0, o[2]))
        if t is not None:
            self.crosses = toward & (self.s < t)
            cos_air = torch.where(self.from_water, d_t[2], d[2])
            self.reflectance = optics.surface_reflectance(cos_air, self.total)

    def transmitted(self, rays: Tensor):
        """(origin, direction, t, surface) of the path each pixel sees without reflection."""
        c = self.crosses
        o_a = tuple(torch.where(c, p, o) for p, o in zip(self.point, self.o))
        d_a = tuple(torch.where(c, t, d) for t, d in zip(self.d_t, self.d))
        return o_a, d_a, torch.where(c, rays[4], rays[0]), torch.where(c, rays[5], rays[1])


_LOOKS = ("beta_d", "beta_b", "b_inf", "k_d", "sun_dir", "sun_intensity", "ambient", "tint", "texture_scale")


class _Looks:
    """Per-view appearance as tensors shaped to broadcast against (N, M) pixels."""

    def __init__(self, beta_d, beta_b, b_inf, k_d, sun_dir, sun_intensity, ambient, tint, texture_scale):
        self.water = optics.WaterCoefficients(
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
