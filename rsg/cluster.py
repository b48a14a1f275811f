"""Where the embarrassingly parallel work runs: local worker processes, or a Ray cluster.

``worker_pool`` is a ``concurrent.futures.Executor`` either way, so a caller submits the same
units of work (a skill's build, a skill's report, a batch of episodes) and writes their
results itself, in the driver: a build that stops anywhere resumes from what was written.

* Local: ``workers`` processes, each stepping its batches on its share of the cores
  (``sim.threads.share_cores``), the caller's initializer run once in each.
* Ray (``ray_address`` given; the optional extra ``rsg-a1[ray]``): ``ray.init(address=...)``,
  an empty address for Ray's own choice (``RAY_ADDRESS``, else the cluster this machine last
  started, else a new local one). A task takes one CPU and steps on one thread; the caller's
  initializer runs once in each Ray worker process, before its first task; a task whose
  worker process dies is run again (``RAY_RETRIES``). Every node needs this package
  installed at the driver's version (``docs/design.md``, "Running on a Ray cluster").
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import Executor, Future, ProcessPoolExecutor
from multiprocessing import get_context
from typing import Any

from rsg.errors import UserError
from sim.threads import THREADS_ENV, share_cores

RAY_RETRIES = 3  # runs of a task whose worker process died, beyond the first
Start = tuple[Callable[..., None] | None, tuple]  # a worker's initializer and its arguments


def worker_pool(workers: int, ray_address: str | None = None,
                initializer: Callable[..., None] | None = None, initargs: tuple = (),
                spawn: bool = False) -> Executor:
    """``workers`` local processes (``spawn``: started fresh, not forked, as a process that
    has rendered needs), or the Ray cluster at ``ray_address`` ("" for Ray's choice)."""
    if ray_address is not None:
        return RayExecutor(ray_address, (initializer, initargs))
    return ProcessPoolExecutor(workers, mp_context=get_context("spawn") if spawn else None,
                               initializer=_start_local,
                               initargs=(workers, (initializer, initargs)))


def _start_local(workers: int, start: Start) -> None:
    share_cores(workers)
    _start(start)


_started: Start | None = None  # this worker process's initializer, once run


def _start(start: Start) -> None:
    """Run a worker's initializer, once per process and initializer."""
    global _started
    initializer, initargs = start
    if initializer is not None and _started != start:
        initializer(*initargs)
    _started = start


def _run_task(start: Start, fn: Callable[..., Any], args: tuple, kwargs: dict) -> Any:
    """A Ray task: the worker's initializer (first time only), then ``fn``."""
    _start(start)
    return fn(*args, **kwargs)


def _run_chunk(fn: Callable[..., Any], items: list[tuple]) -> list:
    return [fn(*item) for item in items]


def import_ray() -> Any:
    """The ``ray`` module, or a ``UserError`` naming the extra that installs it."""
    try:
        import ray
    except ImportError as err:
        raise UserError("--ray needs Ray: pip install 'rsg-a1[ray]'") from err
    return ray


class RayExecutor(Executor):
    """Tasks on a Ray cluster (module docstring). Connects on creation; ``shutdown``
    disconnects (and stops a local cluster it started)."""

    def __init__(self, address: str, start: Start = (None, ())) -> None:
        self._ray = import_ray()
        self._owned = not self._ray.is_initialized()
        if self._owned:
            self._ray.init(address=address or None, logging_level="warning",
                           runtime_env={"env_vars": {THREADS_ENV: "1"}})
        self._task = self._ray.remote(num_cpus=1, max_retries=RAY_RETRIES)(_run_task)
        self._start = start

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> Future:
        return self._task.remote(self._start, fn, args, kwargs).future()

    def map(self, fn: Callable[..., Any], *iterables: Iterable, timeout: float | None = None,
            chunksize: int = 1) -> Iterator:
        """Results in order, ``chunksize`` items a task (one worker serves a chunk)."""
        items = list(zip(*iterables, strict=True))
        futures = [self.submit(_run_chunk, fn, items[i:i + chunksize])
                   for i in range(0, len(items), chunksize)]
        return (result for future in futures for result in future.result(timeout))

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        if self._owned and self._ray.is_initialized():
            self._ray.shutdown()
