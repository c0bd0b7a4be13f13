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

from pipeline import numerics, paths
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
                  "cpu": cpu_name(), "cpu_kind": cpu_kind(), "cores": os.cpu_count()}
        if "torch" in sys.modules:  # a stage that ran torch: the numerics it ran under (pipeline/numerics.py)
            record["numerics"] = numerics.in_force()
        atomic_text(self.path, json.dumps(record, indent=1) + "\n")


def read_timings(folder: Path = paths.timings()) -> list[dict]:
    """Every recorded step, in the order they started."""
    records = [json.loads(path.read_text()) for path in sorted(folder.glob("*.json"))]
    return sorted(records, key=lambda r: r["started"])


def cpu_name() -> str:
    """The CPU's model name, as the report prints it (``cpu_kind`` tells apart CPUs of one name)."""
    return _cpuinfo().get("model name") or platform.processor() or platform.machine()


def cpu_kind(cache: Path = Path("/sys/devices/system/cpu/cpu0/cache")) -> str:
    """What the float kernels choose by: family, model, stepping, and each cache level's size.

    Outputs from the CAEs on are byte-identical per CPU kind, and the model name alone does not
    say the kind: two virtual machines named "AMD EPYC" trained other CAE bits (docs/models.md,
    *Determinism*). oneDNN and MKL pick their kernels and blocking by the instruction set and the
    cache sizes, so those are recorded. Empty where the system tells none of it.
    """
    info = _cpuinfo()
    parts = [f"{key} {info[key]}" for key in ("cpu family", "model", "stepping") if key in info]
    levels = {}
    for index in sorted(cache.glob("index[0-9]*")):
        try:
            kind, level, size = ((index / name).read_text().strip() for name in ("type", "level", "size"))
        except OSError:
            continue
        if kind != "Instruction":
            levels[f"L{level}"] = size
    return ", ".join(parts + [f"{level} {size}" for level, size in levels.items()])


def _cpuinfo() -> dict[str, str]:
    """The first processor's fields of /proc/cpuinfo (none where it cannot be read)."""
    fields: dict[str, str] = {}
    try:
        lines = Path("/proc/cpuinfo").read_text().splitlines()
    except OSError:
        return fields
    for line in lines:
        if not line.strip():
            break
        key, _, value = line.partition(":")
        fields.setdefault(key.strip(), value.strip())
    return fields


def _code(error: BaseException) -> int:
    return int(getattr(error, "exit_code", getattr(error, "code", 1)) or 0)
