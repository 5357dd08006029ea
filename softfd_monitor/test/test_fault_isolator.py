"""Isolation on models whose answer is known: x' = g u, y = x (C_r = I), each fault mode a change of g that the
bank's model of it has exactly. The plant switches from healthy to a fault mid-run; the detector alarms and
the isolator must name the mode, in time, by the stated rule; a fault the bank does not hold is unknown."""

import numpy as np
import pytest

from softfd_monitor.fault_detector import DetectorConfig, FaultDetector
from softfd_monitor.fault_isolator import HEALTHY, FaultIsolator, IsolatorConfig

DT, ONSET = 0.01, 6.0
G = np.array([[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0], [0.5, -0.5, 0], [0, 0.5, -0.5], [-0.5, 0, 0.5]]) * 1e-2


class LinearModel:
    """x' = g u on the reduced state, y = x."""

    C_r, y_ref, m = np.eye(6), np.zeros(6), 3

    def __init__(self, g):
        self.g = np.asarray(g, float)

    def f_g(self, x):
        return np.zeros(6), self.g


def blocked(k, fraction=1.0):
    g = G.copy()
    g[:, k] *= 1.0 - fraction           # the chamber k takes no air: u_k acts on nothing
    return g


BANK = [(HEALTHY, LinearModel(G))] + [(('tube_blocked', k), LinearModel(blocked(k))) for k in range(3)] + \
       [(('supply_overvoltage', None), LinearModel(1.4 * G))]


def u_of(t):
    return np.array([np.sin(2.0 * t), np.sin(1.3 * t + 1.0), np.sin(0.7 * t + 2.0)])


def run(g_fault, duration=12.0, noise=2e-6, seed=0, config=IsolatorConfig(), bank=BANK, pressures=False,
        pressure_gain=5e3):
    """The plant x' = g u (G before ONSET, g_fault after; or g_fault(t) if it is a function), sampled every DT
    with noise; the detector with the bank's isolator; with ``pressures``, chamber pressures
    p' = pressure_gain u (Pa) reported each sample. Returns the detector."""
    rng = np.random.default_rng(seed)
    det_config = DetectorConfig(thresholds=(4e-5,) * 6, window_length=1.0, observer_gain=8.0, warmup=3.0)
    isolator = FaultIsolator(bank, det_config.thresholds, det_config.observer_gain, config)
    det = FaultDetector(LinearModel(G), det_config, isolator)
    x, p = np.zeros(6), np.zeros(3)
    for k in range(int(round(duration / DT))):
        t = k * DT
        u = u_of(t)
        det.command(t, u)
        if pressures:
            det.pressure(t, p)
        det.sample(t, x + noise * rng.standard_normal(6))
        x = x + DT * ((g_fault(t) if callable(g_fault) else G if t < ONSET else g_fault) @ u)
        p = p + DT * pressure_gain * u
    return det


@pytest.mark.parametrize('mode, g', [(('tube_blocked', 0), blocked(0)), (('tube_blocked', 2), blocked(2)),
                                     (('supply_overvoltage', None), 1.4 * G)])
def test_the_bank_names_the_fault_by_the_rule_and_in_time(mode, g):
    det = run(g)
    (alarm,) = det.alarms
    assert ONSET < alarm.t_d < ONSET + 1.0                       # (when depends on u at the onset)
    (diagnosis,) = det.isolator.diagnoses
    assert diagnosis.mode == mode and diagnosis.alarm_id == alarm.alarm_id
    # answered once the same mode had led by the margin for `hold` s, within the deadline
    config = det.isolator.config
    assert alarm.t_d + config.hold - 1e-9 <= diagnosis.at <= alarm.t_d + config.deadline
    best = det.isolator.modes.index(mode)
    others = np.delete(diagnosis.scores, best)
    assert diagnosis.scores[best] * config.margin <= others.min() and diagnosis.scores[best] <= config.accept
    assert diagnosis.ratio == pytest.approx(others.min() / diagnosis.scores[best])
    assert f'isolated: {mode[0]}' in diagnosis.message


def test_a_fault_the_bank_does_not_hold_is_unknown():
    det = run(blocked(1, fraction=0.5))             # half blocked: between the healthy and the blocked model
    (alarm,) = det.alarms
    (diagnosis,) = det.isolator.diagnoses
    assert diagnosis.mode is None and alarm.t_d <= diagnosis.at <= alarm.t_d + 3.0 + DT
    assert 'not isolated' in diagnosis.message


def intermittent(k, pause, resume):
    """Tube k blocked from ONSET on, except from ``pause`` to ``resume`` s (as a blocked tube looks healthy
    while its pump idles)."""
    return lambda t: G if t < ONSET or pause <= t < resume else blocked(k)


def test_data_that_look_healthy_for_a_while_after_the_alarm_do_not_end_the_decision():
    # the fault pauses 0.5 s after its onset (just after the alarm) for 1 s: the healthy model leads for
    # longer than `hold` and the decision goes on; the fault shows again and is named
    det = run(intermittent(0, ONSET + 0.5, ONSET + 1.5), duration=14.0)
    (alarm,) = det.alarms
    (diagnosis,) = det.isolator.diagnoses
    assert alarm.t_d < ONSET + 0.5 and diagnosis.mode == ('tube_blocked', 0)
    assert ONSET + 1.5 + det.isolator.config.hold <= diagnosis.at <= alarm.t_d + 3.0 + 1e-9
    # a fault that has passed for good: unknown, at the deadline, because the healthy model explains the data
    det = run(intermittent(0, ONSET + 0.5, np.inf), duration=14.0)
    (alarm,) = det.alarms
    (diagnosis,) = det.isolator.diagnoses
    assert diagnosis.mode is None and diagnosis.at == pytest.approx(alarm.t_d + 3.0, abs=DT)
    assert diagnosis.reason == 'the healthy model explains the data best'


def test_no_alarm_no_diagnosis_and_a_rearm_before_the_answer_cancels_it():
    healthy = run(G)
    assert not healthy.alarms and not healthy.isolator.diagnoses and not healthy.isolator.deciding
    det = run(blocked(0), duration=ONSET + 0.4)      # alarmed, still deciding
    assert det.alarms and det.isolator.deciding and not det.isolator.diagnoses
    det.rearm()
    assert not det.isolator.deciding


def test_wrong_banks_and_parameters_are_refused():
    with pytest.raises(ValueError, match='healthy one among them'):
        FaultIsolator(BANK[1:], (1.0,) * 6, 8.0)
    with pytest.raises(ValueError, match='distinct modes'):
        FaultIsolator(BANK + BANK[1:2], (1.0,) * 6, 8.0)
    with pytest.raises(ValueError, match='margin'):
        IsolatorConfig(margin=0.9).validate()
    with pytest.raises(ValueError, match='hold'):
        IsolatorConfig(hold=3.0, deadline=3.0).validate()


def test_a_type_whose_segments_look_alike_is_answered_without_its_segment_at_the_deadline():
    """Two models of one type that explain the data equally (as a stuck segment that holds the whole cap):
    the type leads, its segment never does: the type alone, at the deadline."""
    alike = [(HEALTHY, LinearModel(G)), (('tube_blocked', 0), LinearModel(blocked(0))),
             (('tube_blocked', 1), LinearModel(blocked(0))), (('supply_overvoltage', None), LinearModel(1.4 * G))]
    det = run(blocked(0), bank=alike)
    (alarm,) = det.alarms
    (diagnosis,) = det.isolator.diagnoses
    assert diagnosis.mode == ('tube_blocked', None) and diagnosis.at == pytest.approx(alarm.t_d + 3.0, abs=DT)
    assert diagnosis.ratio >= 1.5
    assert 'tube_blocked (its segment not told apart: the models of its segments explain the data alike)' in diagnosis.message


def stuck(k):
    """Holding segment k holds the cap: the tip moves little, and chamber k not at all."""
    g = 0.05 * G
    g[:, k] = 0.0
    return g


ALIKE_STUCK = [(HEALTHY, LinearModel(G))] + [(('segment_stuck', k), LinearModel(0.05 * G)) for k in range(3)] + \
              [(('supply_overvoltage', None), LinearModel(1.4 * G))]


@pytest.mark.parametrize('held', [0, 2])
def test_a_stuck_segment_is_named_by_the_chamber_pressures_where_they_are_reported(held):
    """The bank's stuck models explain the run alike (the segment is not in them); the chamber pressures
    (p' = 5 kPa/s x u: what the pumps do) tell it: chamber ``held`` no longer moves the tip."""
    without = run(stuck(held), bank=ALIKE_STUCK)
    (diagnosis,) = without.isolator.diagnoses
    assert diagnosis.mode == ('segment_stuck', None) and diagnosis.evidence == 'bank'
    det = run(stuck(held), bank=ALIKE_STUCK, pressures=True)
    (alarm,) = det.alarms
    (diagnosis,) = det.isolator.diagnoses
    assert diagnosis.mode == ('segment_stuck', held) and diagnosis.evidence == 'chamber_pressure'
    assert diagnosis.at == pytest.approx(alarm.t_d + 3.0, abs=DT) and diagnosis.ratio > 10
    assert f'segment_stuck on segment {held}, 3.00 s after detection (from the chamber pressures' in diagnosis.message


def test_a_segment_released_before_the_deadline_is_not_judged_on_the_free_motion_after_it():
    """Segment 1 held from ONSET, released 2 s later: the pressures are fitted on the data while the stuck
    type led, so the free columns' motion after the release does not name a wrong segment."""
    det = run(lambda t: stuck(1) if ONSET <= t < ONSET + 2.0 else G, bank=ALIKE_STUCK, pressures=True)
    (alarm,) = det.alarms
    (diagnosis,) = det.isolator.diagnoses
    assert diagnosis.mode[0] == 'segment_stuck' and diagnosis.mode[1] in (None, 1)
    assert diagnosis.at == pytest.approx(alarm.t_d + 3.0, abs=DT)


def test_pressures_that_cannot_tell_leave_the_type_alone_and_bad_pressures_are_refused():
    det = run(stuck(1), bank=ALIKE_STUCK, pressures=True, pressure_gain=0.0)     # the pressures stand still
    (diagnosis,) = det.isolator.diagnoses
    assert diagnosis.mode == ('segment_stuck', None)
    assert diagnosis.reason == 'the chamber pressures did not tell: chamber 0 pressure swung by 0 Pa, less than 2000'
    assert f'(its segment not told apart: {diagnosis.reason})' in diagnosis.message
    assert det.pressure(1.0, [np.nan, 0.0, 0.0]) == 'pressures must be 3 finite values with a finite stamp'
    assert det.pressure(1.0, [0.0, 0.0]) is not None
    assert det.pressure(0.5, [0.0, 0.0, 0.0]).startswith('stamped 0.500 s, not after the last pressures')
    assert det.counters.rejected_pressures == 3
