"""The reproduction grid (SPEC §9, ``cuprl reproduce``): train every algorithm of a paper table over seeds,
test each run on the table's test world in both scenarios, write the report; running it again resumes it.

Layout of the grid directory ``DIR``::

    grid.json              the grid's spec; a rerun must match it (only --jobs, --ray, --threads may change)
    runs/<algo>_seed<k>/   one job: a ``cuprl train`` run directory (config.json, metrics.csv,
                           checkpoint.pt), log.txt (the job's output, appended per attempt) and
                           eval/<test world>_<scenario>/ (``cuprl evaluate``'s summary.json, ...)
    report/report.md       ``cuprl report`` over the finished runs, with report/figures/

- :mod:`cuprl.reproduce.grid`: :class:`GridSpec`, ``grid.json``, and each job's state read from its files;
- :mod:`cuprl.reproduce.jobs`: :func:`execute_job` (one job) and :func:`run_grid` (locally or on Ray);

The command is ``cuprl reproduce`` (:mod:`cuprl.commands.reproduce`).
"""

from cuprl.reproduce.grid import TABLE_ALGOS, TABLES, GridSpec, Job, JobState, job_state, load_spec, prepare
from cuprl.reproduce.jobs import execute_job, run_grid

__all__ = [
    "TABLES",
    "TABLE_ALGOS",
    "GridSpec",
    "Job",
    "JobState",
    "execute_job",
    "job_state",
    "load_spec",
    "prepare",
    "run_grid",
]
