"""Closed loop over real ROS 1 topics: a real ``roscore`` on loopback, ``cuprl ros-sim`` and
``cuprl ros-node`` as subprocesses, and a recorder subscribed to their topics.

Checked: commands arrive at the control rate and within the action limits, the vehicle moves, the node
commands zero velocity while the simulator is frozen (stale inputs) and resumes after, and its last command
on shutdown is zero; with a briefly trained policy, that it closes the distance to the goal. Skips, with
the reason, where ROS 1 is not installed (``bash scripts/install_ros.sh`` installs it).
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import shutil
import signal
import socket
import subprocess
import sys
import textwrap
import time
import xmlrpc.client
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from cuprl.ros import _rospy, contract

ROS_OK, ROS_WHY = _rospy.available()
ROSCORE = shutil.which("roscore")
pytestmark = pytest.mark.skipif(
    not (ROS_OK and ROSCORE),
    reason="ROS 1 is not installed here "
    f"({ROS_WHY or 'no roscore on PATH'}); install it with: bash scripts/install_ros.sh",
)

_SCRIPT = Path(sys.executable).with_name("cuprl")  # the venv's console script
CUPRL = [str(_SCRIPT)] if _SCRIPT.exists() else [sys.executable, "-m", "cuprl.cli"]
WORLD, GOAL = "empty", (-2.5, 2.5, -0.5)  # the air-water goal of the empty world
RATE_HZ = 5.0  # 1 / the 0.2 s control period of the tiny preset
LIMITS = {"lx": (0.0, 0.3), "az": (-0.3, 0.3), "lz": (-0.3, 0.3)}

RECORDER = textwrap.dedent(
    """
    import json, sys, time
    from cuprl.ros import _rospy, contract, topics
    ros = _rospy.load()
    out = open(sys.argv[1], "a", buffering=1)
    def write(topic, **values):
        out.write(json.dumps({"topic": topic, "t": time.time(), **values}) + "\\n")
    def on_cmd(m):
        lin, ang = m.linear, m.angular
        write("cmd", lx=lin.x, ly=lin.y, lz=lin.z, ax=ang.x, ay=ang.y, az=ang.z)
    def on_odom(m):
        p = m.pose.pose.position
        write("odom", x=p.x, y=p.y, z=p.z)
    ros.rospy.init_node("cuprl_test_recorder")
    ros.rospy.Subscriber(topics.CMD_VEL_TOPIC, ros.geometry_msgs.Twist, on_cmd)
    ros.rospy.Subscriber(topics.ODOM_TOPIC, ros.nav_msgs.Odometry, on_odom)
    ros.rospy.Subscriber("/cuprl_policy/status", ros.std_msgs.String, lambda m: write("status", data=m.data))
    write("ready")
    ros.rospy.spin()
    """
)


# ---------------------------------------------------------------------- processes
def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Processes:
    """The subprocesses a test starts, each in its own session; all stopped on exit, even on failure."""

    def __init__(self, env: dict[str, str], logs: Path) -> None:
        self.env, self.logs, self.procs = env, logs, {}

    def start(self, name: str, argv: list[str]) -> subprocess.Popen:
        log = open(self.logs / f"{name}.log", "w")  # noqa: SIM115 (closed with the process)
        proc = subprocess.Popen(
            argv, env=self.env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True
        )
        self.procs[name] = (proc, log)
        return proc

    def stop(self, name: str, timeout_s: float = 10.0) -> int | None:
        """SIGINT (as Ctrl-C), then SIGKILL to the process's own group if it has not exited."""
        proc, log = self.procs.pop(name)
        with contextlib.suppress(ProcessLookupError):
            if proc.poll() is None:
                os.kill(proc.pid, signal.SIGCONT)  # a frozen process cannot handle SIGINT
                os.kill(proc.pid, signal.SIGINT)
        try:
            proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(5.0)
        log.close()
        return proc.returncode

    def log(self, name: str) -> str:
        return (self.logs / f"{name}.log").read_text(errors="replace")

    def close(self) -> None:
        for name in reversed(list(self.procs)):
            self.stop(name, timeout_s=5.0)


@pytest.fixture
def ros(tmp_path):
    """A fresh roscore on a free loopback port; yields the processes, with the ROS environment set."""
    port = _free_port()
    env = dict(os.environ)
    env.update(
        ROS_MASTER_URI=f"http://127.0.0.1:{port}",
        ROS_IP="127.0.0.1",
        ROS_HOME=str(tmp_path / "ros_home"),
        ROS_LOG_DIR=str(tmp_path / "ros_log"),
        OMP_NUM_THREADS="1",
        PYTHONUNBUFFERED="1",
    )
    procs = Processes(env, tmp_path)
    try:
        procs.start("roscore", [ROSCORE, "-p", str(port)])
        master = xmlrpc.client.ServerProxy(env["ROS_MASTER_URI"])
        deadline = time.monotonic() + 30.0
        while True:
            try:
                if master.getPid("/cuprl_test")[0] == 1:
                    break
            except OSError:
                pass
            if time.monotonic() > deadline:
                pytest.fail(f"roscore did not come up within 30 s:\n{procs.log('roscore')}")
            time.sleep(0.2)
        yield procs
    finally:
        procs.close()


def _records(path: Path) -> list[dict]:
    if not path.exists():
        return []
    lines = path.read_text().splitlines()
    return [json.loads(line) for line in lines if line.endswith("}")]


def _wait_for(path: Path, predicate, procs: Processes, what: str, timeout_s: float = 90.0) -> float:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        for rec in _records(path):
            if predicate(rec):
                return rec["t"]
        for name, (proc, _) in procs.procs.items():
            if proc.poll() is not None:
                pytest.fail(
                    f"{name} exited with {proc.returncode} while waiting for {what}:\n{procs.log(name)}"
                )
        time.sleep(0.2)
    logs = "\n".join(f"--- {n}\n{procs.log(n)[-3000:]}" for n in procs.procs)
    pytest.fail(f"timed out after {timeout_s} s waiting for {what}\n{logs}")


def run_closed_loop(
    procs: Processes, tmp_path: Path, make_model: Callable[[], Path], image_size: int, acting_s: float
) -> dict:
    """ros-sim + ros-node + recorder; act for ``acting_s``, freeze the sim 1.5 s, resume 2 s, stop the node.

    ``make_model`` runs while the recorder and the simulator start. Returns the recorded messages split by
    topic, with the phase times (wall clock, s).
    """
    t0 = time.time()
    rec_file = tmp_path / "recorded.jsonl"
    script = tmp_path / "recorder.py"
    script.write_text(RECORDER)
    procs.start("recorder", [sys.executable, str(script), str(rec_file)])
    sim = procs.start(
        "ros-sim",
        [*CUPRL, "ros-sim", "--world", WORLD, "--image-size", str(image_size), "--dynamics", "kinematic"],
    )
    model = make_model()
    _wait_for(rec_file, lambda r: r["topic"] == "ready", procs, "the recorder")
    procs.start("ros-node", [*CUPRL, "ros-node", "--model", str(model)])  # the goal comes from the topic
    t_acting = _wait_for(rec_file, lambda r: r.get("data") == "acting", procs, "the node to act")
    print(f"closed loop: the node acted {t_acting - t0:.1f} s after the recorder started")
    time.sleep(acting_s)
    t_freeze = time.time()
    os.kill(sim.pid, signal.SIGSTOP)  # images and odometry stop: the node must stop the vehicle
    time.sleep(1.5)
    t_thaw = time.time()
    os.kill(sim.pid, signal.SIGCONT)
    time.sleep(2.0)
    t_shutdown = time.time()
    node_rc = procs.stop("ros-node")
    time.sleep(0.5)
    procs.stop("recorder")
    by_topic: dict[str, list[dict]] = {"cmd": [], "odom": [], "status": []}
    for rec in _records(rec_file):
        by_topic.setdefault(rec["topic"], []).append(rec)
    return dict(
        by_topic, t_acting=t_acting, t_freeze=t_freeze, t_thaw=t_thaw, t_shutdown=t_shutdown, node_rc=node_rc
    )


def between(records: list[dict], t0: float, t1: float) -> list[dict]:
    return [r for r in records if t0 <= r["t"] < t1]


def distance_to_goal(odom: dict) -> float:
    return math.dist((odom["x"], odom["y"], odom["z"]), GOAL)


# ---------------------------------------------------------------------- models
def train_and_export(tmp_path: Path, steps: int) -> Path:
    """``cuprl train --preset tiny`` on the empty world for ``steps``, exported to ONNX."""
    run_dir, model = tmp_path / "run", tmp_path / "policy.onnx"
    env = dict(os.environ, OMP_NUM_THREADS="1")
    train = [*CUPRL, "train", "--algo", "cuprl", "--world", WORLD, "--preset", "tiny", "--steps", str(steps)]
    subprocess.run([*train, "--out", str(run_dir), "--threads", "1", "--no-progress"], env=env, check=True)
    from cuprl.deploy import export_run

    export_run(run_dir, "onnx", model)
    return model


# ---------------------------------------------------------------------- tests
def test_closed_loop_commands_at_control_rate_within_limits_and_stops_safely(ros, tmp_path):
    # One random step, no update: an untrained actor; it still drives (action ~0: forward ~0.15 m/s).
    rec = run_closed_loop(ros, tmp_path, lambda: train_and_export(tmp_path, 1), image_size=32, acting_s=5.0)
    cmds, odom = rec["cmd"], rec["odom"]

    acting = between(cmds, rec["t_acting"], rec["t_freeze"])
    span = rec["t_freeze"] - rec["t_acting"]
    rate = len(acting) / span
    gaps = np.diff([c["t"] for c in acting])
    print(
        f"cmd_vel: {rate:.2f} Hz over {span:.1f} s; gaps median {np.median(gaps):.3f}, max {gaps.max():.3f} s"
    )
    assert 0.85 * RATE_HZ <= rate <= 1.15 * RATE_HZ
    assert np.median(gaps) == pytest.approx(1.0 / RATE_HZ, rel=0.15)

    for c in cmds:  # every command, stopped or not, within the action limits of the simulator
        for key, (lo, hi) in LIMITS.items():
            assert lo - 1e-6 <= c[key] <= hi + 1e-6, c
        assert c["ly"] == c["ax"] == c["ay"] == 0.0
    assert any(c["lx"] > 0.01 for c in acting)

    moved = between(odom, rec["t_acting"], rec["t_freeze"])
    start, end = moved[0], moved[-1]
    assert math.dist((start["x"], start["y"], start["z"]), (end["x"], end["y"], end["z"])) > 0.2

    # Frozen simulator: at most 0.5 s (stale) + one control period (+ slack) later, only zero commands.
    frozen = between(cmds, rec["t_freeze"] + 0.5 + 0.2 + 0.25, rec["t_thaw"])
    assert len(frozen) >= 2, "the node must keep publishing (zeros) while its inputs are stale"
    assert all(c["lx"] == c["lz"] == c["az"] == 0.0 for c in frozen), frozen
    assert any(s["data"] in (contract.STALE_IMAGE, contract.STALE_ODOM) for s in rec["status"])
    resumed = between(cmds, rec["t_thaw"] + 1.0, rec["t_shutdown"])
    assert any(c["lx"] > 0.01 for c in resumed), "the node must act again once the inputs are fresh"

    # Shutdown (SIGINT): the node exits cleanly and its last command is zero velocity.
    assert rec["node_rc"] == 0
    last = [c for c in cmds if c["t"] >= rec["t_shutdown"]]
    assert last and last[-1]["lx"] == last[-1]["lz"] == last[-1]["az"] == 0.0


TRAINED_POLICY = os.environ.get("CUPRL_ROS_POLICY")  # an exported model to use instead of the session's


def test_briefly_trained_policy_closes_the_distance_to_the_goal(ros, tmp_path, cpu_cuprl_run):
    # cpu_cuprl_run (tests/conftest.py): cuprl, cpu preset, 32 000 steps on empty, shared with
    # tests/test_learning.py. Measured with the earlier tiny 3000-step run: 8.12 -> 6.49 m in 10 s (not
    # re-measured with this one; the assertion below is unchanged).
    def model() -> Path:
        from cuprl.deploy import export_run

        if TRAINED_POLICY:
            return Path(TRAINED_POLICY)
        return export_run(cpu_cuprl_run, "onnx", tmp_path / "policy.onnx")

    rec = run_closed_loop(ros, tmp_path, model, image_size=32, acting_s=10.0)
    acting = between(rec["odom"], rec["t_acting"], rec["t_freeze"])
    first, last = distance_to_goal(acting[0]), distance_to_goal(acting[-1])
    span = acting[-1]["t"] - acting[0]["t"]
    print(f"distance to the goal: {first:.2f} -> {last:.2f} m in {span:.1f} s")
    # At most 0.3 m/s: 3 m in 10 s. An untrained actor from this start drifts away (+0.6 m in 10 s).
    assert first - last > 1.0
