"""``build_report``: runs in, ``report.md`` and its PNG figures out; and the ``cuprl report`` command.

Output (``out_dir``)::

    report.md                                  header, runs, Tables 1-2, full tables, figure links
    figures/fig5a_training_pool4.png           Fig. 5 per training world (fig5b: maze; others training_W)
    figures/fig6_trajectories_pool4-test.png   Fig. 6 / 9 per (training, test world) pair
    figures/fig7_final_distance_pool4-test_air-water.png   Figs. 7, 8, 10, 11 per pair and scenario

Pairs and worlds outside the paper's protocol (e.g. ``empty``) get the same figures under generic names
(``trajectories_<train>_<test>.png``, ``final_distance_<train>_<test>_<scenario>.png``) and a full table,
but no Table 1 / 2.
"""

from __future__ import annotations

import datetime
import re
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np

from cuprl.report import figures
from cuprl.report.runs import SCENARIOS, Pooled, Run, group_runs, load_runs, pool_evals
from cuprl.report.tables import PAPER_TABLES, algo_name, full_table, paper_table

DEFAULT_OUT = "out/report"
FIGURES_DIR = "figures"
FIG5 = {"pool4": "5a", "maze": "5b"}
TRAJECTORY_FIGS = {("pool4", "pool4-test"): 6, ("maze", "maze-test"): 9}
DISTANCE_FIGS = {
    ("pool4", "pool4-test", "air-water"): 7,
    ("pool4", "pool4-test", "water-air"): 8,
    ("maze", "maze-test", "air-water"): 10,
    ("maze", "maze-test", "water-air"): 11,
}
"""The paper's figure numbers of the protocol's (training world, test world[, scenario]) (SPEC §9)."""


def build_report(run_dirs: Iterable[str | Path], out_dir: str | Path = DEFAULT_OUT) -> Path:
    """Write ``out_dir/report.md`` and its figures for the runs in ``run_dirs``; returns the report's path.

    Runs of the same algorithm and training world are that cell's seeds (see :mod:`cuprl.report.runs`).

    Raises:
        cuprl.report.runs.RunDirError: a run directory or one of its files is missing or unreadable.
    """
    runs = load_runs(run_dirs)
    out = Path(out_dir)
    fig_dir = out / FIGURES_DIR
    pooled = pool_evals(runs)
    report = out / "report.md"
    lines = _header(runs)

    lines += ["## Training curves (paper Fig. 5)", ""]
    by_world: dict[str, dict[str, list[Run]]] = {}
    for (world, algo), members in group_runs(runs).items():
        by_world.setdefault(world, {})[algo] = members
    for world, groups in by_world.items():
        name = f"fig{FIG5[world]}_training_{world}" if world in FIG5 else f"training_{world}"
        png = figures.training_figure(groups, world, fig_dir / f"{_safe(name)}.png")
        lines += [f"![Training on {world}]({_rel(png, out)})", ""]
    lines += [
        f"Top row against env steps, bottom row against wall-clock minutes of training. Returns: trailing "
        f"moving average over {figures.MA_WINDOW} logged values; `eval/return` is the mean return "
        "of the periodic deterministic evaluation (the run's schedule.eval_every_steps and eval_episodes; "
        "paper: 10 episodes every 1000 steps), scenario success that of schedule.scenario_episodes per "
        "fixed scenario of the training world, "
        "`train/episode_return` the return of the training episodes ended in a log interval. Line: mean "
        "over seeds; band: min–max over seeds (on the steps all seeds logged).",
        "",
    ]

    pairs = sorted({(p.train_world, p.world) for p in pooled})
    paper_pairs = [pair for pair in PAPER_TABLES if pair in pairs]
    if paper_pairs:
        lines += ["## Tables 1 and 2: generalization (success %)", ""]
        for pair in paper_pairs:
            lines += paper_table(pooled, runs, *pair) + [""]
        lines += [
            "Ours: `mean ± std` over seeds (sample standard deviation), or one seed's value with its 95 % "
            "confidence interval in brackets. Image: the policy's input at test time.",
            "",
        ]
    if not pairs:
        lines += [
            "No evaluations found: run `cuprl evaluate --run RUN ...` to add Tables 1-2 and Figs. 6-11.",
            "",
        ]
    for pair in pairs:
        lines += _pair_section([p for p in pooled if (p.train_world, p.world) == pair], runs, out, fig_dir)

    out.mkdir(parents=True, exist_ok=True)
    report.write_text("\n".join(lines).rstrip() + "\n")
    return report


def _header(runs: Sequence[Run]) -> list[str]:
    seeds = sorted({r.seed for r in runs})
    steps = sorted({r.steps for r in runs})
    lines = [
        "# cuprl report",
        "",
        f"Generated {datetime.datetime.now().astimezone().isoformat(timespec='seconds')} from {len(runs)} "
        f"run(s); seeds {', '.join(map(str, seeds))}; training steps {', '.join(f'{s:,}' for s in steps)}.",
        "",
        "The paper's numbers (Jesus et al., CUPRL, Tables 1-2) come from one trained model per algorithm, "
        "1000 deterministic test episodes per scenario, in the authors' Gazebo simulation; ours from this "
        "package's simulator and the runs below, so they are compared in kind (who succeeds, in which "
        "transition), not digit for digit.",
        "",
        "| Run | Algorithm | Training world | Seed | Steps | Last logged step | Resumed | Evaluations |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in runs:
        step = r.metrics.get("step", np.zeros(0))
        last = f"{int(np.nanmax(step)):,}" if len(step) and np.isfinite(step).any() else "—"
        evals = ", ".join(f"{e.world} {e.scenario}" for e in r.evals) or "none"
        resumes = r.config.get("resumes") or []
        resumed = "; ".join(f"at {e.get('step', 0):,}: replay {e.get('replay', '?')}" for e in resumes)
        lines.append(
            f"| `{r.path}` | {algo_name(r.algo)} | {r.train_world} | {r.seed} | {r.steps:,} | {last} "
            f"| {resumed or 'no'} | {evals} |"
        )
    return lines + [""]


def _pair_section(cells: list[Pooled], runs: Sequence[Run], out: Path, fig_dir: Path) -> list[str]:
    """Full tables, the trajectory figure and the distance figures of one (training, test world) pair."""
    train, world = cells[0].train_world, cells[0].world
    lines = [f"## Trained on {train}, tested on {world}", ""]
    for scenario in SCENARIOS:
        if any(p.scenario == scenario for p in cells):
            episodes = sorted(
                {ev.summary["episodes"] for p in cells if p.scenario == scenario for ev in p.evals}
            )
            lines += [f"### {scenario} ({', '.join(map(str, episodes))} episodes per seed)", ""]
            lines += full_table(cells, runs, scenario) + [""]
    lines += [
        "Rates: mean ± std over seeds (one seed: its 95 % interval in brackets). Final distance: mean over "
        "seeds of the median, with the min and max over all episodes. Steps to goal: mean over the seeds "
        "with a success of their median.",
        "",
    ]
    number = TRAJECTORY_FIGS.get((train, world))
    stem = f"fig{number}_trajectories_{world}" if number else f"trajectories_{train}_{world}"
    png = figures.trajectory_figure(cells, fig_dir / f"{_safe(stem)}.png")
    paper = f" (paper Fig. {number})" if number else ""
    lines += [
        f"Trajectories{paper}: {figures.TRAJECTORY_EPISODES} episodes per panel, taken in turn from the "
        "seeds.",
        "",
        f"![Trajectories, {train} -> {world}]({_rel(png, out)})",
        "",
    ]
    for scenario in SCENARIOS:
        here = [p for p in cells if p.scenario == scenario]
        if not here:
            continue
        number = DISTANCE_FIGS.get((train, world, scenario))
        stem = (
            f"final_distance_{world}_{scenario}" if number else f"final_distance_{train}_{world}_{scenario}"
        )
        png = figures.distance_figure(
            here, fig_dir / f"{_safe(f'fig{number}_{stem}' if number else stem)}.png"
        )
        paper = f" (paper Fig. {number})" if number else ""
        lines += [
            f"Final distance, {scenario}{paper}:",
            "",
            f"![Final distance, {scenario}]({_rel(png, out)})",
            "",
        ]
    return lines


def linked_figures(report: str | Path) -> list[Path]:
    """The image files ``report.md`` links (``![...](path)``), resolved next to it, in order."""
    report = Path(report)
    return [report.parent / m for m in re.findall(r"!\[[^\]]*\]\(([^)]+)\)", report.read_text())]


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "_", name)


def _rel(path: Path, base: Path) -> str:
    return path.relative_to(base).as_posix()
