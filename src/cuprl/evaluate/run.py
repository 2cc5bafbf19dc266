"""Evaluating a trained run (SPEC §9): :func:`evaluate_run`, its defaults and the env it evaluates in.

The generalization test of the paper: a run trained on ``pool4`` is tested on ``pool4-test``, ``maze`` on
``maze-test`` (any world ``W`` with a shipped ``W-test``), in ``air-water`` then ``water-air``, 1000
deterministic episodes each. What varies between episodes, all seeded by the episode's seed:

- the start jitter, ±0.1 m in x, y, z and ±5° in yaw (``TaskConfig.start_jitter_m`` /
  ``start_jitter_yaw_rad``);
- with the run's dynamics ``hydrone``: the wind (σ 0.3, 0.3, 0.05 m/s, 5 s correlation) and water
  current (σ 0.05, 0.05, 0.01 m/s, 10 s), Ornstein-Uhlenbeck processes started from their stationary
  distribution (``HydroneParams``). With ``kinematic`` (the training default) there are no disturbances:
  the start jitter is all that differs, and episodes that start alike end alike;
- with ``randomize`` (issue 15 §4): the episode's look, SPEC §5.3 at its default ranges (the water drawn
  from the presets and jittered, the sun, the ambient light, each material's tint and texture scale).

``water`` evaluates under one water preset (:data:`cuprl.sim.water.WATER_PRESETS`) instead of the run's
``env.camera.water``. Both change only the RGB image: a policy that reads no RGB (``sac``, or the depth
policies without stereo depth) takes neither; one without a camera (``sac``) takes no ``camera_noise``.

The env is the run's (image size, dynamics, frame stack). It renders only what the policy reads: an RGB
policy (``cuprl``, ``curl``) runs with depth rendering off (``depth=False``, no ``depth`` in the
observation), which proves it acts from RGB and pose alone; a state policy (``sac``) runs with the camera
off and the range sensor on; depth policies get RGB and depth.
"""

from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from cuprl.errors import CheckpointError, ConfigError
from cuprl.evaluate.episodes import (
    EpisodeResults,
    check_count,
    check_scenario,
    evaluate,
)
from cuprl.evaluate.outputs import SUMMARY_FILE, VIDEO_DIR, summary_text, write_results
from cuprl.evaluate.protocol import DEFAULT_BATCH, DEFAULT_EPISODES
from cuprl.sim.randomization import RandomizationConfig
from cuprl.sim.world import SCENARIOS
from cuprl.train.rundir import EVAL_DIR


@dataclass
class RunEvaluation:
    """One scenario of :func:`evaluate_run`: the summary written, where, the per-episode results, videos."""

    summary: dict[str, Any]
    out_dir: Path
    results: EpisodeResults
    videos: list[Path] = field(default_factory=list)


def default_world(train_world: str) -> str:
    """The test world of a training world: ``W-test`` when it is shipped (SPEC §9), else ``W`` itself."""
    from cuprl.sim.world import list_worlds

    shipped = list_worlds()
    return f"{train_world}-test" if f"{train_world}-test" in shipped else train_world


def env_options(
    cfg,
    video: bool = False,
    compile: bool = False,
    jitter_m: float | None = None,
    jitter_yaw_deg: float | None = None,
    camera_noise: bool = False,
    randomize: bool | None = None,
    water: str | None = None,
) -> dict[str, Any]:
    """The evaluation env's arguments for a run's :class:`~cuprl.train.RunConfig` (module docstring).

    Args:
        video: a video is recorded, so the camera must be on even for a state policy.
        compile: render under ``torch.compile`` (faster for long evaluations; tens of seconds to build).
        jitter_m, jitter_yaw_deg: the scenario start jitter, ± m in x, y, z and ± deg in yaw (None: the
            run's, SPEC §9: 0.1 m, 5°); larger values make episodes differ more.
        camera_noise: per-step camera noise (RGB Gaussian, depth noise growing with range; SPEC §5.3).
        randomize: True: per-episode appearance randomization (SPEC §5.3) at
            :class:`RandomizationConfig`'s default ranges, whatever the run's; False: the fixed looks of the
            world and water, also for a run trained with randomization; None: the run's own. The camera
            noise stays as the run and ``camera_noise`` set it.
        water: a water preset name (:data:`cuprl.sim.water.WATER_PRESETS`) replacing the run's
            ``env.camera.water``; None keeps the run's.

    Raises:
        ConfigError: ``camera_noise`` for a policy that reads no camera; ``randomize`` or ``water`` for one
            that reads no RGB either (state, or rendered depth alone: the look shades RGB only); ``water``
            when the randomization draws each episode's water (``randomize``, or the run's own); an unknown
            ``water`` preset.
    """
    options = cfg.env_kwargs(evaluation=True)  # RGB policies: no depth; state: ranges, no camera
    env = options["config"]
    task = env.task
    if jitter_m is not None:
        task = dataclasses.replace(task, start_jitter_m=float(jitter_m))
    if jitter_yaw_deg is not None:
        task = dataclasses.replace(task, start_jitter_yaw_rad=math.radians(float(jitter_yaw_deg)))
    randomization = env.randomization
    if camera_noise:
        if not env.camera_enabled:
            raise ConfigError(
                f"--camera-noise: the {cfg.algo} policy reads no camera, so there is no camera noise to add"
            )
        randomization = dataclasses.replace(randomization, camera_noise=True)
    blind = _blind_to_looks(env)
    if randomize:
        if blind:
            raise ConfigError(
                f"--randomize: the {cfg.algo} policy reads {blind}, so no look it sees would vary"
            )
        randomization = RandomizationConfig(
            enabled=True,
            camera_noise=randomization.camera_noise,
            rgb_noise_std=randomization.rgb_noise_std,
            depth_noise_m_per_m2=randomization.depth_noise_m_per_m2,
        )
    elif randomize is False:  # the world's fixed looks; the camera noise is a knob of its own
        randomization = dataclasses.replace(randomization, enabled=False)
    camera = env.camera
    if water is not None:
        if blind:
            raise ConfigError(f"--water {water}: the {cfg.algo} policy reads {blind}, which no water changes")
        if randomization.enabled and randomization.waters:
            why, fix = (
                ("--randomize", "give --water or --randomize, not both")
                if randomize
                else ("the run's randomization (randomization.enabled)", "leave --water out")
            )
            raise ConfigError(
                f"--water {water}: {why} draws every episode's water from {', '.join(randomization.waters)}; "
                + fix
            )
        camera = dataclasses.replace(camera, water=water)  # CameraConfig checks the preset name
    options["config"] = dataclasses.replace(env, task=task, randomization=randomization, camera=camera)
    if video:
        options["camera"] = True
        options["rgb"] = True
    return {**options, "compile": compile}


def _blind_to_looks(env) -> str | None:
    """What a policy reads when the water and lighting shade none of it (SPEC §5.3 changes RGB only; stereo
    depth is matched from RGB), else None."""
    if not env.camera_enabled:
        return "no camera"
    if not env.camera.render_rgb and env.depth_source != "stereo":
        return "rendered depth alone"
    return None


def evaluate_run(
    run_dir: str | os.PathLike,
    world: str | None = None,
    scenario: str | None = None,
    episodes: int = DEFAULT_EPISODES,
    out: str | os.PathLike | None = None,
    device: str = "auto",
    seed: int = 0,
    video: int = 0,
    video_format: str = "gif",
    batch_size: int = DEFAULT_BATCH,
    max_steps: int | None = None,
    compile: bool = False,
    log=None,
    checkpoint: str = "last",
    jitter_m: float | None = None,
    jitter_yaw_deg: float | None = None,
    camera_noise: bool = False,
    randomize: bool | None = None,
    water: str | None = None,
) -> list[RunEvaluation]:
    """Evaluate a ``cuprl train`` run's checkpoint and write one evaluation directory per scenario.

    Args:
        run_dir: the run directory (``config.json`` + ``checkpoint.pt``).
        world: world name or file (default :func:`default_world` of the run's world).
        scenario: ``air-water`` or ``water-air``; None: both, one after the other.
        episodes: per scenario. seed: episode i uses reset seed ``seed + i``.
        out: the evaluation directory (one scenario only); default ``RUN/eval/<world>_<scenario>/``.
        device: ``auto``, ``cpu`` or ``cuda``, for env and agent.
        video: save the first ``video`` episodes to ``<out>/videos/`` as ``video_format`` (gif or mp4).
        batch_size: env rows stepping together. max_steps: timeout (default the run's max_episode_steps).
        compile: render under ``torch.compile`` (see :func:`env_options`).
        log: ``log(text)`` for progress and summary lines (e.g. ``print``); None is silent.
        checkpoint: ``last`` (``checkpoint.pt``) or ``best`` (``best.pt``, the best evaluation in training).
        jitter_m, jitter_yaw_deg, camera_noise, randomize, water: see :func:`env_options`. The summary
            records ``randomize`` (the look drawn per episode, by ``randomize`` or the run's own
            randomization) and ``water`` (the preset rendered; None when each episode draws its own).

    Returns:
        One :class:`RunEvaluation` per scenario, in order.

    Raises:
        CheckpointError: no run or no checkpoint at ``run_dir``.
        ConfigError: a bad scenario or count, a world without the scenario, ``out`` with both scenarios,
            MP4 without imageio, a camera option the policy cannot take (:func:`env_options`).
    """
    from cuprl.envs.huauv_nav import resolve_device
    from cuprl.evaluate.video import check_video_format, write_videos
    from cuprl.sim.world import load_world
    from cuprl.train import load_agent

    run = Path(run_dir)
    if not run.is_dir():
        raise CheckpointError(
            f"--run {run}: no such directory; pass a run directory written by `cuprl train`"
        )
    scenarios = SCENARIOS if scenario is None else (scenario,)
    if scenario is not None and scenario not in SCENARIOS:
        raise ConfigError(f"scenario={scenario!r} is not a scenario; choose one of {', '.join(SCENARIOS)}")
    if out is not None and len(scenarios) > 1:
        raise ConfigError(
            f"--out {out} names one scenario's directory; add --scenario air-water|water-air, or leave --out "
            "out to write RUN/eval/<world>_<scenario>/ for both"
        )
    check_count("episodes", episodes)
    if not isinstance(video, int) or not 0 <= video <= episodes:
        raise ConfigError(f"--video {video!r} must be an integer in [0, --episodes {episodes}]")
    if video:
        check_video_format(video_format)
    dev = resolve_device(device)
    cfg, agent, step = load_agent(run, dev, which=checkpoint)
    world = world if world is not None else default_world(cfg.world)
    loaded = load_world(world)
    for name in scenarios:  # fail before the first scenario runs, not between them
        check_scenario(loaded, name)
    max_steps = cfg.max_episode_steps if max_steps is None else max_steps
    options = env_options(cfg, video > 0, compile, jitter_m, jitter_yaw_deg, camera_noise, randomize, water)
    task, looks = options["config"].task, options["config"].randomization

    def policy(obs) -> torch.Tensor:
        return agent.act(obs, deterministic=True)

    done = []
    for name in scenarios:
        target = Path(out) if out is not None else run / EVAL_DIR / f"{loaded.name}_{name}"
        if log is not None:
            log(f"evaluating {cfg.algo} (step {step}) on {loaded.name} {name}: {episodes} episodes ...")
        results = evaluate(
            policy,
            world,
            name,
            episodes,
            seed,
            max_steps=max_steps,
            batch_size=batch_size,
            device=dev,
            env_options=options,
            record=video,
        )
        videos = write_videos(results, target / VIDEO_DIR, video_format, world=world) if video else []
        summary = write_results(
            results,
            target,
            run=str(run),
            algo=cfg.algo,
            train_world=cfg.world,
            checkpoint_step=step,
            checkpoint=checkpoint,
            start_jitter_m=task.start_jitter_m,
            start_jitter_yaw_deg=round(math.degrees(task.start_jitter_yaw_rad), 6),
            camera_noise=camera_noise,
            randomize=looks.enabled,
            water=None if looks.enabled and looks.waters else options["config"].camera.water,
            dynamics=cfg.dynamics,
            disturbances="wind and current (hydrone)" if cfg.dynamics == "hydrone" else "none (kinematic)",
            image_size=cfg.image_size,
            policy_input=cfg.agent.policy_input,
            batch_size=min(batch_size, episodes),
            compile=compile,
            videos=[str(p.relative_to(target)) for p in videos],
        )
        if log is not None:
            log(summary_text(summary))
            log(f"wrote {target / SUMMARY_FILE}, episodes.csv, trajectories.npz")
            for path in videos:
                log(f"video: {path}")
        done.append(RunEvaluation(summary, target, results, videos))
    return done
