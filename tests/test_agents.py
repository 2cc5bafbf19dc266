"""Agents: the SAC core and its six configurations, against closed forms and naive references.

Tiny networks and 24 x 24 frames throughout: these tests pin behaviour, speed is the benchmark's job.
"""

from __future__ import annotations

import copy
import dataclasses
import io
from collections.abc import Mapping

import pytest
import torch

from cuprl.agents import (
    ALGORITHMS,
    Agent,
    PixelEncoder,
    algorithm_config,
    center_crop,
    contrastive_logits,
    critic_loss,
    crop,
    random_crop,
)
from cuprl.agents.contrastive import ContrastiveHead, crop_offsets
from cuprl.agents.sac import PolicyLabels
from cuprl.bench.agent import benchmark_update, synthetic_batch
from cuprl.envs.huauv_nav import TensorObs
from cuprl.errors import CheckpointError, ConfigError, ShapeError
from cuprl.replay import ReplayBuffer, ReplayConfig

PX, CROP, B, POSE, ACT = 24, 20, 8, 4, 3
TINY = {"image_size": PX, "hidden_dim": 32, "feature_dim": 16, "num_filters": 8, "batch_size": B}


pytestmark = pytest.mark.usefixtures("one_torch_thread")


def tiny_config(algo: str, **overrides):
    kwargs = dict(TINY)
    if ALGORITHMS[algo]["crop_size"] is not None:
        kwargs["crop_size"] = CROP
    kwargs.update(overrides)
    return algorithm_config(algo, **kwargs)


def make_agent(algo: str = "cuprl", seed: int = 0, **overrides) -> Agent:
    return Agent(tiny_config(algo, **overrides), POSE, ACT, seed=seed)


def batch_for(agent: Agent, seed: int = 0, **changes):
    batch = synthetic_batch(agent.cfg, B, POSE, ACT, seed=seed)
    return dataclasses.replace(batch, **changes) if changes else batch


def params(*modules) -> list[torch.Tensor]:
    return [p.detach().clone() for m in modules for p in m.parameters()]


def assert_same(a: list[torch.Tensor], b: list[torch.Tensor]) -> None:
    assert len(a) == len(b)
    for x, y in zip(a, b):
        assert torch.equal(x, y)


def all_modules(agent: Agent) -> list[torch.nn.Module]:
    return list(agent._modules().values())


VARIANTS = [(name, {}) for name in ALGORITHMS] + [
    ("cuprl", {"key_encoder": "separate"}),
    ("cuprl", {"next_action_features": "online"}),
    ("cuprl", {"crop_size": CROP}),
    ("cuprl", {"policy_average_tau": 0.3}),
    ("sac", {"policy_average_tau": 0.3}),
]


# ---------------------------------------------------------------------- configuration
def test_algorithm_config_has_the_spec_defaults() -> None:
    cfg = algorithm_config("cuprl")
    assert (cfg.discount, cfg.init_temperature, cfg.alpha_lr, cfg.alpha_beta1) == (0.99, 0.1, 1e-4, 0.5)
    assert (cfg.actor_lr, cfg.critic_lr, cfg.encoder_lr) == (1e-3, 1e-3, 1e-3)
    assert (cfg.actor_update_every, cfg.target_update_every, cfg.batch_size) == (2, 2, 170)
    assert (cfg.critic_tau, cfg.encoder_tau, cfg.hidden_dim, cfg.feature_dim) == (0.01, 0.05, 1024, 50)
    assert (cfg.log_std_min, cfg.log_std_max) == (-10.0, 2.0)
    assert (cfg.policy_input, cfg.contrastive, cfg.prioritized, cfg.key_encoder) == (
        "rgb",
        "rgb-depth",
        True,
        "replicated",
    )
    table = {name: (c.policy_input, c.contrastive, c.prioritized, c.privileged_critic) for name in ALGORITHMS
             for c in [algorithm_config(name)]}  # fmt: skip
    assert table == {
        "cuprl": ("rgb", "rgb-depth", True, False),
        "depth-cuprl": ("depth", "depth-depth", True, False),
        "curl-depth": ("depth", "depth-depth", False, False),
        "curl": ("rgb", "rgb-rgb", False, False),
        "sac-cnn-prio": ("depth", "none", True, False),
        "sac": ("state", "none", False, False),
        "cuprl-priv": ("rgb", "rgb-depth", True, True),
    }


def test_algorithm_config_rejects_unknown_names_keys_and_conflicts() -> None:
    with pytest.raises(ConfigError, match="Valid algorithms: cuprl"):
        algorithm_config("cuprll")
    with pytest.raises(ConfigError, match="Did you mean 'hidden_dim'.*Valid keys"):
        algorithm_config("cuprl", hiden_dim=8)
    with pytest.raises(ConfigError, match="conflicts with policy_input"):
        algorithm_config("cuprl", policy_input="depth")
    with pytest.raises(ConfigError, match="set crop_size below image_size"):
        algorithm_config("curl", image_size=32, crop_size=None)
    with pytest.raises(ConfigError, match="key_encoder='separate' applies to the rgb-depth pair"):
        algorithm_config("depth-cuprl", key_encoder="separate")
    custom = algorithm_config("cuprl").__class__(
        algo="custom", policy_input="rgb", contrastive="none", prioritized=True
    )
    assert custom.contrastive == "none"


def test_encoder_flat_size_is_inferred_by_a_dummy_pass() -> None:
    for px, layers in ((24, 4), (31, 3), (100, 4)):
        enc = PixelEncoder(9, px, feature_dim=50, num_layers=layers, num_filters=32)
        side = (px - 3) // 2 + 1 - 2 * (layers - 1)  # first conv stride 2, then stride-1 3x3 convs
        assert enc.flat_dim == 32 * side * side
        assert enc(torch.zeros(2, 9, px, px, dtype=torch.uint8)).shape == (2, 50)


@pytest.mark.parametrize("channels_last", [True, False])
@pytest.mark.parametrize(
    "frames, repeat, dtype", [(3, 3, torch.uint8), (2, 3, torch.float32), (4, 2, torch.uint8)]
)
def test_a_repeated_stack_folded_into_the_first_convolution_gives_the_same_features(
    frames: int, repeat: int, dtype: torch.dtype, channels_last: bool
) -> None:
    torch.manual_seed(0)
    enc = PixelEncoder(frames * repeat, 20, num_layers=2, num_filters=8, channels_last=channels_last)
    for p in enc.parameters():  # the delta-orthogonal init leaves most first-layer taps zero
        torch.nn.init.normal_(p, std=0.2)
    x = torch.randint(0, 256, (5, frames, 20, 20), dtype=torch.uint8)
    x = x if dtype == torch.uint8 else x.float() / 255.0
    torch.testing.assert_close(
        enc.forward_conv(x, repeat=repeat), enc.forward_conv(x.repeat_interleave(repeat, 1))
    )
    with pytest.raises(ShapeError, match="repeated"):
        enc.forward_conv(x, repeat=repeat + 1)


# ---------------------------------------------------------------------- networks and targets
@pytest.mark.parametrize("algo, overrides", VARIANTS)
def test_targets_start_equal_to_the_online_networks(algo: str, overrides: dict) -> None:
    agent = make_agent(algo, **overrides)
    assert_same(params(agent.critic), params(agent.critic_target))
    if agent.depth_encoder is not None:
        assert_same(params(agent.depth_encoder), params(agent.depth_encoder_target))
    for p in agent.critic_target.parameters():
        assert not p.requires_grad


def test_actor_shares_the_critic_conv_trunk_and_owns_only_its_head() -> None:
    agent = make_agent("cuprl")
    actor_ids = {id(p) for p in agent.actor.parameters()}
    conv_ids = {id(p) for p in agent.critic.encoder.convs.parameters()}
    assert not actor_ids & conv_ids
    assert hasattr(agent.actor.head, "fc") and hasattr(agent.actor.head, "ln")


def test_actor_step_leaves_encoder_and_critic_untouched() -> None:
    agent = make_agent("cuprl")
    batch = batch_for(agent)
    h = agent.critic.encoder.forward_conv(batch.rgb)
    z = agent.critic.encoder.head(h)
    for p in agent.critic.parameters():
        p.grad = None
    before_critic, before_actor = params(agent.critic), params(agent.actor)
    agent._update_actor_and_alpha(h.detach(), z.detach(), batch.pose)
    assert_same(params(agent.critic), before_critic)
    assert all(p.grad is None for p in agent.critic.parameters())
    assert any(not torch.equal(a, b) for a, b in zip(params(agent.actor), before_actor))


def test_actor_update_does_not_change_what_the_encoder_learns() -> None:
    # Step 0 updates the actor (actor_update_every = 2), step 1 does not: the encoder must come out the
    # same (the actor draws its noise after the encoder step, so the crops and targets are identical).
    with_actor, without_actor = make_agent("curl"), make_agent("curl")
    batch = batch_for(with_actor)
    with_actor.update(batch, step=0)
    without_actor.update(batch, step=1)
    assert_same(params(with_actor.critic.encoder), params(without_actor.critic.encoder))
    assert any(not torch.equal(a, b) for a, b in zip(params(with_actor.actor), params(without_actor.actor)))


# ---------------------------------------------------------------------- one encoder step per update
@pytest.mark.parametrize("algo, overrides", [v for v in VARIANTS if v[0] != "sac"])
def test_encoder_gets_exactly_one_optimizer_step_per_update(algo: str, overrides: dict) -> None:
    agent = make_agent(algo, **overrides)
    encoder_ids = {id(p) for p in agent.encoder_params}
    owners = {
        name: {id(p) for g in opt.param_groups for p in g["params"]}
        for name, opt in agent.optimizers().items()
    }
    assert owners["encoder"] == encoder_ids
    for name, ids in owners.items():
        if name != "encoder":
            assert not ids & encoder_ids, (
                f"encoder parameters also sit in the {name} optimizer (CURL #20/#28)"
            )
    steps = []
    agent.encoder_opt.register_step_post_hook(lambda *_: steps.append(1))
    batch = batch_for(agent)
    for step in range(3):
        agent.update(batch, step)
    assert len(steps) == 3
    for p in agent.encoder_params:
        assert int(agent.encoder_opt.state[p]["step"]) == 3


def test_first_update_moves_the_encoder_by_one_adam_step_of_the_summed_gradient() -> None:
    # Oracle: Adam's first step is exactly Δθ = −lr · g / (|g| + ε); g (the one backward of
    # critic + contrastive loss) is still in .grad after the update. A second step would move by ~2 lr.
    agent = make_agent("cuprl")
    before = params(agent.critic.encoder, agent.contrastive)
    agent.update(batch_for(agent), step=1)
    lr = agent.cfg.encoder_lr
    for p, old in zip([*agent.critic.encoder.parameters(), *agent.contrastive.parameters()], before):
        g = p.grad
        expected = old - lr * g / (g.abs() + 1e-8)
        torch.testing.assert_close(p.detach(), expected, atol=1e-6, rtol=0)
    assert agent.contrastive.W.grad.abs().sum() > 0  # the contrastive loss is in that one backward


# ---------------------------------------------------------------------- seeding and checkpoints
@pytest.mark.parametrize("algo", ["cuprl", "curl", "sac"])
def test_seeded_agents_are_identical(algo: str) -> None:
    a, b = make_agent(algo, seed=3), make_agent(algo, seed=3)
    batch = batch_for(a)
    metrics = [(a.update(batch, s), b.update(batch, s)) for s in range(3)]
    assert all(ma == mb for ma, mb in metrics)
    for ma, mb in zip(all_modules(a), all_modules(b)):
        assert_same(params(ma), params(mb))
    obs = {"rgb": batch.rgb, "depth": batch.depth, "ranges": batch.ranges, "pose": batch.pose}
    assert torch.equal(a.act(obs), b.act(obs))
    other = make_agent(algo, seed=4)
    assert any(not torch.equal(x, y) for x, y in zip(params(a.actor), params(other.actor)))


@pytest.mark.parametrize("algo, overrides", VARIANTS)
def test_every_algorithm_updates_and_round_trips_its_state(algo: str, overrides: dict) -> None:
    agent = make_agent(algo, seed=0, **overrides)
    batch = batch_for(agent)
    for step in range(2):
        metrics, td_abs = agent.update_with_priorities(batch, step)
        assert all(torch.isfinite(torch.tensor(v)) for v in metrics.values())
        assert all(key.startswith("train/") for key in metrics)
        assert td_abs.shape == (B,) and bool(torch.isfinite(td_abs).all())
    assert ("train/contrastive_loss" in metrics) == (agent.cfg.contrastive != "none")
    buf = io.BytesIO()
    torch.save(agent.state_dict(), buf)
    restored = make_agent(algo, seed=99, **overrides)
    buf.seek(0)
    restored.load_state_dict(torch.load(buf, weights_only=False))
    for step in range(2, 4):
        assert agent.update(batch, step) == restored.update(batch, step)
    for ma, mb in zip(all_modules(agent), all_modules(restored)):
        assert_same(params(ma), params(mb))
    assert torch.equal(agent.log_alpha, restored.log_alpha)


def test_loading_a_state_of_another_config_raises() -> None:
    state = make_agent("cuprl").state_dict()
    with pytest.raises(CheckpointError, match="hidden_dim"):
        make_agent("cuprl", hidden_dim=16).load_state_dict(state)
    with pytest.raises(CheckpointError, match="not an agent state"):
        make_agent("cuprl").load_state_dict({"weights": 1})


# ---------------------------------------------------------------------- acting
class RgbOnly(Mapping):
    """An observation that fails the test if anything but rgb and pose is read."""

    def __init__(self, **items) -> None:
        self.items_ = items

    def __getitem__(self, key):
        if key not in ("rgb", "pose"):
            raise AssertionError(f"act read {key!r}")
        return self.items_[key]

    def __iter__(self):
        return iter(self.items_)

    def __len__(self) -> int:
        return len(self.items_)


@pytest.mark.parametrize("overrides", [{}, {"crop_size": CROP}, {"key_encoder": "separate"}])
def test_cuprl_acts_from_rgb_and_pose_without_touching_depth(overrides: dict) -> None:
    agent = make_agent("cuprl", **overrides)
    batch = batch_for(agent)
    agent.update(batch, 0)
    full = agent.act({"rgb": batch.rgb, "depth": batch.depth, "pose": batch.pose}, deterministic=True)
    guarded = agent.act(RgbOnly(rgb=batch.rgb, depth=batch.depth, pose=batch.pose), deterministic=True)
    without = agent.act({"rgb": batch.rgb, "pose": batch.pose}, deterministic=True)
    tensor_obs = TensorObs(batch.rgb, None, batch.pose, batch.rgb[:, -3:], None)
    assert torch.equal(full, guarded) and torch.equal(full, without)
    assert torch.equal(full, agent.act(tensor_obs, deterministic=True))
    assert full.shape == (B, ACT) and bool((full.abs() < 1).all())


def test_act_samples_from_the_agent_generator_and_is_deterministic_on_request() -> None:
    agent = make_agent("sac-cnn-prio")
    obs = {"depth": batch_for(agent).depth, "pose": batch_for(agent).pose}
    assert torch.equal(agent.act(obs, deterministic=True), agent.act(obs, deterministic=True))
    assert not torch.equal(agent.act(obs), agent.act(obs))
    with pytest.raises(ValueError, match="no 'depth'"):
        agent.act({"rgb": batch_for(agent).rgb, "pose": obs["pose"]})


# ---------------------------------------------------------------------- the averaged policy
@pytest.mark.parametrize("tau", [-0.1, 1.5, float("nan"), True])
def test_policy_average_tau_must_lie_in_the_unit_interval(tau) -> None:
    with pytest.raises(ConfigError, match="policy_average_tau"):
        tiny_config("sac", policy_average_tau=tau)


def test_without_averaging_the_policy_is_the_online_one() -> None:
    agent = make_agent("cuprl")
    assert agent.average_actor is None and agent.average_encoder is None
    assert agent.policy_networks() == (agent.critic.encoder, agent.actor)


@pytest.mark.parametrize("algo", ["cuprl", "sac"])
def test_the_averaged_policy_follows_a_naive_polyak_reference(algo: str) -> None:
    tau = 0.3
    agent = make_agent(algo, policy_average_tau=tau)
    encoder, actor = agent.policy_networks()
    assert encoder is agent.average_encoder and actor is agent.average_actor
    assert agent.policy_networks(averaged=False) == (agent.critic.encoder, agent.actor)
    assert not any(p.requires_grad for p in params(encoder, actor))
    reference = params(agent.critic.encoder, agent.actor)  # the average starts as a copy
    assert_same(reference, params(encoder, actor))
    batch = batch_for(agent)
    for step in range(6):
        agent.update(batch, step)
        if step % agent.cfg.actor_update_every == 0:  # an actor step: the average steps after it
            online = params(agent.critic.encoder, agent.actor)
            reference = [(1 - tau) * r + tau * o for r, o in zip(reference, online)]
    for got, want in zip(params(encoder, actor), reference):
        torch.testing.assert_close(got, want)
    assert any(not torch.equal(a, o) for a, o in zip(params(actor), params(agent.actor)))


@pytest.mark.parametrize("algo", ["cuprl", "sac"])
def test_deterministic_actions_come_from_the_average_and_samples_from_the_online_policy(algo: str) -> None:
    averaged, plain = make_agent(algo, policy_average_tau=0.3), make_agent(algo)
    batch = batch_for(plain)
    for step in range(4):
        assert averaged.update(batch, step) == plain.update(batch, step)  # the average changes no learning
    assert_same(params(averaged.critic, averaged.actor), params(plain.critic, plain.actor))
    obs = {"rgb": batch.rgb, "ranges": batch.ranges, "pose": batch.pose}
    assert torch.equal(averaged.act(obs), plain.act(obs))  # a sample: the online actor, the same draw
    deterministic = averaged.act(obs, deterministic=True)
    assert not torch.equal(deterministic, plain.act(obs, deterministic=True))
    plain.critic.encoder.load_state_dict(averaged.average_encoder.state_dict())
    plain.actor.load_state_dict(averaged.average_actor.state_dict())
    assert torch.equal(deterministic, plain.act(obs, deterministic=True))  # the average's tanh(mu)
    assert torch.equal(averaged.policy_labels(obs).action, deterministic)  # what a teacher teaches


def test_distillation_steps_the_averaged_policy_too() -> None:
    agent = make_agent("cuprl", policy_average_tau=0.5)
    batch = batch_for(agent)
    before = params(agent.average_actor)
    labels = PolicyLabels(torch.zeros(B, ACT), torch.zeros(B, ACT))
    agent.update(batch, 1, teacher=labels)  # an odd step: no SAC actor step, the behaviour-cloning one
    online = params(agent.actor)
    for got, old, new in zip(params(agent.average_actor), before, online):
        torch.testing.assert_close(got, 0.5 * old + 0.5 * new)


# ---------------------------------------------------------------------- the contrastive head
def test_contrastive_logits_and_loss_match_a_naive_reference() -> None:
    g = torch.Generator().manual_seed(0)
    q = torch.randn(6, 5, generator=g, dtype=torch.float64)
    k = torch.randn(6, 5, generator=g, dtype=torch.float64)
    W = torch.rand(5, 5, generator=g, dtype=torch.float64)
    naive = torch.empty(6, 6, dtype=torch.float64)
    for i in range(6):
        for j in range(6):
            naive[i, j] = sum(q[i, a] * W[a, b] * k[j, b] for a in range(5) for b in range(5))
        naive[i] -= naive[i].max()
    torch.testing.assert_close(contrastive_logits(q, k, W), naive)
    head = ContrastiveHead(5).double()
    head.W.data.copy_(W)
    loss, acc = head(q, k)
    expected = -sum(naive[i, i] - torch.logsumexp(naive[i], 0) for i in range(6)) / 6  # eq. 2, diagonal
    torch.testing.assert_close(loss, expected)
    assert float(acc) == pytest.approx(float((naive.argmax(1) == torch.arange(6)).double().mean()))


def test_cuprl_key_is_the_same_step_depth_replicated_through_the_target_encoder() -> None:
    agent = make_agent("cuprl")
    batch = batch_for(agent)
    _, next_obs, key = agent._training_views(batch, B)
    assert torch.equal(key, batch.depth)
    h_next, k = agent._target_and_key(next_obs, key)
    enc = agent.critic_target.encoder
    replicated = torch.stack([batch.depth[:, i] for i in range(3) for _ in range(3)], dim=1)
    torch.testing.assert_close(k, enc(replicated))
    torch.testing.assert_close(h_next, enc.forward_conv(batch.next_rgb))


def test_crops_reach_every_offset_and_match_slicing() -> None:
    g = torch.Generator().manual_seed(0)
    top, left = crop_offsets(4000, 10, 7, g, torch.device("cpu"))
    assert set(top.tolist()) == set(left.tolist()) == {0, 1, 2, 3}  # incl. the last one (CURL #11)
    x = torch.randint(0, 256, (5, 3, 10, 10), dtype=torch.uint8, generator=g)
    t, l_ = crop_offsets(5, 10, 7, g, torch.device("cpu"))
    out = crop(x, t, l_, 7)
    for i in range(5):
        assert torch.equal(out[i], x[i, :, t[i] : t[i] + 7, l_[i] : l_[i] + 7])
    assert random_crop(x, 7, g).shape == (5, 3, 7, 7)
    assert torch.equal(center_crop(x, 6), x[..., 2:8, 2:8])


# ---------------------------------------------------------------------- priorities and weights
def test_priorities_combine_abs_td_errors_without_sign_cancellation() -> None:
    agent = make_agent("sac-cnn-prio")
    with torch.no_grad():  # Q2 = −Q1 exactly, so δ2 = −δ1 when the target is 0
        for p1, p2 in zip(agent.critic.q1.parameters(), agent.critic.q2.parameters()):
            p2.copy_(p1)
        agent.critic.q2[-1].weight.neg_()
        agent.critic.q2[-1].bias.neg_()
        agent.critic.q1[-1].bias.fill_(0.5)
        agent.critic.q2[-1].bias.fill_(-0.5)
    batch = batch_for(agent, reward=torch.zeros(B), done=torch.ones(B))  # y = r = 0
    with torch.no_grad():
        q1, q2 = agent.critic(batch.depth, batch.pose, batch.action)
    assert torch.allclose(q1, -q2)
    _, td_abs = agent.update_with_priorities(batch, 1)
    torch.testing.assert_close(td_abs, q1.abs().reshape(-1))
    assert bool((td_abs > 0.01).all())  # a sign-cancelling |δ1 + δ2| / 2 would be 0 here


def test_update_writes_priorities_into_a_prioritized_buffer() -> None:
    agent = make_agent("cuprl")
    buffer = ReplayBuffer(ReplayConfig(capacity=64), (PX, PX), POSE, ACT, seed=0)
    g = torch.Generator().manual_seed(1)

    def obs():
        return {
            "rgb_frame": torch.randint(0, 256, (1, 3, PX, PX), dtype=torch.uint8, generator=g),
            "depth_frame": torch.randint(0, 256, (1, PX, PX), dtype=torch.uint8, generator=g),
            "pose": torch.randn(1, POSE, generator=g),
        }

    buffer.add(obs())
    for _ in range(12):
        no = torch.zeros(1, dtype=torch.bool)
        buffer.add(obs(), torch.rand(1, ACT, generator=g) * 2 - 1, torch.randn(1, generator=g), no, no)
    batch = buffer.sample(B)
    _, td_abs = copy.deepcopy(agent).update_with_priorities(batch, 0)
    agent.update(batch, 0, buffer=buffer)
    leaves = buffer.sampler.tree.leaves[batch.indices]
    expected = (td_abs.double() + buffer.cfg.eps).pow(buffer.cfg.alpha)
    torch.testing.assert_close(leaves, expected, rtol=1e-5, atol=1e-9)


def test_importance_weights_scale_the_critic_loss() -> None:
    g = torch.Generator().manual_seed(0)
    q1, q2, y = (torch.randn(B, 1, generator=g) for _ in range(3))
    ones = torch.ones(B)
    loss1, td1, td2 = critic_loss(q1, q2, y, ones)
    torch.testing.assert_close(loss1, ((q1 - y) ** 2).mean() + ((q2 - y) ** 2).mean())
    torch.testing.assert_close(critic_loss(q1, q2, y, 2 * ones)[0], 2 * loss1)
    w = torch.rand(B, generator=g)
    manual = (w[:, None] * (q1 - y) ** 2).mean() + (w[:, None] * (q2 - y) ** 2).mean()
    torch.testing.assert_close(critic_loss(q1, q2, y, w)[0], manual)
    assert torch.equal(td1, q1 - y) and torch.equal(td2, q2 - y)


def test_a_zero_weight_removes_a_sample_from_the_critic_gradient() -> None:
    # sac-cnn-prio: no contrastive term, so sample 0 reaches the encoder and Q heads only through its
    # weighted critic loss; with weight 0 its reward cannot matter.
    base = make_agent("sac-cnn-prio")
    batch = batch_for(base)
    w0 = batch.weights.clone()
    w0[0] = 0.0
    r_changed = batch.reward.clone()
    r_changed[0] += 100.0
    outcomes = []
    for weights in (w0, batch.weights):
        runs = []
        for reward in (batch.reward, r_changed):
            agent = copy.deepcopy(base)
            agent.update(dataclasses.replace(batch, weights=weights, reward=reward), step=1)
            runs.append(params(agent.critic))
        outcomes.append(all(torch.equal(a, b) for a, b in zip(*runs)))
    assert outcomes == [True, False]


def test_benchmark_update_reports_times_and_ratio() -> None:
    result = benchmark_update("cuprl", batch_size=4, image_size=PX, repeats=2, warmup=1, hidden_dim=16)
    assert result["update_s"] > 0 and result["encoder_pass_s"] > 0
    assert result["ratio"] == pytest.approx(result["update_s"] / result["encoder_pass_s"])
    assert result["device"].startswith("cpu")


# ---------------------------------------------------------------------- built from the env's spec
def test_for_spec_builds_the_agent_the_observation_feeds() -> None:
    from cuprl.envs.spec import ObservationSpec

    cfg = algorithm_config("cuprl", image_size=PX, frame_stack=3, hidden_dim=16)
    spec = ObservationSpec(frame_stack=3, height_px=PX, width_px=PX, rgb=True, depth=True, pose_dim=9)
    agent = Agent.for_spec(cfg, spec, seed=0)
    assert (agent.pose_dim, agent.action_dim) == (9, 3)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"depth": False}, "reads depth but the env's observation has none"),
        ({"frame_stack": 2}, "frame_stack=3 but the env's observation has 2"),
        ({"height_px": PX + 4, "width_px": PX + 4}, "image_size="),
    ],
)
def test_for_spec_refuses_an_observation_the_agent_cannot_read(change, message) -> None:
    import dataclasses

    from cuprl.envs.spec import ObservationSpec

    cfg = algorithm_config("cuprl", image_size=PX, frame_stack=3, hidden_dim=16)
    spec = ObservationSpec(frame_stack=3, height_px=PX, width_px=PX, rgb=True, depth=True, pose_dim=4)
    with pytest.raises(ConfigError, match=message):
        Agent.for_spec(cfg, dataclasses.replace(spec, **change))


def test_for_spec_checks_the_range_beams_of_the_state_agent() -> None:
    from cuprl.envs.spec import ObservationSpec

    spec = ObservationSpec(
        frame_stack=3, height_px=0, width_px=0, rgb=False, depth=False, pose_dim=4, range_beams=12
    )
    with pytest.raises(ConfigError, match="range_beams=20 but the env's observation has 12"):
        Agent.for_spec(algorithm_config("sac", hidden_dim=16), spec)
    assert Agent.for_spec(algorithm_config("sac", hidden_dim=16, range_beams=12), spec, seed=0).pose_dim == 4


# ---------------------------------------------------------------- the optimizer


def _adam_pair(seed: int = 0):
    from cuprl.agents.optim import FastAdam

    torch.manual_seed(seed)
    net = torch.nn.Sequential(torch.nn.Linear(5, 16), torch.nn.ReLU(), torch.nn.Linear(16, 2))
    twin = copy.deepcopy(net)
    ref = torch.optim.Adam(net.parameters(), lr=3e-3, betas=(0.5, 0.999), weight_decay=1e-4, fused=True)
    fast = FastAdam(twin.parameters(), lr=3e-3, betas=(0.5, 0.999), weight_decay=1e-4)
    return net, ref, twin, fast


def _adam_step(net, opt, x, skip_last: bool = False) -> None:
    opt.zero_grad(set_to_none=True)
    net(x).pow(2).mean().backward()
    if skip_last:  # a parameter without a gradient this step
        net[2].bias.grad = None
    opt.step()


def test_fast_adam_steps_exactly_as_torch_fused_adam_and_round_trips_its_state():
    net, ref, twin, fast = _adam_pair()
    g = torch.Generator().manual_seed(1)
    for i in range(6):
        x = torch.randn(8, 5, generator=g)
        for model, opt in ((net, ref), (twin, fast)):
            _adam_step(model, opt, x, skip_last=i == 3)
    for a, b in zip(net.parameters(), twin.parameters()):
        assert torch.equal(a, b)
    # A fresh optimizer loaded from the state goes on exactly as the original.
    from cuprl.agents.optim import FastAdam

    buf = io.BytesIO()
    torch.save(fast.state_dict(), buf)
    buf.seek(0)
    resumed_net = copy.deepcopy(twin)
    resumed = FastAdam(resumed_net.parameters(), lr=3e-3, betas=(0.5, 0.999), weight_decay=1e-4)
    resumed.load_state_dict(torch.load(buf))
    x = torch.randn(8, 5, generator=g)
    for model, opt in ((net, ref), (twin, fast), (resumed_net, resumed)):
        _adam_step(model, opt, x)
    for a, b, c in zip(net.parameters(), twin.parameters(), resumed_net.parameters()):
        assert torch.equal(a, b) and torch.equal(a, c)
    assert ref.state_dict()["state"].keys() == fast.state_dict()["state"].keys()
