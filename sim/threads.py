"""The threads a batch of robots is stepped on (``sim.core.QuadrupedSim``).

MuJoCo's Python bindings release the GIL in ``mj_step``, so the robots of a batch, each with
its own ``MjModel`` and ``MjData``, step in parallel on threads of one process. By default a
batch uses every core the process may run on; a pool of P worker processes shares them out
(``share_cores(P)`` as its initializer), so that P processes of T threads never ask for more
than the cores there are. ``RSG_SIM_THREADS`` sets the count by hand.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from functools import cache

THREADS_ENV = "RSG_SIM_THREADS"


def cores() -> int:
    """The cores this process may run on."""
    return len(os.sched_getaffinity(0))


def sim_threads() -> int:
    """Threads a batch steps on: ``RSG_SIM_THREADS`` when set, else ``cores()``."""
    value = os.environ.get(THREADS_ENV)
    if value is None:
        return cores()
    if not value.isdigit() or int(value) < 1:
        raise ValueError(f"{THREADS_ENV} is a whole number of threads >= 1, not {value!r}")
    return int(value)


def share_cores(processes: int) -> None:
    """In one of ``processes`` worker processes (a pool's initializer): its share of the
    cores, at least one thread, for the batches it steps."""
    os.environ[THREADS_ENV] = str(max(1, cores() // processes))


@cache
def pool(threads: int) -> ThreadPoolExecutor:
    """The process's pool of ``threads`` threads (at least one; made on first use, shared
    by its sims). A forked child makes its own: the parent's pool, copied without its
    threads, would take work and never run it."""
    return ThreadPoolExecutor(max(1, threads), thread_name_prefix="sim")


os.register_at_fork(after_in_child=pool.cache_clear)
