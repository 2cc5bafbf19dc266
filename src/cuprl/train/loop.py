"""Training (SPEC §9): the act → step → store → update → evaluate → checkpoint loop, its logs and resume.

The run directory and its files: :mod:`cuprl.train.rundir`.

Counting: a *step* is one environment transition. With ``num_envs = K`` every vector step adds K steps
(one policy forward acts for all K envs) and earns ``update_ratio * K`` agent updates (paper: one update
per env step); a fractional remainder carries over, so ``update_ratio = 0.25`` makes one update every 4
env steps. ``steps``, ``eval_every_steps``, ``log_every_steps`` and ``checkpoint_every_steps`` must be
multiples of K. The settings are the run's :class:`~cuprl.train.config.RunConfig` (``cfg.schedule``).

Evaluation: ``eval_episodes`` episodes run in parallel on a separate vector env of as many envs (same
world, training episodes: random start and goal, the goal respawns on arrival), deterministic policy,
fixed seed ``seed + EVAL_SEED_OFFSET`` every time, so successive evaluations see the same starts. An
episode lasts until collision or ``max_episode_steps``. Logged: ``eval/return`` (mean undiscounted
return), ``eval/success`` (fraction of episodes with at least one arrival, d < 0.4 m), ``eval/arrivals``
(mean arrivals per episode), ``eval/collision`` (fraction ended by a collision), ``eval/length``. With
``schedule.scenario_episodes = n > 0``, each evaluation also runs n episodes of each fixed scenario of the
training world (a vector env of n envs per scenario, seeds from ``seed + EVAL_SEED_OFFSET``), logged as
``eval/air-water_success``, ``eval/water-air_success`` and their ``_collision`` rates. Every evaluation
flies its episodes on :func:`cuprl.evaluate.episodes.run_episodes`, ``cuprl evaluate``'s runner. With
``schedule.validation_layouts = V > 0`` the same n episodes per scenario also fly in each of V held-out
random layouts (:func:`cuprl.sim.layouts.validation_layouts`: the scenarios among new obstacles, never a
training layout), logged as ``eval/validation_air-water_success``, ``eval/validation_water-air_success``
(means over the layouts) and ``eval/validation_collision``. After every evaluation that beats the best
so far the agent is also saved as ``best.pt``; ``schedule.select_by`` says what ranks them: the training
world's scenarios (``scenarios``: mean scenario success when logged, else ``eval/success``; ties broken
by ``eval/return``), the validation layouts (``validation``) or the mean of both (``both``).

Overlap: with ``schedule.overlap_env_step`` the envs step in a second thread (``"process"``, on a CPU run:
a second process) while the agent makes the vector step's updates, which then sample the
replay before that step's transitions are stored (:mod:`cuprl.train.env_worker`).

Distillation: with a ``teacher`` (``cfg.teacher.run``), the teacher's mixture acts while it teaches and
every update is given its labels (:mod:`cuprl.train.teacher`); the random-action warm-up is skipped.

Resume: the checkpoint keeps the agent (networks, optimizers, generator), the step and update counts,
the torch / numpy / python RNG states, the random-action generator, the env reset seed and the number
of CSV rows written; ``replay.pt`` beside it keeps the replay buffer (frames, priorities, ring cursor)
when ``schedule.save_replay`` is on and the disk has room. The envs' physical state is not kept: on
resume the training env is reset with a new seed derived from the step (every env starts a new
episode). Without a ``replay.pt`` of the checkpoint's step the buffer is refilled with
``update_after_steps`` uniform random-action transitions that are **not** counted as training steps (no
updates, logs or step-count increments happen during the refill). ``config.json``'s ``resumes`` list
records each resume and which of the two happened. CSV rows written after the checkpoint are dropped,
so a resumed run's ``metrics.csv`` has each logged step exactly once. A resumed run does not reproduce
the uninterrupted one bit for bit.
"""

from __future__ import annotations

import contextlib
import math
import os
import random
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor

from cuprl.bench.machine import rss_mb, sync_device
from cuprl.errors import CuprlError
from cuprl.evaluate.episodes import run_episodes
from cuprl.sim.world import SCENARIOS
from cuprl.train.config import RunConfig, config_dict
from cuprl.train.env_worker import EnvProcess, ThreadedEnv, make_vector_env
from cuprl.train.logs import CsvLog, Progress, tensorboard_writer
from cuprl.train.rundir import (
    BEST_FILE,
    CHECKPOINT_FILE,
    CHECKPOINT_FORMAT,
    METRICS_FILE,
    REPLAY_FILE,
    load_tensors,
    open_run,
    record_resume,
    run_world,
    write_checkpoint,
)
from cuprl.train.teacher import Teacher

EVAL_SEED_OFFSET = 100_000
"""Eval env seed = ``seed + EVAL_SEED_OFFSET`` (its envs get consecutive seeds from there)."""
RESUME_SEED_STRIDE = 7_919
"""A resumed training env is reset with seed ``seed + RESUME_SEED_STRIDE * (1 + step)``."""

Logger = Callable[[int, dict[str, float]], None]


class TrainingDivergedError(CuprlError, FloatingPointError):
    """A loss became NaN or infinite; the run stopped and its last checkpoint was kept."""


def train(
    cfg: RunConfig | None,
    out_dir: str | os.PathLike,
    resume: bool = False,
    logger: Logger | None = None,
    progress: bool = True,
    steps: int | None = None,
    timer: PhaseTimer | None = None,
    changes: Mapping[str, Any] | Sequence[str] = (),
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
        timer: a :class:`PhaseTimer` that charges wall time to the loop's phases (``cuprl bench train``).
        changes: with ``resume``, new values of :data:`~cuprl.train.config.RESUME_SETTABLE` keys (a dict
            or ``key=value`` strings), e.g. a learning-rate schedule for the rest of the run; recorded in
            ``config.json``'s ``resumes``.

    Returns:
        ``{"step", "updates", "time_s", "out_dir", "metrics"}``: metrics is the last value of every
        logged key (``eval/*`` from the last evaluation).

    Raises:
        ConfigError: ``out_dir`` already holds a run and ``resume`` is False, or a bad setting.
        CheckpointError: ``resume`` without a readable checkpoint in ``out_dir``.
        TrainingDivergedError: a non-finite loss; the last checkpoint is kept.
    """
    out = Path(out_dir)
    cfg, state, changed = open_run(cfg, out, resume, steps, changes)
    run = _Run(cfg, out, state, logger, progress, timer, changed)
    try:
        run.loop()
    finally:
        run.close()
    return run.summary()


class _Run:
    """The state of one training run; :meth:`loop` is the loop."""

    def __init__(
        self,
        cfg: RunConfig,
        out: Path,
        state: dict | None,
        logger: Logger | None,
        bar: bool,
        timer: PhaseTimer | None = None,
        changed: dict[str, Any] | None = None,
    ):
        from cuprl.agents import Agent
        from cuprl.envs.huauv_nav import resolve_device
        from cuprl.replay import ReplayBuffer

        self.cfg, self.out, self.logger = cfg, out, logger
        self.changed = dict(changed or {})  # a resume's --set (config.json's resumes)
        self.device = resolve_device(cfg.device)
        self.agent_cfg = cfg.agent
        s = cfg.schedule
        k = s.num_envs

        world = run_world(cfg, out)

        def env_kwargs(evaluation: bool, **shortcuts: Any) -> dict[str, Any]:
            # world: the run directory's copy of the world file (rundir.RUN_WORLD)
            return {**cfg.env_kwargs(evaluation), "world": world, **shortcuts}

        def make_env(n: int, evaluation: bool, **shortcuts: Any):
            return make_vector_env(n, self.device, env_kwargs(evaluation, **shortcuts))

        if s.overlap_env_step == "process" and self.device.type == "cpu":
            self.env = EnvProcess(k, env_kwargs(False))
        elif s.overlap_env_step:
            self.env = ThreadedEnv(make_env(k, False))
        else:
            self.env = make_env(k, False)
        self.eval_env = make_env(s.eval_episodes, True)
        n = s.scenario_episodes
        self.scenario_envs = {name: make_env(n, True, scenario=name) for name in SCENARIOS} if n else {}
        self.validation, self.validation_envs = [], {}
        if s.validation_layouts:  # held-out layouts; their envs switch worlds at each evaluation
            from cuprl.sim.layouts import validation_layouts
            from cuprl.sim.world_checks import VehicleLimits

            limits = VehicleLimits.from_task(self.eval_env.sim_config.task)
            base = self.eval_env.sim.world
            self.validation = validation_layouts(base, cfg.env.layouts, s.validation_layouts, limits)
            self.validation_envs = {name: make_env(n, True, scenario=name) for name in SCENARIOS}
        spec = self.env.observation_spec  # what the replay stores and the agent reads (issue 13 §5)
        self.agent = Agent.for_spec(self.agent_cfg, spec, self.device, seed=cfg.seed)
        self.replay = ReplayBuffer.for_spec(cfg.replay, spec, k, self.device, seed=cfg.seed)
        self.teacher = Teacher(cfg.teacher, cfg, self.device) if cfg.teacher.enabled else None
        self.action_gen = torch.Generator(device=self.device)
        self.action_gen.manual_seed(cfg.seed + 2)
        self.step, self.updates, self.csv_rows, self.elapsed_s = 0, 0, 0, 0.0
        self.update_credit = 0.0
        self.best_score: tuple[float, float] | None = None  # best.pt's rank (_score), None before any
        self.env_seed = cfg.seed
        if state is None:
            random.seed(cfg.seed)
            np.random.seed(cfg.seed % 2**32)  # noqa: NPY002  (the global state users' code may use)
            torch.manual_seed(cfg.seed)
        else:
            self._restore(state)
        self.timer = timer if timer is not None else PhaseTimer(None)
        self.csv = CsvLog(out / METRICS_FILE, self.csv_rows)
        # Resumed: drop events after the checkpoint's step, keep its own row (the CSV keeps it too).
        self.tb = tensorboard_writer(out / "tb", purge_step=self.step + 1 if state is not None else None)
        self.bar = Progress(s.steps, self.step) if bar else None
        self.pending: dict[str, list[float | torch.Tensor]] = {}
        self.last: dict[str, float] = {}
        self.episodes = _EpisodeStats(k, self.device)
        self.t_row, self.step_row = time.perf_counter(), self.step
        self.t_start, self.elapsed_at_start = time.perf_counter(), self.elapsed_s

    # ------------------------------------------------------------------ the loop
    def loop(self) -> None:
        """act → step → store → update → maybe evaluate → maybe log → maybe checkpoint."""
        s, k, t = self.cfg.schedule, self.cfg.schedule.num_envs, self.timer
        obs = self._start()
        while self.step < s.steps:
            with t("act"):
                action = self._act(obs)
            if s.overlap_env_step:  # the envs step while the agent updates; their transitions after
                self.env.step_async(action)
                self.step += k
                self._update(self._updates_due())
                with t("env_step"):  # what of the env step the updates did not hide
                    obs, reward, terminated, truncated, _ = self.env.step_wait()
            else:
                with t("env_step"):
                    obs, reward, terminated, truncated, _ = self.env.step_tensor(action, info=False)
            with t("replay_add"):
                self.replay.add(obs, action, reward, terminated, truncated)
                self.episodes.track(reward, terminated, truncated)
            if not s.overlap_env_step:
                self.step += k
                self._update(self._updates_due())
            evaluate = _crossed(self.step, k, s.eval_every_steps)
            if evaluate:
                with t("evaluate"):
                    self._record(self._evaluate())
            with t("log_checkpoint"):
                if evaluate or _crossed(self.step, k, s.log_every_steps) or self.step >= s.steps:
                    self._log_row()
                if _crossed(self.step, k, s.checkpoint_every_steps) or self.step >= s.steps:
                    self._checkpoint()
                if evaluate:
                    self._maybe_keep_best()
                if self.bar is not None:
                    self.bar.update(self.step, self.last)

    def _start(self):
        """Reset the training env and store the reset. On resume, restore the saved replay, or refill it
        with random-action transitions (not counted) when there is none of this step."""
        restored = self.step > 0 and self._restore_replay()
        obs, _ = self.env.reset_tensor(seed=self.env_seed)
        self.replay.add(obs)
        if self.step == 0:
            return obs
        s, refill = self.cfg.schedule, 0
        if not restored:
            for _ in range(math.ceil(s.update_after_steps / s.num_envs)):
                action = self._random_action()
                obs, reward, terminated, truncated, _ = self.env.step_tensor(action, info=False)
                self.replay.add(obs, action, reward, terminated, truncated)
                refill += s.num_envs
        replay = "restored" if restored else f"refilled with {refill} random-action transitions"
        changed = {"set": self.changed} if self.changed else {}
        record_resume(self.out, {"step": self.step, "replay": replay, **changed})
        return obs

    def _restore_replay(self) -> bool:
        path = self.out / REPLAY_FILE
        if not path.is_file():
            return False
        try:
            saved = load_tensors(path, map_location=self.device)
            if int(saved["step"]) != self.step:  # from another checkpoint than the one resumed
                return False
            # A new --steps changes only β's annealing horizon (derived from the schedule).
            saved["replay"]["config"]["beta_steps"] = self.cfg.replay.beta_steps
            self.replay.load_state_dict(saved["replay"])
        except (OSError, RuntimeError, KeyError, ValueError, EOFError, CuprlError):
            return False
        return True

    def _act(self, obs) -> torch.Tensor:
        if self.teacher is not None and self.teacher.teaching(self.step):  # DAgger's mixture
            self._record({"train/teacher_mix": self.teacher.mix_probability(self.step)})
            student = self.agent.act(obs, deterministic=True)
            return self.teacher.mix(student, obs, self.step, self.action_gen)
        if self.step < self.cfg.schedule.random_steps:
            return self._random_action()
        return self.agent.act(obs, deterministic=False)  # one forward for all K envs

    def _random_action(self) -> torch.Tensor:
        shape = (self.cfg.schedule.num_envs, self.env.single_action_space.shape[0])
        u = torch.rand(shape, generator=self.action_gen, device=self.device)
        return u * 2 - 1  # uniform on [-1, 1]^A

    def _updates_due(self) -> int:
        """Updates owed after this vector step: ``update_ratio`` per env step past the warm-up, the
        fraction carried over (0.25 with K = 1: one update every 4th step)."""
        s = self.cfg.schedule
        if self.step <= s.update_after_steps:
            return 0
        self.update_credit += s.num_envs * s.update_ratio
        n = math.floor(self.update_credit + 1e-9)
        self.update_credit -= n
        return n

    def _update(self, n: int) -> None:
        t = self.timer
        s = self.cfg.schedule
        if n and s.lr_decays:
            scale = s.lr_scale(self.step)
            self.agent.set_lr_scale(scale)
            self._record({"train/lr_scale": scale})
        for _ in range(n):
            with t("replay_sample"):
                batch = self.replay.sample(self.agent_cfg.batch_size)
            with t("update"):
                teaching = self.teacher is not None and self.teacher.teaching(self.step)
                labels = self.teacher.labels(batch) if teaching else None
                # 0-d tensors: averaged at the next log row, so no update waits on the device
                metrics = self.agent.update(
                    batch, self.updates, buffer=self.replay, teacher=labels, sync=False
                )
            self.updates += 1
            self._record(metrics)

    def _evaluate(self) -> dict[str, float]:
        """``eval_episodes`` deterministic episodes in parallel, one per eval env (module docstring), and
        ``scenario_episodes`` of each fixed scenario of the training world."""
        policy = lambda obs: self.agent.act(obs, deterministic=True)
        seed, max_steps = self.cfg.seed + EVAL_SEED_OFFSET, self.cfg.max_episode_steps
        ep, _ = run_episodes(self.eval_env, policy, self.eval_env.num_envs, seed, max_steps)
        out = {
            "eval/return": float(ep["returns"].mean()),
            "eval/success": float((ep["arrivals"] > 0).mean()),
            "eval/arrivals": float(ep["arrivals"].mean()),
            "eval/collision": float((ep["outcome"] == "collision").mean()),
            "eval/length": float(ep["steps"].mean()),
        }

        def rates(env) -> tuple[float, float]:  # one episode per row: (success, collision) fractions
            outcome = run_episodes(env, policy, env.num_envs, seed, max_steps)[0]["outcome"]
            return float((outcome == "success").mean()), float((outcome == "collision").mean())

        for name, env in self.scenario_envs.items():
            out[f"eval/{name}_success"], out[f"eval/{name}_collision"] = rates(env)
        if self.validation:
            per_layout = {name: [] for name in self.validation_envs}
            for world in self.validation:
                for name, env in self.validation_envs.items():
                    env.use_world(world)
                    per_layout[name].append(rates(env))
            for name, pairs in per_layout.items():
                out[f"eval/validation_{name}_success"] = float(np.mean([p[0] for p in pairs]))
            out["eval/validation_collision"] = float(
                np.mean([p[1] for pairs in per_layout.values() for p in pairs])
            )
        return out

    # ------------------------------------------------------------------ logs and checkpoints
    def _record(self, metrics: Mapping[str, float | torch.Tensor]) -> None:
        for key, value in metrics.items():
            self.pending.setdefault(key, []).append(value)

    def _pending_means(self) -> dict[str, float]:
        """The mean of each pending metric; the update metrics' 0-d tensors in one device sync."""
        tensors = {k: v for k, v in self.pending.items() if v and isinstance(v[0], torch.Tensor)}
        row = {k: float(np.mean(v)) for k, v in self.pending.items() if v and k not in tensors}
        if tensors:
            means = torch.stack([torch.stack(v).mean() for v in tensors.values()]).tolist()
            row.update(zip(tensors, means))
        return row

    def _check_finite(self, row: Mapping[str, float]) -> None:
        """Stop on a non-finite update metric: checked at every log row and before every checkpoint, so
        no checkpoint holds the weights of a diverged update."""
        bad = {key: v for key, v in row.items() if key.startswith("train/") and not math.isfinite(v)}
        if bad:
            raise TrainingDivergedError(
                f"non-finite loss by step {self.step} (update {self.updates} or earlier, since the last log "
                f"row): {bad}; the run stopped and kept its last checkpoint in {self.out / CHECKPOINT_FILE} "
                "(lower the learning rates via --set agent.critic_lr=..., or check the rewards)"
            )

    def _log_row(self) -> None:
        now = time.perf_counter()
        row = self._pending_means()
        row.update(self.episodes.flush())
        # The process's memory, to show it stays flat over a long run (issue 14); logged, not a metric.
        system = {"sys/rss_mb": rss} if (rss := rss_mb()) is not None else {}
        self.pending = {}
        self.elapsed_s = self.elapsed_at_start + (now - self.t_start)
        speed = (self.step - self.step_row) / max(now - self.t_row, 1e-9)
        self.t_row, self.step_row = now, self.step
        timing = {"step": self.step, "time_s": round(self.elapsed_s, 3), "steps_per_s": speed}
        self.csv.write({**timing, **row, **system})
        self.csv_rows = self.csv.rows
        if self.tb is not None:
            for key, value in {"perf/steps_per_s": speed, **row, **system}.items():
                self.tb.add_scalar(key, value, self.step)
        self.last.update(row)
        if self.logger is not None:
            self.logger(self.step, {"steps_per_s": speed, **row})
        self._check_finite(row)  # after the row is written: the diverged values stay in metrics.csv

    def _score(self) -> tuple[float, ...]:
        return rank(self.last, self.cfg.schedule.select_by, bool(self.validation))

    def _maybe_keep_best(self) -> None:  # after a log row, which checked the metrics
        score = self._score()
        if self.best_score is None or score > self.best_score:
            self.best_score = score
            write_checkpoint(self.out, self._state(), BEST_FILE)

    def _checkpoint(self) -> None:
        self._check_finite(self._pending_means())
        write_checkpoint(self.out, self._state())
        if self.cfg.schedule.save_replay:
            self._save_replay()

    def _save_replay(self) -> None:
        """``replay.pt`` beside the checkpoint, when the disk keeps twice its size free afterwards."""
        import shutil

        need = self.replay.bytes_per_transition * self.replay.capacity_per_env * self.replay.num_envs
        if shutil.disk_usage(self.out).free < 3 * need:
            (self.out / REPLAY_FILE).unlink(missing_ok=True)  # a stale one would not match anyway
            return
        write_checkpoint(self.out, {"step": self.step, "replay": self.replay.state_dict()}, REPLAY_FILE)

    def _state(self) -> dict[str, Any]:
        return {
            "format": CHECKPOINT_FORMAT,
            "config": config_dict(self.cfg),
            "step": self.step,
            "updates": self.updates,
            "update_credit": self.update_credit,
            "best_score": None if self.best_score is None else list(self.best_score),
            "csv_rows": self.csv_rows,
            "elapsed_s": self.elapsed_s,
            "agent": self.agent.state_dict(),
            "pose_dim": self.agent.pose_dim,
            "action_dim": self.agent.action_dim,
            "rng": {
                "torch": torch.get_rng_state(),
                "cuda": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else None,
                "numpy": _numpy_state_to_tensors(np.random.get_state()),  # noqa: NPY002
                "python": random.getstate(),
                "actions": self.action_gen.get_state(),
                "replay": self.replay.generator.get_state(),
            },
            "env_seed": self.env_seed,
            "last_metrics": self.last,
        }

    def _restore(self, state: dict) -> None:
        self.agent.load_state_dict(state["agent"])
        self.step, self.updates = int(state["step"]), int(state["updates"])
        self.update_credit = float(state.get("update_credit", 0.0))
        best = state.get("best_score")
        self.best_score = None if best is None else tuple(best)
        self.csv_rows, self.elapsed_s = int(state["csv_rows"]), float(state["elapsed_s"])
        rng = state["rng"]
        torch.set_rng_state(rng["torch"])
        if rng.get("cuda") is not None and torch.cuda.is_available():
            torch.cuda.set_rng_state_all(rng["cuda"])
        np.random.set_state(_numpy_state_from_tensors(rng["numpy"]))  # noqa: NPY002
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
        for env in (self.env, self.eval_env, *self.scenario_envs.values(), *self.validation_envs.values()):
            env.close()


class _EpisodeStats:
    """Returns and lengths of the training episodes, summed on the device; read once per log row, so
    the hot path makes no host sync."""

    def __init__(self, k: int, device: torch.device) -> None:
        self.ret = torch.zeros(k, dtype=torch.float64, device=device)
        self.length = torch.zeros(k, dtype=torch.int64, device=device)
        self.reset_rows = torch.zeros(k, dtype=torch.bool, device=device)
        self.sums = torch.zeros(3, dtype=torch.float64, device=device)  # episodes, return, length

    def track(self, reward: Tensor, terminated: Tensor, truncated: Tensor) -> None:
        # Rows that ended last step were reset by this one (NEXT_STEP autoreset): not a transition.
        live = ~self.reset_rows
        self.ret += torch.where(live, reward.to(self.ret.dtype), 0.0)
        self.length += live.long()
        done = terminated | truncated
        self.reset_rows = done
        d = done.to(torch.float64)
        self.sums += torch.stack([d.sum(), (self.ret * d).sum(), (self.length * d).sum()])
        self.ret *= ~done
        self.length *= ~done

    def flush(self) -> dict[str, float]:
        """``train/episode_return``, ``train/episode_length`` (means) and ``train/episodes`` of the
        episodes that ended since the last flush (empty without any)."""
        count, ret, length = self.sums.tolist()
        self.sums.zero_()
        if not count:
            return {}
        return {
            "train/episode_return": ret / count,
            "train/episode_length": length / count,
            "train/episodes": count,
        }


class PhaseTimer:
    """Wall time per named phase of the loop (``cuprl bench train``); ``PhaseTimer(None)`` is off.

    Args:
        device: sync this device at each phase boundary so asynchronous (CUDA) work is charged to its
            phase; None: timing off, every section is a no-op.
    """

    def __init__(self, device: torch.device | None) -> None:
        self.enabled = device is not None
        self.device = device
        self.seconds: dict[str, float] = {}
        self._off = contextlib.nullcontext()

    def __call__(self, name: str):
        return self._section(name) if self.enabled else self._off

    @contextlib.contextmanager
    def _section(self, name: str):
        sync_device(self.device)
        t0 = time.perf_counter()
        try:
            yield
        finally:
            sync_device(self.device)
            self.seconds[name] = self.seconds.get(name, 0.0) + time.perf_counter() - t0


def rank(
    last: Mapping[str, float], select_by: str = "scenarios", validation: bool = False
) -> tuple[float, ...]:
    """An evaluation's rank for ``best.pt`` (higher is better; ``schedule.select_by``).

    The training world's score is the mean scenario success when logged, else the training-episode
    success (``eval/success``). Without ``validation`` layouts: (score, return). With them: (the chosen
    score, the other score, return), where ``both`` ranks by the mean of the two, then the validation
    score.
    """
    scen = [last[f"eval/{name}_success"] for name in SCENARIOS if f"eval/{name}_success" in last]
    success = float(np.mean(scen)) if scen else last.get("eval/success", 0.0)
    ret = last.get("eval/return", -math.inf)
    if not validation:
        return success, ret
    val = float(np.mean([last[f"eval/validation_{name}_success"] for name in SCENARIOS]))
    if select_by == "scenarios":
        return success, val, ret
    if select_by == "validation":
        return val, success, ret
    return 0.5 * (success + val), val, ret


def _numpy_state_to_tensors(state: tuple) -> tuple:
    """NumPy's legacy RNG state with its key array as a tensor: checkpoints hold tensors and plain data."""
    name, keys, pos, has_gauss, cached = state
    return (name, torch.from_numpy(keys.astype(np.int64)), int(pos), int(has_gauss), float(cached))


def _numpy_state_from_tensors(state: tuple) -> tuple:
    """The inverse of :func:`_numpy_state_to_tensors`; a format-1 checkpoint's array passes through."""
    name, keys, pos, has_gauss, cached = state
    keys = keys.numpy() if isinstance(keys, torch.Tensor) else np.asarray(keys)
    return (name, keys.astype(np.uint32), pos, has_gauss, cached)


def _crossed(step: int, k: int, every: int) -> bool:
    """True when the vector step that ended at ``step`` (adding ``k``) reached a multiple of ``every``."""
    return step // every > (step - k) // every
