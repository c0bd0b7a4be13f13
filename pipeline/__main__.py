"""``pvae`` and ``python -m pipeline``: the command line, with Ctrl-C handled from its first moment.

This module imports nothing at its top, so a Ctrl-C while the command's libraries load is caught
here: one line, exit 130, never a traceback out of someone else's import.
"""

import sys


def main() -> None:
    """Console-script entry point."""
    try:
        import signal

        from pipeline.cli import run
        from pipeline.interrupts import INTERRUPTED
    except KeyboardInterrupt:
        _interrupt_handled()
        sys.stderr.write("interrupted while starting; nothing was written\n")
        sys.exit(130)  # pipeline.interrupts.INTERRUPTED, which may not have loaded yet
    try:
        run()
    except SystemExit as done:
        if done.code == INTERRUPTED:
            _interrupt_handled()
        raise
    finally:  # the command has ended: a late Ctrl-C must not turn its exit into a traceback
        signal.signal(signal.SIGINT, signal.SIG_IGN)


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
