"""Ctrl-C, taken by the command alone and never in the middle of a clean-up.

A Ctrl-C in a terminal reaches every process of the foreground group: the command and each of its
workers. Only the command acts on it: it stops handing out work, lets the running episodes finish
(each is written whole or not at all), removes its temporary files and exits 130. A worker that
took it would print a traceback of its own, or break the pool mid-task. So workers are started
with SIGINT ignored: an ignored signal stays ignored across ``fork`` and ``exec``, and Python keeps
an ignored SIGINT ignored when it starts, so a new worker has no moment at which Ctrl-C reaches it.
While the workers start (milliseconds) the command ignores it too.

A second Ctrl-C while a failed write removes its temporary files would leave half of them; the
clean-up therefore runs with Ctrl-C ignored as well.

SIGTERM (``kill PID``, a batch system's time limit, which signals the whole job) is taken like
Ctrl-C: the same clean-up, one line, exit 143 (128 + SIGTERM). Workers keep SIGTERM's default and
die of it (a pool terminates its workers with SIGTERM, so a worker must never ignore it); the
command, which took the same signal, reports the end as terminated, not as a dead worker. A worker
process that inherited the handler (``fork``) dies of it as it would have without.
"""

from __future__ import annotations

import os
import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager

INTERRUPTED = 130  # the shell's exit code of a command stopped by Ctrl-C (128 + SIGINT)
TERMINATED = 128 + signal.SIGTERM  # 143


class Terminated(KeyboardInterrupt):
    """SIGTERM reached the command: raised where Ctrl-C would be, so every clean-up runs the same way."""


_state = {"pid": None, "terminated": False}


def take_sigterm() -> None:
    """From now on SIGTERM raises :class:`Terminated` in this process (call it in the command's process)."""
    _state["pid"] = os.getpid()
    signal.signal(signal.SIGTERM, _on_sigterm)


def terminated() -> bool:
    """Whether the command was stopped by SIGTERM (not Ctrl-C)."""
    return bool(_state["terminated"])


def _on_sigterm(signum: int, frame: object) -> None:
    if os.getpid() != _state["pid"]:  # a forked worker: die as if no handler had been set
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        os.kill(os.getpid(), signal.SIGTERM)
        return
    _state["terminated"] = True
    raise Terminated


def _held_sigterm(signum: int, frame: object) -> None:
    """SIGTERM during a clean-up: remembered, and raised once the clean-up is done."""
    if os.getpid() != _state["pid"]:
        _on_sigterm(signum, frame)
        return
    _state["terminated"] = True


@contextmanager
def ignoring_ctrl_c() -> Iterator[None]:
    """SIGINT is ignored inside the block (and by processes started in it), SIGTERM held until it ends; the
    caller's handlers are back after it."""
    if threading.current_thread() is not threading.main_thread():  # only the main thread sets handlers
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    took_sigterm = signal.getsignal(signal.SIGTERM) is _on_sigterm
    if took_sigterm:
        signal.signal(signal.SIGTERM, _held_sigterm)
    already = terminated()
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
        if took_sigterm:
            signal.signal(signal.SIGTERM, _on_sigterm)
            if terminated() and not already:
                raise Terminated

