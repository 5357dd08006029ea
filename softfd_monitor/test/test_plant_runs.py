"""plant_runs.branches: each faulty run is the healthy run up to its onset and its own fault after it, whatever
the number of children running at once; `joined` puts the two together at the onset."""

import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest

from softfd_monitor.demo import Plan
from softfd_monitor.plant_runs import branches, joined
from softfd_sim.faults import SEGMENT_ALL, Fault, FaultType

PLAN = Plan().on_legacy()
FAULTS = [Fault(FaultType.TUBE_BLOCKED, 0, 1.0, 0.2), Fault(FaultType.SUPPLY_OVERVOLTAGE, SEGMENT_ALL, 1.5, 0.2),
          Fault(FaultType.SEGMENT_STUCK, 1, 1.0, 0.1)]


def quiet(line: str) -> None:
    pass


@pytest.fixture(scope='module')
def runs(tmp_path_factory):
    """In a fresh process with numba's workqueue threads, as every caller runs it (branches forks, which GNU
    OpenMP, started in this test process, does not survive)."""
    before = os.environ.get('NUMBA_THREADING_LAYER')
    os.environ['NUMBA_THREADING_LAYER'] = 'workqueue'          # inherited by the spawned process
    try:
        with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context('spawn')) as pool:
            return {w: pool.submit(branches, PLAN, 3, FAULTS, 0.15, tmp_path_factory.mktemp(f'w{w}'), quiet,
                                   w).result() for w in (1, 2)}
    finally:
        if before is None:
            del os.environ['NUMBA_THREADING_LAYER']
        else:
            os.environ['NUMBA_THREADING_LAYER'] = before


def test_each_branch_starts_at_its_onset_and_runs_for_after(runs):
    healthy, faulty = runs[2]
    assert healthy['t'][-1] == pytest.approx(0.2 + 0.15)           # the last onset + after
    for fault, run in zip(FAULTS, faulty):                          # in the order given, not by onset
        np.testing.assert_allclose(run['t'], fault.onset + 0.01 * np.arange(1, 16), atol=1e-9)
        assert run['p'].shape == (15, 3) and run['y_true'].shape == (15, 6)


def test_a_fault_changes_its_branch_and_only_after_its_onset(runs):
    healthy, faulty = runs[2]
    for fault, run in zip(FAULTS, faulty):
        i = np.searchsorted(healthy['t'], fault.onset + 0.01 - 1e-9)
        assert not np.allclose(run['p'], healthy['p'][i:i + 15], rtol=0, atol=1e-3)   # Pa: the fault acted
    # the same healthy history up to the onset: the joined series is the healthy one before it
    s = joined(healthy, faulty[0], FAULTS[0].onset)
    n = np.searchsorted(healthy['t'], FAULTS[0].onset - 1e-9)
    np.testing.assert_array_equal(s['u'][:n], healthy['u'][:n])
    np.testing.assert_array_equal(s['t'][n:], faulty[0]['t'])


def test_two_children_at_once_give_what_one_at_a_time_gives(runs):
    (h1, f1), (h2, f2) = runs[1], runs[2]
    np.testing.assert_array_equal(h1['y_true'], h2['y_true'])
    for a, b in zip(f1, f2):
        for key in ('u', 'y_true', 'p', 't_y', 'y'):
            np.testing.assert_array_equal(a[key], b[key])


def test_workers_must_be_a_positive_integer(tmp_path):
    with pytest.raises(ValueError, match='workers must be an integer >= 1'):
        branches(PLAN, 3, FAULTS, 0.1, tmp_path, workers=0)
