"""Fault detection end to end in one process: the FEM simulator, POD, deterministic learning on a healthy run,
thresholds from healthy runs, then the three fault modes of the paper detected after their onset and a
healthy run with no alarm (issue #7). y is measured as on the robot: the tip position with the noise of a good
mocap system (10 um per sample, 22 um per marker over 5 markers) and the velocity from it by mocap_state's
window estimator (0.2 s: the velocity noise must stay well below the axial velocity, see BENCHMARKS.md)."""

from dataclasses import replace

import numpy as np
import pytest

from softfd_identify.pod import PODBasis
from softfd_identify.trainer import TrainConfig, Trainer
from softfd_identify.training_data import Samples, Series
from softfd_monitor.calibrate import calibrate
from softfd_monitor.fault_detector import FAULT, MONITORING, DetectorConfig, FaultDetector
from softfd_monitor.velocity_estimator import WindowVelocity
from softfd_sim import snapshots
from softfd_sim.faults import Fault, FaultType
from softfd_sim.input_program import InputProgram
from softfd_sim.threads import single_threaded_blas
from softfd_sim.trunk import TrunkSimulator

pytestmark = pytest.mark.slow          # pytest.ini: node processes or long simulations

PERIOD, ONSET, DURATION = 4.0, 10.0, 16.0
POSITION_NOISE, VELOCITY_WINDOW = 1e-5, 0.2     # m per sample, s
PROGRAM = InputProgram.from_mapping({'type': 'sine', 'amplitude': [0.6] * 3, 'offset': [0.0] * 3,
                                     'period': [PERIOD] * 3, 'phase': [0.0, 2.0944, 4.1888]})
CONFIG = DetectorConfig(warmup=6.0)              # past the first period (the start from rest is not trained)


def run(duration, fault=None):
    sim = TrunkSimulator('default', dt=0.01)
    if fault is not None:
        sim.inject_fault(fault)
    return snapshots.record(sim, PROGRAM, duration, 1, None)


def measured(arrays, seed):
    """(u, y) as recorded: noisy positions, velocities estimated from them (the first window dropped)."""
    t = arrays['t']
    p = arrays['y'][:, :3] + np.random.default_rng(seed).normal(0, POSITION_NOISE, (len(t), 3))
    estimator = WindowVelocity(VELOCITY_WINDOW, min_samples=int(VELOCITY_WINDOW / 0.01))
    v = np.array([estimator.add(tk, pk)[0] for tk, pk in zip(t, p)])
    keep = t >= t[0] + VELOCITY_WINDOW
    return Samples(t, arrays['u']), Samples(t[keep], np.hstack([p, v])[keep])


@pytest.fixture(scope='module')
def trained():
    single_threaded_blas()
    train = run(4 * PERIOD)
    basis = PODBasis.fit(train['q'], train['v'], train['q_rest'], train['ee_nodes'])
    u, y = measured(train, seed=100)
    held = u.values[np.searchsorted(u.t, y.t)]
    series = Series(y.t, held, y.values, None, 'training run').after(PERIOD)
    model = Trainer(basis, TrainConfig(passes=12), threads=1).fit([series]).model()
    healthy = run(DURATION)
    report = calibrate(model, [measured(healthy, seed) for seed in (1, 2)], CONFIG, margin=1.5, rule='margin')
    return model, healthy, replace(CONFIG, thresholds=tuple(report['thresholds'])), report


def detect(model, config, arrays, seed):
    detector = FaultDetector(model, config)
    statuses = detector.run(*measured(arrays, seed))
    return detector.alarms, statuses


def test_a_healthy_run_raises_no_alarm(trained):
    model, healthy, config, report = trained
    alarms, statuses = detect(model, config, healthy, seed=3)      # noise not seen in calibration
    assert not alarms
    peak = np.max([s.residual for s in statuses if s.state == MONITORING], axis=0)
    assert np.all(peak < np.asarray(config.thresholds))
    assert min(report['leave_one_out_margin']) > 1.0


@pytest.mark.parametrize('kind, segment', [(FaultType.TUBE_BLOCKED, 0), (FaultType.SEGMENT_STUCK, 0),
                                           (FaultType.SUPPLY_OVERVOLTAGE, 255)])
def test_each_fault_mode_is_detected_after_its_onset(trained, kind, segment):
    model, _, config, _ = trained
    faulty = run(DURATION, Fault(kind, segment, 0.0, ONSET))
    alarms, statuses = detect(model, config, faulty, seed=4)
    assert alarms, f'{kind.name} not detected; peak residual/threshold ' \
        f'{np.max([s.residual for s in statuses if s.t > ONSET], axis=0) / np.asarray(config.thresholds)}'
    assert ONSET < alarms[0].t_d < DURATION
    print(f'{kind.name}: detected {alarms[0].t_d - ONSET:.2f} s after the onset on {alarms[0].channels}')
    assert len(alarms) == 1 and statuses[-1].state == FAULT


def cut(samples: Samples, gaps) -> Samples:
    """The samples without those stamped inside any (start, length) gap."""
    keep = np.ones(len(samples.t), bool)
    for start, length in gaps:
        keep &= ~((samples.t > start) & (samples.t < start + length))
    return Samples(samples.t[keep], samples.values[keep])


def test_gaps_up_to_max_bridge_are_bridged_without_alarm_and_the_residual_recovers(trained):
    """A healthy recording with gaps of 0.05-1 s cut into it (max_bridge 1 s): no alarm, no restart. The FD
    signal is compared with the same run's without the gap (the healthy FD signal itself varies along the
    orbit, so 'before the gap' is no reference): one window T after a 0.05 s gap within 10 %; two windows
    after any gap its excess is below 5 % of the threshold (measured: up to 2.6 %; one window after a 1 s
    gap, up to 60 %: the open-loop model drifts over the gap, docs/fault_detection.md)."""
    model, healthy, config, _ = trained
    config = replace(config, max_bridge=1.0)
    u, y = measured(healthy, seed=3)
    reference = {s.t: s for s in FaultDetector(model, config).run(u, y)}
    T, threshold = config.window_length, np.asarray(config.thresholds)
    for start, length in [(7.0, 0.05), (8.6, 0.2), (10.5, 0.5), (11.5, 1.0)]:     # one gap per replay
        detector = FaultDetector(model, config)
        statuses = {s.t: s for s in detector.run(u, cut(y, [(start, length)]))}
        assert not detector.alarms, f'gap of {length} s at {start} s'
        assert (detector.counters.bridged, detector.counters.restarts, detector.gaps.gaps) == (1, 0, 1)
        t1 = min(s for s in statuses if s >= start + length + T)
        if length <= 0.05:
            ratio = statuses[t1].residual / reference[t1].residual
            assert np.all(np.abs(ratio - 1) < 0.1), f'gap of {length} s at {start} s: ratio {ratio} at {t1:.2f} s'
        t2 = min(s for s in statuses if s >= start + length + 2 * T)
        excess = (statuses[t2].residual - reference[t2].residual) / threshold
        assert np.all(excess < 0.05), f'gap of {length} s at {start} s: excess/threshold {excess} at {t2:.2f} s'
