"""``fem_sim``: the FEM soft-trunk simulator as a ROS 2 node (a thin wrapper of `SimDriver`).

Subscribes ``actuator_cmd`` (softfd_msgs/ActuatorCommand). Publishes, every
step unless noted: ``/clock`` (sim time: this node is the clock), ``mocap/markers``
(the mocap stand-in, with its noise, dropouts and latency), ``sim/end_effector_truth``,
``actuator_state``, ``reduced_state`` (with a ``basis_file``), ``sim/fault_truth``
(on change, latched) and ``/diagnostics`` (1 Hz, wall clock). Services
``sim/inject_fault`` and ``sim/clear_fault``. QoS: docs/topics.md.

Parameters (config/fem_sim.yaml; their defaults `sim_driver.SHIPPED`, the demo's plant): mesh, element_order,
reduced_model (a file, or ``packaged``: the hyper-reduced plant, softfd_sim/README.md), plant, dt, real_time, real_time_factor,
duration, command_timeout, mocap_noise_std, mocap_dropout_rate, mocap_latency,
seed, basis_file, frame_id, mocap_frame_id, threads (of the element loops: 1 by
default, 0 every core; softfd_sim.threads says why); fault_schedule (a YAML file with a
scenario-style ``faults:`` list, scheduled at start); start_when_connected
(hold still at t = 0 until actuator_cmd has a publisher and mocap/markers a
subscriber, so nothing is lost to discovery); lockstep, command_latency,
lockstep_timeout: with lockstep each command acts from the first step that
starts ``command_latency`` after its stamp, and a step waits (up to
``lockstep_timeout`` s of wall time once a first command has come, then steps
and counts a late command in /diagnostics; before the first one it waits for a
peer's start-up, however slow) until the command it needs has arrived, so the plant's input is
fixed by the stamps, not by how fast the peers ran (docs/fault_detection.md
section 7); run as fast as possible, a lockstep step is taken when the command
it waits for arrives (and the pace, below), so a simulator waiting for its
peers costs no CPU (a timer polls every 5 ms for the timeouts); without it the
newest command received acts, for controllers that do not publish every step. pace_topic, max_lead: with a topic of
FaultStatus (fd_monitor's ``fd_status``), a step waits while the sim time is
more than ``max_lead`` s ahead of the newest status's stamp (up to
``lockstep_timeout`` s of wall time, then it steps and counts a pace timeout):
a simulation run as fast as possible never outruns the monitor by more than its
input queue holds, however busy the machine (a lab's robot does not wait: there
the monitor must keep up, BENCHMARKS.md). A bad value stops the node at start
with a message naming it.
"""

from __future__ import annotations

import sys
import time

import numpy as np
import yaml
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from softfd_msgs.msg import (ActuatorCommand, ActuatorState, EndEffectorState, Fault, FaultStatus, FaultTruth, Markers,
                             ReducedState)
from softfd_msgs.srv import ClearFault, InjectFault

from softfd_sim.faults import Fault as SimFault
from softfd_sim.faults import parse_faults
from softfd_sim.ros_time import to_seconds, to_stamp
from softfd_sim.sim_driver import DriverConfig, MARKER_LABELS, SHIPPED, SimDriver, plant_identity
from softfd_sim.ros_qos import CLOCK, LATCHED, STREAM, STREAM_DEPTH
from softfd_sim.ros_spin import run
from softfd_sim.threads import element_threads, single_threaded_blas

POLL = 0.005    # s of wall time between polls of the lockstep timer (timeouts, start-up, the clock re-sent)


class FemSimNode(Node):
    def __init__(self):
        super().__init__('fem_sim')
        defaults = SHIPPED
        params = {
            'mesh': defaults.mesh, 'element_order': defaults.element_order, 'reduced_model': defaults.reduced_model,
            'plant': defaults.plant, 'dt': defaults.dt, 'command_timeout': defaults.command_timeout,
            'mocap_noise_std': defaults.mocap_noise_std, 'mocap_dropout_rate': defaults.mocap_dropout_rate,
            'mocap_latency': defaults.mocap_latency, 'seed': defaults.seed, 'basis_file': defaults.basis_file,
            'command_latency': defaults.command_latency, 'lockstep': False, 'lockstep_timeout': 1.0,
            'real_time': False, 'real_time_factor': 1.0, 'duration': 0.0,
            'frame_id': 'softfd_base', 'mocap_frame_id': 'mocap', 'fault_schedule': '',
            'start_when_connected': False, 'threads': 1, 'pace_topic': '', 'max_lead': 1.0,
        }
        for name, value in params.items():
            self.declare_parameter(name, value)
        get = lambda name: self.get_parameter(name).value   # noqa: E731
        self.threads = element_threads(get('threads'))
        config = DriverConfig(**{k: get(k) for k in DriverConfig.__dataclass_fields__})
        self.real_time, self.rtf, self.duration = get('real_time'), get('real_time_factor'), get('duration')
        if not self.rtf > 0 or not self.duration >= 0:
            raise ValueError('parameters real_time_factor must be > 0 and duration >= 0')
        self.frame_id, self.mocap_frame_id = get('frame_id'), get('mocap_frame_id')
        self.driver = SimDriver(config)
        self.plant_identity = plant_identity(config)
        sim = self.driver.sim
        if get('fault_schedule'):
            try:
                with open(get('fault_schedule'), encoding='utf-8') as f:
                    entries = (yaml.safe_load(f) or {}).get('faults')
                scheduled = parse_faults(entries, f'{get("fault_schedule")}: faults')
            except (OSError, yaml.YAMLError, AttributeError) as exc:
                raise ValueError(f'parameter fault_schedule: cannot read {get("fault_schedule")}: {exc}') from None
            for fault in scheduled:
                self.driver.inject(fault)
        self.start_when_connected = get('start_when_connected')
        self.lockstep, self.lockstep_timeout = get('lockstep'), get('lockstep_timeout')
        if not self.lockstep_timeout > 0:
            raise ValueError(f'parameter lockstep_timeout: must be > 0 s, got {self.lockstep_timeout}')
        self.max_lead = get('max_lead')
        if not 0 < self.max_lead <= STREAM_DEPTH * config.dt / 2:
            raise ValueError(f'parameter max_lead: must be in (0, {STREAM_DEPTH * config.dt / 2:g}] s (half of what '
                             f'a stream queue holds), got {self.max_lead}')
        self._paced_stamp = None        # the newest status stamp of pace_topic (sim s)
        self._pace_progress = 0.0       # wall time that stamp last moved
        self._pace_free = False         # pacing suspended after a timeout, until the monitor moves again
        self._pace_wait_start = None    # wall time the current wait for the monitor began
        self.pace_timeouts = 0
        self._waiting_since = None      # wall time the step began waiting for its command (lockstep)
        self._free_running = False      # lockstep suspended after a timeout, until the next command
        self.late_commands = 0

        self.pub_clock = self.create_publisher(ClockMsg, '/clock', CLOCK)
        self.pub_markers = self.create_publisher(Markers, 'mocap/markers', STREAM)
        self.pub_truth = self.create_publisher(EndEffectorState, 'sim/end_effector_truth', STREAM)
        self.pub_state = self.create_publisher(ActuatorState, 'actuator_state', STREAM)
        self.pub_faults = self.create_publisher(FaultTruth, 'sim/fault_truth', LATCHED)
        self.pub_reduced = (self.create_publisher(ReducedState, 'reduced_state', STREAM)
                            if self.driver.projector else None)
        self.pub_diag = self.create_publisher(DiagnosticArray, '/diagnostics', STREAM)
        self.create_subscription(ActuatorCommand, 'actuator_cmd', self.on_command, STREAM)
        if get('pace_topic'):
            self.create_subscription(FaultStatus, get('pace_topic'), self.on_pace, STREAM)
        self.create_service(InjectFault, 'sim/inject_fault', self.on_inject)
        self.create_service(ClearFault, 'sim/clear_fault', self.on_clear)

        self._wall_start = time.monotonic()
        self._step_seconds = []
        self._failed = None
        # as fast as possible: a step is tried at once when what it waits for arrives (its command, the
        # monitor's pace: on_command, on_pace), so the timer only polls (timeouts, start-up, the clock re-sent)
        # and does not spin the executor while the peers compute; without lockstep it steps as often as it can
        period = sim.dt / self.rtf if self.real_time else (POLL if self.lockstep else 1e-4)
        self.create_timer(period, self.on_step, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.create_timer(1.0, self.publish_diagnostics, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.publish_fault_truth(to_stamp(sim.time))        # latched: the (healthy) start, before any step
        self.get_logger().info(
            f'{sim.mesh.n_nodes} nodes, {sim.mesh.n_tets} tets ({self.driver.plant_model}), dt {sim.dt} s, '
            f'{self.threads} thread(s), '
            f'{"real time x" + str(self.rtf) if self.real_time else "as fast as possible"}'
            + (f', reduced state on basis {self.driver.projector.basis_id[:12]}' if self.driver.projector else ''))

    # --- callbacks -----------------------------------------------------------------------------
    def on_command(self, msg: ActuatorCommand) -> None:
        problem = self.driver.command(msg.u, to_seconds(msg.header.stamp) if self.lockstep else None)
        self._free_running = False
        if problem:
            self.get_logger().warn(f'rejected: {problem}', throttle_duration_sec=1.0)
        elif self.lockstep and not self.real_time:
            self.step_while_ready()                     # the steps this command completes

    def on_pace(self, msg: FaultStatus) -> None:
        stamp = to_seconds(msg.header.stamp)
        if self._paced_stamp is None or stamp > self._paced_stamp:
            self._paced_stamp, self._pace_progress, self._pace_free = stamp, time.monotonic(), False
            if self.lockstep and not self.real_time:
                self.step_while_ready()                 # the steps the monitor held back

    def outrunning(self) -> bool:
        """pace_topic: the sim is more than max_lead ahead of the monitor, which has made progress within
        lockstep_timeout s (a monitor that stopped is not waited for: counted, and the sim runs free until the
        monitor reports again)."""
        if self._pace_free or self._paced_stamp is None or self.driver.sim.time - self._paced_stamp <= self.max_lead:
            self._pace_wait_start = None
            return False
        now = time.monotonic()
        if self._pace_wait_start is None:
            self._pace_wait_start = now
        if now - max(self._pace_progress, self._pace_wait_start) < self.lockstep_timeout:
            return True
        self.pace_timeouts += 1
        self._pace_free = True
        self.get_logger().warn(f'pace: the monitor, {self.driver.sim.time - self._paced_stamp:.2f} s behind, made no '
                               f'progress for {self.lockstep_timeout:g} s: stepping on', throttle_duration_sec=5.0)
        return False

    def on_inject(self, request, response):
        f = request.fault
        ok, message = self.driver.inject(SimFault(f.type, f.segment, f.magnitude, to_seconds(f.onset)))
        response.success, response.message = ok, message
        if ok:
            self.get_logger().info(f'inject fault: {message}')
            self.publish_fault_truth(to_stamp(self.driver.sim.time))
        else:
            self.get_logger().warn(f'inject fault refused: {message}')
        return response

    def on_clear(self, request, response):
        ok, message, count = self.driver.clear(request.type, request.segment)
        response.success, response.message, response.cleared = ok, message, count
        self.get_logger().info(f'clear fault: {message}')
        if count:
            self.publish_fault_truth(to_stamp(self.driver.sim.time))
        return response

    def connected(self) -> bool:
        """Someone commands the trunk and someone watches the markers (start_when_connected)."""
        return self.count_publishers('actuator_cmd') > 0 and self.pub_markers.get_subscription_count() > 0

    def step_while_ready(self, most: int = 100) -> None:
        """Step while the next step has what it waits for, at most ``most`` steps (then the executor's turn:
        services, the pace, the timer)."""
        for _ in range(most):
            if not self.on_step():
                return

    def on_step(self) -> bool:
        """One step if it may be taken now (True if it was)."""
        if self.duration and self.driver.sim.time >= self.duration - 1e-9:
            return False
        if self.start_when_connected:
            if not self.connected():
                return False
            self.start_when_connected = False
            self._wall_start = time.monotonic()
            self.get_logger().info('peers connected: stepping')
        if self.outrunning():
            return False
        if self.lockstep and not self._free_running and not self.driver.ready():
            now = time.monotonic()
            if self._waiting_since is None:
                self._waiting_since = self._clock_sent = now
            if now - self._clock_sent > 0.05:           # a peer that matched after the last /clock gets it
                self.pub_clock.publish(ClockMsg(clock=to_stamp(self.driver.sim.time)))
                self._clock_sent = now
            if now - self._waiting_since < self.lockstep_timeout or not self.driver.counters.commands:
                return False            # before the first command nothing is late: a peer is starting up
            self.late_commands += 1
            self._free_running = True
            self.get_logger().warn(f'lockstep: no command for t = {self.driver.sim.time:.3f} s within '
                                   f'{self.lockstep_timeout:g} s: stepping with the last one until the next '
                                   'arrives', throttle_duration_sec=5.0)
        self._waiting_since = None
        try:
            r = self.driver.step()
        except Exception as exc:     # the model left its valid range: stop stepping, say why
            self.get_logger().error(f'simulation stopped: {exc}')
            self._failed = str(exc)
            self.duration = self.driver.sim.time or 1e-9
            return False
        self._step_seconds.append(r.step_seconds)
        t = to_stamp(r.time)
        self.pub_clock.publish(ClockMsg(clock=t))
        for frame in r.frames:
            m = Markers()
            m.header.stamp, m.header.frame_id = to_stamp(frame.stamp), self.mocap_frame_id
            m.labels = list(MARKER_LABELS)
            m.positions = [Point(x=float(p[0]), y=float(p[1]), z=float(p[2])) for p in frame.positions]
            m.visible = [bool(v) for v in frame.visible]
            self.pub_markers.publish(m)
        ee = EndEffectorState()
        ee.header.stamp, ee.header.frame_id = t, self.frame_id
        ee.position.x, ee.position.y, ee.position.z = map(float, r.y[:3])
        ee.velocity.x, ee.velocity.y, ee.velocity.z = map(float, r.y[3:])
        ee.orientation.x, ee.orientation.y, ee.orientation.z, ee.orientation.w = map(float, r.orientation)
        ee.valid = ee.velocity_valid = True
        ee.status, ee.markers_used, ee.fit_residual = EndEffectorState.STATUS_OK, len(MARKER_LABELS), 0.0
        self.pub_truth.publish(ee)
        self.pub_state.publish(self.actuator_state(r, t))
        if self.pub_reduced is not None:
            self.pub_reduced.publish(ReducedState(header=ee.header, x_r=r.x_r.tolist(),
                                                  r_q=self.driver.projector.r_q,
                                                  basis_id=self.driver.projector.basis_id))
        if r.faults_changed:
            self.publish_fault_truth(t)
        return True

    def actuator_state(self, r, t) -> ActuatorState:
        s = ActuatorState()
        s.header.stamp = t
        s.source = ActuatorState.SOURCE_SIMULATOR
        s.u_applied = r.u_applied.tolist()
        s.inflate_duty = np.clip(r.u_applied, 0, 1).tolist()
        s.deflate_duty = np.clip(-r.u_applied, 0, 1).tolist()
        dead_band = self.driver.sim.pneumatics.dead_band
        s.valve_state = [ActuatorState.VALVE_OPEN if abs(u) > dead_band else ActuatorState.VALVE_CLOSED
                         for u in r.u_applied]
        s.chamber_pressure, s.pressure_known = r.pressure.tolist(), True
        s.link_ok, s.watchdog_tripped = True, r.watchdog_tripped
        s.watchdog_trips = self.driver.counters.watchdog_trips
        s.rejected_frames = self.driver.counters.rejected_commands
        return s

    def publish_fault_truth(self, t) -> None:
        msg = FaultTruth()
        msg.header.stamp = t
        msg.active = [Fault(type=int(f.type), segment=int(f.segment), magnitude=float(f.magnitude),
                            onset=to_stamp(f.onset)) for f in self.driver.active_faults]
        self.pub_faults.publish(msg)

    def publish_diagnostics(self) -> None:
        sim, steps = self.driver.sim, self._step_seconds
        wall = time.monotonic() - self._wall_start
        status = DiagnosticStatus(name='fem_sim: simulation', hardware_id='softfd_sim')
        failed = self._failed
        status.level = DiagnosticStatus.ERROR if failed else DiagnosticStatus.OK
        status.message = failed or ('running' if not self.duration or sim.time < self.duration else 'finished')
        values = {
            'sim_time_s': f'{sim.time:.3f}', 'real_time_factor': f'{sim.time / max(wall, 1e-9):.2f}',
            'step_time_ms': f'{1e3 * np.mean(steps):.3f}' if steps else 'nan',
            'plant_model': self.driver.plant_model,
            'plant_identity': self.plant_identity,
            'cg_iterations_per_step': f'{sim.solver.stats.total_iterations / max(sim.solver.stats.steps, 1):.2f}',
            'newton_iterations_per_step': f'{sim.solver.stats.total_newton / max(sim.solver.stats.steps, 1):.2f}',
            'active_faults': str(len(sim.faults.active)),
            'commands': str(self.driver.counters.commands),
            'rejected_commands': str(self.driver.counters.rejected_commands),
            'watchdog_trips': str(self.driver.counters.watchdog_trips),
            'late_commands': str(self.late_commands),
            'pace_timeouts': str(self.pace_timeouts),
        }
        status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        self._step_seconds = []
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = to_stamp(sim.time)
        self.pub_diag.publish(msg)


def main(args=None) -> int:
    single_threaded_blas()
    return run(FemSimNode, 'fem_sim', args)


if __name__ == '__main__':
    sys.exit(main())
