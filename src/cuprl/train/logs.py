"""Training logs: ``metrics.csv`` with stable columns, TensorBoard, and the progress bar."""

from __future__ import annotations

import csv
import math
import sys
import time
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from cuprl.errors import CheckpointError
from cuprl.files import atomic_path

BASE_COLUMNS = ("step", "time_s", "steps_per_s")
KNOWN_METRICS = (
    "train/episode_return",
    "train/episode_length",
    "train/episodes",
    "train/critic_loss",
    "train/q_mean",
    "train/target_q_mean",
    "train/td_abs_mean",
    "train/alpha",
    "train/contrastive_loss",
    "train/contrastive_acc",
    "train/actor_loss",
    "train/alpha_loss",
    "train/entropy",
    "eval/return",
    "eval/success",
    "eval/arrivals",
    "eval/collision",
    "eval/length",
    "sys/rss_mb",
)
"""CSV columns written up front after ``BASE_COLUMNS``; a new key later extends the header."""


class CsvLog:
    """``metrics.csv``: stable columns, header up front; keeps exactly ``keep_rows`` earlier data rows."""

    def __init__(self, path: Path, keep_rows: int) -> None:
        self.path = path
        self.columns = [*BASE_COLUMNS, *KNOWN_METRICS]
        rows: list[dict[str, str]] = []
        if path.exists():
            with path.open(newline="") as f:
                reader = csv.DictReader(f)
                self.columns = list(reader.fieldnames or self.columns)
                rows = list(reader)
            if len(rows) < keep_rows:
                raise CheckpointError(
                    f"{path} has {len(rows)} rows but the checkpoint counted {keep_rows}; the run directory "
                    "was modified"
                )
        self.rows = keep_rows
        self._rewrite(rows[:keep_rows])

    def _rewrite(self, rows: list[dict[str, Any]]) -> None:
        with atomic_path(self.path) as tmp, tmp.open("w", newline="") as f:
            writer = csv.DictWriter(f, self.columns, restval="")
            writer.writeheader()
            writer.writerows(rows)
        self.file = self.path.open("a", newline="")
        self.writer = csv.DictWriter(self.file, self.columns, restval="")

    def write(self, row: dict[str, Any]) -> None:
        new = [key for key in row if key not in self.columns]
        if new:  # a metric first seen now: rewrite the file with the wider header
            self.file.close()
            with self.path.open(newline="") as f:
                old = list(csv.DictReader(f))
            self.columns += new
            self._rewrite(old)
        try:
            self.writer.writerow({key: _fmt(v) for key, v in row.items()})
            self.file.flush()
        except OSError as exc:
            raise CheckpointError(
                f"cannot write a row to {self.path}: {exc} (is the disk full? free space, then --resume: the "
                f"{self.rows} rows written before and the last checkpoint are intact)"
            ) from exc
        self.rows += 1

    def close(self) -> None:
        self.file.close()


def _fmt(value: Any) -> Any:
    return f"{value:.6g}" if isinstance(value, float) else value


def tensorboard_writer(log_dir: Path, purge_step: int | None):
    """A SummaryWriter, or None with one warning when the ``tensorboard`` package is missing."""
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError:
        warnings.warn(
            "TensorBoard logging is off: torch.utils.tensorboard needs the 'tensorboard' package "
            "(pip install tensorboard); metrics.csv is written regardless",
            stacklevel=3,
        )
        return None
    return SummaryWriter(str(log_dir), purge_step=purge_step)


class Progress:
    """tqdm when installed, else one carriage-return line on stderr (steps/s and ETA), at most 4 Hz."""

    def __init__(self, total: int, start: int) -> None:
        self.total, self.start = total, start
        self.t0 = self.t_draw = time.perf_counter()
        try:
            from tqdm import tqdm
        except ImportError:
            self.tqdm = None
        else:
            self.tqdm = tqdm(total=total, initial=start, unit="step", dynamic_ncols=True)
        self.shown = start

    def update(self, step: int, metrics: Mapping[str, float]) -> None:
        if self.tqdm is not None:
            self.tqdm.update(step - self.shown)
            self.shown = step
            return
        now = time.perf_counter()
        if now - self.t_draw < 0.25 and step < self.total:
            return
        self.t_draw = now
        rate = (step - self.start) / max(now - self.t0, 1e-9)
        eta = (self.total - step) / rate if rate > 0 else float("inf")
        extra = "".join(
            f" {key.split('/')[1]} {metrics[key]:.3g}"
            for key in ("eval/return", "eval/success")
            if key in metrics
        )
        sys.stderr.write(
            f"\r{step}/{self.total} steps {100 * step / self.total:5.1f}% {rate:7.1f} steps/s "
            f"ETA {hms(eta)}{extra}   "
        )
        sys.stderr.flush()

    def close(self) -> None:
        if self.tqdm is not None:
            self.tqdm.close()
        else:
            sys.stderr.write("\n")


def hms(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "--:--:--"
    s = int(seconds)
    return f"{s // 3600:d}:{s % 3600 // 60:02d}:{s % 60:02d}"
