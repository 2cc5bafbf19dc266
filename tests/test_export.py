"""Policy export (issue 6): ONNX / TorchScript vs PyTorch parity, the graph inputs, metadata, errors, CLI."""

from __future__ import annotations

import dataclasses
import json
import shutil
import sys
import zipfile

import numpy as np
import onnx
import pytest
import torch

from cuprl.agents import Agent, algorithm_config
from cuprl.bench.agent import synthetic_batch
from cuprl.cli import main
from cuprl.deploy import (
    POSE_COMPONENTS,
    ExportError,
    ParityError,
    PolicyGraph,
    check_export,
    export_run,
    load_policy,
    record_observations,
)
from cuprl.deploy.runtime import jit_quiet
from cuprl.errors import ActionError, CheckpointError, ConfigError
from cuprl.sim.dynamics import action_to_command
from cuprl.sim.task import POSE_MODES, TaskConfig
from cuprl.train import make_config, train

pytestmark = pytest.mark.usefixtures("one_torch_thread")

IMAGE_PX = 24  # the smallest size whose 84 % crop (20 px) still leaves the 4-conv trunk a 3x3 output
TINY = {
    "env.camera.width_px": IMAGE_PX,
    "env.camera.height_px": IMAGE_PX,
    "schedule.steps": 30,
    "schedule.random_steps": 10,
    "schedule.update_after_steps": 20,
    "schedule.eval_every_steps": 30,
    "schedule.eval_episodes": 1,
    "env.max_episode_steps": 25,
    "schedule.checkpoint_every_steps": 30,
    "schedule.log_every_steps": 30,
    "replay.capacity": 200,
    "agent.batch_size": 8,
    "agent.hidden_dim": 32,
}


def _train(algo: str, out):
    cfg = make_config("tiny", TINY, algo=algo, world="empty", seed=0, device="cpu")
    train(cfg, out, progress=False)
    return out


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Two tiny trained runs (RGB ``cuprl``, depth ``depth-cuprl`` with its centre crop) and their exports."""
    root = tmp_path_factory.mktemp("export")
    rgb, depth = _train("cuprl", root / "cuprl"), _train("depth-cuprl", root / "depth")
    return {
        "rgb": rgb,
        "depth": depth,
        "rgb_onnx": export_run(rgb, "onnx", root / "cuprl.onnx"),
        "rgb_ts": export_run(rgb, "torchscript", root / "cuprl.pt"),
        "depth_onnx": export_run(depth, "onnx", root / "depth.onnx"),
        "obs": record_observations(rgb),
    }


def _graph_inputs(path):
    model = onnx.load(str(path))
    shapes = {
        i.name: [d.dim_param or d.dim_value for d in i.type.tensor_type.shape.dim] for i in model.graph.input
    }
    dtypes = {
        i.name: onnx.helper.tensor_dtype_to_np_dtype(i.type.tensor_type.elem_type) for i in model.graph.input
    }
    return model, shapes, dtypes


# ---------------------------------------------------------------------- parity
def test_recorded_observations_cover_air_and_water(runs):
    obs = runs["obs"]
    assert set(obs["medium"]) == {"air", "water"}
    assert obs["rgb"].dtype == np.uint8 and obs["rgb"].shape[1:] == (9, IMAGE_PX, IMAGE_PX)
    assert len(obs["rgb"]) == len(obs["pose"]) == len(obs["medium"]) == 4 * 13


def test_onnx_runtime_actions_match_pytorch_on_recorded_observations(runs):
    diff = check_export(runs["rgb"], runs["rgb_onnx"], runs["obs"])
    assert 0.0 <= diff <= 1e-4


def test_torchscript_actions_match_pytorch_on_recorded_observations(runs):
    assert check_export(runs["rgb"], runs["rgb_ts"], runs["obs"]) <= 1e-4


def test_depth_policy_with_crop_matches_pytorch(runs):
    assert load_policy(runs["depth_onnx"]).metadata["crop"]["size_px"] == 20
    assert check_export(runs["depth"], runs["depth_onnx"]) <= 1e-4  # records its own observations


def test_changed_weights_fail_the_check(runs, tmp_path):
    """A file that no longer matches the run's checkpoint raises instead of reporting a difference."""
    run = tmp_path / "changed"
    shutil.copytree(runs["rgb"], run)
    state = torch.load(run / "checkpoint.pt", weights_only=False)
    state["agent"]["modules"]["actor"]["trunk.4.bias"] += 0.5
    torch.save(state, run / "checkpoint.pt")
    with pytest.raises(ParityError, match="differ from the PyTorch agent"):
        check_export(run, runs["rgb_onnx"], runs["obs"])


# ---------------------------------------------------------------------- the graph
def test_cuprl_onnx_graph_takes_rgb_and_pose_only(runs):
    model, shapes, dtypes = _graph_inputs(runs["rgb_onnx"])
    assert list(shapes) == ["rgb", "pose"]  # no depth input: CUPRL acts from RGB alone (paper §5)
    assert shapes["rgb"] == ["batch", 9, IMAGE_PX, IMAGE_PX] and shapes["pose"] == ["batch", 4]
    assert dtypes == {"rgb": np.uint8, "pose": np.float32}
    assert [o.name for o in model.graph.output] == ["action", "command"]


def test_exported_weights_are_the_actor_path_only(runs):
    """No critic Q heads, critic feature head or key encoder: only the conv trunk and the actor."""
    model = onnx.load(str(runs["rgb_onnx"]))
    onnx_params = {i.name for i in model.graph.initializer if "." in i.name}
    with jit_quiet():
        ts_params = {name for name, _ in torch.jit.load(str(runs["rgb_ts"])).named_parameters()}
    assert onnx_params == ts_params
    assert all(name.startswith(("encoder.convs.", "actor.")) for name in ts_params), sorted(ts_params)


def test_depth_algorithm_exports_a_depth_input(runs):
    _, shapes, dtypes = _graph_inputs(runs["depth_onnx"])
    assert list(shapes) == ["depth", "pose"]
    assert shapes["depth"] == ["batch", 3, IMAGE_PX, IMAGE_PX] and dtypes["depth"] == np.uint8


def test_the_graph_of_an_averaged_policy_acts_as_the_agent_does():
    """With ``policy_average_tau`` the export is the averaged policy, the one evaluation flies."""
    cfg = algorithm_config("cuprl", image_size=24, hidden_dim=32, feature_dim=16, num_filters=8, batch_size=8)
    agent = Agent(dataclasses.replace(cfg, policy_average_tau=0.5), pose_dim=4, action_dim=3, seed=0)
    batch = synthetic_batch(agent.cfg, 8, 4, 3, seed=0)
    for step in range(3):
        agent.update(batch, step)
    action, _ = PolicyGraph(agent)(batch.rgb, batch.pose)
    torch.testing.assert_close(action, agent.act({"rgb": batch.rgb, "pose": batch.pose}, deterministic=True))
    encoder, actor = agent.policy_networks(averaged=False)
    with torch.no_grad():
        online = actor(encoder.forward_conv(batch.rgb), batch.pose, compute_log_pi=False, sample=False)[0]
    assert not torch.allclose(action, online)  # not the online actor's


def test_state_policy_is_refused():
    agent = Agent(algorithm_config("sac", range_beams=0), pose_dim=4, action_dim=3, seed=0)
    with pytest.raises(ConfigError, match="only image policies"):
        PolicyGraph(agent)


# ---------------------------------------------------------------------- metadata and the runtime
def test_metadata_round_trips_in_both_formats(runs):
    onnx_meta, ts_meta = load_policy(runs["rgb_onnx"]).metadata, load_policy(runs["rgb_ts"]).metadata
    varying = ("export_format", "exported_at")
    assert {k: v for k, v in onnx_meta.items() if k not in varying} == {
        k: v for k, v in ts_meta.items() if k not in varying
    }
    assert (onnx_meta["export_format"], ts_meta["export_format"]) == ("onnx", "torchscript")
    raw = json.loads(onnx.load(str(runs["rgb_onnx"])).metadata_props[0].value)
    assert raw == onnx_meta
    with zipfile.ZipFile(runs["rgb_ts"]) as z:
        (name,) = [n for n in z.namelist() if n.endswith("extra/cuprl.json")]
        assert json.loads(z.read(name)) == ts_meta
    m = onnx_meta
    assert (m["algo"], m["policy_input"], m["image_size"], m["frame_stack"]) == ("cuprl", "rgb", IMAGE_PX, 3)
    assert (m["pose"], m["pose_dim"], m["control_dt_s"], m["crop"]) == ("paper", 4, 0.2, None)
    assert (m["train_world"], m["checkpoint_step"]) == ("empty", 30)
    assert [c["name"] for c in m["pose_definition"]["components"]] == [
        "d_t",
        "yaw_error",
        "pitch_to_goal",
        "z",
    ]
    assert [i["name"] for i in m["inputs"]] == ["rgb", "pose"]


def test_documented_action_mapping_equals_the_simulators(runs):
    policy = load_policy(runs["rgb_onnx"])
    action = np.random.default_rng(0).uniform(-1.5, 1.5, (200, 3)).astype(np.float32)
    sim = action_to_command(torch.from_numpy(action).clamp(-1, 1)).numpy()  # the simulator clips first
    np.testing.assert_allclose(policy.to_command(action), sim, atol=1e-6)
    np.testing.assert_allclose(policy.to_command(action[0]), sim[0], atol=1e-6)
    meta = policy.metadata["action"]
    assert meta["names"] == ["forward_speed", "yaw_rate", "vertical_speed"]
    assert meta["units"] == ["m/s", "rad/s", "m/s"]
    np.testing.assert_allclose([meta["low"], meta["high"]], [[0, -0.3, -0.3], [0.3, 0.3, 0.3]], atol=1e-12)


def test_graph_command_output_is_the_documented_mapping(runs):
    import onnxruntime as ort

    obs = runs["obs"]
    session = ort.InferenceSession(str(runs["rgb_onnx"]), providers=["CPUExecutionProvider"])
    action, command = session.run(None, {"rgb": obs["rgb"], "pose": obs["pose"]})
    np.testing.assert_allclose(command, load_policy(runs["rgb_onnx"]).to_command(action), atol=1e-6)


@pytest.mark.parametrize("fmt", ["rgb_onnx", "rgb_ts"])
def test_batched_and_single_observation_calls_agree(runs, fmt):
    policy, obs = load_policy(runs[fmt], num_threads=1), runs["obs"]
    batch = policy.act(obs["rgb"][:5], obs["pose"][:5])
    singles = np.stack([policy.act(obs["rgb"][i], obs["pose"][i]) for i in range(5)])
    assert batch.shape == (5, 3) and singles.shape == (5, 3) and batch.dtype == np.float32
    np.testing.assert_allclose(batch, singles, atol=1e-6)
    assert np.all(np.abs(batch) < 1.0)
    np.testing.assert_allclose(
        policy.act(obs["rgb"][0], obs["pose"][0].astype(np.float64)), batch[0], atol=1e-6
    )


def test_pose_components_cover_every_pose_mode():
    assert set(POSE_COMPONENTS) == set(POSE_MODES)
    for mode in POSE_MODES:
        assert len(POSE_COMPONENTS[mode]) == TaskConfig(pose=mode).pose_dim


# ---------------------------------------------------------------------- errors
def test_export_errors(runs, tmp_path):
    with pytest.raises(CheckpointError, match="no checkpoint"):
        export_run(tmp_path / "missing", "onnx", tmp_path / "p.onnx")
    with pytest.raises(ConfigError, match="choose one of onnx, torchscript"):
        export_run(runs["rgb"], "tflite", tmp_path / "p.tflite")
    with pytest.raises(ConfigError, match="name it p.pt"):
        export_run(runs["rgb"], "torchscript", tmp_path / "p.onnx")
    with pytest.raises(ExportError, match="was not exported from"):
        check_export(runs["depth"], runs["rgb_onnx"], runs["obs"])


def test_load_policy_errors(runs, tmp_path, monkeypatch):
    with pytest.raises(ExportError, match="no policy file"):
        load_policy(tmp_path / "missing.onnx")
    junk = tmp_path / "junk.onnx"
    junk.write_bytes(b"not a model at all")
    with pytest.raises(ExportError, match="neither TorchScript nor a loadable ONNX"):
        load_policy(junk)
    bare = tmp_path / "bare.onnx"
    model = onnx.load(str(runs["rgb_onnx"]))
    del model.metadata_props[:]
    onnx.save(model, str(bare))
    with pytest.raises(ExportError, match="not written by `cuprl export`"):
        load_policy(bare)
    zipped = tmp_path / "other.pt"
    with zipfile.ZipFile(zipped, "w") as z:
        z.writestr("hello.txt", "hi")
    with pytest.raises(ExportError, match="not a TorchScript module"):
        load_policy(zipped)
    monkeypatch.setitem(sys.modules, "onnxruntime", None)
    with pytest.raises(ConfigError, match=r"pip install 'cuprl\[export\]'"):
        load_policy(runs["rgb_onnx"])


def test_policy_input_errors(runs):
    policy, obs = load_policy(runs["rgb_ts"]), runs["obs"]
    with pytest.raises(ExportError, match="raw uint8"):
        policy.act(obs["rgb"][0].astype(np.float32) / 255, obs["pose"][0])
    with pytest.raises(ExportError, match=r"expected \(9, 24, 24\)"):
        policy.act(obs["rgb"][0, :3], obs["pose"][0])
    with pytest.raises(ExportError, match="pose has shape"):
        policy.act(obs["rgb"][:2], obs["pose"][:3])
    with pytest.raises(ExportError, match="NaN"):
        policy.act(obs["rgb"][0], np.full(4, np.nan, np.float32))
    with pytest.raises(ActionError, match="NaN"):
        policy.to_command(np.array([0.0, np.nan, 0.0]))
    with pytest.raises(ActionError, match="shape"):
        policy.to_command(np.zeros(4))


# ---------------------------------------------------------------------- command line
def test_cli_export_writes_checks_and_reports(runs, tmp_path, capsys):
    out = tmp_path / "cli" / "policy.onnx"
    assert main(["export", "--run", str(runs["rgb"]), "--format", "onnx", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert f"wrote {out}" in text and "parity: max |action - PyTorch|" in text and "in water" in text
    assert load_policy(out).metadata["algo"] == "cuprl"
    ts = tmp_path / "policy.pt"
    assert (
        main(["export", "--run", str(runs["rgb"]), "--format", "torchscript", "--out", str(ts), "--no-check"])
        == 0
    )
    assert "parity" not in capsys.readouterr().out and ts.is_file()
    assert main(["export", "--run", str(tmp_path / "nope"), "--format", "onnx", "--out", str(out)]) == 2
    assert "no checkpoint" in capsys.readouterr().err
