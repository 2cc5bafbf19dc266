"""The experiment report (SPEC §9, ``cuprl report``): the paper's Tables 1-2 and Figs. 5-11 from run dirs.

- :mod:`cuprl.report.runs`: the input contracts (run directory, ``eval/<world>_<scenario>/`` with
  ``summary.json``, ``episodes.csv``, ``trajectories.npz``), loading, and pooling over seeds;
- :mod:`cuprl.report.tables`: Tables 1-2 beside the paper's numbers, and full per-scenario tables;
- :mod:`cuprl.report.figures`: training curves (Fig. 5), trajectories (Figs. 6, 9), final-distance bars
  (Figs. 7, 8, 10, 11), drawn with matplotlib on an Agg canvas;
- :mod:`cuprl.report.build`: :func:`build_report`, the whole report (the command:
  :mod:`cuprl.commands.report`).

Importing this package loads NumPy only; matplotlib and the simulator load when a figure is drawn.
"""

from cuprl.report.build import DEFAULT_OUT, build_report, linked_figures
from cuprl.report.runs import Pooled, Run, RunDirError, load_run, load_runs, pool_evals

__all__ = [
    "DEFAULT_OUT",
    "Pooled",
    "Run",
    "RunDirError",
    "build_report",
    "linked_figures",
    "load_run",
    "load_runs",
    "pool_evals",
]
