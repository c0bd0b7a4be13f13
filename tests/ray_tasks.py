"""Finding the Ray worker processes that run our tasks, to kill them or their node in the fault tests."""

from __future__ import annotations

from pathlib import Path


def running_task_pids() -> list[int]:
    """Ray worker processes running one of our tasks (Ray titles them ``ray::_ray_call``)."""
    pids = []
    for proc in Path("/proc").iterdir():
        try:
            if proc.name.isdigit() and (proc / "cmdline").read_bytes().startswith(b"ray::_ray_call"):
                pids.append(int(proc.name))
        except OSError:
            continue
    return pids


def parent_pid(pid: int) -> int | None:
    """The parent of ``pid`` (None once it has gone)."""
    try:
        return int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[1])
    except (OSError, IndexError, ValueError):
        return None


def signal_dispositions(_: int) -> tuple[str, str]:
    """How the process that runs this task takes SIGINT and SIGTERM: 'ignored', 'default' or 'handled'."""
    import signal

    def name(handler) -> str:
        return "ignored" if handler == signal.SIG_IGN else "default" if handler == signal.SIG_DFL else "handled"

    return name(signal.getsignal(signal.SIGINT)), name(signal.getsignal(signal.SIGTERM))
