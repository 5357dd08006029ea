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
