"""Reading run directories for the report, and pooling their results across seeds.

Input contracts (what :func:`load_run` reads; every other file in a run directory is ignored):

A **run directory**, written by ``cuprl train --out RUN``:

- ``config.json``: the run's configuration tree (``cuprl.train.RunConfig``, ``"format": 2``) as a JSON
  object. Read: ``algo`` (``cuprl``, ``depth-cuprl``, ``curl-depth``, ``curl``, ``sac-cnn-prio``, ``sac``),
  ``env.world`` (the training world: a shipped name such as ``pool4`` / ``maze``, or a world file, named
  here by its stem), ``schedule.steps``, ``seed``, ``env.camera.width_px`` and ``resumes`` (each resume's
  step and whether the replay was restored or refilled). The flat format 1 of the first
  runs (``world``, ``steps``, ``image_size`` and ``agent`` at the top, no ``format``) is read too.
- ``metrics.csv``: header ``step,time_s,steps_per_s`` then metric columns (``train/episode_return``,
  ``train/episode_length``, ``train/episodes``, ``train/critic_loss``, ..., ``eval/return``,
  ``eval/success``, ``eval/arrivals``, ``eval/collision``, ``eval/length``); one row per log interval, an
  empty cell where a metric was not logged in that row. A header-only file is a run with no curve yet.
- ``eval/<world>_<scenario>/``, optional, one per ``cuprl evaluate`` of the run (a run without any still
  gives its training curves). The names of these directories are not parsed; ``summary.json`` says what
  they hold. Each has:

  - ``summary.json``: ``{"run": str, "algo": str, "train_world": str, "world": str, "scenario":
    "air-water" | "water-air", "episodes": int, "seed": int, "success_pct": float, "collision_pct": float,
    "timeout_pct": float, "success_ci95_pct": [lo, hi], "final_distance_m": {"median", "min", "max"},
    "steps_to_goal": {"median", "mean", "min", "max"} or null when no episode succeeded, "start": [x, y, z],
    "goal": [x, y, z], "max_steps": int, "time_s": float, "device": str}``. Percentages are 0-100,
    distances m, positions m.
  - ``episodes.csv``: ``episode,outcome,steps,final_distance_m,path_length_m,crossings,return``, outcome one
    of ``success`` / ``collision`` / ``timeout`` (read by :func:`load_episodes`, for the plotted episodes).
  - ``trajectories.npz``: ``positions`` (E, T+1, 3) float32 m, NaN-padded after each episode's end;
    ``lengths`` (E,) int64, valid positions per episode; ``starts`` (E, 3) m; ``goal`` (3,) m (read by
    :func:`load_trajectories`, only for the trajectory figures).

A missing or unreadable file raises :class:`RunDirError` naming the file and the command that writes it.

Pooling across seeds (:func:`pool_evals`): the runs of one algorithm trained on one world, evaluated on
one world and scenario, are that cell's seeds. Runs of one label whose settings differ in more than the
seed (e.g. two range sensors, two teachers) are kept apart: :func:`load_runs` then names each by the folder
that holds it (``sac [teacher_maze_rows]``). Rates are the mean over seeds with the sample standard
deviation (ddof = 1) as spread; one seed keeps its own 95 % confidence interval instead. Final distance
is the mean of the seeds' medians, with the smallest ``min`` and the largest ``max`` over all seeds.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from cuprl.errors import CuprlError
from cuprl.evaluate.outputs import EPISODES_FILE, SUMMARY_FILE, TRAJECTORIES_FILE
from cuprl.evaluate.protocol import OUTCOMES
from cuprl.sim.world import SCENARIOS
from cuprl.train.rundir import CONFIG_FILE, EVAL_DIR, METRICS_FILE

EPISODE_COLUMNS = ("episode", "outcome", "steps", "final_distance_m", "path_length_m", "crossings", "return")
_SUMMARY_NUMBERS = ("episodes", "success_pct", "collision_pct", "timeout_pct")
_WORLD_SUFFIXES = (".toml", ".yaml", ".yml")


class RunDirError(CuprlError, ValueError):
    """A run directory, or a file in it, is missing or unreadable (the message names the file and the fix)."""


@dataclass(frozen=True)
class EvalResult:
    """One ``cuprl evaluate`` of one run: its directory and its validated ``summary.json``."""

    path: Path
    summary: dict[str, Any]

    @property
    def world(self) -> str:
        return str(self.summary["world"])

    @property
    def scenario(self) -> str:
        return str(self.summary["scenario"])


@dataclass(frozen=True)
class Run:
    """One run directory: its config, its metrics columns and its evaluations.

    Attributes:
        metrics: column name -> (R,) float64 over the R rows of ``metrics.csv``, NaN where a cell is empty.
        settings: the run's configuration without its seed, device and resumes, as canonical JSON: runs
            of one experiment share it.
        group: the name of the run's folder where runs of one label differ in their settings
            (:func:`load_runs`), else empty.
    """

    path: Path
    config: dict[str, Any]
    metrics: dict[str, np.ndarray]
    evals: tuple[EvalResult, ...]
    settings: str = ""
    group: str = ""

    @property
    def algo(self) -> str:
        """The algorithm, with :data:`DISTILLED` appended for a run distilled from a teacher,
        :data:`LAYOUTS` for one trained on random layouts (issue 15) and `` [group]`` for a :attr:`group`,
        so the report keeps such runs apart from the plain algorithm's."""
        return self.label + (f" [{self.group}]" if self.group else "")

    @property
    def label(self) -> str:
        """:attr:`algo` without the group."""
        algo = str(self.config["algo"])
        algo += DISTILLED if self.config.get("teacher") else ""
        return algo + (LAYOUTS if self.config.get("layouts") else "")

    @property
    def train_world(self) -> str:
        return world_label(str(self.config["world"]))

    @property
    def seed(self) -> int:
        return int(self.config.get("seed", 0))

    @property
    def steps(self) -> int:
        return int(self.config.get("steps", 0))

    @property
    def policy_input(self) -> str | None:
        agent = self.config.get("agent")
        return agent.get("policy_input") if isinstance(agent, dict) else None

    def curve(self, metric: str, x: str = "step") -> tuple[np.ndarray, np.ndarray]:
        """(x, values) of the rows where ``metric`` was logged, ``x`` a column (``step`` or ``time_s``);
        two empty arrays if it never was."""
        if metric not in self.metrics or x not in self.metrics:
            return np.zeros(0), np.zeros(0)
        values = self.metrics[metric]
        keep = np.isfinite(values) & np.isfinite(self.metrics[x])
        return self.metrics[x][keep], values[keep]


DISTILLED = " (distilled)"
"""Appended to the algorithm of a run trained with ``--teacher`` (:attr:`Run.algo`)."""


LAYOUTS = " (layouts)"
"""Appended to the algorithm of a run trained on random layouts, ``env.layouts`` (:attr:`Run.algo`)."""


_GROUP = re.compile(r" \[([^\]]*)\]$")  # " [group]" at the end of a label


def base_algo(algo: str) -> str:
    """The registered algorithm of a report label (:attr:`Run.algo`)."""
    return _GROUP.sub("", algo).removesuffix(LAYOUTS).removesuffix(DISTILLED)


def group_of(algo: str) -> str:
    """The group of a report label (:attr:`Run.group`), or ``""``."""
    found = _GROUP.search(algo)
    return found.group(1) if found else ""


def world_label(world: str) -> str:
    """A world as the report names it: a shipped name as is, a world file by its stem."""
    path = Path(world)
    return path.stem if path.suffix.lower() in _WORLD_SUFFIXES else world


# ---------------------------------------------------------------------- loading
def load_runs(run_dirs: Iterable[str | Path]) -> list[Run]:
    """:func:`load_run` of each directory, in the given order, each once; RunDirError if none is given."""
    seen: set[Path] = set()
    runs = []
    for d in map(Path, run_dirs):
        if d.resolve() not in seen:  # a run passed twice is still one seed
            seen.add(d.resolve())
            runs.append(load_run(d))
    if not runs:
        raise RunDirError("no run directory given; pass one or more directories written by `cuprl train`")
    variants: dict[tuple[str, str], set[str]] = {}
    for run in runs:
        variants.setdefault((run.train_world, run.label), set()).add(run.settings)
    return [
        dataclasses.replace(run, group=run.path.resolve().parent.name)
        if len(variants[(run.train_world, run.label)]) > 1
        else run
        for run in runs
    ]


def load_run(run_dir: str | Path) -> Run:
    """Read and check one run directory (see the module docstring for its files).

    Raises:
        RunDirError: the directory, ``config.json`` or ``metrics.csv`` is missing or unreadable, or an
            evaluation directory has a missing or malformed ``summary.json``.
    """
    path = Path(run_dir)
    if not path.is_dir():
        raise RunDirError(f"run directory {path} does not exist; pass a directory written by `cuprl train`")
    config = _read_json(
        path / CONFIG_FILE, f"is {path} a run directory? `cuprl train --out {path}` writes it"
    )
    settings = ""
    if isinstance(config, dict):
        same = {k: v for k, v in config.items() if k not in ("seed", "device", "resumes")}
        settings = json.dumps(same, sort_keys=True, default=str)
    if isinstance(config, dict) and config.get("format") == 2:
        config = _flat_view(config)
    if not isinstance(config, dict) or not isinstance(config.get("algo"), str):
        raise RunDirError(
            f"{path / CONFIG_FILE}: not a training config (no 'algo'); was it written by `cuprl train`?"
        )
    if not isinstance(config.get("world"), str):
        raise RunDirError(f"{path / CONFIG_FILE}: no training 'world'; was it written by `cuprl train`?")
    metrics = _read_metrics(path / METRICS_FILE)
    evals = tuple(load_eval(d, path) for d in sorted((path / EVAL_DIR).glob("*")) if d.is_dir())
    for ev in evals:
        if ev.summary["algo"] != config["algo"]:
            raise RunDirError(
                f"{ev.path / SUMMARY_FILE}: algo {ev.summary['algo']!r} but the run's config.json says "
                f"{config['algo']!r}; the evaluation belongs to another run: re-run "
                f"`cuprl evaluate --run {path}`"
            )
    return Run(path, config, metrics, evals, settings)


def _flat_view(tree: dict[str, Any]) -> dict[str, Any]:
    """The keys the report reads (format 1's flat names) from a format-2 configuration tree."""

    def get(*path: str) -> Any:
        node: Any = tree
        for name in path:
            node = node.get(name) if isinstance(node, dict) else None
        return node

    return {
        "algo": tree.get("algo"),
        "world": get("env", "world"),
        "steps": get("schedule", "steps") or 0,
        "seed": tree.get("seed", 0),
        "image_size": get("env", "camera", "width_px"),
        "agent": tree.get("agent"),
        "resumes": tree.get("resumes", []),
        "teacher": get("teacher", "run"),
        "layouts": bool(get("env", "layouts", "enabled")),
    }


def load_eval(eval_dir: Path, run_dir: Path) -> EvalResult:
    """Read and check ``eval_dir/summary.json`` (keys and types of the module docstring's contract)."""
    fix = f"re-run `cuprl evaluate --run {run_dir}` for this world and scenario"
    file = eval_dir / SUMMARY_FILE
    summary = _read_json(file, fix)
    if not isinstance(summary, dict):
        raise RunDirError(f"{file}: expected a JSON object; {fix}")
    missing = [
        k for k in ("algo", "world", "scenario", *_SUMMARY_NUMBERS, "final_distance_m") if k not in summary
    ]
    if missing:
        raise RunDirError(f"{file}: missing {', '.join(missing)}; {fix}")
    if summary["scenario"] not in SCENARIOS:
        raise RunDirError(
            f"{file}: scenario {summary['scenario']!r} is not one of {', '.join(SCENARIOS)}; {fix}"
        )
    for key in _SUMMARY_NUMBERS:
        _check_number(summary[key], file, key, fix)
    dist = summary["final_distance_m"]
    if not isinstance(dist, dict) or any(k not in dist for k in ("median", "min", "max")):
        raise RunDirError(f"{file}: final_distance_m must hold median, min and max; {fix}")
    for key in ("median", "min", "max"):
        _check_number(dist[key], file, f"final_distance_m.{key}", fix)
    steps = summary.get("steps_to_goal")
    if steps is not None and (not isinstance(steps, dict) or "median" not in steps):
        raise RunDirError(f"{file}: steps_to_goal must be null or hold a median; {fix}")
    return EvalResult(eval_dir, summary)


def load_episodes(ev: EvalResult) -> list[dict[str, str]]:
    """The rows of ``episodes.csv`` (strings as written); RunDirError if missing or its header is wrong."""
    file = ev.path / EPISODES_FILE
    fix = f"re-run `cuprl evaluate --run {ev.path.parent.parent}`"
    try:
        with file.open(newline="") as f:
            reader = csv.DictReader(f)
            missing = [c for c in EPISODE_COLUMNS if c not in (reader.fieldnames or ())]
            rows = list(reader)
    except OSError as exc:
        raise RunDirError(f"cannot read {file}: {exc.strerror or exc}; {fix}") from exc
    if missing:
        raise RunDirError(f"{file}: missing column(s) {', '.join(missing)}; {fix}")
    bad = sorted({r["outcome"] for r in rows} - set(OUTCOMES))
    if bad:
        raise RunDirError(
            f"{file}: unknown outcome(s) {', '.join(bad)} (valid: {', '.join(OUTCOMES)}); {fix}"
        )
    return rows


def load_trajectories(ev: EvalResult) -> dict[str, np.ndarray]:
    """``trajectories.npz`` as arrays (``positions`` (E, T+1, 3), ``lengths`` (E,), ``starts``, ``goal``)."""
    file = ev.path / TRAJECTORIES_FILE
    fix = f"re-run `cuprl evaluate --run {ev.path.parent.parent}`"
    try:
        with np.load(file) as data:
            arrays = {k: data[k] for k in ("positions", "lengths", "starts", "goal")}
    except KeyError as exc:
        raise RunDirError(f"{file}: no array {exc}; {fix}") from exc
    except (OSError, ValueError, EOFError) as exc:
        raise RunDirError(f"cannot read {file}: {exc}; {fix}") from exc
    pos, lengths = arrays["positions"], arrays["lengths"]
    if pos.ndim != 3 or pos.shape[2] != 3 or lengths.shape != (pos.shape[0],):
        raise RunDirError(
            f"{file}: positions {pos.shape} and lengths {lengths.shape} must be (E, T+1, 3) and (E,); {fix}"
        )
    return arrays


def _read_json(file: Path, fix: str) -> Any:
    try:
        return json.loads(file.read_text())
    except FileNotFoundError:
        raise RunDirError(f"{file} does not exist; {fix}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise RunDirError(f"cannot read {file}: {exc}; {fix}") from exc
    except json.JSONDecodeError as exc:
        raise RunDirError(f"{file} is not valid JSON ({exc}); {fix}") from exc


def _check_number(value: Any, file: Path, key: str, fix: str) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise RunDirError(f"{file}: {key}={value!r} must be a finite number; {fix}")


def _read_metrics(file: Path) -> dict[str, np.ndarray]:
    fix = f"is {file.parent} a run directory? `cuprl train` writes {METRICS_FILE}"
    try:
        with file.open(newline="") as f:
            reader = csv.reader(f)
            header = next(reader, None)
            rows = list(reader)
    except OSError as exc:
        raise RunDirError(f"cannot read {file}: {exc.strerror or exc}; {fix}") from exc
    if not header or header[0] != "step":
        raise RunDirError(f"{file}: the header must start with 'step' (got {header!r}); {fix}")
    table = np.full((len(rows), len(header)), np.nan)
    for i, row in enumerate(rows):
        for j, cell in enumerate(row[: len(header)]):
            if cell.strip():
                try:
                    table[i, j] = float(cell)
                except ValueError:
                    raise RunDirError(
                        f"{file}: row {i + 2}, column {header[j]!r}: {cell!r} is not a number; {fix}"
                    ) from None
    return {name: table[:, j] for j, name in enumerate(header)}


# ---------------------------------------------------------------------- grouping and pooling
@dataclass(frozen=True)
class Pooled:
    """One (algorithm, training world, test world, scenario) cell pooled over its seeds' evaluations.

    Attributes:
        evals: the seeds' evaluations, sorted by seed.
        success_pct, collision_pct, timeout_pct: (mean, std) over seeds, %; std is None for one seed.
        success_ci95_pct: the single seed's 95 % interval (None with several seeds or when absent).
        distance_median_m: mean over seeds of the median final distance, m; ``distance_medians_m`` each
            seed's; ``distance_min_m`` / ``distance_max_m`` the extremes over all seeds' episodes.
        steps_to_goal: mean over the seeds with a success of their median steps to goal (None if none).
    """

    algo: str
    train_world: str
    world: str
    scenario: str
    evals: tuple[EvalResult, ...]
    seeds: tuple[int, ...]
    episodes: int
    success_pct: tuple[float, float | None]
    collision_pct: tuple[float, float | None]
    timeout_pct: tuple[float, float | None]
    success_ci95_pct: tuple[float, float] | None
    distance_median_m: float
    distance_medians_m: tuple[float, ...]
    distance_min_m: float
    distance_max_m: float
    steps_to_goal: float | None


def group_runs(runs: Sequence[Run]) -> dict[tuple[str, str], list[Run]]:
    """(training world, algo) -> its runs sorted by seed; keys in first-seen order."""
    groups: dict[tuple[str, str], list[Run]] = {}
    for run in runs:
        groups.setdefault((run.train_world, run.algo), []).append(run)
    return {k: sorted(v, key=lambda r: r.seed) for k, v in groups.items()}


def pool_evals(runs: Sequence[Run]) -> list[Pooled]:
    """Every (algo, training world, test world, scenario) cell of ``runs``' evaluations, pooled over seeds.

    A run evaluated twice on the same world and scenario counts once per evaluation directory.
    """
    cells: dict[tuple[str, str, str, str], list[tuple[int, EvalResult]]] = {}
    for run in runs:
        for ev in run.evals:
            key = (run.algo, run.train_world, world_label(ev.world), ev.scenario)
            cells.setdefault(key, []).append((run.seed, ev))
    return [_pool(key, sorted(members, key=lambda m: m[0])) for key, members in cells.items()]


def _pool(key: tuple[str, str, str, str], members: list[tuple[int, EvalResult]]) -> Pooled:
    summaries = [ev.summary for _, ev in members]
    ci = summaries[0].get("success_ci95_pct") if len(summaries) == 1 else None
    steps = [s["steps_to_goal"]["median"] for s in summaries if s.get("steps_to_goal")]
    medians = tuple(float(s["final_distance_m"]["median"]) for s in summaries)
    return Pooled(
        *key,
        evals=tuple(ev for _, ev in members),
        seeds=tuple(seed for seed, _ in members),
        episodes=int(sum(s["episodes"] for s in summaries)),
        success_pct=mean_std([s["success_pct"] for s in summaries]),
        collision_pct=mean_std([s["collision_pct"] for s in summaries]),
        timeout_pct=mean_std([s["timeout_pct"] for s in summaries]),
        success_ci95_pct=(float(ci[0]), float(ci[1]))
        if isinstance(ci, (list, tuple)) and len(ci) == 2
        else None,
        distance_median_m=float(np.mean(medians)),
        distance_medians_m=medians,
        distance_min_m=min(float(s["final_distance_m"]["min"]) for s in summaries),
        distance_max_m=max(float(s["final_distance_m"]["max"]) for s in summaries),
        steps_to_goal=float(np.mean(steps)) if steps else None,
    )


def mean_std(values: Sequence[float]) -> tuple[float, float | None]:
    """(mean, sample standard deviation with ddof = 1); the deviation is None for a single value."""
    arr = np.asarray(values, dtype=np.float64)
    return float(arr.mean()), (float(arr.std(ddof=1)) if len(arr) > 1 else None)
