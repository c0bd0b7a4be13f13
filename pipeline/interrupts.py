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
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager

INTERRUPTED = 130  # the shell's exit code of a command stopped by Ctrl-C (128 + SIGINT)


@contextmanager
def ignoring_ctrl_c() -> Iterator[None]:
    """SIGINT is ignored inside the block (and by processes started in it); the caller's handler is back after it."""
    if threading.current_thread() is not threading.main_thread():  # only the main thread sets handlers
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
