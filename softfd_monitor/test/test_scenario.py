"""Scenario files: validation with messages naming the key, and the result of alarms against faults."""

import pytest
import yaml

from softfd_monitor.scenario import Scenario, result
from softfd_sim.faults import Fault, FaultType

GOOD = {'seed': 3, 'duration': 30.0,
        'input': {'type': 'sine', 'amplitude': 0.6, 'period': 8.0, 'phase': [0.0, 2.0944, 4.1888]},
        'mocap': {'noise_std': 2e-5}, 'model': 'model.npz',
        'faults': [{'type': 'tube_blocked', 'segment': 0, 'magnitude': 1.0, 'at': 18.0}]}


def test_a_valid_file_loads_with_paths_relative_to_it(tmp_path):
    path = tmp_path / 'sub' / 'run.yaml'
    path.parent.mkdir()
    path.write_text(yaml.safe_dump({**GOOD, 'thresholds': 'th.yaml', 'monitor': {'warmup': 8.0}}))
    sc = Scenario.from_yaml(path)
    assert sc.model == tmp_path / 'sub' / 'model.npz' and sc.thresholds == tmp_path / 'sub' / 'th.yaml'
    assert sc.mocap == {'noise_std': 2e-5, 'dropout_rate': 0.0, 'latency': 0.0}
    assert (sc.faults[0].type, sc.faults[0].segment, sc.faults[0].onset) == (FaultType.TUBE_BLOCKED, 0, 18.0)
    assert sc.fault_document() == {'faults': [{'type': 'tube_blocked', 'segment': 0, 'magnitude': 1.0, 'at': 18.0}]}
    assert sc.monitor == {'warmup': 8.0}
    assert sc.plant == 'prototype'


def test_a_link_starts_a_relay_and_remaps_its_consumer(tmp_path):
    from softfd_monitor.ros_scenario import commands, relay_hosts
    link = {'topic': 'mocap/markers', 'to': 'mocap_state', 'drop_rate': 0.05, 'delay': 0.02, 'jitter': 0.01, 'seed': 4}
    sc = Scenario.from_mapping({**GOOD, 'links': [link]}, tmp_path)
    argv = commands(sc, tmp_path)
    assert list(argv)[-2:] == ['link_0', 'fem_sim']                  # the relay is up before the simulator starts
    relay = argv['link_0']
    for arg in ('__node:=link_0', 'input:=mocap/markers', 'output:=mocap/markers_link', 'type:=softfd_msgs/msg/Markers',
                'drop_rate:=0.05', 'delay:=0.02', 'jitter:=0.01', 'keep_order:=true', 'seed:=4'):
        assert arg in relay
    assert argv['mocap_state'][-2:] == ['-r', 'mocap/markers:=mocap/markers_link']
    assert not any('markers_link' in a for a in argv['fd_monitor'] + argv['fem_sim'])
    assert relay_hosts(sc) == {'link_0': 'mocap_state'}             # started on the host of the node it feeds


def test_the_scenario_plant_reaches_fem_sim(tmp_path):
    from softfd_monitor.ros_scenario import commands
    sc = Scenario.from_mapping({**GOOD, 'plant': 'prototype'}, tmp_path)
    argv = commands(sc, tmp_path)['fem_sim']
    assert argv[argv.index('plant:=prototype') - 1] == '-p' and 'element_order:=1' in argv
    assert argv[argv.index("reduced_model:=''") - 1] == '-p'       # the full FEM, whatever fem_sim's own default
    (tmp_path / 'trunk.npz').write_bytes(b'')          # its content is fem_sim's to check (test_sim_driver)
    sc = Scenario.from_mapping({**GOOD, 'model': None, 'element_order': 2, 'reduced_model': 'trunk.npz'}, tmp_path)
    argv = commands(sc, tmp_path)['fem_sim']
    assert 'element_order:=2' in argv and argv[argv.index(f'reduced_model:={tmp_path / "trunk.npz"}') - 1] == '-p'


@pytest.mark.parametrize('change, message', [
    ({'colour': 'red'}, r'unknown key\(s\) colour'),
    ({'seed': -1}, 'seed must be an integer >= 0'),
    ({'duration': 0}, r'duration must be in \(0'),
    ({'duration': 'long'}, 'duration must be a finite number'),
    ({'mocap': {'noise': 1e-5}}, r'mocap: unknown key\(s\) noise'),
    ({'mocap': {'dropout_rate': 2.0}}, r'mocap.dropout_rate must be in \[0, 1\]'),
    ({'mocap': {'dropout_rate': 1.0}}, r'mocap.dropout_rate must be < 1'),
    ({'input': {'type': 'square'}}, 'input.type must be one of'),
    ({'faults': [{'type': 'tube_blocked', 'at': 5.0}]}, r'faults\[0\]: tube_blocked needs segment'),
    ({'faults': [{'type': 'segment_stuck', 'segment': 1, 'at': 40.0}]}, r'faults\[0\]: onset at or after the end'),
    ({'thresholds': [1.0, 2.0]}, 'thresholds: need 6 numbers'),
    ({'thresholds': [1.0, 1.0, 1.0, 1.0, 1.0, -1.0]}, r'thresholds\[5\] must be in'),
    ({'monitor': {'window': 2.0}}, r'monitor: unknown key\(s\) window'),
    ({'mesh': 'huge'}, r"mesh: 'huge' is not one of default, fine, medium, paper"),
    ({'plant': 'real'}, 'plant must be one of legacy, prototype'),
    ({'element_order': 3}, r'element_order: 1 \(linear\) or 2 \(quadratic tetrahedra\), got 3'),
    ({'element_order': True}, r'element_order: 1 \(linear\) or 2 \(quadratic tetrahedra\), got True'),
    ({'reduced_model': 'absent.npz'}, r"reduced_model: 'absent.npz' is not a file"),
    ({'reduced_model': ''}, "reduced_model: '' is not a file"),
    ({'record': 'end_effector'}, 'record must be a list of topic names'),
    ({'model': None, 'thresholds': 'th.yaml'}, 'thresholds, bank and monitor need a model'),
    ({'links': {'topic': 'end_effector'}}, 'links must be a list'),
    ({'links': [{'topic': 'actuator_cmd', 'to': 'fem_sim'}]}, r'links\[0\].topic must be one of mocap/markers, end_effector'),
    ({'links': [{'topic': 'end_effector', 'to': 'mocap_state'}]},
     r'links\[0\].to: end_effector is subscribed by fd_monitor, record'),
    ({'links': [{'topic': 'end_effector', 'to': 'fd_monitor', 'loss': 0.1}]}, r'links\[0\]: unknown key\(s\) loss'),
    ({'links': [{'topic': 'end_effector', 'to': 'fd_monitor', 'drop_rate': 1.5}]}, r'links\[0\]: drop_rate must be in'),
    ({'links': [{'topic': 'end_effector', 'to': 'fd_monitor', 'delay': 0.01, 'jitter': 0.02}]},
     r'links\[0\]: need delay >= 0 and 0 <= jitter <= delay'),
    ({'links': [{'topic': 'end_effector', 'to': 'fd_monitor'}] * 2}, r'links\[1\]: a second link on end_effector'),
    ({'links': [{'topic': 'end_effector', 'to': 'record'}]}, r'links: record does not run in this scenario'),
    ({'model': None, 'links': [{'topic': 'end_effector', 'to': 'fd_monitor'}]}, r'fd_monitor does not run .*no model'),
])
def test_invalid_files_are_refused_naming_the_key(tmp_path, change, message):
    path = tmp_path / 'bad.yaml'
    path.write_text(yaml.safe_dump({**GOOD, **change}))
    with pytest.raises(ValueError, match=message):
        Scenario.from_yaml(path)


def test_missing_keys_and_unreadable_files(tmp_path):
    path = tmp_path / 'partial.yaml'
    path.write_text(yaml.safe_dump({k: v for k, v in GOOD.items() if k not in ('mocap', 'faults')}))
    with pytest.raises(ValueError, match=r'missing key\(s\) mocap, faults'):
        Scenario.from_yaml(path)
    with pytest.raises(ValueError, match='cannot read scenario'):
        Scenario.from_yaml(tmp_path / 'none.yaml')


def test_result_assigns_alarms_to_faults_and_counts_false_alarms():
    faults = [Fault(FaultType.SEGMENT_STUCK, 1, 1.0, 18.0), Fault(FaultType.SUPPLY_OVERVOLTAGE, 255, 1.5, 25.0)]
    out = result(faults, [19.25, 3.0], 30.0, 40.0)
    assert out['false_alarms'] == [3.0] and out['alarm_count'] == 2
    first, second = out['faults']
    assert (first['type'], first['segment'], first['detected_at'], first['delay']) == ('segment_stuck', 1, 19.25, 1.25)
    assert (second['segment'], second['detected_at'], second['delay']) == ('all', None, None)   # latched: unseen
    assert result([], [5.0], 30.0, 1.0)['false_alarms'] == [5.0]


def test_with_a_bank_each_detected_fault_gets_its_diagnosis(tmp_path):
    faults = [Fault(FaultType.TUBE_BLOCKED, 2, 1.0, 18.0), Fault(FaultType.SEGMENT_STUCK, 0, 1.0, 20.0),
              Fault(FaultType.SUPPLY_OVERVOLTAGE, 255, 1.5, 25.0)]
    out = result(faults, [18.4, 20.2, 25.3], 30.0, 40.0,
                 {18.4: ('tube_blocked', 2, 19.1), 20.2: (None, None, 23.2)})
    tube, stuck, supply = out['faults']
    assert tube['isolated'] == {'type': 'tube_blocked', 'segment': 2, 'at': 19.1}
    assert stuck['isolated'] == {'type': None, 'segment': None, 'at': 23.2}        # answered unknown
    assert supply['isolated'] is None                                              # no diagnosis (yet)
    assert 'isolated' not in result(faults, [18.4], 30.0, 40.0)['faults'][0]      # no bank
    doc = {**GOOD, 'bank': 'no_such_bank'}
    with pytest.raises(ValueError, match='bank: .*no_such_bank is not a folder'):
        Scenario.from_mapping(doc, tmp_path)
    (tmp_path / 'bank').mkdir()
    assert Scenario.from_mapping({**GOOD, 'bank': 'bank'}, tmp_path).bank == tmp_path / 'bank'
    with pytest.raises(ValueError, match='need a model'):
        Scenario.from_mapping({**GOOD, 'model': None, 'bank': 'bank'}, tmp_path)


def test_fd_monitor_is_told_the_plant_the_scenario_simulates(tmp_path):
    from softfd_monitor.parameter_file import read_parameters
    from softfd_monitor.ros_scenario import commands
    from softfd_sim import PROTOTYPE_REDUCED_MODEL
    from softfd_sim.sim_driver import plant_identity
    sc = Scenario.from_mapping({**GOOD, 'element_order': 2, 'reduced_model': str(PROTOTYPE_REDUCED_MODEL)}, tmp_path)
    argv = commands(sc, tmp_path)['fd_monitor']
    params = read_parameters(argv[argv.index('--params-file') + 1], 'fd_monitor')
    assert params['plant'] == plant_identity(sc.driver_config())
    assert params['plant'].startswith('prototype trunk, mesh default, quadratic tetrahedra, reduced model ')


def test_the_result_counts_the_time_judged_and_a_plant_mismatch():
    from softfd_monitor.scenario import judged
    out = judged({'judged_time': '27.5', 'untrained_time': '2.5', 'model_plant': 'trunk A', 'plant_mismatch': 'True'})
    assert out == {'judged_time': 27.5, 'untrained_time': 2.5, 'judged_share': pytest.approx(27.5 / 30),
                   'model_plant': 'trunk A', 'plant_mismatch': True}
    assert judged({})['judged_share'] is None and judged({})['plant_mismatch'] is False
