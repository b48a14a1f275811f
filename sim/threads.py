"""The threads a batch of robots is stepped on (``sim.core.QuadrupedSim``), and the step.

MuJoCo's Python bindings release the GIL in ``mj_step``, so the robots of a batch, each with
its own ``MjModel`` and ``MjData``, step in parallel on threads of one process. By default a
batch uses every core the process may run on; a pool of P worker processes shares them out
(``share_cores(P)`` as its initializer), so that P processes of T threads never ask for more
than the cores there are. ``RSG_SIM_THREADS`` sets the count by hand.
"""

from __future__ import annotations

import itertools
import os
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from functools import cache

import mujoco
import numpy as np

from sim import constants as c

THREADS_ENV = "RSG_SIM_THREADS"
# A batch is cut into this many blocks per thread, each taken by whichever thread is free,
# so a thread whose robots step slower (contacts, a fall) does not hold the others back
BLOCKS_PER_THREAD = 4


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


def robot_blocks(robots: list[tuple], threads: int) -> list[list[tuple]]:
    """The robots (``step_robots``' tuples) cut into ``BLOCKS_PER_THREAD`` blocks per thread
    (one block on one thread)."""
    blocks = min(len(robots), threads * BLOCKS_PER_THREAD if threads > 1 else 1)
    bounds = np.linspace(0, len(robots), blocks + 1).round().astype(int)
    return [robots[a:b] for a, b in itertools.pairwise(bounds)]


def step_robots(blocks: list[list[tuple]], threads: int) -> None:
    """One policy step of the physics of every robot of ``blocks`` on ``threads`` threads,
    the caller's among them, each taking the next block when it is free; the same results
    as one after another (a robot's step reads and writes its own data only).

    A robot is (model, data, its ctrl, its sensordata, its target row, its sensor row of the
    batch's buffer): the target into ``ctrl``, ``SUBSTEPS`` calls of ``mj_step`` (which
    releases the GIL), the sensors out into the row."""
    queue = iter(blocks)  # shared: ``next`` on a list iterator runs under the GIL
    others = [pool(threads - 1).submit(_drain, queue) for _ in range(threads - 1)]
    _drain(queue)
    for future in others:
        future.result()


def _drain(blocks: Iterator[list[tuple]]) -> None:
    for robots in blocks:
        for mdl, d, ctrl, sensordata, target, row in robots:
            ctrl[:] = target
            mujoco.mj_step(mdl, d, nstep=c.SUBSTEPS)
            row[:] = sensordata
