"""``cuprl report``: the paper's Tables 1-2 and Figs. 5-11 from run directories (:mod:`cuprl.report`)."""

from __future__ import annotations

import argparse
import time

from cuprl.report.build import DEFAULT_OUT

HELP = "Markdown report of runs: the paper's Tables 1-2 and Figs. 5-11 as PNGs, seeds pooled"
DESCRIPTION = (
    "Write DIR/report.md and DIR/figures/*.png from run directories (config.json, metrics.csv and the "
    "eval/*/ directories of `cuprl evaluate`): training curves (Fig. 5), trajectories in 3D and top view "
    "(Figs. 6, 9), final-distance bars with the 0.4 m arrival radius (Figs. 7, 8, 10, 11), and Tables 1-2 "
    "beside the paper's numbers. Runs of one algorithm and training world are pooled as seeds (mean and "
    "spread). A run without evaluations contributes its training curves only."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """``cuprl report``'s arguments."""
    parser.add_argument("runs", nargs="+", metavar="RUN", help="run directories written by `cuprl train`")
    parser.add_argument("--out", default=DEFAULT_OUT, help=f"output directory (default: {DEFAULT_OUT})")


def run(args: argparse.Namespace) -> int:
    """``cuprl report RUN... --out DIR``: build the report and print where it is."""
    t0 = time.perf_counter()
    from cuprl.report.build import FIGURES_DIR, build_report, linked_figures

    report = build_report(args.runs, args.out)
    n = len(linked_figures(report))
    print(
        f"report: {report} ({n} figures in {report.parent / FIGURES_DIR}, {time.perf_counter() - t0:.1f} s)"
    )
    return 0
