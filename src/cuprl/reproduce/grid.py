"""The grid's spec, its ``grid.json``, and each job's state, read from the job's files alone.

States (:func:`job_state`): no checkpoint → ``new``, train from scratch (a config.json or metrics.csv
without a checkpoint, left by a run killed before its first checkpoint, is discarded); checkpoint step <
steps → ``partial``, resume; trained → ``trained``, evaluate each scenario whose summary.json is missing or
stale (other episodes, checkpoint step or timeout); both summaries current → ``done``, skip. A checkpoint
that cannot be read, or whose config is not the grid's, is ``broken``: the job fails and names it.
Checkpoints and summaries are written atomically, so a grid killed at any moment and run again redoes
nothing finished.
"""

from __future__ import annotations

import dataclasses
import json
import pickle
from dataclasses import dataclass
from pathlib import Path

from cuprl.agents.config import PAPER_ALGORITHMS
from cuprl.errors import CheckpointError, ConfigError
from cuprl.evaluate.outputs import SUMMARY_FILE
from cuprl.evaluate.protocol import DEFAULT_EPISODES
from cuprl.files import write_atomic
from cuprl.sim.world import SCENARIOS
from cuprl.train.rundir import EVAL_DIR

TABLES = {1: ("pool4", "pool4-test", 800_000), 2: ("maze", "maze-test", 1_000_000)}
"""Paper table → (training world, test world, training steps *(paper: ~800 000 pool4, ~1 000 000 maze)*)."""
TABLE_ALGOS = PAPER_ALGORITHMS
"""The algorithms of the paper's Tables 1-2, in their row order (``sac``, the state baseline, only with
--algos)."""
GRID_FILE, RUNS_DIR, REPORT_DIR, LOG_FILE, LOCK_FILE = "grid.json", "runs", "report", "log.txt", ".lock"
GRID_LOCK_FILE = ".grid.lock"
GRID_FORMAT = 1
GRID_KEYS = ("algo", "env.world", "schedule.steps", "seed", "device")
"""RunConfig leaves the grid sets itself; a --set of one would silently contradict it."""
STATUSES = ("done", "trained", "partial", "new", "broken")


@dataclass(frozen=True)
class GridSpec:
    """What a grid trains and evaluates; ``grid.json`` records it.

    Attributes:
        table: 1 (train ``pool4``, test ``pool4-test``) or 2 (``maze`` → ``maze-test``) *(paper)*.
        seeds: K; every algorithm is trained with seeds 0 .. K-1.
        steps: training env steps per run.
        algos: algorithms of ``cuprl.agents.ALGORITHMS`` (default: the tables' five).
        preset: ``paper`` or ``tiny`` (``cuprl.train.PRESETS``).
        sets: ``KEY=VALUE`` RunConfig overrides, as ``cuprl train --set`` (one per key, sorted).
        episodes: test episodes per run and scenario *(paper: 1000)*.
        eval_max_steps: test episode timeout in steps (None: the run's ``max_episode_steps``).
        device: ``auto``, ``cpu`` or ``cuda``, for training and evaluation.
    """

    table: int
    seeds: int
    steps: int
    algos: tuple[str, ...] = TABLE_ALGOS
    preset: str = "paper"
    sets: tuple[str, ...] = ()
    episodes: int = DEFAULT_EPISODES
    eval_max_steps: int | None = None
    device: str = "auto"

    def __post_init__(self) -> None:
        if self.table not in TABLES:
            raise ConfigError(f"--table {self.table!r}: choose {' or '.join(map(str, TABLES))}")
        counts = ["seeds", "steps", "episodes"] + ["eval_max_steps"] * (self.eval_max_steps is not None)
        for name in counts:
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ConfigError(f"GridSpec.{name}={value!r} must be an integer >= 1")
        if not self.algos or len(set(self.algos)) != len(self.algos):
            raise ConfigError(f"--algos {','.join(self.algos)!r}: name each algorithm once, at least one")
        for item in self.sets:
            if item.partition("=")[0] in GRID_KEYS:
                raise ConfigError(
                    f"--set {item}: the grid sets {', '.join(GRID_KEYS)} itself; use --algos, --table, "
                    "--steps, --seeds or --device"
                )
        for job in self.jobs():  # unknown algorithm, preset, --set key or value: fail before any job
            self.config(job)

    @property
    def train_world(self) -> str:
        return TABLES[self.table][0]

    @property
    def test_world(self) -> str:
        return TABLES[self.table][1]

    def jobs(self) -> list[Job]:
        """One job per (seed, algorithm), seed-major: every algorithm's first seed comes first."""
        return [Job(f"{a}_seed{s}", a, s) for s in range(self.seeds) for a in self.algos]

    def job(self, name: str) -> Job:
        for job in self.jobs():
            if job.name == name:
                return job
        raise ConfigError(f"no job {name!r} in this grid; its jobs: {', '.join(j.name for j in self.jobs())}")

    def config(self, job: Job):
        """The job's :class:`~cuprl.train.RunConfig`."""
        from cuprl.train import make_config

        return make_config(
            self.preset,
            list(self.sets),
            algo=job.algo,
            world=self.train_world,
            steps=self.steps,
            seed=job.seed,
            device=self.device,
        )

    def to_dict(self) -> dict:
        """The ``grid.json`` form (the worlds added for the reader; they follow from ``table``)."""
        fields = {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(self).items()}
        return {
            "format": GRID_FORMAT,
            **fields,
            "train_world": self.train_world,
            "test_world": self.test_world,
        }

    @classmethod
    def from_dict(cls, data: dict, where: str) -> GridSpec:
        fields = {f.name for f in dataclasses.fields(cls)}
        if data.get("format") != GRID_FORMAT or not fields <= set(data):
            raise ConfigError(f"{where} is not a grid.json of this version (format {GRID_FORMAT})")
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in data.items() if k in fields})


@dataclass(frozen=True)
class Job:
    """One run of the grid: ``name`` is its directory under ``DIR/runs/``."""

    name: str
    algo: str
    seed: int


@dataclass(frozen=True)
class JobState:
    """Where a job stands on disk: ``new``, ``partial`` (resume), ``trained`` (evaluate), ``done`` or
    ``broken`` (an unreadable or foreign checkpoint: ``detail`` says what); ``todo``: scenarios to test."""

    status: str
    step: int = 0
    todo: tuple[str, ...] = ()
    detail: str = ""


def normalize_sets(items: list[str]) -> tuple[str, ...]:
    """``--set`` items as one ``key=value`` per key (the last given wins, as in ``cuprl train``), sorted."""
    pairs = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"--set {item!r}: expected key=value (e.g. agent.hidden_dim=64)")
        pairs[key.strip()] = value.strip()
    return tuple(f"{k}={pairs[k]}" for k in sorted(pairs))


def job_state(spec: GridSpec, job: Job, run: Path) -> JobState:
    """The job's state, from the files in its run directory ``run`` (module docstring)."""
    from cuprl.train import read_checkpoint
    from cuprl.train.config import differences
    from cuprl.train.rundir import CHECKPOINT_FILE

    cfg = spec.config(job)
    max_steps = spec.eval_max_steps or cfg.max_episode_steps
    todo = tuple(s for s in SCENARIOS if not _evaluated(spec, run, s, max_steps))
    if not todo:
        return JobState("done", spec.steps)
    if not (run / CHECKPOINT_FILE).is_file():
        return JobState("new", 0, todo)
    try:
        saved, state = read_checkpoint(run)
    except pickle.UnpicklingError as exc:  # a corrupt file: read_checkpoint lets this one through
        return JobState("broken", 0, todo, f"cannot read the checkpoint {run / CHECKPOINT_FILE}: {exc}")
    except CheckpointError as exc:
        return JobState("broken", 0, todo, str(exc))
    diff = differences(cfg, saved)
    step = int(state["step"])
    if diff or step > spec.steps:
        what = f"its config differs from the grid's in {diff}" if diff else f"it is at step {step:,}"
        return JobState("broken", step, todo, f"{run / CHECKPOINT_FILE}: {what} (grid: {spec.steps:,} steps)")
    return JobState("partial" if step < spec.steps else "trained", step, todo)


def _evaluated(spec: GridSpec, run: Path, scenario: str, max_steps: int) -> bool:
    """A complete, current evaluation: summary.json of this grid's episodes, checkpoint and timeout."""
    path = run / EVAL_DIR / f"{spec.test_world}_{scenario}" / SUMMARY_FILE
    try:
        summary = json.loads(path.read_text())
    except (OSError, ValueError):
        return False
    want = {"world": spec.test_world, "scenario": scenario, "episodes": spec.episodes}
    want.update(checkpoint_step=spec.steps, max_steps=max_steps)
    return all(summary.get(k) == v for k, v in want.items())


def describe(state: JobState) -> str:
    """One line on what the job still needs."""
    if state.status == "new":
        return "new: train from scratch, then test"
    if state.status == "partial":
        return f"resume training from step {state.step:,}, then test"
    if state.status == "trained":
        return f"trained; test {', '.join(state.todo)}"
    return "done" if state.status == "done" else f"broken: {state.detail}"


# ---------------------------------------------------------------------- the grid file
def prepare(spec: GridSpec, out: Path) -> None:
    """Write ``out/grid.json``, or check that the one there records the same spec.

    Raises:
        ConfigError: naming every differing key, or ``out`` holds runs but no grid.json.
    """
    path, mine = out / GRID_FILE, spec.to_dict()
    if not path.is_file():
        if (out / RUNS_DIR).exists():
            raise ConfigError(f"{out} holds {RUNS_DIR}/ but no {GRID_FILE}; choose a new --out directory")
        out.mkdir(parents=True, exist_ok=True)
        write_atomic(path, json.dumps(mine, indent=2) + "\n")
        return
    theirs = _read_grid(path)
    diff = [k for k in mine if mine[k] != theirs.get(k)]
    if diff:
        pairs = "; ".join(f"{k}: {theirs.get(k)!r} there, {mine[k]!r} now" for k in diff)
        raise ConfigError(
            f"{path} records another grid ({pairs}); rerun with that grid's options (only --jobs, --ray and "
            "--threads may change; `cuprl reproduce --out DIR` alone resumes it), or choose a new --out"
        )


def load_spec(out: Path) -> GridSpec:
    """The spec of the grid in ``out`` (from its grid.json)."""
    path = out / GRID_FILE
    if not path.is_file():
        raise ConfigError(f"no {GRID_FILE} in {out}: is it a `cuprl reproduce` directory?")
    return GridSpec.from_dict(_read_grid(path), str(path))


def _read_grid(path: Path) -> dict:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise ConfigError(f"cannot read {path}: {exc}; repair it or choose a new --out") from exc
