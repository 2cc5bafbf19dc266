"""The batched HUAUV simulator: N environments stepping together as tensors.

State is a small dataclass of tensors with a leading N; :meth:`Simulator.step` takes a state and an
action and returns the next state with the step's outputs, mutating nothing. Rows selected by
``reset_mask`` are reset instead of stepped (Gymnasium's next-step autoreset), so every step renders
the camera exactly once for all rows.

Every random draw comes from the counter-based RNG (:mod:`cuprl.sim.rng`) keyed by the env's seed and
episode, so env i's trajectory is the same whether it runs alone or in a batch of any size.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import torch
from torch import Tensor

from cuprl.config import check_choice, check_positive
from cuprl.errors import ActionError, ConfigError
from cuprl.host_reads import avoids_host_reads
from cuprl.sim import dynamics, rng, task
from cuprl.sim.camera import Camera, CameraConfig, Frames, encode_depth
from cuprl.sim.dynamics import BodyState, DynamicsConfig
from cuprl.sim.geometry import SceneGeometry
from cuprl.sim.layouts import LayoutConfig
from cuprl.sim.prisms import RowGeometry, UprightScene, distance_geometry
from cuprl.sim.randomization import Appearance, RandomizationConfig, add_camera_noise, sample_appearance
from cuprl.sim.range_sensor import RangeSensor, RangeSensorConfig
from cuprl.sim.stereo import StereoConfig, StereoDepth
from cuprl.sim.task import TaskConfig
from cuprl.sim.world import World, load_world
from cuprl.sim.world_checks import VehicleLimits, check_world

DEPTH_SOURCES = ("render", "stereo")
ACTION_CHECK_EVERY = 64
"""Steps between the deferred checks for non-finite actions of a ``sync_free`` simulator (one host read
each, :meth:`Simulator.check_actions`)."""


@dataclass(frozen=True)
class SimConfig:
    """Everything that defines a simulated task.

    Attributes:
        world: a shipped world name or a path to a world file.
        ctrl_dt_s: control period, one env step (ours: 0.2 s; the paper's 40 Hz is too short for the test
            distances, and the ref code actually waits for a 5 Hz laser message per step).
        max_episode_steps: truncation limit (paper: 1000).
        dynamics: vehicle model and parameters.
        camera: RGB-D camera and optics.
        task: reward, termination and sampling.
        randomization: per-episode appearance and per-step camera noise (SPEC §5.3; off by default
            and in the paper presets).
        depth_source: where the depth observation comes from: ``"render"`` (the camera's exact
            depth) or ``"stereo"`` (estimated from a rendered stereo pair with OpenCV StereoSGBM, SPEC
            §5.4; needs ``pip install 'cuprl[stereo]'``; much slower).
        stereo: the stereo pair and matcher, used when ``depth_source == "stereo"``.
        camera_enabled: render the camera at all (default). False: no RGB or depth is rendered
            (``StepResult.frames`` is None), for state-only agents; stereo depth, appearance
            randomization and camera noise then have nothing to act on and must be off (ours).
        range_sensor: the horizontal range sensor (SPEC §4, ref code); ``range_sensor.enabled`` adds
            ``StepResult.ranges``.
        compile: render under ``torch.compile`` (several times faster in steady state; tens of seconds
            to build per batch size; off for tests and short runs).
        layouts: random obstacle layouts around ``world`` (:mod:`cuprl.sim.layouts`, issue 15); the
            vector env swaps them. Off by default; not with ``compile`` (each layout would rebuild the
            compiled renderer) nor with a fixed ``task.scenario`` (scenarios belong to the base world).
    """

    world: str = "pool4"
    ctrl_dt_s: float = 0.2
    max_episode_steps: int = 1000
    dynamics: DynamicsConfig = field(default_factory=DynamicsConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    task: TaskConfig = field(default_factory=TaskConfig)
    randomization: RandomizationConfig = field(default_factory=RandomizationConfig)
    depth_source: str = "render"
    stereo: StereoConfig = field(default_factory=StereoConfig)
    camera_enabled: bool = True
    range_sensor: RangeSensorConfig = field(default_factory=RangeSensorConfig)
    compile: bool = False
    layouts: LayoutConfig = field(default_factory=LayoutConfig)

    def __post_init__(self) -> None:
        nested = (
            ("dynamics", DynamicsConfig),
            ("layouts", LayoutConfig),
            ("camera", CameraConfig),
            ("task", TaskConfig),
            ("randomization", RandomizationConfig),
            ("stereo", StereoConfig),
            ("range_sensor", RangeSensorConfig),
        )
        for name, kind in nested:
            if not isinstance(getattr(self, name), kind):
                raise ConfigError(
                    f"SimConfig.{name} must be a table of {kind.__name__} fields, got {getattr(self, name)!r}"
                )
        if not isinstance(self.world, str):
            raise ConfigError(f"SimConfig.world must be a world name or path string, got {self.world!r}")
        check_choice("SimConfig.depth_source", self.depth_source, DEPTH_SOURCES)
        if self.depth_source == "stereo" and not self.camera.render_depth:
            raise ConfigError(
                "SimConfig.depth_source='stereo' with camera.render_depth=False: the depth observation is "
                "off; turn render_depth on or use depth_source='render'"
            )
        if not isinstance(self.camera_enabled, bool):
            raise ConfigError(f"SimConfig.camera_enabled={self.camera_enabled!r} must be true or false")
        if not self.camera_enabled:
            self._check_camera_off()
        check_positive("ctrl_dt_s", self.ctrl_dt_s)
        if not isinstance(self.max_episode_steps, int) or self.max_episode_steps < 1:
            raise ConfigError(f"max_episode_steps={self.max_episode_steps!r} must be an integer >= 1")
        self.dynamics.substeps(self.ctrl_dt_s)  # raises unless ctrl_dt_s is a whole number of substeps
        if self.layouts.enabled:
            self._check_layouts()

    def _check_layouts(self) -> None:
        if self.compile:
            raise ConfigError(
                "SimConfig.layouts.enabled with compile=True: every layout would rebuild the compiled "
                "renderer (tens of seconds each); turn compile off for training on random layouts"
            )
        if self.task.scenario is not None:
            raise ConfigError(
                f"SimConfig.layouts.enabled with task.scenario={self.task.scenario!r}: the fixed scenarios "
                "belong to the base world; evaluate scenarios with layouts off"
            )
        self.layouts.check_vehicle(self.task.collision_clearance_m)

    def _check_camera_off(self) -> None:
        """Options that act on the camera's images conflict with ``camera_enabled=False``."""
        clashes = []
        if self.depth_source == "stereo":
            clashes.append("depth_source='stereo' (use 'render')")
        if self.randomization.enabled:
            clashes.append("randomization.enabled=True (appearance randomization changes only the images)")
        if self.randomization.camera_noise:
            clashes.append("randomization.camera_noise=True")
        if clashes:
            raise ConfigError(
                f"SimConfig.camera_enabled=False renders no images, but {'; '.join(clashes)} needs them: "
                "turn those off or the camera on"
            )


@dataclass
class SimState:
    """Per-env state; every tensor has leading dimension N.

    Attributes:
        body: the vehicle (position, yaw, velocities, controller and disturbance states).
        goal: (N, 3) m current goal.
        prev_dist: (N,) m distance to the goal after the previous step (for the progress reward).
        steps: (N,) int64 steps taken in the current episode.
        episode: (N,) int64 episodes started by this env since its seed was set.
        goals: (N,) int64 goals spawned in the current episode (1 after a reset).
        seed: (N,) int64 the env's seed.
        appearance: the episode's water, sun and material looks (the configured ones unless
            randomized).
    """

    body: BodyState
    goal: Tensor
    prev_dist: Tensor
    steps: Tensor
    episode: Tensor
    goals: Tensor
    seed: Tensor
    appearance: Appearance

    @property
    def num_envs(self) -> int:
        return int(self.goal.shape[0])

    def where(self, mask: Tensor, other: SimState) -> SimState:
        """Rows where ``mask`` (N,) is true take ``other``'s values."""
        out = {}
        for f in dataclasses.fields(self):
            mine, theirs = getattr(self, f.name), getattr(other, f.name)
            if isinstance(mine, (BodyState, Appearance)):
                out[f.name] = mine.where(mask, theirs)
            else:
                out[f.name] = torch.where(mask.reshape(mask.shape + (1,) * (mine.dim() - 1)), theirs, mine)
        return SimState(**out)


@dataclass(frozen=True)
class StepResult:
    """What one step (or reset) produced, per env.

    Attributes:
        frames: the camera views after the step; None with ``SimConfig.camera_enabled=False``.
        pose: (N, pose_dim) float32 pose vector.
        reward: (N,) float32 (0 for rows that were reset).
        terminated: (N,) bool: collision, or arrival in a scenario episode.
        truncated: (N,) bool: the step limit was reached.
        event: (N,) int64 one of :data:`cuprl.sim.task.EVENT_NAMES` indices.
        distance: (N,) m to the goal (the goal before any respawn).
        clearance: (N,) m to the nearest obstacle or wall surface.
        reset: (N,) bool: the row was reset this call (its action was ignored).
        ranges: (N, beams) float32 m range-sensor readings after the step
            (:mod:`cuprl.sim.range_sensor`); (N, 0) unless ``SimConfig.range_sensor.enabled`` (a tensor
            either way, so that results compare and select field by field).
    """

    frames: Frames | None
    pose: Tensor
    reward: Tensor
    terminated: Tensor
    truncated: Tensor
    event: Tensor
    distance: Tensor
    clearance: Tensor
    reset: Tensor
    ranges: Tensor


class Simulator:
    """N HUAUV navigation environments on one device.

    Args:
        cfg: the task definition.
        device: "cpu", "cuda", or a torch.device.
        world: an already-loaded world to use instead of ``cfg.world``.
    """

    def __init__(self, cfg: SimConfig, device: torch.device | str = "cpu", world: World | None = None):
        self.cfg = cfg
        self.device = torch.device(device)
        self.sync_free = avoids_host_reads(self.device)
        self._bad_action_rows: Tensor | None = None  # sync-free: rows whose action was not finite, unread
        self._unchecked_steps = 0
        self.set_world(world if world is not None else load_world(cfg.world))
        # Physics stays eager: its 20 unrolled substeps take minutes to compile for a few ms of work.
        self._physics = functools.partial(dynamics.step, cfg.dynamics, ctrl_dt_s=cfg.ctrl_dt_s)

    # ------------------------------------------------------------------ public API
    def set_world(self, world: World) -> None:
        """Fly ``world`` from now on: its obstacles, materials and scenarios (a new layout, issue 15).

        The camera, stereo pair and range sensor are rebuilt for it. States started in the previous
        world must restart every row: :meth:`reset` with an all-true mask, which also gives them the new
        world's materials. Until then :meth:`step` refuses a state whose material count differs.
        """
        cfg = self.cfg
        self._check_limits(world)
        if cfg.task.scenario is not None and cfg.task.scenario not in world.scenarios:
            raise ConfigError(
                f"world '{world.name}' has no scenario '{cfg.task.scenario}'; "
                f"it has: {', '.join(sorted(world.scenarios)) or 'none'}"
            )
        self.world = world
        self.worlds: tuple[World, ...] | None = None
        stereo = cfg.depth_source == "stereo"
        # With stereo depth the camera renders RGB only; the depth comes from the stereo pair.
        cam_cfg = dataclasses.replace(cfg.camera, render_depth=False) if stereo else cfg.camera
        self.camera = Camera.for_world(world, cam_cfg, self.device, compile=cfg.compile)
        self.stereo = StereoDepth(world, cfg.camera, cfg.stereo, self.device, cfg.compile) if stereo else None
        self.geometry = self.camera.geometry
        # What answers the distance queries (clearance, collisions, start and goal draws): the scene, or
        # its stacked prisms where every obstacle is an upright one (the same distances, fewer ops),
        # which the range sensor's beams share.
        self.distances: SceneGeometry | UprightScene | RowGeometry = distance_geometry(
            self.geometry, self.device
        )
        # The camera object is built even when it is off: it holds the water and materials that the
        # per-episode appearance (kept in the state) is drawn from; building it renders nothing.
        self.range_sensor = (
            RangeSensor(self.distances, cfg.range_sensor, self.device) if cfg.range_sensor.enabled else None
        )

    def set_worlds(self, worlds: Sequence[World]) -> None:
        """Fly world i in env row i from now on: a layout of its own per env (``layouts.per_env``).

        Only without the camera (``camera_enabled=False``): the renderer packs one world per batch. Every
        obstacle must be an upright prism and every world must share the arena
        (:class:`~cuprl.sim.prisms.RowGeometry`). :attr:`world` becomes row 0's world and
        :attr:`worlds` holds every row's. As with :meth:`set_world`, every row must then restart
        (:meth:`reset` with an all-true mask), and :meth:`step` and :meth:`reset` refuse a state with
        another number of rows. :meth:`set_world` returns to one world for every row.

        Raises:
            ConfigError: the camera is on, a world fails the checks, or the worlds do not fit one
                :class:`~cuprl.sim.prisms.RowGeometry`.
        """
        cfg = self.cfg
        if cfg.camera_enabled:
            raise ConfigError(
                "Simulator.set_worlds: a world per env row needs SimConfig.camera_enabled=False (the "
                "renderer packs one world per batch); use set_world, or turn the camera off"
            )
        worlds = tuple(worlds)
        if not worlds:
            raise ConfigError("Simulator.set_worlds: give one world per env row; got none")
        self.set_world(worlds[0])
        for world in worlds[1:]:
            self._check_limits(world)
        self.worlds = worlds
        self.geometry = self.distances = RowGeometry(
            [SceneGeometry.from_world(w) for w in worlds], self.device
        )
        self.range_sensor = (
            RangeSensor(self.distances, cfg.range_sensor, self.device) if cfg.range_sensor.enabled else None
        )

    def _check_limits(self, world: World) -> None:
        """Check ``world`` against this task's vehicle limits where they differ from the default task's
        (which :func:`~cuprl.sim.world.load_world` checked)."""
        limits = VehicleLimits.from_task(self.cfg.task)
        if limits != VehicleLimits():
            check_world(world, limits)

    def _check_rows(self, n: int, caller: str) -> None:
        """Refuse a state whose rows are not the worlds' of :meth:`set_worlds`."""
        if self.worlds is not None and n != len(self.worlds):
            raise ConfigError(
                f"Simulator.{caller}: the state has {n} env rows but set_worlds gave {len(self.worlds)} "
                "worlds, one per row; give as many worlds as rows"
            )

    def init_state(self, seeds: Tensor) -> tuple[SimState, StepResult]:
        """Start every env's first episode.

        Args:
            seeds: (N,) int64 per-env seeds.

        Returns:
            The state and its observation (a :class:`StepResult` with zero reward and ``reset`` all true).
        """
        seeds = seeds.to(device=self.device, dtype=torch.int64)
        n = seeds.shape[0]
        self._check_rows(n, "init_state")
        zeros_i = torch.zeros(n, dtype=torch.int64, device=self.device)
        blank = SimState(
            body=BodyState.at_rest(torch.zeros(n, 3, device=self.device), torch.zeros(n, device=self.device)),
            goal=torch.zeros(n, 3, device=self.device),
            prev_dist=torch.zeros(n, device=self.device),
            steps=zeros_i,
            episode=zeros_i - 1,  # the reset below starts episode 0
            goals=zeros_i,
            seed=seeds,
            appearance=self.camera.fixed_appearance(n),
        )
        state = self._reset_rows(blank, torch.ones(n, dtype=torch.bool, device=self.device))
        return state, self._observe(state, torch.ones(n, dtype=torch.bool, device=self.device))

    def reseed(self, state: SimState, mask: Tensor, seeds: Tensor) -> SimState:
        """Give the rows in ``mask`` new seeds and restart their episode count; reset them next step."""
        seeds = seeds.to(device=self.device, dtype=torch.int64)
        new = dataclasses.replace(state, seed=seeds, episode=torch.full_like(state.episode, -1))
        return state.where(mask.to(self.device), new)

    def reset(self, state: SimState, mask: Tensor) -> tuple[SimState, StepResult]:
        """Start a new episode in the rows selected by ``mask`` (N,) bool; render all rows."""
        mask = mask.to(device=self.device, dtype=torch.bool)
        self._check_rows(state.num_envs, "reset")
        if state.appearance.tint.shape[1] != self.camera.num_materials:  # started in another world
            if not bool(mask.all()):
                raise ConfigError(
                    "Simulator.reset: the state was started in another world (set_world); reset every row"
                )
            state = dataclasses.replace(state, appearance=self.camera.fixed_appearance(state.num_envs))
        self.check_actions()
        state = self._reset_rows(state, mask)
        return state, self._observe(state, mask)

    def check_actions(self) -> None:
        """Raise the deferred error of a non-finite action (``sync_free``; a no-op otherwise).

        Without host reads (:mod:`cuprl.host_reads`, CUDA) :meth:`step` cannot stop at the step whose
        action was NaN or inf: it flies those rows with zero action and raises here, which runs every
        :data:`ACTION_CHECK_EVERY` steps and at every :meth:`reset`.

        Raises:
            ActionError: naming the rows and the window of steps.
        """
        bad, steps = self._bad_action_rows, self._unchecked_steps
        self._bad_action_rows, self._unchecked_steps = None, 0
        if bad is not None and bool(bad.any()):
            rows = bad.nonzero().flatten().tolist()
            raise ActionError(
                f"action had NaN or inf in env rows {rows[:10]} within the last {steps} steps (those rows "
                "flew zero action since); actions must be finite, in [-1, 1]"
            )

    def step(
        self, state: SimState, action: Tensor, reset_mask: Tensor | None = None
    ) -> tuple[SimState, StepResult]:
        """Advance every env one control period.

        Args:
            state: current state.
            action: (N, 3) in [-1, 1]: [forward, yaw rate, vertical] (paper order). Values outside are
                clipped; NaN or inf raise :class:`~cuprl.errors.ActionError` (with ``sync_free``, within
                :data:`ACTION_CHECK_EVERY` steps: :meth:`check_actions`).
            reset_mask: (N,) bool rows to reset instead of step (their action is ignored).

        Returns:
            The next state and the step's outputs.
        """
        n = state.num_envs
        self._check_rows(n, "step")
        if state.appearance.tint.shape[1] != self.camera.num_materials:
            raise ConfigError(
                "Simulator.step: the state was started in another world (set_world); reset every row first"
            )
        action = self._check_action(action, n)
        reset_mask = (
            torch.zeros(n, dtype=torch.bool, device=self.device)
            if reset_mask is None
            else reset_mask.to(device=self.device, dtype=torch.bool)
        )
        cfg = self.cfg
        noise = None  # drawn only where it acts: a pure function of its key, so skipping it moves no stream
        if cfg.dynamics.model == "hydrone" and cfg.dynamics.disturbances:
            key = rng.derive_key(state.seed, state.episode, rng.DISTURBANCE, state.steps)
            noise = rng.normal(key, dynamics.DISTURBANCE_NOISE_DIM)
        command = dynamics.action_to_command(action)
        body = self._physics(body=state.body, command=command, noise=noise)

        dist = task.distance(body.pos, state.goal)
        clearance = self.distances.sdf(body.pos)
        crashed = task.collided(cfg.task, body.pos, clearance)
        arrived = (dist < cfg.task.arrive_radius_m) & ~crashed
        reward = task.reward(cfg.task, state.prev_dist, dist, arrived, crashed, body.pos[:, 2], clearance)
        steps = state.steps + 1
        terminated = crashed if cfg.task.respawn_goal else crashed | arrived
        truncated = (steps >= cfg.max_episode_steps) & ~terminated
        event = torch.full_like(steps, task.EVENT_NONE)
        event = torch.where(truncated, task.EVENT_TIMEOUT, event)
        event = torch.where(arrived, task.EVENT_ARRIVED, event)
        event = torch.where(crashed, task.EVENT_COLLIDED, event)

        stepped = SimState(
            body=body,
            goal=state.goal,
            prev_dist=dist,
            steps=steps,
            episode=state.episode,
            goals=state.goals,
            seed=state.seed,
            appearance=state.appearance,
        )
        respawn = arrived & ~terminated
        # Resampling is skipped when no row needs it (the common case); the check reads the mask on the
        # host, so without host reads every step resamples and keeps the rows of the mask (same result).
        if cfg.task.respawn_goal and (self.sync_free or bool(respawn.any())):
            stepped = self._respawn_goals(stepped, respawn)
        if not self.sync_free and not bool(reset_mask.any()):  # common: every row stepped, distances known
            obs = self._observe(stepped, reset_mask, known=(dist, clearance))
            return stepped, dataclasses.replace(
                obs, reward=reward, terminated=terminated, truncated=truncated, event=event
            )
        new_state = self._reset_rows(stepped, reset_mask)
        obs = self._observe(new_state, reset_mask)
        keep = ~reset_mask
        return new_state, dataclasses.replace(
            obs,
            reward=torch.where(keep, reward, 0.0),
            terminated=terminated & keep,
            truncated=truncated & keep,
            event=torch.where(keep, event, task.EVENT_NONE),
            distance=torch.where(keep, dist, obs.distance),
            clearance=torch.where(keep, clearance, obs.clearance),
        )

    # ------------------------------------------------------------------ internals
    def _check_action(self, action: Tensor, n: int) -> Tensor:
        action = torch.as_tensor(action, dtype=torch.float32, device=self.device)
        if action.shape != (n, 3):
            raise ActionError(
                f"action must have shape ({n}, 3) (forward, yaw rate, vertical); got {tuple(action.shape)}"
            )
        if self.sync_free:  # no host read: fly the bad rows with zero action, raise in check_actions
            finite = torch.isfinite(action).all(-1)
            bad = ~finite if self._bad_action_rows is None else self._bad_action_rows | ~finite
            self._bad_action_rows, self._unchecked_steps = bad, self._unchecked_steps + 1
            if self._unchecked_steps >= ACTION_CHECK_EVERY:
                self.check_actions()
            action = torch.where(finite[:, None], action, 0.0)
        elif not bool(torch.isfinite(action).all()):
            bad = (~torch.isfinite(action)).any(-1).nonzero().flatten().tolist()
            raise ActionError(
                f"action has NaN or inf in env rows {bad[:10]}; actions must be finite, in [-1, 1]"
            )
        return action.clamp(-1.0, 1.0)

    def _observe(
        self, state: SimState, reset: Tensor, known: tuple[Tensor, Tensor] | None = None
    ) -> StepResult:
        """The observation of ``state``; ``known``: its (distance, clearance), when already computed."""
        body = state.body
        frames = self._sense(state)
        n = state.num_envs
        zeros = torch.zeros(n, device=self.device)
        false = torch.zeros(n, dtype=torch.bool, device=self.device)
        if self.range_sensor is not None:
            ranges = self.range_sensor.read(body.pos, body.yaw)
        else:
            ranges = torch.zeros(n, 0, device=self.device)
        return StepResult(
            frames=frames,
            ranges=ranges,
            pose=task.pose_vector(
                body.pos, body.yaw, state.goal, self.cfg.task.pose, body.vel, body.yaw_rate
            ),
            reward=zeros,
            terminated=false,
            truncated=false,
            event=torch.zeros(n, dtype=torch.int64, device=self.device),
            distance=task.distance(body.pos, state.goal) if known is None else known[0],
            clearance=self.distances.sdf(body.pos) if known is None else known[1],
            reset=reset,
        )

    def _sense(self, state: SimState) -> Frames | None:
        """The camera's frames of every row, with sensor noise when it is on; None with the camera off."""
        if not self.cfg.camera_enabled:
            return None
        body = state.body
        frames = self.camera.render(body.pos, body.yaw, state.goal, appearance=state.appearance)
        if self.stereo is not None:
            depth_m, valid = self.stereo.estimate(body.pos, body.yaw, state.goal, appearance=state.appearance)
            depth = encode_depth(depth_m, valid, self.cfg.camera.depth_max_m)
            frames = Frames(rgb=frames.rgb, depth=depth, depth_m=depth_m)
        noise = self.cfg.randomization
        if not noise.camera_noise:
            return frames
        key = rng.derive_key(state.seed, state.episode, rng.CAMERA_NOISE, state.steps)
        depth_max = self.cfg.camera.depth_max_m
        valid = frames.depth_m < depth_max  # the camera stores invalid pixels as exactly depth_max_m
        rgb, depth_m = add_camera_noise(noise, frames.rgb, frames.depth_m, valid, key, depth_max)
        depth = encode_depth(depth_m, valid, depth_max) if depth_m.numel() else frames.depth
        return Frames(rgb=rgb, depth=depth, depth_m=depth_m)

    def _reset_rows(self, state: SimState, mask: Tensor) -> SimState:
        """The state with a fresh episode in the rows of ``mask``."""
        cfg = self.cfg.task
        episode = state.episode + 1
        seed = state.seed
        if cfg.scenario is not None:
            scen = self.world.scenario(cfg.scenario)
            jitter = rng.uniform(rng.derive_key(seed, episode, rng.JITTER), 4) * 2.0 - 1.0
            start = torch.tensor(scen.start, device=self.device) + cfg.start_jitter_m * jitter[:, :3]
            yaw = scen.start_yaw + cfg.start_jitter_yaw_rad * jitter[:, 3]
            goal = torch.tensor(scen.goal, device=self.device).expand_as(start)
        else:
            # Starts alternate air / water by episode (paper), offset by the seed so that a batch starts
            # half in each medium; the first goal is in the other medium. A transition episode (issue 15)
            # starts just under the surface instead, so its first goal is in the air. Its draw has its
            # own stream, and u < 0 never holds: with transition_fraction 0 every draw is as without it.
            transition_u = rng.uniform(rng.derive_key(seed, episode, rng.TRANSITION), 1)[:, 0]
            transition = transition_u < cfg.transition_fraction
            start_in_water = ((episode + seed) % 2 == 1) | transition
            lo, hi = task.medium_z_range(cfg, start_in_water)
            start_z = (
                torch.where(transition, cfg.transition_start_z_m[0], lo),
                torch.where(transition, cfg.transition_start_z_m[1], hi),
            )
            start = task.sample_positions(
                cfg, self.distances, rng.derive_key(seed, episode, rng.START), start_in_water, z_range=start_z
            )
            yaw_u = rng.uniform(rng.derive_key(seed, episode, rng.START, 1), 1)[:, 0]
            yaw = (2.0 * yaw_u - 1.0) * math.pi
            goal = task.sample_positions(
                cfg,
                self.distances,
                rng.derive_key(seed, episode, rng.GOAL, 0),
                ~start_in_water,
                away_from=start,
            )
        body = BodyState.at_rest(start, yaw)
        if self.cfg.dynamics.model == "hydrone" and self.cfg.dynamics.disturbances:
            noise = rng.normal(
                rng.derive_key(seed, episode, rng.DISTURBANCE, -1), dynamics.DISTURBANCE_NOISE_DIM
            )
            wind, current = dynamics.stationary_disturbances(self.cfg.dynamics.hydrone, noise)
            body = dataclasses.replace(body, wind=wind, current=current)
        looks = sample_appearance(
            self.cfg.randomization,
            self.camera.water,
            self.cfg.camera.lighting,
            self.camera.num_materials,
            rng.derive_key(seed, episode, rng.RANDOMIZATION),
        )
        fresh = SimState(
            body=body,
            goal=goal,
            prev_dist=task.distance(start, goal),
            steps=torch.zeros_like(state.steps),
            episode=episode,
            goals=torch.ones_like(state.goals),
            seed=seed,
            appearance=looks,
        )
        return state.where(mask, fresh)

    def _respawn_goals(self, state: SimState, mask: Tensor) -> SimState:
        """New goals, in alternating media, for the rows of ``mask`` that just arrived (training episodes)."""
        goal_in_water = state.goal[:, 2] >= 0  # the next goal is in the other medium
        key = rng.derive_key(state.seed, state.episode, rng.GOAL, state.goals)
        goal = task.sample_positions(
            self.cfg.task, self.distances, key, goal_in_water, away_from=state.body.pos
        )
        respawned = dataclasses.replace(
            state, goal=goal, prev_dist=task.distance(state.body.pos, goal), goals=state.goals + 1
        )
        return state.where(mask, respawned)
