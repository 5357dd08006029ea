"""fd_monitor over DDS: status per sample, a latched alarm a late subscriber still gets, re-arm, STALE, bad start."""

import subprocess
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from softfd_msgs.msg import ActuatorCommand, EndEffectorState, FaultAlarm, FaultStatus
from softfd_msgs.srv import Rearm

from softfd_sim.ros_qos import LATCHED, STREAM
from softfd_sim.ros_time import to_seconds
from test_fault_detector import zero_model

pytestmark = pytest.mark.slow          # pytest.ini: node processes or long simulations


def start(processes, installed, tmp_path, *extra, model=None):
    path = tmp_path / 'model.npz'
    (model or zero_model()).save(path)
    return processes.start([str(installed('softfd_monitor', 'fd_monitor')), '--ros-args', '-p', f'model_file:={path}',
                            '-p', 'thresholds:=[1e-4, 1e-4, 1e-4, 1e-4, 1e-4, 1e-4]', '-p', 'warmup:=1.0',
                            '-p', 'resume_warmup:=0.5', *extra])


def fd_diagnostics(ros_node) -> list:
    """The fd_monitor statuses of /diagnostics, as they come."""
    diags = []
    ros_node.node.create_subscription(DiagnosticArray, '/diagnostics',
                                      lambda m: diags.extend(s for s in m.status if s.name.startswith('fd_monitor')),
                                      STREAM)
    return diags


def connect(ros_node, processes, proc):
    """Publishers of end_effector and actuator_cmd matched by the node, and the fd_status it publishes."""
    node = ros_node.node
    ee = node.create_publisher(EndEffectorState, 'end_effector', STREAM)
    cmd = node.create_publisher(ActuatorCommand, 'actuator_cmd', STREAM)
    status = []
    node.create_subscription(FaultStatus, 'fd_status', status.append, STREAM)
    assert ros_node.spin_until(lambda: ee.get_subscription_count() and cmd.get_subscription_count(), 30), \
        processes.output(proc)
    return ee, cmd, status


def publish_samples(ros_node, pub, duration, y):
    """Samples at about 100 Hz, stamped with the clock now (staleness is judged on the node clock)."""
    end = time.monotonic() + duration
    while time.monotonic() < end:
        msg = EndEffectorState(valid=True, velocity_valid=True)
        msg.header.stamp, msg.header.frame_id = ros_node.node.get_clock().now().to_msg(), 'softfd_base'
        msg.position.x, msg.position.y, msg.position.z = y
        pub.publish(msg)
        ros_node.spin_for(0.01)


def test_alarm_is_latched_for_late_subscribers_and_rearm_restarts(processes, ros_node, installed, tmp_path):
    proc = start(processes, installed, tmp_path)
    node = ros_node.node
    ee, cmd, status = connect(ros_node, processes, proc)
    cmd.publish(ActuatorCommand(u=[0.1, 0.0, 0.0]))
    publish_samples(ros_node, ee, 1.5, (0.0, 0.0, 0.1))            # warm-up, then monitoring
    publish_samples(ros_node, ee, 0.5, (0.002, 0.0, 0.1))          # a jump of 2 mm in x: fault
    assert ros_node.spin_until(lambda: status and status[-1].state == FaultStatus.STATE_FAULT, 10), \
        processes.output(proc)
    states = [s.state for s in status]
    assert states[0] == FaultStatus.STATE_WARMUP and FaultStatus.STATE_MONITORING in states
    first = next(s for s in status if s.fault)
    assert first.exceeded[0] and first.residual[0] > first.threshold[0] == 1e-4 and first.window_length == 1.5

    late = []                                                               # joins after the alarm
    node.create_subscription(FaultAlarm, 'fault_alarm', late.append, LATCHED)
    assert ros_node.spin_until(lambda: late, 10)
    (alarm,) = late
    assert alarm.alarm_id == 1 and list(alarm.channels) == [0]
    assert abs(to_seconds(alarm.detection_time) - to_seconds(first.header.stamp)) < 1e-6
    assert 'fault detected' in alarm.message and alarm.model_id == first.model_id

    client = node.create_client(Rearm, 'fd_monitor/rearm')
    assert client.wait_for_service(timeout_sec=10)
    future = client.call_async(Rearm.Request(reason='tube replaced'))
    assert ros_node.spin_until(future.done, 10) and future.result().success
    assert 'tube replaced' in future.result().message
    rearmed = node.get_clock().now().nanoseconds * 1e-9
    publish_samples(ros_node, ee, 1.0, (0.002, 0.0, 0.1))
    assert ros_node.spin_until(lambda: status and status[-1].state == FaultStatus.STATE_MONITORING, 10)
    after = [s for s in status if to_seconds(s.header.stamp) > rearmed]   # (samples held before it may still come)
    assert after[0].state == FaultStatus.STATE_WARMUP and not any(s.fault for s in after)


def test_no_data_is_stale_in_diagnostics(processes, ros_node, installed, tmp_path):
    # the installed defaults (their .nan and .inf must parse), then a thresholds file's rate
    exe = installed('softfd_monitor', 'fd_monitor')
    zero_model().save(tmp_path / 'model.npz')
    proc = processes.start([str(exe), '--ros-args', '--params-file',
                            str(exe.parents[2] / 'share' / 'softfd_monitor' / 'config' / 'fd_monitor.yaml'),
                            '-p', f'model_file:={tmp_path / "model.npz"}', '-p', 'thresholds_predicted_rate:=0.01'])
    diags = fd_diagnostics(ros_node)
    assert ros_node.spin_until(lambda: diags, 30), processes.output(proc)
    assert diags[-1].level == DiagnosticStatus.STALE
    values = {v.key: v.value for v in diags[-1].values}
    assert values['predicted_false_alarms_per_hour'] == '0.01' and values['thresholds'] == ''


def test_a_model_that_does_not_fit_or_bad_thresholds_stop_it(installed, tmp_path):
    from softfd_identify.model import ConstantModel
    from softfd_identify.rbf_lattice import LatticeSpec
    exe = str(installed('softfd_monitor', 'fd_monitor'))
    # a model of 4 outputs (another robot's output layout) cannot watch end_effector's 6
    four = ConstantModel(LatticeSpec(4, 9, 0.25, 1e-5), np.array([0]), np.zeros((1, 4), np.float32),
                         np.zeros((1, 4, 3), np.float32), np.eye(4), np.zeros(4), np.zeros(4), np.ones(4))
    four.save(tmp_path / 'four.npz')
    result = subprocess.run([exe, '--ros-args', '-p', f'model_file:={tmp_path / "four.npz"}'],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2 and 'has 4 outputs and 3 inputs; end_effector carries 6' in result.stderr
    zero_model().save(tmp_path / 'ok.npz')
    result = subprocess.run([exe, '--ros-args', '-p', f'model_file:={tmp_path / "ok.npz"}', '-p',
                             'thresholds:=[1.0, 1.0]'], capture_output=True, text=True, timeout=60)
    assert result.returncode == 2 and 'thresholds: need 6 numbers' in result.stderr
    result = subprocess.run([exe], capture_output=True, text=True, timeout=60)
    assert result.returncode == 2 and 'parameter model_file' in result.stderr
    (tmp_path / 'bad.npz').write_bytes(b'PK\x03\x04 truncated')
    result = subprocess.run([exe, '--ros-args', '-p', f'model_file:={tmp_path / "bad.npz"}'],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2 and 'bad.npz' in result.stderr


def live_model():
    """A constant model with weights on every node active around the origin: f and g vary with x."""
    from softfd_identify.model import ConstantModel
    from softfd_identify.rbf_lattice import LatticeSpec, RBFLattice
    spec = LatticeSpec(6, 9, 0.25, 1e-5)
    nodes = np.unique(np.concatenate([RBFLattice(spec).active(np.full(6, z))[0] for z in (-0.1, 0.0, 0.1)]))
    rng = np.random.default_rng(3)
    return ConstantModel(spec, nodes, rng.normal(0, 0.05, (len(nodes), 6)).astype(np.float32),
                         rng.normal(0, 0.05, (len(nodes), 6, 3)).astype(np.float32), np.eye(6), np.zeros(6),
                         np.zeros(6), np.full(6, 0.01))


def test_the_live_node_gives_the_offline_replays_residuals_with_y_late_and_jittered(processes, ros_node, installed,
                                                                                      tmp_path):
    """Commands at 100 Hz, samples at irregular stamps published 0.1 s after their commands (the mocap path's
    delay) with random pauses: the node's residuals are those of FaultDetector.run on the same data (1e-9)."""
    from softfd_identify.model import ConstantModel
    from softfd_identify.training_data import Samples
    from softfd_monitor.fault_detector import DetectorConfig, FaultDetector
    from softfd_sim.ros_time import to_stamp
    # command_wait 2 s of newer samples: this loop publishes ~3x faster than the stamps advance, so the default
    # 0.1 s is ~30 ms of wall time, and a node starved on a loaded machine took samples that long before the
    # commands queued beside them (seen once beside three heavy jobs); the point here is the same residuals
    # once the commands are in, not how long a sample may wait for them
    proc = start(processes, installed, tmp_path, '-p', 'thresholds:=[.inf, .inf, .inf, .inf, .inf, .inf]',
                 '-p', 'warmup:=0.5', '-p', 'stale_timeout:=5.0', '-p', 'command_wait:=2.0', model=live_model())
    model = ConstantModel.load(tmp_path / 'model.npz')
    ee, cmd, status = connect(ros_node, processes, proc)
    rng = np.random.default_rng(7)
    n = 300
    t_u = 100.0 + 0.01 * np.arange(n)
    u = np.stack([0.6 * np.sin(t_u), 0.6 * np.sin(t_u + 2.1), 0.6 * np.sin(t_u + 4.2)], axis=1)
    t_y = 100.0 + np.sort(rng.uniform(0, 0.01 * n, n - 20))               # irregular sample stamps
    y = np.stack([1e-3 * np.sin(2 * t_y + k) for k in range(6)], axis=1)
    t_u = np.array([to_seconds(to_stamp(t)) for t in t_u])                 # the stamps as they travel
    t_y = np.array([to_seconds(to_stamp(t)) for t in t_y])
    j = 0
    for k in range(n):
        msg = ActuatorCommand(u=u[k].tolist())
        msg.header.stamp = to_stamp(t_u[k])
        cmd.publish(msg)
        while j < len(t_y) and t_y[j] <= t_u[k] - 0.1:                    # y 0.1 s behind u
            s = EndEffectorState(valid=True, velocity_valid=True)
            s.header.stamp, s.header.frame_id = to_stamp(t_y[j]), 'softfd_base'
            s.position.x, s.position.y, s.position.z = y[j, :3]
            s.velocity.x, s.velocity.y, s.velocity.z = y[j, 3:]
            ee.publish(s)
            j += 1
        ros_node.spin_for(rng.uniform(0, 0.004))
    assert ros_node.spin_until(lambda: len(status) >= j, 20), f'{len(status)} of {j} statuses'
    offline = FaultDetector(model, DetectorConfig(warmup=0.5, resume_warmup=0.5, stale_timeout=5.0)).run(
        Samples(t_u, u), Samples(t_y[:j], y[:j]))
    assert [to_seconds(s.header.stamp) for s in status] == pytest.approx([s.t for s in offline], abs=1e-9)
    np.testing.assert_allclose([s.residual for s in status], [s.residual for s in offline], rtol=0, atol=1e-12)
    np.testing.assert_allclose([s.y_bar for s in status], [s.y_bar for s in offline], rtol=0, atol=1e-12)
    assert np.max([s.residual for s in offline]) > 1e-5                   # the residuals are not trivially 0


def affine_model(g):
    """A constant model x' = g u exactly: no RBF weight, the affine part's constant row carrying g."""
    from softfd_identify.model import ConstantModel
    from softfd_identify.rbf_lattice import LatticeSpec
    A2 = np.zeros((7, 6, 3), np.float32)
    A2[6] = g
    return ConstantModel(LatticeSpec(6, 9, 0.25, 1e-5), np.array([0]), np.zeros((1, 6), np.float32),
                         np.zeros((1, 6, 3), np.float32), np.eye(6), np.zeros(6), np.zeros(6), np.ones(6),
                         basis_id='test-basis', A1_bar=np.zeros((7, 6), np.float32), A2_bar=A2)


def diagnosed(processes, ros_node, installed, tmp_path, bank_entries, g_fault, pressures=False):
    """fd_monitor with the bank ``bank_entries`` (modes and `test_fault_isolator.LinearModel` s) on a plant x' = g u
    that turns to ``g_fault`` at ONSET, fed over DDS (y 0.1 s behind u; with ``pressures``, actuator_state with
    the chamber pressures p' = 5 kPa/s x u, else with pressure_known false); the alarm and the diagnosis a late
    subscriber gets, latched."""
    from softfd_identify.model_bank import HEALTHY, ModelBank
    from softfd_msgs.msg import ActuatorState, FaultDiagnosis
    from softfd_sim.ros_time import to_stamp
    from test_fault_isolator import ONSET, G, u_of
    bank = ModelBank([(mode, affine_model(m.g)) for mode, m in bank_entries])
    bank.save(tmp_path / 'bank')
    proc = start(processes, installed, tmp_path, '-p', 'thresholds:=[4e-5, 4e-5, 4e-5, 4e-5, 4e-5, 4e-5]',
                 '-p', 'window_length:=1.0', '-p', 'warmup:=3.0', '-p', 'stale_timeout:=5.0',
                 '-p', 'command_wait:=2.0', '-p', f'bank_folder:={tmp_path / "bank"}',
                 model=dict(bank.entries)[HEALTHY])
    ee, cmd, status = connect(ros_node, processes, proc)
    state = ros_node.node.create_publisher(ActuatorState, 'actuator_state', STREAM)
    assert ros_node.spin_until(state.get_subscription_count, 30), processes.output(proc)
    t0, x, p, rng = 100.0, np.zeros(6), np.zeros(3), np.random.default_rng(0)
    for k in range(1000):                                        # 10 s of stamps, y 0.1 s behind u
        t = t0 + 0.01 * k
        u = u_of(t - t0)
        msg = ActuatorCommand(u=u.tolist())
        msg.header.stamp = to_stamp(t)
        cmd.publish(msg)
        if k >= 10:
            reported = ActuatorState(pressure_known=pressures,
                                     chamber_pressure=(p if pressures else np.full(3, np.nan)).tolist())
            reported.header.stamp = to_stamp(t - 0.1)
            state.publish(reported)
            s = EndEffectorState(valid=True, velocity_valid=True)
            s.header.stamp, s.header.frame_id = to_stamp(t - 0.1), 'softfd_base'
            s.position.x, s.position.y, s.position.z = x[:3] + 2e-6 * rng.standard_normal(3)
            s.velocity.x, s.velocity.y, s.velocity.z = x[3:] + 2e-6 * rng.standard_normal(3)
            ee.publish(s)
            x = x + 0.01 * ((G if t - 0.1 - t0 < ONSET else g_fault) @ u_of(t - 0.1 - t0))
            p = p + 0.01 * 5e3 * u_of(t - 0.1 - t0)
        ros_node.spin_for(0.001)
    alarms, diagnoses = [], []
    ros_node.node.create_subscription(FaultAlarm, 'fault_alarm', alarms.append, LATCHED)
    ros_node.node.create_subscription(FaultDiagnosis, 'fault_diagnosis', diagnoses.append, LATCHED)
    assert ros_node.spin_until(lambda: alarms and diagnoses, 20), processes.output(proc)
    (alarm,), (d,) = alarms, diagnoses
    t_d = to_seconds(alarm.detection_time)
    assert t0 + ONSET < t_d < t0 + ONSET + 1.0 and to_seconds(d.detection_time) == t_d and d.alarm_id == alarm.alarm_id
    return t_d, d


def test_the_diagnosis_is_published_latched_within_the_deadline_after_the_alarm(processes, ros_node, installed,
                                                                                 tmp_path):
    """A plant whose tube 0 blocks at 6 s; the bank holds that mode exactly: fault_diagnosis names it (the
    actuators report no pressures, as the prototype's)."""
    from softfd_msgs.msg import Fault
    from test_fault_isolator import BANK, blocked
    t_d, d = diagnosed(processes, ros_node, installed, tmp_path, BANK, blocked(0))
    assert d.isolated and d.segment_isolated and (d.fault.type, d.fault.segment) == (Fault.TYPE_TUBE_BLOCKED, 0)
    assert t_d + 0.5 - 1e-6 <= to_seconds(d.isolation_time) <= t_d + 3.0     # after the hold, before the deadline
    assert d.modes[int(np.argmin(d.scores))] == 'tube_blocked_0' and d.ratio >= 1.5
    assert d.segment_evidence == 'bank' and 'isolated: tube_blocked on segment 0' in d.message


def test_a_stuck_segment_is_named_from_the_chamber_pressures_of_actuator_state(processes, ros_node, installed,
                                                                               tmp_path):
    """The bank's stuck models alike (the segment is not in them); actuator_state's pressures tell segment 2."""
    from softfd_msgs.msg import Fault
    from test_fault_isolator import ALIKE_STUCK, stuck
    t_d, d = diagnosed(processes, ros_node, installed, tmp_path, ALIKE_STUCK, stuck(2), pressures=True)
    assert d.isolated and d.segment_isolated and (d.fault.type, d.fault.segment) == (Fault.TYPE_SEGMENT_STUCK, 2)
    assert to_seconds(d.isolation_time) == pytest.approx(t_d + 3.0, abs=0.011) and d.ratio > 10
    assert d.segment_evidence == 'chamber_pressure' and 'segment_stuck on segment 2' in d.message


def test_an_invalid_sample_is_counted_as_invalid_and_a_missing_one_as_lost(processes, ros_node, installed, tmp_path):
    """`samples_lost` in /diagnostics is what the transport lost (stamps missing from everything received);
    a sample received but unusable (an invalid pose: too few markers seen) is `invalid_samples`, not lost."""
    proc = start(processes, installed, tmp_path)
    ee, cmd, _ = connect(ros_node, processes, proc)
    diags = fd_diagnostics(ros_node)
    cmd.publish(ActuatorCommand(u=[0.1, 0.0, 0.0]))
    base = ros_node.node.get_clock().now().nanoseconds
    for k in range(200):
        if k == 150:
            continue                                              # lost in transport
        msg = EndEffectorState(valid=k != 100, velocity_valid=k != 100)
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(base + k * 10_000_000, 1_000_000_000)
        msg.header.frame_id = 'softfd_base'
        msg.position.z = 0.1
        ee.publish(msg)
        ros_node.spin_for(0.01)

    def counted():
        values = {v.key: v.value for v in diags[-1].values} if diags else {}
        return values.get('samples') == '198' and values

    assert ros_node.spin_until(counted, 30), (processes.output(proc), diags[-1:] and diags[-1].values)
    values = counted()
    assert (values['invalid_samples'], values['samples_lost'], values['gaps']) == ('1', '1', '1')


def test_commands_outside_the_trained_region_are_untrained_and_warned_with_the_plant(processes, ros_node, installed,
                                                                                      tmp_path):
    from test_fault_detector import covered_model
    model = covered_model()
    model.metadata['plant'] = 'trunk A'
    proc = start(processes, installed, tmp_path, '-p', 'plant:=trunk B', model=model)
    diags = fd_diagnostics(ros_node)
    ee, cmd, status = connect(ros_node, processes, proc)
    end = time.monotonic() + 3.0
    while time.monotonic() < end:                     # a command the model never saw, a measurement far off
        stamp = ros_node.node.get_clock().now().to_msg()
        c = ActuatorCommand(u=[0.9, 0.0, 0.0])
        c.header.stamp = stamp
        cmd.publish(c)
        msg = EndEffectorState(valid=True, velocity_valid=True)
        msg.header.stamp, msg.header.frame_id = stamp, 'softfd_base'
        msg.position.x = 0.05
        ee.publish(msg)
        ros_node.spin_for(0.01)
    assert ros_node.spin_until(lambda: status and status[-1].state == FaultStatus.STATE_UNTRAINED, 10), \
        processes.output(proc)
    assert not any(s.fault for s in status)                # no decision outside the trained region
    assert ros_node.spin_until(lambda: diags and diags[-1].level == DiagnosticStatus.WARN, 10)
    values = {v.key: v.value for v in diags[-1].values}
    assert diags[-1].message.startswith('untrained: the commands drive the trunk where the model was not trained')
    assert float(values['untrained_share_last_minute']) == 1.0 and float(values['untrained_time']) > 0
    assert (values['model_plant'], values['plant'], values['plant_mismatch']) == ('trunk A', 'trunk B', 'True')
    assert 'trained on \'trunk A\', not on the plant monitored (\'trunk B\')' in processes.output(proc)


def test_without_a_plant_parameter_it_checks_the_plant_a_simulator_announces(processes, ros_node, installed, tmp_path):
    from diagnostic_msgs.msg import KeyValue
    model = zero_model()
    model.metadata['plant'] = 'trunk A'
    proc = start(processes, installed, tmp_path, model=model)
    node = ros_node.node
    diags = fd_diagnostics(ros_node)
    pub = node.create_publisher(DiagnosticArray, '/diagnostics', STREAM)
    announced = DiagnosticArray(status=[DiagnosticStatus(name='fem_sim: simulation', values=[
        KeyValue(key='plant_identity', value='trunk B')])])
    def mismatch():
        pub.publish(announced)
        return diags and {v.key: v.value for v in diags[-1].values}.get('plant_mismatch') == 'True'
    assert ros_node.spin_until(mismatch, 30), processes.output(proc)
    values = {v.key: v.value for v in diags[-1].values}
    assert (values['model_plant'], values['plant']) == ('trunk A', 'trunk B')


def test_task_patterns_judge_with_the_task_the_commands_recall(processes, ros_node, installed, tmp_path):
    from softfd_identify.task_patterns import TaskPatterns
    from test_fault_detector import pattern_model
    ids = TaskPatterns([('rest', pattern_model([0, 0, 0])), ('push', pattern_model([0.5, 0, 0]))]).save(tmp_path / 'p')
    exe = str(installed('softfd_monitor', 'fd_monitor'))
    common = ['--ros-args', '-p', f'patterns_folder:={tmp_path / "p"}', '-p', 'warmup:=1.0']
    result = subprocess.run([exe, *common, '-p', 'task_patterns:=[rest, push]'], capture_output=True, text=True,
                            timeout=60)
    assert result.returncode == 2 and "the thresholds are for the tasks ['rest', 'push']" in result.stderr
    result = subprocess.run([exe, *common, '-p', 'thresholds:=[1.0, 1.0, 1.0, 1.0, 1.0, 1.0]'], capture_output=True,
                            text=True, timeout=60)
    assert result.returncode == 2 and 'need 12 numbers > 0 (6 per task pattern, 2 patterns)' in result.stderr
    proc = processes.start([exe, *common, '-p', 'task_patterns:=[push, rest]',
                            '-p', f'thresholds:={[1.0] * 6 + [2.0] * 6}'])
    ee, cmd, status = connect(ros_node, processes, proc)
    diags = fd_diagnostics(ros_node)
    cmd.publish(ActuatorCommand(u=[0.0, 0.0, 0.0]))
    publish_samples(ros_node, ee, 3.0, (0.0, 0.0, 0.1))          # 'rest' recalled at once: judged after a window
    judged = lambda: [s for s in status if s.state == FaultStatus.STATE_MONITORING]    # noqa: E731
    assert ros_node.spin_until(judged, 10), processes.output(proc)
    last = judged()[-1]
    assert last.task == 'rest' and last.model_id == ids['rest.npz'] and list(last.threshold) == [2.0] * 6
    assert ros_node.spin_until(lambda: diags and {v.key: v.value for v in diags[-1].values}.get('task_pattern') == 'rest',
                               10)
