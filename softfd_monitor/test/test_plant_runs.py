"""plant_runs.branches: each faulty run is the healthy run up to its onset and its own fault after it, whatever
the number of children running at once; `joined` puts the two together at the fork."""

import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor

from dataclasses import replace

import numpy as np

from softfd_sim import npz_io
import pytest

from softfd_monitor.demo import Plan
from softfd_monitor.plant_runs import PlantRun, branches, joined
from softfd_monitor.scenario import Scenario
from softfd_sim import reduced_model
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
    # the same healthy history up to the fork: the joined series is the healthy one before it, with no hole
    s = joined(healthy, faulty[0])
    n = np.searchsorted(healthy['t'], faulty[0]['t'][0] - 1e-9)
    np.testing.assert_array_equal(s['u'][:n], healthy['u'][:n])
    np.testing.assert_array_equal(s['t'][n:], faulty[0]['t'])
    np.testing.assert_allclose(np.diff(s['t']), 0.01, atol=1e-9)        # every step once
    assert s['t'][n - 1] >= FAULTS[0].onset - 1e-9                     # the step that ended at the onset is kept


def test_two_children_at_once_give_what_one_at_a_time_gives(runs):
    (h1, f1), (h2, f2) = runs[1], runs[2]
    np.testing.assert_array_equal(h1['y_true'], h2['y_true'])
    for a, b in zip(f1, f2):
        for key in ('u', 'y_true', 'p', 't_y', 'y'):
            np.testing.assert_array_equal(a[key], b[key])


def test_workers_must_be_a_positive_integer(tmp_path):
    with pytest.raises(ValueError, match='workers must be an integer >= 1'):
        branches(PLAN, 3, FAULTS, 0.1, tmp_path, workers=0)


def test_a_plan_with_a_reduced_model_steps_its_plant_and_its_scenarios_simulator_in_it(tmp_path):
    """Plan.reduced_model reaches every simulator the demo starts: the in-process runs (PlantRun) and fem_sim
    in its scenarios (the parameter on its command line, the path checked where the scenario is read)."""
    from softfd_monitor.ros_scenario import commands
    from softfd_sim import PROTOTYPE_REDUCED_MODEL
    plan = replace(Plan(), element_order=1, reduced_model='')       # the full FEM, linear tetrahedra
    full = PlantRun(plan, seed=0)
    snapshots = []
    for _ in range(12):
        full.step()
        snapshots.append(full.driver.sim.x.copy())
    path = tmp_path / 'trunk.reduced.npz'
    reduced_model.save(path, reduced_model.fit(full.driver.sim, np.array(snapshots), r=5, tol=1e-3))
    plan = replace(plan, reduced_model=str(path))
    run = PlantRun(plan, seed=0)
    assert run.driver.plant_model.startswith('reduced: r = 5, ') and run.driver.plant_model.endswith(str(path))
    for _ in range(12):
        run.step()
    # the program's first 0.12 s are in the fit's span: the reduced plant retraces the full one closely (to
    # 10 % of the motion: the reduction's error, and its step takes the chamber pressure at the step's end where
    # the full step takes it at its start, a step's worth of the pressure's rise apart: 5.4 % here; with the
    # damping's tangent assembled up to 10 steps before and updated by its secants, softfd_sim.reduced_trunk:
    # 9.7 %; up to 3 steps old without updates: 8.4 %)
    rise = np.ptp(np.array(full.series['y_true'])[:, :3], axis=0).max()
    assert np.abs(np.array(run.series['y_true'])[:, :3] - np.array(full.series['y_true'])[:, :3]).max() < 0.10 * rise
    doc = plan.scenario(seed=1, duration=5.0, model=None)
    assert (doc['element_order'], doc['reduced_model']) == (1, str(path))
    sc = Scenario.from_mapping(doc, tmp_path)
    argv = commands(sc, tmp_path)['fem_sim']
    assert argv[argv.index(f'reduced_model:={path}') - 1] == '-p' and 'element_order:=1' in argv
    assert 'reduced_model' not in replace(plan, reduced_model='').scenario(seed=1, duration=5.0, model=None)
    digest = npz_io.stored_hash(path)[:12]
    assert plan.plant_model() == f'prototype trunk, mesh default, linear tetrahedra, reduced model {digest}'
    assert replace(Plan(), reduced_model='').plant_model() == 'prototype trunk, mesh default, quadratic tetrahedra, full FEM'
    # the demo's own plant: the packaged converged trunk, on the legacy plant the full linear FEM
    doc = Plan().scenario(seed=1, duration=5.0, model=None)
    assert (doc['element_order'], doc['reduced_model']) == (2, str(PROTOTYPE_REDUCED_MODEL))
    assert Plan().on_legacy().plant_model() == 'legacy trunk, mesh default, linear tetrahedra, full FEM'
