"""Writing files so that a reader never sees half of one (a temporary file, then a rename), and one writer
per output folder at a time."""

from __future__ import annotations

import os
import socket
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


def atomic_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file and a rename (creating the folder)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def atomic_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file and a rename (creating the folder)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)


class OutputLocked(RuntimeError):
    """Another run writes the same output folder; the message names its pid and host."""


@contextmanager
def output_lock(folder: Path) -> Iterator[None]:
    """Hold ``<folder>.lock`` while a run writes ``folder``: one writer per output folder at a time.

    The lock is an OS file lock (``filelock``), beside the folder (a stage may replace the folder
    whole). The operating system releases it when its process ends, however it ends, so the lock of a
    killed run is taken over by the next; ``<folder>.lock.owner`` says who holds it, for the message.
    """
    from filelock import FileLock, Timeout

    folder = Path(folder)
    folder.parent.mkdir(parents=True, exist_ok=True)
    path = folder.with_name(folder.name + ".lock")
    owner = path.with_name(path.name + ".owner")
    lock = FileLock(str(path), timeout=0)
    try:
        lock.acquire()
    except Timeout:
        holder = owner.read_text().strip() if owner.exists() else "another process"
        raise OutputLocked(f"{folder}: another run is writing it ({holder}); wait for it, or give another --out") from None
    try:
        atomic_text(owner, f"pid {os.getpid()} on host {socket.gethostname()}\n")
        yield
    finally:
        owner.unlink(missing_ok=True)
        lock.release()
