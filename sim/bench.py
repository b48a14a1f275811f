"""Env overhead benchmark: policy steps per second of the env against bare physics.

    python -m sim.bench [--steps 450] [--envs 64] [--json]

Both loops run the same model from the same state with the same joint targets: the env is
stepped with an open-loop trot (a stand-in for a skill's motion) and the physics state it
started from is restored for the bare loop, which only sets ``ctrl`` and calls
``mj_step(model, data, nstep=4)`` on one core. The ratio is env time over bare time per
policy step, for the single gymnasium env and, per env, for the batched form on one thread.
``threaded_speedup`` is the batched env on ``threads`` threads (``sim.threads``: every core)
in steps per second over the bare loop's on one core. The robot standing still is reported
too: its physics is the cheapest there is, so it is the worst case for the ratio. Each
figure is the best of a few runs, as timing is.
"""

from __future__ import annotations

import argparse
import json
import time

import mujoco
import numpy as np
import torch

from sim import constants as c
from sim.core import SimConfig
from sim.env import QuadrupedEnv
from sim.gaits import open_loop_trot
from sim.threads import sim_threads
from sim.vec_env import BatchedQuadrupedEnv

BENCH_CONFIG = SimConfig(pushes=False)  # pushes would make the bare replay diverge


def _bare(pairs: list[tuple[mujoco.MjModel, mujoco.MjData]], states: list[np.ndarray],
          actions: np.ndarray) -> float:
    """Seconds to replay ``actions`` on every (model, data) from its saved state."""
    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    for (m, d), s in zip(pairs, states, strict=True):
        mujoco.mj_setState(m, d, s, spec)
    targets = c.DEFAULT_JOINT_POS + c.ACTION_SCALE * actions.astype(np.float64)
    start = time.perf_counter()
    for target in targets:
        for m, d in pairs:
            d.ctrl[:] = target
            mujoco.mj_step(m, d, nstep=c.SUBSTEPS)
    return time.perf_counter() - start


def _save(pairs: list[tuple[mujoco.MjModel, mujoco.MjData]]) -> list[np.ndarray]:
    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    states = []
    for m, d in pairs:
        s = np.zeros(mujoco.mj_stateSize(m, spec))
        mujoco.mj_getState(m, d, s, spec)
        states.append(s)
    return states


def bench_single(actions: np.ndarray) -> tuple[float, float]:
    """(env seconds, bare seconds) for ``actions`` on one env."""
    env = QuadrupedEnv(config=BENCH_CONFIG)
    env.reset(seed=0)
    pairs = [(env.sim.models[0], env.data)]
    states = _save(pairs)
    start = time.perf_counter()
    for a in actions:
        env.step(a)
    elapsed = time.perf_counter() - start
    return elapsed, _bare(pairs, states, actions)


def bench_batched(actions: np.ndarray, n: int, threads: int = 1) -> tuple[float, float]:
    """(env seconds, bare seconds) for ``actions`` on ``n`` batched envs stepped on
    ``threads`` threads (the bare loop on one)."""
    venv = BatchedQuadrupedEnv(n, config=BENCH_CONFIG, threads=threads)
    venv.reset()
    pairs = list(zip(venv.sim.models, venv.sim.datas, strict=True))
    states = _save(pairs)
    batch = torch.from_numpy(np.repeat(actions[:, None], n, axis=1))
    start = time.perf_counter()
    for a in batch:
        venv.step(a)
    elapsed = time.perf_counter() - start
    return elapsed, _bare(pairs, states, actions)


def best_of(repeats: int, measure, *args) -> tuple[float, float]:
    """The fastest of ``repeats`` runs of ``measure`` (least disturbed by other processes)."""
    runs = [measure(*args) for _ in range(repeats)]
    return min(r[0] for r in runs), min(r[1] for r in runs)


def run(steps: int = 450, envs: int = 64, repeats: int = 3,
        threads: int | None = None) -> dict[str, float]:
    """The benchmark's figures (steps below one 10 s episode, so no env resets), each the best
    of ``repeats`` runs; ``threads`` for the threaded batch (default: ``sim_threads()``)."""
    threads = threads or sim_threads()
    trot = open_loop_trot(steps)
    env_s, bare_s = best_of(repeats, bench_single, trot)
    still_env_s, still_bare_s = best_of(repeats, bench_single, np.zeros_like(trot))
    batch_env_s, batch_bare_s = best_of(repeats, bench_batched, trot, envs)
    threaded_env_s, _ = best_of(repeats, bench_batched, trot, envs, threads)
    return {
        "env_steps_per_s": steps / env_s,
        "physics_steps_per_s": steps / bare_s,
        "ratio": env_s / bare_s,
        "standing_ratio": still_env_s / still_bare_s,
        "batched_envs": envs,
        "batched_env_steps_per_s": steps * envs / batch_env_s,
        "batched_physics_steps_per_s": steps * envs / batch_bare_s,
        "batched_ratio": batch_env_s / batch_bare_s,
        "threads": threads,
        "threaded_env_steps_per_s": steps * envs / threaded_env_s,
        "threaded_speedup": batch_bare_s / threaded_env_s,
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=450, help="policy steps (< 500)")
    parser.add_argument("--envs", type=int, default=64, help="batched env count")
    parser.add_argument("--repeats", type=int, default=3, help="best of this many runs")
    parser.add_argument("--threads", type=int, help="threads of the threaded batch "
                        "(default: RSG_SIM_THREADS, else every core)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args(argv)
    figures = run(args.steps, args.envs, args.repeats, args.threads)
    if args.json:
        print(json.dumps(figures))
        return
    print(f"single env : {figures['env_steps_per_s']:8.0f} policy steps/s, bare physics "
          f"{figures['physics_steps_per_s']:8.0f}/s, ratio {figures['ratio']:.2f} "
          f"(standing still: {figures['standing_ratio']:.2f})")
    print(f"batched x{args.envs}: {figures['batched_env_steps_per_s']:8.0f} env "
          f"steps/s, bare physics {figures['batched_physics_steps_per_s']:8.0f}/s, "
          f"ratio {figures['batched_ratio']:.2f}")
    print(f"threaded x{figures['threads']}: {figures['threaded_env_steps_per_s']:8.0f} env "
          f"steps/s, {figures['threaded_speedup']:.2f} times bare physics on one core")


if __name__ == "__main__":
    main()
