"""Wall time of a pipeline step, written where the report (and ``dvc metrics show``) finds it.

Every DVC stage runs its command as ``pvae --timing <stage> ...``; the report sums these files
into the stage-by-stage timing table and the total wall time of ``dvc repro``.
"""

from __future__ import annotations

import json
import os
import platform
import sys
import time
from datetime import UTC, datetime
from pathlib import Path

import click

from pipeline import paths
from pipeline.files import atomic_text


class StepTimer:
    """Started at construction; ``write`` stores the elapsed seconds as ``reports/timings/<name>.json``."""

    def __init__(self, name: str, reports: Path | None = None) -> None:
        self.name, self.path = name, paths.timing(name, reports)
        self.started = datetime.now(UTC)
        self._start = time.perf_counter()

    def write(self) -> None:
        """Store the elapsed time, unless the step is ending with an error (called on exit)."""
        error = sys.exc_info()[1]
        if error is not None and not (isinstance(error, SystemExit | click.exceptions.Exit) and not _code(error)):
            return
        seconds = time.perf_counter() - self._start
        record = {"step": self.name, "seconds": round(seconds, 2), "started": self.started.isoformat(timespec="seconds"),
                  "cpu": cpu_name(), "cores": os.cpu_count()}
        atomic_text(self.path, json.dumps(record, indent=1) + "\n")


def read_timings(folder: Path = paths.timings()) -> list[dict]:
    """Every recorded step, in the order they started."""
    records = [json.loads(path.read_text()) for path in sorted(folder.glob("*.json"))]
    return sorted(records, key=lambda r: r["started"])


def cpu_name() -> str:
    """The CPU's model name: outputs from the CAEs on are byte-identical per CPU kind."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _code(error: BaseException) -> int:
    return int(getattr(error, "exit_code", getattr(error, "code", 1)) or 0)
