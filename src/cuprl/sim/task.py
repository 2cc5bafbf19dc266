"""The navigation task: pose vector, reward (paper eq. 3), collision, and start/goal sampling.

Pure functions of batched tensors; the simulator strings them together.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor

from cuprl.config import check_choice
from cuprl.errors import ConfigError
from cuprl.sim import rng
from cuprl.sim.dynamics import wrap_angle
from cuprl.sim.geometry import SceneGeometry
from cuprl.sim.world import SCENARIOS
from cuprl.sim.world_checks import VehicleLimits

# Step events (info["event"]).
EVENT_NONE = 0
EVENT_ARRIVED = 1
EVENT_COLLIDED = 2
EVENT_TIMEOUT = 3
EVENT_NAMES = ("none", "arrived", "collided", "timeout")

POSE_MODES = ("paper", "ref9", "paper_vel")
POSE_DIMS = {"paper": 4, "ref9": 9, "paper_vel": 8}
REWARD_MODES = ("paper", "ref")
_LIMITS = VehicleLimits()
"""The vehicle's limits have one home, the world checks' :class:`VehicleLimits` (torch-free, so loading a
world can check them); the task's defaults are those values."""


@dataclass(frozen=True)
class TaskConfig:
    """What the agent must do, and how it is scored.

    Attributes:
        scenario: None for training episodes (random starts and goals, the goal respawns on arrival);
            "air-water" or "water-air" for the world's fixed evaluation scenario (episode ends on arrival).
        pose: "paper" -> [d_t, yaw error, pitch to goal, z] (paper); "ref9" -> the ref code's 9 values
            [yaw error, pitch, d_t, x, y, z, gx, gy, gz].
        reward: "paper" (eq. 3) or "ref" (the ref code's surface-band bonus and deep-water reward, see
            :func:`reward`).
        arrive_radius_m: goal reached when d_t < this (paper: 0.4).
        collision_radius_m: collision when the center is closer than this to an obstacle or wall
            (paper: 0.62).
        floor_limit_z_m, ceiling_limit_z_m: collision below / above these heights (ref code).
        reward_arrive, reward_collide, progress_scale: eq. 3's r_arrive, r_collide and c_navigating (paper).
        air_z_m, water_z_m: height ranges of sampled starts and goals in each medium (paper / SPEC §6).
        clearance_m: sampled starts and goals are at least this far from obstacles and walls (SPEC §6).
        min_goal_distance_m: sampled goals are at least this far from the vehicle (ours).
        start_jitter_m, start_jitter_yaw_rad: scenario start jitter, uniform +- (SPEC §9).
        sample_candidates: candidates drawn per sampled position; the first valid one is kept (ours).
        transition_fraction: share in [0, 1] of training episodes that are *transition episodes*: they
            start in water just under the surface, their first goal in the air; a per-episode uniform
            draw keyed by (seed, episode) decides. Training episodes only (``scenario`` None); 0 leaves
            every draw as without it (ours, issue 15).
        transition_start_z_m: height range of a transition episode's start, m; inside
            (floor_limit_z_m, 0). Its x, y are drawn as for any start (ours, issue 15).
        training_margin_m: m >= 0; training episodes (``scenario`` None) collide this much farther from
            obstacles and walls than ``collision_radius_m``, so that a policy learns to keep a margin it
            does not need at test time; scenario episodes and every evaluation env ignore it (ours, issue
            12: 0).
        proximity_penalty: >= 0; each navigating step closer than ``proximity_m`` to an obstacle or wall
            costs up to this much, linearly from 0 at ``proximity_m`` to all of it at
            ``collision_radius_m`` (ours, issue 12; paper: 0, eq. 3 has no such term). Unlike
            ``training_margin_m`` it makes no gap impassable: it pays for flying down a gap's middle.
        proximity_m: m, where the proximity penalty starts; must exceed ``collision_radius_m`` when the
            penalty is on (ours: 1.0).
        step_penalty: >= 0; each navigating step costs this much, so that a policy pays for hovering in
            front of an obstacle as it does not under eq. 3, whose progress term is 0 there (ours, issue
            12; paper: 0).
    """

    scenario: str | None = None
    pose: str = "paper"
    reward: str = "paper"
    arrive_radius_m: float = 0.4
    collision_radius_m: float = _LIMITS.collision_radius_m
    floor_limit_z_m: float = _LIMITS.floor_limit_z_m
    ceiling_limit_z_m: float = _LIMITS.ceiling_limit_z_m
    reward_arrive: float = 1.0
    reward_collide: float = -1.0
    progress_scale: float = 0.1
    air_z_m: tuple[float, float] = _LIMITS.air_z_m
    water_z_m: tuple[float, float] = _LIMITS.water_z_m
    clearance_m: float = _LIMITS.clearance_m
    min_goal_distance_m: float = 1.5
    start_jitter_m: float = _LIMITS.start_jitter_m
    start_jitter_yaw_rad: float = math.radians(5.0)
    sample_candidates: int = _LIMITS.sample_candidates
    transition_fraction: float = 0.0
    transition_start_z_m: tuple[float, float] = (-0.4, -0.15)
    training_margin_m: float = 0.0
    proximity_penalty: float = 0.0
    proximity_m: float = 1.0
    step_penalty: float = 0.0

    def __post_init__(self) -> None:
        for name in ("air_z_m", "water_z_m", "transition_start_z_m"):
            value = getattr(self, name)
            if not (isinstance(value, (tuple, list)) and len(value) == 2):
                raise ConfigError(f"task.{name}={value!r} must be a (low, high) pair in m")
            # TOML gives lists; keep tuples so the frozen config stays hashable.
            object.__setattr__(self, name, (float(value[0]), float(value[1])))
        if self.scenario is not None:
            check_choice("task.scenario", self.scenario, (None, *SCENARIOS))
        check_choice("task.pose", self.pose, POSE_MODES)
        check_choice("task.reward", self.reward, REWARD_MODES)
        for name in ("air_z_m", "water_z_m", "transition_start_z_m"):
            lo, hi = getattr(self, name)
            if not lo < hi:
                raise ConfigError(
                    f"task.{name}={getattr(self, name)!r} must be an increasing (low, high) pair"
                )
        if self.air_z_m[0] <= 0 or self.water_z_m[1] >= 0:
            raise ConfigError("task.air_z_m must lie above z = 0 and task.water_z_m below it")
        if not (self.floor_limit_z_m < self.water_z_m[0] and self.air_z_m[1] < self.ceiling_limit_z_m):
            raise ConfigError("task: sampling ranges must lie inside (floor_limit_z_m, ceiling_limit_z_m)")
        if self.sample_candidates < 1:
            raise ConfigError(f"task.sample_candidates={self.sample_candidates} must be >= 1")
        lo, hi = self.transition_start_z_m
        if not (self.floor_limit_z_m < lo and hi < 0):
            raise ConfigError(
                f"task.transition_start_z_m={self.transition_start_z_m!r} must lie under the surface, "
                f"inside (floor_limit_z_m, 0) = ({self.floor_limit_z_m}, 0)"
            )
        fraction = self.transition_fraction
        if isinstance(fraction, bool) or not isinstance(fraction, (int, float)) or not 0 <= fraction <= 1:
            raise ConfigError(f"task.transition_fraction={fraction!r} must be a number in [0, 1]")
        object.__setattr__(self, "transition_fraction", float(fraction))
        margin = self.training_margin_m
        if isinstance(margin, bool) or not isinstance(margin, (int, float)) or not 0 <= margin < math.inf:
            raise ConfigError(f"task.training_margin_m={margin!r} must be a finite number of m >= 0")
        object.__setattr__(self, "training_margin_m", float(margin))
        for name in ("proximity_penalty", "proximity_m", "step_penalty"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 <= value < math.inf:
                raise ConfigError(f"task.{name}={value!r} must be a finite number >= 0")
            object.__setattr__(self, name, float(value))
        if self.proximity_penalty > 0 and self.proximity_m <= self.collision_radius_m:
            raise ConfigError(
                f"task.proximity_m={self.proximity_m} must exceed collision_radius_m="
                f"{self.collision_radius_m} when task.proximity_penalty is on"
            )

    @property
    def pose_dim(self) -> int:
        """Length of the pose vector."""
        return POSE_DIMS[self.pose]

    @property
    def collision_clearance_m(self) -> float:
        """The vehicle collides closer than this to an obstacle or wall: ``collision_radius_m``, plus
        ``training_margin_m`` in training episodes."""
        margin = self.training_margin_m if self.scenario is None else 0.0
        return self.collision_radius_m + margin

    @property
    def respawn_goal(self) -> bool:
        """Training episodes go on after an arrival with a new goal; scenario episodes end."""
        return self.scenario is None


VELOCITY_BOUND_MPS = 10.0
"""m/s, the loose bound of each velocity component of the ``paper_vel`` pose (the commands reach 0.3; a
fall in air under the ``hydrone`` model stays well below it inside the ceiling limit)."""
YAW_RATE_BOUND_RPS = 10.0
"""rad/s, the loose bound of the ``paper_vel`` pose's yaw rate (the commands reach 0.3)."""


def pose_bounds(mode: str, half_width_m: float) -> tuple[list[float], list[float]]:
    """Loose (low, high) bounds of the pose vector inside an arena of the given half width."""
    pi, half_pi, reach = math.pi, math.pi / 2, 2.0 * math.sqrt(3.0) * (half_width_m + 1.0)
    paper_lo, paper_hi = [0.0, -pi, -half_pi, -2.0], [reach, pi, half_pi, 6.0]
    if mode == "paper":
        return paper_lo, paper_hi
    if mode == "paper_vel":
        v, w = VELOCITY_BOUND_MPS, YAW_RATE_BOUND_RPS
        return [*paper_lo, -v, -v, -v, -w], [*paper_hi, v, v, v, w]
    xyz_lo, xyz_hi = [-half_width_m - 1, -half_width_m - 1, -2.0], [half_width_m + 1, half_width_m + 1, 6.0]
    return [-pi, -half_pi, 0.0, *xyz_lo, *xyz_lo], [pi, half_pi, reach, *xyz_hi, *xyz_hi]


def pose_vector(
    pos: Tensor,
    yaw: Tensor,
    goal: Tensor,
    mode: str = "paper",
    vel: Tensor | None = None,
    yaw_rate: Tensor | None = None,
) -> Tensor:
    """The pose observation.

    Args:
        pos: (N, 3) m. yaw: (N,) rad. goal: (N, 3) m.
        mode: "paper", "ref9" or "paper_vel" (see :class:`TaskConfig`).
        vel: (N, 3) m/s world-frame velocity and yaw_rate: (N,) rad/s; needed by "paper_vel" only.

    Returns:
        (N, 4), (N, 9) or (N, 8) float32. Angles in rad: yaw error in (-pi, pi] (positive: goal to the
        left), pitch to goal in [-pi/2, pi/2] (positive: goal above). "paper_vel" appends the velocity in
        the body frame: forward (along the heading), lateral (positive left), vertical (world up), and
        the yaw rate.

    Raises:
        ValueError: "paper_vel" without ``vel`` or ``yaw_rate``.
    """
    delta = goal - pos
    horizontal = torch.sqrt(delta[:, 0] ** 2 + delta[:, 1] ** 2)
    dist = torch.sqrt(horizontal**2 + delta[:, 2] ** 2)
    yaw_err = wrap_angle(torch.atan2(delta[:, 1], delta[:, 0]) - yaw)
    pitch = torch.atan2(delta[:, 2], horizontal)
    if mode == "ref9":
        return torch.cat([torch.stack([yaw_err, pitch, dist], -1), pos, goal], -1)
    paper = [dist, yaw_err, pitch, pos[:, 2]]
    if mode == "paper_vel":
        if vel is None or yaw_rate is None:
            raise ValueError("pose mode 'paper_vel' needs the vehicle's velocity and yaw rate")
        cos, sin = torch.cos(yaw), torch.sin(yaw)
        forward = cos * vel[:, 0] + sin * vel[:, 1]
        lateral = cos * vel[:, 1] - sin * vel[:, 0]
        paper += [forward, lateral, vel[:, 2], yaw_rate]
    return torch.stack(paper, -1)


def distance(pos: Tensor, goal: Tensor) -> Tensor:
    """Euclidean distance (N,) between (N, 3) positions and goals."""
    return (goal - pos).norm(dim=-1)


def collided(cfg: TaskConfig, pos: Tensor, clearance: Tensor) -> Tensor:
    """(N,) bool: too close to an obstacle or wall, or beyond the floor / ceiling limits (SPEC §3)."""
    z = pos[:, 2]
    return (clearance < cfg.collision_clearance_m) | (z < cfg.floor_limit_z_m) | (z > cfg.ceiling_limit_z_m)


def reward(
    cfg: TaskConfig,
    prev_dist: Tensor,
    dist: Tensor,
    arrived: Tensor,
    crashed: Tensor,
    z: Tensor,
    clearance: Tensor | None = None,
) -> Tensor:
    """Paper eq. 3: +r_arrive on arrival, r_collide on collision, else c_navigating * (d_{t-1} - d_t).

    With ``cfg.reward == "ref"`` the ref code's shaping applies to navigating steps (issue 12 §7): in the
    band -0.23 < z < -0.05 just below the surface, +0.01 when the step's reward is positive, -0.01 when it
    is negative, nothing at zero; deeper than z = -0.75 the reward is *replaced* by -0.1.

    With ``cfg.proximity_penalty`` p > 0, a navigating step at ``clearance`` c from the nearest obstacle or
    wall also pays p * clamp((proximity_m - c) / (proximity_m - collision_radius_m), 0, 1).

    With ``cfg.step_penalty`` s > 0, every navigating step also pays s.

    Args: all (N,); z and clearance in m (clearance needed only with the proximity penalty). Returns (N,)
    float32.
    """
    progress = prev_dist - dist
    r = torch.where(
        arrived,
        torch.full_like(dist, cfg.reward_arrive),
        torch.where(crashed, torch.full_like(dist, cfg.reward_collide), cfg.progress_scale * progress),
    )
    if cfg.reward == "ref":
        # Shaping applies to the navigating branch only; arrival and collision keep their exact values.
        navigating = ~arrived & ~crashed
        band = navigating & (z > -0.23) & (z < -0.05)
        r = r + torch.where(band, 0.01 * torch.sign(r), 0.0)
        r = torch.where(navigating & (z < -0.75), torch.full_like(r, -0.1), r)
    if cfg.proximity_penalty > 0:
        if clearance is None:
            raise ValueError("reward: the proximity penalty needs the clearance")
        near = ((cfg.proximity_m - clearance) / (cfg.proximity_m - cfg.collision_radius_m)).clamp(0.0, 1.0)
        r = r - torch.where(~arrived & ~crashed, cfg.proximity_penalty * near, 0.0)
    if cfg.step_penalty > 0:
        r = r - torch.where(~arrived & ~crashed, cfg.step_penalty, 0.0)
    return r


def medium_z_range(cfg: TaskConfig, in_water: Tensor) -> tuple[Tensor, Tensor]:
    """Each row's medium's sampling heights: (low, high), each (N,) float32 m; ``in_water`` (N,) bool."""
    lo = torch.where(in_water, cfg.water_z_m[0], cfg.air_z_m[0])
    hi = torch.where(in_water, cfg.water_z_m[1], cfg.air_z_m[1])
    return lo, hi


def sample_positions(
    cfg: TaskConfig,
    geometry: SceneGeometry,
    key: Tensor,
    in_water: Tensor,
    away_from: Tensor | None = None,
    z_range: tuple[Tensor, Tensor] | None = None,
) -> Tensor:
    """Collision-free positions with ``cfg.clearance_m`` clearance, one per key, in the given medium.

    Draws ``cfg.sample_candidates`` candidates per row from the counter-based RNG and keeps the first
    that is clear of obstacles and walls (and, with ``away_from``, at least ``min_goal_distance_m`` from
    it); if none is, the clearest candidate.

    Args:
        key: (N,) int64 RNG keys.
        in_water: (N,) bool, which height range to draw from.
        away_from: (N, 3) m or None.
        z_range: (low, high), each (N,) m, the height range of each row instead of its medium's
            (:func:`medium_z_range`); the draws are the same, only their scaling differs.

    Returns:
        (N, 3) float32 m.
    """
    k = cfg.sample_candidates
    u = rng.uniform(key, 3 * k).reshape(-1, k, 3)
    half = geometry.half_width_m - cfg.clearance_m
    lo, hi = medium_z_range(cfg, in_water) if z_range is None else z_range
    lo, hi = lo[:, None], hi[:, None]
    cand = torch.stack(
        [(2 * u[..., 0] - 1) * half, (2 * u[..., 1] - 1) * half, lo + u[..., 2] * (hi - lo)], -1
    )
    clear = geometry.sdf(cand)  # (N, k)
    ok = clear >= cfg.clearance_m
    if away_from is not None:
        ok = ok & ((cand - away_from[:, None, :]).norm(dim=-1) >= cfg.min_goal_distance_m)
    score = torch.where(ok, 1e3 - torch.arange(k, device=key.device, dtype=clear.dtype), clear)
    best = score.argmax(-1)
    return cand[torch.arange(cand.shape[0], device=key.device), best]
