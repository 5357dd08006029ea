"""The fem_sim node over DDS: commands in, clock, markers, truth, state and faults out."""

import subprocess
import sys

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from softfd_msgs.msg import ActuatorCommand, ActuatorState, EndEffectorState, Fault, FaultTruth, Markers
from softfd_msgs.srv import InjectFault

pytestmark = pytest.mark.slow          # pytest.ini: node processes or long simulations

STREAM = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def last(store):
    return lambda msg: store.append(msg)


# the 7 mm plant of the first sessions on the full linear FEM (its own start-up, no reduced model): what the tests
# of the node's timing rules ran on since they were written (fem_sim's shipped plant is the demo's, SHIPPED)
LEGACY = ('-p', 'plant:=legacy', '-p', 'element_order:=1', '-p', "reduced_model:=''")


def test_fem_sim_runs_bends_and_takes_faults(processes, ros_node, installed):
    # The simulator runs as fast as it can while this test's commands come on the wall clock: on a busy
    # machine they can arrive more than the default 0.25 sim s apart and the watchdog would zero u. This test
    # is about bending and faults (the watchdog has its own test below), so the timeout is long. No duration:
    # the plant runs ~40x the wall clock, so any bound in sim time is a race with this test's wall-clock waits.
    sim = processes.start([str(installed('softfd_sim', 'fem_sim')), '--ros-args',
                           '-p', 'mocap_dropout_rate:=0.0', '-p', 'command_timeout:=120.0'])
    node = ros_node.node
    got = {name: [] for name in ('clock', 'markers', 'truth', 'state', 'faults')}
    node.create_subscription(Clock, '/clock', last(got['clock']), 1)
    node.create_subscription(Markers, 'mocap/markers', last(got['markers']), STREAM)
    node.create_subscription(EndEffectorState, 'sim/end_effector_truth', last(got['truth']), STREAM)
    node.create_subscription(ActuatorState, 'actuator_state', last(got['state']), STREAM)
    node.create_subscription(FaultTruth, 'sim/fault_truth', last(got['faults']), LATCHED)
    cmd = node.create_publisher(ActuatorCommand, 'actuator_cmd', STREAM)
    node.create_timer(0.02, lambda: cmd.publish(ActuatorCommand(u=[1.0, 0.0, 0.0])))

    assert ros_node.spin_until(lambda: got['state'] and got['state'][-1].u_applied[0] == 1.0, 60), \
        processes.output(sim)
    t0 = got['truth'][-1].header.stamp.sec
    x0 = got['truth'][-1].position.x
    assert ros_node.spin_until(lambda: got['truth'][-1].header.stamp.sec >= t0 + 2, 60), processes.output(sim)

    # the inflated segment 0 (on +x) bends the tip towards -x
    assert got['truth'][-1].position.x < x0 - 1e-3
    assert got['clock'][-1].clock.sec >= t0 + 2
    m = got['markers'][-1]
    assert m.header.frame_id == 'mocap' and list(m.labels) == [f'cap_{i}' for i in range(5)]
    assert all(m.visible) and np.all(np.isfinite([[p.x, p.y, p.z] for p in m.positions]))
    s = got['state'][-1]
    assert s.source == ActuatorState.SOURCE_SIMULATOR and list(s.u_applied) == [1.0, 0.0, 0.0]
    assert s.pressure_known and s.chamber_pressure[0] > 1e3 and not s.watchdog_tripped and s.watchdog_trips == 0
    assert got['faults'] and list(got['faults'][0].active) == []    # healthy at start

    client = node.create_client(InjectFault, 'sim/inject_fault')
    assert client.wait_for_service(timeout_sec=10)
    bad = client.call_async(InjectFault.Request(fault=Fault(type=9, segment=0)))
    assert ros_node.spin_until(bad.done, 10)
    assert not bad.result().success and 'unknown fault type' in bad.result().message
    good = client.call_async(InjectFault.Request(fault=Fault(type=Fault.TYPE_TUBE_BLOCKED, segment=0)))
    assert ros_node.spin_until(good.done, 10) and good.result().success, good.result().message
    assert ros_node.spin_until(lambda: got['faults'][-1].active, 30)
    fault = got['faults'][-1].active[0]
    assert (fault.type, fault.segment, fault.magnitude) == (Fault.TYPE_TUBE_BLOCKED, 0, 1.0)

    # a subscriber joining late still gets the current fault truth (latched)
    late = []
    node.create_subscription(FaultTruth, 'sim/fault_truth', last(late), LATCHED)
    assert ros_node.spin_until(lambda: late and late[-1].active, 10)
    assert late[-1].active[0].type == Fault.TYPE_TUBE_BLOCKED


def test_invalid_commands_are_rejected_and_a_silent_command_stream_stops_the_pumps(processes, ros_node, installed):
    # no duration (it would race the wall-clock waits below: the plant runs ~40x real time): runs until stopped
    sim = processes.start([str(installed('softfd_sim', 'fem_sim'))])
    node = ros_node.node
    states = []
    node.create_subscription(ActuatorState, 'actuator_state', last(states), STREAM)
    cmd = node.create_publisher(ActuatorCommand, 'actuator_cmd', STREAM)
    assert ros_node.spin_until(lambda: states and cmd.get_subscription_count() > 0, 60), processes.output(sim)
    for _ in range(20):
        cmd.publish(ActuatorCommand(u=[0.5, 0.0, 0.0]))
        ros_node.spin_for(0.02)
    cmd.publish(ActuatorCommand(u=[float('nan'), 0.0, 0.0]))
    assert ros_node.spin_until(lambda: states[-1].rejected_frames >= 1, 10)
    assert ros_node.spin_until(lambda: states[-1].watchdog_tripped, 10)
    assert list(states[-1].u_applied) == [0.0, 0.0, 0.0] and states[-1].watchdog_trips >= 1

    # /diagnostics (1 Hz, wall clock) counts the same events and names the plant model
    diagnostics = []
    node.create_subscription(DiagnosticArray, '/diagnostics', last(diagnostics), STREAM)

    def reported():
        return diagnostics and {kv.key: kv.value for kv in diagnostics[-1].status[0].values}

    assert ros_node.spin_until(lambda: reported() and int(reported()['watchdog_trips']) >= 1, 10)
    status, values = diagnostics[-1].status[0], reported()
    assert (status.name, status.level, status.message) == ('fem_sim: simulation', DiagnosticStatus.OK, 'running')
    # the shipped plant: the demo's (the converged trunk, its reduced model)
    from softfd_sim.sim_driver import SHIPPED, plant_identity
    assert values['plant_model'] == 'reduced: r = 30, 136 of 14040 cells, from packaged'
    assert values['plant_identity'] == plant_identity(SHIPPED) and 'quadratic tetrahedra, reduced model' in \
        values['plant_identity']
    assert int(values['commands']) >= 20 and int(values['rejected_commands']) == 1
    assert float(values['sim_time_s']) > 0 and float(values['newton_iterations_per_step']) > 0
    assert float(values['newton_iterations_per_step']) >= 0 and values['active_faults'] == '0'


@pytest.mark.parametrize('arg, message', [('dt:=1.0', 'parameter dt'), ('mesh:=giant', 'parameter mesh'),
                                          ('basis_file:=/nonexistent.npz', 'no such file')])
def test_bad_parameters_stop_the_node_at_start_with_a_clear_message(installed, arg, message):
    result = subprocess.run([str(installed('softfd_sim', 'fem_sim')), '--ros-args', '-p', arg],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert message in result.stderr


def test_real_time_mode_paces_sim_time_to_the_wall_clock(processes, ros_node, installed):
    """At real_time_factor 0.1 the sim never runs ahead of a tenth of the wall clock, and keeps that pace once
    its steps are warm (numba caches, the first CG factors: a cold first run after a build is slower for a
    while). 0.1, not more: beside a busy core the default mesh managed 0.15 (issue: threads fighting)."""
    import time
    sim = processes.start([str(installed('softfd_sim', 'fem_sim')), '--ros-args', '-p', 'real_time:=true',
                           '-p', 'real_time_factor:=0.1'])
    clock = []
    ros_node.node.create_subscription(Clock, '/clock', lambda m: clock.append((time.monotonic(), m.clock)), 10)
    assert ros_node.spin_until(lambda: clock, 60), processes.output(sim)
    seconds = lambda c: c.sec + c.nanosec * 1e-9    # noqa: E731
    rates = []
    for _ in range(10):
        first = len(clock) - 1
        ros_node.spin_for(3.0)
        (w0, c0), (w1, c1) = clock[first], clock[-1]
        rates.append((seconds(c1) - seconds(c0)) / (w1 - w0))
        if rates[-1] == pytest.approx(0.1, rel=0.1):
            break
    assert max(rates) < 0.11, f'sim seconds per wall second: {rates}'            # never ahead of the pace
    assert rates[-1] == pytest.approx(0.1, rel=0.1), f'sim seconds per wall second: {rates}'


def test_scheduled_faults_and_start_when_connected(processes, ros_node, installed, tmp_path):
    schedule = tmp_path / 'faults.yaml'
    schedule.write_text('faults:\n  - {type: tube_blocked, segment: 2, at: 0.5}\n')
    proc = processes.start([str(installed('softfd_sim', 'fem_sim')), '--ros-args', '-p', f'fault_schedule:={schedule}',
                            '-p', 'start_when_connected:=true'])
    node = ros_node.node
    clock, faults = [], []
    node.create_subscription(Clock, '/clock', clock.append, STREAM)
    node.create_subscription(FaultTruth, 'sim/fault_truth', faults.append, LATCHED)
    assert ros_node.spin_until(lambda: faults, 30), processes.output(proc)      # latched, before stepping
    ros_node.spin_for(1.0)
    assert not clock, 'no step before a commander and a marker subscriber are there'
    cmd = node.create_publisher(ActuatorCommand, 'actuator_cmd', STREAM)
    node.create_subscription(Markers, 'mocap/markers', lambda m: None, STREAM)
    assert ros_node.spin_until(lambda: clock, 30), processes.output(proc)
    cmd.publish(ActuatorCommand(u=[0.0, 0.0, 0.0]))
    assert ros_node.spin_until(lambda: faults[-1].active, 30), processes.output(proc)
    (fault,) = faults[-1].active
    assert (fault.type, fault.segment, fault.onset.sec, fault.onset.nanosec) == (Fault.TYPE_TUBE_BLOCKED, 2, 0, 500_000_000)
    first = clock[0].clock
    assert first.sec == 0 and first.nanosec == 10_000_000                        # from t = 0: nothing was lost


def test_a_bad_fault_schedule_names_the_entry(installed, tmp_path):
    schedule = tmp_path / 'faults.yaml'
    schedule.write_text('faults:\n  - {type: tube_blocked, at: 1.0}\n')
    result = subprocess.run([str(installed('softfd_sim', 'fem_sim')), '--ros-args', '-p', f'fault_schedule:={schedule}'],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2 and 'faults[0]: tube_blocked needs segment 0, 1 or 2' in result.stderr


def test_in_lockstep_the_first_command_is_awaited_however_long_and_a_later_one_for_lockstep_timeout(
        processes, ros_node, installed):
    """Before any command a slow peer is starting up: fem_sim waits (the first step, t = 0 to 0.01 s, needs
    none). Once commands came, a missing one is awaited lockstep_timeout of wall time, then fem_sim steps on
    with the held command (an excitation that ended must not stall it)."""
    sim = processes.start([str(installed('softfd_sim', 'fem_sim')), '--ros-args', *LEGACY,
                           '-p', 'lockstep:=true', '-p', 'lockstep_timeout:=0.5', '-p', 'start_when_connected:=true',
                           '-p', 'mocap_dropout_rate:=0.0'])
    node = ros_node.node
    clock = []
    node.create_subscription(Clock, '/clock', clock.append, STREAM)
    node.create_subscription(Markers, 'mocap/markers', lambda m: None, STREAM)
    cmd = node.create_publisher(ActuatorCommand, 'actuator_cmd', STREAM)
    seconds = (lambda c: c.clock.sec + c.clock.nanosec * 1e-9)
    assert ros_node.spin_until(lambda: clock, 60), processes.output(sim)
    ros_node.spin_for(3.0)                                  # six timeouts' worth of wall time, no command
    assert max(seconds(c) for c in clock) == pytest.approx(0.01), processes.output(sim)
    msg = ActuatorCommand(u=[0.5, 0.0, 0.0])
    msg.header.stamp.nanosec = 10_000_000                   # acts in the step from 0.02 s
    cmd.publish(msg)
    assert ros_node.spin_until(lambda: seconds(clock[-1]) >= 0.05, 30), processes.output(sim)   # then runs free
    assert 'lockstep: no command for t = 0.030 s' in processes.output(sim)


def test_with_a_pace_topic_the_sim_never_runs_more_than_max_lead_ahead_of_the_monitor(processes, ros_node, installed):
    """A monitor that reports stamps it has processed (FaultStatus) holds the simulation max_lead s ahead of
    it; when it moves on, so does the sim; a monitor that stops is waited for lockstep_timeout of wall time,
    then the sim steps on and counts it."""
    from softfd_msgs.msg import FaultStatus
    sim = processes.start([str(installed('softfd_sim', 'fem_sim')), '--ros-args', *LEGACY,
                           '-p', 'pace_topic:=fd_status', '-p', 'max_lead:=0.2', '-p', 'lockstep_timeout:=1.0',
                           '-p', 'mocap_dropout_rate:=0.0', '-p', 'start_when_connected:=true'])
    node = ros_node.node
    clock = []
    node.create_subscription(Clock, '/clock', clock.append, STREAM)
    status = node.create_publisher(FaultStatus, 'fd_status', STREAM)
    seconds = (lambda c: c.clock.sec + c.clock.nanosec * 1e-9)
    assert ros_node.spin_until(lambda: status.get_subscription_count(), 60), processes.output(sim)

    def report(t):
        msg = FaultStatus()
        msg.header.stamp.sec, msg.header.stamp.nanosec = int(t), round((t % 1) * 1e9)
        status.publish(msg)

    report(0.05)                                            # before the sim starts (start_when_connected)
    ros_node.spin_for(0.5)
    node.create_subscription(Markers, 'mocap/markers', lambda m: None, STREAM)
    node.create_publisher(ActuatorCommand, 'actuator_cmd', STREAM)
    assert ros_node.spin_until(lambda: clock, 60), processes.output(sim)
    ros_node.spin_for(0.7)                                  # within lockstep_timeout: held
    held = max(seconds(c) for c in clock)
    assert held == pytest.approx(0.26, abs=0.011), processes.output(sim)      # 0.05 + 0.2, then one step
    for t in (0.3, 0.6):                                    # the monitor moves: the sim follows, max_lead ahead
        report(t)
        assert ros_node.spin_until(lambda: seconds(clock[-1]) >= t + 0.2, 30), processes.output(sim)
        ros_node.spin_for(0.3)
        assert max(seconds(c) for c in clock) <= t + 0.2 + 0.011
    assert ros_node.spin_until(lambda: seconds(clock[-1]) >= 1.5, 30), processes.output(sim)   # monitor silent
    assert 'pace: the monitor, 0.21 s behind, made no progress for 1 s: stepping on' in processes.output(sim)


def test_in_lockstep_the_plant_takes_each_command_a_fixed_step_after_its_stamp_whatever_the_load(
        processes, ros_node, installed, tmp_path):
    """fem_sim and excitation in lockstep beside a busy process: the trunk's path is SimDriver's fed the same
    stamped commands offline, to rounding (without lockstep it followed the load: docs/fault_detection.md
    section 7). excitation starts its program at its first tick, t = 0.01 s."""
    from softfd_sim.input_program import InputProgram
    from softfd_sim.sim_driver import DriverConfig, SimDriver
    from softfd_sim.threads import element_threads, single_threaded_blas
    program = tmp_path / 'program.yaml'
    program.write_text('input:\n  type: sine\n  amplitude: [0.8, 0.8, 0.8]\n  offset: [0.0, 0.0, 0.0]\n'
                       '  period: [1.0, 1.0, 1.0]\n  phase: [0.0, 2.0944, 4.1888]\n')
    busy = processes.start([sys.executable, '-c', 'while True: pass'])
    common = ['-p', 'use_sim_time:=true']
    sim = processes.start([str(installed('softfd_sim', 'fem_sim')), '--ros-args', *LEGACY,
                           '-p', 'lockstep:=true', '-p', 'start_when_connected:=true', '-p', 'duration:=1.5',
                           '-p', 'mocap_dropout_rate:=0.0'])
    exc = processes.start([str(installed('softfd_identify', 'excitation')), '--ros-args', *common,
                           '-p', f'program:={program}'])
    node = ros_node.node
    truth = []
    node.create_subscription(Markers, 'mocap/markers', lambda m: None, STREAM)     # fem_sim starts when watched
    node.create_subscription(EndEffectorState, 'sim/end_effector_truth', truth.append,
                             QoSProfile(depth=500, reliability=ReliabilityPolicy.RELIABLE))
    assert ros_node.spin_until(lambda: truth and truth[-1].header.stamp.sec >= 1 and
                               truth[-1].header.stamp.nanosec >= 490_000_000, 600), \
        processes.output(sim) + processes.output(exc)
    busy.kill()
    got = {round(m.header.stamp.sec + m.header.stamp.nanosec * 1e-9, 6): m.position for m in truth}

    prog = InputProgram.from_yaml(program)
    single_threaded_blas(); element_threads(1)      # as fem_sim: the same summation order, the same CG iterates
    driver = SimDriver(DriverConfig(plant='legacy', mocap_dropout_rate=0.0))
    worst = 0.0
    for k in range(150):
        t = driver.sim.time
        if k >= 1:                          # excitation's tick at clock t: u(t - 0.01), stamped t
            driver.command(prog(t - 0.01), stamp=t)
        r = driver.step()
        if round(r.time, 6) in got:
            p = got[round(r.time, 6)]
            worst = max(worst, np.abs(np.array([p.x, p.y, p.z]) - r.y[:3]).max())
    assert len(got) >= 140, f'{len(got)} truth samples'
    assert worst < 1e-9, f'the nodes\' trunk left the offline one by {worst:.3g} m\n' + processes.output(sim)
