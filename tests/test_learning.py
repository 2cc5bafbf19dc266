"""Learning guards (issue 12 §6): the ``cpu`` recipe must keep reaching goals on ``empty``.

Each agent trains with the ``cpu`` preset on ``empty`` (seeded, one torch thread), evaluating itself
(with the fixed scenarios) during training; its best checkpoint (``best.pt``) then flies :data:`EPISODES`
deterministic episodes of each fixed scenario (``air-water``: start in air, goal under water, 9.6 m away;
``water-air`` the reverse) with ``cuprl.evaluate``'s runner and start jitter. The *last* checkpoint is
not what is tested: at these budgets a policy that reached every goal can collide in every episode a few
thousand steps later (measured: sac seed 0 at 12 000 steps without evaluations, 0 of 6 per scenario, seed
1 6 of 6). Measured on the project's 2-core CPU with other jobs running (docs/results.md):

- state ``sac`` (the preset's state settings: batch 256, one update per 16 env steps), 24 000 steps
  (~1 min): the training evaluations first reached 4 of 4 in both scenarios at 12 000 / 18 000 / 8000
  steps for seeds 0 / 1 / 2, and their best checkpoints 16 of 16 in both (seed 1 failed at 12 000
  steps, too few updates at this ratio);
- ``cuprl`` (RGB + pose), 32 000 steps (the demo's, ~2-5 min; the preset's one update per 16 env steps
  with the env step overlapped, session 15 of 2026-12-23): in 64 000-step runs of seeds 0, 1 and 2 the
  training evaluations reached 4 of 4 in both scenarios at 32 000 steps, and the best checkpoints 200 of
  200 in both. With the preset's earlier one update per 4, 16 000 steps gave 50 of 50 for the same seeds.

The bounds asserted leave room for other seeds and machines: sac >= 80 %, cuprl >= 50 % per scenario.
"""

from __future__ import annotations

import pytest

from cuprl.evaluate.episodes import SCENARIOS, evaluate
from cuprl.train import load_agent, make_config, train

EPISODES = 16

pytestmark = pytest.mark.usefixtures("one_torch_thread")  # as measured (results vary with threads)


def _scenario_success(run_dir) -> dict[str, float]:
    cfg, agent, _ = load_agent(run_dir, which="best")  # the best training-time scenario evaluation
    policy = lambda obs: agent.act(obs, deterministic=True)
    rates = {}
    for name in SCENARIOS:
        res = evaluate(
            policy,
            cfg.world,
            name,
            EPISODES,
            seed=1000,
            max_steps=cfg.max_episode_steps,
            batch_size=EPISODES,
            env_options=cfg.env_kwargs(evaluation=True),  # cuprl: no depth in the observation
        )
        rates[name] = res.count("success") / EPISODES
    return rates


def test_cpu_sac_reaches_the_goal_in_both_scenarios_of_empty(tmp_path):
    cfg = make_config(
        "cpu",
        ["schedule.eval_every_steps=2000", "schedule.checkpoint_every_steps=24000"],
        algo="sac",
        world="empty",
        steps=24_000,
        seed=0,
        device="cpu",
    )
    train(cfg, tmp_path / "run", progress=False)
    rates = _scenario_success(tmp_path / "run")
    assert all(rate >= 0.8 for rate in rates.values()), rates


def test_cpu_cuprl_reaches_the_goal_from_rgb_and_pose_on_empty(cpu_cuprl_run):
    cfg, _, step = load_agent(cpu_cuprl_run)
    assert (cfg.algo, cfg.world, step) == ("cuprl", "empty", 32_000)
    assert load_agent(cpu_cuprl_run, which="best")[2] in (8000, 16_000, 24_000, 32_000)
    assert not cfg.env_config(evaluation=True).camera.render_depth  # acts without depth
    rates = _scenario_success(cpu_cuprl_run)
    assert all(rate >= 0.5 for rate in rates.values()), rates
