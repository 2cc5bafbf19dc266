"""``cuprl bench sim|render|agent|train|eval|memory``: the benchmarks of :mod:`cuprl.bench` (SPEC §10).

Each subcommand parses its options, calls one measurement and prints one line per result; ``--json``
writes the result too. Every figure carries its machine, device and the other processes' load.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass

from cuprl.agents.config import ALGORITHMS
from cuprl.argtypes import int_in, positive_int
from cuprl.commands.options import (
    add_device,
    add_json,
    add_seed,
    add_set,
    add_threads,
    call_with_args,
    torch_threads,
    write_json,
)
from cuprl.evaluate.protocol import DEFAULT_BATCH
from cuprl.sim.world import SCENARIOS
from cuprl.train.config import PRESETS

HELP = "benchmarks (SPEC §10): simulator, camera, agent update, training loop, evaluation"
DESCRIPTION = "Benchmarks. Each reports the machine and device with every figure."
_image_size = int_in(8, 1024, "pixels")
_COMPILE_HELP = "under torch.compile (default: --no-compile)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The benchmarks of :data:`BENCHMARKS` as subcommands."""
    sub = parser.add_subparsers(dest="bench", metavar="BENCH", required=True)
    for name, bench in BENCHMARKS.items():
        parser = sub.add_parser(name, help=bench.help, description=bench.description)
        bench.add_arguments(parser)
        add_threads(parser)  # every benchmark: the threads it runs on, and --json
        add_json(parser)


def run(args: argparse.Namespace) -> int:
    """Measure with ``--threads`` torch threads, print a line per result, write ``--json`` (one object,
    or a list for several results)."""
    bench = BENCHMARKS[args.bench]
    results = []
    with torch_threads(args.threads):
        for result in bench.measure(args):
            print(bench.describe(result), flush=True)
            results.append(result)
    if args.json:
        write_json(args.json, results[0] if len(results) == 1 else results)
    if bench.finish is not None:
        bench.finish(args, results)
    return 0


def _add_compile(parser: argparse.ArgumentParser, what: str) -> None:
    parser.add_argument(
        "--compile", action=argparse.BooleanOptionalAction, default=False, help=f"{what} {_COMPILE_HELP}"
    )


# ---------------------------------------------------------------------- bench sim
SIM_DESCRIPTION = (
    "Env-steps per second of cuprl/HUAUVNav-v0's native vector env (tensor path) with random actions and "
    "full observations (RGB + depth, 3-frame stacks). Construction, reset and warm-up steps are excluded "
    "(reported as warmup_s; as compile_s too with --compile). --json writes one object, or a list when "
    "--num-envs has several values; --markdown adds or replaces one table row per result."
)


def add_sim_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--num-envs", type=positive_int, nargs="+", default=[16], help="N, one or more (default 16)"
    )
    parser.add_argument("--steps", type=positive_int, default=20, help="timed vector steps (default 20)")
    parser.add_argument("--world", default="pool4", help="world name or file (default: pool4)")
    add_device(parser)
    _add_compile(parser, "run the simulator")
    parser.add_argument(
        "--dynamics", choices=("hydrone", "kinematic"), default="hydrone", help="default: hydrone"
    )
    parser.add_argument(
        "--image-size", type=_image_size, default=100, help="camera pixels, square (default 100)"
    )
    parser.add_argument(
        "--warmup-steps", type=int, default=None, help="untimed steps (default 3, compiled 5)"
    )
    add_seed(parser, "env and action seed (default 0)")
    parser.add_argument("--markdown", help="add/replace the result rows in this Markdown file's table")


def measure_sim(args: argparse.Namespace) -> Iterator[dict]:
    """One result per ``--num-envs`` value, each as soon as it is measured."""
    from cuprl.bench.sim import bench_sim

    for n in args.num_envs:
        yield call_with_args(bench_sim, args, num_envs=n)


def describe_sim(r: dict) -> str:
    warm = f"compile {r['compile_s']:.1f} s" if r["compile"] else f"warm-up {r['warmup_s']:.1f} s"
    return (
        f"sim  N={r['num_envs']:<5d} {r['env_steps_per_s']:10.1f} env-steps/s {r['step_ms']:8.1f} ms/step  "
        f"({r['world']}, {r['dynamics']}, {r['device']}, {'compiled' if r['compile'] else 'eager'}, {warm})"
    )


def markdown_sim(args: argparse.Namespace, results: list[dict]) -> None:
    """``--markdown``: add or replace the results' rows in that file's table."""
    from cuprl.bench.sim import update_markdown

    if args.markdown:
        print(f"updated {update_markdown(args.markdown, results)}")


# ---------------------------------------------------------------------- bench render
RENDER_DESCRIPTION = (
    "Frames per second of the camera alone at the first observations of N training episodes: without the "
    "water-surface optics (rays straight through z = 0), with them (Fresnel, Snell's window), and their "
    "time ratio; with --stereo also stereo depth estimation (rendering the 4x pair plus OpenCV "
    "StereoSGBM), split into render and match time."
)


def add_render_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--num-envs", type=positive_int, nargs="+", default=[64], help="N, one or more (default 64)"
    )
    parser.add_argument(
        "--frames", type=positive_int, default=10, help="timed renders of N views (default 10)"
    )
    parser.add_argument("--world", default="pool4", help="world name or file (default: pool4)")
    add_device(parser)
    _add_compile(parser, "render")
    parser.add_argument("--image-size", type=_image_size, default=100, help="camera pixels (default 100)")
    parser.add_argument("--stereo", action="store_true", help="also time stereo depth (needs OpenCV)")
    add_seed(parser, "episode seed (default 0)")


def measure_render(args: argparse.Namespace) -> Iterator[dict]:
    """One result per ``--num-envs`` value, each as soon as it is measured."""
    from cuprl.bench.render import bench_render

    for n in args.num_envs:
        yield call_with_args(bench_render, args, num_envs=n)


def describe_render(r: dict) -> str:
    off, on, st = r["optics_off"], r["optics_on"], r["stereo"]
    line = (
        f"render N={r['num_envs']:<5d} optics off {off['frames_per_s']:9.1f} frames/s, "
        f"on {on['frames_per_s']:9.1f} frames/s: on/off time {r['optics_ratio']:.2f}x"
    )
    if st is not None:
        line += (
            f"; stereo {st['frames_per_s']:.1f} frames/s (render {st['render_ms']:.0f} ms + match "
            f"{st['match_ms']:.0f} ms per batch)"
        )
    return line


# ---------------------------------------------------------------------- bench agent
AGENT_DESCRIPTION = (
    "One full update of the algorithm on a synthetic batch (the paper config by default: batch 170, "
    "100 x 100 images, hidden 1024), against one forward + backward pass of its encoder on the same batch; "
    "and the replay: a buffer of --capacity filled with random frames, sampled --batch at a time. Writes "
    "update_s, sample_ms, bytes_per_transition and device (--json)."
)


def add_agent_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--algo", default="cuprl", choices=tuple(ALGORITHMS), help="algorithm (default: cuprl)"
    )
    parser.add_argument(
        "--batch",
        dest="batch_size",
        metavar="BATCH",
        type=positive_int,
        default=170,
        help="batch size (default 170, ref code)",
    )
    parser.add_argument("--image-size", type=_image_size, default=100, help="camera pixels (default 100)")
    parser.add_argument(
        "--capacity", type=positive_int, default=100_000, help="replay capacity (default 100000)"
    )
    parser.add_argument("--repeats", type=positive_int, default=4, help="timed updates (default 4)")
    add_device(parser)


def measure_agent(args: argparse.Namespace) -> Iterable[dict]:
    from cuprl.bench.agent import bench_agent

    return [call_with_args(bench_agent, args)]


def describe_agent(r: dict) -> str:
    ratio = r["update_to_encoder_pass"]
    versus = "no encoder" if ratio is None else f"{ratio:.2f}x an encoder forward+backward"
    return (
        f"agent {r['algo']}: update {r['update_s']:.3f} s ({versus}), sample {r['sample_ms']:.2f} ms for "
        f"{r['batch_size']}, {r['bytes_per_transition']:,.0f} bytes per transition, {r['device']}"
    )


# ---------------------------------------------------------------------- bench train
TRAIN_DESCRIPTION = (
    "Runs `cuprl train` itself in a temporary directory and stops it after --seconds of steady state (the "
    "random warm-up excluded). Prints env-steps/s, updates/s and the share of wall time in env step, act, "
    "replay add, replay sample, update, evaluation and logs/checkpoints."
)


def add_train_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--algo", default="cuprl", choices=tuple(ALGORITHMS), help="algorithm (default: cuprl)"
    )
    parser.add_argument("--preset", default="cpu", choices=tuple(PRESETS), help="preset (default: cpu)")
    parser.add_argument(
        "--seconds", type=float, default=60.0, help="steady-state seconds to time (default 60)"
    )
    parser.add_argument("--world", default="pool4", help="world name or file (default: pool4)")
    add_seed(parser, "seed (default 0)")
    add_device(parser, "cpu")
    add_set(parser, "schedule.update_ratio=0.5")


def measure_train(args: argparse.Namespace) -> Iterable[dict]:
    from cuprl.bench.training import bench_train

    return [call_with_args(bench_train, args, sets=args.set)]


def describe_train(r: dict) -> str:
    from cuprl.bench.training import summary_line

    return summary_line(r)


# ---------------------------------------------------------------------- bench eval
EVAL_DESCRIPTION = (
    "Time --episodes evaluation episodes (default 1000, pool4-test air-water) of a freshly initialised "
    "--algo agent at --preset's settings, as cuprl evaluate runs them (batches of --batch-size envs, depth "
    "off for RGB policies). Env construction is excluded. Reports the time, env steps, outcomes and other "
    "processes' CPU load; --json writes the result."
)


def add_eval_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--algo", choices=tuple(ALGORITHMS), default="cuprl", help="default: cuprl")
    parser.add_argument("--preset", choices=tuple(PRESETS), default="paper", help="default: paper")
    parser.add_argument("--episodes", type=positive_int, default=1000, help="default 1000")
    parser.add_argument("--world", default="pool4-test", help="default: pool4-test")
    parser.add_argument("--scenario", choices=SCENARIOS, default="air-water", help="default: air-water")
    parser.add_argument(
        "--batch-size", type=positive_int, default=DEFAULT_BATCH, help=f"default {DEFAULT_BATCH}"
    )
    parser.add_argument(
        "--max-steps", type=positive_int, help="timeout (default: the preset's max_episode_steps)"
    )
    add_device(parser, "cpu")
    _add_compile(parser, "render")
    add_seed(parser, "agent init and episode seeds (default 0)")


def measure_eval(args: argparse.Namespace) -> Iterable[dict]:
    from cuprl.bench.evaluation import bench_eval

    return [call_with_args(bench_eval, args)]


def describe_eval(r: dict) -> str:
    load = r["machine"]["other_cpu_load_cores"]
    return (
        f"eval {r['algo']} ({r['preset']}, {r['image_size']} px) on {r['world']} {r['scenario']}: "
        f"{r['episodes']} episodes in {r['time_s']:.1f} s ({r['env_steps']} env steps, "
        f"{r['env_steps_per_s']:.0f}/s; {r['counts']}), batch {r['batch_size']}, {r['device']}"
        f"{', compiled' if r['compile'] else ''}, "
        f"other load {'n/a' if load is None else f'{load:.1f}'} cores"
    )


# ---------------------------------------------------------------------- bench memory
MEMORY_DESCRIPTION = (
    "Resident memory (RSS) of the vector env over a long run: --num-envs envs step --env-steps env steps "
    "in all with random actions (camera on at --image-size), RSS sampled --samples times. Prints the "
    "growth after the first tenth of the run and its slope in MB per million env steps (a training run "
    "logs the same figure as sys/rss_mb in metrics.csv)."
)


def add_memory_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--env-steps", type=positive_int, default=1_000_000, help="env steps in all (default 1000000)"
    )
    parser.add_argument("--num-envs", type=positive_int, default=64, help="N (default 64)")
    parser.add_argument("--world", default="pool4", help="world name or file (default: pool4)")
    parser.add_argument("--image-size", type=_image_size, default=32, help="camera pixels (default 32)")
    parser.add_argument("--samples", type=positive_int, default=20, help="RSS samples (default 20)")
    add_device(parser, "cpu")
    add_seed(parser, "env and action seed (default 0)")


def measure_memory(args: argparse.Namespace) -> Iterable[dict]:
    from cuprl.bench.memory import bench_memory

    return [call_with_args(bench_memory, args)]


def describe_memory(r: dict) -> str:
    rss, slope = r["rss_mb"], r["slope_mb_per_million"]
    return (
        f"memory N={r['num_envs']} over {r['env_steps']:,} env steps ({r['env_steps_per_s']:.0f}/s): RSS "
        f"{rss[0]:.0f} -> {rss[-1]:.0f} MB (max {max(rss):.0f}); growth after the first tenth "
        f"{r['growth_mb']:+.1f} MB, slope {'n/a' if slope is None else f'{slope:+.2f}'} MB per million"
    )


@dataclass(frozen=True)
class Benchmark:
    """One ``cuprl bench`` subcommand: its options, its measurement and its line per result."""

    help: str
    description: str
    add_arguments: Callable[[argparse.ArgumentParser], None]
    measure: Callable[[argparse.Namespace], Iterable[dict]]
    describe: Callable[[dict], str]
    finish: Callable[[argparse.Namespace, list[dict]], None] | None = None


BENCHMARKS = {
    "sim": Benchmark(
        "env-steps/s of the vector env's tensor path",
        SIM_DESCRIPTION,
        add_sim_arguments,
        measure_sim,
        describe_sim,
        markdown_sim,
    ),
    "render": Benchmark(
        "frames/s of the camera with and without surface optics (and stereo depth)",
        RENDER_DESCRIPTION,
        add_render_arguments,
        measure_render,
        describe_render,
    ),
    "agent": Benchmark(
        "seconds per agent update, replay sampling latency and bytes per transition",
        AGENT_DESCRIPTION,
        add_agent_arguments,
        measure_agent,
        describe_agent,
    ),
    "train": Benchmark(
        "a training loop end to end: env-steps/s, updates/s, where the wall time goes",
        TRAIN_DESCRIPTION,
        add_train_arguments,
        measure_train,
        describe_train,
    ),
    "eval": Benchmark(
        "seconds for evaluation episodes of an untrained agent (paper or tiny preset)",
        EVAL_DESCRIPTION,
        add_eval_arguments,
        measure_eval,
        describe_eval,
    ),
    "memory": Benchmark(
        "resident memory of the vector env over a long run (a leak shows as growth)",
        MEMORY_DESCRIPTION,
        add_memory_arguments,
        measure_memory,
        describe_memory,
    ),
}
