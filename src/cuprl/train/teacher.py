"""Distillation from a state teacher into an image student (issue 15): DAgger inside the training loop.

A *teacher* is a trained state agent (``sac``: pose + range beams), read from its run directory. While
it teaches (the first ``bc_steps`` env steps, or the whole run):

- **Acting (DAgger's mixture).** Each training env executes the teacher's deterministic action with
  probability β and the student's deterministic action otherwise; β falls linearly from ``mix_start``
  to 0 over ``mix_steps`` env steps. The random-action warm-up is replaced by this mixture.
- **Learning.** Every update labels its batch with the teacher's action and log σ on the batch's own
  observations (pose and ranges, which the replay stores beside the frames): the replay is DAgger's
  aggregated data set of the states the mixture visited. The student's actor learns by behaviour
  cloning through its encoder (:meth:`cuprl.agents.Agent.update`'s ``teacher``); its critics and
  contrastive loss train as usual, so they are ready when the teaching ends.

After ``bc_steps`` the run goes on as plain RL of the student's algorithm (fine-tuning). The student
acts from what the deployed vehicle sees; the teacher's ranges are a training-time input only, like the
privileged critic's.
"""

from __future__ import annotations

import math
import os
from typing import Any

import torch
from torch import Tensor

from cuprl.errors import ConfigError
from cuprl.train.config import TeacherConfig


class Teacher:
    """A loaded state teacher for one student run.

    Args:
        cfg: the run's ``teacher`` table (``cfg.run`` set).
        student: the student's :class:`~cuprl.train.config.RunConfig`.
        device: where the teacher's networks run (the student's device).

    Raises:
        CheckpointError: no readable checkpoint in ``cfg.run``.
        ConfigError: the teacher is not a state agent, or reads another pose vector, range sensor,
            control period or vehicle model than the student's training env gives.
    """

    def __init__(self, cfg: TeacherConfig, student: Any, device: torch.device | str) -> None:
        from cuprl.train.rundir import load_agent

        if not cfg.enabled:
            raise ConfigError("Teacher: teacher.run is not set")
        self.cfg = cfg
        teacher_cfg, self.agent, self.trained_steps = load_agent(cfg.run, str(device), cfg.checkpoint)
        check_compatible(teacher_cfg, student, cfg.run)

    def teaching(self, step: int) -> bool:
        """Whether the teacher still teaches at env step ``step``."""
        return self.cfg.bc_steps is None or step < self.cfg.bc_steps

    def mix_probability(self, step: int) -> float:
        """β at env step ``step``: ``mix_start`` falling linearly to 0 over ``mix_steps``."""
        return self.cfg.mix_start * max(0.0, 1.0 - step / self.cfg.mix_steps)

    def labels(self, obs: Any):
        """The teacher's :class:`~cuprl.agents.sac.PolicyLabels` on an observation or a replay batch."""
        return self.agent.policy_labels(obs)

    def mix(self, student_action: Tensor, obs: Any, step: int, generator: torch.Generator) -> Tensor:
        """Per env, the teacher's deterministic action with probability β, else ``student_action``."""
        beta = self.mix_probability(step)
        if beta <= 0.0:
            return student_action
        teacher_action = self.labels(obs).action
        use = torch.rand(student_action.shape[0], generator=generator, device=student_action.device) < beta
        return torch.where(use[:, None], teacher_action, student_action)


def check_compatible(teacher: Any, student: Any, where: str | os.PathLike) -> None:
    """ConfigError unless a teacher run's agent can label the student's training observations."""
    if teacher.agent.policy_input != "state":
        raise ConfigError(
            f"teacher {where}: a {teacher.algo!r} agent ({teacher.agent.policy_input} input); the teacher "
            "must be a state agent (--algo sac), which reads pose and ranges"
        )
    pairs = {
        "env.task.pose": (teacher.env.task.pose, student.env.task.pose),
        "env.ctrl_dt_s": (teacher.env.ctrl_dt_s, student.env.ctrl_dt_s),
        "env.dynamics.model": (teacher.env.dynamics.model, student.env.dynamics.model),
        "env.range_sensor.beams": (teacher.env.range_sensor.beams, student.env.range_sensor.beams),
    }
    mine, theirs = teacher.env.range_sensor, student.env.range_sensor
    for name in ("min_m", "max_m", "fov_deg", "elevations_deg", "rays_per_beam"):
        pairs[f"env.range_sensor.{name}"] = (getattr(mine, name), getattr(theirs, name))
    differ = [
        f"{key} {a!r} (student: {b!r})"
        for key, (a, b) in pairs.items()
        if not (a == b or (isinstance(a, float) and isinstance(b, float) and math.isclose(a, b)))
    ]
    if differ:
        raise ConfigError(
            f"teacher {where} was trained with {', '.join(differ)}; train the student with the teacher's "
            "values (--set ...) or use another teacher"
        )
