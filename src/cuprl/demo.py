"""``cuprl demo``: what the project can show before any agent is trained.

It renders a world's camera views and maps (:func:`cuprl.viz.render_world`) and flies one scenario
episode with a hand-written controller, :class:`ScriptedPilot`, that sees only what an agent sees:
the pose vector ``[d_t, yaw error, pitch to goal, z]`` and the newest depth image. It turns towards the
goal, climbs or dives towards the goal's height, and steers through the nearest gap in the depth image
that is wide enough for the vehicle. It is a smoke test of the simulator and a baseline to beat, not a
learned policy: nothing here is trained.

Outputs: an animated GIF of the episode (camera RGB | depth | top view with the path so far) and a short
``report.md`` with the outcome.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import gymnasium
import numpy as np

from cuprl import viz

# Controller gains and margins (ours): hand-tuned on `pool4` air-water, where they arrive for seeds 0-2
# with both dynamics models; the same pilot collides or times out on most pool4-test / maze runs.
YAW_GAIN_RAD = 0.2
"""Yaw-rate action saturates when the heading error exceeds this, rad."""
VERTICAL_GAIN_M = 0.4
"""Vertical action saturates when the height error exceeds this, m."""
AVOID_RANGE_M = 2.0
"""Obstacles nearer than this (and nearer than the goal) make the pilot look for a gap, m."""
BODY_MARGIN_M = 1.0
"""Half width a gap must leave on each side of the ray the vehicle follows, m (collision at 0.62 m)."""
HOLD_STEPS = 22
"""Steps the pilot keeps from turning back towards an obstacle it has lost from view (~1.3 m at full
speed): the camera sees only +-38 deg, so an obstacle being passed leaves the image before it is behind."""


class ScriptedPilot:
    """A hand-written controller: goal seeking from the pose vector, gap following in the depth image.

    It sees what an agent sees (the pose vector and the newest depth frame) and keeps a little memory:
    the side it is passing an obstacle on, for :data:`HOLD_STEPS` steps, so that it does not turn back
    into the obstacle once it is out of view.

    Args:
        hfov_rad: the camera's horizontal field of view.
    """

    def __init__(self, hfov_rad: float) -> None:
        self.hfov_rad = hfov_rad
        self._side = 0.0  # +1: passing an obstacle on our right (we went left), -1: on our left
        self._hold = 0

    def __call__(self, pose: np.ndarray, depth_m: np.ndarray) -> np.ndarray:
        """The action for one step.

        Args:
            pose: (4,) the paper's pose vector [d_t m, yaw error rad (+ = goal to the left), pitch to goal
                rad (+ = goal above), z m].
            depth_m: (H, W) depth in m along the optical axis; invalid or out-of-range pixels are inf.

        Returns:
            (3,) float32 action in [-1, 1]: [forward, yaw rate, vertical].
        """
        dist, yaw_err, pitch = float(pose[0]), float(pose[1]), float(pose[2])
        dz, dh = dist * math.sin(pitch), dist * math.cos(pitch)
        vertical = float(np.clip(dz / VERTICAL_GAIN_M, -1.0, 1.0))
        heading, avoiding = self._free_heading(yaw_err, dh, depth_m)
        if heading is None:  # boxed in: stop and turn, always to the same side, until a gap opens
            if not self._side:
                w = depth_m.shape[1]
                far = np.minimum(depth_m, AVOID_RANGE_M * 2)
                self._side = 1.0 if far[:, : w // 2].mean() >= far[:, w // 2 :].mean() else -1.0
            self._hold = HOLD_STEPS
            return np.array([-1.0, self._side, vertical], np.float32)
        if avoiding:
            self._side, self._hold = math.copysign(1.0, heading - yaw_err), HOLD_STEPS
        elif self._hold > 0:
            self._hold -= 1
            # Don't turn towards the side of the obstacle just passed: at most straight ahead.
            heading = max(heading, 0.0) if self._side > 0 else min(heading, 0.0)
            if self._hold == 0:
                self._side = 0.0
        yaw = float(np.clip(heading / YAW_GAIN_RAD, -1.0, 1.0))
        # Full speed when aligned, none beyond 0.6 rad off; slow down for the last half metre horizontally.
        speed = max(0.0, 1.0 - abs(heading) / 0.6) * min(1.0, dh / 0.5)
        return np.array([2.0 * speed - 1.0, yaw, vertical], np.float32)

    def _free_heading(self, yaw_err: float, dh: float, depth_m: np.ndarray) -> tuple[float | None, bool]:
        """The heading (rad, relative to the body, + = left) closest to the goal that clears obstacles.

        Each image column is a direction; an obstacle seen in column c at range r blocks every direction
        within ``atan(BODY_MARGIN_M / r)`` of it. Obstacles beyond the goal (the goal marker included)
        are ignored. Returns (heading, whether an obstacle changed it); heading None when every direction
        in view is blocked.
        """
        h, w = depth_m.shape
        band = depth_m[int(0.35 * h) : int(0.65 * h) + 1]  # rows around the horizon
        col_range = band.min(axis=0)  # (W,)
        focal = (w / 2.0) / math.tan(self.hfov_rad / 2.0)
        angles = np.arctan(-(np.arange(w) + 0.5 - w / 2.0) / focal)  # column -> body angle, + = left
        near = col_range < min(AVOID_RANGE_M, dh - 0.3)
        if not near.any():
            return yaw_err, False
        half = np.arctan(BODY_MARGIN_M / col_range[near])  # (K,)
        blocked = (np.abs(angles[:, None] - angles[near][None, :]) < half[None, :]).any(axis=1)
        if blocked.all():
            return None, True
        target = float(np.clip(yaw_err, angles[-1], angles[0]))  # the goal direction, or the nearest edge
        free = angles[~blocked]
        if self._side:  # keep going round on the side already chosen, if it has a gap
            same_side = free[np.sign(free - target) == self._side]
            free = same_side if len(same_side) else free
        best = float(free[np.argmin(np.abs(free - target))])
        if abs(yaw_err) > self.hfov_rad / 2.0 and not blocked[np.argmin(np.abs(angles - target))]:
            return yaw_err, False  # goal out of view and the edge towards it is clear: just turn
        return best, bool(blocked[np.argmin(np.abs(angles - target))])


@dataclass
class Episode:
    """What one scripted episode did. Positions in m, times in s."""

    world: str
    scenario: str
    dynamics: str
    seed: int
    outcome: str  # "arrived" | "collided" | "timeout"
    steps: int
    final_distance_m: float
    min_clearance_m: float
    path_length_m: float
    start: tuple[float, float, float]
    goal: tuple[float, float, float]
    runtime_s: float
    positions: np.ndarray = field(repr=False)


def fly_scripted(
    world: str = "empty",
    scenario: str = "air-water",
    steps: int = 400,
    dynamics: str = "hydrone",
    seed: int = 0,
    image_size: int = 100,
    frame_every: int = 2,
    map_size_px: int = 200,
) -> tuple[Episode, list]:
    """Fly one scenario episode of ``cuprl/HUAUVNav-v0`` with :class:`ScriptedPilot`.

    Args:
        steps: step budget; the episode is called a timeout when it runs out (the env's own limit is 1000).
        frame_every: keep a GIF frame every this many steps (and the first and last).

    Returns:
        The episode summary and its GIF frames (:func:`cuprl.viz.episode_frame` images).
    """
    import cuprl  # noqa: F401  (registers the env)

    t0 = time.perf_counter()
    env = gymnasium.make(
        "cuprl/HUAUVNav-v0", world=world, scenario=scenario, dynamics=dynamics, image_size=image_size
    )
    sim = env.unwrapped.sim
    cam_cfg = sim.cfg.camera
    hfov = math.radians(cam_cfg.hfov_deg)
    backgrounds = {
        "air": viz.top_view(sim.geometry, map_size_px, z_m=1.0),
        "water": viz.top_view(sim.geometry, map_size_px, z_m=-0.5),
    }
    pilot = ScriptedPilot(hfov)
    obs, info = env.reset(seed=seed)
    goal = np.asarray(info["goal"], dtype=np.float64)
    positions = [np.asarray(info["position"], dtype=np.float64)]
    clearance = float(info["min_obstacle_distance"])
    frames = [_frame(obs, info, backgrounds, positions, 0, "start")]
    outcome, t = "timeout", 0
    for t in range(1, steps + 1):
        depth = obs["depth"][-1].astype(np.float32) * (cam_cfg.depth_max_m / 255.0)
        depth[obs["depth"][-1] == 255] = np.inf
        action = pilot(obs["pose"], depth)
        obs, _, terminated, truncated, info = env.step(action)
        positions.append(np.asarray(info["position"], dtype=np.float64))
        clearance = min(clearance, float(info["min_obstacle_distance"]))
        event = str(info["event"])
        done = terminated or truncated
        if done or t == steps or t % frame_every == 0:
            frames.append(_frame(obs, info, backgrounds, positions, t, event))
        if done:
            outcome = event if event != "none" else "timeout"
            break
    env.close()
    path = np.stack(positions)
    episode = Episode(
        world=world,
        scenario=scenario,
        dynamics=dynamics,
        seed=seed,
        outcome=outcome,
        steps=t,
        final_distance_m=float(np.linalg.norm(goal - path[-1])),
        min_clearance_m=clearance,
        path_length_m=float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum()),
        start=tuple(float(v) for v in path[0]),
        goal=tuple(float(v) for v in goal),
        runtime_s=time.perf_counter() - t0,
        positions=path,
    )
    return episode, frames


def _frame(obs, info, backgrounds, positions, step: int, event: str):
    """A GIF frame from the newest observation; the heading comes from the pose vector's yaw error."""
    pos, goal = np.asarray(info["position"]), np.asarray(info["goal"])
    yaw = math.atan2(goal[1] - pos[1], goal[0] - pos[0]) - float(obs["pose"][1])
    medium = str(info["medium"])
    caption = (
        f"step {step:4d}  {medium:5s}  z {pos[2]:+.2f} m  to goal {float(info['distance']):.2f} m  "
        f"clearance {float(info['min_obstacle_distance']):.2f} m  {event if event != 'none' else ''}"
    )
    rgb = obs["rgb"][-3:]
    return viz.episode_frame(
        rgb, obs["depth"][-1], backgrounds[medium], np.stack(positions), goal, yaw, caption
    )


_VERDICTS = {
    "arrived": "reached the goal (within 0.4 m)",
    "collided": "collided (closer than 0.62 m to an obstacle or wall, or beyond the height limits)",
    "timeout": "ran out of its step budget before reaching the goal",
}


def write_report(
    path: str | Path, episodes: list[tuple[Episode, Path]], renders: list[Path], total_s: float
) -> Path:
    """A short Markdown summary of the demo: each episode's outcome and numbers, and the files written.

    Args:
        episodes: (episode, its GIF) pairs.
        renders: the PNGs of :func:`cuprl.viz.render_world`.
        total_s: the demo's wall time.
    """
    path = Path(path)
    rel = lambda f: f.relative_to(path.parent) if f.is_relative_to(path.parent) else f
    vec = lambda v: "(" + ", ".join(f"{x:+.2f}" for x in v) + ")"
    lines = [
        "# cuprl demo",
        "",
        "Scripted `air-water` episodes. The controller is hand-written (`cuprl.demo.ScriptedPilot`: goal "
        "seeking from the pose vector, gap following in the depth image), **not a learned agent**; it is "
        "tuned on `empty` and `pool4` and often fails on other layouts. Agents and training are not "
        "implemented yet.",
        "",
        "| world | dynamics | seed | outcome | steps | final distance | closest approach | path | wall |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for ep, _ in episodes:
        lines.append(
            f"| `{ep.world}` | {ep.dynamics} | {ep.seed} | **{ep.outcome}** | {ep.steps} "
            f"({ep.steps * 0.2:.0f} s simulated) | {ep.final_distance_m:.3f} m | {ep.min_clearance_m:.2f} m "
            f"| {ep.path_length_m:.1f} m | {ep.runtime_s:.1f} s |"
        )
    lines.append("")
    for ep, gif in episodes:
        lines.append(
            f"- `{ep.world}`: from {vec(ep.start)} m to the goal at {vec(ep.goal)} m, the vehicle "
            f"{_VERDICTS[ep.outcome]}. Animation: `{rel(gif)}`."
        )
    lines += [
        "",
        "Final distance is to the goal's center; closest approach is the smallest distance from the "
        "vehicle's center to an obstacle or wall surface during the episode (collision below 0.62 m).",
        "",
        f"Demo wall time: {total_s:.1f} s.",
    ]
    if renders:
        lines += ["", "## Camera views and maps", ""]
        lines += [f"- `{rel(f)}`" for f in renders]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n")
    return path


def run_demo(
    out_dir: str | Path = "out/demo",
    worlds: tuple[str, ...] = ("empty", "pool4"),
    steps: int = 500,
    render_worlds: tuple[str, ...] = ("pool4",),
    dynamics: str = "hydrone",
    seed: int = 0,
    image_size: int = 100,
) -> dict:
    """Render ``render_worlds``, then fly the scripted ``air-water`` episode in each of ``worlds``.

    Writes ``<out_dir>/render/<world>/*.png``, ``<out_dir>/episode_<world>_air-water.gif`` per episode
    and ``<out_dir>/report.md``.

    Returns:
        ``{"episodes": [(Episode, gif Path)], "report": Path, "renders": [Path], "total_s": float}``.
    """
    from cuprl.sim.world import load_world

    t0 = time.perf_counter()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    renders: list[Path] = []
    for name in render_worlds:
        loaded = load_world(name)
        renders += viz.render_world(loaded, out / "render" / loaded.name, image_size=image_size)
    episodes = []
    for world in worlds:
        episode, frames = fly_scripted(world, "air-water", steps, dynamics, seed, image_size)
        gif = viz.save_gif(frames, out / f"episode_{Path(world).stem}_air-water.gif", duration_ms=100)
        episodes.append((episode, gif))
    total_s = time.perf_counter() - t0
    report = write_report(out / "report.md", episodes, renders, total_s)
    return {"episodes": episodes, "report": report, "renders": renders, "total_s": total_s}
