"""Privileged training (issue 15): the asymmetric critic (``cuprl-priv``), DrQ's random shift, and
distillation from a state teacher (DAgger in the training loop); the deployed actor reads no
privileged input."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import onnx
import pytest
import torch
import torch.nn.functional as F
from hypothesis import given, settings
from hypothesis import strategies as st

from cuprl.agents import Agent, algorithm_config
from cuprl.agents.contrastive import shift
from cuprl.agents.sac import PolicyLabels
from cuprl.bench.agent import synthetic_batch
from cuprl.cli import main
from cuprl.deploy import export_run
from cuprl.errors import CheckpointError, ConfigError, ShapeError
from cuprl.train import make_config, train
from cuprl.train.config import TeacherConfig
from cuprl.train.teacher import Teacher

pytestmark = pytest.mark.usefixtures("one_torch_thread")

SMALL = {"image_size": 16, "hidden_dim": 32, "num_conv_layers": 1, "num_filters": 8, "batch_size": 16}
TINY = {
    "env.camera.width_px": 16,
    "env.camera.height_px": 16,
    "schedule.random_steps": 10,
    "schedule.update_after_steps": 20,
    "schedule.eval_every_steps": 40,
    "schedule.eval_episodes": 1,
    "env.max_episode_steps": 25,
    "schedule.checkpoint_every_steps": 40,
    "schedule.log_every_steps": 20,
    "replay.capacity": 200,
    "agent.batch_size": 8,
    "agent.hidden_dim": 32,
}


def _agent(algo: str = "cuprl-priv", **kw) -> Agent:
    return Agent(algorithm_config(algo, **{**SMALL, **kw}), pose_dim=4, action_dim=3, seed=0)


# ---------------------------------------------------------------------- asymmetric critic
def test_privileged_critic_reads_the_ranges_and_the_actor_does_not():
    agent = _agent()
    assert agent.critic.privileged_dim == 20 and agent.critic_target.privileged_dim == 20
    first = agent.critic.q1[0].in_features
    assert first == agent.critic.encoder.feature_dim + 4 + 3 + 20
    plain = _agent("cuprl")
    assert plain.critic.privileged_dim == 0
    # The actor has the same shape as plain cuprl's: the deployed policy is unchanged.
    shapes = {n: p.shape for n, p in agent.actor.named_parameters()}
    assert shapes == {n: p.shape for n, p in plain.actor.named_parameters()}
    batch = synthetic_batch(agent.cfg, 16)
    action = agent.act({"rgb": batch.rgb, "pose": batch.pose}, deterministic=True)  # no ranges needed
    assert action.shape == (16, 3)


def test_privileged_critic_q_depends_on_the_ranges():
    agent = _agent()
    batch = synthetic_batch(agent.cfg, 16)
    z = agent.critic.encoder(batch.rgb)
    scale = 1 / agent.cfg.range_max_m
    q_a, _ = agent.critic.q(z, batch.pose, batch.action, batch.ranges * scale)
    q_b, _ = agent.critic.q(z, batch.pose, batch.action, batch.next_ranges * scale)
    assert not torch.allclose(q_a, q_b)


def test_privileged_update_runs_and_needs_ranges():
    agent = _agent()
    batch = synthetic_batch(agent.cfg, 16)
    metrics = agent.update(batch, 0)
    assert np.isfinite(list(metrics.values())).all() and "train/actor_loss" in metrics
    with pytest.raises(ShapeError, match="ranges"):
        agent.update(dataclasses.replace(batch, ranges=None), 1)


def test_privileged_critic_config_errors():
    with pytest.raises(ConfigError, match="privileged_critic"):
        algorithm_config("cuprl", privileged_critic=True)
    with pytest.raises(ConfigError, match="range_beams >= 1"):
        algorithm_config("cuprl-priv", range_beams=0)
    with pytest.raises(ConfigError, match="derived|follows from"):
        make_config("tiny", {"agent.privileged_critic": True}, algo="cuprl")


def test_priv_run_trains_with_ranges_and_exports_rgb_and_pose_only(tmp_path):
    cfg = make_config("tiny", TINY, algo="cuprl-priv", world="empty", steps=40, seed=0, device="cpu")
    assert cfg.env_config().range_sensor.enabled and not cfg.env_config(evaluation=True).range_sensor.enabled
    run = tmp_path / "priv"
    train(cfg, run, progress=False)
    path = export_run(run, "onnx", tmp_path / "priv.onnx")
    model = onnx.load(str(path))
    assert [i.name for i in model.graph.input] == ["rgb", "pose"]  # no ranges, no depth
    params = {i.name for i in model.graph.initializer if "." in i.name}
    assert params and all(n.startswith(("encoder.convs.", "actor.")) for n in params), sorted(params)


# ---------------------------------------------------------------------- DrQ shift
def _reference_shift(x: torch.Tensor, dy: int, dx: int, pad: int) -> torch.Tensor:
    """DrQ's definition: replicate-pad by ``pad``, then the H x W window at (pad + dy, pad + dx)."""
    h, w = x.shape[-2:]
    padded = F.pad(x.float(), (pad, pad, pad, pad), mode="replicate")
    return padded[..., pad + dy : pad + dy + h, pad + dx : pad + dx + w].to(x.dtype)


@settings(max_examples=40, deadline=None)
@given(
    c=st.integers(1, 4),
    h=st.integers(3, 12),
    pad=st.integers(1, 4),
    data=st.data(),
)
def test_shift_matches_pad_then_crop(c, h, pad, data):
    b = 3
    x = torch.randint(0, 256, (b, c, h, h + 1), dtype=torch.uint8, generator=torch.Generator().manual_seed(h))
    top = torch.tensor(data.draw(st.lists(st.integers(0, 2 * pad), min_size=b, max_size=b)))
    left = torch.tensor(data.draw(st.lists(st.integers(0, 2 * pad), min_size=b, max_size=b)))
    out = shift(x, top, left, pad)
    assert out.dtype == torch.uint8 and out.shape == x.shape
    for i in range(b):
        ref = _reference_shift(x[i : i + 1], int(top[i]) - pad, int(left[i]) - pad, pad)
        assert torch.equal(out[i : i + 1], ref)
    centre = torch.full((b,), pad)
    assert torch.equal(shift(x, centre, centre, pad), x)


def test_shift_keeps_the_rgb_depth_pair_aligned():
    agent = _agent("cuprl", augment="shift", shift_px=3)
    batch = synthetic_batch(agent.cfg, 8)
    batch = dataclasses.replace(batch, depth=batch.rgb[:, 0::3].clone())  # depth = each frame's red
    obs, next_obs, key = agent._training_views(batch, 8)
    assert torch.equal(obs[:, 0::3], key)  # one shift for the query and its key
    assert not torch.equal(obs, batch.rgb)
    assert agent.update(batch, 0)["train/critic_loss"] >= 0


def test_augment_config_errors():
    with pytest.raises(ConfigError, match="augment"):
        algorithm_config("cuprl", augment="rotate")
    with pytest.raises(ConfigError, match="image inputs"):
        algorithm_config("sac", augment="shift")


# ---------------------------------------------------------------------- distillation
def test_bc_update_imitates_the_teacher_and_holds_alpha():
    agent = _agent("cuprl", contrastive_weight=0.0)
    batch = synthetic_batch(agent.cfg, 16)
    g = torch.Generator().manual_seed(5)
    labels = PolicyLabels(torch.rand(16, 3, generator=g) * 1.6 - 0.8, torch.full((16, 3), -3.0))
    alpha = agent.alpha.item()
    conv = [p.detach().clone() for p in agent.critic.encoder.convs.parameters()]
    losses = [agent.update(batch, i, teacher=labels)["train/bc_loss"] for i in range(60)]
    assert losses[-1] < 0.2 * losses[0]
    assert agent.alpha.item() == alpha  # α is held while the teacher teaches
    assert any(not torch.equal(a, b) for a, b in zip(conv, agent.critic.encoder.convs.parameters()))
    mu = agent.act({"rgb": batch.rgb, "pose": batch.pose}, deterministic=True)
    assert (mu - labels.action).abs().mean() < 0.15


def test_bc_gradient_reaches_the_encoder():
    """The behaviour-cloning term alone gives the conv trunk a gradient (the SAC actor loss never does)."""
    agent = _agent("sac-cnn-prio", image_size=16)
    batch = synthetic_batch(agent.cfg, 16)
    labels = PolicyLabels(torch.zeros(16, 3), torch.zeros(16, 3))
    h = agent.critic.encoder.forward_conv(batch.depth)
    bc, _ = agent._bc_loss(h, batch.pose, labels)
    bc.backward()
    assert any(p.grad is not None and p.grad.abs().sum() > 0 for p in agent.critic.encoder.convs.parameters())


def test_agent_checkpoint_without_the_new_keys_loads():
    agent = _agent("cuprl")
    state = agent.state_dict()
    for key in ("privileged_critic", "augment", "shift_px", "bc_weight"):
        del state["config"][key]
    _agent("cuprl").load_state_dict(state)


@pytest.fixture(scope="module")
def teacher_run(tmp_path_factory):
    """A tiny state sac run on pool4 (what teaches; its skill does not matter here)."""
    out = tmp_path_factory.mktemp("teacher") / "sac"
    cfg = make_config("tiny", TINY, algo="sac", world="pool4", steps=40, seed=0, device="cpu")
    train(cfg, out, progress=False)
    return out


def test_teacher_config_errors(teacher_run):
    with pytest.raises(ConfigError, match="mix_start"):
        TeacherConfig(run="x", mix_start=1.5)
    with pytest.raises(ConfigError, match="bc_steps"):
        TeacherConfig(run="x", bc_steps=0)
    with pytest.raises(ConfigError, match="unknown key"):
        make_config("tiny", {"teacher.mix": 1}, algo="cuprl")
    with pytest.raises(ConfigError, match="image algorithm"):
        make_config("tiny", {"teacher.run": str(teacher_run)}, algo="sac")
    student = make_config("tiny", {**TINY, "teacher.run": str(teacher_run)}, algo="cuprl", world="pool4")
    with pytest.raises(ConfigError, match="env.task.pose"):
        ref9 = make_config("tiny", {**TINY, "env.task.pose": "ref9"}, algo="cuprl", world="pool4")
        Teacher(student.teacher, ref9, torch.device("cpu"))
    with pytest.raises(ConfigError, match="env.range_sensor.elevations_deg"):
        rows = make_config(
            "tiny", {**TINY, "env.range_sensor.elevations_deg": [-20.0, 0.0]}, algo="cuprl", world="pool4"
        )
        Teacher(student.teacher, rows, torch.device("cpu"))
    with pytest.raises(ConfigError, match="env.range_sensor.rays_per_beam"):
        rays = make_config("tiny", {**TINY, "env.range_sensor.rays_per_beam": 3}, algo="cuprl", world="pool4")
        Teacher(student.teacher, rays, torch.device("cpu"))
    with pytest.raises(CheckpointError):
        Teacher(TeacherConfig(run=str(teacher_run.parent / "none")), student, torch.device("cpu"))


def test_dagger_mixture_follows_beta(teacher_run):
    student = make_config("tiny", {**TINY, "teacher.run": str(teacher_run)}, algo="cuprl", world="pool4")
    teacher = Teacher(TeacherConfig(run=str(teacher_run), mix_steps=100, bc_steps=50), student, "cpu")
    assert teacher.mix_probability(0) == 1.0 and teacher.mix_probability(50) == 0.5
    assert teacher.mix_probability(200) == 0.0
    assert teacher.teaching(49) and not teacher.teaching(50)
    g = torch.Generator().manual_seed(0)
    obs = {"pose": torch.randn(64, 4), "ranges": torch.rand(64, 20) * 10}
    student_action = torch.full((64, 3), 0.99)
    mixed = teacher.mix(student_action, obs, 0, g)
    assert torch.equal(mixed, teacher.labels(obs).action)  # β = 1: the teacher flies
    assert torch.equal(teacher.mix(student_action, obs, 100, g), student_action)  # β = 0
    half = teacher.mix(student_action, obs, 50, g)
    from_teacher = (half != student_action).any(dim=1).float().mean().item()
    assert 0.25 < from_teacher < 0.75


def test_distilled_run_logs_bc_and_records_the_teacher(teacher_run, tmp_path, capsys):
    out = tmp_path / "student"
    argv = ["train", "--algo", "cuprl", "--world", "pool4", "--preset", "tiny", "--steps", "40"]
    argv += ["--out", str(out), "--teacher", str(teacher_run), "--no-progress", "--device", "cpu"]
    argv += [f"--set={k}={v}" for k, v in TINY.items()]
    argv += ["--set", "teacher.bc_steps=30", "--set", "teacher.mix_steps=20"]
    assert main(argv) == 0
    saved = json.loads((out / "config.json").read_text())
    assert saved["teacher"]["run"] == str(teacher_run.resolve()) and saved["teacher"]["bc_steps"] == 30
    rows = (out / "metrics.csv").read_text().splitlines()
    header = rows[0].split(",")
    assert "train/bc_loss" in header and "train/teacher_mix" in header
    last = dict(zip(header, rows[-1].split(",")))
    assert last["step"] == "40"
    # After bc_steps the student learns with SAC again: its actor loss is logged in the last row.
    assert last["train/actor_loss"] != ""
    capsys.readouterr()
    # --teacher with --resume is refused (the run's config.json has it).
    assert main(["train", "--resume", str(out), "--teacher", str(teacher_run)]) == 2
    assert "--teacher" in capsys.readouterr().err
