"""Simulation: the NICO-like robot, the tabletop scene, action primitives and the episode recorder."""

import ctypes
import os
import sys


def _quiet_import_pybullet() -> None:
    # pybullet's C module prints its build time on import; keep the CLI's output clean.
    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(1), os.dup(2)]
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        os.dup2(devnull, 2)
        import pybullet  # noqa: F401

        ctypes.CDLL(None).fflush(None)  # the message may sit in C's stdio buffer until flushed
    finally:
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in (*saved, devnull):
            os.close(fd)


_quiet_import_pybullet()
