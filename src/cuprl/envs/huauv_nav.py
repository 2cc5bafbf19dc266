"""``cuprl/HUAUVNav-v0``: image-based mapless navigation of a hybrid aerial-underwater vehicle.

Thin Gymnasium shells over :class:`cuprl.sim.simulator.Simulator`. The native vector env steps all N
environments as tensors; the single env is the vector env with N = 1.

## Observation space
``Dict(rgb=Box(0, 255, (3k, H, W), uint8), depth=Box(0, 255, (k, H, W), uint8),
pose=Box(lo, hi, (P,), float32))``
with k = ``frame_stack`` (3, paper) frames, oldest first; RGB channels are (R, G, B) per frame; depth is
``round(255 * d / 5 m)`` with invalid pixels 255; the pose vector is ``[d_t, yaw error, pitch to goal,
z]`` (``pose="paper"``, P = 4), the ref code's 9 values (``pose="ref9"``), or the paper's 4 and the
body-frame velocity and yaw rate (``pose="paper_vel"``, P = 8).

With ``range_sensor=True`` the Dict gains ``ranges=Box(0.5, 10, (20,), float32)``: the 20 beams of the
horizontal range sensor in metres (SPEC §4, ref code; bounds and beam count from
:class:`~cuprl.sim.range_sensor.RangeSensorConfig`), beam 0 furthest right (-135 deg), the last furthest
left (+135 deg); obstacles and walls only, never the water surface (with several rows of beams,
``RangeSensorConfig.elevations_deg``, the rows one after another). With ``camera=False`` the ``rgb``
and ``depth`` keys are absent (nothing is rendered): ``range_sensor=True, camera=False`` gives
``Dict(pose, ranges)``, the observation of the state-based ``sac`` baseline. Both envs publish the
layout as ``observation_spec`` (:class:`~cuprl.envs.spec.ObservationSpec`), which the replay buffer
and the agent are built from.

## Action space
``Box(-1, 1, (3,), float32)``: [forward speed, yaw rate, vertical speed], mapped to
[0, 0.3] m/s, [-0.3, 0.3] rad/s, [-0.3, 0.3] m/s (paper). NaN/inf actions raise ``ActionError``.

## Reward
Paper eq. 3: +1 on arrival (d_t < 0.4 m), -1 on collision, else 0.1 * (d_{t-1} - d_t).

## Episode end
Terminated on collision (closer than 0.62 m to an obstacle or wall, z < -1.1 or z > 4.8), or, in
scenario episodes, on arrival. In training episodes the goal respawns on arrival. Truncated after
``max_episode_steps`` (1000). With random layouts (``config.layouts``, issue 15) every env's episode is
also truncated after ``layouts.steps_per_layout`` steps in one layout, and all envs restart in the
next layout (layout i of the reset seed s: :func:`cuprl.sim.layouts.random_layout`; with
``layouts.per_env``, camera off, env j flies layout i of seed s + j). The vector env
autoresets on the next step (Gymnasium's NEXT_STEP mode) unless made with ``autoreset=False``; the
single env never does (call ``reset``, which also moves to the next layout). ``reset`` takes no
``options``: a non-empty one is a ConfigError.

## Info
``position`` (N, 3), ``goal`` (N, 3), ``medium`` ("air"/"water"), ``distance``, ``min_obstacle_distance``
(m), ``event`` ("none"/"arrived"/"collided"/"timeout"), ``episode_step``.

## Arguments
``world`` (name or path), ``device`` ("cpu"/"cuda"/"auto"), ``render_mode`` (None/"rgb_array"),
``config`` (a full :class:`~cuprl.sim.simulator.SimConfig`), and shortcuts that override it:
``dynamics``, ``scenario``, ``pose``, ``reward``, ``frame_stack``, ``max_episode_steps``, ``image_size``,
``compile``, ``water``, ``randomize`` (True: per-episode appearance randomization and camera noise at
their default ranges, SPEC §5.3), ``depth_source`` ("render", or "stereo": depth estimated from a
rendered stereo pair, SPEC §5.4), ``range_sensor`` (True: add the ``ranges`` observation at the
sensor's default settings; set ``config.range_sensor`` for others), ``camera`` (False: no RGB or depth
at all, for state-only agents; conflicts with ``depth_source="stereo"``, ``randomize=True`` and
``render_mode="rgb_array"``, which need images), ``depth`` (False: the camera renders RGB only and the
``depth`` key is absent, e.g. to prove an RGB policy never reads depth; conflicts with
``depth_source="stereo"``), ``rgb`` (False: the camera renders depth only and the ``rgb`` key is absent,
for depth-only agents). ``config`` may be an :class:`~cuprl.envs.config.EnvConfig`, whose
``frame_stack`` the env then uses (``frame_stack=`` must agree with it).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import gymnasium
import numpy as np
import torch
from gymnasium import spaces
from gymnasium.vector import AutoresetMode
from torch import Tensor

from cuprl.envs.spec import ObservationSpec
from cuprl.errors import ActionError, ConfigError
from cuprl.sim import task
from cuprl.sim.geometry import SceneGeometry
from cuprl.sim.layouts import random_layout
from cuprl.sim.prisms import RowGeometry
from cuprl.sim.simulator import SimConfig, SimState, Simulator, StepResult
from cuprl.sim.task import EVENT_NAMES, pose_bounds
from cuprl.sim.world import World
from cuprl.sim.world_checks import VehicleLimits

_SHORTCUTS = (
    "dynamics",
    "scenario",
    "pose",
    "reward",
    "max_episode_steps",
    "image_size",
    "compile",
    "water",
    "randomize",
    "depth_source",
    "range_sensor",
    "camera",
    "depth",
    "rgb",
)


def resolve_device(device: str | torch.device) -> torch.device:
    """'auto' -> CUDA when available, else CPU; anything else as given (CUDA checked)."""
    if str(device) == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    dev = torch.device(device)
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise ConfigError(f"device={device!r} but CUDA is not available here; use device='cpu' or 'auto'")
    return dev


def build_config(config: SimConfig | None = None, world: str | None = None, **shortcuts: Any) -> SimConfig:
    """A :class:`SimConfig` from a base config, a world and the env's keyword shortcuts.

    Raises:
        ConfigError: on an unknown shortcut (with the valid ones).
    """
    cfg = config if config is not None else SimConfig()
    unknown = set(shortcuts) - set(_SHORTCUTS)
    if unknown:
        raise ConfigError(
            f"unknown env argument(s) {sorted(unknown)}; valid: world, device, render_mode, config, "
            f"frame_stack, {', '.join(_SHORTCUTS)}"
        )
    if world is not None:
        cfg = dataclasses.replace(cfg, world=str(world))
    if "dynamics" in shortcuts:
        cfg = dataclasses.replace(
            cfg, dynamics=dataclasses.replace(cfg.dynamics, model=shortcuts["dynamics"])
        )
    task_changes = {k: shortcuts[k] for k in ("scenario", "pose", "reward") if k in shortcuts}
    if task_changes:
        cfg = dataclasses.replace(cfg, task=dataclasses.replace(cfg.task, **task_changes))
    for key in ("max_episode_steps", "compile", "depth_source"):
        if key in shortcuts:
            cfg = dataclasses.replace(cfg, **{key: shortcuts[key]})
    cam_changes: dict[str, Any] = {}
    if "image_size" in shortcuts:
        cam_changes.update(width_px=shortcuts["image_size"], height_px=shortcuts["image_size"])
    if "water" in shortcuts:
        cam_changes["water"] = shortcuts["water"]
    if cam_changes:
        cfg = dataclasses.replace(cfg, camera=dataclasses.replace(cfg.camera, **cam_changes))
    if "range_sensor" in shortcuts:
        on = _flag("range_sensor", shortcuts["range_sensor"])
        cfg = dataclasses.replace(cfg, range_sensor=dataclasses.replace(cfg.range_sensor, enabled=on))
    if "camera" in shortcuts:
        cfg = dataclasses.replace(cfg, camera_enabled=_flag("camera", shortcuts["camera"]))
    if "depth" in shortcuts:  # the camera skips the depth image entirely (CameraConfig.render_depth)
        on = _flag("depth", shortcuts["depth"])
        cfg = dataclasses.replace(cfg, camera=dataclasses.replace(cfg.camera, render_depth=on))
    if "rgb" in shortcuts:  # the camera skips the RGB image entirely (CameraConfig.render_rgb)
        on = _flag("rgb", shortcuts["rgb"])
        cfg = dataclasses.replace(cfg, camera=dataclasses.replace(cfg.camera, render_rgb=on))
    if "randomize" in shortcuts:  # all of SPEC §5.3 at its default ranges, or none of it
        on = bool(shortcuts["randomize"])
        cfg = dataclasses.replace(
            cfg, randomization=dataclasses.replace(cfg.randomization, enabled=on, camera_noise=on)
        )
    return cfg


def _frame_stack(config: SimConfig | None, frame_stack: int | None) -> int:
    """The env's k: the ``frame_stack`` argument, else an :class:`EnvConfig`'s, else 3 (paper)."""
    from cuprl.envs.config import EnvConfig

    own = config.frame_stack if isinstance(config, EnvConfig) else None
    if frame_stack is not None and own is not None and frame_stack != own:
        raise ConfigError(
            f"frame_stack={frame_stack} conflicts with config.frame_stack={own}; give one of them"
        )
    return frame_stack if frame_stack is not None else own if own is not None else 3


def _flag(name: str, value: Any) -> bool:
    if not isinstance(value, bool):
        raise ConfigError(f"env argument {name}={value!r} must be True or False")
    return value


@dataclass(frozen=True)
class TensorObs:
    """A batch of observations on the simulator's device.

    Attributes:
        rgb: (N, 3k, H, W) uint8. depth: (N, k, H, W) uint8. pose: (N, P) float32.
        rgb_frame, depth_frame: the newest single frames, (N, 3, H, W) and (N, 1, H, W) uint8 (what a
            frame-once replay stores).
        ranges: (N, beams) float32 m range-sensor readings (not stacked), or None without the sensor.

    With ``camera=False`` the four image fields are None; with ``depth=False``, ``depth`` and ``depth_frame``;
    with ``rgb=False``, ``rgb`` and ``rgb_frame``.
    """

    rgb: Tensor | None
    depth: Tensor | None
    pose: Tensor
    rgb_frame: Tensor | None
    depth_frame: Tensor | None
    ranges: Tensor | None = None


class HUAUVNavVectorEnv(gymnasium.vector.VectorEnv):
    """N environments stepping together as tensors. See the module docstring for spaces and rules."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 5, "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        num_envs: int = 1,
        world: str | None = None,
        device: str | torch.device = "cpu",
        render_mode: str | None = None,
        config: SimConfig | None = None,
        frame_stack: int | None = None,
        autoreset: bool = True,
        **shortcuts: Any,
    ) -> None:
        if not isinstance(num_envs, int) or num_envs < 1:
            raise ConfigError(f"num_envs={num_envs!r} must be an integer >= 1")
        frame_stack = _frame_stack(config, frame_stack)
        if not isinstance(frame_stack, int) or frame_stack < 1:
            raise ConfigError(f"frame_stack={frame_stack!r} must be an integer >= 1")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ConfigError(f"render_mode={render_mode!r}; choose None or 'rgb_array'")
        self.sim_config = build_config(config, world, **shortcuts)
        if render_mode is not None and not self.sim_config.camera_enabled:
            raise ConfigError(
                f"render_mode={render_mode!r} draws the camera view, but the camera is off (camera=False); "
                "use render_mode=None or turn the camera on"
            )
        self.device = resolve_device(device)
        self.sim = Simulator(self.sim_config, self.device)
        self.num_envs = num_envs
        self.frame_stack = frame_stack
        self.render_mode = render_mode
        self.autoreset = _flag("autoreset", autoreset)
        cam, task_cfg, ranges = self.sim_config.camera, self.sim_config.task, self.sim_config.range_sensor
        pose_low, pose_high = map(np.float32, pose_bounds(task_cfg.pose, self.sim.geometry.half_width_m))
        camera = self.sim_config.camera_enabled
        spec = ObservationSpec(
            frame_stack=frame_stack,
            height_px=cam.height_px if camera else 0,
            width_px=cam.width_px if camera else 0,
            rgb=camera and cam.render_rgb,
            depth=camera and cam.render_depth,
            pose_dim=len(pose_low),
            range_beams=ranges.readings if ranges.enabled else 0,
            action_dim=3,
        )
        self.observation_spec = spec
        h, w = spec.image_hw
        obs_spaces: dict[str, spaces.Space] = {}
        if spec.rgb:
            obs_spaces["rgb"] = spaces.Box(0, 255, (spec.rgb_channels, h, w), np.uint8)
        if spec.depth:
            obs_spaces["depth"] = spaces.Box(0, 255, (spec.depth_channels, h, w), np.uint8)
        obs_spaces["pose"] = spaces.Box(pose_low, pose_high)
        if spec.range_beams:
            obs_spaces["ranges"] = spaces.Box(ranges.min_m, ranges.max_m, (spec.range_beams,), np.float32)
        self.single_observation_space = spaces.Dict(obs_spaces)
        self.single_action_space = spaces.Box(-1.0, 1.0, (spec.action_dim,), np.float32)
        self.observation_space = gymnasium.vector.utils.batch_space(self.single_observation_space, num_envs)
        self.action_space = gymnasium.vector.utils.batch_space(self.single_action_space, num_envs)
        self._state: SimState | None = None
        self._rgb: Tensor | None = None
        self._depth: Tensor | None = None
        self._needs_reset = torch.zeros(num_envs, dtype=torch.bool, device=self.device)
        self._last: StepResult | None = None
        self._base_world = self.sim.world
        if self.sim_config.layouts.enabled:  # a layout that cannot be drawn fails here, not hours into a run
            probe = dataclasses.replace(self.sim_config.layouts, base_fraction=0.0)
            random_layout(self._base_world, probe, 0, 0, VehicleLimits.from_task(self.sim_config.task))
            if self.sim_config.layouts.per_env:
                if self.sim_config.camera_enabled:
                    raise ConfigError(
                        "env.layouts.per_env with the camera on: the renderer packs one world per batch, so "
                        "only camera-off envs (the state agent) fly a layout each; set camera=False (the "
                        "state sac) or env.layouts.per_env=false"
                    )
                RowGeometry([SceneGeometry.from_world(self._base_world)])  # upright prisms only
        self._layout_seed, self._layout_index, self._layout_steps = 0, 0, 0
        self._layout_due = False  # every episode was truncated for a new layout; the next step starts it

    # ------------------------------------------------------------------ tensor path
    def reset_tensor(self, seed: int | None = None) -> tuple[TensorObs, dict[str, Any]]:
        """Reset every env; observations stay on the device. Env i gets seed ``seed + i``."""
        if seed is None and self._state is not None:
            if self._layout_due:
                self._next_layout()
            state, res = self.sim.reset(self._state, torch.ones(self.num_envs, dtype=torch.bool))
        else:
            if seed is None:
                seed = int(np.random.SeedSequence().generate_state(1)[0] >> 1)
            self._np_random, self._np_random_seed = gymnasium.utils.seeding.np_random(seed)
            seeds = torch.arange(self.num_envs, dtype=torch.int64) + int(seed)
            if self.sim_config.layouts.enabled:
                self._layout_seed, self._layout_index = int(seed), -1
                self._next_layout()
            state, res = self.sim.init_state(seeds)
        self._state = state
        self._needs_reset = torch.zeros(self.num_envs, dtype=torch.bool, device=self.device)
        return self._record(res), self._info(res)

    def step_tensor(
        self, actions: Tensor | np.ndarray, info: bool = True
    ) -> tuple[TensorObs, Tensor, Tensor, Tensor, dict[str, Any]]:
        """Step every env; rows that ended last step are reset instead (their action is ignored).

        ``info=False`` returns an empty info dict: no host copies of the state (the training loop).
        """
        if self._state is None:
            raise gymnasium.error.ResetNeeded("call reset() before step()")
        actions = torch.as_tensor(actions, dtype=torch.float32, device=self.device)
        if self._layout_due and self.autoreset:  # every row restarts, in the next layout
            self._next_layout()
            self._state, res = self.sim.reset(self._state, torch.ones(self.num_envs, dtype=torch.bool))
        else:
            self._state, res = self.sim.step(self._state, actions, self._needs_reset)
            if self.sim_config.layouts.enabled:
                res = self._count_layout_step(res)
        ended = res.terminated | res.truncated
        self._needs_reset = ended if self.autoreset else torch.zeros_like(ended)
        return self._record(res), res.reward, res.terminated, res.truncated, self._info(res) if info else {}

    def reseed_rows(self, mask: Tensor | np.ndarray, seeds: Tensor | np.ndarray) -> None:
        """Restart the rows in ``mask`` (N,) bool as fresh envs seeded ``seeds`` (N,) int64 (others ignored).

        The next :meth:`step_tensor` resets those rows (their action is ignored) into the first episode of
        their new seed: exactly what ``reset_tensor`` gives an env with that seed, so a fixed batch can run
        more episodes than it has rows (``cuprl evaluate``). Other rows are untouched.
        """
        if self._state is None:
            raise gymnasium.error.ResetNeeded("call reset() before reseed_rows()")
        mask = torch.as_tensor(mask, dtype=torch.bool, device=self.device)
        seeds = torch.as_tensor(seeds, dtype=torch.int64, device=self.device)
        if mask.shape != (self.num_envs,) or seeds.shape != (self.num_envs,):
            raise ConfigError(
                f"reseed_rows: mask and seeds must have shape ({self.num_envs},); got {tuple(mask.shape)} "
                f"and {tuple(seeds.shape)}"
            )
        self._state = self.sim.reseed(self._state, mask, seeds)
        self._needs_reset = self._needs_reset | mask

    def use_world(self, world: World) -> None:
        """Fly ``world`` from the next :meth:`reset_tensor` on (held-out validation layouts, issue 15).

        Every row must restart in it, so the envs need a reset before the next step. Refused while
        random layouts are on: those swap the world themselves.

        Raises:
            ConfigError: random layouts are on, or the env flies a fixed scenario ``world`` lacks.
        """
        if self.sim_config.layouts.enabled:
            raise ConfigError("use_world: this env draws its own random layouts (env.layouts.enabled)")
        self.sim.set_world(world)
        self._state, self._last = None, None

    @property
    def layout_index(self) -> int:
        """Which layout of the reset seed the envs fly (0 without random layouts)."""
        return self._layout_index

    def _next_layout(self) -> None:
        """Swap the simulator's world for the next layout (with ``layouts.per_env``, each env's for its
        next one: env i's of seed ``reset seed + i``); every row must restart in it."""
        self._layout_index += 1
        cfg = self.sim_config
        limits = VehicleLimits.from_task(cfg.task)

        def layout(seed: int) -> World:
            return random_layout(self._base_world, cfg.layouts, seed, self._layout_index, limits)

        if cfg.layouts.per_env:
            self.sim.set_worlds([layout(self._layout_seed + i) for i in range(self.num_envs)])
        else:
            self.sim.set_world(layout(self._layout_seed))
        self._layout_steps, self._layout_due = 0, False

    def _count_layout_step(self, res: StepResult) -> StepResult:
        """Truncate every running episode when the layout has had its ``steps_per_layout`` steps.

        Rows reset in this very step are marked too: their one-observation episode ends there, and
        their slot stays an episode start for the replay (no transition crosses the swap).
        """
        self._layout_steps += 1
        if self._layout_steps < self.sim_config.layouts.steps_per_layout:
            return res
        self._layout_due = True
        cut = ~res.terminated
        event = torch.where(cut & (res.event == task.EVENT_NONE), task.EVENT_TIMEOUT, res.event)
        return dataclasses.replace(res, truncated=res.truncated | cut, event=event)

    # ------------------------------------------------------------------ Gymnasium API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        _no_options(options)
        obs, info = self.reset_tensor(seed)
        return self._to_numpy(obs), info

    def step(self, actions):
        obs, reward, terminated, truncated, info = self.step_tensor(actions)
        return (
            self._to_numpy(obs),
            reward.cpu().numpy().astype(np.float64),
            terminated.cpu().numpy(),
            truncated.cpu().numpy(),
            info,
        )

    def render(self):
        """Env 0's camera view (RGB beside depth) over a top view of the arena; None without render_mode."""
        if self.render_mode is None or self._last is None:
            return None
        from cuprl.viz import env_frame

        return env_frame(self.sim, self._state, self._last, index=0)

    # ------------------------------------------------------------------ internals
    def _record(self, res: StepResult) -> TensorObs:
        self._last = res
        ranges = res.ranges if self.sim_config.range_sensor.enabled else None
        if res.frames is None:  # camera off
            return TensorObs(None, None, res.pose, None, None, ranges)
        cam = self.sim_config.camera
        rgb_frame = res.frames.rgb if cam.render_rgb else None
        depth_frame = res.frames.depth[:, None] if cam.render_depth else None
        if rgb_frame is not None:
            self._rgb = _push_frame(self._rgb, rgb_frame, res.reset, self.frame_stack, self.sim.sync_free)
        if depth_frame is not None:
            self._depth = _push_frame(
                self._depth, depth_frame, res.reset, self.frame_stack, self.sim.sync_free
            )
        return TensorObs(self._rgb, self._depth, res.pose, rgb_frame, depth_frame, ranges)

    def _info(self, res: StepResult) -> dict[str, Any]:
        state = self._state
        # Copies: state tensors can live on across steps, and users keep what they are given.
        pos = _numpy(state.body.pos)
        info = {
            "position": pos,
            "goal": _numpy(state.goal),
            "medium": np.where(pos[:, 2] < 0.0, "water", "air"),
            "distance": _numpy(res.distance),
            "min_obstacle_distance": _numpy(res.clearance),
            "event": np.asarray(EVENT_NAMES, dtype=object)[res.event.cpu().numpy()],
            "episode_step": _numpy(state.steps),
        }
        everyone = np.ones(self.num_envs, dtype=bool)
        info.update({f"_{key}": everyone for key in list(info)})
        return info

    @staticmethod
    def _to_numpy(obs: TensorObs) -> dict[str, np.ndarray]:
        """The Dict observation: the keys of the observation space, in its order."""
        out = {name: getattr(obs, name) for name in ("rgb", "depth", "pose", "ranges")}
        return {name: t.cpu().numpy() for name, t in out.items() if t is not None}


class HUAUVNavEnv(gymnasium.Env):
    """The single environment: the vector env with N = 1. See the module docstring."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 5}

    def __init__(self, render_mode: str | None = None, **kwargs: Any) -> None:
        # A single env is reset by its user, never autoreset.
        self._vec = HUAUVNavVectorEnv(num_envs=1, render_mode=render_mode, autoreset=False, **kwargs)
        self.render_mode = render_mode
        self.observation_spec = self._vec.observation_spec
        self.observation_space = self._vec.single_observation_space
        self.action_space = self._vec.single_action_space

    @property
    def sim(self) -> Simulator:
        return self._vec.sim

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        _no_options(options)
        super().reset(seed=seed)
        obs, info = self._vec.reset(seed=seed)
        return _first(obs), _first(info)

    def step(self, action):
        action = np.asarray(action, dtype=np.float32)
        if action.shape != (3,):
            raise ActionError(
                f"action must have shape (3,) (forward, yaw rate, vertical); got {action.shape}"
            )
        action = action[None]
        obs, reward, terminated, truncated, info = self._vec.step(action)
        return _first(obs), float(reward[0]), bool(terminated[0]), bool(truncated[0]), _first(info)

    def render(self):
        return self._vec.render()


def _no_options(options: dict[str, Any] | None) -> None:
    """Refuse reset options: everything an episode depends on is set at construction (issue 13)."""
    if options:
        raise ConfigError(
            f"reset(options={options!r}): HUAUVNav takes no reset options; set world, scenario and the "
            "rest when making the env (e.g. gymnasium.make('cuprl/HUAUVNav-v0', scenario='air-water'))"
        )


def _numpy(t: Tensor) -> np.ndarray:
    """A NumPy copy of a tensor (never a view of simulator state)."""
    return t.detach().cpu().numpy().copy()


def _push_frame(
    stack: Tensor | None, frame: Tensor, reset: Tensor, k: int, sync_free: bool = False
) -> Tensor:
    """The frame stack (N, k*C, H, W) with ``frame`` (N, C, H, W) appended as the newest, oldest first.

    Rows in ``reset`` (N,) start over: their stack is ``frame`` repeated, with no frame from the previous
    episode. A new tensor is returned (observations handed out earlier are never modified); only the
    reset rows are rewritten, since a full-size select over the stacks costs more than the rendering on
    CPU. ``sync_free`` (CUDA, :mod:`cuprl.host_reads`): the full-size select, which finds no rows on the host.
    """
    if stack is None:
        return frame.repeat(1, k, 1, 1)
    c = frame.shape[1]
    out = torch.cat([stack[:, c:], frame], 1)
    if sync_free:
        return torch.where(reset[:, None, None, None], frame.repeat(1, k, 1, 1), out)
    rows = reset.nonzero().flatten()
    if rows.numel():
        out[rows] = frame[rows].repeat(1, k, 1, 1)
    return out


def _first(batch: dict[str, Any]) -> dict[str, Any]:
    """Row 0 of a batched dict (dropping Gymnasium's ``_key`` masks)."""
    return {k: v[0] for k, v in batch.items() if not k.startswith("_")}
