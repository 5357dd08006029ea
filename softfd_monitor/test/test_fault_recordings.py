"""fault_recordings: a folder of labelled fault bags is added to, never overwritten."""

import pytest

from softfd_monitor.demo import Plan
from softfd_monitor.fault_recordings import main, record


def test_a_bag_of_the_same_mode_and_onset_is_refused_before_any_simulation(tmp_path):
    (tmp_path / 'tube_blocked_1_at_14.50').mkdir()          # a bag an earlier run wrote (another seed, say)
    with pytest.raises(ValueError, match=r'tube_blocked_1_at_14\.50 .*would be written twice'):
        record(Plan.quick(), tmp_path, [14.5], 4.0, seed=8)
    with pytest.raises(ValueError, match=r'segment_stuck_0_at_14\.50.*would be written twice'):
        record(Plan.quick(), tmp_path / 'new', [14.5, 14.5], 4.0, seed=8)
    assert sorted(p.name for p in tmp_path.iterdir()) == ['tube_blocked_1_at_14.50']   # nothing else written


def test_the_cli_says_why_and_exits_2(tmp_path, capsys):
    (tmp_path / 'demo').mkdir()
    (tmp_path / 'demo' / 'demo.json').write_text('{"plan": {}}')
    (tmp_path / 'bags' / 'supply_overvoltage_at_20.00').mkdir(parents=True)
    assert main(['--demo', str(tmp_path / 'demo'), '--output', str(tmp_path / 'bags'), '--onsets', '20']) == 2
    assert 'supply_overvoltage_at_20.00 would be written twice' in capsys.readouterr().err


def _fault_runs(folder):
    import os
    os.environ.setdefault('NUMBA_THREADING_LAYER', 'workqueue')    # branches forks (GNU OpenMP would not survive)
    from softfd_identify.tasks import hold, orbit
    from softfd_monitor.fault_recordings import fault_runs
    tasks = [hold('valves_closed', 0.0), orbit('moving', 4.0, 1.0, 0.5, 0.0)]
    return fault_runs(Plan(), tasks, folder, 1.0, 1, 2.0, log=lambda line: None)


@pytest.mark.slow
def test_a_fault_the_tip_never_shows_is_told_apart_from_one_it_shows(tmp_path):
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor
    from softfd_monitor.fault_recordings import BANK_MODES, UNSEEN
    with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context('spawn')) as pool:
        runs = pool.submit(_fault_runs, tmp_path).result()
    # valves closed at rest (u = 0 in the dead band, ambient air): a blocked tube, a raised supply and a segment
    # held where it rests change nothing the tip shows
    closed = runs['valves_closed']
    assert [r.mode for r in closed] == BANK_MODES
    assert all(not r.observable and r.tip_effect < 1e-6 for r in closed)
    # the full-range orbit: every mode moves the tip away from the healthy run's within a second
    assert all(r.observable and r.tip_effect > 10 * UNSEEN for r in runs['moving'])
