"""A training run's configuration tree: :class:`RunConfig`, its presets and dotted ``--set`` overrides.

The tree (issue 13), each fact stored once::

    algo, seed, device
    env       EnvConfig: world, ctrl_dt_s, max_episode_steps, frame_stack, compile, depth_source,
              dynamics.*, camera.*, task.*, randomization.*, stereo.*, range_sensor.*, layouts.*
    agent     AgentConfig: network sizes, learning rates, temperature, crops, contrastive weight, ...
    replay    ReplayConfig: capacity, alpha, beta0, eps, n_step
    schedule  Schedule: steps, num_envs, update_ratio, warm-up, evaluation, logs, checkpoints
    teacher   TeacherConfig: run, checkpoint, mix_start, mix_steps, bc_steps (distillation, issue 15)

Any leaf is set by its dotted path: ``--set env.task.progress_scale=1.0``, ``--set replay.alpha=0.6``,
``--set agent.hidden_dim=256``, ``--set schedule.update_ratio=0.25``. A preset is a partial tree.

Some leaves of the component configs are *derived* and cannot be set (:data:`DERIVED` says from what):
the agent's image size, frame stack and range beams follow the env; its identity (policy input,
contrastive pair, prioritized replay) and what the replay stores follow ``algo``; which images the env
renders and whether the range sensor is on follow what the algorithm reads (:meth:`RunConfig.env_config`);
β's annealing length follows the schedule. ``config.json`` holds the tree without the derived leaves.
"""

from __future__ import annotations

import dataclasses
import difflib
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from cuprl.config import check_choice, from_dict
from cuprl.errors import ConfigError

CONFIG_FORMAT = 2
"""``config.json`` format: 2 is the tree; 1 (no ``format`` key) the flat TrainConfig of cuprl 0.1's first
runs, which :func:`config_from_dict` still reads."""

DERIVED: dict[str, str] = {
    "agent.algo": "algo",
    "agent.policy_input": "algo (cuprl.agents.ALGORITHMS)",
    "agent.contrastive": "algo (cuprl.agents.ALGORITHMS)",
    "agent.prioritized": "algo (cuprl.agents.ALGORITHMS)",
    "agent.privileged_critic": "algo (cuprl.agents.ALGORITHMS)",
    "agent.image_size": "env.camera.width_px and env.camera.height_px",
    "agent.frame_stack": "env.frame_stack",
    "agent.range_beams": "env.range_sensor.beams times the rows of env.range_sensor.elevations_deg",
    "replay.prioritized": "algo (cuprl.agents.ALGORITHMS)",
    "replay.frame_stack": "env.frame_stack",
    "replay.store_rgb": "what the algorithm reads",
    "replay.store_depth": "what the algorithm reads",
    "replay.beta_steps": "the schedule: β reaches 1 at the run's last update",
    "replay.discount": "agent.discount",
    "env.camera_enabled": "what the algorithm reads (the state sac renders no camera)",
    "env.camera.render_rgb": "what the algorithm reads",
    "env.camera.render_depth": "what the algorithm reads",
    "env.range_sensor.enabled": "what the algorithm reads (on for the state sac, and for training with a "
    "privileged critic or a teacher)",
    "env.task.scenario": "the run: training episodes are random; cuprl evaluate runs the scenarios",
}
"""Dotted leaves that follow from others (value: from what); setting one is a ConfigError."""


SELECT_BY = ("scenarios", "validation", "both")
"""What can rank evaluations for ``best.pt`` (:attr:`Schedule.select_by`)."""
OVERLAP_MODES = ("thread", "process")
"""Where ``schedule.overlap_env_step`` steps the training envs beside the updates."""


@dataclass(frozen=True)
class Schedule:
    """When the loop acts, learns, evaluates, logs and saves. Counts are env steps (transitions).

    Attributes:
        steps: env steps to train for *(paper: ~800 000 pool4, ~1 000 000 maze)*.
        num_envs: K training envs stepping together; one policy forward acts for all K *(paper: 1)*.
        update_ratio: agent updates per env step *(paper: 1)*; below 1 updates less often (0.25: one
            update per 4 env steps), above 1 more. Fractions carry over between vector steps.
        random_steps: first env steps with uniform random actions *(ref code: 200)*.
        update_after_steps: env steps before the first update *(ref code: 400)*.
        eval_every_steps: env steps between evaluations *(paper: 1000)*.
        eval_episodes: deterministic training-style episodes (random start and goal) per evaluation
            *(paper: 10)*.
        scenario_episodes: per evaluation, also this many episodes of each fixed scenario
            (``air-water``, ``water-air``) of the training world, logged as ``eval/<scenario>_success``
            *(ours, issue 12: training-time success on random starts does not predict the protocol)*;
            0: none.
        validation_layouts: per evaluation, also ``scenario_episodes`` episodes of each fixed scenario
            in each of this many held-out random layouts: the training world's scenarios among new
            obstacles drawn with ``env.layouts``' settings (:func:`cuprl.sim.layouts.validation_layouts`;
            never a training layout), logged as ``eval/validation_<scenario>_success`` (mean over the
            layouts) and ``eval/validation_collision`` *(ours, issue 15: success on the training world's
            two scenarios did not predict a held-out world)*; 0: none.
        select_by: what ranks the evaluations for ``best.pt``: ``scenarios`` (the training world's
            fixed scenarios, else the training-style episodes), ``validation`` (the validation layouts'
            scenarios) or ``both`` (the mean of the two) *(ours)*. Ties are broken by the other
            score, then the return.
        log_every_steps: env steps between CSV / TensorBoard rows *(ours: 250)*.
        checkpoint_every_steps: env steps between checkpoints *(ours: 10 000)*; one is also written at
            the end, and ``best.pt`` whenever an evaluation beats the best one so far.
        overlap_env_step: step the training envs beside the agent's updates *(ours, issue 12 §1: on a
            CPU the update runs on one core and the env step waited beside it)*: ``"thread"`` (or
            true) in a second thread, ``"process"`` in a second process (CPU runs;
            :mod:`cuprl.train.env_worker`), where the envs and the update no longer take turns on
            Python's interpreter lock, so both run as fast as alone; on CUDA ``"process"`` steps them
            in the thread. The updates of a vector step then sample the replay before that step's K
            transitions are stored, which they see from the next vector step on; thread and process
            give the same run. False: the paper's order (act, step, store, update). The results stay
            seeded and deterministic either way.
        save_replay: with each checkpoint, also save the replay (frames, priorities, cursor) as
            ``replay.pt`` when the disk has room for it, so that ``--resume`` continues the same
            experiment (issue 12 §7); else a resume refills the replay with random actions, and
            ``config.json``'s ``resumes`` says which happened.
        lr_decay_from: share of ``steps`` after which every learning rate of the agent (actor, critic,
            encoder, temperature) falls linearly, to ``lr_final_scale`` times its ``agent.*_lr`` at
            ``steps`` *(ours, issue 12; paper: constant)*; 1.0: constant. Meant to let the last
            policies settle on the whole replay rather than follow the last layouts; on the layout
            teachers it gave no gain (3 seeds, docs/results.md, session 13). A resume to more
            ``--steps`` stretches the schedule to the new length.
        lr_final_scale: the learning rates' factor at ``steps`` when they fall, in (0, 1] *(ours: 0.1)*.
    """

    steps: int = 800_000
    num_envs: int = 1
    update_ratio: float = 1.0
    random_steps: int = 200
    update_after_steps: int = 400
    eval_every_steps: int = 1000
    eval_episodes: int = 10
    scenario_episodes: int = 0
    validation_layouts: int = 0
    select_by: str = "scenarios"
    log_every_steps: int = 250
    checkpoint_every_steps: int = 10_000
    overlap_env_step: bool | str = False
    save_replay: bool = True
    lr_decay_from: float = 1.0
    lr_final_scale: float = 0.1

    def __post_init__(self) -> None:
        if not isinstance(self.save_replay, bool):
            raise ConfigError(f"schedule.save_replay={self.save_replay!r} must be true or false")
        overlap = "thread" if self.overlap_env_step is True else self.overlap_env_step
        if overlap is not False and overlap not in OVERLAP_MODES:
            raise ConfigError(
                f"schedule.overlap_env_step={self.overlap_env_step!r} must be false, true (= 'thread'), "
                f"or one of {', '.join(repr(m) for m in OVERLAP_MODES)}"
            )
        object.__setattr__(self, "overlap_env_step", overlap)
        positive = ("steps", "num_envs", "eval_every_steps", "eval_episodes", "log_every_steps")
        positive += ("checkpoint_every_steps",)
        counts = ("random_steps", "update_after_steps", "scenario_episodes", "validation_layouts")
        for name in (*positive, *counts):
            value = getattr(self, name)
            low = 1 if name in positive else 0
            if not isinstance(value, int) or isinstance(value, bool) or value < low:
                raise ConfigError(f"schedule.{name}={value!r} must be an integer >= {low}")
        check_choice("schedule.select_by", self.select_by, SELECT_BY)
        if self.validation_layouts and not self.scenario_episodes:
            raise ConfigError(
                f"schedule.validation_layouts={self.validation_layouts} flies schedule.scenario_episodes "
                "episodes per scenario and layout, which is 0; set schedule.scenario_episodes >= 1"
            )
        if self.select_by != "scenarios" and not self.validation_layouts:
            raise ConfigError(
                f"schedule.select_by={self.select_by!r} ranks by the validation layouts, but "
                "schedule.validation_layouts is 0; set it >= 1 or select_by='scenarios'"
            )
        for name, low_open in (("lr_decay_from", False), ("lr_final_scale", True)):
            value = getattr(self, name)
            bad = isinstance(value, bool) or not isinstance(value, (int, float))
            if bad or not (0 < value <= 1 if low_open else 0 <= value <= 1):
                interval = "(0, 1]" if low_open else "[0, 1]"
                raise ConfigError(f"schedule.{name}={value!r} must be a number in {interval}")
        ratio = self.update_ratio
        if isinstance(ratio, bool) or not isinstance(ratio, (int, float)) or not 0 < ratio < math.inf:
            raise ConfigError(f"schedule.update_ratio={ratio!r} must be a finite number > 0 (paper: 1)")
        for name in ("steps", "eval_every_steps", "log_every_steps", "checkpoint_every_steps"):
            if getattr(self, name) % self.num_envs:
                raise ConfigError(
                    f"schedule.{name}={getattr(self, name)} must be a multiple of "
                    f"num_envs={self.num_envs} (each vector step adds num_envs env steps)"
                )

    @property
    def lr_decays(self) -> bool:
        """Whether the learning rates fall before ``steps`` (``lr_decay_from`` < 1)."""
        return self.lr_decay_from < 1.0

    def lr_scale(self, step: int) -> float:
        """The learning rates' factor at env step ``step``: 1 until ``lr_decay_from * steps``, then
        linear to ``lr_final_scale`` at ``steps`` (and after); always 1 when they do not fall
        (``lr_decay_from`` 1)."""
        start = self.lr_decay_from * self.steps
        if not self.lr_decays or step <= start:
            return 1.0
        done = min(1.0, (step - start) / (self.steps - start))
        return 1.0 - done * (1.0 - self.lr_final_scale)

    @property
    def total_updates(self) -> int:
        """Agent updates the whole run makes (at least 1)."""
        return max(1, math.ceil(max(0, self.steps - self.update_after_steps) * self.update_ratio))


@dataclass(frozen=True)
class TeacherConfig:
    """The ``teacher`` table of a run's configuration: a state teacher to distil from
    (:mod:`cuprl.train.teacher`, issue 15).

    Attributes:
        run: the teacher's run directory (a ``cuprl train --algo sac`` run); None: no teacher.
            ``cuprl train --teacher RUN`` sets it (as an absolute path).
        checkpoint: which of its checkpoints teaches: ``best`` or ``last``.
        mix_start: β at step 0, the probability that an env executes the teacher's action.
        mix_steps: env steps over which β falls linearly to 0.
        bc_steps: env steps of teaching (behaviour cloning in every update); None: the whole run. After
            it the student fine-tunes with its algorithm's own losses.
    """

    run: str | None = None
    checkpoint: str = "best"
    mix_start: float = 1.0
    mix_steps: int = 16_000
    bc_steps: int | None = None

    def __post_init__(self) -> None:
        if self.run is not None and not isinstance(self.run, str):
            raise ConfigError(f"teacher.run={self.run!r} must be a run directory (a path) or null")
        check_choice("teacher.checkpoint", self.checkpoint, ("best", "last"))
        beta = self.mix_start
        if isinstance(beta, bool) or not isinstance(beta, (int, float)) or not 0 <= beta <= 1:
            raise ConfigError(f"teacher.mix_start={beta!r} must be a probability in [0, 1]")
        for name in ("mix_steps", "bc_steps"):
            value = getattr(self, name)
            if name == "bc_steps" and value is None:
                continue
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ConfigError(f"teacher.{name}={value!r} must be an integer >= 1")

    @property
    def enabled(self) -> bool:
        return self.run is not None


ENV_DEFAULTS: dict[str, Any] = {"dynamics": {"model": "kinematic"}}
"""Where a run's env differs from the simulator's defaults: training uses the ``kinematic`` vehicle, what
the paper's Gazebo set-up effectively gave its agents (SPEC §3); set ``env.dynamics.model=hydrone`` for
the force model."""


def _default_env():
    from cuprl.envs.config import EnvConfig

    return from_dict(EnvConfig, ENV_DEFAULTS, "env")


@dataclass(frozen=True)
class RunConfig:
    """One training run's settings, the whole tree (module docstring). Build with :func:`make_config`
    or :func:`config_from_dict`; a directly built one must be consistent (derived leaves as derived).

    Attributes:
        algo: a registered algorithm (``cuprl.agents.ALGORITHMS``).
        seed: seeds env, agent, replay and random actions.
        device: ``auto`` (CUDA when available), ``cpu`` or ``cuda``.
        env: the training world and simulator (``cuprl.envs.config.EnvConfig``); the role-specific
            changes (which images, range sensor) are :meth:`env_config`'s.
        agent: the algorithm's :class:`~cuprl.agents.AgentConfig`; None (default): the algorithm's
            defaults, derived for this env.
        replay: the :class:`~cuprl.replay.ReplayConfig`; None (default): the defaults, derived.
        schedule: the :class:`Schedule`.
        teacher: the :class:`TeacherConfig`: a state teacher to distil from (issue
            15), off by default.
    """

    algo: str = "cuprl"
    seed: int = 0
    device: str = "auto"
    env: Any = field(default_factory=_default_env)
    agent: Any = None
    replay: Any = None
    schedule: Schedule = field(default_factory=Schedule)
    teacher: TeacherConfig = field(default_factory=TeacherConfig)

    def __post_init__(self) -> None:
        from cuprl.agents.config import ALGORITHMS, AgentConfig, check_algorithm
        from cuprl.envs.config import EnvConfig
        from cuprl.replay import ReplayConfig

        check_algorithm(self.algo)
        check_choice("device", self.device, ("auto", "cpu", "cuda"))
        if not isinstance(self.seed, int) or isinstance(self.seed, bool):
            raise ConfigError(f"seed={self.seed!r} must be an integer")
        if not isinstance(self.env, EnvConfig):
            raise ConfigError(f"RunConfig.env must be an EnvConfig, got {self.env!r}")
        if not isinstance(self.schedule, Schedule):
            raise ConfigError(f"RunConfig.schedule must be a Schedule, got {self.schedule!r}")
        if not isinstance(self.teacher, TeacherConfig):
            raise ConfigError(f"RunConfig.teacher must be a TeacherConfig, got {self.teacher!r}")
        if self.teacher.enabled and ALGORITHMS[self.algo]["policy_input"] == "state":
            raise ConfigError(
                f"teacher.run is set for the state agent {self.algo!r}; a teacher distils into an image "
                "algorithm (e.g. --algo cuprl)"
            )
        if self.env.layouts.per_env and ALGORITHMS[self.algo]["policy_input"] != "state":
            raise ConfigError(
                f"env.layouts.per_env with the image algorithm {self.algo!r}: the renderer packs one world "
                "per batch, so only the state agent (--algo sac) flies a layout per env; set "
                "env.layouts.per_env=false"
            )
        given = {}
        for name, kind in (("agent", AgentConfig), ("replay", ReplayConfig)):
            value = getattr(self, name)
            if value is not None and not isinstance(value, kind):
                raise ConfigError(f"RunConfig.{name} must be a {kind.__name__} or None, got {value!r}")
            given[name] = {} if value is None else _settable(value)
        expected = _derive(self.algo, self.env, given["agent"], given["replay"], self.schedule)
        for name, want in (("agent", expected[0]), ("replay", expected[1])):
            have = getattr(self, name)
            if have is None:
                object.__setattr__(self, name, want)
                continue
            if have != want:
                diff = [
                    f"{name}.{f.name}={getattr(have, f.name)!r} (derived: {getattr(want, f.name)!r})"
                    for f in dataclasses.fields(have)
                    if getattr(have, f.name) != getattr(want, f.name)
                ]
                raise ConfigError(
                    f"RunConfig: {', '.join(diff)}; these leaves follow from others (see "
                    "cuprl.train.config.DERIVED): build the config with make_config"
                )

    # ------------------------------------------------------------------ derived views
    @property
    def world(self) -> str:
        return self.env.world

    @property
    def dynamics(self) -> str:
        """The vehicle model's name (``kinematic`` or ``hydrone``)."""
        return self.env.dynamics.model

    @property
    def image_size(self) -> int:
        return self.env.camera.width_px

    @property
    def max_episode_steps(self) -> int:
        return self.env.max_episode_steps

    def env_config(self, evaluation: bool = False):
        """The :class:`~cuprl.envs.config.EnvConfig` of this run's training (or evaluation) env.

        It renders only what the algorithm reads: the state ``sac`` no camera and the range sensor
        (with ``range_beams > 0``); depth policies no RGB; RGB policies without a depth key no depth. With
        ``evaluation``, RGB policies get no depth at all (``cuprl``'s depth is a training-time contrastive
        key only), which shows that ``cuprl`` acts from RGB and pose alone (paper §5). Training with a
        privileged critic or a teacher turns the range sensor on (their training-time input); evaluation
        envs never have it, nor the transition curriculum (``env.task.transition_fraction``), nor the
        training margin (``env.task.training_margin_m``), nor random layouts (``env.layouts``): they fly
        the world as it is, under the SPEC's collision radius.
        """
        a, env = self.agent, self.env
        if evaluation and (env.task.transition_fraction or env.task.training_margin_m):
            # evaluations draw the plain training episodes
            plain = dataclasses.replace(env.task, transition_fraction=0.0, training_margin_m=0.0)
            env = dataclasses.replace(env, task=plain)
        if evaluation and env.layouts.enabled:
            env = dataclasses.replace(env, layouts=dataclasses.replace(env.layouts, enabled=False))
        if a.policy_input == "state":
            ranges = dataclasses.replace(env.range_sensor, enabled=a.range_beams > 0)
            return dataclasses.replace(env, camera_enabled=False, range_sensor=ranges)
        if not evaluation and (a.privileged_critic or self.teacher.enabled):  # training-time inputs only
            env = dataclasses.replace(env, range_sensor=dataclasses.replace(env.range_sensor, enabled=True))
        rgb = a.policy_input == "rgb" or (a.reads_rgb and not evaluation)
        depth = a.policy_input == "depth" or (a.reads_depth and not evaluation)
        depth = depth or env.depth_source == "stereo"  # stereo depth needs the depth image switched on
        camera = dataclasses.replace(env.camera, render_rgb=rgb, render_depth=depth)
        return dataclasses.replace(env, camera=camera)

    def env_kwargs(self, evaluation: bool = False) -> dict[str, Any]:
        """``gymnasium.make_vec`` arguments of :meth:`env_config` (``{"config": ...}``)."""
        return {"config": self.env_config(evaluation)}

    def agent_config(self):
        """The run's :class:`~cuprl.agents.AgentConfig` (``self.agent``)."""
        return self.agent


def _settable(cfg: Any) -> dict[str, Any]:
    """The fields of a component config that are not derived (by :data:`DERIVED`)."""
    prefix = {"AgentConfig": "agent", "ReplayConfig": "replay"}[type(cfg).__name__]
    return {
        f.name: getattr(cfg, f.name) for f in dataclasses.fields(cfg) if f"{prefix}.{f.name}" not in DERIVED
    }


def _derive(algo: str, env: Any, agent: Mapping[str, Any], replay: Mapping[str, Any], schedule: Schedule):
    """(AgentConfig, ReplayConfig) from the settable agent and replay leaves and what they derive from."""
    from cuprl.agents.config import ALGORITHMS, algorithm_config
    from cuprl.replay import ReplayConfig

    agent = dict(agent)
    reads_images = ALGORITHMS[algo]["policy_input"] != "state"
    size = env.image_size if reads_images else env.camera.width_px
    crop = ALGORITHMS[algo]["crop_size"]
    if crop is not None and "crop_size" not in agent:
        agent["crop_size"] = max(1, round(crop * size / 100))  # CURL: 84 of 100
    a = algorithm_config(
        algo, image_size=size, frame_stack=env.frame_stack, range_beams=env.range_sensor.readings, **agent
    )
    r = from_dict(
        ReplayConfig,
        {
            **replay,
            "prioritized": a.prioritized,
            "frame_stack": env.frame_stack,
            "store_rgb": a.reads_rgb,
            "store_depth": a.reads_depth,
            "beta_steps": schedule.total_updates,
            "discount": a.discount,
        },
        "replay",
    )
    return a, r


# ---------------------------------------------------------------------- building from plain data
def _merge(base: dict[str, Any], over: Mapping[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for key, value in over.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = _merge(dict(out[key]), value)
        else:
            out[key] = value
    return out


PRESETS: dict[str, dict[str, Any]] = {
    "paper": {
        "agent": {
            # Issue 12 §7, as the ref code (and CURL): a' ~ π(·|s') from the online encoder's features
            # (one more encoder forward per update than our default, "target").
            "next_action_features": "online",
            # The ref code scales its twin-critic MSE by 0.5 and steps the contrastive loss with it at
            # weight 1; ours sums both MSEs in one step, so the contrastive loss weighs 2 for the same
            # relative weight.
            "contrastive_weight": 2.0,
        }
    },
    "tiny": {
        "env": {"camera": {"width_px": 32, "height_px": 32}, "max_episode_steps": 200},
        "replay": {"capacity": 5000},
        "schedule": {
            "eval_every_steps": 250,
            "eval_episodes": 4,
            "log_every_steps": 25,
            "checkpoint_every_steps": 250,
            "random_steps": 50,
            "update_after_steps": 100,
        },
        # Small networks, and SAC settings that learn within minutes on a CPU: a low initial α that
        # adapts fast (the paper's α = 0.1 times the entropy outweighs eq. 3's progress reward of at most
        # 0.006 per step, so the policy stays near-random for long), and faster target tracking.
        "agent": {
            "hidden_dim": 128,
            "batch_size": 64,
            "num_conv_layers": 2,
            "num_filters": 16,
            "init_temperature": 0.001,
            "alpha_lr": 1e-3,
            "critic_tau": 0.05,
            "actor_update_every": 1,
            "target_update_every": 1,
        },
    },
}
PRESETS["cpu"] = {
    # Settings with which the agents learn within minutes on a 2-core CPU (SPEC §9, issue 12); each
    # deviation from ``paper``, its reason and its measured effect: docs/results.md.
    "env": {
        "camera": {"width_px": 32, "height_px": 32},
        "max_episode_steps": 400,  # pool4's scenarios need >= 160 steps plus two detours
        "task": {"progress_scale": 1.0},  # eq. 3's c_navigating x 10: above the critics' TD noise
    },
    "replay": {"capacity": 50_000, "n_step": 3},
    "schedule": {
        "num_envs": 16,
        # One update per 16 env steps, the env step in a second thread beside the update (session 15 of
        # 2026-12-23): 3.3x the env steps per second of one per 4 without the overlap (cuprl bench
        # train: 336 against 103). With the same 8000 updates in twice the env steps the distilled
        # students learned pool4 as well, and plain cuprl learned empty in 32 000 steps
        # (docs/results.md, "One update per 16 env steps"). Until then 0.25, no overlap.
        "update_ratio": 0.0625,
        # The env step in a second process instead (session 16): the envs and the update no longer
        # take turns on the interpreter lock; the same run, 353-522 env-steps/s against 304-361 with
        # the thread (cuprl bench train, 4 and 3 runs on the quiet 2-core CPU, docs/benchmarks.md).
        "overlap_env_step": "process",
        "random_steps": 1600,
        "update_after_steps": 1600,
        # An evaluation (8 + 2 x 4 episodes of up to 400 steps) costs as much as ~4000 training steps on
        # the 2-core CPU (cuprl bench train: 56 % of the wall time at one per 4000 steps).
        "eval_every_steps": 8000,
        "eval_episodes": 8,
        "scenario_episodes": 4,
        "log_every_steps": 800,
        "checkpoint_every_steps": 8000,
    },
    "agent": {**PRESETS["tiny"]["agent"], "range_max_m": 2.0},
}

"""Partial trees. ``paper``: the SPEC defaults (kinematic dynamics, 100 px). ``tiny``: small images and
networks for CPU demos and tests. ``cpu``: what learns fastest per wall-clock minute on a 2-core CPU."""

STATE_PRESETS: dict[str, dict[str, Any]] = {
    "cpu": {
        # The state agent's small MLP update costs little more at batch 256 than at 64 (its time is
        # per-op overhead, docs/benchmarks.md): 4x fewer, 4x larger updates, the same samples per env
        # step, run ~1.6x the env steps per second and reached pool4's goals in as many wall-clock
        # minutes (~2; 3 seeds each, docs/results.md), needing more env steps. The image agents'
        # convolutions cost per sample, and their students learned less so: they keep 64. The state
        # agent's recipes were measured without the overlap, so it stays off here: with it in a process
        # (session 16) sac ran 1,648 against 1,356-1,509 env-steps/s, and over 12 seeds on pool4 it
        # reached >= 95 % in both scenarios for 6 against 9 (mean cell 95.0 against 93.2 %; a draw, p =
        # 0.40; docs/results.md, "The env step in a second process").
        "agent": {"batch_size": 256},
        "schedule": {"update_ratio": 0.0625, "overlap_env_step": False},
    },
}
"""What a preset sets differently for the state agent (``sac``), over :data:`PRESETS` (before ``--set``)."""

PRESETS["cpu-layouts"] = _merge(
    PRESETS["cpu"],
    {
        # The state agent that flies layouts it never saw (pool4-test), found over 24 recipes on the
        # 2-core CPU (docs/results.md, "A layout per env and a cost near obstacles"): trained 320 000
        # steps on pool4, its last checkpoint reached 200 of 200 in both scenarios of pool4 and of
        # pool4-test for 6 seeds of 6 at session 18's code, and solved pool4-test for 7 of 9 at session
        # 19's; trained on to 480 000 steps all 9 did, and 6 seeds of 6 run 480 000 steps from the
        # start reached 200 of 200 in every cell of both worlds (~21 min a run, two beside each other
        # on the 2 cores; docs/results.md, "Training on to 480 000 steps"). Train it 480 000 steps.
        "env": {
            "task": {
                "pose": "paper_vel",  # the pose vector with the body velocity (a stall shows)
                "proximity_penalty": 0.05,  # up to 0.05 a step within 1 m of an obstacle
            },
            "layouts": {
                # a random layout of 6-9 obstacles (3 in 5 boxes) around the world every 200 steps,
                # each of the 16 envs its own
                "enabled": True,
                "steps_per_layout": 200,
                "obstacles": [6, 9],
                "box_fraction": 0.6,
                "per_env": True,
            },
        },
        "replay": {"capacity": 400_000},
        # Batch 64, one update per 4 env steps (80 000 updates in 320 000 steps); the policy acting and
        # evaluated is an average of the actor's weights over ~3000 updates.
        "agent": {"batch_size": 64, "policy_average_tau": 0.0003},
        "schedule": {
            "update_ratio": 0.25,
            "overlap_env_step": False,
            "eval_every_steps": 16_000,
            "log_every_steps": 1600,
            "checkpoint_every_steps": 16_000,
            # best.pt by pool4's scenarios and 12 held-out random layouts; the last checkpoint was the
            # better pick (6 of 6 seeds against 4 of 6 on pool4-test), and is cuprl evaluate's default
            "validation_layouts": 12,
            "select_by": "both",
        },
    },
)
"""``cpu-layouts``: the ``cpu`` preset's state agent trained on random layouts, for the state agent only
(``sac``; each env's own layout needs the camera off). Image agents: ``cpu``, distilled from such a run
with ``--teacher``."""
STATE_ONLY_PRESETS = ("cpu-layouts",)


def parse_value(text: str) -> Any:
    """A ``--set`` value: JSON (numbers, true/false, null, quoted strings, lists), else the raw string."""
    lowered = text.strip().lower()
    if lowered in ("none", "null"):
        return None
    if lowered in ("true", "false"):
        return lowered == "true"
    try:
        return json.loads(text)
    except ValueError:
        return text


def _tree_class(path: tuple[str, ...]):
    """The dataclass at ``path`` of the tree (``()`` → RunConfig), or None for a leaf."""
    hints_of = _node_types()
    cls: Any = RunConfig
    for name in path:
        cls = hints_of(cls).get(name)
        if cls is None or not dataclasses.is_dataclass(cls):
            return None
    return cls


def _node_types():
    import typing

    from cuprl.agents.config import AgentConfig
    from cuprl.envs.config import EnvConfig
    from cuprl.replay import ReplayConfig

    top = {
        "env": EnvConfig,
        "agent": AgentConfig,
        "replay": ReplayConfig,
        "schedule": Schedule,
        "teacher": TeacherConfig,
    }

    def hints(cls) -> dict[str, Any]:
        if cls is RunConfig:
            return {**{f.name: None for f in dataclasses.fields(RunConfig)}, **top}
        types = typing.get_type_hints(cls)
        return {f.name: types.get(f.name) for f in dataclasses.fields(cls)}

    return hints


def check_key(key: str) -> tuple[str, ...]:
    """The path of a dotted ``--set`` key, checked against the tree.

    Raises:
        ConfigError: an unknown key (naming the valid ones at that level) or a derived one.
    """
    path = tuple(key.split("."))
    if key in DERIVED:
        raise ConfigError(f"--set {key}: this leaf follows from {DERIVED[key]} and cannot be set")
    hints_of = _node_types()
    cls: Any = RunConfig
    for i, name in enumerate(path):
        fields = hints_of(cls)
        where = ".".join(path[:i]) or "the run"
        if name not in fields:
            close = difflib.get_close_matches(name, fields, n=1)
            hint = f" Did you mean '{'.'.join((*path[:i], close[0]))}'?" if close else ""
            valid = ", ".join(n for n in sorted(fields) if ".".join((*path[:i], n)) not in DERIVED)
            raise ConfigError(f"--set {key}: unknown key.{hint} Valid keys of {where}: {valid}")
        cls = fields[name]
        if i < len(path) - 1 and not dataclasses.is_dataclass(cls):
            raise ConfigError(f"--set {key}: {'.'.join(path[: i + 1])} is a value, not a table")
    if dataclasses.is_dataclass(cls):
        valid = ", ".join(sorted(f"{key}.{n}" for n in hints_of(cls) if f"{key}.{n}" not in DERIVED))
        raise ConfigError(f"--set {key}: a table, not a value; set one of its keys: {valid}")
    return path


def _check_tree(data: Mapping[str, Any], prefix: tuple[str, ...] = ()) -> None:
    """Every key of a (partial) tree exists and is settable; tables hold tables or values."""
    for key, value in data.items():
        path = (*prefix, str(key))
        if _tree_class(path) is None:
            check_key(".".join(path))
        elif not isinstance(value, Mapping):
            raise ConfigError(f"{'.'.join(path)}: expected a table of keys, got {value!r}")
        else:
            _check_tree(value, path)


def config_from_dict(data: Mapping[str, Any], where: str = "config") -> RunConfig:
    """A :class:`RunConfig` from a (partial) tree: ``config.json`` or a preset merged with overrides.

    Missing leaves take their defaults; derived leaves are derived. A flat format-1 ``config.json`` (cuprl
    0.1) is translated first.

    Raises:
        ConfigError: an unknown or derived key, a bad value, or a ``format`` this version cannot read.
    """
    if not isinstance(data, Mapping):
        raise ConfigError(f"{where}: expected a table of keys, got {type(data).__name__}")
    data = dict(data)
    data.pop("resumes", None)  # the run's history (rundir.record_resume), not a setting
    fmt = data.pop("format", None)
    if fmt is None and ("steps" in data or "world" in data):
        data = _from_format_1(data)
    elif fmt not in (None, CONFIG_FORMAT):
        raise ConfigError(
            f"{where}: config format {fmt!r}; this version of cuprl reads formats 1 and {CONFIG_FORMAT}"
        )
    try:
        _check_tree(data)
    except ConfigError as exc:
        raise ConfigError(f"{where}: {exc}") from None
    from cuprl.envs.config import EnvConfig

    env = from_dict(EnvConfig, _merge(ENV_DEFAULTS, data.get("env", {})), "env")
    schedule = from_dict(Schedule, data.get("schedule", {}), "schedule")
    teacher = from_dict(TeacherConfig, data.get("teacher", {}), "teacher")
    top = {k: data[k] for k in ("algo", "seed", "device") if k in data}
    algo = top.get("algo", "cuprl")
    if not isinstance(algo, str):
        raise ConfigError(f"algo={algo!r} must be an algorithm name")
    from cuprl.agents.config import ALGORITHMS

    if algo not in ALGORITHMS:  # the RunConfig raises the full message; fail before deriving
        return RunConfig(algo=algo)
    agent, replay = _derive(algo, env, data.get("agent", {}), data.get("replay", {}), schedule)
    return RunConfig(env=env, agent=agent, replay=replay, schedule=schedule, teacher=teacher, **top)


_FORMAT_1 = {
    "world": ("env", "world"),
    "max_episode_steps": ("env", "max_episode_steps"),
    "replay_capacity": ("replay", "capacity"),
    "updates_per_step": ("schedule", "update_ratio"),
}
_FORMAT_1_SCHEDULE = (
    "steps",
    "num_envs",
    "eval_every_steps",
    "eval_episodes",
    "random_steps",
    "update_after_steps",
    "log_every_steps",
    "checkpoint_every_steps",
)


def _from_format_1(flat: Mapping[str, Any]) -> dict[str, Any]:
    """The tree of a format-1 (flat TrainConfig) ``config.json``."""
    tree: dict[str, Any] = {"env": {}, "replay": {}, "schedule": {}}
    for key, value in flat.items():
        if key in ("algo", "seed", "device"):
            tree[key] = value
        elif key in _FORMAT_1:
            node, leaf = _FORMAT_1[key]
            tree[node][leaf] = value
        elif key in _FORMAT_1_SCHEDULE:
            tree["schedule"][key] = value
        elif key == "image_size":
            tree["env"]["camera"] = {"width_px": value, "height_px": value}
        elif key == "dynamics":
            tree["env"]["dynamics"] = {"model": value}
        elif key == "agent":
            tree["agent"] = {k: v for k, v in dict(value).items() if f"agent.{k}" not in DERIVED}
        else:
            raise ConfigError(f"format-1 config: unknown key {key!r}")
    return tree


def make_config(
    preset: str = "paper", overrides: Mapping[str, Any] | Sequence[str] = (), **fields: Any
) -> RunConfig:
    """A :class:`RunConfig` from a preset (with :data:`STATE_PRESETS` for the state agent), then
    ``fields``, then ``overrides``.

    Args:
        preset: a name of :data:`PRESETS`.
        overrides: ``{"dotted.key": value}`` or ``["dotted.key=value", ...]`` (``--set``).
        fields: the common ones by name: ``algo``, ``seed``, ``device``, ``world`` (``env.world``),
            ``steps`` (``schedule.steps``), ``num_envs`` (``schedule.num_envs``); ``None`` values are
            ignored.

    Raises:
        ConfigError: unknown preset, key (naming the valid keys), derived key or bad value.
    """
    if preset not in PRESETS:
        raise ConfigError(f"unknown preset {preset!r}; valid presets: {', '.join(PRESETS)}")
    data = _merge({}, PRESETS[preset])
    shortcuts = {
        "world": ("env", "world"),
        "steps": ("schedule", "steps"),
        "num_envs": ("schedule", "num_envs"),
    }
    for key, value in fields.items():
        if value is None:
            continue
        if key in ("algo", "seed", "device"):
            data[key] = value
        elif key in shortcuts:
            data = _merge(data, {shortcuts[key][0]: {shortcuts[key][1]: value}})
        else:
            raise ConfigError(
                f"make_config: unknown field {key!r}; give algo, seed, device, world, steps or num_envs"
            )
    from cuprl.agents.config import ALGORITHMS

    pairs = _pairs(overrides)
    algo = pairs.get("algo", data.get("algo", RunConfig.__dataclass_fields__["algo"].default))
    state = ALGORITHMS.get(algo, {}).get("policy_input") == "state"
    if preset in STATE_ONLY_PRESETS and algo in ALGORITHMS and not state:
        raise ConfigError(
            f"preset {preset!r} is for the state agent (--algo sac), not {algo!r}: image agents train with "
            "--preset cpu (distil a cpu-layouts run into them with --teacher RUN)"
        )
    if preset in STATE_PRESETS and state:
        data = _merge(data, STATE_PRESETS[preset])
    return config_from_dict(_set_leaves(data, pairs), f"preset {preset!r} with --set")


def _set_leaves(data: dict[str, Any], pairs: Mapping[str, Any]) -> dict[str, Any]:
    """``data`` (a plain tree) with each dotted key of ``pairs`` set, each checked by :func:`check_key`."""
    for key, value in pairs.items():
        node: Any = value
        for name in reversed(check_key(key)):
            node = {name: node}
        data = _merge(data, node)
    return data


def _pairs(overrides: Mapping[str, Any] | Sequence[str]) -> dict[str, Any]:
    if isinstance(overrides, Mapping):
        return dict(overrides)
    pairs = {}
    for item in overrides:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"--set {item!r}: expected key=value (e.g. agent.hidden_dim=128)")
        pairs[key.strip()] = parse_value(value)
    return pairs


def config_dict(cfg: RunConfig) -> dict[str, Any]:
    """The JSON form of ``cfg`` (``config.json``, the checkpoint's ``config``): the whole tree without the
    derived leaves, so each fact appears once."""

    def strip(node: Any, prefix: str) -> Any:
        if not isinstance(node, dict):
            return list(node) if isinstance(node, tuple) else node
        out = {}
        for key, value in node.items():
            dotted = f"{prefix}.{key}" if prefix else key
            if dotted not in DERIVED:
                out[key] = strip(value, dotted)
        return out

    tree = strip(dataclasses.asdict(cfg), "")
    return {"format": CONFIG_FORMAT, **tree}


def differences(a: RunConfig, b: RunConfig) -> list[str]:
    """The dotted leaves in which two runs' settings differ, ``schedule.steps`` (and what derives from it)
    aside: a resumed run may train longer."""

    def leaves(node: Any, prefix: str) -> dict[str, Any]:
        if not isinstance(node, dict):
            return {prefix: node}
        out: dict[str, Any] = {}
        for key, value in node.items():
            out.update(leaves(value, f"{prefix}.{key}" if prefix else key))
        return out

    mine = leaves(config_dict(with_steps(a, b.schedule.steps)), "")
    theirs = leaves(config_dict(b), "")
    return sorted(k for k in mine.keys() | theirs.keys() if mine.get(k) != theirs.get(k))


RESUME_SETTABLE = (
    "schedule.lr_decay_from",
    "schedule.lr_final_scale",
    "schedule.eval_every_steps",
    "schedule.log_every_steps",
    "schedule.checkpoint_every_steps",
)
"""Dotted keys a resume may change (``cuprl train --resume DIR --set KEY=VALUE``): when the run learns
from here on, evaluates, logs and saves, never what it stores or its networks."""


def with_changes(cfg: RunConfig, overrides: Mapping[str, Any] | Sequence[str]) -> tuple[RunConfig, dict]:
    """``cfg`` with the :data:`RESUME_SETTABLE` leaves in ``overrides`` set; also the changes as a dict.

    Raises:
        ConfigError: a key outside :data:`RESUME_SETTABLE`, or a bad value.
    """
    pairs = _pairs(overrides)
    refused = sorted(set(pairs) - set(RESUME_SETTABLE))
    if refused:
        raise ConfigError(
            f"--resume continues a run with its own config.json; --set {', '.join(refused)} would change "
            f"the experiment. A resume may set only {', '.join(RESUME_SETTABLE)}"
        )
    return config_from_dict(_set_leaves(config_dict(cfg), pairs), "--resume with --set"), pairs


def with_steps(cfg: RunConfig, steps: int) -> RunConfig:
    """``cfg`` with a new ``schedule.steps`` (and what derives from it)."""
    data = config_dict(cfg)
    data["schedule"]["steps"] = steps
    return config_from_dict(data)
