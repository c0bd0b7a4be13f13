"""What the fault-injection tests share: the CLI as a user runs it, signals at chosen moments, and a small
real file system that the operating system refuses to fill."""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
ENV = {**os.environ, "HF_HUB_OFFLINE": "1", "COLUMNS": "200", "NO_COLOR": "1"}


def pvae_command(*args: str) -> list[str]:
    """``pvae ARGS`` through the installed entry point's module (``python -m pipeline``)."""
    return [sys.executable, "-m", "pipeline", *args]


def run_pvae(*args: str, cwd: Path = REPO, timeout: float = 300, **kwargs) -> subprocess.CompletedProcess:
    return subprocess.run(pvae_command(*args), cwd=cwd, env=ENV, capture_output=True, text=True, timeout=timeout,
                          **kwargs)


def interrupt_when(args: list[str], ready: Callable[[], bool], delay: float, sig: int, cwd: Path = REPO,
                   timeout: float = 300) -> subprocess.CompletedProcess:
    """Start ``pvae ARGS`` in its own process group; once the command runs and ``ready()`` holds, wait ``delay``
    s and send ``sig`` to the whole group (as a terminal's Ctrl-C reaches the command and its workers)."""
    proc = subprocess.Popen(pvae_command(*args), cwd=cwd, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)
    deadline = time.monotonic() + timeout
    for condition in (lambda: _command_started(proc.pid), ready):
        while not condition() and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.01)
    time.sleep(delay)
    try:
        os.killpg(proc.pid, sig)
    except ProcessLookupError:  # it had already finished
        pass
    out, err = proc.communicate(timeout=timeout)
    _reap_group(proc.pid)
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, err)


def _command_started(pid: int) -> bool:
    """The interpreter has handed over to the command: its first library extension module is mapped.

    A SIGINT in CPython's own start-up, while ``site`` runs and before any line of the command, ends
    any Python program with a fatal error; no command can take it, so the signal waits for the
    command's imports, the earliest moment the command owns (they run inside its Ctrl-C handling).
    """
    try:
        maps = Path(f"/proc/{pid}/maps").read_text()
    except OSError:  # it has already ended
        return True
    return any("site-packages/" in line and ".so" in line for line in maps.splitlines())


def _reap_group(pgid: int) -> None:
    """Wait until no worker of the killed group is left (a SIGKILLed parent's workers die with it)."""
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        try:
            os.killpg(pgid, 0)
        except ProcessLookupError:
            return
        time.sleep(0.05)
    os.killpg(pgid, signal.SIGKILL)


def assert_one_line_error(result: subprocess.CompletedProcess, code: int, *needles: str) -> None:
    """Exit ``code``, no traceback, and every needle in stderr."""
    assert result.returncode == code, (result.returncode, result.stderr[-3000:])
    assert "Traceback" not in result.stderr + result.stdout, result.stderr[-3000:]
    for needle in needles:
        assert needle in result.stderr, (needle, result.stderr[-3000:])


DRIVER = """
import hashlib, json, os, shutil, subprocess, sys
spec = json.loads(sys.argv[1])
fs = spec["folder"]
subprocess.run(["mount", "-t", "tmpfs", "-o", "size=" + spec["size"], "tmpfs", fs], check=True)
for name, source in spec["seed"].items():
    shutil.copytree(source, os.path.join(fs, name), symlinks=True)
for name in spec["bind_read_only"]:
    inner = os.path.join(fs, name)
    subprocess.run(["mount", "--bind", inner, inner], check=True)
    subprocess.run(["mount", "-o", "remount,bind,ro", inner], check=True)
if spec["read_only"]:
    subprocess.run(["mount", "-o", "remount,ro", fs], check=True)
result = subprocess.run(spec["command"], cwd=spec["cwd"], env=spec["env"], capture_output=True, text=True)
files = {}
for root, _, names in os.walk(fs):
    for name in names:
        path = os.path.join(root, name)
        files[os.path.relpath(path, fs)] = hashlib.sha256(open(path, "rb").read()).hexdigest()
print(json.dumps({"rc": result.returncode, "stdout": result.stdout, "stderr": result.stderr, "files": files}))
"""


def run_on_small_filesystem(folder: Path, size: str, args: list[str], seed: dict[str, Path] | None = None,
                            read_only: bool = False, bind_read_only: tuple[str, ...] = (),
                            cwd: Path = REPO) -> tuple[subprocess.CompletedProcess, dict]:
    """``pvae ARGS`` with a real tmpfs of ``size`` mounted on ``folder`` (first filled with ``seed``, then made
    read-only if asked, or only its entries ``bind_read_only``, each bound read-only onto itself): the operating
    system's own ENOSPC, EROFS and EBUSY. The mount lives in a private mount
    namespace (``unshare``, no privileges needed) that ends with the command; what the command left on the
    file system comes back as {relative path: sha256}."""
    folder.mkdir(parents=True, exist_ok=True)
    spec = {"folder": str(folder), "size": size, "seed": {k: str(v) for k, v in (seed or {}).items()},
            "read_only": read_only, "bind_read_only": list(bind_read_only), "command": pvae_command(*args), "cwd": str(cwd), "env": ENV}
    driver = subprocess.run(["unshare", "--mount", "--map-root-user", sys.executable, "-c", DRIVER, json.dumps(spec)],
                            capture_output=True, text=True, timeout=600)
    assert driver.returncode == 0, driver.stderr
    report = json.loads(driver.stdout)
    return subprocess.CompletedProcess(args, report["rc"], report["stdout"], report["stderr"]), report["files"]


def tree_hashes(folder: Path) -> dict[str, str]:
    """{relative path: sha256} of every file under ``folder``."""
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}
