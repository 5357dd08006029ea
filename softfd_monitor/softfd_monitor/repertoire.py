"""A repertoire of tasks run on a demo's plant in one process: training bags, POD snapshots, healthy runs.

Each run is `plant_runs.PlantRun` (fem_sim's simulator and mocap, mocap_state's estimator: the nodes' code)
on one task's input program (`softfd_identify.tasks`) from rest, in a worker process of its own (spawned:
the simulators' numba threads make forking unsafe), two at a time on this 2-core machine. A run keeps
PlantRun's series (``t``, ``u``, ``y_true``, ``p``, ``t_y``, ``y``) and, when asked, the full FEM state every
``snapshot_every`` steps (``q``, ``v``; ``q_rest``, ``ee_nodes``) for the POD (paper eq. 4).

`duration` says how long a task runs: a few of its input periods after the start from rest.
"""

from __future__ import annotations

import multiprocessing
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

SETTLE = 8.0                  # s from rest before a run is on its task's orbit (~3 chamber time constants)
HOLD_TIME = 30.0              # s a held pose runs
LONG = 60.0                   # s: a step sequence longer than this runs once, after SETTLE


def duration(task, periods: float, minimum: float = 40.0) -> float:
    """Sim s a task runs: ``periods`` input periods after the first, at least ``minimum``; a hold HOLD_TIME; a
    step sequence longer than LONG once, after SETTLE."""
    if not np.isfinite(task.period):
        return HOLD_TIME
    if task.period > LONG:
        return float(task.period + SETTLE)
    return float(max(minimum, task.period * (1 + periods)))


@dataclass(frozen=True)
class Job:
    """One run: the ``task`` (`Task`), mocap ``seed``, ``duration`` s, full state every ``snapshot_every``
    steps (0: none), written to ``path`` (.npz)."""

    task: object
    seed: int
    duration: float
    path: Path
    snapshot_every: int = 0


def run_task(plan, program: dict, seed: int, duration: float, snapshot_every: int = 0) -> dict:
    """The arrays of one run (module docstring)."""
    from softfd_monitor.plant_runs import PlantRun
    run = PlantRun(plan, seed, program)
    sim = run.driver.sim
    q, v, k = [], [], 0
    while run.time < duration - 1e-9:
        run.step()
        k += 1
        if snapshot_every and k % snapshot_every == 0:
            q.append(sim.x.reshape(-1).copy())
            v.append(sim.v.reshape(-1).copy())
    arrays = run.arrays()
    if snapshot_every:
        arrays.update(q=np.asarray(q), v=np.asarray(v), q_rest=sim.q_rest.reshape(-1), ee_nodes=sim.mesh.cap_top)
    return arrays


def _worker(plan, name: str, program: dict, seed: int, duration: float, snapshot_every: int, path: str) -> str:
    from softfd_sim.threads import single_threaded_blas
    single_threaded_blas()
    start = time.monotonic()
    arrays = run_task(plan, program, seed, duration, snapshot_every)
    tmp = Path(path).with_suffix('.partial.npz')
    np.savez(tmp, **arrays)
    tmp.replace(path)                           # a run interrupted half-way is never taken for a finished one
    wall = time.monotonic() - start
    return f'[repertoire] {name} (mocap seed {seed}): {duration:g} s in {wall:.0f} s ({duration / wall:.2f} sim s/s)'


def run_all(plan, jobs: list[Job], workers: int = 2, log=print) -> list[dict]:
    """Every job's arrays, in order: those whose file exists are read, the others simulated first."""
    todo = [j for j in jobs if not j.path.exists()]
    if todo:
        for j in todo:
            j.path.parent.mkdir(parents=True, exist_ok=True)
        with ProcessPoolExecutor(min(workers, len(todo)), mp_context=multiprocessing.get_context('spawn')) as pool:
            futures = [pool.submit(_worker, plan, j.task.name, j.task.program, j.seed, j.duration, j.snapshot_every,
                                   str(j.path)) for j in todo]
            for f in futures:
                log(f.result())
    return [dict(np.load(j.path)) for j in jobs]


def samples(run: dict, dt: float):
    """(u, y) `Samples` of a run: each command stamped at the start of the step (of dt s) it acted over, as
    fem_sim's lockstep applies a stamped command; the estimator's outputs."""
    from softfd_identify.training_data import Samples
    return Samples(run['t'] - dt, run['u']), Samples(run['t_y'], run['y'])
