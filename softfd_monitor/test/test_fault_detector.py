"""The decision logic on a model whose answer is known: with zero weights eq. (19) is x_bar' = -gain (x_bar - x),
so after a step of the output by D the residual decays as D (1 - gain dt)^k (forward Euler)."""

import numpy as np
import pytest

from softfd_identify.model import ConstantModel
from softfd_identify.rbf_lattice import LatticeSpec
from softfd_monitor.fault_detector import FAULT, MONITORING, STALE, UNTRAINED, WARMUP, DetectorConfig, FaultDetector
from softfd_identify.training_data import Samples

DT, GAIN = 0.01, 2.0


def zero_model():
    return ConstantModel(LatticeSpec(6, 9, 0.25, 1e-5), np.array([0]), np.zeros((1, 6), np.float32),
                         np.zeros((1, 6, 3), np.float32), np.eye(6), np.zeros(6), np.zeros(6), np.ones(6))


def detector(threshold=1e-3, **kw):
    cfg = dict(thresholds=(threshold,) * 6, window_length=1.0, observer_gain=GAIN, warmup=2.0, resume_warmup=1.0,
               stale_timeout=0.2)
    cfg.update(kw)
    return FaultDetector(zero_model(), DetectorConfig(**cfg))


def feed(det, t0, t1, y):
    out = []
    for t in np.arange(t0, t1 - 1e-9, DT):
        out.append(det.sample(t, y(t)))
    return out


def test_residual_of_an_output_step_is_the_observer_decay():
    det = detector(threshold=np.inf)
    D = np.array([1e-3, 0, 0, 0, 0, 0])
    feed(det, 0.0, 3.0, lambda t: np.zeros(6))
    statuses = feed(det, 3.0, 6.0, lambda t: D)                  # the output jumps by D at t = 3
    errors = np.array([s.y_bar - s.y for s in statuses])[:, 0]
    expected = -1e-3 * (1 - GAIN * DT) ** np.arange(len(errors))
    np.testing.assert_allclose(errors, expected, rtol=1e-9, atol=1e-15)
    # the L1 norm 1 s after the step: (1/T) sum of the trapezoids of |e|
    k = 100
    trap = np.sum(0.5 * (np.abs(expected[1:k + 1]) + np.abs(expected[:k])) * DT)
    assert statuses[k].residual[0] == pytest.approx(trap, rel=1e-9)   # (the step itself is inside the window)


def test_warmup_then_detection_at_the_first_exceeding_stamp_and_latched():
    det = detector(threshold=1e-4, warmup=5.0)
    statuses = feed(det, 0.0, 1.0, lambda t: np.array([1e-2 * t, 0, 0, 0, 0, 0]))   # large residuals, warming up
    assert all(s.state == WARMUP for s in statuses) and statuses[-1].exceeded[0]
    assert not det.alarms
    statuses = feed(det, 1.0, 6.0, lambda t: np.array([0.01, 0, 0, 0, 0, 0]))     # settles: monitoring
    assert statuses[-1].state == MONITORING and not det.alarms
    statuses = feed(det, 6.0, 8.0, lambda t: np.array([0.01, 0.005, 0, 0, 0, 0]))  # y2 steps: a fault
    first = next(s for s in statuses if s.exceeded.any())
    (alarm,) = det.alarms                                          # one alarm, latched
    assert alarm.t_d == first.t and alarm.channels == [1] and alarm.alarm_id == 1
    assert all(s.state == FAULT for s in statuses if s.t >= first.t)
    assert 'on y2' in alarm.message
    det.rearm()
    statuses = feed(det, 8.0, 9.5, lambda t: np.array([0.01, 0.005, 0, 0, 0, 0]))
    assert statuses[0].state == WARMUP and statuses[-1].state == MONITORING and len(det.alarms) == 1
    feed(det, 9.5, 11.0, lambda t: np.array([0.01, 0.0, 0, 0, 0, 0]))
    assert len(det.alarms) == 2 and det.alarms[-1].alarm_id == 2


def test_a_replay_that_rearms_counts_every_alarm():
    """Two faulty stretches of y in one replay: latched, one alarm; re-armed after each, both (each after the
    resume warm-up)."""
    t = np.arange(0.0, 20.0, DT)
    y = np.zeros((len(t), 6))
    y[(t >= 5.0) & (t < 8.0), 0] = 0.01                 # a 10 mm step of x for 3 s, twice
    y[(t >= 14.0) & (t < 17.0), 0] = 0.01
    u, ys = Samples(np.array([0.0]), np.zeros((1, 3))), Samples(t, y)
    latched, rearmed = detector(), detector()
    latched.run(u, ys)
    rearmed.run(u, ys, rearm=True)
    (first,) = latched.alarms                             # latched: the first stretch only
    assert 5.0 < first.t_d < 5.2
    onsets = [a.t_d for a in rearmed.alarms]
    assert onsets[0] == first.t_d and any(14.0 < x < 14.2 for x in onsets)   # the second stretch is seen too
    assert not any(10.0 < x < 14.0 for x in onsets)       # and between them, y settled, nothing


def test_a_gap_shorter_than_max_bridge_is_bridged_by_the_model_with_no_restart():
    det = detector(threshold=1e-3, max_bridge=1.0)
    feed(det, 0.0, 5.0, lambda t: np.zeros(6))
    assert det.state == MONITORING
    assert det.check_stale(5.5) and det.state == STALE               # no data: no decision meanwhile
    D = np.array([1e-4, 0, 0, 0, 0, 0])
    s = det.sample(5.5, D)                                            # 0.51 s after the last sample
    # the last sample (y = 0) fed the observer back for 1.5 periods: sub-steps 0 and 1 of 0.01 s, then the
    # (zero) model alone; so y_bar is still 0 and the error is the jump, with no restart and no warm-up
    assert s.state == MONITORING and det.counters.bridged == 1 and det.counters.restarts == 0
    np.testing.assert_allclose(s.y_bar, 0.0, atol=1e-15)
    assert det.gaps.gaps == 1 and det.gaps.samples_lost == 50
    assert det.sample(5.51, D).y_bar[0] == pytest.approx(GAIN * DT * 1e-4, rel=1e-9)   # feedback resumes


class InputModel:
    """x' = g u with g = e_1 e_1^T, C_r = I: the open-loop observer integrates u_1 into x_1."""

    C_r, y_ref, m, model_id = np.eye(6), np.zeros(6), 3, 'input-model'

    def f_g(self, x):
        g = np.zeros((6, 3))
        g[0, 0] = 1.0
        return np.zeros(6), g


def test_the_bridge_runs_on_the_commands_by_stamp():
    det = FaultDetector(InputModel(), DetectorConfig(thresholds=(np.inf,) * 6, observer_gain=GAIN, warmup=0.0,
                                                       max_bridge=1.0))
    for t in np.arange(0.0, 1.0 - 1e-9, DT):
        det.command(t, [0.0, 0, 0])
        det.sample(t, np.zeros(6))
    det.command(1.0, [1.0, 0, 0])
    det.command(1.3, [-1.0, 0, 0])
    det.sample(1.5, np.zeros(6))         # 0.51 s after the last sample, in 51 sub-steps of 0.01 s
    # sub-step [0.99, 1.00]: u = 0 with feedback; [1.00, 1.01]: u = 1 with feedback (x = 0.01); then the
    # model alone: + 0.29 (u = 1 until 1.3) - 0.2 (u = -1 after)
    assert det.observer.x_bar[0] == pytest.approx(0.01 + 0.29 - 0.2, abs=1e-9)
    assert det.counters.bridged == 1


def test_a_gap_longer_than_max_bridge_restarts_with_the_resume_warmup():
    det = detector(threshold=1e-4, max_bridge=1.0)
    feed(det, 0.0, 5.0, lambda t: np.zeros(6))
    statuses = feed(det, 6.5, 9.0, lambda t: np.array([0.05, 0, 0, 0, 0, 0]))     # resumes somewhere else
    assert statuses[0].state == WARMUP and statuses[0].residual[0] == 0.0          # observer restarted on y
    assert not det.alarms and det.counters.restarts == 1 and det.counters.bridged == 0
    assert statuses[-1].state == MONITORING
    assert next(s.t for s in statuses if s.state == MONITORING) == pytest.approx(6.5 + 1.0, abs=DT + 1e-9)   # resume


def test_bad_samples_are_rejected_counted_and_change_nothing():
    det = detector()
    feed(det, 0.0, 3.0, lambda t: np.zeros(6))
    before = (det.observer.x_bar.copy(), det.state, det._last)
    assert det.sample(3.0, [np.nan, 0, 0, 0, 0, 0]) is None
    assert det.sample(1.0, np.zeros(6)) is None                  # out of order
    assert det.sample(2.99, np.zeros(6)) is None                  # the last stamp again
    assert det.sample(3.5, np.zeros(5)) is None                   # wrong size
    assert det.command(3.0, [np.inf, 0, 0]) and det.counters.rejected_commands == 1
    assert det.counters.rejected_samples == 4
    np.testing.assert_array_equal(det.observer.x_bar, before[0])
    assert (det.state, det._last) == before[1:]


def test_commands_are_held_between_messages_in_stamp_order():
    det = detector(threshold=np.inf)
    u = Samples(np.array([0.0, 0.5]), np.array([[0.2, 0, 0], [-0.4, 0, 0]]))
    y = Samples(np.arange(0, 1, DT), np.zeros((100, 6)))
    det.run(u, y)
    np.testing.assert_array_equal(det.commands.at(0.99), [-0.4, 0, 0])


def test_wrong_thresholds_are_refused():
    with pytest.raises(ValueError, match='thresholds: need 6 numbers'):
        FaultDetector(zero_model(), DetectorConfig(thresholds=(1.0,) * 5))
    with pytest.raises(ValueError, match='window_length'):
        FaultDetector(zero_model(), DetectorConfig(window_length=-1.0))


def test_a_lagging_monitor_is_not_stale_and_a_restart_keeps_the_start_up_warmup():
    det = detector(threshold=1e-4, warmup=5.0)
    # samples stamped up to 0.5 s but received late: on the node clock the last one arrived just now
    for t in np.arange(0.0, 0.5, DT):
        det.sample(t, np.zeros(6), arrival=2.0 + t)
    assert not det.check_stale(2.55) and det.state == WARMUP
    # a genuine gap in the stamps during the start-up warm-up restarts the observer, but the
    # decisions still wait for the start-up warm-up (5 s), not resume_warmup after the gap (1 s)
    statuses = feed(det, 1.6, 6.0, lambda t: np.array([1e-3 * np.sin(t), 0, 0, 0, 0, 0]))
    assert det.counters.restarts == 1
    assert all(s.state == WARMUP for s in statuses if s.t < 5.0 - 1e-9)


def test_submitted_samples_wait_for_their_commands():
    det = FaultDetector(InputModel(), DetectorConfig(thresholds=(np.inf,) * 6, warmup=0.0, command_wait=0.1))
    det.command(0.0, [0.0, 0, 0])
    assert [s.t for s in det.submit(0.0, np.zeros(6))] == [0.0]    # its command is known
    assert det.submit(0.01, np.zeros(6)) == []                    # a command stamped up to 0.01 may still come
    det.command(0.005, [1.0, 0, 0])                               # it came after the sample, stamped before it
    assert det.release() == []
    det.command(0.01, [1.0, 0, 0])
    assert [s.t for s in det.release()] == [0.01] and det.commands.late == 0
    assert det.submit(0.005, np.zeros(6)) == [] and det.counters.rejected_samples == 1   # older than the last
    assert det.submit(0.02, np.zeros(6)) == []
    assert [s.t for s in det.submit(0.13, np.zeros(6))] == [0.02]  # 0.1 s of newer samples: waits no longer
    assert [s.t for s in det.release(flush=True)] == [0.13]


def covered_model():
    """The zero model with a coverage whose command-driven state is x_1 = u_1 (through the 1 s lag) and whose
    training excited only the lattice nodes within 0.25 of the origin: commands |u_1| < ~0.2 are judged."""
    from softfd_identify.coverage import Coverage
    model = zero_model()
    spec = model.spec
    centers = spec.centers()
    near = np.flatnonzero(np.abs(centers).max(axis=1) <= 0.25 + 1e-9)
    B = np.zeros((1 + 2 * 3 * 3, 6))
    B[1 + 3, 0] = 1.0                          # phi = [1, L (tau, m) flattened, L^2]: L_{1 s}(u_1) -> x_1
    model.coverage = Coverage(spec, near, np.full(len(near), 10.0), (0.3, 1.0, 3.0), B, np.zeros(6), np.ones(6))
    return model


def test_outside_the_trained_region_no_decision_is_made_and_the_time_is_counted():
    det = FaultDetector(covered_model(), DetectorConfig(thresholds=(1e-2,) * 6, window_length=1.0,
                                                          observer_gain=GAIN, warmup=2.0))
    y_fault = np.array([0.05, 0, 0, 0, 0, 0])
    def run(t0, t1, u1, y):
        out = []
        for t in np.arange(t0, t1 - 1e-9, DT):
            det.command(t, [u1, 0, 0])
            out.append(det.sample(t, y))
        return out
    run(0.0, 10.0, 0.0, np.zeros(6))
    assert det.state == MONITORING
    statuses = run(10.0, 20.0, 0.9, np.zeros(6))                 # a task the model never saw
    states = [s.state for s in statuses]
    assert UNTRAINED in states and statuses[-1].state == UNTRAINED
    # the 1 s lag reaches the edge of the trained nodes (coverage 0.5) well within 2 s of the change
    assert next(s.t for s in statuses if s.state == UNTRAINED) < 12.0
    statuses = run(20.0, 25.0, 0.9, y_fault)                     # residuals far above threshold: no alarm
    assert not det.alarms and all(s.state == UNTRAINED for s in statuses)
    statuses = run(25.0, 40.0, 0.0, np.zeros(6))                  # back to the trained task
    back = next(s.t for s in statuses if s.state == MONITORING)
    # judged again only once the coverage has held for a whole window (1 s) after the lag came back
    assert 26.0 < back < 35.0 and not det.alarms
    c = det.counters
    assert c.judged_time + c.untrained_time == pytest.approx(40.0 - 2.0 - DT, abs=1e-6)
    assert 10.0 < c.untrained_time < 25.0 and c.judged_share == pytest.approx(c.judged_time / 37.99, rel=1e-6)


def test_a_fault_that_moves_the_measured_state_out_of_the_region_is_still_detected():
    det = FaultDetector(covered_model(), DetectorConfig(thresholds=(1e-3,) * 6, window_length=1.0,
                                                          observer_gain=GAIN, warmup=2.0))
    for t in np.arange(0.0, 10.0 - 1e-9, DT):
        det.command(t, [0.0, 0, 0])
        det.sample(t, np.zeros(6))
    # the commands stay those of the trained task; the measured trunk goes far outside the trained region
    for t in np.arange(10.0, 12.0 - 1e-9, DT):
        det.command(t, [0.0, 0, 0])
        det.sample(t, np.array([0.9, 0, 0, 0, 0, 0]))
    assert det.alarms and 10.0 <= det.alarms[0].t_d < 10.1 and det.state == FAULT


def test_a_command_history_the_training_never_saw_is_not_judged_even_at_a_trained_state():
    model = covered_model()
    model.coverage.histories = np.zeros((1, 9))            # the training only ever held u = 0
    model.coverage.__post_init__()
    det = FaultDetector(model, DetectorConfig(thresholds=(1e-2,) * 6, window_length=1.0, observer_gain=GAIN,
                                              warmup=2.0, max_command_distance=0.1))
    for t in np.arange(0.0, 10.0 - 1e-9, DT):
        det.command(t, [0.0, 0, 0])
        det.sample(t, np.zeros(6))
    assert det.state == MONITORING
    for t in np.arange(10.0, 20.0 - 1e-9, DT):
        det.command(t, [0.1, 0, 0])                          # state x_1 = 0.1: trained nodes; lags 0.17 away
        det.sample(t, np.zeros(6))
    assert det.coverage.judge(det.predictor.x) > 0.5 and det.state == UNTRAINED
    assert det.coverage.command_distance(det.predictor.h) == pytest.approx(np.sqrt(3) * 0.1, rel=0.02)  # 3 s lag: 96 %


def pattern_model(u_held, drift=0.0):
    """The zero model (f = drift on x_1, through its affine constant) whose coverage is the training of u held at
    ``u_held``: every lattice node trained, the lagged commands those of the hold."""
    from softfd_identify.coverage import Coverage
    model = zero_model()
    model.basis_id = 'one-basis'
    A1 = np.zeros((7, 6), np.float32)
    A1[6, 0] = drift                                      # [z; 1] -> f: the constant row
    model.A1_bar, model.A2_bar = A1, np.zeros((7, 6, 3), np.float32)
    spec = model.spec
    model.coverage = Coverage(spec, np.arange(spec.n_nodes), np.full(spec.n_nodes, 10.0), (0.3, 1.0, 3.0),
                              np.zeros((19, 6)), np.zeros(6), np.ones(6),
                              histories=np.tile(np.asarray(u_held, float), (4, 3)))
    return model


def test_task_patterns_judge_with_the_model_and_thresholds_the_commands_recall():
    from softfd_identify.task_patterns import TaskPatterns
    # 'push' predicts x_1' = 0.01 m/s: against a still trunk its steady residual is drift / gain = 5 mm
    patterns = TaskPatterns([('rest', pattern_model([0, 0, 0])), ('push', pattern_model([0.5, 0, 0], 0.01))])
    th_push, th_rest = (8e-3,) + (np.inf,) * 5, (1e-3,) + (np.inf,) * 5
    det = FaultDetector(patterns, DetectorConfig(thresholds=th_push + th_rest, window_length=1.0, observer_gain=GAIN,
                                                 warmup=2.0, pattern_settle=3.0, max_command_distance=0.1))
    def run(t0, t1, u, y=np.zeros(6)):
        out = []
        for t in np.arange(t0, t1 - 1e-9, DT):
            det.command(t, u)
            out.append(det.sample(t, y))
        return out
    run(0.0, 10.0, [0, 0, 0])
    assert det.state == MONITORING and det.pattern == 'rest' and det.thresholds[0] == 1e-3
    statuses = run(10.0, 30.0, [0.5, 0, 0])                # the task changes: untrained until 'push' is recalled
    assert det.pattern == 'push' and det.counters.pattern_changes == 1 and not det.alarms
    left = next(s.t for s in statuses if s.state == UNTRAINED)
    assert left < 10.1                                     # the 0.3 s lag leaves the rest's lags at once
    # 'push' is recalled when the lags come within 0.1 of the hold's, 0.5 sqrt(sum_tau exp(-2 t / tau)) = 0.1, and
    # judges pattern_settle (3 s) later
    from scipy.optimize import brentq
    t_recall = 10.0 + brentq(lambda t: 0.5 * np.sqrt(sum(np.exp(-2 * t / tau) for tau in (0.3, 1.0, 3.0))) - 0.1,
                             0.1, 20.0)
    first = next(s.t for s in statuses if s.t > left and s.state == MONITORING)
    assert t_recall + 3.0 - DT <= first <= t_recall + 3.0 + 2 * DT
    # judged by 'push' (its 5 mm steady residual under its 8 mm threshold, where 'rest' would have alarmed)
    assert statuses[-1].residual[0] == pytest.approx(0.01 / GAIN, rel=0.02) and statuses[-1].state == MONITORING
    for t in np.arange(30.0, 34.0 - 1e-9, DT):          # a fault: the trunk drifts at 1 cm/s against the model's
        det.command(t, [0.5, 0, 0])                        # prediction, a steady residual of (0.01 + 0.01) / gain
        det.sample(t, np.array([-0.01 * (t - 30.0), 0, 0, 0, 0, 0]))
    (alarm,) = det.alarms
    assert 30.0 < alarm.t_d < 33.0 and alarm.threshold[0] == 8e-3 and alarm.message.endswith('task push)')


def test_commands_no_pattern_saw_are_not_judged_and_the_thresholds_count_per_pattern():
    from softfd_identify.task_patterns import TaskPatterns
    patterns = TaskPatterns([('rest', pattern_model([0, 0, 0])), ('push', pattern_model([0.5, 0, 0]))])
    with pytest.raises(ValueError, match=r'need 12 numbers > 0 \(6 per task pattern, 2 patterns\)'):
        FaultDetector(patterns, DetectorConfig(thresholds=(1e-3,) * 6))
    det = FaultDetector(patterns, DetectorConfig(thresholds=(1e-3,) * 12, window_length=1.0, observer_gain=GAIN,
                                                 warmup=2.0))
    for t in np.arange(0.0, 20.0 - 1e-9, DT):
        det.command(t, [0.25, 0, 0])                         # half-way between the two tasks: 0.43 from each
        det.sample(t, np.array([0.05, 0, 0, 0, 0, 0]))       # and residuals far above every threshold
    assert det.state == UNTRAINED and det.pattern == '' and not det.alarms
    assert det.counters.judged_time == 0 and det.counters.untrained_time == pytest.approx(18.0 - DT, abs=1e-6)
