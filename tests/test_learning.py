"""Learning on a tiny task (issue 4): state ``sac`` and ``cuprl`` (tiny) beat a random policy on ``empty``.

Each agent trains with the ``tiny`` preset, then it and a uniform random policy fly the same 16 seeded
episodes (training episodes: random start and goal, 200 steps). On these starts a random policy collides
in about 60% of the episodes (return about -0.66); the trained agents must beat its mean return by a clear
margin. Measured on the 2-core CPU: sac -0.25 to -0.32 after 6000 steps, cuprl -0.17 to +0.09 after
3000 (seeds 0, 1); the margin asserted is 0.2. Tiny runs do not yet reach goals reliably (eval success 0).
"""

from __future__ import annotations

import gymnasium
import pytest
import torch

import cuprl  # noqa: F401  (registers cuprl/HUAUVNav-v0)
from cuprl.train import evaluate_episodes, load_agent, make_config, train

EPISODES = 16
MARGIN = 0.2

pytestmark = pytest.mark.usefixtures("one_torch_thread")  # as measured (results vary with threads)


def _random_and_trained_returns(run_dir, cfg) -> tuple[float, float]:
    _, agent, _ = load_agent(run_dir)
    kwargs = cfg.env_kwargs(evaluation=True)  # cuprl: no depth in the observation
    env = gymnasium.make_vec(
        "cuprl/HUAUVNav-v0", num_envs=EPISODES, vectorization_mode="vector_entry_point", **kwargs
    )
    gen = torch.Generator().manual_seed(0)
    random_policy = lambda obs: torch.rand(EPISODES, 3, generator=gen) * 2 - 1
    trained_policy = lambda obs: agent.act(obs, deterministic=True)
    random_return = evaluate_episodes(env, random_policy, seed=123)["eval/return"]
    trained_return = evaluate_episodes(env, trained_policy, seed=123)["eval/return"]
    env.close()
    return random_return, trained_return


def test_tiny_sac_beats_random_policy_on_empty(tmp_path):
    cfg = make_config(
        "tiny",
        ["schedule.eval_every_steps=100000"],
        algo="sac",
        world="empty",
        steps=6000,
        seed=0,
        device="cpu",
    )
    train(cfg, tmp_path / "run", progress=False)
    random_return, trained_return = _random_and_trained_returns(tmp_path / "run", cfg)
    assert trained_return > random_return + MARGIN, (random_return, trained_return)


def test_tiny_cuprl_beats_random_policy_on_empty(tiny_cuprl_run):
    cfg, _, step = load_agent(tiny_cuprl_run)
    assert (cfg.algo, cfg.world, step) == ("cuprl", "empty", 3000)
    random_return, trained_return = _random_and_trained_returns(tiny_cuprl_run, cfg)
    assert trained_return > random_return + MARGIN, (random_return, trained_return)
