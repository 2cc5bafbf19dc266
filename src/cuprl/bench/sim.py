"""``cuprl bench sim``: env-steps/s of the native vector env's tensor path, and its Markdown table.

:func:`bench_sim` times the vector env with random actions and full observations (RGB + depth, frame
stacks), the way a training loop drives it. :func:`update_markdown` keeps a Markdown table of results
with one row per configuration (``--markdown``).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import gymnasium
import torch

from cuprl.bench.machine import cpu_snapshot, machine_info, other_load_cores, sync_device, utc_timestamp
from cuprl.config import check_choice
from cuprl.errors import ConfigError, ShapeError
from cuprl.sim.dynamics import MODELS


def bench_sim(
    num_envs: int,
    steps: int,
    world: str = "pool4",
    device: str = "cpu",
    compile: bool = False,
    dynamics: str = "hydrone",
    image_size: int = 100,
    warmup_steps: int | None = None,
    seed: int = 0,
) -> dict[str, Any]:
    """Env-steps per second of ``cuprl/HUAUVNav-v0``'s vector env, tensor path, random actions.

    Full observations: RGB and depth rendered every step at ``image_size`` square pixels, 3-frame stacks
    rebuilt every step, pose vector, rewards and events, autoreset of finished rows. Actions are uniform
    in [-1, 1]^3 drawn on the env's device, so collisions and resets happen as in early training.

    Timing: construction, ``reset_tensor`` and ``warmup_steps`` steps are excluded from the measurement
    and reported as ``warmup_s`` (also as ``compile_s`` when compiling, since ``torch.compile`` builds
    its kernels there); then ``steps`` steps are timed, with a device sync at both ends on CUDA.

    Args:
        num_envs: N environments stepping together.
        steps: timed vector steps (each is N env steps).
        world: a shipped world name or a world file.
        device: "cpu", "cuda" or "auto".
        compile: render under ``torch.compile``.
        dynamics: "hydrone" or "kinematic".
        warmup_steps: untimed steps before timing; default 3 eager, 5 compiled.

    Returns:
        A JSON-ready dict: ``env_steps_per_s``, ``step_ms`` (ms per vector step), ``num_envs``, ``steps``,
        ``warmup_steps``, ``warmup_s``, ``compile_s`` (None unless compiled), ``device``, ``world``,
        ``compile``, ``dynamics``, ``image_size``, ``frame_stack``, ``torch_version``, ``machine``
        (:func:`machine_info`, plus ``other_cpu_load_cores``: other processes' CPU use during the timed
        steps, in cores, None where /proc/stat is missing), ``timestamp`` (UTC, ISO 8601).
    """
    import cuprl  # noqa: F401  (registers the env)
    from cuprl.envs.huauv_nav import resolve_device

    if not isinstance(num_envs, int) or num_envs < 1:
        raise ConfigError(f"bench sim: num_envs={num_envs!r} must be an integer >= 1")
    if not isinstance(steps, int) or steps < 1:
        raise ConfigError(f"bench sim: steps={steps!r} must be an integer >= 1")
    check_choice("bench sim: dynamics", dynamics, MODELS)
    warmup_steps = (5 if compile else 3) if warmup_steps is None else warmup_steps
    if warmup_steps < 0:
        raise ConfigError(f"bench sim: warmup_steps={warmup_steps} must be >= 0")
    dev = resolve_device(device)
    frame_stack = 3

    t0 = time.perf_counter()
    env = gymnasium.make_vec(
        "cuprl/HUAUVNav-v0",
        num_envs=num_envs,
        vectorization_mode="vector_entry_point",
        world=world,
        device=str(dev),
        dynamics=dynamics,
        image_size=image_size,
        compile=compile,
        frame_stack=frame_stack,
    )
    vec = env.unwrapped if hasattr(env, "unwrapped") else env
    gen = torch.Generator(device=dev).manual_seed(seed)

    def actions() -> torch.Tensor:
        return torch.rand(num_envs, 3, generator=gen, device=dev) * 2.0 - 1.0

    vec.reset_tensor(seed=seed)
    for _ in range(warmup_steps):
        vec.step_tensor(actions())
    sync_device(dev)
    warmup_s = time.perf_counter() - t0

    load0, t1 = cpu_snapshot(), time.perf_counter()
    for _ in range(steps):
        obs, *_ = vec.step_tensor(actions())
    sync_device(dev)
    elapsed_s = time.perf_counter() - t1
    others = other_load_cores(load0, elapsed_s)
    if obs.rgb.shape != (num_envs, 3 * frame_stack, image_size, image_size):
        raise ShapeError(f"bench sim: unexpected observation shape {tuple(obs.rgb.shape)}")
    env.close()

    return {
        "benchmark": "sim",
        "env_steps_per_s": num_envs * steps / elapsed_s,
        "step_ms": 1e3 * elapsed_s / steps,
        "elapsed_s": elapsed_s,
        "num_envs": num_envs,
        "steps": steps,
        "warmup_steps": warmup_steps,
        "warmup_s": warmup_s,
        "compile_s": warmup_s if compile else None,
        "device": str(dev),
        "world": world,
        "compile": bool(compile),
        "dynamics": dynamics,
        "image_size": image_size,
        "frame_stack": frame_stack,
        "torch_version": torch.__version__,
        "machine": dict(machine_info(dev), other_cpu_load_cores=others),
        "timestamp": utc_timestamp(),
    }


MARKDOWN_COLUMNS = (
    "device",
    "machine",
    "world",
    "dynamics",
    "image",
    "N",
    "steps",
    "env-steps/s",
    "ms / step",
    "warm-up s",
    "load",
    "torch",
    "date",
)
_KEY_COLUMNS = ("device", "machine", "world", "dynamics", "image", "N")


def machine_label(result: dict[str, Any]) -> str:
    """A short machine description for a table cell: GPU name on CUDA, else CPU model and core count."""
    m = result["machine"]
    if m.get("gpu"):
        return str(m["gpu"])
    cpu = m.get("cpu_model") or m.get("processor") or "unknown CPU"
    threads = m.get("torch_num_threads")
    return f"{cpu} ({m.get('cpu_count')} cores), {threads} thread{'' if threads == 1 else 's'}"


def markdown_row(result: dict[str, Any]) -> dict[str, str]:
    """One :func:`bench_sim` result as table cells keyed by :data:`MARKDOWN_COLUMNS`."""
    return {
        "device": result["device"],
        "machine": machine_label(result),
        "world": result["world"],
        "dynamics": result["dynamics"],
        "image": f"{result['image_size']}x{result['image_size']}",
        "N": str(result["num_envs"]),
        "steps": str(result["steps"]),
        "env-steps/s": _fmt(result["env_steps_per_s"]),
        "ms / step": _fmt(result["step_ms"]),
        "warm-up s": f"{result['warmup_s']:.1f}",
        "load": _load(result["machine"].get("other_cpu_load_cores")),
        "torch": result["torch_version"],
        "date": result["timestamp"][:10],
    }


def _load(value: float | None) -> str:
    return "" if value is None else f"{value:.1f}"


def _fmt(x: float) -> str:
    """3 significant figures, no exponent: 1234 -> '1,234', 12.34 -> '12.3', 0.1234 -> '0.123'."""
    if x >= 100:
        return f"{round(x):,}"
    return f"{x:.3g}"


def _markers(table: str) -> tuple[str, str]:
    return f"<!-- bench-sim:{table}:begin -->", f"<!-- bench-sim:{table}:end -->"


def _render_table(rows: Sequence[dict[str, str]]) -> str:
    lines = ["| " + " | ".join(MARKDOWN_COLUMNS) + " |", "|" + "---|" * len(MARKDOWN_COLUMNS)]
    lines += ["| " + " | ".join(row.get(c, "") for c in MARKDOWN_COLUMNS) + " |" for row in rows]
    return "\n".join(lines)


def _parse_rows(block: str) -> list[dict[str, str]]:
    """Data rows of a table block written by :func:`_render_table`; placeholder rows (TODO) are dropped."""
    rows = []
    for line in block.splitlines():
        line = line.strip()
        if not line.startswith("|") or line.startswith("|---") or line.startswith("| device "):
            continue
        cells = [c.strip() for c in line.strip("|").split("|")]
        if len(cells) != len(MARKDOWN_COLUMNS) or cells[0].upper().startswith("TODO"):
            continue
        rows.append(dict(zip(MARKDOWN_COLUMNS, cells)))
    return rows


def update_markdown(path: str | Path, results: Sequence[dict[str, Any]]) -> Path:
    """Add or replace one row per result in the Markdown table(s) of ``path``.

    Eager and compiled results go to separate tables, delimited by ``<!-- bench-sim:eager:begin -->`` /
    ``<!-- bench-sim:eager:end -->`` (``compiled`` likewise). A row with the same device, machine, world,
    dynamics, image size and N is replaced; rows whose first cell starts with TODO are placeholders and
    are dropped once a table gets a real row. A missing file or table is created (appended at the end).

    Returns:
        The path written.
    """
    path = Path(path)
    text = path.read_text() if path.exists() else "# Benchmarks\n"
    for table in ("eager", "compiled"):
        mine = [r for r in results if bool(r["compile"]) == (table == "compiled")]
        if not mine:
            continue
        begin, end = _markers(table)
        if begin in text and end in text:
            head, rest = text.split(begin, 1)
            block, tail = rest.split(end, 1)
        else:
            title = "torch.compile" if table == "compiled" else "eager"
            head, block, tail = text.rstrip("\n") + f"\n\n## `cuprl bench sim` ({title})\n\n", "", "\n"
        rows = {tuple(r[k] for k in _KEY_COLUMNS): r for r in _parse_rows(block)}
        for result in mine:
            row = markdown_row(result)
            rows[tuple(row[k] for k in _KEY_COLUMNS)] = row
        ordered = sorted(
            rows.values(),
            key=lambda r: (r["device"], r["machine"], r["world"], r["dynamics"], r["image"], int(r["N"])),
        )
        text = head + begin + "\n" + _render_table(ordered) + "\n" + end + tail
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return path
