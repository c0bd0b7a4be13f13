"""Writing files so that a reader never sees half of one (a temporary file, then a rename), and one writer
per output folder at a time."""

from __future__ import annotations

import os
import shutil
import socket
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from pipeline.errors import PipelineError
from pipeline.interrupts import ignoring_ctrl_c


@contextmanager
def atomic_path(path: str | Path, suffix: str = ".tmp") -> Iterator[Path]:
    """A temporary path beside ``path`` to write; renamed onto ``path`` when the block ends well.

    On any failure (a full disk, a read-only folder, Ctrl-C) the temporary file is removed and
    ``path`` keeps what it held: a reader sees the old file or the new one, never half of one.
    ``suffix`` is the temporary name's ending, for writers that pick a format by extension.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + suffix)
    try:
        yield tmp
        if tmp.is_file():  # some writers (safetensors) create their file private; give it a plain file's mode
            os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException as err:
        with ignoring_ctrl_c():
            tmp.unlink(missing_ok=True)
        _name_the_output(err, path)
        raise


@contextmanager
def atomic_folder(path: str | Path) -> Iterator[Path]:
    """A temporary folder ``<path>.tmp`` to fill; swapped in for ``path`` when the block ends well.

    On any failure, the swap's included, the temporary folder is removed and ``path`` is untouched. The
    swap renames the old folder aside (``<path>.old``) and the new one into place, with Ctrl-C held off
    between the two renames; a kill between them leaves both whole, and the next run first puts the old
    folder back.
    """
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    recover_swap(path)
    try:
        tmp.mkdir(parents=True)
        yield tmp
        replace_dir(tmp, path)
    except BaseException as err:  # a failed swap (a read-only mount) too: the new copy goes, the old stays
        with ignoring_ctrl_c():
            shutil.rmtree(tmp, ignore_errors=True)
        _name_the_output(err, path)
        raise


def _umask() -> int:
    mask = os.umask(0o022)  # reading the mask means setting it: put it straight back
    os.umask(mask)
    return mask


def _name_the_output(err: BaseException, path: Path) -> None:
    """A failed write(2) names no file; the error then names the output that was being written."""
    if isinstance(err, OSError) and err.filename is None:
        err.filename = str(path)


def replace_dir(new: Path, target: Path) -> None:
    """Swap the finished folder ``new`` into place; an old ``target`` is removed only afterwards."""
    old = target.with_name(target.name + ".old")
    shutil.rmtree(old, ignore_errors=True)
    with ignoring_ctrl_c():  # both renames of the swap, never one of them
        if target.exists():
            os.replace(target, old)
        try:
            os.replace(new, target)
        except OSError:  # the old folder goes back where it was
            if old.exists() and not target.exists():
                os.replace(old, target)
            raise
    shutil.rmtree(old, ignore_errors=True)


def recover_swap(target: Path) -> None:
    """Put back an old folder that a killed swap left aside (``<target>.old`` with no ``target``)."""
    old = target.with_name(target.name + ".old")
    if old.is_dir() and not target.exists() and not target.is_symlink():
        os.replace(old, target)


def atomic_text(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` whole or not at all (creating the folder)."""
    with atomic_path(path) as tmp:
        tmp.write_text(text)


def atomic_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` whole or not at all (creating the folder)."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


class OutputLocked(PipelineError):
    """Another run writes the same output folder; the message names its pid and host."""


@contextmanager
def output_lock(folder: Path) -> Iterator[None]:
    """Hold ``<folder>.lock`` while a run writes ``folder``: one writer per output folder at a time.

    The lock is an OS file lock (``filelock``), beside the folder (a stage may replace the folder
    whole). The operating system releases it when its process ends, however it ends, so the lock of a
    killed run is taken over by the next; ``<folder>.lock.owner`` says who holds it, for the message.
    """
    from filelock import FileLock, Timeout

    folder = Path(folder).resolve()  # one lock per folder, however its path is spelt (a symlink, ..)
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
