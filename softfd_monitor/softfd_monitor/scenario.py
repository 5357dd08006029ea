"""Scenario files and their results, for the ``scenario`` runner (no ROS here).

A scenario file (YAML) describes one run of the simulated robot:

    seed: 1                      # mocap noise and dropouts
    duration: 30.0               # s of sim time
    input: {type: sine, ...}     # the input-program schema (softfd_sim.input_program)
    mocap: {noise_std: 2.0e-5, dropout_rate: 0.0, latency: 0.0}    # m, probability per marker, s
    model: models/model.npz      # or a folder of task patterns (train --task); null: no fd_monitor (to record)
    faults:                      # softfd_sim.faults.parse_faults
      - {type: tube_blocked, segment: 0, magnitude: 1.0, at: 18.0}

and optionally

    thresholds: thresholds.yaml  # calibrate_thresholds output, or a list of 6 numbers (one model)
    bank: bank                   # a model bank folder (train_bank): fd_monitor isolates each alarm
    monitor: {warmup: 10.0, window_length: 1.5, observer_gain: 2.0}   # fd_monitor parameters
    mocap_state: {velocity_window: 0.2}                                 # mocap_state parameters
    mesh: default                # fem_sim mesh
    element_order: 1             # fem_sim element order: 1 linear, 2 quadratic tetrahedra
    reduced_model: trunk.npz     # fem_sim steps this hyper-reduced model (softfd_sim.reduced_model)
    plant: prototype             # fem_sim plant (softfd_sim.trunk.PLANTS: prototype | legacy)
    record: [actuator_cmd, end_effector]   # topics recorded to <output folder>/bag
    links:                       # lossy, late hops (softfd_sim.network_link), one link_relay each
      - {topic: mocap/markers, to: mocap_state, drop_rate: 0.01, delay: 0.015, jitter: 0.01, seed: 1}

A link puts a ``link_relay`` between ``topic``'s publisher and the node ``to`` (its subscription remapped
to the relay's output); ``keep_order`` (default true) and ``seed`` (default 0) are optional. Relative
paths are relative to the scenario file. Unknown keys and invalid
values raise ValueError naming them. The result (`result`) is the JSON of
ARCHITECTURE.md: ``faults`` (type, segment, onset, detected_at, delay, and with a bank ``isolated``:
{type, segment, at} of the alarm's diagnosis, type and segment null when it answered unknown, segment
null when it told the type but not the segment; null when there was no diagnosis),
``false_alarms``, ``alarm_count``, ``duration``, ``wall_time`` (the runner
adds ``gaps`` and ``samples_lost``, and with a model `judged`'s ``judged_time``, ``untrained_time``,
``judged_share``, ``model_plant`` and ``plant_mismatch``). `first_alarm` re-decides a recorded
run's FD signals under other thresholds (what another rule would have done).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from softfd_monitor.fault_detector import FAULT, MONITORING
from softfd_sim.faults import SEGMENT_ALL, Fault, parse_faults
from softfd_sim.input_program import InputProgram
from softfd_sim.network_link import LinkConfig
from softfd_sim.sim_driver import DriverConfig

REQUIRED = ('seed', 'duration', 'input', 'mocap', 'model', 'faults')
OPTIONAL = ('thresholds', 'bank', 'monitor', 'mocap_state', 'mesh', 'element_order', 'reduced_model', 'plant',
            'record', 'links')
#: topics a link may carry, with their type, and the nodes that subscribe them
LINKABLE = {'mocap/markers': ('softfd_msgs/msg/Markers', ('mocap_state',)),
            'end_effector': ('softfd_msgs/msg/EndEffectorState', ('fd_monitor', 'record'))}
LINK_KEYS = ('topic', 'to', 'drop_rate', 'delay', 'jitter', 'keep_order', 'seed')
MOCAP_KEYS = {'noise_std': 0.0, 'dropout_rate': 0.0, 'latency': 0.0}
MONITOR_KEYS = ('warmup', 'resume_warmup', 'window_length', 'observer_gain', 'stale_timeout')
MOCAP_STATE_KEYS = ('velocity_window', 'max_fit_residual', 'min_markers', 'max_gap', 'stale_timeout')


def _number(value, where: str, low: float = -np.inf, high: float = np.inf, low_open: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
        raise ValueError(f'{where} must be a finite number, got {value!r}')
    if value < low or value > high or (low_open and value == low):
        bound = f'{"(" if low_open else "["}{low:g}, {high:g}]'
        raise ValueError(f'{where} must be in {bound}, got {value!r}')
    return float(value)


def _seed(value, where: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise ValueError(f'{where} must be an integer >= 0, got {value!r}')
    return value


def _mapping(doc, key: str, allowed) -> dict:
    value = doc.get(key) or {}
    if not isinstance(value, dict):
        raise ValueError(f'{key} must be a mapping, got {type(value).__name__}')
    unknown = sorted(set(value) - set(allowed))
    if unknown:
        raise ValueError(f'{key}: unknown key(s) {", ".join(unknown)} (allowed: {", ".join(sorted(allowed))})')
    return value


@dataclass(frozen=True)
class Link:
    """A lossy hop on ``topic`` (a key of LINKABLE) in front of the node ``to``."""

    topic: str
    to: str
    config: LinkConfig

    @property
    def type(self) -> str:
        return LINKABLE[self.topic][0]

    @property
    def output(self) -> str:
        """The relay's output topic, which ``to`` subscribes instead of ``topic``."""
        return f'{self.topic}_link'


def _links(entries) -> list[Link]:
    if not isinstance(entries, list):
        raise ValueError(f'links must be a list, got {type(entries).__name__}')
    links = []
    for k, entry in enumerate(entries):
        where = f'links[{k}]'
        if not isinstance(entry, dict):
            raise ValueError(f'{where} must be a mapping')
        unknown = sorted(set(entry) - set(LINK_KEYS))
        if unknown:
            raise ValueError(f'{where}: unknown key(s) {", ".join(unknown)} (allowed: {", ".join(LINK_KEYS)})')
        topic, to = entry.get('topic'), entry.get('to')
        if topic not in LINKABLE:
            raise ValueError(f'{where}.topic must be one of {", ".join(LINKABLE)}, got {topic!r}')
        if to not in LINKABLE[topic][1]:
            raise ValueError(f'{where}.to: {topic} is subscribed by {", ".join(LINKABLE[topic][1])}, got {to!r}')
        if any(link.topic == topic and link.to == to for link in links):
            raise ValueError(f'{where}: a second link on {topic} to {to}')
        seed = _seed(entry.get('seed', 0), f'{where}.seed')
        if not isinstance(entry.get('keep_order', True), bool):
            raise ValueError(f'{where}.keep_order must be true or false')
        numbers = {key: _number(entry.get(key, 0.0), f'{where}.{key}') for key in ('drop_rate', 'delay', 'jitter')}
        try:
            config = LinkConfig(**numbers, keep_order=entry.get('keep_order', True), seed=seed)
        except ValueError as exc:
            raise ValueError(f'{where}: {exc}') from None
        links.append(Link(topic, to, config))
    return links


@dataclass
class Scenario:
    seed: int
    duration: float
    program: InputProgram
    mocap: dict
    model: Path | None
    faults: list[Fault]
    thresholds: Path | list | None = None
    monitor: dict = field(default_factory=dict)
    mocap_state: dict = field(default_factory=dict)
    mesh: str = 'default'
    plant: str = 'prototype'
    record: list = field(default_factory=list)
    source: str = ''
    bank: Path | None = None
    links: list = field(default_factory=list)     # [Link]
    element_order: int = 1
    reduced_model: Path | None = None

    @classmethod
    def from_mapping(cls, doc, base: Path = Path('.'), source: str = '') -> 'Scenario':
        if not isinstance(doc, dict):
            raise ValueError(f'{source or "scenario"}: must be a mapping')
        unknown = sorted(set(doc) - set(REQUIRED) - set(OPTIONAL))
        if unknown:
            raise ValueError(f'unknown key(s) {", ".join(unknown)} (allowed: {", ".join(REQUIRED + OPTIONAL)})')
        missing = [k for k in REQUIRED if k not in doc]
        if missing:
            raise ValueError(f'missing key(s) {", ".join(missing)}')
        seed = _seed(doc['seed'], 'seed')
        duration = _number(doc['duration'], 'duration', 0.0, 1e6, low_open=True)
        program = InputProgram.from_mapping(doc['input'])
        mocap = {**MOCAP_KEYS, **_mapping(doc, 'mocap', MOCAP_KEYS)}
        _number(mocap['noise_std'], 'mocap.noise_std', 0.0, 0.01)
        if _number(mocap['dropout_rate'], 'mocap.dropout_rate', 0.0, 1.0) == 1.0:
            raise ValueError('mocap.dropout_rate must be < 1 (1 hides every marker of every frame), got 1.0')
        _number(mocap['latency'], 'mocap.latency', 0.0, 1.0)
        model = doc['model']
        if model is not None and not isinstance(model, str):
            raise ValueError(f'model must be a path or null, got {model!r}')
        faults = parse_faults(doc['faults'])
        late = [f'faults[{k}]' for k, f in enumerate(faults) if f.onset >= duration]
        if late:
            raise ValueError(f'{", ".join(late)}: onset at or after the end of the run ({duration:g} s)')
        thresholds = doc.get('thresholds')
        if isinstance(thresholds, list):
            if len(thresholds) != 6:
                raise ValueError(f'thresholds: need 6 numbers, got {len(thresholds)}')
            thresholds = [_number(x, f'thresholds[{k}]', 0.0, np.inf, low_open=True) for k, x in enumerate(thresholds)]
        elif thresholds is not None and not isinstance(thresholds, str):
            raise ValueError(f'thresholds must be a file path or a list of 6 numbers, got {thresholds!r}')
        monitor = _mapping(doc, 'monitor', MONITOR_KEYS)
        for k, v in monitor.items():
            _number(v, f'monitor.{k}', 0.0)
        mocap_state = _mapping(doc, 'mocap_state', MOCAP_STATE_KEYS)
        for k, v in mocap_state.items():
            _number(v, f'mocap_state.{k}', 0.0)
        mesh, element_order = doc.get('mesh', 'default'), doc.get('element_order', 1)
        plant_name = doc.get('plant', 'prototype')
        try:            # fem_sim's own rules for its parameters, applied here before any process starts
            DriverConfig(mesh=mesh, element_order=element_order, plant=plant_name).validate()
        except ValueError as exc:
            raise ValueError(str(exc).removeprefix('parameter ')) from None
        record = doc.get('record') or []
        if not isinstance(record, list) or not all(isinstance(t, str) and t for t in record):
            raise ValueError(f'record must be a list of topic names, got {record!r}')
        bank = doc.get('bank')
        if bank is not None and not isinstance(bank, str):
            raise ValueError(f'bank must be a model bank folder, got {bank!r}')
        if (model is None) and (thresholds is not None or monitor or bank is not None):
            raise ValueError('thresholds, bank and monitor need a model')
        links = _links(doc.get('links') or [])
        for link in links:
            if (link.to == 'fd_monitor' and model is None) or (link.to == 'record' and link.topic not in record):
                raise ValueError(f'links: {link.to} does not run in this scenario'
                                 + (' (no model)' if link.to == 'fd_monitor' else f' ({link.topic} not recorded)'))
        resolve = lambda p: Path(p) if Path(p).is_absolute() else base / p   # noqa: E731
        if bank is not None and not resolve(bank).is_dir():
            raise ValueError(f'bank: {resolve(bank)} is not a folder (train_bank writes one)')
        reduced = doc.get('reduced_model')
        if reduced is not None and not (isinstance(reduced, str) and reduced and resolve(reduced).is_file()):
            raise ValueError(f'reduced_model: {reduced!r} is not a file (bench/reduced_plant.py --save-model '
                             'writes one)')
        return cls(seed, duration, program, mocap, resolve(model) if model else None, faults,
                   resolve(thresholds) if isinstance(thresholds, str) else thresholds, monitor, mocap_state, mesh,
                   plant_name, record, source, resolve(bank) if bank else None, links, element_order,
                   resolve(reduced) if reduced else None)

    @classmethod
    def from_yaml(cls, path) -> 'Scenario':
        path = Path(path)
        try:
            doc = yaml.safe_load(path.read_text(encoding='utf-8'))
        except (OSError, yaml.YAMLError) as exc:
            raise ValueError(f'cannot read scenario {path}: {exc}') from None
        try:
            return cls.from_mapping(doc, path.parent, str(path))
        except ValueError as exc:
            raise ValueError(f'{path}: {exc}') from None

    def driver_config(self) -> DriverConfig:
        """The simulated plant's part of fem_sim's configuration (mesh, elements, reduced model, plant)."""
        return DriverConfig(mesh=self.mesh, element_order=self.element_order, plant=self.plant,
                            reduced_model=str(self.reduced_model) if self.reduced_model else '')

    def fault_document(self) -> dict:
        """The ``faults:`` list for fem_sim's fault_schedule file."""
        return {'faults': [{'type': f.type.name.lower(), 'segment': 'all' if f.segment == SEGMENT_ALL else f.segment,
                            'magnitude': f.magnitude, 'at': f.onset} for f in self.faults]}


def result(faults: list[Fault], alarm_times: list[float], duration: float, wall_time: float,
           diagnoses: dict | None = None) -> dict:
    """The scenario result: each fault detected by the first alarm at or after its onset.

    Alarms before the first onset (or all, in a healthy run) are false alarms.
    The fault_alarm is latched, so a second fault after a detection is only
    seen again once the monitor is re-armed (the runner does not re-arm).
    ``diagnoses`` ({detection time: (type or None, segment, at)}, from fault_diagnosis) gives each
    detected fault its ``isolated`` entry; without it the entries are left out (no bank).
    """
    alarm_times = sorted(alarm_times)
    first_onset = min((f.onset for f in faults), default=np.inf)
    out = []
    for f in sorted(faults, key=lambda f: f.onset):
        after = [t for t in alarm_times if t >= f.onset]
        detected = after[0] if after else None
        out.append({'type': f.type.name.lower(), 'segment': 'all' if f.segment == SEGMENT_ALL else int(f.segment),
                    'magnitude': f.magnitude, 'onset': f.onset, 'detected_at': detected,
                    'delay': None if detected is None else detected - f.onset})
        if diagnoses is not None:
            d = diagnoses.get(detected)
            out[-1]['isolated'] = None if d is None else {'type': d[0], 'segment': d[1], 'at': d[2]}
    return {'faults': out, 'false_alarms': [t for t in alarm_times if t < first_onset],
            'alarm_count': len(alarm_times), 'duration': duration, 'wall_time': wall_time}


def judged(values: dict) -> dict:
    """The result's share of the monitored time judged and the plant check, from fd_monitor's last /diagnostics
    values: ``judged_time``, ``untrained_time`` (s after the warm-up), ``judged_share`` (None if none),
    ``model_plant`` (the plant the model was trained on, '' if it does not say), ``plant_mismatch``."""
    judged_time, untrained = float(values.get('judged_time', 0.0)), float(values.get('untrained_time', 0.0))
    total = judged_time + untrained
    return {'judged_time': judged_time, 'untrained_time': untrained,
            'judged_share': judged_time / total if total > 0 else None, 'model_plant': values.get('model_plant', ''),
            'plant_mismatch': values.get('plant_mismatch') == 'True'}


def first_alarm(status: dict, thresholds) -> float | None:
    """The stamp at which the fd_status series ``status`` (`ros_scenario.Watcher.status_arrays`) would first
    have alarmed under ``thresholds`` (p,): the first sample past the warm-up (state monitoring or fault)
    with a residual over its threshold; None if none. The residuals do not depend on the thresholds."""
    deciding = (status['state'] == MONITORING) | (status['state'] == FAULT)
    over = deciding & np.any(status['residual'] > np.asarray(thresholds, float), axis=1)
    return float(status['t'][np.argmax(over)]) if over.any() else None
