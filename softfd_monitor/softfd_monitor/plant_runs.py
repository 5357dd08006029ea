"""A demo's plant in one process, with faulty runs forked off a healthy one at their onsets.

`PlantRun` steps what the nodes run, in one loop: fem_sim's simulator and mocap model (`SimDriver`), and
mocap_state's estimator (`EndEffectorEstimator`), on a demo's input program (its `Plan`), and keeps the
series: commands u as applied, the true outputs, the chamber pressures, and the estimated y with their stamps.

`branches` runs one healthy run and, at each fault's onset, forks the process (``os.fork``): the child
takes the simulator's state with it, injects the fault and runs on for ``after`` s, so every faulty
run shares the healthy run's history up to its onset exactly (two children at a time, the parent waiting:
two cores). Used by `bench/fd_onsets.py` (detection delay against the onset), `fault_recordings` (the
fault bags a model bank is trained on) and `bench/fd_isolation.py` (the bank's confusion matrix).
"""

from __future__ import annotations

import os
import time
import traceback
from pathlib import Path

import numpy as np

from softfd_monitor.demo import Plan
from softfd_monitor.end_effector import EndEffectorEstimator, EstimatorConfig
from softfd_sim.faults import Fault
from softfd_sim.input_program import InputProgram
from softfd_sim.sim_driver import MARKER_LABELS, SimDriver
from softfd_sim.threads import single_threaded_blas
from softfd_sim.trunk import DEFAULT_MARKERS

FIELDS = ('t', 'u', 'y_true', 'p', 't_y', 'y')


class PlantRun:
    """The simulator, mocap and mocap_state's estimator stepped together; the series they produced:
    ``t`` (n,) step ends, ``u`` (n, m) the command applied over the step ending at t, ``y_true`` (n, 6),
    ``p`` (n, 3) the chambers' gauge pressures at t (Pa), ``t_y`` (k,) and ``y`` (k, 6) the estimator's stamps
    and outputs (SI). ``program``: the input-program mapping it runs (default: the plan's own)."""

    def __init__(self, plan: Plan, seed: int, program: dict | None = None):
        self.driver = SimDriver(plan.driver_config(seed))
        self.estimator = EndEffectorEstimator(EstimatorConfig(template=DEFAULT_MARKERS,
                                                              velocity_window=plan.velocity_window))
        self.program = InputProgram.from_mapping(plan.program() if program is None else program)
        self.clear()

    def clear(self) -> None:
        self.series = {k: [] for k in FIELDS}

    @property
    def time(self) -> float:
        return self.driver.sim.time

    def step(self) -> None:
        self.driver.command(self.program(self.time))
        r = self.driver.step()
        s = self.series
        s['t'].append(r.time)
        s['u'].append(r.u_applied)
        s['y_true'].append(r.y)
        s['p'].append(r.pressure)
        for stamp, y in self.estimator.outputs(r.frames, MARKER_LABELS):
            s['t_y'].append(stamp)
            s['y'].append(y)

    def arrays(self) -> dict:
        return {k: np.asarray(v, float) for k, v in self.series.items()}


def _reap(children: set, keep: int) -> None:
    """Wait until at most ``keep`` of the ``children`` (pids) still run."""
    while len(children) > keep:
        for pid in list(children):
            if os.waitpid(pid, os.WNOHANG)[0]:
                children.discard(pid)
        if len(children) > keep:
            time.sleep(0.02)


def branches(plan: Plan, seed: int, faults: list[Fault], after: float, folder: Path,
             log=print, workers: int = 2, program: dict | None = None) -> tuple[dict, list[dict]]:
    """The healthy run (up to the last onset + ``after``) and, per fault (its ``onset`` in sim s), the
    faulty run's series from its onset on, ``after`` s long; ``folder`` holds the children's results.
    At most ``workers`` children run at once (the parent waits for one to end before forking the next, so
    it mostly sleeps: 2 on this 2-core machine); ``program``: the input-program mapping (default the plan's).
    BLAS is limited to one thread in this process and its
    children (`softfd_sim.threads`): they only run simulators, side by side."""
    if not (isinstance(workers, int) and workers >= 1):
        raise ValueError(f'workers must be an integer >= 1, got {workers!r}')
    single_threaded_blas()
    faults = sorted(enumerate(faults), key=lambda item: item[1].onset)
    run = PlantRun(plan, seed, program)
    end = faults[-1][1].onset + after
    children, k, start = set(), 0, time.monotonic()
    paths = {}
    while run.time < end - 1e-9:
        while k < len(faults) and run.time >= faults[k][1].onset - 1e-9:
            index, fault = faults[k]
            _reap(children, workers - 1)
            path = folder / f'branch_{index}.npz'
            child = os.fork()
            if child == 0:                     # the faulty branch: same state, the fault from now on
                code = 1
                try:
                    run.driver.sim.inject_fault(Fault(fault.type, fault.segment, fault.magnitude, run.time))
                    run.clear()
                    stop = run.time + after
                    while run.time < stop - 1e-9:
                        run.step()
                    np.savez(path, **run.arrays())
                    code = 0
                except BaseException:
                    traceback.print_exc()      # the parent only sees the file missing
                finally:
                    os._exit(code)
            children.add(child)
            paths[index] = path
            k += 1
            log(f'[plant_runs] {fault.type.name.lower()} at {fault.onset:.2f} s branched ({k}/{len(faults)}), '
                f'{run.time / (time.monotonic() - start):.2f} sim s/s')
        run.step()
    _reap(children, 0)
    missing = [i for i, p in paths.items() if not p.exists()]
    if missing:
        raise RuntimeError(f'fault branches {missing} did not finish (a child process failed)')
    return run.arrays(), [dict(np.load(paths[i])) for i in range(len(faults))]


def joined(healthy: dict, branch: dict) -> dict:
    """The healthy series up to the branch's fork, then the branch's (``t``, ``u``, ``t_y``, ``y``, and ``p``
    where both have it): every healthy sample stamped before the branch's first (the fork comes at the first
    step end at or after the onset, so the healthy step that ended there is the last before the fault; cut at the
    onset, it was lost: a 20 ms hole in the commands at every fork)."""
    i = np.searchsorted(healthy['t'], branch['t'][0] - 1e-9)
    j = np.searchsorted(healthy['t_y'], branch['t_y'][0] - 1e-9) if len(branch['t_y']) else len(healthy['t_y'])
    return {'t': np.r_[healthy['t'][:i], branch['t']], 'u': np.vstack([healthy['u'][:i], branch['u']]),
            't_y': np.r_[healthy['t_y'][:j], branch['t_y']], 'y': np.vstack([healthy['y'][:j], branch['y']]),
            **({'p': np.vstack([healthy['p'][:i], branch['p']])} if 'p' in healthy and 'p' in branch else {})}
