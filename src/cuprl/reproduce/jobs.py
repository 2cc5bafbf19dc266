"""Running the grid: :func:`execute_job` brings one job to done, :func:`run_grid` runs every unfinished job.

Locally every job is one subprocess, ``cuprl reproduce --job RUN`` (training, then both evaluations, in
one process; its output appended to ``RUN/log.txt``), at most ``jobs`` at once, each with ``threads`` torch
and OpenMP threads. With Ray the same :func:`execute_job` runs as one Ray task per job (``num_cpus`` =
threads, one GPU with ``--device cuda``); on a cluster every node needs cuprl installed and the grid
directory on a filesystem they share. A job holds an ``flock`` on ``RUN/.lock`` while it works and the
grid one on ``DIR/.grid.lock``, so two grids never write one run. A failing job is reported (its name,
exit status, last error line and log) and the others go on; the grid then exits 1.
"""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
import time
import traceback
from pathlib import Path

from cuprl.errors import CheckpointError, ConfigError, CuprlError
from cuprl.reproduce.grid import (
    GRID_LOCK_FILE,
    LOCK_FILE,
    LOG_FILE,
    REPORT_DIR,
    RUNS_DIR,
    STATUSES,
    GridSpec,
    Job,
    describe,
    job_state,
    load_spec,
    prepare,
)

POLL_S = 0.2
"""Seconds between checks of the running local jobs."""


def execute_job(run_dir: str, threads: int = 0, redirect: bool = False) -> int:
    """Bring one job to ``done``: train or resume, then evaluate. The local subprocess and the Ray task.

    Args:
        run_dir: ``DIR/runs/<name>``; the spec is read from ``DIR/grid.json``.
        threads: torch CPU threads (0: unchanged).
        redirect: append stdout and stderr to ``run_dir/log.txt`` (the Ray task; a local job's output is
            redirected by the grid).

    Returns:
        0 when done; 2 after a cuprl error, 1 after any other (its traceback is in the log).
    """
    run = Path(run_dir)
    with contextlib.ExitStack() as stack:
        if redirect:
            log = stack.enter_context(open(run / LOG_FILE, "a", buffering=1))
            stack.enter_context(contextlib.redirect_stdout(log))
            stack.enter_context(contextlib.redirect_stderr(log))
        try:
            _lock(run / LOCK_FILE, stack, f"{run} is being worked on by another process")
            _work(run, threads)
        except CuprlError as exc:
            print(f"error: {exc}", file=sys.stderr, flush=True)
            return 2
        except Exception:  # noqa: BLE001  (a job's failure is reported by the grid, never raised into it)
            traceback.print_exc()
            return 1
    return 0


def _work(run: Path, threads: int) -> None:
    from cuprl.threads import torch_threads

    with torch_threads(threads):
        _train_and_evaluate(run)


def _train_and_evaluate(run: Path) -> None:
    import shutil

    from cuprl.evaluate import evaluate_run
    from cuprl.train import train

    spec = load_spec(run.parent.parent)
    job = spec.job(run.name)
    state = job_state(spec, job, run)
    print(f"{time.strftime('%Y-%m-%d %H:%M:%S')} {job.name}: {describe(state)}", flush=True)
    if state.status == "broken":
        raise CheckpointError(f"{state.detail}; delete {run} to train this job again")
    cfg = spec.config(job)
    if state.status == "new":
        for name in ("config.json", "metrics.csv", "tb"):  # a run killed before its first checkpoint
            path = run / name
            if path.is_dir():
                shutil.rmtree(path)
            elif path.exists():
                path.unlink()
        train(cfg, run, progress=False, logger=_print_evals)
    elif state.status == "partial":
        train(cfg, run, resume=True, progress=False, logger=_print_evals)
    for scenario in state.todo:
        evaluate_run(
            run,
            world=spec.test_world,
            scenario=scenario,
            episodes=spec.episodes,
            device=spec.device,
            max_steps=spec.eval_max_steps,
            log=lambda text: print(text, flush=True),
        )
    print(f"{time.strftime('%Y-%m-%d %H:%M:%S')} {job.name}: done", flush=True)


def _print_evals(step: int, metrics: dict) -> None:
    """The training logger: one line per periodic evaluation (the full rows are in metrics.csv)."""
    evals = {k: v for k, v in metrics.items() if k.startswith("eval/")}
    if evals:
        text = ", ".join(f"{k} {v:.3g}" for k, v in evals.items())
        print(f"step {step:,}: {text}, {metrics.get('steps_per_s', float('nan')):.1f} steps/s", flush=True)


def _lock(path: Path, stack: contextlib.ExitStack, busy: str) -> None:
    """Hold an exclusive ``flock`` on ``path`` until ``stack`` closes (released when the process dies)."""
    import fcntl

    handle = stack.enter_context(open(path, "w"))
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        raise ConfigError(
            f"{busy} (another `cuprl reproduce` on the same DIR, or a job one left running); wait for it "
            "to end or stop it, then run again"
        ) from None


# ---------------------------------------------------------------------- the grid
def run_grid(
    spec: GridSpec,
    out: str | os.PathLike,
    jobs: int | None = None,
    threads: int = 0,
    ray_address: str | None = None,
) -> int:
    """Run every unfinished job of ``spec`` in ``out``, then write the report; returns the exit status.

    Args:
        jobs: jobs at once (default: 1 locally; with Ray, as many as its resources admit).
        threads: torch threads per job (0: the cores divided by ``jobs`` locally, 1 with Ray).
        ray_address: None runs locally; ``local`` starts a Ray instance on this machine; ``auto`` or
            ``ray://HOST:PORT`` joins a cluster.

    Returns:
        0 when every job is done, 1 when any failed (each is named, with its exit status and log).
    """
    if jobs is not None and jobs < 1:
        raise ConfigError(f"--jobs {jobs} must be >= 1")
    out = Path(out).resolve()
    prepare(spec, out)
    with contextlib.ExitStack() as stack:
        _lock(out / GRID_LOCK_FILE, stack, f"another `cuprl reproduce` is running on {out}")
        all_jobs = spec.jobs()
        states = {job.name: job_state(spec, job, out / RUNS_DIR / job.name) for job in all_jobs}
        todo = [job for job in all_jobs if states[job.name].status != "done"]
        counts = {s: sum(st.status == s for st in states.values()) for s in STATUSES}
        print(
            f"grid: Table {spec.table} (train {spec.train_world}, test {spec.test_world} in both scenarios): "
            f"{len(spec.algos)} algorithm(s) x {spec.seeds} seed(s), {spec.steps:,} steps, {spec.episodes} "
            f"episodes per scenario -> {out}",
            flush=True,
        )
        print("  " + ", ".join(f"{n} {s}" for s, n in counts.items() if n), flush=True)
        for job in todo:
            print(f"  {job.name}: {describe(states[job.name])}", flush=True)
        tracker = _Tracker(spec, out, len(todo))
        try:
            with _sigterm_as_interrupt():
                if todo and ray_address is None:
                    jobs = jobs or 1
                    threads = threads or max(1, len(os.sched_getaffinity(0)) // jobs)
                    _run_local(todo, out, jobs, threads, tracker)
                elif todo:
                    _run_ray(todo, out, jobs, threads or 1, ray_address, spec.device, tracker)
        except KeyboardInterrupt:
            print(
                "interrupted: the running jobs were stopped; run the same command again to resume", flush=True
            )
            return 130
        finished = [out / RUNS_DIR / j.name for j in all_jobs if _done(spec, j, out)]
        if finished:
            from cuprl.report import build_report

            report = build_report(finished, out / REPORT_DIR)
            print(f"report ({len(finished)} of {len(all_jobs)} runs): {report}", flush=True)
    for line in tracker.failures:
        print(f"FAILED {line}", file=sys.stderr, flush=True)
    if tracker.failures:
        n = len(tracker.failures)
        print(f"{n} job(s) failed; fix and run the same command again to resume", file=sys.stderr, flush=True)
    return 1 if tracker.failures else 0


def _done(spec: GridSpec, job: Job, out: Path) -> bool:
    return job_state(spec, job, out / RUNS_DIR / job.name).status == "done"


@contextlib.contextmanager
def _sigterm_as_interrupt():
    """Within the block, SIGTERM (``kill PID``) stops the grid like Ctrl-C: its jobs are stopped too."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def interrupt(signum, frame):
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


class _Tracker:
    """Prints a progress line per finished job and collects the failures."""

    def __init__(self, spec: GridSpec, out: Path, total: int):
        self.spec, self.out, self.total, self.ended = spec, out, total, 0
        self.failures: list[str] = []

    def finish(
        self, job: Job, rc: int | None, seconds: float, running: int, waiting: int, why: str = ""
    ) -> None:
        run = self.out / RUNS_DIR / job.name
        self.ended += 1
        if rc == 0 and not _done(self.spec, job, self.out):
            why = why or "it exited 0 but its files are incomplete"
        if rc != 0 or why:
            status = f"exit {rc}" if rc is not None else "no exit status"
            why = why or _last_error(run / LOG_FILE)
            self.failures.append(f"{job.name} ({status}): {why}; log {run / LOG_FILE}")
            result = f"FAILED ({status})"
        else:
            result = "done"
        print(
            f"[{self.ended}/{self.total}] {job.name} {result} in {seconds:.1f} s; {running} running, "
            f"{waiting} waiting, {len(self.failures)} failed",
            flush=True,
        )


def _last_error(log: Path) -> str:
    try:
        lines = [line.strip() for line in log.read_text(errors="replace").splitlines() if line.strip()]
    except OSError:
        return "no log"
    errors = [line for line in lines if line.startswith("error:") or "Error" in line.split(":")[0]]
    return (errors or lines or ["empty log"])[-1]


def job_command(run: Path, threads: int) -> list[str]:
    """The local job's subprocess: this interpreter's ``cuprl reproduce --job RUN``."""
    return [sys.executable, "-m", "cuprl.cli", "reproduce", "--job", str(run), "--threads", str(threads)]


def _run_local(todo: list[Job], out: Path, jobs: int, threads: int, tracker: _Tracker) -> None:
    env = {**os.environ, "OMP_NUM_THREADS": str(threads), "MKL_NUM_THREADS": str(threads)}
    pending, running = list(todo), {}
    try:
        while pending or running:
            while pending and len(running) < jobs:
                job = pending.pop(0)
                run = out / RUNS_DIR / job.name
                run.mkdir(parents=True, exist_ok=True)
                log = open(run / LOG_FILE, "a")
                proc = subprocess.Popen(
                    job_command(run, threads), stdout=log, stderr=subprocess.STDOUT, env=env
                )
                running[job.name] = (job, proc, log, time.monotonic())
            time.sleep(POLL_S)
            for name, (job, proc, log, t0) in list(running.items()):
                if proc.poll() is not None:
                    log.close()
                    del running[name]
                    tracker.finish(job, proc.returncode, time.monotonic() - t0, len(running), len(pending))
    finally:  # interrupted: stop our jobs; their checkpoints are atomic, a rerun resumes them
        for _, proc, _, _ in running.values():
            proc.terminate()
        for _, proc, log, _ in running.values():
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
            log.close()


def _run_ray(
    todo: list[Job], out: Path, jobs: int | None, threads: int, address: str, device: str, tracker: _Tracker
) -> None:
    try:
        import ray
    except ImportError:
        raise ConfigError("--ray needs Ray: pip install 'cuprl[ray]'") from None
    started = not ray.is_initialized()
    if started:
        try:
            if address == "local":
                ray.init(num_cpus=len(os.sched_getaffinity(0)), include_dashboard=False)
            else:
                ray.init(address=address)
        except (ConnectionError, RuntimeError, ValueError) as exc:
            raise ConfigError(
                f"--ray {address}: cannot start or join Ray ({exc}); give a cluster's address (auto, "
                "ray://HOST:10001) after `ray start --head`, or --ray local"
            ) from exc
    task = ray.remote(execute_job).options(num_cpus=threads, num_gpus=1 if device == "cuda" else 0)
    pending, refs = list(todo), {}
    limit = jobs or len(todo)
    try:
        while pending or refs:
            while pending and len(refs) < limit:
                job = pending.pop(0)
                run = out / RUNS_DIR / job.name
                run.mkdir(parents=True, exist_ok=True)
                refs[task.remote(str(run), threads, True)] = (job, time.monotonic())
            ready, _ = ray.wait(list(refs), num_returns=1)
            job, t0 = refs.pop(ready[0])
            try:
                rc, why = ray.get(ready[0]), ""
            except ray.exceptions.RayError as exc:  # the worker died (e.g. out of memory)
                rc, why = None, f"Ray task failed: {str(exc).splitlines()[0]}"
            tracker.finish(job, rc, time.monotonic() - t0, len(refs), len(pending), why)
    finally:
        for ref in refs:
            ray.cancel(ref, force=True)
        if started:
            ray.shutdown()
