"""The ``cuprl`` command line: parse arguments, call the library, print what was written.

Subcommands: ``render`` (camera views and maps of a world, or contact sheets of worlds / water presets),
``bench sim|render|agent|eval`` (throughput of the simulator, camera, agent update and evaluation),
``train``, ``evaluate``, ``report``, ``reproduce`` (the paper's grid), ``export`` (the actor to ONNX /
TorchScript), ``ros-node`` and ``ros-sim`` (ROS 1), ``demo`` (train, evaluate, report a tiny agent) and
``worlds`` (the shipped worlds). Most commands keep their arguments in their own module
(``add_arguments`` / ``run``). Errors cuprl raises on purpose (:class:`cuprl.errors.CuprlError`) print one
``error: ...`` line and exit with 2.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path

from cuprl.argtypes import int_in, positive_int
from cuprl.errors import ConfigError, CuprlError

POSE_FORMAT = "X,Y,Z,YAW[,PITCH] (m, m, m, rad[, rad]; e.g. 3.6,-3.2,2.5,2.39 or 0,0,0.15,0,-0.6)"
RENDER_WORLD = "pool4"
"""``render``'s world when --world is not given."""
VIEW_SCALE, SHEET_SCALE = 3, 2
"""``render``'s default upscale: camera views, and contact sheets (many cells, so smaller)."""
SHEET_OUT = {"worlds": "out/render/sheet_worlds.png", "water": "out/render/sheet_water.png"}
"""``render --sheet``'s output file when --out is not given."""


# ---------------------------------------------------------------------- argument checks
def _parse_numbers(
    flag: str, text: str, names: Sequence[str], n_required: int, fmt: str
) -> tuple[float, ...]:
    """Comma-separated finite floats, ``n_required`` to ``len(names)`` of them; ConfigError otherwise."""
    parts = [p.strip() for p in text.split(",")]
    if not n_required <= len(parts) <= len(names):
        raise ConfigError(f"{flag} {text!r} has {len(parts)} value(s); expected {fmt}")
    values = []
    for name, part in zip(names, parts):
        try:
            value = float(part)
        except ValueError:
            raise ConfigError(f"{flag} {text!r}: {name}={part!r} is not a number; expected {fmt}") from None
        if not math.isfinite(value):
            raise ConfigError(f"{flag} {text!r}: {name}={part!r} must be finite; expected {fmt}")
        values.append(value)
    return tuple(values)


def parse_pose(text: str) -> tuple[float, ...]:
    """``"x,y,z,yaw[,pitch]"`` -> 4 or 5 floats (m, rad).

    Raises:
        ConfigError: naming the bad value and the expected format.
    """
    values = _parse_numbers("--pose", text, ("X", "Y", "Z", "YAW", "PITCH"), 4, POSE_FORMAT)
    if len(values) == 5 and not abs(values[4]) < math.pi / 2:
        raise ConfigError(f"--pose {text!r}: PITCH={values[4]} rad must lie in (-pi/2, pi/2)")
    return values


def check_pose_in_arena(world, pose: Sequence[float]) -> None:
    """Raise ConfigError unless the camera position is inside the arena and outside every obstacle."""
    import torch

    from cuprl.sim.geometry import SceneGeometry

    x, y, z = pose[:3]
    arena = world.arena
    half = arena.half_width_m
    if not (abs(x) < half and abs(y) < half and arena.floor_z_m < z < arena.wall_top_z_m):
        raise ConfigError(
            f"--pose position ({x}, {y}, {z}) m is outside the arena of world '{world.name}': "
            f"need |x|, |y| < {half} and {arena.floor_z_m} < z < {arena.wall_top_z_m}"
        )
    inside = float(SceneGeometry.from_world(world).obstacle_sdf(torch.tensor([[x, y, z]])).item())
    if inside < 0:
        raise ConfigError(f"--pose position ({x}, {y}, {z}) m is inside an obstacle of world '{world.name}'")


_image_size = int_in(8, 1024, "pixels")


def _write_json(path: str, result) -> None:
    """Write a benchmark result (a dict or a list of them) as indented JSON, creating the directory."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2, default=str) + "\n")
    print(f"wrote {out}")


# ---------------------------------------------------------------------- commands
def cmd_render(args: argparse.Namespace) -> int:
    from cuprl import viz
    from cuprl.sim.world import load_world

    if args.sheet is not None:
        return _render_sheet(args)
    if args.out is None:
        raise ConfigError(
            "render needs --out: the output directory, or with --pose the PNG file to write "
            "(--out is optional only with --sheet worlds|water)"
        )
    world = load_world(args.world or RENDER_WORLD)
    water = args.water or "default"
    scale = args.scale or VIEW_SCALE
    if args.pose is not None:
        pose = parse_pose(args.pose)
        check_pose_in_arena(world, pose)
        out = Path(args.out)
        if out.suffix.lower() != ".png":
            raise ConfigError(f"--out {str(out)!r}: with --pose, --out is the PNG file to write (name.png)")
        goal = _parse_numbers("--goal", args.goal, "XYZ", 3, "X,Y,Z in m") if args.goal else None
        print(viz.render_pose(world, pose, out, goal, args.image_size, water, scale))
        return 0
    if args.goal:
        raise ConfigError("--goal only applies with --pose (the standard views use the scenarios' goals)")
    for path in viz.render_world(world, args.out, args.image_size, water, scale):
        print(path)
    return 0


def _render_sheet(args: argparse.Namespace) -> int:
    """``render --sheet worlds|water``: one contact-sheet PNG (see :func:`cuprl.viz.world_sheet`)."""
    from cuprl import viz
    from cuprl.sim.optics import WATER_PRESETS
    from cuprl.sim.world import list_worlds, load_world

    given = [flag for flag, value in (("--pose", args.pose), ("--goal", args.goal)) if value is not None]
    if given:
        raise ConfigError(
            f"{' and '.join(given)} cannot be combined with --sheet: a sheet shows the standard views of "
            "its worlds; drop --sheet to render one pose"
        )
    if args.sheet == "worlds" and args.world is not None:
        raise ConfigError(
            f"--world {args.world!r} cannot be combined with --sheet worlds, which shows every shipped "
            "world; use --sheet water --world W for one world under every water preset"
        )
    if args.sheet == "water" and args.water is not None:
        raise ConfigError(
            f"--water {args.water!r} cannot be combined with --sheet water, which shows every water "
            f"preset ({', '.join(WATER_PRESETS)})"
        )
    out = Path(args.out or SHEET_OUT[args.sheet])
    if out.suffix.lower() != ".png":
        raise ConfigError(f"--out {str(out)!r}: with --sheet, --out is the PNG file to write (name.png)")
    scale = args.scale or SHEET_SCALE
    if args.sheet == "worlds":
        worlds = [load_world(name) for name in list_worlds()]
        sheet = viz.world_sheet(worlds, args.image_size, scale, args.water or "default")
    else:
        world = load_world(args.world or RENDER_WORLD)
        sheet = viz.water_sheet(world, list(WATER_PRESETS), args.image_size, scale)
    print(viz.save_png(sheet, out))
    return 0


def cmd_bench_sim(args: argparse.Namespace) -> int:
    from cuprl import bench

    with _torch_threads(args.threads):
        results = [_bench_sim_one(args, n) for n in args.num_envs]
    if args.json:
        _write_json(args.json, results[0] if len(results) == 1 else results)
    if args.markdown:
        print(f"updated {bench.update_markdown(args.markdown, results)}")
    return 0


def cmd_bench_render(args: argparse.Namespace) -> int:
    from cuprl import bench

    results = []
    with _torch_threads(args.threads):
        for n in args.num_envs:
            r = bench.bench_render(
                num_envs=n,
                frames=args.frames,
                world=args.world,
                device=args.device,
                compile=args.compile,
                image_size=args.image_size,
                stereo=args.stereo,
                seed=args.seed,
            )
            off, on = r["optics_off"], r["optics_on"]
            line = (
                f"render N={n:<5d} optics off {off['frames_per_s']:9.1f} frames/s, "
                f"on {on['frames_per_s']:9.1f} frames/s: on/off time {r['optics_ratio']:.2f}x"
            )
            if r["stereo"] is not None:
                st = r["stereo"]
                line += (
                    f"; stereo {st['frames_per_s']:.1f} frames/s (render {st['render_ms']:.0f} ms + match "
                    f"{st['match_ms']:.0f} ms per batch)"
                )
            print(line, flush=True)
            results.append(r)
    if args.json:
        _write_json(args.json, results[0] if len(results) == 1 else results)
    return 0


def cmd_bench_agent(args: argparse.Namespace) -> int:
    from cuprl.agents.bench import benchmark_update
    from cuprl.agents.config import algorithm_config
    from cuprl.bench import machine_info
    from cuprl.envs.huauv_nav import resolve_device
    from cuprl.replay import ReplayConfig
    from cuprl.replay.bench import benchmark_sample

    dev = resolve_device(args.device)
    agent_cfg = algorithm_config(args.algo)
    with _torch_threads(args.threads):
        update = benchmark_update(args.algo, args.batch, args.image_size, dev, repeats=args.repeats)
        replay_cfg = ReplayConfig(
            capacity=args.capacity,
            prioritized=agent_cfg.prioritized,
            store_rgb=agent_cfg.reads_rgb,
            store_depth=agent_cfg.reads_depth,
        )
        hw = (args.image_size, args.image_size)
        ranges = agent_cfg.range_beams if agent_cfg.policy_input == "state" else 0
        sample = benchmark_sample(
            replay_cfg, hw, args.batch, device=dev, repeats=args.repeats * 5, ranges_dim=ranges
        )
    result = {
        "benchmark": "agent",
        "algo": args.algo,
        "batch_size": args.batch,
        "image_size": args.image_size,
        "update_s": update["update_s"],
        "encoder_pass_s": update["encoder_pass_s"],
        "update_to_encoder_pass": update["ratio"],
        "sample_ms": sample["sample_ms"],
        "bytes_per_transition": sample["bytes_per_transition"],
        "replay_capacity": args.capacity,
        "prioritized": agent_cfg.prioritized,
        "device": str(dev),
        "machine": machine_info(dev),
    }
    ratio = result["update_to_encoder_pass"]
    versus = "no encoder" if ratio is None else f"{ratio:.2f}x an encoder forward+backward"
    print(
        f"agent {args.algo}: update {result['update_s']:.3f} s ({versus}), sample {result['sample_ms']:.2f} "
        f"ms for {args.batch}, {result['bytes_per_transition']:,.0f} bytes per transition, {dev}"
    )
    if args.json:
        _write_json(args.json, result)
    return 0


def cmd_bench_train(args: argparse.Namespace) -> int:
    from cuprl.train.bench import bench_train, summary_line

    with _torch_threads(args.threads):
        result = bench_train(
            args.algo, args.preset, args.seconds, args.set, args.world, args.device, args.seed
        )
    print(summary_line(result))
    if args.json:
        _write_json(args.json, result)
    return 0


def _bench_sim_one(args: argparse.Namespace, n: int) -> dict:
    from cuprl import bench

    result = bench.bench_sim(
        num_envs=n,
        steps=args.steps,
        world=args.world,
        device=args.device,
        compile=args.compile,
        dynamics=args.dynamics,
        image_size=args.image_size,
        warmup_steps=args.warmup_steps,
        seed=args.seed,
    )
    warm = f"compile {result['compile_s']:.1f} s" if args.compile else f"warm-up {result['warmup_s']:.1f} s"
    print(
        f"sim  N={n:<5d} {result['env_steps_per_s']:10.1f} env-steps/s "
        f"{result['step_ms']:8.1f} ms/step  "
        f"({result['world']}, {result['dynamics']}, {result['device']}, "
        f"{'compiled' if args.compile else 'eager'}, {warm})",
        flush=True,
    )
    return result


@contextlib.contextmanager
def _torch_threads(n: int):
    """Run the block with ``n`` torch CPU threads (``n`` = 0: unchanged), then restore the old count."""
    import torch

    old = torch.get_num_threads()
    if n:
        torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(old)


def cmd_train(args: argparse.Namespace) -> int:
    from cuprl.train import make_config, train

    if args.resume is not None:
        given = [
            f"--{k.replace('_', '-')}"
            for k in ("algo", "world", "seed", "out", "device", "num_envs", "preset")
            if getattr(args, k) is not None
        ] + (["--set"] if args.set else [])
        if given:
            raise ConfigError(
                f"--resume continues a run with its own config.json; drop {', '.join(given)} (only --steps "
                "may change)"
            )
        with _torch_threads(args.threads):
            summary = train(None, args.resume, resume=True, steps=args.steps, progress=not args.no_progress)
    else:
        missing = [f"--{k}" for k in ("algo", "world", "steps", "out") if getattr(args, k) is None]
        if missing:
            raise ConfigError(f"train needs {', '.join(missing)} (or --resume DIR to continue a run)")
        cfg = make_config(
            args.preset or "paper",
            args.set,
            algo=args.algo,
            world=args.world,
            steps=args.steps,
            seed=args.seed,
            device=args.device,
            num_envs=args.num_envs,
        )
        with _torch_threads(args.threads):
            summary = train(cfg, args.out, progress=not args.no_progress)
    metrics = summary["metrics"]
    evals = ", ".join(f"{k} {metrics[k]:.3g}" for k in ("eval/return", "eval/success") if k in metrics)
    print(
        f"trained {summary['step']} steps ({summary['updates']} updates) in {summary['time_s']:.1f} s"
        + (f"; last {evals}" if evals else "")
    )
    print(f"run directory: {summary['out_dir']}")
    return 0


def cmd_worlds(args: argparse.Namespace) -> int:
    from cuprl.sim.world import list_worlds, load_world

    names = list_worlds()
    width = max(len(n) for n in names)
    for name in names:
        world = load_world(name)
        print(f"{name:<{width}}  {len(world.obstacles):2d} obstacles  {world.description}")
    return 0


# ---------------------------------------------------------------------- parser
def build_parser() -> argparse.ArgumentParser:
    from cuprl.agents.config import ALGORITHMS
    from cuprl.sim.optics import WATER_PRESETS
    from cuprl.train import PRESETS

    parser = argparse.ArgumentParser(
        prog="cuprl",
        description="Batched simulator and Gymnasium env for image-based mapless navigation of a hybrid "
        "aerial-underwater vehicle (CUPRL).",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    render = sub.add_parser(
        "render",
        help="write camera views, top-down maps or contact sheets of worlds as PNGs",
        description="Without --pose or --sheet: write camera views (RGB beside depth, upscaled) from an "
        "air pose, a water pose, just above the surface looking down and just below it looking up (poses "
        "from the world's scenarios), plus topdown.png / topdown_water.png maps with both scenarios, into "
        "the directory --out. With --pose: write the one view from that pose to the PNG file --out. "
        "With --sheet worlds: one PNG with every shipped world (rows) in those four views (columns), "
        f"each RGB beside depth (default --out {SHEET_OUT['worlds']}). With --sheet water: one PNG with "
        f"--world (default {RENDER_WORLD}) under every water preset (rows) in the three views that see water "
        f"(columns), RGB only (default --out {SHEET_OUT['water']}). --sheet takes neither --pose nor "
        "--goal; --sheet worlds takes no --world, --sheet water no --water.",
    )
    render.add_argument(
        "--world",
        help=f"shipped world name or world file (default: {RENDER_WORLD}); with --sheet water, the world "
        "shown; not with --sheet worlds",
    )
    render.add_argument(
        "--out",
        help="output directory; the PNG file with --pose or --sheet (required, except with --sheet)",
    )
    render.add_argument(
        "--sheet",
        choices=("worlds", "water"),
        help="write one contact sheet: every shipped world x the four views, or one world x every "
        "water preset",
    )
    render.add_argument(
        "--pose",
        help=f"render one view from this camera pose: {POSE_FORMAT}; write --pose=-1,... when X is negative",
    )
    render.add_argument(
        "--goal", help="with --pose: goal marker position X,Y,Z in m (default: air-water goal)"
    )
    render.add_argument(
        "--image-size", type=_image_size, default=100, help="camera pixels, square (default 100)"
    )
    render.add_argument(
        "--water",
        choices=sorted(WATER_PRESETS),
        help="water preset (default: default); not with --sheet water",
    )
    render.add_argument(
        "--scale",
        type=positive_int,
        help=f"nearest-neighbour upscale (default {VIEW_SCALE}; {SHEET_SCALE} with --sheet)",
    )
    render.set_defaults(func=cmd_render)

    bench = sub.add_parser(
        "bench",
        help="benchmarks (SPEC §10)",
        description="Benchmarks. Each reports the machine and device with every figure.",
    )
    bench_sub = bench.add_subparsers(dest="bench", metavar="BENCH", required=True)
    sim = bench_sub.add_parser(
        "sim",
        help="env-steps/s of the vector env's tensor path",
        description="Env-steps per second of cuprl/HUAUVNav-v0's native vector env (tensor path) with random "
        "actions and full observations (RGB + depth, 3-frame stacks). Construction, reset and warm-up steps "
        "are excluded (reported as warmup_s; as compile_s too with --compile). --json writes one object, or "
        "a list when --num-envs has several values; --markdown adds or replaces one table row per result.",
    )
    sim.add_argument(
        "--num-envs", type=positive_int, nargs="+", default=[16], help="N, one or more (default 16)"
    )
    sim.add_argument("--steps", type=positive_int, default=20, help="timed vector steps (default 20)")
    sim.add_argument("--world", default="pool4", help="world name or file (default: pool4)")
    sim.add_argument("--device", default="auto", help="cpu, cuda or auto (default: auto)")
    sim.add_argument(
        "--compile",
        action=argparse.BooleanOptionalAction,
        default=False,
        help="run the simulator under torch.compile (default: --no-compile)",
    )
    sim.add_argument(
        "--dynamics", choices=("hydrone", "kinematic"), default="hydrone", help="default: hydrone"
    )
    sim.add_argument(
        "--image-size", type=_image_size, default=100, help="camera pixels, square (default 100)"
    )
    sim.add_argument("--warmup-steps", type=int, default=None, help="untimed steps (default 3, compiled 5)")
    sim.add_argument("--seed", type=int, default=0, help="env and action seed (default 0)")
    sim.add_argument("--threads", type=int, default=0, help="torch CPU threads (default 0: torch's default)")
    sim.add_argument("--json", help="write the result(s) to this JSON file")
    sim.add_argument("--markdown", help="add/replace the result rows in this Markdown file's table")
    sim.set_defaults(func=cmd_bench_sim)

    rend = bench_sub.add_parser(
        "render",
        help="frames/s of the camera with and without surface optics (and stereo depth)",
        description="Frames per second of the camera alone at the first observations of N training "
        "episodes: without the water-surface optics (rays straight through z = 0), with them (Fresnel, "
        "Snell's window), and their time ratio; with --stereo also stereo depth estimation (rendering the "
        "4x pair plus OpenCV StereoSGBM), split into render and match time.",
    )
    rend.add_argument(
        "--num-envs", type=positive_int, nargs="+", default=[64], help="N, one or more (default 64)"
    )
    rend.add_argument("--frames", type=positive_int, default=10, help="timed renders of N views (default 10)")
    rend.add_argument("--world", default="pool4", help="world name or file (default: pool4)")
    rend.add_argument("--device", default="auto", help="cpu, cuda or auto (default: auto)")
    rend.add_argument(
        "--compile",
        action=argparse.BooleanOptionalAction,
        default=False,
        help="render under torch.compile (default: --no-compile)",
    )
    rend.add_argument("--image-size", type=_image_size, default=100, help="camera pixels (default 100)")
    rend.add_argument("--stereo", action="store_true", help="also time stereo depth (needs OpenCV)")
    rend.add_argument("--seed", type=int, default=0, help="episode seed (default 0)")
    rend.add_argument("--threads", type=int, default=0, help="torch CPU threads (default 0: torch's default)")
    rend.add_argument("--json", help="write the result(s) to this JSON file")
    rend.set_defaults(func=cmd_bench_render)

    agent = bench_sub.add_parser(
        "agent",
        help="seconds per agent update, replay sampling latency and bytes per transition",
        description="One full update of the algorithm on a synthetic batch (the paper config by default: "
        "batch 170, 100 x 100 images, hidden 1024), against one forward + backward pass of its encoder on "
        "the same batch; and the replay: a buffer of --capacity filled with random frames, sampled --batch "
        "at a time. Writes update_s, sample_ms, bytes_per_transition and device (--json).",
    )
    agent.add_argument(
        "--algo",
        default="cuprl",
        choices=("cuprl", "depth-cuprl", "curl-depth", "curl", "sac-cnn-prio", "sac"),
        help="algorithm (default: cuprl)",
    )
    agent.add_argument("--batch", type=positive_int, default=170, help="batch size (default 170, ref code)")
    agent.add_argument("--image-size", type=_image_size, default=100, help="camera pixels (default 100)")
    agent.add_argument(
        "--capacity", type=positive_int, default=100_000, help="replay capacity (default 100000)"
    )
    agent.add_argument("--repeats", type=positive_int, default=4, help="timed updates (default 4)")
    agent.add_argument("--device", default="auto", help="cpu, cuda or auto (default: auto)")
    agent.add_argument(
        "--threads", type=int, default=0, help="torch CPU threads (default 0: torch's default)"
    )
    agent.add_argument("--json", help="write the result to this JSON file")
    agent.set_defaults(func=cmd_bench_agent)

    tr = bench_sub.add_parser(
        "train",
        help="a training loop end to end: env-steps/s, updates/s, where the wall time goes",
        description="Runs `cuprl train` itself in a temporary directory and stops it after --seconds of "
        "steady state (the random warm-up excluded). Prints env-steps/s, updates/s and the share of wall "
        "time in env step, act, replay add, replay sample, update, evaluation and logs/checkpoints.",
    )
    tr.add_argument("--algo", default="cuprl", choices=tuple(ALGORITHMS), help="algorithm (default: cuprl)")
    tr.add_argument("--preset", default="cpu", choices=tuple(PRESETS), help="preset (default: cpu)")
    tr.add_argument("--seconds", type=float, default=60.0, help="steady-state seconds to time (default 60)")
    tr.add_argument("--world", default="pool4", help="world name or file (default: pool4)")
    tr.add_argument("--seed", type=int, default=0, help="seed (default 0)")
    tr.add_argument("--device", default="cpu", choices=("auto", "cpu", "cuda"), help="default: cpu")
    tr.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE", help="a dotted RunConfig leaf, as train"
    )
    tr.add_argument("--threads", type=int, default=0, help="torch CPU threads (default 0: torch's default)")
    tr.add_argument("--json", help="write the result to this JSON file")
    tr.set_defaults(func=cmd_bench_train)

    from cuprl.evaluate import cli as eval_cli

    eval_cli.add_bench_arguments(
        bench_sub.add_parser("eval", help=eval_cli.BENCH_HELP, description=eval_cli.BENCH_DESCRIPTION)
    )

    from cuprl import demo

    demo.add_arguments(sub.add_parser("demo", help=demo.HELP, description=demo.DESCRIPTION))

    trn = sub.add_parser(
        "train",
        help="train an agent (SPEC §9): CSV/TensorBoard logs, evaluations, atomic checkpoints, resume",
        description="Train --algo on --world for --steps env steps and write the run directory --out: "
        "config.json, metrics.csv (one row per log interval: step, time_s, steps_per_s and every metric), "
        "checkpoint.pt (atomic; every checkpoint_every_steps and at the end) and tb/ (TensorBoard: "
        "tensorboard --logdir OUT/tb). Random uniform actions for the first random_steps, one "
        "update per env step after update_after_steps; every eval_every_steps, eval_episodes deterministic "
        "episodes on a separate env (eval/return: mean return; eval/success: fraction of episodes with at "
        "least one arrival). --resume DIR continues a stopped run from its last checkpoint (optionally to a "
        "new --steps): the agent, counters and RNG states are restored, CSV rows written after the "
        "checkpoint are dropped, and the replay buffer, which is not saved, is refilled with "
        "update_after_steps random-action transitions that do not count as training steps. --out must "
        "not already hold a run.",
    )
    trn.add_argument("--algo", choices=tuple(ALGORITHMS), help="algorithm (required unless --resume)")
    trn.add_argument("--world", help="world name or file (required unless --resume)")
    trn.add_argument(
        "--steps", type=positive_int, help="total env steps (required; with --resume: a new total)"
    )
    trn.add_argument("--seed", type=int, help="seed of env, agent, replay and random actions (default 0)")
    trn.add_argument("--out", help="run directory to create (required unless --resume)")
    trn.add_argument("--device", choices=("auto", "cpu", "cuda"), help="default: auto")
    trn.add_argument(
        "--num-envs",
        type=positive_int,
        help="parallel training envs (default 1; step counts must be multiples of it)",
    )
    trn.add_argument(
        "--preset",
        choices=tuple(PRESETS),
        help="paper (default: SPEC settings, 100 px, kinematic dynamics) or tiny (32 px, 2 conv layers of "
        "16 filters, hidden 128, batch 64, initial temperature 0.001, replay 5000, 200-step episodes, eval "
        "every 250 steps: CPU demos and tests; see cuprl.train.config.PRESETS)",
    )
    trn.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="set a leaf of the run's configuration tree by its dotted key, e.g. "
        "env.task.progress_scale=1.0, env.camera.width_px=64, agent.hidden_dim=128, replay.alpha=0.6, "
        "schedule.update_ratio=0.25 (see cuprl.train.config); repeatable; unknown keys are errors naming "
        "the valid ones",
    )
    trn.add_argument("--resume", metavar="DIR", help="continue the run in DIR from its checkpoint")
    trn.add_argument("--threads", type=int, default=0, help="torch CPU threads (default 0: torch's default)")
    trn.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    trn.set_defaults(func=cmd_train)

    from cuprl import report

    report.add_arguments(sub.add_parser("report", help=report.HELP, description=report.DESCRIPTION))

    from cuprl.ros import node as ros_node
    from cuprl.ros import sim_robot as ros_sim

    ros_node.add_arguments(sub.add_parser("ros-node", help=ros_node.HELP, description=ros_node.DESCRIPTION))
    ros_sim.add_arguments(sub.add_parser("ros-sim", help=ros_sim.HELP, description=ros_sim.DESCRIPTION))

    eval_cli.add_arguments(sub.add_parser("evaluate", help=eval_cli.HELP, description=eval_cli.DESCRIPTION))

    from cuprl import export as exporter

    exporter.add_arguments(sub.add_parser("export", help=exporter.HELP, description=exporter.DESCRIPTION))

    from cuprl import reproduce

    reproduce.add_arguments(
        sub.add_parser("reproduce", help=reproduce.HELP, description=reproduce.DESCRIPTION)
    )

    worlds = sub.add_parser(
        "worlds", help="list the shipped worlds", description="List the shipped worlds with a description."
    )
    worlds.set_defaults(func=cmd_worlds)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``cuprl`` command line; returns the exit status (2 on a cuprl error, printed on one line)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except CuprlError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
