"""``fd_monitor``: the fault detector of paper Section V on live topics (a thin wrapper of `FaultDetector`).

    fd_monitor --ros-args -p model_file:=model.npz --params-file thresholds.yaml
    fd_monitor --ros-args -p patterns_folder:=patterns/ --params-file thresholds.yaml

One model (``model_file``), or task patterns (``patterns_folder``: one model per task of a repertoire, the
pattern in force recalled by the commands, `softfd_identify.task_patterns`; the thresholds then hold 6 per
pattern, in the order of their task names, which ``task_patterns`` names when calibrate_thresholds wrote them).

Subscribes ``actuator_cmd`` (each command in force from its stamp; an
unstamped one from its arrival on the node clock) and ``end_effector``;
publishes ``fd_status`` (FaultStatus) for every sample processed,
``fault_alarm`` (FaultAlarm, reliable + transient local: a late subscriber
still gets it) once per detection, with a model bank (``bank_folder``, train_bank)
``fault_diagnosis`` (FaultDiagnosis, latched too) once per alarm: the fault mode and segment
isolated by `FaultIsolator`, or unknown (with a bank it also subscribes ``actuator_state``: chamber
pressures, where reported, tell a stuck segment's segment), and ``/diagnostics`` at 1 Hz of wall time
(also while the sim clock is paused): OK while warming up or monitoring,
WARN while the commands drive the trunk where the model was not trained (UNTRAINED: no decision; its
values give the share of the last minute not judged and of all the time since the warm-up judged) or
when the model was trained on another plant than ``plant`` names (unset: the plant a simulator announces,
fem_sim's ``plant_identity`` on /diagnostics), ERROR with a latched fault, STALE when
no valid sample arrived within ``stale_timeout`` (on the node clock) or none yet; its values count the
samples, gaps, samples lost, bridged gaps, restarts and late commands.
Service ``fd_monitor/rearm`` (Rearm) releases the latch. A model that does
not fit the topics (not 6 outputs and 3 inputs) or a bad parameter stops the
node at start with the reason. Parameters: config/fd_monitor.yaml.
"""

from __future__ import annotations

import sys
from dataclasses import fields

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from softfd_msgs.msg import (ActuatorCommand, ActuatorState, EndEffectorState, Fault, FaultAlarm, FaultDiagnosis,
                             FaultStatus)
from softfd_msgs.srv import Rearm

from rclpy.parameter import Parameter

from softfd_identify.model import ConstantModel
from softfd_identify.model_bank import SEGMENTED, ModelBank, mode_name
from softfd_identify.task_patterns import TaskPatterns
from softfd_monitor.fault_detector import FAULT, STALE, STATE_NAMES, UNTRAINED, DetectorConfig, FaultDetector
from softfd_monitor.fault_isolator import FaultIsolator, IsolatorConfig
from softfd_monitor.stream_gaps import StreamGaps
from softfd_sim.faults import SEGMENT_ALL, FaultType
from softfd_sim.ros_qos import LATCHED, STREAM
from softfd_sim.ros_spin import run
from softfd_sim.ros_time import to_seconds, to_stamp


class FDMonitorNode(Node):
    def __init__(self):
        super().__init__('fd_monitor')
        d = DetectorConfig()
        detector_fields = [f.name for f in fields(DetectorConfig)]
        declared = {'model_file': '', 'patterns_folder': '', **{name: getattr(d, name) for name in detector_fields},
                    'thresholds': [float('inf')] * 6, 'frame_id': 'softfd_base', 'plant': '',
                    'thresholds_note': '', 'thresholds_block_length': float('nan'),
                    'thresholds_predicted_rate': float('nan'), 'bank_folder': '',
                    'task_patterns': Parameter.Type.STRING_ARRAY,
                    **{f'isolation_{name}': value for name, value in vars(IsolatorConfig()).items()}}
        p = {name: self.declare_parameter(name, value).value for name, value in declared.items()}
        model, models = self.load_model(p)
        try:
            thresholds = p['thresholds']
            if list(thresholds) == [float('inf')] * 6:      # none set: none for any pattern
                thresholds = [float('inf')] * (6 * len(models))
            config = DetectorConfig(**{name: p[name] for name in detector_fields if name != 'thresholds'},
                                    thresholds=tuple(thresholds))
            isolator = self.make_isolator(p, model, config) if p['bank_folder'] else None
            self.detector = FaultDetector(model, config, isolator)
        except ValueError as exc:
            raise ValueError(f'parameter {exc}') from None
        if np.all(np.isinf(config.thresholds)):
            self.get_logger().warn('no thresholds set: residuals are published, no fault can be detected '
                                   '(calibrate_thresholds writes them)')
        self.frame_id, self.thresholds_note = p['frame_id'], p['thresholds_note']
        self.model_plant, self.plant = models[0].metadata.get('plant', ''), ''
        self.set_plant(p['plant'])
        self._diagnostics_sub = None
        if not self.plant:                      # a simulated trunk announces itself: fem_sim's plant_identity
            self._diagnostics_sub = self.create_subscription(DiagnosticArray, '/diagnostics', self.on_diagnostics,
                                                             STREAM)
        if models[0].coverage is None:
            self.get_logger().warn('the model records no coverage (a file before version 3): every sample is judged, '
                                   'also where the model was never trained')
        elif models[0].coverage.air is None:
            self.get_logger().warn('the model\'s command history holds no air estimate (a file before version 4): '
                                   'a held pose after an inflating task is judged as if from rest (retrain it)')
        self.predicted_rate = p['thresholds_predicted_rate']
        self.create_subscription(ActuatorCommand, 'actuator_cmd', self.on_command, STREAM)
        self.create_subscription(EndEffectorState, 'end_effector', self.on_end_effector, STREAM)
        if self.detector.isolator is not None:
            self.create_subscription(ActuatorState, 'actuator_state', self.on_actuator_state, STREAM)
        self.status_pub = self.create_publisher(FaultStatus, 'fd_status', STREAM)
        self.alarm_pub = self.create_publisher(FaultAlarm, 'fault_alarm', LATCHED)
        self.diagnosis_pub = self.create_publisher(FaultDiagnosis, 'fault_diagnosis', LATCHED)
        self.diagnoses_published = 0
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', STREAM)
        self.create_service(Rearm, 'fd_monitor/rearm', self.on_rearm)
        self.create_timer(1.0, self.publish_diagnostics, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.invalid = 0
        self.received = StreamGaps()    # every end_effector stamp received, usable or not: what transport lost
        what = (f'model {model.model_id[:12]} ({len(model.nodes)} nodes)' if isinstance(model, ConstantModel) else
                f'{len(models)} task patterns ({", ".join(model.names)})')
        self.get_logger().info(f'{what}, T = {config.window_length:g} s, warm-up {config.warmup:g} s, thresholds '
                               f'{list(config.thresholds)}'
                               + (f' ({self.thresholds_note})' if self.thresholds_note else ''))

    @staticmethod
    def load_model(p: dict) -> tuple:
        """(what the detector judges with: the ConstantModel or the TaskPatterns; its models)."""
        if bool(p['model_file']) == bool(p['patterns_folder']):
            raise ValueError('parameter model_file or patterns_folder: give one (a model .npz written by train, or a '
                             'folder of task models written by train --task)')
        if p['model_file']:
            model = ConstantModel.load(p['model_file'])
            models = [model]
        else:
            model = TaskPatterns.load(p['patterns_folder'])
            models = model.models
            if p['task_patterns'] is not None and list(p['task_patterns']) != model.names:
                raise ValueError(f'parameter task_patterns: the thresholds are for the tasks '
                                 f'{list(p["task_patterns"])}, {p["patterns_folder"]} holds {model.names}')
            if len({m.metadata.get('plant', '') for m in models}) > 1:
                raise ValueError(f'patterns_folder: its models were trained on different plants: '
                                 f'{sorted({m.metadata.get("plant", "") for m in models})}')
        if models[0].C_r.shape[0] != 6 or models[0].m != 3:
            raise ValueError(f'the model has {models[0].C_r.shape[0]} outputs and {models[0].m} inputs; '
                             'end_effector carries 6 and actuator_cmd 3')
        return model, models

    def set_plant(self, plant: str) -> None:
        """The plant monitored; a WARN (log and /diagnostics) if the model was trained on another."""
        self.plant = plant
        self.plant_mismatch = bool(self.plant and self.model_plant and self.plant != self.model_plant)
        if self.plant_mismatch:
            self.get_logger().warn(f'the model was trained on {self.model_plant!r}, not on the plant monitored '
                                   f'({self.plant!r}): its residuals may not mean a fault')

    def on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            announced = next((kv.value for kv in status.values if kv.key == 'plant_identity'), '')
            if status.name.startswith('fem_sim') and announced and self._diagnostics_sub is not None:
                self.set_plant(announced)
                self.destroy_subscription(self._diagnostics_sub)    # once known, /diagnostics is not read
                self._diagnostics_sub = None

    @staticmethod
    def make_isolator(p: dict, model, config: DetectorConfig) -> FaultIsolator:
        """The bank of ``bank_folder`` (its healthy model must be ``model_file``'s) and the isolation parameters."""
        bank = ModelBank.load(p['bank_folder'])
        if bank.healthy.model_id != model.model_id:
            raise ValueError(f'bank_folder: its healthy model ({bank.healthy.model_id[:12]}) is not model_file\'s '
                             f'({model.model_id[:12]}): train_bank --healthy <model_file>')
        iso = IsolatorConfig(**{name: p[f'isolation_{name}'] for name in vars(IsolatorConfig())})
        return FaultIsolator(bank.entries, config.thresholds, config.observer_gain, iso)

    def now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def on_command(self, msg: ActuatorCommand) -> None:
        stamp = to_seconds(msg.header.stamp)
        problem = self.detector.command(stamp if stamp > 0 else self.now(), msg.u)
        if problem:
            self.get_logger().warn(f'actuator_cmd rejected: {problem}', throttle_duration_sec=5.0)
        for status in self.detector.release():          # samples that waited for this command
            self.publish_status(status)

    def on_actuator_state(self, msg: ActuatorState) -> None:
        if msg.pressure_known:                         # the prototype reports none: then the bank alone isolates
            problem = self.detector.pressure(to_seconds(msg.header.stamp), msg.chamber_pressure)
            if problem:
                self.get_logger().warn(f'actuator_state pressures rejected: {problem}', throttle_duration_sec=5.0)

    def on_end_effector(self, msg: EndEffectorState) -> None:
        stamp = to_seconds(msg.header.stamp)
        self.received.add(stamp)
        if msg.header.frame_id not in ('', self.frame_id):
            self.invalid += 1
            self.get_logger().warn(f'end_effector in frame {msg.header.frame_id!r}, the model is in '
                                   f'{self.frame_id!r}: sample refused', throttle_duration_sec=5.0)
            return
        if not (msg.valid and msg.velocity_valid):
            self.invalid += 1                  # a gap: STALE after stale_timeout, never a residual
            return
        p, v = msg.position, msg.velocity
        rejected = self.detector.counters.rejected_samples
        for status in self.detector.submit(stamp, [p.x, p.y, p.z, v.x, v.y, v.z], arrival=self.now()):
            self.publish_status(status)
        if self.detector.counters.rejected_samples > rejected:
            self.get_logger().warn('end_effector sample rejected (non-finite or out of order)',
                                   throttle_duration_sec=5.0)

    def publish_status(self, status) -> None:
        out = FaultStatus(state=status.state, y_bar=status.y_bar.tolist(), y=status.y.tolist(),
                          residual=status.residual.tolist(), threshold=self.detector.thresholds.tolist(),
                          exceeded=status.exceeded.tolist(), fault=status.state == FAULT,
                          window_length=self.detector.config.window_length,
                          model_id=self.detector.model.model_id, task=status.pattern)
        out.header.stamp, out.header.frame_id = to_stamp(status.t), self.frame_id
        alarm = self.detector.latest_alarm
        if alarm is not None and alarm.t_d == status.t and status.state == FAULT:
            self.publish_alarm(alarm)
        self.status_pub.publish(out)
        isolator = self.detector.isolator
        while isolator is not None and self.diagnoses_published < len(isolator.diagnoses):
            self.publish_diagnosis(isolator.diagnoses[self.diagnoses_published], isolator.modes)
            self.diagnoses_published += 1

    def publish_alarm(self, alarm) -> None:
        msg = FaultAlarm(detection_time=to_stamp(alarm.t_d), alarm_id=alarm.alarm_id, channels=alarm.channels,
                         residual=alarm.residual.tolist(), threshold=alarm.threshold.tolist(),
                         model_id=self.detector.model.model_id, message=alarm.message)
        msg.header.stamp, msg.header.frame_id = self.get_clock().now().to_msg(), self.frame_id
        self.alarm_pub.publish(msg)
        self.get_logger().error(alarm.message)

    def publish_diagnosis(self, d, modes) -> None:
        fault = Fault(type=FaultType.NONE, segment=SEGMENT_ALL)
        if d.mode is not None:
            fault.type = int(FaultType.parse(d.mode[0]))
            fault.segment = SEGMENT_ALL if d.mode[1] is None else d.mode[1]
        segment_isolated = d.mode is not None and (d.mode[1] is not None or d.mode[0] not in SEGMENTED)
        msg = FaultDiagnosis(alarm_id=d.alarm_id, detection_time=to_stamp(d.t_d), isolation_time=to_stamp(d.at),
                             isolated=d.mode is not None, fault=fault, segment_isolated=segment_isolated,
                             ratio=float(min(d.ratio, 1e300)), segment_evidence=d.evidence,
                             modes=[mode_name(m) for m in modes], scores=[float(x) for x in d.scores],
                             message=d.message)
        msg.header.stamp, msg.header.frame_id = self.get_clock().now().to_msg(), self.frame_id
        self.diagnosis_pub.publish(msg)
        (self.get_logger().error if d.mode is not None else self.get_logger().warn)(d.message)

    def on_rearm(self, request, response):
        was = STATE_NAMES[self.detector.state]
        self.detector.rearm()
        response.success, response.message = True, f're-armed (was {was}): {request.reason or "no reason given"}'
        self.get_logger().info(response.message)
        return response

    def publish_diagnostics(self) -> None:
        det = self.detector
        if det.check_stale(self.now()):
            for held in det.release(flush=True):          # no newer data: what waited for commands is all there is
                self.publish_status(held)
        status = DiagnosticStatus(name='fd_monitor: fault detection', hardware_id='softfd')
        if det.state == FAULT:
            status.level, status.message = DiagnosticStatus.ERROR, det.latest_alarm.message
        elif det.state == STALE:
            status.level, status.message = DiagnosticStatus.STALE, 'no valid end_effector sample within ' \
                f'{det.config.stale_timeout:g} s'
        elif det.state == UNTRAINED:
            status.level, status.message = DiagnosticStatus.WARN, (
                'untrained: the commands drive the trunk where the model was not trained; no decision '
                f'({det.untrained_share(60.0):.0%} of the last minute not judged)')
        elif self.plant_mismatch:
            status.level, status.message = DiagnosticStatus.WARN, (
                f'{STATE_NAMES[det.state]}; the model was trained on {self.model_plant!r}, the plant is {self.plant!r}')
        else:
            status.level, status.message = DiagnosticStatus.OK, STATE_NAMES[det.state]
        c = det.counters
        values = {'samples': c.samples, 'rejected_samples': c.rejected_samples, 'invalid_samples': self.invalid,
                  **self.received.as_dict(), 'bridged_gaps': c.bridged, 'restarts': c.restarts,
                  'rejected_commands': c.rejected_commands, 'rejected_pressures': c.rejected_pressures,
                  'late_commands': det.commands.late,
                  'alarms': len(det.alarms), 'model_id': det.model.model_id, 'thresholds': self.thresholds_note,
                  **({'task_pattern': det.pattern, 'pattern_changes': c.pattern_changes} if det.patterns else {}),
                  'judged_time': round(c.judged_time, 3), 'untrained_time': round(c.untrained_time, 3),
                  'untrained_share_last_minute': det.untrained_share(60.0), 'model_plant': self.model_plant,
                  'plant': self.plant, 'plant_mismatch': self.plant_mismatch,
                  'predicted_false_alarms_per_hour': self.predicted_rate}
        status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self.diag_pub.publish(msg)


def main(args=None) -> int:
    return run(FDMonitorNode, 'fd_monitor', args)


if __name__ == '__main__':
    sys.exit(main())
