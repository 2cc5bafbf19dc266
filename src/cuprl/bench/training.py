"""``cuprl bench train``: a real training loop end to end, and where its wall time goes (issue 12).

The run is :func:`cuprl.train.train` itself, in a temporary run directory, stopped after ``seconds`` of
steady state. Steady state starts at the first log row past ``schedule.update_after_steps`` (the random
warm-up, which makes no updates, is excluded); from there on the loop's :class:`~cuprl.train.loop.PhaseTimer`
charges wall time to: ``env_step``, ``act``, ``replay_add`` (the store and the episode counters),
``replay_sample``, ``update``, ``evaluate``, ``log_checkpoint``, and the rest (``other``: loop overhead).
With ``schedule.overlap_env_step`` the envs step in a second thread (or process) during the updates, and
``env_step`` is the time the loop then still waited for them.
"""

from __future__ import annotations

import tempfile
import time
from collections.abc import Sequence
from typing import Any

from cuprl.errors import ConfigError

PHASES = ("env_step", "act", "replay_add", "replay_sample", "update", "evaluate", "log_checkpoint")


class _TimeUp(Exception):
    """Raised from the loop's logger to end the benchmark."""


def bench_train(
    algo: str,
    preset: str = "cpu",
    seconds: float = 60.0,
    sets: Sequence[str] = (),
    world: str = "pool4",
    device: str = "cpu",
    seed: int = 0,
) -> dict[str, Any]:
    """Train ``algo`` with ``preset`` (+ ``sets``) for ``seconds`` of steady state; rates and phase shares.

    Returns:
        ``env_steps_per_s``, ``updates_per_s`` and ``updates_per_env_step`` over the steady state,
        ``shares`` (phase → fraction of the steady-state wall time, :data:`PHASES` and ``other``),
        ``seconds`` (phase → s), the settings, ``machine`` (with the other processes' CPU load) and
        ``timestamp``.

    Raises:
        ConfigError: a bad setting, or ``seconds`` not > 0.
    """
    from cuprl.bench.machine import cpu_snapshot, machine_info, other_load_cores, utc_timestamp
    from cuprl.envs.huauv_nav import resolve_device
    from cuprl.train.config import make_config, with_steps
    from cuprl.train.loop import PhaseTimer, train

    if not seconds > 0:
        raise ConfigError(f"--seconds {seconds!r} must be > 0")
    dev = resolve_device(device)
    # The run ends by the clock; steps only has to be large enough never to end it first.
    cfg = make_config(preset, list(sets), algo=algo, world=world, seed=seed, device=str(dev))
    cfg = with_steps(cfg, cfg.schedule.num_envs * 10**8)
    timer = PhaseTimer(dev)
    mark: dict[str, Any] = {}

    def logger(step: int, metrics: dict[str, float]) -> None:
        now = time.perf_counter()
        if "t0" not in mark:
            if step > cfg.schedule.update_after_steps:
                timer.seconds.clear()
                mark.update(t0=now, step0=step, load0=cpu_snapshot())
            return
        mark.update(t1=now, step1=step, load=other_load_cores(mark["load0"], now - mark["t0"]))
        if now - mark["t0"] >= seconds:
            raise _TimeUp

    with tempfile.TemporaryDirectory(prefix="cuprl-bench-train-") as tmp:
        try:
            train(cfg, tmp, logger=logger, progress=False, timer=timer)
        except _TimeUp:
            pass
    if "t1" not in mark:
        raise ConfigError("bench train: the run logged too few rows to measure; raise --seconds")
    wall = mark["t1"] - mark["t0"]
    steps = mark["step1"] - mark["step0"]
    updates = steps * cfg.schedule.update_ratio
    spent = {name: timer.seconds.get(name, 0.0) for name in PHASES}
    spent["other"] = max(0.0, wall - sum(spent.values()))
    return {
        "benchmark": "train",
        "algo": algo,
        "preset": preset,
        "sets": list(sets),
        "world": world,
        "num_envs": cfg.schedule.num_envs,
        "update_ratio": cfg.schedule.update_ratio,
        "batch_size": cfg.agent.batch_size,
        "image_size": cfg.image_size,
        "compile": cfg.env.compile,
        "wall_s": wall,
        "env_steps": steps,
        "env_steps_per_s": steps / wall,
        "updates_per_s": updates / wall,
        "seconds": spent,
        "shares": {name: value / wall for name, value in spent.items()},
        "device": str(dev),
        "machine": {**machine_info(dev), "other_cpu_load_cores": mark["load"]},
        "timestamp": utc_timestamp(),
    }


def summary_line(r: dict[str, Any]) -> str:
    """One line: rates, then the phases by share."""
    shares = sorted(r["shares"].items(), key=lambda kv: -kv[1])
    parts = ", ".join(f"{name} {100 * share:.0f}%" for name, share in shares if share >= 0.005)
    return (
        f"train {r['algo']} ({r['preset']}, {r['world']}, K={r['num_envs']}, ratio {r['update_ratio']:g}, "
        f"{r['device']}): {r['env_steps_per_s']:,.0f} env-steps/s, {r['updates_per_s']:,.1f} updates/s over "
        f"{r['wall_s']:.0f} s; {parts}; other load {_cores(r['machine']['other_cpu_load_cores'])}"
    )


def _cores(load: float | None) -> str:
    return "unknown" if load is None else f"{load:.2f} cores"
