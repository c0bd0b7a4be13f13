"""Where a stage's tasks run: a pool of local processes, or a Ray cluster.

Both engines run the same function on the same tasks, and every task draws its randomness from its
own seed and writes its own files (whole or not at all), so what a stage writes does not depend on
the engine, the number of workers or the order in which tasks finish. Tasks return only small
summaries: frames and episodes go from a worker to the shared file system, never through the
driver's memory or Ray's object store.

On Ray, a task whose worker process or node dies is retried (``RAY_RETRIES`` times) by Ray; a task
that raises is not retried, and its own exception reaches the caller as if it had run here.
"""

from __future__ import annotations

import hashlib
import multiprocessing
import os
import pickle
import socket
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from typing import Any, get_args

from pipeline import numerics, registry
from pipeline.config import Engine
from pipeline.errors import PipelineError
from pipeline.interrupts import ignoring_ctrl_c

ENGINES: tuple[str, ...] = get_args(Engine)
RAY_RETRIES = 3  # attempts after a worker or node died mid-task
WINDOW_PER_WORKER = 4  # tasks in flight per worker: the driver never holds a whole dataset's tasks


class EngineError(PipelineError):
    """The engine could not run the tasks (an unreachable cluster, a task lost for good); one line."""


def task_cpus(threads: int, option: str) -> int:
    """The CPUs a training task holds on Ray: its thread count, which must be a number (``option``: the params
    key, named in the error), since "one per core" cannot be reserved on a node not yet chosen."""
    if threads < 1:
        raise EngineError(f"{option}: 0 (one per core) cannot be reserved on a Ray node; give a thread count")
    return threads


def run_tasks(fn: Callable[..., Any], tasks: Iterable[tuple], *, engine: Engine = "local", workers: int = 1,
              address: str | None = None, init: Callable[..., None] | None = None, initargs: tuple = (),
              describe: Callable[[tuple], str] = repr, cpus: int = 1) -> Iterator[Any]:
    """``fn(*task)`` for every task, yielded as they finish; ``init(*initargs)`` once per worker process.

    ``engine="local"``: ``workers`` spawned processes on this machine. ``engine="ray"``: Ray tasks,
    on a new local Ray instance of ``workers`` CPUs when ``address`` is None, else on the cluster at
    ``address`` ("auto", "host:port", "ray://host:port"), each holding ``cpus`` of a node's CPUs.
    ``describe(task)`` names a task in errors. Tasks run in this process's folder (on a cluster, the
    shared file system holds it at the same path on every node). Workers start with this process's numerics
    (pipeline/numerics.py): a local pool's inherit its environment, and Ray's, which a cluster's
    nodes start, are given them (``runtime_env``) before a task's module can load torch.
    """
    tasks = list(tasks)
    if not tasks:
        return
    init, initargs = declaring(init, initargs)
    if engine == "local":
        yield from _local(fn, tasks, max(workers, 1), init, initargs)
    elif engine == "ray":
        yield from _ray(fn, tasks, workers, address, init, initargs, describe, cpus)
    else:
        raise EngineError(f"engine {engine!r}: choose one of {', '.join(ENGINES)}")


def declaring(init: Callable[..., None] | None, initargs: tuple) -> tuple[Callable[..., None], tuple]:
    """A worker initialiser that first declares this process's registry entries (a project's verbs, colours and
    shapes, ``pipeline.registry``), then runs ``init(*initargs)``: a spawned process inherits no module state."""
    return _declare_then_init, (registry.declared(), init, initargs)


def _declare_then_init(declared: dict, init: Callable[..., None] | None, initargs: tuple) -> None:
    registry.declare(**declared)
    if init is not None:
        init(*initargs)


def _local(fn, tasks: list[tuple], workers: int, init, initargs: tuple) -> Iterator[Any]:
    context = multiprocessing.get_context("spawn")  # fresh interpreters: no simulator state is inherited
    with ignoring_ctrl_c():  # the processes start on the first submits (pipeline/interrupts.py)
        pool = ProcessPoolExecutor(workers, mp_context=context, initializer=init, initargs=initargs)
        pending = {pool.submit(fn, *task) for task in tasks[:workers]}
    with pool:
        try:
            pending |= {pool.submit(fn, *task) for task in tasks[workers:]}
            while pending:
                finished, pending = wait(pending, return_when=FIRST_COMPLETED)
                for future in finished:
                    yield future.result()
        except BaseException:
            for future in pending:
                future.cancel()
            raise


def _ray(fn, tasks: list[tuple], workers: int, address: str | None, init, initargs: tuple,
         describe: Callable[[tuple], str], cpus: int = 1) -> Iterator[Any]:
    try:
        import ray
    except ImportError:
        raise EngineError("engine 'ray' needs Ray: pip install 'pvae-pipeline[ray]'") from None

    _connect(ray, address, max(workers, cpus))
    try:
        _check_cpus(ray, cpus, address)
        setup = ray.put((init, initargs, os.getcwd()))  # tasks run in this folder: the shared file system
        env = {key: os.environ[key] for key in numerics.PORTABLE_ENV if key in os.environ}
        call = ray.remote(max_retries=RAY_RETRIES, retry_exceptions=False, num_cpus=cpus,
                          runtime_env={"env_vars": env} if env else None)(_ray_call)
        window = WINDOW_PER_WORKER * max(int(ray.cluster_resources().get("CPU", 1)) // cpus, 1)
        queue, in_flight = iter(tasks), {}
        for task in queue:  # a bounded window of tasks in flight, topped up as they finish
            in_flight[call.remote(setup, fn, task)] = task
            if len(in_flight) >= window:
                break
        while in_flight:
            (ready,), _ = ray.wait(list(in_flight), num_returns=1)
            task = in_flight.pop(ready)
            yield _result(ray, ready, task, describe)
            for task in queue:
                in_flight[call.remote(setup, fn, task)] = task
                break
    finally:
        ray.shutdown()


def _check_cpus(ray, cpus: int, address: str | None) -> None:
    """A task that needs more CPUs than any node has would wait forever, in silence: one line instead."""
    largest = max((node.get("Resources", {}).get("CPU", 0) for node in ray.nodes() if node.get("Alive")), default=0)
    if largest < cpus:
        where = "the local Ray instance" if address is None else f"the Ray cluster at {address!r}"
        raise EngineError(f"each task needs {cpus} CPUs (the thread count), but no node of {where} has more than "
                          f"{largest:g}")


def _connect(ray, address: str | None, workers: int) -> None:
    options = {"include_dashboard": False, "log_to_driver": False, "configure_logging": False}
    _reachable(address)
    try:
        if address is None:  # "local": a new instance, even where this machine is part of a running cluster
            ray.init(address="local", num_cpus=max(workers, 1), **options)
        else:
            ray.init(address=address, **options)
    except (ConnectionError, RuntimeError, ValueError) as err:
        where = "a local Ray instance" if address is None else f"the Ray cluster at {address!r}"
        reason = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise EngineError(f"cannot start or reach {where}: {reason}") from None


def _reachable(address: str | None, timeout: float = 5.0) -> None:
    """A cluster address whose port does not answer is an error at once (Ray itself would retry for many
    minutes); "auto" and a new local instance are Ray's to find or start."""
    if address in (None, "auto"):
        return
    host, _, port = address.removeprefix("ray://").rpartition(":")
    if not host or not port.isdigit():
        raise EngineError(f"--address {address!r}: expected 'auto', 'host:port' or 'ray://host:port'")
    try:
        socket.create_connection((host, int(port)), timeout=timeout).close()
    except OSError as err:
        raise EngineError(f"cannot reach the Ray cluster at {address!r}: {err.strerror or err}") from None


def _result(ray, ref, task: tuple, describe: Callable[[tuple], str]) -> Any:
    try:
        return ray.get(ref)
    except ray.exceptions.RayTaskError as err:  # the task raised: its own exception, as if it ran here
        cause = err.cause
        if isinstance(cause, BaseException):
            raise cause from None
        raise EngineError(f"{describe(task)}: {err}") from None
    except ray.exceptions.RayError as err:  # its worker or node died RAY_RETRIES + 1 times
        reason = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise EngineError(f"{describe(task)}: lost after {RAY_RETRIES} retries ({type(err).__name__}: {reason})") from None


_READY: set[str] = set()  # the setups this Ray worker process has run


def _ray_call(setup: tuple, fn: Callable[..., Any], task: tuple) -> Any:
    """One task in a Ray worker, in the driver's folder (relative paths then mean what they mean there, as in
    a local pool's processes): the worker's set-up once (as a local pool's initializer), then the task."""
    init, initargs, folder = setup
    os.chdir(folder)
    if init is not None:
        key = hashlib.sha256(pickle.dumps((init, initargs))).hexdigest()
        if key not in _READY:
            init(*initargs)
            _READY.add(key)
    return fn(*task)
