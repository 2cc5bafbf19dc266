"""``cuprl demo``: train a small CUPRL agent on a CPU, evaluate it, and write a report with animations.

What it writes under ``--out`` (default ``out/demo/``), in order::

    run/                        ``cuprl train``: ``cuprl`` with the ``cpu`` preset on ``empty``
    run/eval/empty_<scenario>/  ``cuprl evaluate`` in both scenarios, a GIF of episode 0 in ``videos/``
    baseline/empty_<scenario>/  the same evaluation of :class:`ScriptedPilot`, a hand-written baseline
    report/report.md            the demo's summary, GIFs, baseline and world views, then ``cuprl report``
    report/figures/             its PNGs and GIFs
    demo.json                   what the demo owns in ``--out`` (a rerun replaces it) and its numbers

The ``cpu`` preset learns in minutes on a CPU (32 px images, small networks, 16 envs, 3-step returns,
one update per 16 env steps with the env step overlapped; see docs/results.md); 32 000 steps are far
from the paper's ~800 000, and the report says what was measured, nothing more.

:class:`ScriptedPilot` sees only what an agent sees: the pose vector ``[d_t, yaw error, pitch to goal,
z]`` and the newest depth image. It turns towards the goal, climbs or dives towards the goal's height,
and steers through the nearest gap in the depth image that is wide enough for the vehicle.
"""

from __future__ import annotations

import json
import math
import shutil
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from cuprl.errors import ConfigError
from cuprl.sim.world import SCENARIOS

# Controller gains and margins (ours): hand-tuned on `pool4` air-water, where they arrive for seeds 0-2
# with both dynamics models; the same pilot collides or times out on most pool4-test / maze runs.
YAW_GAIN_RAD = 0.2
"""Yaw-rate action saturates when the heading error exceeds this, rad."""
VERTICAL_GAIN_M = 0.4
"""Vertical action saturates when the height error exceeds this, m."""
AVOID_RANGE_M = 2.0
"""Obstacles nearer than this (and nearer than the goal) make the pilot look for a gap, m."""
BODY_MARGIN_M = 1.0
"""Half width a gap must leave on each side of the ray the vehicle follows, m (collision at 0.62 m)."""
HOLD_STEPS = 22
"""Steps the pilot keeps from turning back towards an obstacle it has lost from view (~1.3 m at full
speed): the camera sees only +-38 deg, so an obstacle being passed leaves the image before it is behind."""


class ScriptedPilot:
    """A hand-written controller: goal seeking from the pose vector, gap following in the depth image.

    It sees what an agent sees (the pose vector and the newest depth frame) and keeps a little memory:
    the side it is passing an obstacle on, for :data:`HOLD_STEPS` steps, so that it does not turn back
    into the obstacle once it is out of view.

    Args:
        hfov_rad: the camera's horizontal field of view.
    """

    def __init__(self, hfov_rad: float) -> None:
        self.hfov_rad = hfov_rad
        self._side = 0.0  # +1: passing an obstacle on our right (we went left), -1: on our left
        self._hold = 0

    def __call__(self, pose: np.ndarray, depth_m: np.ndarray) -> np.ndarray:
        """The action for one step.

        Args:
            pose: (4,) the paper's pose vector [d_t m, yaw error rad (+ = goal to the left), pitch to goal
                rad (+ = goal above), z m].
            depth_m: (H, W) depth in m along the optical axis; invalid or out-of-range pixels are inf.

        Returns:
            (3,) float32 action in [-1, 1]: [forward, yaw rate, vertical].
        """
        dist, yaw_err, pitch = float(pose[0]), float(pose[1]), float(pose[2])
        dz, dh = dist * math.sin(pitch), dist * math.cos(pitch)
        vertical = float(np.clip(dz / VERTICAL_GAIN_M, -1.0, 1.0))
        heading, avoiding = self._free_heading(yaw_err, dh, depth_m)
        if heading is None:  # boxed in: stop and turn, always to the same side, until a gap opens
            if not self._side:
                w = depth_m.shape[1]
                far = np.minimum(depth_m, AVOID_RANGE_M * 2)
                self._side = 1.0 if far[:, : w // 2].mean() >= far[:, w // 2 :].mean() else -1.0
            self._hold = HOLD_STEPS
            return np.array([-1.0, self._side, vertical], np.float32)
        if avoiding:
            self._side, self._hold = math.copysign(1.0, heading - yaw_err), HOLD_STEPS
        elif self._hold > 0:
            self._hold -= 1
            # Don't turn towards the side of the obstacle just passed: at most straight ahead.
            heading = max(heading, 0.0) if self._side > 0 else min(heading, 0.0)
            if self._hold == 0:
                self._side = 0.0
        yaw = float(np.clip(heading / YAW_GAIN_RAD, -1.0, 1.0))
        # Full speed when aligned, none beyond 0.6 rad off; slow down for the last half metre horizontally.
        speed = max(0.0, 1.0 - abs(heading) / 0.6) * min(1.0, dh / 0.5)
        return np.array([2.0 * speed - 1.0, yaw, vertical], np.float32)

    def _free_heading(self, yaw_err: float, dh: float, depth_m: np.ndarray) -> tuple[float | None, bool]:
        """The heading (rad, relative to the body, + = left) closest to the goal that clears obstacles.

        Each image column is a direction; an obstacle seen in column c at range r blocks every direction
        within ``atan(BODY_MARGIN_M / r)`` of it. Obstacles beyond the goal (the goal marker included)
        are ignored. Returns (heading, whether an obstacle changed it); heading None when every direction
        in view is blocked.
        """
        h, w = depth_m.shape
        band = depth_m[int(0.35 * h) : int(0.65 * h) + 1]  # rows around the horizon
        col_range = band.min(axis=0)  # (W,)
        focal = (w / 2.0) / math.tan(self.hfov_rad / 2.0)
        angles = np.arctan(-(np.arange(w) + 0.5 - w / 2.0) / focal)  # column -> body angle, + = left
        near = col_range < min(AVOID_RANGE_M, dh - 0.3)
        if not near.any():
            return yaw_err, False
        half = np.arctan(BODY_MARGIN_M / col_range[near])  # (K,)
        blocked = (np.abs(angles[:, None] - angles[near][None, :]) < half[None, :]).any(axis=1)
        if blocked.all():
            return None, True
        target = float(np.clip(yaw_err, angles[-1], angles[0]))  # the goal direction, or the nearest edge
        free = angles[~blocked]
        if self._side:  # keep going round on the side already chosen, if it has a gap
            same_side = free[np.sign(free - target) == self._side]
            free = same_side if len(same_side) else free
        best = float(free[np.argmin(np.abs(free - target))])
        if abs(yaw_err) > self.hfov_rad / 2.0 and not blocked[np.argmin(np.abs(angles - target))]:
            return yaw_err, False  # goal out of view and the edge towards it is clear: just turn
        return best, bool(blocked[np.argmin(np.abs(angles - target))])


class PilotPolicy:
    """:class:`ScriptedPilot` as an :func:`cuprl.evaluate.evaluate` policy: one pilot per env row.

    Each pilot keeps a memory of its own episode, so evaluate with ``batch_size >= episodes``: then no
    row is ever restarted with another episode and no memory crosses episodes.

    Args:
        rows: env rows (the evaluation's batch size).
        hfov_rad: the camera's horizontal field of view. depth_max_m: the depth image's range (255 = none).
    """

    def __init__(self, rows: int, hfov_rad: float, depth_max_m: float) -> None:
        self.pilots = [ScriptedPilot(hfov_rad) for _ in range(rows)]
        self.depth_max_m = depth_max_m

    def __call__(self, obs) -> Any:
        """(B, 3) float32 actions from a :class:`~cuprl.envs.huauv_nav.TensorObs` with depth."""
        import torch

        if obs.depth_frame is None:
            raise ConfigError("the scripted pilot needs depth images; evaluate it with depth rendering on")
        pose = obs.pose.cpu().numpy()
        raw = obs.depth_frame[:, 0].cpu().numpy()  # (B, H, W) uint8
        depth_m = raw.astype(np.float32) * (self.depth_max_m / 255.0)
        depth_m[raw == 255] = np.inf
        actions = np.stack([pilot(pose[i], depth_m[i]) for i, pilot in enumerate(self.pilots)])
        return torch.as_tensor(actions, device=obs.pose.device)


# ---------------------------------------------------------------------- the demo
WORLD = "empty"
"""The demo's training and test world: the arena alone, where a few thousand steps can show something."""
PRESET = "cpu"
DEFAULT_OUT, DEFAULT_STEPS, DEFAULT_EPISODES = "out/demo", 32_000, 20
"""32 000 steps (2000 updates at the ``cpu`` preset's one per 16 env steps): with them the preset's
``cuprl`` reached both goals in the training evaluations of seeds 0, 1 and 2 on ``empty`` (docs/results.md,
"One update per 16 env steps"). Until session 15 of 2026-12-23 the demo ran 16 000 steps at one update
per 4 (4000 updates), which took ~1.6x as long."""
DEMO_SETS = ("schedule.eval_every_steps=8000", "schedule.checkpoint_every_steps=8000")
"""Four evaluations in 32 000 steps, so that ``best.pt`` has a choice (the preset's own cadence, set
here so that the demo keeps it if the preset's cadence changes; ``tests/conftest.py`` trains with it)."""
OWNED, MANIFEST = ("run", "baseline", "report"), "demo.json"
"""The entries of ``--out`` the demo writes; a rerun replaces those its ``demo.json`` lists."""
RATES = ("episodes", "success_pct", "collision_pct", "timeout_pct", "final_distance_m")
"""The summary keys ``demo.json`` keeps per policy and scenario."""
SHOWN_VIEWS = ("topdown.png", "air.png", "water.png")
"""World renders linked from the report (all of :func:`cuprl.viz.render_world`'s are written)."""


def run_demo(
    out_dir: str | Path = DEFAULT_OUT,
    steps: int = DEFAULT_STEPS,
    episodes: int = DEFAULT_EPISODES,
    seed: int = 0,
    device: str = "auto",
    overrides: Sequence[str] = (),
    progress: bool = True,
    log: Callable[[str], None] | None = print,
) -> dict[str, Any]:
    """Train, evaluate the agent and the scripted pilot, and write the report (module docstring).

    Args:
        out_dir: the demo's directory; entries of :data:`OWNED` there are replaced only when a previous
            demo's ``demo.json`` lists them.
        steps: training env steps. episodes: test episodes per scenario, for agent and pilot alike.
        seed: training seed; test episode i uses reset seed ``seed + i``.
        device: ``auto``, ``cpu`` or ``cuda``.
        overrides: ``--set`` items for the run's configuration tree (e.g. ``agent.hidden_dim=64``).
        progress: a training progress bar on stderr. log: ``log(text)`` for progress lines; None: silent.

    Returns:
        ``{"report": Path, "run": Path, "train": train()'s summary, "agent" / "baseline": {scenario:
        summary.json dict}, "gifs": {scenario: Path}, "total_s": float}``.

    Raises:
        ConfigError: a bad setting, or ``out_dir`` holds entries of :data:`OWNED` that no demo wrote.
    """
    from cuprl.evaluate import evaluate_run
    from cuprl.report import build_report
    from cuprl.train import make_config, train

    say = log or (lambda text: None)
    t0 = time.perf_counter()
    cfg = make_config(
        PRESET, [*DEMO_SETS, *overrides], algo="cuprl", world=WORLD, steps=steps, seed=seed, device=device
    )
    out = _prepare_out(Path(out_dir))
    run_dir, report_dir = out / "run", out / "report"

    say(f"[1/4] training cuprl ({PRESET} preset, {cfg.image_size} px) on {WORLD} for {steps} steps ...")
    trained = train(cfg, run_dir, progress=progress)
    say(f"trained {trained['step']} steps in {trained['time_s']:.0f} s")
    say(
        f"[2/4] evaluating the trained agent's best checkpoint (best.pt): {episodes} episodes per scenario, "
        "a GIF of episode 0 ..."
    )
    evals = evaluate_run(
        run_dir, WORLD, episodes=episodes, device=device, seed=seed, video=1, log=say, checkpoint="best"
    )
    agent = {ev.summary["scenario"]: ev.summary for ev in evals}
    say(f"[3/4] evaluating the scripted pilot on the same {episodes} episodes per scenario ...")
    baseline = {s: _evaluate_pilot(cfg, s, episodes, seed, out / "baseline", device, say) for s in SCENARIOS}

    say("[4/4] writing the report ...")
    build_report([run_dir], report_dir)
    fig_dir = report_dir / "figures"
    gifs = {}
    for ev in evals:
        name = f"episode_{WORLD}_{ev.summary['scenario']}.gif"
        gifs[ev.summary["scenario"]] = Path(shutil.copyfile(ev.videos[0], fig_dir / name))
    views = _render_world(fig_dir / f"world_{WORLD}")
    total_s = time.perf_counter() - t0
    report = _write_report(report_dir, trained, agent, baseline, gifs, views, total_s)
    rates = lambda by: {sc: {k: v[k] for k in RATES} for sc, v in by.items()}
    run_info = dict(steps=steps, episodes=episodes, seed=seed, overrides=list(overrides), total_s=total_s)
    _write_manifest(out, {**run_info, "agent": rates(agent), "baseline": rates(baseline)})
    return dict(
        report=report, run=run_dir, train=trained, agent=agent, baseline=baseline, gifs=gifs, total_s=total_s
    )


def _prepare_out(out: Path) -> Path:
    """Create ``out`` and remove what a previous demo wrote there; refuse to touch anything else."""
    manifest, ours = out / MANIFEST, set()
    if manifest.is_file():
        try:
            ours = set(json.loads(manifest.read_text())["entries"]) & set(OWNED)
        except (json.JSONDecodeError, KeyError, TypeError):
            raise ConfigError(
                f"--out {out}: {manifest} is not a cuprl demo's; choose another --out"
            ) from None
    foreign = [name for name in OWNED if (out / name).exists() and name not in ours]
    if foreign:
        raise ConfigError(
            f"--out {out} already holds {', '.join(foreign)}, which no cuprl demo wrote (no {MANIFEST} lists "
            "them); choose another --out or move them away"
        )
    out.mkdir(parents=True, exist_ok=True)
    _write_manifest(out, {})  # first, so that an interrupted demo is still replaced by the next one
    for path in (out / name for name in OWNED):
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)
        elif path.exists() or path.is_symlink():
            path.unlink()
    return out


def _write_manifest(out: Path, results: dict[str, Any]) -> None:
    data = {"written_by": "cuprl demo", "entries": list(OWNED), **results}
    (out / MANIFEST).write_text(json.dumps(data, indent=2) + "\n")


def _evaluate_pilot(cfg, scenario: str, episodes: int, seed: int, out: Path, device: str, say) -> dict:
    """The scripted pilot in the agent's test env (image size, dynamics, timeout), depth rendered."""
    from cuprl.evaluate import evaluate, write_results
    from cuprl.evaluate.outputs import summary_text
    from cuprl.sim.camera import CameraConfig

    camera = CameraConfig()
    results = evaluate(
        PilotPolicy(episodes, math.radians(camera.hfov_deg), camera.depth_max_m),
        WORLD,
        scenario,
        episodes,
        seed,
        max_steps=cfg.max_episode_steps,
        batch_size=episodes,  # one episode per row: each pilot's memory stays within its episode
        device=device,
        env_options={"image_size": cfg.image_size, "dynamics": cfg.dynamics, "frame_stack": 1},
    )
    summary = write_results(
        results,
        out / f"{WORLD}_{scenario}",
        algo="scripted",
        dynamics=cfg.dynamics,
        image_size=cfg.image_size,
        policy_input="pose + depth",
    )
    say(summary_text(summary))
    return summary


def _render_world(out: Path) -> list[Path]:
    """The world's camera views and maps at the paper's 100 px (the agent sees fewer pixels)."""
    from cuprl import viz
    from cuprl.sim.world import load_world

    written = viz.render_world(load_world(WORLD), out, image_size=100, scale=2)
    return [p for name in SHOWN_VIEWS for p in written if p.name == name]


def _write_report(report_dir: Path, trained, agent, baseline, gifs, views, total_s: float) -> Path:
    """Put the demo's sections in front of ``cuprl report``'s, whose headings move one level down."""
    report = report_dir / "report.md"
    full = [("#" + line if line.startswith("#") else line) for line in report.read_text().splitlines()[1:]]
    rel = lambda p: Path(p).relative_to(report_dir).as_posix()
    first, metrics = next(iter(agent.values())), trained["metrics"]
    px, n, timeout = first["image_size"], first["episodes"], first["max_steps"]
    last_eval = (
        f" Its last evaluation during training (random starts and goals) had mean return "
        f"{metrics['eval/return']:.3g}; {100 * metrics['eval/success']:.0f} % of its episodes reached a goal."
        if "eval/return" in metrics and "eval/success" in metrics
        else ""
    )
    lines = [
        "# cuprl demo",
        "",
        f"`cuprl demo` trained `cuprl` with the `{PRESET}` preset ({px} px RGB, small networks) on "
        f"`{WORLD}` for "
        f"{trained['step']:,} steps in {trained['time_s']:.0f} s on {first['device']}; its best checkpoint "
        f"(step {first['checkpoint_step']:,}, chosen by the scenario evaluations during training) "
        f"then flew {n} "
        f"deterministic test episodes per scenario (timeout {timeout} steps); the whole demo took "
        f"{total_s:.0f} s.{last_eval} This is minutes of training, not the paper's ~800 000 steps: the "
        "numbers below are what this run measured.",
        "",
        *(f"- {_sentence(scenario, s)}" for scenario, s in agent.items()),
        "",
        "## Episodes: the camera beside a top view",
        "",
        *(f"![{scenario}, episode 0]({rel(gif)})\n" for scenario, gif in gifs.items()),
        f"Episode 0 of each scenario: the RGB image the policy acted on ({px} px, upscaled; an RGB policy "
        "runs without depth) beside a top view with the start (green), goal (red), the path so far and "
        "the heading; one frame per 0.2 s step, played at twice real time.",
        "",
        "## Against a hand-written pilot",
        "",
        "`cuprl.demo.ScriptedPilot` turns towards the goal, climbs or dives to its height and steers "
        "through gaps in the depth image; it is not learned. It flies the same episodes (seeds, image "
        "size, dynamics, timeout) from the pose vector and the depth image; the agent sees RGB and pose.",
        "",
        "| policy | scenario | episodes | success % | collision % | timeout % | final distance, median |",
        "|---|---|---|---|---|---|---|",
    ]
    for scenario in agent:
        for who, s in ((f"CUPRL ({PRESET})", agent[scenario]), ("scripted pilot", baseline[scenario])):
            d = s["final_distance_m"]
            lines.append(
                f"| {who} | {scenario} | {s['episodes']} | {s['success_pct']:.0f} | {s['collision_pct']:.0f} "
                f"| {s['timeout_pct']:.0f} | {d['median']:.2f} m ({d['min']:.2f}-{d['max']:.2f}) |"
            )
    lines += [
        "",
        f"## The world `{WORLD}` at the paper's 100 px",
        "",
        *(f"![{p.stem}]({rel(p)})" for p in views),
        "",
        "From above (start green, goal red, both scenarios); the camera (RGB beside depth) at the air and "
        "water starts.",
        "",
        "## Full report (`cuprl report`)",
        *full,
    ]
    report.write_text("\n".join(lines).rstrip() + "\n")
    return report


def _sentence(scenario: str, s: dict) -> str:
    """One measured sentence: the episodes' outcomes and how far from the goal they ended."""
    c, away_m = s["counts"], float(np.linalg.norm(np.subtract(s["goal"], s["start"])))
    return (
        f"`{scenario}`: the trained agent reached the goal in {c['success']} of {s['episodes']} episodes, "
        f"collided in {c['collision']} and ran out of time in {c['timeout']}; the median episode ended "
        f"{s['final_distance_m']['median']:.2f} m from the goal, which starts {away_m:.2f} m away."
    )
