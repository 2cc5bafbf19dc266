"""The settings of a training run: :class:`TrainConfig`, the ``paper`` / ``tiny`` presets, ``--set``."""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from cuprl.config import check_choice, from_dict
from cuprl.errors import ConfigError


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
        return algorithm_config(self.algo, **over)

    def env_kwargs(self, evaluation: bool = False) -> dict[str, Any]:
        """The env settings of this run's training or evaluation env (``gymnasium.make_vec`` kwargs).

        Image policies get the camera; the state ``sac`` gets no camera and, with ``range_beams > 0``, the
        range sensor. With ``evaluation``, RGB policies get no depth at all (``depth=False``: the camera
        skips it and the observation has no ``depth`` key), which shows that ``cuprl`` acts from RGB and
        pose alone (paper §5).
        """
        a = self.agent_config()
        kwargs: dict[str, Any] = {
            "world": self.world,
            "image_size": self.image_size,
            "dynamics": self.dynamics,
            "max_episode_steps": self.max_episode_steps,
            "frame_stack": a.frame_stack,
        }
        if a.policy_input == "state":
            kwargs.update(camera=False, range_sensor=a.range_beams > 0)
        elif evaluation and a.policy_input == "rgb":
            kwargs["depth"] = False
        return kwargs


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


def config_dict(cfg: TrainConfig) -> dict[str, Any]:
    """The JSON form of ``cfg`` (``config.json``, the checkpoint's ``config``)."""
    return dataclasses.asdict(cfg)
