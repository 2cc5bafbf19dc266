"""The range sensor: a batched laser over the world's primitives (SPEC §4), planar by default.

An optional sensor for the state-based baselines *(ref code: the 20-beam laser of the ``sac``
baseline)*. Each of N vehicles casts ``beams`` horizontal rays from its body centre, spread evenly
over the field of view and centred on its heading; each beam reads the distance to the nearest
obstacle or arena wall, clipped to the sensor's range.

Ours, for privileged teachers in worlds whose obstacles a level scan misses (the mazes' horizontal and
tilted beams): ``elevations_deg`` gives several rows of beams, each row the planar fan tilted up (or
down) by its elevation; the readings are the rows one after another, in the order given. A tilted beam
can also hit the floor (the water surface stays invisible to every beam). The default, one row at
0 deg, is the ref code's laser.

Beam order and angles, as ROS ``sensor_msgs/LaserScan`` (``angle_min`` to ``angle_max``,
counter-clockwise): beam 0 points furthest to the **right**, the last beam furthest to the **left**.
Beam i makes the angle ``-fov/2 + i * fov / (beams - 1)`` with the heading (positive: to the left,
about +z in the ENU world frame); a single beam points straight ahead. With the default 20 beams over
270 deg the step is 270/19 = 14.2 deg, so no beam points exactly ahead: beams 9 and 10 lie at
-7.1 and +7.1 deg.

Ours: with ``rays_per_beam`` k > 1 each beam reads the nearest of k rays spread evenly over its own
sector (the ``step_deg`` around its angle, ray j at ``a_i + ((j + 0.5) / k - 0.5) * step``), a scan
min-pooled per sector. A single ray per beam can miss what lies between two beams: a box's corner
between two rays 14 deg apart reads as far as the faces behind it (docs/results.md, "Why the layout
teachers miss pool4-test"); k rays narrow that blind wedge k times while the reading stays ``beams``
long. k = 1 is the ref code's laser.

What the beams see: the obstacles and the arena walls, never the water surface (the ref code's laser
is a Gazebo ray sensor, which hits collision geometry only, and the surface has none), the floor (the
level beams never reach it) or the goal marker (a visual-only model in the ref code). Over the top of
the walls a beam sees nothing and reads ``max_m``.

The rays reuse :meth:`cuprl.sim.geometry.SceneGeometry.nearest`, the camera's search; the sensor stays
level when the camera pitches (the body has no pitch state: the vehicle flies level). When every
obstacle is an upright prism — a box turned about z only, or a cylinder with a vertical axis, as in
``empty``, ``pool4``, ``pool4-test`` and every random layout (the mazes' horizontal beams are not) — the
beams are cast against every prism of a kind at once, with the same ray tests
(:class:`~cuprl.sim.prisms.UprightPrisms`), instead of one primitive at a time; the two agree to float
rounding (tests). A batch whose envs fly worlds of their own (:class:`~cuprl.sim.prisms.RowGeometry`)
always takes that path, each row's beams against its own world's prisms.
The same code runs on CPU and CUDA and has no host synchronisation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor

from cuprl.errors import ConfigError
from cuprl.sim.geometry import EPS_T, SceneGeometry
from cuprl.sim.prisms import RowGeometry, UprightPrisms, UprightScene


@dataclass(frozen=True)
class RangeSensorConfig:
    """A range sensor centred on the heading (SPEC §4): one level fan of beams, or several tilted rows.

    Attributes:
        enabled: read the sensor every step and add ``ranges`` to the observation (ours: off; on for
            the state-based ``sac`` baseline).
        beams: number of beams *(ref code: 20)*.
        fov_deg: deg, angle from the first (rightmost) beam to the last (leftmost) *(ref code: 270)*.
        min_m, max_m: m, the sensor's range *(ref code: 0.5, 10)*; closer hits read ``min_m``, farther
            ones and misses read ``max_m``.
        elevations_deg: deg above the horizontal of each row of ``beams`` beams (negative: down), in
            reading order *(ours; ref code: one level row, ``(0.0,)``)*.
        rays_per_beam: rays cast per beam, spread over the beam's sector; the beam reads the nearest
            *(ours; ref code: 1)*.
    """

    enabled: bool = False
    beams: int = 20
    fov_deg: float = 270.0
    min_m: float = 0.5
    max_m: float = 10.0
    elevations_deg: tuple[float, ...] = (0.0,)
    rays_per_beam: int = 1

    def __post_init__(self) -> None:
        if not isinstance(self.enabled, bool):
            raise ConfigError(f"RangeSensorConfig.enabled={self.enabled!r} must be true or false")
        if not isinstance(self.beams, int) or isinstance(self.beams, bool) or not 1 <= self.beams <= 4096:
            raise ConfigError(f"RangeSensorConfig.beams={self.beams!r} must be an integer in [1, 4096]")
        k = self.rays_per_beam
        if not isinstance(k, int) or isinstance(k, bool) or not 1 <= k <= 64:
            raise ConfigError(f"RangeSensorConfig.rays_per_beam={k!r} must be an integer in [1, 64]")
        if not isinstance(self.fov_deg, (int, float)) or not 0.0 <= self.fov_deg <= 360.0:
            raise ConfigError(f"RangeSensorConfig.fov_deg={self.fov_deg!r} must be a number in [0, 360] deg")
        rows = self.elevations_deg
        numbers = isinstance(rows, (tuple, list)) and all(
            isinstance(e, (int, float)) and not isinstance(e, bool) and -90.0 <= e <= 90.0 for e in rows
        )
        if not numbers or not 1 <= len(rows) <= 64:
            raise ConfigError(
                f"RangeSensorConfig.elevations_deg={rows!r} must be a list of 1 to 64 angles in [-90, 90] deg"
            )
        object.__setattr__(self, "elevations_deg", tuple(float(e) for e in rows))  # frozen: set once, here
        lo, hi = self.min_m, self.max_m
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in (lo, hi)):
            raise ConfigError(f"RangeSensorConfig range [{lo!r}, {hi!r}] m must be numbers")
        if not 0.0 <= lo < hi < float("inf"):
            raise ConfigError(
                f"RangeSensorConfig range [min_m={lo}, max_m={hi}] m must satisfy 0 <= min_m < max_m < inf"
            )

    @property
    def readings(self) -> int:
        """Values per reading: ``beams`` per row of ``elevations_deg``."""
        return self.beams * len(self.elevations_deg)

    @property
    def step_deg(self) -> float:
        """deg between neighbouring beams (0 for a single beam)."""
        return self.fov_deg / (self.beams - 1) if self.beams > 1 else 0.0

    def beam_angles_rad(self) -> tuple[float, ...]:
        """rad, each beam's angle from the heading, beam 0 first (rightmost; positive is to the left)."""
        half = math.radians(self.fov_deg) / 2.0
        step = math.radians(self.step_deg)
        return tuple(-half + i * step for i in range(self.beams)) if self.beams > 1 else (0.0,)

    def ray_angles_rad(self) -> tuple[float, ...]:
        """rad, every ray's angle from the heading, beam by beam (beam 0's ``rays_per_beam`` rays first,
        right to left); the beams' own angles when ``rays_per_beam`` is 1."""
        k, step = self.rays_per_beam, math.radians(self.step_deg)
        offsets = [((j + 0.5) / k - 0.5) * step for j in range(k)]
        return tuple(a + o for a in self.beam_angles_rad() for o in offsets)


class RangeSensor:
    """Reads N range sensors of one world at once.

    Args:
        geometry: the world's geometry, its stacked prisms (:class:`~cuprl.sim.prisms.UprightScene`, whose
            stacks the sensor then shares), or one world per env row (:class:`~cuprl.sim.prisms.RowGeometry`).
        cfg: the sensor (``cfg.enabled`` is the simulator's business; a sensor built here always reads).
        device: where the readings are computed.
    """

    def __init__(
        self,
        geometry: SceneGeometry | UprightScene | RowGeometry,
        cfg: RangeSensorConfig,
        device: torch.device | str = "cpu",
    ) -> None:
        if isinstance(geometry, UprightScene):  # its stacks, not a second copy of them
            geometry, prisms = geometry.scene, geometry.prisms
        elif isinstance(geometry, RowGeometry):
            prisms = geometry.prisms
        else:
            prisms = UprightPrisms.of(geometry, device)
        self.geometry = geometry
        self.cfg = cfg
        self.device = torch.device(device)
        self.angles = torch.tensor(cfg.beam_angles_rad(), dtype=torch.float32, device=self.device)
        # float64 ray angles, then float32 components: rays symmetric about the heading stay exact mirrors.
        angles = torch.tensor(cfg.ray_angles_rad(), dtype=torch.float64, device=self.device)
        rows = torch.tensor(cfg.elevations_deg, dtype=torch.float64, device=self.device).deg2rad()
        # Row r's ray i, in the body frame: cos e_r (cos a_i, sin a_i) horizontally, sin e_r up; flattened
        # row by row. A level row keeps exactly the planar components (cos 0 = 1, sin 0 = 0).
        level = rows.cos()[:, None]
        self._cos = (level * angles.cos()).flatten().to(torch.float32)
        self._sin = (level * angles.sin()).flatten().to(torch.float32)
        rays = angles.numel()
        self._up = rows.sin()[:, None].expand(-1, rays).flatten().to(torch.float32)  # 0 for a level row
        self._prisms = prisms

    @property
    def num_beams(self) -> int:
        """Values per sensor reading (``cfg.readings``: beams times rows)."""
        return self.cfg.readings

    def read(self, pos: Tensor, yaw: Tensor) -> Tensor:
        """The ranges of N sensors.

        Args:
            pos: (N, 3) m sensor positions (the body centres, inside the arena).
            yaw: (N,) rad headings.

        Returns:
            (N, readings) float32 m, the rows of ``elevations_deg`` one after another, each in the beam
            order of the module docstring; clipped to [min_m, max_m].
        """
        pos = pos.to(device=self.device, dtype=torch.float32)
        yaw = yaw.to(device=self.device, dtype=torch.float32)
        # World direction of ray i: the body-frame (cos a_i, sin a_i, 0) turned by the heading.
        cy, sy = torch.cos(yaw)[:, None], torch.sin(yaw)[:, None]
        dx = cy * self._cos - sy * self._sin  # cos(yaw + a_i)
        dy = sy * self._cos + cy * self._sin  # sin(yaw + a_i)
        dz = self._up.expand_as(dx)
        d = (dx, dy, dz)
        o = (pos[:, 0:1], pos[:, 1:2], pos[:, 2:3])  # (N, 1): one origin per sensor, shared by its beams
        if self._prisms is None:
            t, _ = self.geometry.nearest(o, d, self.geometry.local_origins(o), EPS_T)
        else:
            t, _ = self.geometry.walls_and_floor(o, d)
            t = torch.minimum(t, self._prisms.nearest(pos, dx, dy, dz, EPS_T))
        if self.cfg.rays_per_beam > 1:  # each beam: the nearest of its sector's rays
            t = t.view(t.shape[0], self.cfg.readings, self.cfg.rays_per_beam).amin(-1)
        return t.clamp(self.cfg.min_m, self.cfg.max_m)

    @classmethod
    def for_world(cls, world, cfg: RangeSensorConfig, device: torch.device | str = "cpu") -> RangeSensor:
        """A sensor for a :class:`cuprl.sim.world.World`."""
        return cls(SceneGeometry.from_world(world), cfg, device)
