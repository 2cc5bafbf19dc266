"""Training (SPEC §9): the act → step → store → update → evaluate → checkpoint loop, its logs and resume.

A run directory holds::

    config.json      the TrainConfig, written at start (the run's identity; ``--resume`` reads it)
    metrics.csv      one row per log interval: step, time_s, steps_per_s, then every metric key
    checkpoint.pt    written atomically (temp file + ``os.replace``) every ``checkpoint_every_steps``
                     and at the end of the run
    tb/              TensorBoard events, when ``torch.utils.tensorboard`` (package ``tensorboard``) imports

Counting: a *step* is one environment transition. With ``num_envs = K`` every vector step adds K steps
and does ``updates_per_step * K`` agent updates (paper: one update per env step), so ``steps``,
``eval_every_steps``, ``log_every_steps`` and ``checkpoint_every_steps`` must be multiples of K.

Evaluation: ``eval_episodes`` episodes run in parallel on a separate vector env of as many envs (same
world, training episodes: random start and goal, the goal respawns on arrival), deterministic policy,
fixed seed ``seed + EVAL_SEED_OFFSET`` every time, so successive evaluations see the same starts. An
episode lasts until collision or ``max_episode_steps``. Logged: ``eval/return`` (mean undiscounted
return), ``eval/success`` (fraction of episodes with at least one arrival, d < 0.4 m), ``eval/arrivals``
(mean arrivals per episode), ``eval/collision`` (fraction ended by a collision), ``eval/length``.

Resume: the checkpoint keeps the agent (networks, optimizers, generator), the step and update counts,
the torch / numpy / python RNG states, the random-action generator, the env reset seed and the number
of CSV rows written. It does **not** keep the replay buffer or the envs' physical state: on resume the
training env is reset with a new seed derived from the step, and the buffer is refilled with
``update_after_steps`` uniform random-action transitions that are **not** counted as training steps
(no updates, logs or step-count increments happen during the refill). CSV rows written after the
checkpoint are dropped, so a resumed run's ``metrics.csv`` has each logged step exactly once. A resumed
run therefore does not reproduce the uninterrupted one bit for bit.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import os
import random
import sys
import time
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from cuprl.config import check_choice, from_dict
from cuprl.errors import CheckpointError, ConfigError, CuprlError

CONFIG_FILE, METRICS_FILE, CHECKPOINT_FILE = "config.json", "metrics.csv", "checkpoint.pt"
CHECKPOINT_FORMAT = 1
EVAL_SEED_OFFSET = 100_000
"""Eval env seed = ``seed + EVAL_SEED_OFFSET`` (its envs get consecutive seeds from there)."""
RESUME_SEED_STRIDE = 7_919
"""A resumed training env is reset with seed ``seed + RESUME_SEED_STRIDE * (1 + step)``."""
BASE_COLUMNS = ("step", "time_s", "steps_per_s")
KNOWN_METRICS = (
    "train/episode_return",
    "train/episode_length",
    "train/episodes",
    "train/critic_loss",
    "train/q_mean",
    "train/target_q_mean",
    "train/td_abs_mean",
    "train/alpha",
    "train/contrastive_loss",
    "train/contrastive_acc",
    "train/actor_loss",
    "train/alpha_loss",
    "train/entropy",
    "eval/return",
    "eval/success",
    "eval/arrivals",
    "eval/collision",
    "eval/length",
)
"""CSV columns written up front after ``BASE_COLUMNS``; a new key later extends the header."""

Logger = Callable[[int, dict[str, float]], None]


class TrainingDivergedError(CuprlError, FloatingPointError):
    """A loss became NaN or infinite; the run stopped and its last checkpoint was kept."""


@dataclass(frozen=True)
class TrainConfig:
    """One training run's settings. Build with :func:`make_config` (presets + ``--set`` overrides).

    Attributes:
        algo: a registered algorithm (``cuprl.agents.ALGORITHMS``).
        world: shipped world name or world file.
        steps: env steps (transitions) to train for *(paper: ~800 000 pool4, ~1 000 000 maze)*.
        seed: seeds env, agent, replay and random actions.
        num_envs: K parallel training envs *(ours: 1, as the paper)*.
        device: ``auto`` (CUDA when available), ``cpu`` or ``cuda``.
        eval_every_steps: env steps between evaluations *(paper: 1000)*.
        eval_episodes: deterministic episodes per evaluation *(paper: 10)*.
        random_steps: first env steps with uniform random actions *(ref code: 200)*.
        update_after_steps: env steps before the first update *(ref code: 400)*.
        updates_per_step: agent updates per env step *(paper: 1)*.
        log_every_steps: env steps between CSV / TensorBoard rows *(ours: 250)*.
        checkpoint_every_steps: env steps between checkpoints *(ours: 10 000)*; one is also
            written at the end.
        image_size: camera side in px *(paper: 100)*.
        dynamics: ``kinematic`` *(SPEC default for training)* or ``hydrone``.
        max_episode_steps: truncation limit of training and eval episodes *(paper: 1000)*.
        replay_capacity: replay transitions *(ref code: 100 000)*.
        agent: overrides of the algorithm's :class:`~cuprl.agents.AgentConfig` (e.g. ``hidden_dim``);
            ``image_size`` follows the field above and a crop defaults to 84 % of it (CURL: 84 of 100).
    """

    algo: str = "cuprl"
    world: str = "pool4"
    steps: int = 800_000
    seed: int = 0
    num_envs: int = 1
    device: str = "auto"
    eval_every_steps: int = 1000
    eval_episodes: int = 10
    random_steps: int = 200
    update_after_steps: int = 400
    updates_per_step: int = 1
    log_every_steps: int = 250
    checkpoint_every_steps: int = 10_000
    image_size: int = 100
    dynamics: str = "kinematic"
    max_episode_steps: int = 1000
    replay_capacity: int = 100_000
    agent: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        from cuprl.agents.config import ALGORITHMS

        if self.algo not in ALGORITHMS:
            raise ConfigError(f"unknown algorithm {self.algo!r}; valid algorithms: {', '.join(ALGORITHMS)}")
        check_choice("TrainConfig.device", self.device, ("auto", "cpu", "cuda"))
        check_choice("TrainConfig.dynamics", self.dynamics, ("kinematic", "hydrone"))
        if not isinstance(self.world, str) or not self.world:
            raise ConfigError(f"TrainConfig.world={self.world!r} must be a world name or file")
        if not isinstance(self.seed, int) or isinstance(self.seed, bool):
            raise ConfigError(f"TrainConfig.seed={self.seed!r} must be an integer")
        positive = ("steps", "num_envs", "eval_every_steps", "eval_episodes", "updates_per_step")
        positive += ("log_every_steps", "checkpoint_every_steps", "image_size", "max_episode_steps")
        positive += ("replay_capacity",)
        for name in (*positive, "random_steps", "update_after_steps"):
            value = getattr(self, name)
            low = 1 if name in positive else 0
            if not isinstance(value, int) or isinstance(value, bool) or value < low:
                raise ConfigError(f"TrainConfig.{name}={value!r} must be an integer >= {low}")
        for name in ("steps", "eval_every_steps", "log_every_steps", "checkpoint_every_steps"):
            if getattr(self, name) % self.num_envs:
                raise ConfigError(
                    f"TrainConfig.{name}={getattr(self, name)} must be a multiple of "
                    f"num_envs={self.num_envs} (each vector step adds num_envs env steps)"
                )
        if not isinstance(self.agent, Mapping):
            raise ConfigError(
                f"TrainConfig.agent must be a table of AgentConfig overrides, got {self.agent!r}"
            )
        self.agent_config()  # validates the overrides (unknown keys, conflicts) now

    def agent_config(self):
        """The run's :class:`~cuprl.agents.AgentConfig`: the algorithm's, with ``agent`` overrides.

        Raises:
            ConfigError: unknown key, conflict with the algorithm, or ``agent.image_size`` differing from
                ``image_size``.
        """
        from cuprl.agents.config import ALGORITHMS, algorithm_config

        over = dict(self.agent)
        if over.get("image_size", self.image_size) != self.image_size:
            raise ConfigError(
                f"agent.image_size={over['image_size']} conflicts with image_size={self.image_size}; set "
                "image_size only (the agent follows the env)"
            )
        over["image_size"] = self.image_size
        crop = ALGORITHMS[self.algo]["crop_size"]
        if crop is not None and "crop_size" not in over:
            over["crop_size"] = max(1, round(crop * self.image_size / 100))  # CURL: 84 of 100
        if self.algo == "sac" and over.setdefault("range_beams", 0) != 0:
            raise ConfigError(
                "algo='sac' with agent.range_beams > 0 needs a range-sensor vector the env does not "
                "provide; use agent.range_beams=0 (pose-only state)"
            )
        return algorithm_config(self.algo, **over)


PRESETS: dict[str, dict[str, Any]] = {
    "paper": {},
    "tiny": {
        "image_size": 32,
        "replay_capacity": 5000,
        "eval_every_steps": 250,
        "eval_episodes": 4,
        "log_every_steps": 25,
        "checkpoint_every_steps": 250,
        "max_episode_steps": 200,
        "random_steps": 50,
        "update_after_steps": 100,
        "agent": {"hidden_dim": 64, "batch_size": 32},
    },
}
"""``paper``: the SPEC defaults (kinematic dynamics, 100 px). ``tiny``: small images and networks for CPU
demos and tests."""


def parse_value(text: str) -> Any:
    """A ``--set`` value: JSON (numbers, true/false, null, quoted strings), else the raw string."""
    lowered = text.strip().lower()
    if lowered in ("none", "null"):
        return None
    if lowered in ("true", "false"):
        return lowered == "true"
    try:
        return json.loads(text)
    except ValueError:
        return text


def make_config(
    preset: str = "paper", overrides: Mapping[str, Any] | Sequence[str] = (), **fields: Any
) -> TrainConfig:
    """A :class:`TrainConfig` from a preset, then ``fields``, then ``overrides``.

    Args:
        preset: a name of :data:`PRESETS`.
        overrides: ``{"dotted.key": value}`` or ``["key=value", ...]`` (``--set``); ``agent.X`` sets an
            AgentConfig field.
        fields: TrainConfig fields (e.g. ``algo``, ``steps``); ``None`` values are ignored.

    Raises:
        ConfigError: unknown preset, key (naming the valid keys) or bad value.
    """
    if preset not in PRESETS:
        raise ConfigError(f"unknown preset {preset!r}; valid presets: {', '.join(PRESETS)}")
    data: dict[str, Any] = {k: (dict(v) if isinstance(v, dict) else v) for k, v in PRESETS[preset].items()}
    data.update({k: v for k, v in fields.items() if v is not None})
    if not isinstance(overrides, Mapping):
        pairs = {}
        for item in overrides:
            key, sep, value = item.partition("=")
            if not sep or not key.strip():
                raise ConfigError(f"--set {item!r}: expected key=value (e.g. agent.hidden_dim=128)")
            pairs[key.strip()] = parse_value(value)
        overrides = pairs
    valid = sorted(f.name for f in dataclasses.fields(TrainConfig))
    for key, value in overrides.items():
        head, _, rest = key.partition(".")
        if head not in valid or (head == "agent") != bool(rest) or "." in rest:
            raise ConfigError(
                f"--set {key}: unknown key; valid keys: {', '.join(k for k in valid if k != 'agent')}, "
                "and agent.<AgentConfig field> (e.g. agent.hidden_dim)"
            )
        if head == "agent":
            data.setdefault("agent", {})[rest] = value
        else:
            data[head] = value
    return from_dict(TrainConfig, data, "TrainConfig")


# ---------------------------------------------------------------------- the loop
def train(
    cfg: TrainConfig | None,
    out_dir: str | os.PathLike,
    resume: bool = False,
    logger: Logger | None = None,
    progress: bool = True,
    steps: int | None = None,
) -> dict[str, Any]:
    """Train ``cfg.algo`` and write the run directory (see the module docstring).

    Args:
        cfg: the settings; with ``resume``, None reads the run's ``config.json`` (a given cfg must match
            it except for ``steps``).
        out_dir: the run directory (created).
        resume: continue the run in ``out_dir`` from its checkpoint.
        logger: called as ``logger(step, metrics)`` for every log row, after the CSV write.
        progress: draw a progress bar on stderr.
        steps: with ``resume``, a new total step count (>= the checkpoint's).

    Returns:
        ``{"step", "updates", "time_s", "out_dir", "metrics"}``: metrics is the last value of every
        logged key (``eval/*`` from the last evaluation).

    Raises:
        ConfigError: ``out_dir`` already holds a run and ``resume`` is False, or a bad setting.
        CheckpointError: ``resume`` without a readable checkpoint in ``out_dir``.
        TrainingDivergedError: a non-finite loss; the last checkpoint is kept.
    """
    out = Path(out_dir)
    cfg, state = _open_run(cfg, out, resume, steps)
    run = _Run(cfg, out, state, logger, progress)
    try:
        run.loop()
    finally:
        run.close()
    return run.summary()


class _Run:
    """The state of one training run; :meth:`loop` is the loop."""

    def __init__(self, cfg: TrainConfig, out: Path, state: dict | None, logger: Logger | None, bar: bool):
        import gymnasium

        import cuprl  # noqa: F401  (registers cuprl/HUAUVNav-v0)
        from cuprl.agents import Agent
        from cuprl.envs.huauv_nav import resolve_device
        from cuprl.replay import ReplayBuffer, ReplayConfig

        self.cfg, self.out, self.logger = cfg, out, logger
        self.device = resolve_device(cfg.device)
        self.agent_cfg = cfg.agent_config()
        k = cfg.num_envs

        def make_env(n: int):
            return gymnasium.make_vec(
                "cuprl/HUAUVNav-v0",
                num_envs=n,
                vectorization_mode="vector_entry_point",
                world=cfg.world,
                image_size=cfg.image_size,
                dynamics=cfg.dynamics,
                max_episode_steps=cfg.max_episode_steps,
                frame_stack=self.agent_cfg.frame_stack,
                device=self.device,
            )

        self.env, self.eval_env = make_env(k), make_env(cfg.eval_episodes)
        pose_dim = self.env.single_observation_space["pose"].shape[0]
        action_dim = self.env.single_action_space.shape[0]
        self.agent = Agent(self.agent_cfg, pose_dim, action_dim, self.device, seed=cfg.seed)
        a = self.agent_cfg
        images = a.policy_input != "state"
        replay_cfg = ReplayConfig(
            capacity=cfg.replay_capacity,
            prioritized=a.prioritized,
            # β reaches 1 at the run's last update (ours; the ref code anneals over 100 000 samples)
            beta_steps=max(1, (cfg.steps - cfg.update_after_steps) * cfg.updates_per_step),
            frame_stack=a.frame_stack,
            store_rgb=images and (a.policy_input == "rgb" or "rgb" in a.contrastive),
            store_depth=images and (a.policy_input == "depth" or "depth" in a.contrastive),
        )
        self.replay = ReplayBuffer.for_env(replay_cfg, self.env, seed=cfg.seed)
        self.action_gen = torch.Generator(device=self.device)
        self.action_gen.manual_seed(cfg.seed + 2)
        self.step, self.updates, self.csv_rows, self.elapsed_s = 0, 0, 0, 0.0
        self.env_seed = cfg.seed
        if state is None:
            random.seed(cfg.seed)
            np.random.seed(cfg.seed % 2**32)  # noqa: NPY002  (the global state users' code may use)
            torch.manual_seed(cfg.seed)
        else:
            self._restore(state)
        self.csv = _CsvLog(out / METRICS_FILE, self.csv_rows)
        self.tb = _tensorboard(out / "tb", purge_step=self.step if state is not None else None)
        self.bar = _Progress(cfg.steps, self.step) if bar else None
        self.pending: dict[str, list[float]] = {}
        self.last: dict[str, float] = {}
        self.ep_return = torch.zeros(k, device=self.device)
        self.ep_length = torch.zeros(k, dtype=torch.int64, device=self.device)
        self.reset_rows = torch.zeros(k, dtype=torch.bool, device=self.device)
        self.t_row, self.step_row = time.perf_counter(), self.step
        self.t_start, self.elapsed_at_start = time.perf_counter(), self.elapsed_s

    # ------------------------------------------------------------------ the loop
    def loop(self) -> None:
        """act → step → store → update → maybe evaluate → maybe log → maybe checkpoint."""
        cfg, k = self.cfg, self.cfg.num_envs
        obs = self._start()
        while self.step < cfg.steps:
            action = self._act(obs)
            obs, reward, terminated, truncated, _ = self.env.step_tensor(action)
            self.replay.add(obs, action, reward, terminated, truncated)
            self._track_episodes(reward, terminated, truncated)
            self.step += k
            if self.step > cfg.update_after_steps:
                self._update(cfg.updates_per_step * k)
            evaluate = _crossed(self.step, k, cfg.eval_every_steps)
            if evaluate:
                self._record(self._evaluate())
            if evaluate or _crossed(self.step, k, cfg.log_every_steps) or self.step >= cfg.steps:
                self._log_row()
            if _crossed(self.step, k, cfg.checkpoint_every_steps) or self.step >= cfg.steps:
                self._checkpoint()
            if self.bar is not None:
                self.bar.update(self.step, self.last)

    def _start(self):
        """Reset the training env and store the reset; on resume, refill the replay (not counted)."""
        obs, _ = self.env.reset_tensor(seed=self.env_seed)
        self.replay.add(obs)
        if self.step == 0:
            return obs
        for _ in range(math.ceil(self.cfg.update_after_steps / self.cfg.num_envs)):
            action = self._random_action()
            obs, reward, terminated, truncated, _ = self.env.step_tensor(action)
            self.replay.add(obs, action, reward, terminated, truncated)
        return obs

    def _act(self, obs) -> torch.Tensor:
        if self.step < self.cfg.random_steps:
            return self._random_action()
        return self.agent.act(obs, deterministic=False)

    def _random_action(self) -> torch.Tensor:
        shape = (self.cfg.num_envs, self.env.single_action_space.shape[0])
        u = torch.rand(shape, generator=self.action_gen, device=self.device)
        return u * 2 - 1  # uniform on [-1, 1]^A

    def _update(self, n: int) -> None:
        for _ in range(n):
            batch = self.replay.sample(self.agent_cfg.batch_size)
            metrics = self.agent.update(batch, self.updates, buffer=self.replay)
            self.updates += 1
            bad = {key: v for key, v in metrics.items() if not math.isfinite(v)}
            if bad:
                self._log_row()
                raise TrainingDivergedError(
                    f"non-finite loss at step {self.step} (update {self.updates}): {bad}; the run stopped "
                    f"and kept its last checkpoint in {self.out / CHECKPOINT_FILE} (lower the learning "
                    "rates via --set agent.critic_lr=..., or check the rewards)"
                )
            self._record(metrics)

    def _track_episodes(self, reward, terminated, truncated) -> None:
        # Rows that ended last step were reset by this one (NEXT_STEP autoreset): not a transition.
        live = ~self.reset_rows
        self.ep_return += torch.where(live, reward.to(self.ep_return.dtype), 0.0)
        self.ep_length += live.long()
        done = terminated | truncated
        self.reset_rows = done
        if bool(done.any()):
            for value in self.ep_return[done].tolist():
                self.pending.setdefault("train/episode_return", []).append(value)
            for value in self.ep_length[done].tolist():
                self.pending.setdefault("train/episode_length", []).append(float(value))
            self.ep_return[done], self.ep_length[done] = 0.0, 0

    @torch.no_grad()
    def _evaluate(self) -> dict[str, float]:
        """``eval_episodes`` deterministic episodes in parallel, one per eval env (module docstring)."""
        env, n = self.eval_env, self.cfg.eval_episodes
        obs, _ = env.reset_tensor(seed=self.cfg.seed + EVAL_SEED_OFFSET)
        ret = torch.zeros(n, dtype=torch.float64)
        arrivals, length = torch.zeros(n), torch.zeros(n)
        collided, running = torch.zeros(n, dtype=torch.bool), torch.ones(n, dtype=torch.bool)
        while bool(running.any()):
            obs, reward, terminated, truncated, info = env.step_tensor(
                self.agent.act(obs, deterministic=True)
            )
            event = torch.as_tensor(np.asarray(info["event"] == "arrived"))
            ret += torch.where(running, reward.cpu().double(), 0.0)
            arrivals += (running & event).float()
            length += running.float()
            collided |= running & torch.as_tensor(np.asarray(info["event"] == "collided"))
            running &= ~(terminated | truncated).cpu()
        return {
            "eval/return": float(ret.mean()),
            "eval/success": float((arrivals > 0).float().mean()),
            "eval/arrivals": float(arrivals.mean()),
            "eval/collision": float(collided.float().mean()),
            "eval/length": float(length.mean()),
        }

    # ------------------------------------------------------------------ logs and checkpoints
    def _record(self, metrics: Mapping[str, float]) -> None:
        for key, value in metrics.items():
            self.pending.setdefault(key, []).append(float(value))

    def _log_row(self) -> None:
        now = time.perf_counter()
        row = {key: float(np.mean(v)) for key, v in self.pending.items() if v}
        if "train/episode_return" in self.pending:
            row["train/episodes"] = float(len(self.pending["train/episode_return"]))
        self.pending = {}
        self.elapsed_s = self.elapsed_at_start + (now - self.t_start)
        speed = (self.step - self.step_row) / max(now - self.t_row, 1e-9)
        self.t_row, self.step_row = now, self.step
        self.csv.write({"step": self.step, "time_s": round(self.elapsed_s, 3), "steps_per_s": speed, **row})
        self.csv_rows = self.csv.rows
        if self.tb is not None:
            for key, value in {"perf/steps_per_s": speed, **row}.items():
                self.tb.add_scalar(key, value, self.step)
        self.last.update(row)
        if self.logger is not None:
            self.logger(self.step, {"steps_per_s": speed, **row})

    def _checkpoint(self) -> None:
        state = {
            "format": CHECKPOINT_FORMAT,
            "config": _config_dict(self.cfg),
            "step": self.step,
            "updates": self.updates,
            "csv_rows": self.csv_rows,
            "elapsed_s": self.elapsed_s,
            "agent": self.agent.state_dict(),
            "rng": {
                "torch": torch.get_rng_state(),
                "cuda": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else None,
                "numpy": np.random.get_state(),  # noqa: NPY002
                "python": random.getstate(),
                "actions": self.action_gen.get_state(),
                "replay": self.replay.generator.get_state(),
            },
            "env_seed": self.env_seed,
            "last_metrics": self.last,
        }
        path = self.out / CHECKPOINT_FILE
        tmp = path.with_name(f".{CHECKPOINT_FILE}.tmp")
        torch.save(state, tmp)
        os.replace(tmp, path)

    def _restore(self, state: dict) -> None:
        self.agent.load_state_dict(state["agent"])
        self.step, self.updates = int(state["step"]), int(state["updates"])
        self.csv_rows, self.elapsed_s = int(state["csv_rows"]), float(state["elapsed_s"])
        rng = state["rng"]
        torch.set_rng_state(rng["torch"])
        if rng.get("cuda") is not None and torch.cuda.is_available():
            torch.cuda.set_rng_state_all(rng["cuda"])
        np.random.set_state(rng["numpy"])  # noqa: NPY002
        random.setstate(rng["python"])
        self.action_gen.set_state(rng["actions"].cpu())
        self.replay.generator.set_state(rng["replay"].cpu())
        # A fresh start for the refilled replay (module docstring), different from the first run's.
        self.env_seed = self.cfg.seed + RESUME_SEED_STRIDE * (1 + self.step)
        self.last = dict(state.get("last_metrics", {}))

    def summary(self) -> dict[str, Any]:
        return {
            "step": self.step,
            "updates": self.updates,
            "time_s": self.elapsed_s,
            "out_dir": str(self.out),
            "metrics": dict(self.last),
        }

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
        self.csv.close()
        if self.tb is not None:
            self.tb.close()
        self.env.close()
        self.eval_env.close()


def _crossed(step: int, k: int, every: int) -> bool:
    """True when the vector step that ended at ``step`` (adding ``k``) reached a multiple of ``every``."""
    return step // every > (step - k) // every


# ---------------------------------------------------------------------- run directory
def _config_dict(cfg: TrainConfig) -> dict[str, Any]:
    return dataclasses.asdict(cfg)


def _open_run(cfg: TrainConfig | None, out: Path, resume: bool, steps: int | None):
    """Check and prepare ``out``; returns the config and the checkpoint state (None for a new run)."""
    config_path, ckpt_path = out / CONFIG_FILE, out / CHECKPOINT_FILE
    if not resume:
        if cfg is None:
            raise ConfigError("train: a new run needs a TrainConfig (cfg=None only with resume=True)")
        if steps is not None:
            cfg = dataclasses.replace(cfg, steps=steps)
        existing = [p.name for p in (config_path, ckpt_path, out / METRICS_FILE) if p.exists()]
        if existing:
            raise ConfigError(
                f"{out} already holds a run ({', '.join(existing)}); continue it with --resume {out} "
                "(train(..., resume=True)) or choose a new --out directory"
            )
        out.mkdir(parents=True, exist_ok=True)
        config_path.write_text(json.dumps(_config_dict(cfg), indent=2) + "\n")
        return cfg, None
    if not ckpt_path.is_file():
        raise CheckpointError(
            f"cannot resume: no checkpoint at {ckpt_path} (a run writes one every checkpoint_every_steps; "
            "start a new run instead)"
        )
    try:
        state = torch.load(ckpt_path, map_location="cpu", weights_only=False)
        saved = from_dict(TrainConfig, state["config"], f"{ckpt_path}: config")
        fmt = state["format"]
    except (OSError, RuntimeError, KeyError, TypeError, EOFError, ValueError) as exc:
        raise CheckpointError(f"cannot read the checkpoint {ckpt_path}: {exc}") from exc
    if fmt != CHECKPOINT_FORMAT:
        raise CheckpointError(
            f"{ckpt_path}: checkpoint format {fmt!r}; this version reads {CHECKPOINT_FORMAT}"
        )
    if cfg is not None:
        mine, theirs = _config_dict(cfg), _config_dict(saved)
        diff = sorted(key for key in mine if key != "steps" and mine[key] != theirs[key])
        if diff:
            raise CheckpointError(
                f"{ckpt_path}: the given config differs from the run's in {diff}; resume with the run's "
                "config (cfg=None) and only a new step count"
            )
        saved = dataclasses.replace(saved, steps=cfg.steps)
    if steps is not None:
        saved = dataclasses.replace(saved, steps=steps)
    if saved.steps < state["step"]:
        raise ConfigError(
            f"steps={saved.steps} is below the checkpoint's step {state['step']}; "
            f"pass --steps >= {state['step']}"
        )
    return saved, state


class _CsvLog:
    """``metrics.csv``: stable columns, header up front; keeps exactly ``keep_rows`` earlier data rows."""

    def __init__(self, path: Path, keep_rows: int) -> None:
        self.path = path
        self.columns = [*BASE_COLUMNS, *KNOWN_METRICS]
        rows: list[dict[str, str]] = []
        if path.exists():
            with path.open(newline="") as f:
                reader = csv.DictReader(f)
                self.columns = list(reader.fieldnames or self.columns)
                rows = list(reader)
            if len(rows) < keep_rows:
                raise CheckpointError(
                    f"{path} has {len(rows)} rows but the checkpoint counted {keep_rows}; the run directory "
                    "was modified"
                )
        self.rows = keep_rows
        self._rewrite(rows[:keep_rows])

    def _rewrite(self, rows: list[dict[str, Any]]) -> None:
        tmp = self.path.with_name(f".{self.path.name}.tmp")
        with tmp.open("w", newline="") as f:
            writer = csv.DictWriter(f, self.columns, restval="")
            writer.writeheader()
            writer.writerows(rows)
        os.replace(tmp, self.path)
        self.file = self.path.open("a", newline="")
        self.writer = csv.DictWriter(self.file, self.columns, restval="")

    def write(self, row: dict[str, Any]) -> None:
        new = [key for key in row if key not in self.columns]
        if new:  # a metric first seen now: rewrite the file with the wider header
            self.file.close()
            with self.path.open(newline="") as f:
                old = list(csv.DictReader(f))
            self.columns += new
            self._rewrite(old)
        self.writer.writerow({key: _fmt(v) for key, v in row.items()})
        self.file.flush()
        self.rows += 1

    def close(self) -> None:
        self.file.close()


def _fmt(value: Any) -> Any:
    return f"{value:.6g}" if isinstance(value, float) else value


def _tensorboard(log_dir: Path, purge_step: int | None):
    """A SummaryWriter, or None with one warning when the ``tensorboard`` package is missing."""
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError:
        warnings.warn(
            "TensorBoard logging is off: torch.utils.tensorboard needs the 'tensorboard' package "
            "(pip install tensorboard); metrics.csv is written regardless",
            stacklevel=3,
        )
        return None
    return SummaryWriter(str(log_dir), purge_step=purge_step)


class _Progress:
    """tqdm when installed, else one carriage-return line on stderr (steps/s and ETA), at most 4 Hz."""

    def __init__(self, total: int, start: int) -> None:
        self.total, self.start = total, start
        self.t0 = self.t_draw = time.perf_counter()
        try:
            from tqdm import tqdm
        except ImportError:
            self.tqdm = None
        else:
            self.tqdm = tqdm(total=total, initial=start, unit="step", dynamic_ncols=True)
        self.shown = start

    def update(self, step: int, metrics: Mapping[str, float]) -> None:
        if self.tqdm is not None:
            self.tqdm.update(step - self.shown)
            self.shown = step
            return
        now = time.perf_counter()
        if now - self.t_draw < 0.25 and step < self.total:
            return
        self.t_draw = now
        rate = (step - self.start) / max(now - self.t0, 1e-9)
        eta = (self.total - step) / rate if rate > 0 else float("inf")
        extra = "".join(
            f" {key.split('/')[1]} {metrics[key]:.3g}"
            for key in ("eval/return", "eval/success")
            if key in metrics
        )
        sys.stderr.write(
            f"\r{step}/{self.total} steps {100 * step / self.total:5.1f}% {rate:7.1f} steps/s "
            f"ETA {_hms(eta)}{extra}   "
        )
        sys.stderr.flush()

    def close(self) -> None:
        if self.tqdm is not None:
            self.tqdm.close()
        else:
            sys.stderr.write("\n")


def _hms(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "--:--:--"
    s = int(seconds)
    return f"{s // 3600:d}:{s % 3600 // 60:02d}:{s % 60:02d}"


__all__ = [
    "PRESETS",
    "TrainConfig",
    "TrainingDivergedError",
    "make_config",
    "parse_value",
    "train",
]
