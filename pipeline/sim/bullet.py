"""pybullet, imported once and quietly: its C module prints its build time when it loads.

Only the modules that make a simulator import this one (robot, objects, scene, recorder), so the
rest of the pipeline (conversion, the CAEs, training) never loads pybullet.
"""

import ctypes
import os
import sys


def _import_quietly():
    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(1), os.dup(2)]
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        os.dup2(devnull, 2)
        import pybullet

        ctypes.CDLL(None).fflush(None)  # the message may sit in C's stdio buffer until flushed
    finally:
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in (*saved, devnull):
            os.close(fd)
    return pybullet


pybullet = _import_quietly()
