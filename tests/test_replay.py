"""Replay: frame-once storage against a naive stacked-observation oracle, the samplers against closed forms.

The oracle drives the env's own frame stack (:func:`cuprl.envs.huauv_nav._push_frame`) over random
episodes with next-step autoreset and keeps every transition in full; the buffer must rebuild exactly
those transitions from its single frames.
"""

from __future__ import annotations

import io
import math
from dataclasses import dataclass

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from cuprl.config import from_dict
from cuprl.envs.huauv_nav import TensorObs, _push_frame
from cuprl.envs.spec import ObservationSpec
from cuprl.errors import CheckpointError, ConfigError
from cuprl.replay import (
    PrioritizedSampler,
    ReplayBuffer,
    ReplayConfig,
    SumTree,
    UniformSampler,
    bytes_needed,
    bytes_per_transition,
    combine_td_errors,
)

HW = (8, 8)
POSE, ACT = 4, 3
DEVICES = [
    "cpu",
    pytest.param("cuda", marks=pytest.mark.skipif(not torch.cuda.is_available(), reason="no GPU")),
]


# ---------------------------------------------------------------------- the oracle
@dataclass
class Transition:
    rgb: np.ndarray
    depth: np.ndarray
    pose: np.ndarray
    action: np.ndarray
    reward: float
    terminated: bool
    truncated: bool
    next_rgb: np.ndarray
    next_depth: np.ndarray
    next_pose: np.ndarray
    first_step: int  # the env step at which the observation's episode began


class FakeVecEnv:
    """Random frames, random episode ends, Gymnasium next-step autoreset, and the env's own stacking.

    Frame pixels carry the episode number in channel 0 row 0 (for the boundary checks); the rest is noise.
    """

    def __init__(self, num_envs: int, k: int, seed: int, p_term: float, p_trunc: float) -> None:
        self.n, self.k = num_envs, k
        self.rng = np.random.default_rng(seed)
        self.p_term, self.p_trunc = p_term, p_trunc
        self.episode = np.zeros(num_envs, dtype=np.int64)
        self.ended = np.zeros(num_envs, dtype=bool)
        self.rgb = self.depth = None

    def _obs(self, reset: np.ndarray) -> TensorObs:
        h, w = HW
        rgb = torch.from_numpy(self.rng.integers(0, 256, (self.n, 3, h, w), dtype=np.uint8))
        depth = torch.from_numpy(self.rng.integers(0, 256, (self.n, 1, h, w), dtype=np.uint8))
        rgb[:, 0, 0] = torch.from_numpy(self.episode % 256).to(torch.uint8)[:, None]
        depth[:, 0, 0] = torch.from_numpy(self.episode % 256).to(torch.uint8)[:, None]
        pose = torch.from_numpy(self.rng.normal(size=(self.n, POSE)).astype(np.float32))
        mask = torch.from_numpy(reset)
        self.rgb = _push_frame(self.rgb, rgb, mask, self.k)
        self.depth = _push_frame(self.depth, depth, mask, self.k)
        return TensorObs(self.rgb, self.depth, pose, rgb, depth)

    def reset(self) -> TensorObs:
        self.ended[:] = False
        return self._obs(np.ones(self.n, dtype=bool))

    def step(self, action: torch.Tensor):
        reset = self.ended.copy()
        self.episode += reset
        terminated = (self.rng.random(self.n) < self.p_term) & ~reset
        truncated = (self.rng.random(self.n) < self.p_trunc) & ~reset & ~terminated
        reward = np.where(reset, 0.0, self.rng.normal(size=self.n)).astype(np.float32)
        self.ended = terminated | truncated
        obs = self._obs(reset)
        return obs, torch.from_numpy(reward), torch.from_numpy(terminated), torch.from_numpy(truncated), reset


def run(buffer: ReplayBuffer, steps: int, seed: int, p_term=0.15, p_trunc=0.1) -> dict:
    """Drive ``buffer`` for ``steps`` env steps; the oracle: every transition by (env, step of next obs)."""
    n, k = buffer.num_envs, buffer.cfg.frame_stack
    env = FakeVecEnv(n, k, seed, p_term, p_trunc)
    gen = torch.Generator().manual_seed(seed)
    obs = env.reset()
    buffer.add(obs)
    first = np.zeros(n, dtype=np.int64)
    naive = {}
    for t in range(1, steps):
        action = torch.rand(n, ACT, generator=gen) * 2 - 1
        nxt, reward, term, trunc, reset = env.step(action)
        buffer.add(nxt, action, reward, term, trunc)
        for i in range(n):
            if reset[i]:
                first[i] = t
                continue
            naive[(i, t)] = Transition(
                obs.rgb[i].numpy(),
                obs.depth[i].numpy(),
                obs.pose[i].numpy(),
                action[i].numpy(),
                float(reward[i]),
                bool(term[i]),
                bool(trunc[i]),
                nxt.rgb[i].numpy(),
                nxt.depth[i].numpy(),
                nxt.pose[i].numpy(),
                int(first[i]),
            )
        obs = nxt
    return naive


def expected_keys(naive: dict, steps: int, c: int, k: int) -> set:
    """Transitions still complete in a ring of c slots per env: all their frames are retained."""
    oldest = max(0, steps - c)
    return {
        key for key, tr in naive.items() if key[1] - 1 >= oldest and max(tr.first_step, key[1] - k) >= oldest
    }


def valid_indices(buffer: ReplayBuffer) -> torch.Tensor:
    return buffer.sampler.valid.nonzero().squeeze(1)


def check_against_oracle(buffer: ReplayBuffer, naive: dict, steps: int) -> None:
    c, k = buffer.capacity_per_env, buffer.cfg.frame_stack
    idx = valid_indices(buffer)
    env, step = buffer.locate(idx)
    keys = list(zip(env.tolist(), step.tolist()))
    assert set(keys) == expected_keys(naive, steps, c, k)
    assert len(buffer) == len(keys)
    if not keys:
        return
    batch = buffer.get(idx)
    ref = [naive[key] for key in keys]

    def stacked(name):
        return np.stack([getattr(tr, name) for tr in ref])

    if buffer.cfg.store_rgb:
        np.testing.assert_array_equal(batch.rgb.cpu().numpy(), stacked("rgb"))
        np.testing.assert_array_equal(batch.next_rgb.cpu().numpy(), stacked("next_rgb"))
    else:
        assert batch.rgb is None and batch.next_rgb is None
    if buffer.cfg.store_depth:
        np.testing.assert_array_equal(batch.depth.cpu().numpy(), stacked("depth"))
        np.testing.assert_array_equal(batch.next_depth.cpu().numpy(), stacked("next_depth"))
    else:
        assert batch.depth is None and batch.next_depth is None
    np.testing.assert_array_equal(batch.pose.cpu().numpy(), stacked("pose"))
    np.testing.assert_array_equal(batch.next_pose.cpu().numpy(), stacked("next_pose"))
    np.testing.assert_array_equal(batch.action.cpu().numpy(), stacked("action"))
    np.testing.assert_array_equal(batch.reward.cpu().numpy(), stacked("reward").astype(np.float32))
    np.testing.assert_array_equal(batch.done.cpu().numpy(), stacked("terminated").astype(np.float32))
    np.testing.assert_array_equal(batch.truncated.cpu().numpy(), stacked("truncated"))


def make(capacity=64, num_envs=2, device="cpu", seed=0, **cfg) -> ReplayBuffer:
    return ReplayBuffer(ReplayConfig(capacity=capacity, **cfg), HW, POSE, ACT, num_envs, device, seed)


# ---------------------------------------------------------------------- storage and writer
@settings(max_examples=40, deadline=None)
@given(
    num_envs=st.integers(1, 3),
    k=st.integers(1, 4),
    extra=st.integers(1, 10),
    steps=st.integers(1, 45),
    p_end=st.sampled_from([0.0, 0.1, 0.4]),
    prioritized=st.booleans(),
    seed=st.integers(0, 2**16),
)
def test_frame_once_reconstruction_equals_naive_stacking(num_envs, k, extra, steps, p_end, prioritized, seed):
    c = k + extra  # small rings: most examples wrap around
    buffer = make(c * num_envs, num_envs, frame_stack=k, prioritized=prioritized)
    naive = run(buffer, steps, seed, p_term=p_end, p_trunc=p_end)
    check_against_oracle(buffer, naive, steps)


@pytest.mark.parametrize("store_rgb, store_depth", [(False, True), (True, False), (False, False)])
def test_disabled_modalities_are_not_stored_and_the_rest_still_matches(store_rgb, store_depth):
    buffer = make(30, 3, store_rgb=store_rgb, store_depth=store_depth)
    naive = run(buffer, 25, seed=3)
    check_against_oracle(buffer, naive, 25)
    assert (buffer.storage.rgb is None) != store_rgb and (buffer.storage.depth is None) != store_depth


@pytest.mark.parametrize("device", DEVICES)
def test_reconstruction_wraps_around_the_ring_on_each_device(device):
    buffer = make(capacity=24, num_envs=3, device=device)
    naive = run(buffer, 50, seed=11)  # eight slots per env, written six times over
    check_against_oracle(buffer, naive, 50)


def test_stack_never_crosses_episode_start():
    buffer = make(capacity=200, num_envs=3)
    run(buffer, 80, seed=5, p_term=0.3, p_trunc=0.2)  # many short episodes
    batch = buffer.get(valid_indices(buffer))
    episode_of_frames = batch.rgb_frames[:, :, 0, 0, 0]  # (B, k + 1): the episode stamp of every frame
    assert (episode_of_frames == episode_of_frames[:, :1]).all()
    assert (batch.depth_frames[:, :, 0, 0] == episode_of_frames).all()


def scripted(buffer: ReplayBuffer, ends: dict[int, str], steps: int, first: int = 0) -> None:
    """One env; frame value = env step; ``ends[t]`` = 'term' / 'trunc' ends the episode at step t."""
    h, w = HW
    ended = ends.get(first - 1) is not None
    for t in range(first, first + steps):
        frame = torch.full((1, 3, h, w), t, dtype=torch.uint8)
        obs = {"rgb_frame": frame, "depth_frame": frame[:, :1], "pose": torch.full((1, POSE), float(t))}
        if t == 0:
            buffer.add(obs)
            continue
        event = ends.get(t)
        reward = torch.tensor([0.0 if ended else float(t)])
        buffer.add(
            obs,
            torch.zeros(1, ACT),
            reward,
            torch.tensor([event == "term"]),
            torch.tensor([event == "trunc"]),
        )
        ended = event is not None


def batch_at(buffer: ReplayBuffer, step: int):
    idx = valid_indices(buffer)
    _env, steps = buffer.locate(idx)
    hit = idx[steps == step]
    return buffer.get(hit) if hit.numel() else None


def test_truncated_step_keeps_the_true_final_observation_and_is_not_done():
    buffer = make(capacity=50, num_envs=1)
    scripted(buffer, {3: "trunc", 7: "term"}, 10)
    trunc = batch_at(buffer, 3)
    assert trunc.rgb[0, ::3, 0, 0].tolist() == [0, 1, 2]
    assert trunc.next_rgb[0, ::3, 0, 0].tolist() == [1, 2, 3]  # the final observation, not the reset's
    assert trunc.next_pose[0, 0] == 3.0
    assert trunc.done.tolist() == [0.0] and trunc.truncated.tolist() == [True]
    term = batch_at(buffer, 7)
    assert term.done.tolist() == [1.0] and term.truncated.tolist() == [False]
    assert term.rgb[0, ::3, 0, 0].tolist() == [4, 5, 6]
    assert batch_at(buffer, 6).rgb[0, ::3, 0, 0].tolist() == [4, 4, 5]  # the episode began at step 4


def test_no_transition_spans_an_autoreset():
    buffer = make(capacity=50, num_envs=1)
    scripted(buffer, {3: "trunc", 7: "term"}, 10)
    _env, steps = buffer.locate(valid_indices(buffer))
    assert sorted(steps.tolist()) == [1, 2, 3, 5, 6, 7, 9]  # steps 4 and 8 are the reset steps
    first = batch_at(buffer, 5)
    assert first.rgb[0, ::3, 0, 0].tolist() == [4, 4, 4]  # reset padding, as the env's frame stack


def test_the_oldest_slots_expire_when_their_stack_is_overwritten():
    buffer = make(capacity=6, num_envs=1)  # k = 3, six slots
    scripted(buffer, {}, 9)  # steps 3..8 retained; obs 3 and 4 would need steps 1 and 2
    _env, steps = buffer.locate(valid_indices(buffer))
    assert sorted(steps.tolist()) == [6, 7, 8]


def test_first_add_must_be_a_reset_and_steps_come_whole():
    buffer = make()
    obs = FakeVecEnv(2, 3, 0, 0, 0).reset()
    with pytest.raises(ValueError, match="reset"):
        buffer.add(
            obs, torch.zeros(2, ACT), torch.zeros(2), torch.zeros(2, dtype=bool), torch.zeros(2, dtype=bool)
        )
    with pytest.raises(ValueError, match="together"):
        buffer.add(obs, torch.zeros(2, ACT))
    with pytest.raises(ValueError, match="shape"):
        buffer.add(TensorObs(obs.rgb, obs.depth, obs.pose[:1], obs.rgb_frame, obs.depth_frame))
    with pytest.raises(RuntimeError, match="no complete transition"):
        buffer.sample(4)


def test_sample_into_out_reuses_the_frame_memory_and_matches_get():
    buffer = make(capacity=80, num_envs=2)
    run(buffer, 40, seed=2)
    first = buffer.sample(16)
    ptr = first.rgb_frames.data_ptr()
    second = buffer.sample(16, out=first)
    assert second.rgb_frames.data_ptr() == ptr
    again = buffer.get(second.indices)
    assert torch.equal(second.rgb, again.rgb) and torch.equal(second.next_depth, again.next_depth)
    assert second.rgb.shape == (16, 9, *HW) and second.depth.shape == (16, 3, *HW)


def test_real_vector_env_stacks_are_rebuilt_exactly():
    from cuprl.envs.huauv_nav import HUAUVNavVectorEnv

    env = HUAUVNavVectorEnv(num_envs=2, world="empty", image_size=8, max_episode_steps=3)
    buffer = ReplayBuffer.for_env(ReplayConfig(capacity=64), env, seed=0)
    from_numpy = ReplayBuffer.for_env(ReplayConfig(capacity=64), env, seed=0)  # fed by the NumPy API
    obs, _ = env.reset_tensor(seed=1)
    buffer.add(obs)
    from_numpy.add(env._to_numpy(obs))
    seen, gen = [obs], torch.Generator().manual_seed(0)
    for _ in range(9):
        action = torch.rand(2, 3, generator=gen) * 2 - 1
        obs, reward, terminated, truncated, _ = env.step_tensor(action)
        buffer.add(obs, action, reward, terminated, truncated)
        from_numpy.add(
            env._to_numpy(obs),
            action.numpy(),
            reward.numpy().astype(np.float64),
            terminated.numpy(),
            truncated.numpy(),
        )
        seen.append(obs)
    for name, mine in buffer.storage.state_dict().items():
        assert torch.equal(mine, from_numpy.storage.state_dict()[name]), name
    idx = valid_indices(buffer)
    env_i, step = buffer.locate(idx)
    batch = buffer.get(idx)
    for j, (i, t) in enumerate(zip(env_i.tolist(), step.tolist())):
        assert torch.equal(batch.rgb[j], seen[t - 1].rgb[i]) and torch.equal(
            batch.next_rgb[j], seen[t].rgb[i]
        )
        assert torch.equal(batch.depth[j], seen[t - 1].depth[i])
        assert torch.equal(batch.next_pose[j], seen[t].pose[i])
    assert len(buffer) > 0


def test_for_spec_rejects_a_different_frame_stack():
    spec = ObservationSpec(frame_stack=4, height_px=8, width_px=8, rgb=False, depth=True, pose_dim=4)
    with pytest.raises(ConfigError, match="frame_stack=3 but the env stacks 4"):
        ReplayBuffer.for_spec(ReplayConfig(store_rgb=False), spec, num_envs=1)


def test_for_spec_rejects_frames_the_observation_lacks():
    spec = ObservationSpec(frame_stack=3, height_px=0, width_px=0, rgb=False, depth=False, pose_dim=4)
    with pytest.raises(ConfigError, match="stores rgb and depth frames but the env's observation has none"):
        ReplayBuffer.for_spec(ReplayConfig(), spec, num_envs=1)


def test_for_spec_shapes_the_buffer_from_the_spec():
    spec = ObservationSpec(
        frame_stack=2, height_px=6, width_px=5, rgb=True, depth=False, pose_dim=9, range_beams=7, action_dim=3
    )
    buffer = ReplayBuffer.for_spec(ReplayConfig(frame_stack=2, store_depth=False), spec, num_envs=3)
    assert (buffer.image_hw, buffer.pose_dim, buffer.ranges_dim, buffer.num_envs) == ((6, 5), 9, 7, 3)


# ---------------------------------------------------------------------- samplers
def chi_square_limit(df: int, z: float = 3.29) -> float:
    """Upper 0.05 % quantile of chi-square(df), Wilson-Hilferty."""
    return df * (1 - 2 / (9 * df) + z * math.sqrt(2 / (9 * df))) ** 3


def frequencies(sampler, draws: int, batch: int, seed: int = 0) -> np.ndarray:
    gen = torch.Generator().manual_seed(seed)
    counts = torch.zeros(sampler.capacity, dtype=torch.int64)
    for _ in range(draws // batch):
        idx, _w = sampler.sample(batch, gen)
        counts += torch.bincount(idx, minlength=sampler.capacity)
    return counts.numpy()


def chi_square(counts: np.ndarray, probs: np.ndarray) -> float:
    expected = counts.sum() * probs
    live = probs > 0
    assert counts[~live].sum() == 0  # nothing outside the support
    return float((((counts - expected) ** 2)[live] / expected[live]).sum())


def test_sampling_frequencies_follow_priority_to_the_alpha():
    sampler = PrioritizedSampler(24, alpha=0.6)
    sampler.add(torch.arange(20))  # four empty slots
    td = torch.from_numpy(np.random.default_rng(0).exponential(size=20))
    sampler.update_priorities(torch.arange(20), td)
    p = np.zeros(24)
    p[:20] = (td.numpy() + sampler.eps) ** 0.6
    probs = p / p.sum()
    np.testing.assert_allclose(sampler.probabilities.numpy(), probs, rtol=1e-12)
    counts = frequencies(sampler, 64_000, 64)
    assert chi_square(counts, probs) < chi_square_limit(19)


def test_alpha_zero_is_exactly_uniform():
    sampler = PrioritizedSampler(16, alpha=0.0)
    sampler.add(torch.arange(12))
    sampler.update_priorities(torch.arange(12), torch.linspace(0, 50, 12))
    probs = sampler.probabilities.numpy()
    assert (probs[:12] == probs[0]).all() and (probs[12:] == 0).all()
    assert sampler.tree.leaves[:12].eq(1.0).all()
    idx, weights = sampler.sample(32, torch.Generator().manual_seed(0))
    assert weights.eq(1.0).all()
    counts = frequencies(sampler, 24_000, 48)
    assert chi_square(counts, np.r_[np.full(12, 1 / 12), np.zeros(4)]) < chi_square_limit(11)


def test_uniform_sampler_draws_only_valid_items_evenly():
    sampler = UniformSampler(10)
    sampler.add(torch.arange(10), torch.arange(10) % 3 != 0)
    counts = frequencies(sampler, 30_000, 100)
    probs = np.where(np.arange(10) % 3 != 0, 1 / 6, 0.0)
    assert chi_square(counts, probs) < chi_square_limit(5)


@pytest.mark.parametrize("gap", [20, 2])
def test_uniform_sampler_draws_below_its_bound_evenly_whether_most_or_few_draws_hit(gap):
    # Slots from 40 up were never filled; every gap-th slot below is an episode start (no item). With
    # gap 20 nearly every draw below the bound hits an item; with gap 2 half miss, and the sampler lists
    # the items instead: both must give each item the same frequency, and nothing else any.
    sampler = UniformSampler(64)
    sampler.add(torch.arange(40), torch.arange(40) % gap != 0)
    assert sampler.bound == 40
    slots = np.arange(64)
    live = (slots < 40) & (slots % gap != 0)
    counts = frequencies(sampler, 40_000, 64)
    assert chi_square(counts, live / live.sum()) < chi_square_limit(int(live.sum()) - 1)


def test_uniform_sampler_keeps_its_bound_through_a_save_and_load():
    sampler = UniformSampler(16)
    sampler.add(torch.arange(6))
    again = UniformSampler(16)
    again.load_state_dict(sampler.state_dict())
    assert again.bound >= 6 and UniformSampler(16).bound == 0
    idx, _ = again.sample(500, torch.Generator().manual_seed(0))
    assert idx.max() < 6 and set(idx.tolist()) == set(range(6))


def test_importance_weights_match_the_formula_and_beta_anneals():
    sampler = PrioritizedSampler(32, alpha=0.6, beta0=0.4, beta_steps=10)
    sampler.add(torch.arange(30))
    sampler.update_priorities(
        torch.arange(30), torch.rand(30, generator=torch.Generator().manual_seed(1)) * 4
    )
    gen = torch.Generator().manual_seed(2)
    for call in range(14):
        beta = min(1.0, 0.4 + 0.6 * call / 10)
        assert sampler.beta == pytest.approx(beta)
        idx, weights = sampler.sample(16, gen)
        w = (30 * sampler.probabilities[idx]) ** -beta
        torch.testing.assert_close(weights, (w / w.max()).float())
    assert sampler.beta == 1.0


def test_new_transition_enters_at_max_priority():
    sampler = PrioritizedSampler(8, alpha=0.5)
    sampler.add(torch.tensor([0]))
    assert sampler.tree.leaves[0] == 1.0  # the first item: 1.0, not 0 (ref-code defect)
    sampler.add(torch.tensor([1, 2]))
    sampler.update_priorities(torch.tensor([0, 1, 2]), torch.tensor([-9.0, 0.2, 0.1]))  # |δ| + ε
    top = (9.0 + sampler.eps) ** 0.5
    assert sampler.tree.leaves[0].item() == pytest.approx(top, rel=1e-12)
    sampler.update_priorities(torch.tensor([0]), torch.tensor([0.05]))  # the running max stays
    sampler.add(torch.tensor([3]))
    assert sampler.tree.leaves[3].item() == pytest.approx(top, rel=1e-12)  # not a constant 1.0


def test_buffer_adds_new_transitions_at_the_running_max_priority():
    buffer = make(capacity=40, num_envs=2)
    run(buffer, 6, seed=0, p_term=0, p_trunc=0)
    batch = buffer.sample(8)
    buffer.update_priorities(batch.indices, torch.full((8,), 7.0), batch.sampled_at)
    run_more = FakeVecEnv(2, 3, 1, 0, 0).reset()
    buffer.add(
        run_more, torch.zeros(2, ACT), torch.zeros(2), torch.zeros(2, dtype=bool), torch.zeros(2, dtype=bool)
    )
    newest = torch.tensor([6 * 2, 6 * 2 + 1])
    torch.testing.assert_close(
        buffer.sampler.tree.leaves[newest], torch.full((2,), (7.0 + 1e-6) ** 0.6, dtype=torch.float64)
    )


def test_priority_adds_eps_after_abs_and_twin_errors_do_not_cancel():
    combined = combine_td_errors(torch.tensor([2.0, -1.0]), torch.tensor([-2.0, -3.0]))
    assert combined.tolist() == [2.0, 2.0]
    sampler = PrioritizedSampler(4, alpha=1.0, eps=0.01)
    sampler.add(torch.arange(4))
    sampler.update_priorities(torch.arange(4), torch.tensor([-0.5, 0.0, 0.5, -2.0]))
    torch.testing.assert_close(
        sampler.tree.leaves, torch.tensor([0.51, 0.01, 0.51, 2.01], dtype=torch.float64)
    )


@settings(max_examples=25, deadline=None)
@given(capacity=st.integers(1, 300), rounds=st.integers(1, 6), seed=st.integers(0, 2**16))
def test_sum_tree_total_equals_the_sum_of_leaves_after_random_updates(capacity, rounds, seed):
    tree = SumTree(capacity)
    gen = torch.Generator().manual_seed(seed)
    leaves = torch.zeros(capacity, dtype=torch.float64)
    for _ in range(rounds):
        m = int(torch.randint(1, 2 * capacity + 1, (1,), generator=gen))
        idx = torch.randint(0, capacity, (m,), generator=gen).unique()  # unique: the written value is known
        val = torch.rand(idx.numel(), generator=gen, dtype=torch.float64) * (
            torch.rand(idx.numel(), generator=gen) > 0.3
        )
        tree.update(idx, val)
        leaves[idx] = val
    assert torch.equal(tree.leaves, leaves)
    assert tree.total.item() == pytest.approx(leaves.sum().item(), rel=1e-12, abs=1e-12)
    nodes, top = tree.nodes, tree.num_leaves
    internal = torch.arange(1, top)
    torch.testing.assert_close(
        nodes[internal], nodes[2 * internal] + nodes[2 * internal + 1], rtol=1e-12, atol=0
    )
    if leaves.sum() > 0:  # find() agrees with a cumulative-sum search and never picks an empty leaf
        mass = torch.rand(64, generator=gen, dtype=torch.float64) * tree.total
        found = tree.find(mass)
        assert (leaves[found] > 0).all()
        cum = torch.cumsum(leaves, 0)
        ref = torch.searchsorted(cum, mass, right=True).clamp(max=capacity - 1)
        lower = torch.where(ref > 0, cum[(ref - 1).clamp(min=0)], 0.0)
        far = torch.minimum((cum[ref] - mass).abs(), (mass - lower).abs()) > 1e-9 * tree.total  # off edges
        assert torch.equal(found[far], ref[far])


def test_sampler_never_returns_removed_items_and_skips_their_priority_updates():
    sampler = PrioritizedSampler(10)
    sampler.add(torch.arange(10))
    sampler.remove(torch.arange(10), torch.arange(10) >= 5)
    sampler.update_priorities(torch.tensor([7]), torch.tensor([100.0]))
    assert sampler.tree.leaves[5:].eq(0).all() and sampler.max_priority.item() == 1.0
    counts = frequencies(sampler, 2000, 50)
    assert counts[5:].sum() == 0 and (counts[:5] > 0).all()


def test_late_priority_update_skips_transitions_overwritten_since_sampling():
    buffer = make(capacity=8, num_envs=1)
    scripted(buffer, {}, 8)  # steps 0..7 in slots 0..7
    batch = buffer.get(valid_indices(buffer))  # steps 1..7
    scripted(buffer, {}, 4, first=8)  # steps 9..11 now sit in slots 1..3 as new items
    buffer.update_priorities(batch.indices, torch.full((len(batch),), 5.0), batch.sampled_at)
    leaves = buffer.sampler.tree.leaves
    assert leaves[1:4].eq(1.0).all()  # the new items keep their entry priority
    assert leaves[4:7].eq(0.0).all()  # expired: their stacks reach overwritten frames
    assert leaves[7].item() == pytest.approx((5.0 + 1e-6) ** 0.6)


# ---------------------------------------------------------------------- checkpoints, config, memory
@pytest.mark.parametrize("prioritized", [True, False])
def test_state_dict_round_trip_repeats_the_sample_sequence(prioritized):
    original = make(capacity=60, num_envs=2, seed=4, prioritized=prioritized)
    run(original, 30, seed=8)
    for _ in range(3):
        batch = original.sample(10)
        original.update_priorities(batch.indices, torch.rand(10), batch.sampled_at)
    blob = io.BytesIO()
    torch.save(original.state_dict(), blob)
    blob.seek(0)
    restored = make(capacity=60, num_envs=2, seed=99, prioritized=prioritized)
    restored.load_state_dict(torch.load(blob, weights_only=True))
    assert len(restored) == len(original)
    for _ in range(4):
        a, b = original.sample(10), restored.sample(10)
        assert torch.equal(a.indices, b.indices) and torch.equal(a.weights, b.weights)
        assert torch.equal(a.rgb, b.rgb) and torch.equal(a.next_depth, b.next_depth)
        td = torch.rand(10)
        original.update_priorities(a.indices, td, a.sampled_at)
        restored.update_priorities(b.indices, td, b.sampled_at)


def test_load_state_dict_rejects_another_configuration():
    state = make(capacity=60).state_dict()
    with pytest.raises(CheckpointError, match="config"):
        make(capacity=62).load_state_dict(state)
    with pytest.raises(CheckpointError):
        make(capacity=60).load_state_dict({"storage": {}})


def test_config_rejects_unknown_keys_and_bad_values():
    assert from_dict(ReplayConfig, {"capacity": 500, "prioritized": False}).capacity == 500
    with pytest.raises(ConfigError, match="alpha"):
        from_dict(ReplayConfig, {"alhpa": 0.5})
    for bad in (
        {"capacity": 0},
        {"alpha": -1.0},
        {"beta0": 1.5},
        {"eps": 0.0},
        {"frame_stack": 2.5},
        {"store_rgb": 1},
    ):
        with pytest.raises(ConfigError):
            from_dict(ReplayConfig, bad)
    with pytest.raises(ConfigError, match="slots per env"):
        make(capacity=6, num_envs=3)


def test_memory_check_raises_config_error_for_an_impossible_capacity():
    with pytest.raises(ConfigError, match=r"needs .* available .*capacity"):
        ReplayBuffer(ReplayConfig(capacity=10**9), (100, 100), POSE)


def test_bytes_per_transition_stores_each_frame_once():
    cfg = ReplayConfig()
    per = bytes_per_transition(cfg, (100, 100), POSE)
    assert 40_000 < per <= 45_000
    depth_only = bytes_per_transition(ReplayConfig(store_rgb=False, prioritized=False), (100, 100), POSE)
    assert depth_only < 10_100
    buffer = make(capacity=64, num_envs=2)
    allocated = buffer.storage.nbytes + buffer.sampler.tree.nodes.nbytes + buffer.sampler.valid.nbytes
    assert bytes_needed(buffer.cfg, HW, POSE, ACT, 2) == allocated


# ---------------------------------------------------------------------- n-step returns
@settings(max_examples=30, deadline=None)
@given(
    num_envs=st.integers(1, 3),
    k=st.integers(1, 3),
    n_step=st.integers(2, 5),
    extra=st.integers(1, 10),
    steps=st.integers(2, 40),
    p_end=st.sampled_from([0.0, 0.15, 0.4]),
    seed=st.integers(0, 2**16),
    frames=st.booleans(),
)
def test_n_step_returns_equal_the_naive_sum_over_the_episode(
    num_envs, k, n_step, extra, steps, p_end, seed, frames
):
    """``frames=False``: a state agent's replay (no images stored) takes its own path to the slots."""
    gamma = 0.9
    c = k + extra
    buffer = make(
        c * num_envs,
        num_envs,
        frame_stack=k,
        n_step=n_step,
        discount=gamma,
        prioritized=False,
        store_rgb=frames,
        store_depth=frames,
    )
    naive = run(buffer, steps, seed, p_term=p_end, p_trunc=p_end)
    idx = valid_indices(buffer)
    if not idx.numel():
        return
    env, step = buffer.locate(idx)
    batch = buffer.get(idx)
    for row, (i, t) in enumerate(zip(env.tolist(), step.tolist())):
        first = naive[(i, t)]
        total, factor, last = first.reward, gamma, first
        for j in range(1, n_step):
            nxt = naive.get((i, t + j))
            if last.terminated or last.truncated or nxt is None:  # episode over, or not stored yet
                break
            total += factor * nxt.reward
            factor *= gamma
            last = nxt
        assert batch.reward[row].item() == pytest.approx(total, rel=1e-5, abs=1e-5)
        assert batch.discount[row].item() == pytest.approx(factor, rel=1e-6)
        assert batch.done[row].item() == float(last.terminated)
        assert bool(batch.truncated[row]) == last.truncated
        np.testing.assert_array_equal(batch.pose[row].numpy(), first.pose)
        np.testing.assert_array_equal(batch.next_pose[row].numpy(), last.next_pose)
        if frames:
            np.testing.assert_array_equal(batch.rgb[row].numpy(), first.rgb)
            np.testing.assert_array_equal(batch.next_rgb[row].numpy(), last.next_rgb)
            np.testing.assert_array_equal(batch.next_depth[row].numpy(), last.next_depth)
        else:
            assert batch.rgb_frames is None and batch.depth_frames is None


def test_one_step_batches_carry_no_discount():
    buffer = make(64, 2)
    run(buffer, 10, 0)
    batch = buffer.sample(4)
    assert batch.discount is None and batch.rgb.shape[1] == 3 * buffer.cfg.frame_stack
