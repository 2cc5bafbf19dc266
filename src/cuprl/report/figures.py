"""The report's figures (matplotlib, Agg canvas, no pyplot state): paper Figs. 5, 6/9 and 7/8/10/11.

- :func:`training_figure` (Fig. 5): per algorithm, the trailing moving average (``MA_WINDOW`` logged
  values) of the evaluation return and of the training episode return against env steps. Seeds are put
  on the steps where all of them have data (linear interpolation); the line is their mean, the band their
  min–max.
- :func:`trajectory_figure` (Figs. 6, 9): per algorithm and scenario, a 3D view with the water surface
  z = 0 as a translucent plane, and a top view over :func:`cuprl.viz.top_view`'s map cut at the scenario's
  air height, the obstacles at its water height outlined dashed. Start green, goal red, paths blue, a
  black cross where an episode ended in a collision. ``TRAJECTORY_EPISODES`` episodes per panel, taken
  in turn from the seeds (each seed's first episodes).
- :func:`distance_figure` (Figs. 7, 8, 10, 11): per algorithm a red bar at the mean over seeds of the
  median final distance, whiskers from the smallest to the largest final distance of any seed's episode,
  a black dot per seed at its median, and the arrival radius (0.4 m) dashed.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from cuprl.report.runs import (
    DISTILLED,
    LAYOUTS,
    SCENARIOS,
    Pooled,
    Run,
    RunDirError,
    base_algo,
    group_of,
    load_episodes,
    load_trajectories,
)
from cuprl.report.tables import ALGO_ORDER, algo_name, algo_sort_key

MA_WINDOW = 10
"""Trailing moving-average window of the training curves, in logged values (paper: unstated; ours)."""
TRAJECTORY_EPISODES = 10
"""Episodes drawn per trajectory panel (the paper draws all 1000; ours, so paths stay legible)."""
CURVES = (
    ("eval/return", "evaluation return", MA_WINDOW),
    ("eval/air-water_success", "air-water scenario success", 1),
    ("eval/water-air_success", "water-air scenario success", 1),
    ("train/episode_return", "training episode return", MA_WINDOW),
)
"""Fig. 5's panels (ours: with the fixed scenarios' success when logged): metric column, axis label,
moving-average window in logged values."""
X_AXES = (("step", "env steps", 1.0), ("time_s", "wall-clock minutes", 1 / 60))
"""The curves' rows: against env steps and against wall-clock time (column, label, scale)."""
DPI = 110
START, GOAL, PATH = "#28aa3c", "#dc1e1e", "#2850dc"
_COLORS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f")


def _figure(width_in: float, height_in: float):
    from matplotlib.figure import Figure

    return Figure(figsize=(width_in, height_in), dpi=DPI, layout="constrained")


def _save(fig, path: Path) -> Path:
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    path.parent.mkdir(parents=True, exist_ok=True)
    FigureCanvasAgg(fig).print_png(path)
    return path


def _color(algo: str) -> str:
    """The algorithm's colour: one per registered algorithm; a distilled run's is four places on from its
    algorithm's, a run on random layouts two more (so CUPRL, CUPRL (distilled) and CUPRL (distilled)
    (layouts) differ), a group's (``sac [folder]``) on by its name's bytes; others by a hash of the name."""
    base = base_algo(algo)
    if base not in ALGO_ORDER:  # a stable index (str hash() is salted per process)
        return _COLORS[sum(algo.encode()) % len(_COLORS)]
    offset = 4 * (DISTILLED in algo) + 2 * (LAYOUTS in algo) + sum(group_of(algo).encode())
    return _COLORS[(ALGO_ORDER.index(base) + offset) % len(_COLORS)]


# ---------------------------------------------------------------------- Fig. 5
def moving_average(values: np.ndarray, window: int = MA_WINDOW) -> np.ndarray:
    """Trailing mean over the last ``window`` values (fewer at the start); same shape as ``values``."""
    csum = np.cumsum(np.concatenate([[0.0], np.asarray(values, dtype=np.float64)]))
    idx = np.arange(1, len(values) + 1)
    lo = np.maximum(0, idx - window)
    return (csum[idx] - csum[lo]) / (idx - lo)


def seed_band(curves: Sequence[tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, ...]:
    """(steps, mean, min, max) of several (steps, values) curves on the steps where all have data.

    The grid is every logged step inside the overlap of the curves' step ranges; each curve is linearly
    interpolated onto it. Curves with no points are skipped; all empty gives four empty arrays.
    """
    curves = [(s, v) for s, v in curves if len(s)]
    if not curves:
        return tuple(np.zeros(0) for _ in range(4))
    lo, hi = max(s[0] for s, _ in curves), min(s[-1] for s, _ in curves)
    grid = np.unique(np.concatenate([s for s, _ in curves]))
    grid = grid[(grid >= lo) & (grid <= hi)]
    stack = np.stack([np.interp(grid, s, v) for s, v in curves])
    return grid, stack.mean(0), stack.min(0), stack.max(0)


def training_figure(groups: dict[str, list[Run]], world: str, path: Path) -> Path:
    """Fig. 5 for one training world: ``groups`` maps algo -> its runs (seeds); a row of :data:`CURVES`
    against env steps, one against wall-clock minutes. Returns ``path``."""
    fig = _figure(4.2 * len(CURVES), 7.6)
    grid_axes = fig.subplots(len(X_AXES), len(CURVES), squeeze=False)
    for row, (x, x_label, scale) in zip(grid_axes, X_AXES):
        for ax, curve in zip(row, CURVES):
            _training_panel(ax, groups, curve, x, x_label, scale)
    fig.suptitle(f"Training on {world}: mean over seeds, band = min–max over seeds")
    return _save(fig, path)


def _training_panel(ax, groups, curve, x: str, x_label: str, scale: float) -> None:
    metric, label, window = curve
    drawn = False
    for algo in sorted(groups, key=algo_sort_key):
        curves = []
        for run in groups[algo]:
            steps, values = run.curve(metric, x)
            curves.append((steps * scale, moving_average(values, window)))
        grid, mean, lo, hi = seed_band(curves)
        if not len(grid):
            continue
        n = sum(1 for s, _ in curves if len(s))
        color = _color(algo)
        style = {"marker": "o", "markersize": 3} if len(grid) < 3 else {}
        ax.plot(grid, mean, color=color, label=f"{algo_name(algo)} ({n} seed{'s' * (n > 1)})", **style)
        if n > 1:
            ax.fill_between(grid, lo, hi, color=color, alpha=0.2, linewidth=0)
        drawn = True
    ax.set_xlabel(x_label)
    ax.set_ylabel(label if window == 1 else f"{label}, moving average ({window})")
    ax.grid(alpha=0.3)
    if drawn:
        ax.legend(fontsize=8)
    else:
        ax.text(0.5, 0.5, f"{metric} not logged", ha="center", va="center", transform=ax.transAxes)


# ---------------------------------------------------------------------- Figs. 6 and 9
def _geometry(world: str, cache: dict):
    """The world's SceneGeometry, or None (with a warning) when the world cannot be loaded."""
    if world not in cache:
        from cuprl.errors import WorldFileError
        from cuprl.sim.geometry import SceneGeometry
        from cuprl.sim.world import load_world

        try:
            cache[world] = SceneGeometry.from_world(load_world(world))
        except WorldFileError as exc:
            warnings.warn(f"trajectory figure: no obstacles drawn for world {world!r}: {exc}", stacklevel=3)
            cache[world] = None
    return cache[world]


def _obstacle_mask(geometry, z_m: float, extent_m: float, n: int = 200):
    """(x, y, inside) on an n x n grid over [-extent_m, extent_m]^2: obstacle occupancy at height z_m."""
    import torch

    coords = (np.arange(n) + 0.5) / n * 2 * extent_m - extent_m
    xs, ys = np.meshgrid(coords, coords)
    pts = torch.tensor(np.stack([xs, ys, np.full_like(xs, z_m)], -1), dtype=torch.float32)
    return xs, ys, geometry.obstacle_sdf(pts).numpy() < 0


def _episodes(p: Pooled, count: int) -> list[tuple[np.ndarray, str]]:
    """Up to ``count`` (positions (L, 3) m, outcome) pairs, one seed's episode after another's in turn."""
    per_seed = []
    for ev in p.evals:
        traj, rows = load_trajectories(ev), load_episodes(ev)
        if len(rows) != len(traj["lengths"]):
            raise RunDirError(
                f"{ev.path}: episodes.csv has {len(rows)} rows but trajectories.npz {len(traj['lengths'])} "
                f"episodes; re-run `cuprl evaluate --run {ev.path.parent.parent}`"
            )
        k = min(count, len(rows))
        per_seed.append([(traj["positions"][i, : traj["lengths"][i]], rows[i]["outcome"]) for i in range(k)])
    picked = [ep for turn in zip(*per_seed) for ep in turn] if per_seed else []
    leftovers = [ep for eps in per_seed for ep in eps[min(map(len, per_seed)) :]]
    return (picked + leftovers)[:count]


def trajectory_figure(
    pooled: Sequence[Pooled], path: Path, episodes: int = TRAJECTORY_EPISODES, size_px: int = 300
) -> Path:
    """Figs. 6 / 9 for one (training world, test world): a row per algorithm, 3D and top view per scenario.

    ``pooled`` holds that pair's cells (any algorithms, either scenario). Returns ``path``.
    """
    from cuprl import viz

    algos = sorted({p.algo for p in pooled}, key=algo_sort_key)
    cells = {(p.algo, p.scenario): p for p in pooled}
    fig = _figure(15, 3.6 * len(algos))
    cache: dict = {}
    first = pooled[0]
    for i, algo in enumerate(algos):
        for j, scenario in enumerate(SCENARIOS):
            ax3 = fig.add_subplot(len(algos), 4, 4 * i + 2 * j + 1, projection="3d")
            ax2 = fig.add_subplot(len(algos), 4, 4 * i + 2 * j + 2)
            p = cells.get((algo, scenario))
            title = f"{algo_name(algo)}, {scenario}"
            if p is None:
                for ax in (ax3, ax2):
                    ax.set_title(f"{title}: not evaluated", fontsize=9)
                    ax.set_axis_off()
                continue
            eps = _episodes(p, episodes)
            start, goal = np.asarray(p.evals[0].summary["start"]), np.asarray(p.evals[0].summary["goal"])
            geometry = _geometry(str(p.evals[0].summary["world"]), cache)  # a name or a world file
            half = geometry.half_width_m if geometry is not None else float(viz.EXTENT_M) - 0.3
            n_seeds = len(p.seeds)
            ax3.set_title(f"{title}: {len(eps)} episodes, {n_seeds} seed{'s' * (n_seeds > 1)}", fontsize=9)
            _draw_3d(ax3, eps, start, goal, half, geometry)
            z_air, z_water = max(start[2], goal[2]), min(start[2], goal[2])
            dashed = _draw_top(ax2, eps, start, goal, geometry, z_air, z_water, size_px)
            cut = f"obstacles at z = {z_air:+.1f} m" + (f", dashed {z_water:+.1f} m" if dashed else "")
            ax2.set_title(
                f"top view ({cut})" if geometry is not None else "top view (no world map)", fontsize=9
            )
    fig.suptitle(
        f"Trajectories: trained on {first.train_world}, tested on {first.world}; start green, goal red, "
        "path blue, x = collision"
    )
    return _save(fig, path)


def _draw_3d(ax, eps, start, goal, half: float, geometry) -> None:
    xy = np.array([-half, half])
    ax.plot_surface(*np.meshgrid(xy, xy), np.zeros((2, 2)), color="#3c8cdc", alpha=0.15, linewidth=0)
    top = 3.0
    for pos, outcome in eps:
        ax.plot(pos[:, 0], pos[:, 1], pos[:, 2], color=PATH, linewidth=0.9, alpha=0.8)
        if outcome == "collision" and len(pos):
            ax.scatter(*pos[-1], color="black", marker="x", s=20)
        if len(pos):
            top = max(top, float(np.nanmax(pos[:, 2])))
    ax.scatter(*start, color=START, s=40, depthshade=False)
    ax.scatter(*goal, color=GOAL, s=40, depthshade=False)
    floor = geometry.floor_z_m if geometry is not None else -1.3
    ax.set(xlim=(-half, half), ylim=(-half, half), zlim=(floor, top + 0.3))
    ax.set_xlabel("x (m)", fontsize=8)
    ax.set_ylabel("y (m)", fontsize=8)
    ax.set_zlabel("z (m)", fontsize=8)
    ax.tick_params(labelsize=7)


def _draw_top(ax, eps, start, goal, geometry, z_air: float, z_water: float, size_px: int) -> bool:
    """Map cut at ``z_air``, obstacles at ``z_water`` < 0 dashed, then the paths; True if any was dashed."""
    from cuprl import viz

    ext, dashed = viz.EXTENT_M, False
    if geometry is not None:
        ax.imshow(np.asarray(viz.top_view(geometry, size_px, z_air)), extent=(-ext, ext, -ext, ext))
        if z_water < 0:
            xs, ys, inside = _obstacle_mask(geometry, z_water, ext)
            dashed = bool(inside.any())
            if dashed:
                ax.contour(
                    xs,
                    ys,
                    inside.astype(float),
                    levels=[0.5],
                    colors="black",
                    linestyles="--",
                    linewidths=0.8,
                )
    for pos, outcome in eps:
        ax.plot(pos[:, 0], pos[:, 1], color=PATH, linewidth=0.9, alpha=0.8)
        if outcome == "collision" and len(pos):
            ax.plot(pos[-1, 0], pos[-1, 1], "x", color="black", markersize=5)
    ax.plot(*start[:2], "o", color=START, markersize=7, markeredgecolor="black")
    ax.plot(*goal[:2], "o", color=GOAL, markersize=7, markeredgecolor="black")
    ax.set(xlim=(-ext, ext), ylim=(-ext, ext), aspect="equal")
    ax.set_xlabel("x (m)", fontsize=8)
    ax.set_ylabel("y (m)", fontsize=8)
    ax.tick_params(labelsize=7)
    return dashed


# ---------------------------------------------------------------------- Figs. 7, 8, 10 and 11
def distance_figure(pooled: Sequence[Pooled], path: Path, arrive_radius_m: float | None = None) -> Path:
    """Final-distance bars for one (training world, test world, scenario); ``pooled`` its cells."""
    if arrive_radius_m is None:
        from cuprl.sim.task import TaskConfig

        arrive_radius_m = TaskConfig.arrive_radius_m
    cells = sorted(pooled, key=lambda p: algo_sort_key(p.algo))
    fig = _figure(max(5.0, 1.3 * len(cells) + 2), 4.2)
    ax = fig.subplots()
    x = np.arange(len(cells))
    med = np.array([p.distance_median_m for p in cells])
    err = np.array(
        [
            [m - p.distance_min_m for m, p in zip(med, cells)],
            [p.distance_max_m - m for m, p in zip(med, cells)],
        ]
    )
    ax.bar(
        x,
        med,
        width=0.6,
        color="#d62728",
        yerr=np.maximum(err, 0),
        capsize=6,
        ecolor="black",
        label="median (mean over seeds)",
    )
    label = "seed median"
    for k, p in enumerate(cells):
        if len(p.seeds) > 1:
            jitter = np.linspace(-0.12, 0.12, len(p.seeds))
            ax.plot(k + jitter, p.distance_medians_m, "o", color="black", markersize=4, label=label)
            label = None
    ax.axhline(
        arrive_radius_m,
        color="black",
        linestyle="--",
        linewidth=1,
        label=f"arrival radius {arrive_radius_m:g} m",
    )
    ax.set_xticks(
        x, [f"{algo_name(p.algo)}\n{len(p.seeds)} seed{'s' * (len(p.seeds) > 1)}" for p in cells], fontsize=8
    )
    ax.set_ylabel("final distance to goal (m)")
    ax.set_ylim(bottom=0)
    ax.grid(axis="y", alpha=0.3)
    fig.legend(fontsize=8, loc="outside lower center", ncols=3)
    p = cells[0]
    ax.set_title(
        f"Final distance, {p.scenario}: trained on {p.train_world}, tested on {p.world}\n"
        "bar = median, whiskers = min–max over all episodes",
        fontsize=10,
    )
    return _save(fig, path)
