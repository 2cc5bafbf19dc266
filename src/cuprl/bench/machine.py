"""Where a benchmark figure came from: the machine, the device, and the load other processes put on it.

Every ``cuprl bench`` result carries :func:`machine_info` and the other processes' CPU load over the
timed interval (:func:`cpu_snapshot` before, :func:`other_load_cores` after): the project's machines
are shared, so a figure without its load cannot be compared with another.
"""

from __future__ import annotations

import datetime
import os
import platform
import re
import time
from pathlib import Path
from typing import Any

import torch


def cpu_model() -> str | None:
    """The CPU's model name from /proc/cpuinfo, or None where there is no such file (non-Linux)."""
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return None
    match = re.search(r"^model name\s*:\s*(.+)$", text, re.MULTILINE)
    return match.group(1).strip() if match else None


def machine_info(device: torch.device | str = "cpu") -> dict[str, Any]:
    """Where a measurement ran: CPU, thread counts, OS, Python / torch versions, GPU name on CUDA."""
    device = torch.device(device)
    info: dict[str, Any] = {
        "processor": platform.processor(),
        "cpu_model": cpu_model(),
        "cpu_count": os.cpu_count(),
        "torch_num_threads": torch.get_num_threads(),
        "platform": platform.platform(),
        "python_version": platform.python_version(),
        "torch_version": torch.__version__,
        "gpu": torch.cuda.get_device_name(device) if device.type == "cuda" else None,
    }
    return info


def cpu_busy_s() -> float | None:
    """Seconds of CPU time all processes have used since boot (all cores), from /proc/stat; None elsewhere."""
    try:
        fields = Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]
    except OSError:
        return None
    user, nice, system, idle, iowait, irq, softirq, steal = (int(v) for v in fields[:8])
    return (user + nice + system + irq + softirq + steal) / os.sysconf("SC_CLK_TCK")


def sync_device(device: torch.device) -> None:
    """Wait for queued work on ``device`` (CUDA); a no-op on CPU. Every timing brackets itself with it."""
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def cpu_snapshot() -> tuple[float | None, float]:
    """(all processes' CPU seconds, this process's CPU seconds), to pass to :func:`other_load_cores`."""
    return cpu_busy_s(), time.process_time()


def other_load_cores(start: tuple[float | None, float], elapsed_s: float) -> float | None:
    """Other processes' CPU use since ``start`` (:func:`cpu_snapshot`), in cores; None without /proc/stat.

    It skews CPU timings badly (torch's threads wait for each other when one is descheduled), so every
    result records it.
    """
    busy0, ours0 = start
    busy1, ours1 = cpu_snapshot()
    if busy0 is None or busy1 is None:
        return None
    return max(0.0, (busy1 - busy0) - (ours1 - ours0)) / elapsed_s


def utc_timestamp() -> str:
    """Now, UTC, ISO 8601 to the second (each result's ``timestamp``)."""
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")


def rss_mb() -> float | None:
    """This process's resident set size in MB (10^6 bytes), or None where /proc is missing."""
    try:
        with open("/proc/self/statm") as f:
            pages = int(f.read().split()[1])
    except (OSError, ValueError, IndexError):
        return None
    return pages * os.sysconf("SC_PAGE_SIZE") / 1e6
