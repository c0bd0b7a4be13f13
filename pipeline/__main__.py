"""``pvae`` and ``python -m pipeline``: the command line, with Ctrl-C handled from its first moment.

This module imports nothing at its top, so a Ctrl-C while the command's libraries load is caught
here: one line, exit 130, never a traceback out of someone else's import.
"""

import sys

_STARTING = b"interrupted while starting; nothing was written\n"


def main() -> None:
    """Console-script entry point."""
    try:
        import signal

        # While the libraries load, a Ctrl-C ends the process at once: raised inside an import, a
        # KeyboardInterrupt may come out wrapped in another error (pydantic's class set-up does so).
        signal.signal(signal.SIGINT, _interrupted_while_starting)
        from pipeline.cli import run
        from pipeline.interrupts import INTERRUPTED, TERMINATED, take_sigterm

        signal.signal(signal.SIGINT, signal.default_int_handler)
        take_sigterm()
    except KeyboardInterrupt:  # before the handler was in place
        _interrupt_handled()
        sys.stderr.write(_STARTING.decode())
        sys.exit(130)  # pipeline.interrupts.INTERRUPTED, which may not have loaded yet
    try:
        run()
    except SystemExit as done:
        if done.code in (INTERRUPTED, TERMINATED):
            _interrupt_handled()
        raise
    finally:  # the command has ended: a late Ctrl-C or SIGTERM must not turn its exit into a traceback
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)


def _interrupted_while_starting(signum: int, frame: object) -> None:
    """SIGINT while the command's modules load: nothing is written yet, so leave at once."""
    import os

    os.write(2, _STARTING)
    os._exit(130)


def _interrupt_handled() -> None:
    """Tell CPython the Ctrl-C was handled.

    CPython ends a process by SIGINT, whatever its exit code, when a KeyboardInterrupt once left a
    piece of code run through ``PyRun_*``, which some C extensions use while they import; the flag it
    keeps is cleared by the next such run. One empty run clears it, so the exit code stays 130.
    """
    import ctypes

    ctypes.pythonapi.PyRun_SimpleString(b"")


if __name__ == "__main__":
    main()
