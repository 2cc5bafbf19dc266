"""The report's Markdown tables: the paper's Tables 1 and 2 beside its numbers, and full per-scenario tables.

Cells pool seeds as :func:`cuprl.report.runs.pool_evals` does: ``mean ± std`` over seeds (sample standard
deviation), or for a single seed its value and its 95 % confidence interval in brackets.
"""

from __future__ import annotations

from collections.abc import Sequence

from cuprl.agents.config import ALGORITHM_LABELS, ALGORITHMS
from cuprl.report.runs import Pooled, Run, base_algo
from cuprl.sim.world import SCENARIOS

ALGO_ORDER = tuple(ALGORITHMS)
"""Row order: the registry's, which is the paper's (Tables 1-2), then the state baseline (ours)."""

IMAGES = {"rgb": "RGB", "depth": "Depth", "state": "State"}

PAPER_TABLES: dict[tuple[str, str], dict] = {
    ("pool4", "pool4-test"): {
        "number": 1,
        "title": "Generalization experiment on the first scenario (trained on pool4, tested on pool4-test)",
        "success_pct": {
            "cuprl": (100.0, 24.5),
            "depth-cuprl": (97.7, 30.1),
            "curl-depth": (0.0, 0.0),
            "curl": (0.0, 15.3),
            "sac-cnn-prio": (0.0, 0.0),
        },
    },
    ("maze", "maze-test"): {
        "number": 2,
        "title": "Generalization experiment on the second scenario (trained on maze, tested on maze-test)",
        "success_pct": {
            "cuprl": (100.0, 14.6),
            "depth-cuprl": (100.0, 0.0),
            "curl-depth": (0.0, 0.0),
            "curl": (0.0, 0.0),
            "sac-cnn-prio": (0.0, 0.0),
        },
    },
}
"""The paper's success rates, % (air-water, water-air), 1000 episodes each (SPEC §9), by (train, test)."""


def algo_name(algo: str) -> str:
    """The paper's name of a report label (``cuprl (distilled)`` → ``CUPRL (distilled)``)."""
    base = base_algo(algo)
    return ALGORITHM_LABELS.get(base, base) + algo[len(base) :]


def image_of(algo: str, runs: Sequence[Run] = ()) -> str:
    """The Image column: RGB / Depth / State, from the registry or a custom run's ``agent.policy_input``."""
    key = ALGORITHMS.get(base_algo(algo), {}).get("policy_input")
    key = key or next((r.policy_input for r in runs if r.policy_input), None)
    return IMAGES.get(key, key or "?")


def algo_sort_key(algo: str) -> tuple[int, str]:
    base = base_algo(algo)
    return (ALGO_ORDER.index(base) if base in ALGO_ORDER else len(ALGO_ORDER), algo)


def fmt_rate(mean_std: tuple[float, float | None], ci95: tuple[float, float] | None = None) -> str:
    """``62.5 ± 3.5`` over seeds; one seed: ``62.5`` or ``62.5 [55.1, 69.0]`` with its 95 % interval."""
    mean, std = mean_std
    if std is not None:
        return f"{mean:.1f} ± {std:.1f}"
    return f"{mean:.1f} [{ci95[0]:.1f}, {ci95[1]:.1f}]" if ci95 else f"{mean:.1f}"


def paper_table(pooled: Sequence[Pooled], runs: Sequence[Run], train_world: str, world: str) -> list[str]:
    """Markdown lines of the paper's Table 1 or 2 for (``train_world``, ``world``), ours beside the paper's.

    Every paper row is listed, ``not run`` where no run of it was evaluated; an algorithm the paper lacks
    (``sac``) follows with ``—`` as the paper's value.
    """
    spec = PAPER_TABLES[(train_world, world)]
    cells = {(p.algo, p.scenario): p for p in pooled if (p.train_world, p.world) == (train_world, world)}
    algos = sorted({*spec["success_pct"], *(a for a, _ in cells)}, key=algo_sort_key)
    lines = [
        f"**Table {spec['number']}.** {spec['title']}: success %, ours (paper's in parentheses).",
        "",
        "| Algorithm | Image | Air-water | Water-air |",
        "|---|---|---|---|",
    ]
    for algo in algos:
        paper = spec["success_pct"].get(algo)
        row = [algo_name(algo), image_of(algo, [r for r in runs if r.algo == algo])]
        for k, scenario in enumerate(SCENARIOS):
            p = cells.get((algo, scenario))
            ours = fmt_rate(p.success_pct, p.success_ci95_pct) if p else "not run"
            row.append(f"{ours} ({f'{paper[k]:g}' if paper else '—'})")
        lines.append("| " + " | ".join(row) + " |")
    seeds = sorted({len(p.seeds) for p in cells.values()})
    lines += [
        "",
        f"Seeds per cell: {', '.join(map(str, seeds)) or '—'}. Paper: one model per algorithm, 1000 "
        "episodes per scenario.",
    ]
    return lines


def full_table(pooled: Sequence[Pooled], runs: Sequence[Run], scenario: str) -> list[str]:
    """Markdown lines of every algorithm's outcome in one (training world, test world, ``scenario``)."""
    lines = [
        "| Algorithm | Image | Seeds | Episodes | Success % | Collision % | Timeout % "
        "| Final distance m, median (min–max) | Steps to goal, median |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for p in sorted((p for p in pooled if p.scenario == scenario), key=lambda p: algo_sort_key(p.algo)):
        steps = "—" if p.steps_to_goal is None else f"{p.steps_to_goal:.0f}"
        lines.append(
            f"| {algo_name(p.algo)} | {image_of(p.algo, [r for r in runs if r.algo == p.algo])} "
            f"| {len(p.seeds)} | {p.episodes} | {fmt_rate(p.success_pct, p.success_ci95_pct)} "
            f"| {fmt_rate(p.collision_pct)} | {fmt_rate(p.timeout_pct)} "
            f"| {p.distance_median_m:.2f} ({p.distance_min_m:.2f}–{p.distance_max_m:.2f}) | {steps} |"
        )
    return lines
