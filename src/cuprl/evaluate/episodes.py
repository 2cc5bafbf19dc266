"""Scenario episodes run as a batch on the vector env: :func:`evaluate` and its :class:`EpisodeResults`.

Episode ``i`` is a fresh env seeded ``seed + i`` in the world's fixed scenario: its start jitter
(±``start_jitter_m``, ±``start_jitter_yaw_rad``) and, with the ``hydrone`` dynamics, its wind and current
are drawn from that seed by the simulator's counter RNG, so an episode does not depend on the batch it
ran in. The batch keeps ``batch_size`` rows busy: a row whose episode ended is restarted with the next
episode's seed (:meth:`~cuprl.envs.huauv_nav.HUAUVNavVectorEnv.reseed_rows`); a row with nothing left
to run is frozen (its later outputs, including the vector env's autoreset, are ignored).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
from torch import Tensor

from cuprl.errors import ConfigError, EpisodeError
from cuprl.evaluate.protocol import DEFAULT_BATCH, OUTCOME_OF_EVENT
from cuprl.sim.world import SCENARIOS

Policy = Callable[[Any], Tensor]
"""``policy(obs: TensorObs) -> (B, 3)`` actions in [-1, 1] (a tensor or array), one row per env row."""


@dataclass(frozen=True)
class EpisodeResults:
    """Per-episode results of :func:`evaluate`; E episodes, T = ``max_steps``.

    Attributes:
        world, scenario: where the episodes ran. seed: episode i used reset seed ``seed + i``.
        max_steps: T, the truncation limit.
        outcome: (E,) str, one of :data:`OUTCOMES`.
        steps: (E,) int64 env steps taken (1..T).
        final_distance_m: (E,) float64 distance to the goal after the last step, m.
        returns: (E,) float64 undiscounted return (paper eq. 3 rewards).
        positions: (E, T + 1, 3) float32 m, start then one position per step, NaN after the episode's end.
        goal: (3,) float64 m, the scenario's goal. start: (3,) the scenario's nominal (unjittered) start.
        time_s: wall-clock seconds of the whole run (env construction excluded).
        device: where the env ran. depth_rendered: whether the camera rendered depth at all.
        frames: for the first ``record`` episodes, one dict per position: ``rgb`` (3, H, W) uint8, ``depth``
            (H, W) uint8 or None, ``yaw`` rad, ``distance_m``.
    """

    world: str
    scenario: str
    seed: int
    max_steps: int
    outcome: np.ndarray
    steps: np.ndarray
    final_distance_m: np.ndarray
    returns: np.ndarray
    positions: np.ndarray
    goal: np.ndarray
    start: np.ndarray
    time_s: float
    device: str
    depth_rendered: bool
    frames: dict[int, list[dict[str, Any]]] = field(default_factory=dict, repr=False)

    @property
    def episodes(self) -> int:
        return int(self.outcome.shape[0])

    @property
    def lengths(self) -> np.ndarray:
        """(E,) int64 valid positions per episode (steps + 1)."""
        return self.steps + 1

    @property
    def starts(self) -> np.ndarray:
        """(E, 3) float32 m, each episode's jittered start."""
        return self.positions[:, 0]

    @property
    def seeds(self) -> np.ndarray:
        return self.seed + np.arange(self.episodes, dtype=np.int64)

    @property
    def path_length_m(self) -> np.ndarray:
        """(E,) float64 m, the sum of the step displacements."""
        step = np.linalg.norm(np.diff(self.positions.astype(np.float64), axis=1), axis=-1)
        return np.nansum(step, axis=1)

    @property
    def crossings(self) -> np.ndarray:
        """(E,) int64 medium crossings: sign changes of z along the path (water: z < 0, as ``medium``)."""
        z = self.positions[..., 2]
        flips = (z[:, 1:] < 0) != (z[:, :-1] < 0)
        return np.sum(flips & ~np.isnan(z[:, 1:]), axis=1).astype(np.int64)

    def count(self, outcome: str) -> int:
        return int(np.sum(self.outcome == outcome))


def evaluate(
    policy: Policy,
    world: str,
    scenario: str,
    episodes: int,
    seed: int = 0,
    *,
    max_steps: int = 1000,
    batch_size: int = DEFAULT_BATCH,
    device: str | torch.device = "cpu",
    env_options: Mapping[str, Any] | None = None,
    record: int = 0,
) -> EpisodeResults:
    """Run ``episodes`` scenario episodes of ``policy`` in ``world`` as a batch (module docstring).

    Args:
        policy: see :data:`Policy`; called once per vector step on the whole batch (frozen rows included,
            their actions are ignored). For a trained agent pass ``lambda o: agent.act(o, True)``.
        world: shipped world name or world file. scenario: ``air-water`` or ``water-air``.
        episodes: E >= 1. seed: episode i uses reset seed ``seed + i``.
        max_steps: truncation limit T (a timeout).
        batch_size: env rows stepping together (at most E are made).
        device: where the env runs (``cpu``, ``cuda``, ``auto``).
        env_options: more :class:`~cuprl.envs.huauv_nav.HUAUVNavVectorEnv` arguments (``image_size``,
            ``dynamics``, ``frame_stack``, ``depth``, ``camera``, ``range_sensor``...); not ``world``,
            ``scenario``, ``max_episode_steps``, ``num_envs``, ``device``.
        record: keep camera frames of the first ``record`` episodes (for videos).

    Returns:
        :class:`EpisodeResults`.

    Raises:
        ConfigError: a bad count, scenario, option, or a world without that scenario.
    """
    import time

    from cuprl.envs.huauv_nav import HUAUVNavVectorEnv
    from cuprl.sim.world import load_world

    check_count("episodes", episodes)
    check_count("batch_size", batch_size)
    check_count("max_steps", max_steps)
    if not isinstance(record, int) or not 0 <= record <= episodes:
        raise ConfigError(f"record={record!r} must be an integer in [0, episodes={episodes}]")
    options = dict(env_options or {})
    taken = sorted({"world", "scenario", "max_episode_steps", "num_envs", "device"} & set(options))
    if taken:
        raise ConfigError(f"env_options must not set {taken}: evaluate() sets them from its own arguments")
    loaded = check_scenario(load_world(world), scenario)
    env = HUAUVNavVectorEnv(
        num_envs=min(batch_size, episodes),
        world=str(world),
        device=device,
        scenario=scenario,
        max_episode_steps=max_steps,
        **options,
    )
    if record and not env.sim_config.camera_enabled:
        raise ConfigError("record > 0 (a video) needs the camera; leave env_options camera=True")
    try:
        t0 = time.perf_counter()
        arrays, frames = run_episodes(env, policy, episodes, seed, max_steps, record)
        arrays.pop("arrivals")  # a scenario episode ends at its arrival: success says it
        time_s = time.perf_counter() - t0
    finally:
        env.close()
    scen = loaded.scenario(scenario)
    return EpisodeResults(
        world=loaded.name,
        scenario=scenario,
        seed=int(seed),
        max_steps=max_steps,
        **arrays,
        goal=np.asarray(scen.goal, dtype=np.float64),
        start=np.asarray(scen.start, dtype=np.float64),
        time_s=time_s,
        device=str(env.device),
        depth_rendered=env.sim_config.camera_enabled and env.sim_config.camera.render_depth,
        frames=frames,
    )


@torch.no_grad()
def run_episodes(
    env, policy: Policy, episodes: int, seed: int, max_steps: int, record: int = 0
) -> tuple[dict[str, np.ndarray], dict[int, list[dict[str, Any]]]]:
    """Run ``episodes`` episodes of ``policy`` on the vector env ``env``, rows kept busy (module docstring).

    The one episode runner: :func:`evaluate` (fixed scenarios, ``cuprl evaluate``) and the training
    loop's evaluations (random starts, where the goal respawns on arrival) both fly their episodes here,
    without gradients.

    Args:
        env: a :class:`~cuprl.envs.huauv_nav.HUAUVNavVectorEnv` whose episodes last at most ``max_steps``.
        policy: see :data:`Policy`. episodes: E >= 1. seed: episode i uses reset seed ``seed + i``.
        record: keep camera frames of the first ``record`` episodes.

    Returns:
        The per-episode arrays ``outcome`` (E,) str, ``steps`` (E,) int64, ``final_distance_m`` (E,),
        ``returns`` (E,) float64, ``arrivals`` (E,) int64 (goals reached), ``positions`` (E, T + 1, 3)
        float32 m (NaN after the end); and the recorded frames by episode.
    """
    n = env.num_envs
    positions = np.full((episodes, max_steps + 1, 3), np.nan, dtype=np.float32)
    steps = np.zeros(episodes, dtype=np.int64)
    returns = np.zeros(episodes, dtype=np.float64)
    arrivals = np.zeros(episodes, dtype=np.int64)
    final = np.full(episodes, np.nan, dtype=np.float64)
    outcome = np.empty(episodes, dtype=object)
    frames: dict[int, list[dict[str, Any]]] = {i: [] for i in range(record)}
    pose_mode = env.sim_config.task.pose

    obs, info = env.reset_tensor(seed=seed)
    row_episode = np.arange(n, dtype=np.int64)  # the episode each row runs; -1: frozen
    positions[row_episode, 0] = info["position"]
    everyone = np.ones(n, dtype=bool)
    _record(frames, obs, info, row_episode, everyone, pose_mode)
    pending = np.zeros(n, dtype=bool)  # restarted rows: the next step's output is their first observation
    next_episode = n
    while (row_episode >= 0).any():
        obs, reward, terminated, truncated, info = env.step_tensor(policy(obs))
        done = (terminated | truncated).cpu().numpy()
        started = np.flatnonzero(pending)
        positions[row_episode[started], 0] = info["position"][started]
        _record(frames, obs, info, row_episode, pending, pose_mode)
        stepped = (row_episode >= 0) & ~pending
        pending[:] = False
        rows = np.flatnonzero(stepped)
        ep = row_episode[rows]
        steps[ep] += 1
        positions[ep, steps[ep]] = info["position"][rows]
        returns[ep] += reward.cpu().numpy().astype(np.float64)[rows]
        arrivals[ep] += info["event"][rows] == "arrived"
        _record(frames, obs, info, row_episode, stepped, pose_mode)
        ended = np.flatnonzero(stepped & done)
        for row in ended:
            event = str(info["event"][row])
            if event not in OUTCOME_OF_EVENT:
                raise EpisodeError(f"episode {row_episode[row]} ended with event {event!r}")
            outcome[row_episode[row]] = OUTCOME_OF_EVENT[event]
            final[row_episode[row]] = float(info["distance"][row])
        row_episode[ended] = -1  # frozen: the vector env autoresets them next step, which is ignored
        refill = ended[: max(0, episodes - next_episode)]
        if refill.size:
            row_episode[refill] = next_episode + np.arange(refill.size)
            pending[refill] = True
            env.reseed_rows(torch.as_tensor(pending), torch.as_tensor(seed + np.maximum(row_episode, 0)))
            next_episode += refill.size
    arrays = {"outcome": outcome.astype(str), "steps": steps, "final_distance_m": final, "returns": returns}
    return {**arrays, "arrivals": arrivals, "positions": positions}, frames


def _record(frames, obs, info, row_episode, rows_mask, pose_mode: str) -> None:
    """Append the current camera frame of every recorded episode among ``rows_mask``."""
    if not frames:
        return
    for row in np.flatnonzero(rows_mask):
        ep = int(row_episode[row])
        if ep not in frames:
            continue
        pose = obs.pose[row].cpu().numpy()
        frames[ep].append(
            {
                "rgb": obs.rgb_frame[row].cpu().numpy(),
                "depth": None if obs.depth_frame is None else obs.depth_frame[row, 0].cpu().numpy(),
                "yaw": heading_from_pose(pose, info["position"][row], info["goal"][row], pose_mode),
                "distance_m": float(info["distance"][row]),
            }
        )


def heading_from_pose(pose: np.ndarray, position: np.ndarray, goal: np.ndarray, mode: str) -> float:
    """The vehicle's yaw (rad) from its pose vector's yaw error and the bearing of the goal."""
    yaw_error = float(pose[0] if mode == "ref9" else pose[1])
    bearing = math.atan2(goal[1] - position[1], goal[0] - position[0])
    return math.remainder(bearing - yaw_error, 2 * math.pi)


def check_count(name: str, value: Any) -> int:
    if not isinstance(value, int) or isinstance(value, bool) or value < 1:
        raise ConfigError(f"{name}={value!r} must be an integer >= 1")
    return value


def check_scenario(world, scenario: Any):
    """``world`` (a loaded World) if it has ``scenario``; ConfigError naming the choices otherwise."""
    if scenario not in SCENARIOS:
        raise ConfigError(f"scenario={scenario!r} is not a scenario; choose one of {', '.join(SCENARIOS)}")
    if scenario not in world.scenarios:
        raise ConfigError(
            f"world '{world.name}' has no scenario '{scenario}' (it has: "
            f"{', '.join(sorted(world.scenarios)) or 'none'}); choose another --world or --scenario"
        )
    return world
