"""Fault definitions and their schedule in simulated time."""

import numpy as np
import pytest

from softfd_sim.faults import SEGMENT_ALL, Fault, FaultSchedule, FaultType, parse_faults


def test_defaults_fill_in_and_overvoltage_acts_on_all_segments():
    f = Fault(FaultType.SUPPLY_OVERVOLTAGE, segment=1).validated()
    assert (f.magnitude, f.segment) == (1.5, SEGMENT_ALL)
    assert Fault('tube_blocked', segment=2).validated().magnitude == 1.0


@pytest.mark.parametrize('fault, message', [
    (Fault(FaultType.TUBE_BLOCKED, segment=3), 'needs segment 0, 1 or 2'),
    (Fault(FaultType.SEGMENT_STUCK, segment=SEGMENT_ALL), 'needs segment 0, 1 or 2'),
    (Fault(FaultType.TUBE_BLOCKED, segment=0, magnitude=1.5), r'magnitude must be in \(0, 1\]'),
    (Fault(FaultType.SUPPLY_OVERVOLTAGE, magnitude=-1), r'supply voltage factor must be in \(0, 3\]'),
    (Fault(FaultType.NONE), 'cannot be injected'),
    (Fault('melted', segment=0), 'unknown fault type'),
    (Fault(FaultType.TUBE_BLOCKED, segment=0, onset=float('nan')), 'must be finite'),
])
def test_invalid_faults_are_rejected_with_the_reason(fault, message):
    with pytest.raises(ValueError, match=message):
        fault.validated()


def test_schedule_activates_at_onset_and_clears_by_type_and_segment():
    s = FaultSchedule()
    s.inject(Fault(FaultType.TUBE_BLOCKED, segment=0, onset=2.0), now=0.0)
    s.inject(Fault(FaultType.SUPPLY_OVERVOLTAGE, onset=1.0), now=0.0)
    assert s.advance(0.5) == [] and s.supply_factor() == 1.0
    assert [f.type for f in s.advance(1.0)] == [FaultType.SUPPLY_OVERVOLTAGE]
    assert s.supply_factor() == 1.5 and not s.blocked().any()
    s.advance(2.0)
    np.testing.assert_array_equal(s.blocked(), [1.0, 0.0, 0.0])
    assert s.clear(FaultType.TUBE_BLOCKED, segment=1) == []
    assert len(s.clear(FaultType.TUBE_BLOCKED, segment=0)) == 1
    assert len(s.clear()) == 1 and not s.active and not s.pending


def test_fault_with_past_onset_starts_now():
    s = FaultSchedule()
    f = s.inject(Fault(FaultType.SEGMENT_STUCK, segment=1, onset=0.0), now=3.25)
    assert f.onset == 3.25
    assert list(s.stuck()) == [] and s.advance(3.25) and list(s.stuck()) == [1]


def test_scenario_fault_lists_parse_with_defaults():
    faults = parse_faults([{'type': 'tube_blocked', 'segment': 1, 'at': 12.5},
                           {'type': 'supply_overvoltage', 'at': 3.0},
                           {'type': 2, 'segment': 0, 'magnitude': 0.5, 'at': 0.0}])
    assert [(f.type, f.segment, f.magnitude, f.onset) for f in faults] == [
        (FaultType.TUBE_BLOCKED, 1, 1.0, 12.5), (FaultType.SUPPLY_OVERVOLTAGE, SEGMENT_ALL, 1.5, 3.0),
        (FaultType.SEGMENT_STUCK, 0, 0.5, 0.0)]
    assert parse_faults(None) == []


@pytest.mark.parametrize('entries, message', [
    ([{'type': 'tube_blocked', 'segment': 0, 'at': 1.0, 'when': 2}], r'faults\[0\]: unknown key\(s\) when'),
    ([{'type': 'tube_blocked', 'segment': 0}], r'faults\[0\]: needs type and at'),
    ([{'type': 'leak', 'segment': 0, 'at': 1.0}], r'faults\[0\]: unknown fault type'),
    ([{'type': 'segment_stuck', 'at': 1.0}], r'faults\[0\]: segment_stuck needs segment 0, 1 or 2'),
    ([{'type': 'tube_blocked', 'segment': 0, 'at': -1.0}], r'onset >= 0'),
    ({'type': 'tube_blocked'}, 'faults must be a list'),
])
def test_bad_fault_lists_name_the_entry_and_key(entries, message):
    with pytest.raises(ValueError, match=message):
        parse_faults(entries)
