"""The demo: its plan makes valid scenario files, and the shortened plan runs end to end through the real
nodes (a fault detected after its onset, no false alarm, the report and its figures written)."""

import json
import re
from pathlib import Path

import numpy as np
import pytest

from softfd_monitor.demo import PHASES, Demo, Plan, timing_table
from softfd_monitor.scenario import Scenario


def test_every_scenario_the_plan_writes_is_valid(tmp_path):
    for plan in (Plan(), Plan.quick(), Plan().on_legacy(), Plan.quick().on_legacy()):
        tasks = plan.held_out_tasks()
        docs = [plan.scenario(1, plan.run_duration, 'model.npz', record=('actuator_cmd',)),
                *[plan.scenario(2, plan.run_duration, 'model.npz', [f], thresholds='th.yaml', program=task.program)
                  for f, task in zip(plan.faults, tasks)]]
        for doc in docs:
            sc = Scenario.from_mapping(doc, tmp_path)
            assert sc.duration > max((f.onset for f in sc.faults), default=0) > plan.warmup or not sc.faults
            assert sc.plant == plan.plant and sc.mocap['dropout_rate'] == plan.mocap_dropout


def test_a_plan_survives_the_demo_json(tmp_path):
    """fd_soak runs the plan a demo ran: Plan.from_dict of demo.json's plan (JSON lists back to tuples)."""
    for plan in (Plan(), Plan.quick().on_legacy()):
        assert Plan.from_dict(json.loads(json.dumps({**plan.__dict__, 'block': plan.block}))) == plan


def test_the_bank_onsets_go_to_the_mocap_seeds_by_turns():
    """Every onset recorded once, on seeds 7 and 8 by turns; a seed with no onset left records nothing."""
    assert Plan().bank_runs() == [(7, (18.5, 20.5, 22.5, 24.5)), (8, (19.5, 21.5, 23.5, 25.5))]
    assert Plan.quick().bank_runs() == [(7, (14.5,))]
    assert Plan(bank_onsets=()).bank_runs() == []
    with pytest.raises(ValueError, match='bank_seeds: no mocap seed'):
        Plan(bank_seeds=()).bank_runs()


def test_the_prototype_plan_extends_the_trunk_with_a_common_term():
    """On the prototype plant the chambers' summed command moves (the trunk extends), on the legacy plant it
    stays constant; both keep the input period and |u| <= 1."""
    from softfd_sim.input_program import InputProgram
    t = np.linspace(0.0, 8.0, 401)
    for plan, swing in ((Plan().on_legacy(), 0.0), (Plan(), 6 * 0.4)):
        program = InputProgram.from_mapping(plan.program())
        u = np.array([program(x) for x in t])
        assert np.ptp(u.sum(axis=1)) == pytest.approx(swing, abs=1e-3)
        assert np.abs(u).max() <= 1.0
        np.testing.assert_allclose(program(3.1 + plan.period), program(3.1), atol=1e-12)


def test_fem_sim_and_excitation_by_hand_run_the_demos_plant_and_reference_task():
    """A newcomer's `ros2 run softfd_sim fem_sim` and `excitation` with their defaults: the plant and the task the
    demo's model is trained on, not another that would alarm at once."""
    from ament_index_python.packages import get_package_share_directory
    from softfd_sim.input_program import InputProgram
    from softfd_sim.sim_driver import SHIPPED, plant_identity
    plan = Plan()
    assert plant_identity(SHIPPED) == plant_identity(plan.driver_config())
    shipped = InputProgram.from_yaml(f'{get_package_share_directory("softfd_sim")}/config/training_program.yaml')
    reference = InputProgram.from_mapping(plan.program())
    for t in np.linspace(0.0, 16.0, 161):
        np.testing.assert_allclose(shipped(t), reference(t), atol=1e-12)


def test_table_marks_misses_and_paper_delays(tmp_path):
    demo = Demo(Plan.quick(), tmp_path)
    lost = {'samples_lost': {'mocap_state': 0, 'fd_monitor': 2}, 'gaps': {'mocap_state': 0, 'fd_monitor': 1}}
    task = {'task': {'name': 'task_1000', 'kind': 'orbit', 'period': 8.0}}
    results = [('fault_segment_stuck', {'faults': [{'type': 'segment_stuck', 'segment': 0, 'onset': 10.0,
                                                    'detected_at': None, 'delay': None}],
                                        'false_alarms': [], 'wall_time': 1.0, **lost, **task, 'judged_time': 15.0,
                                        'untrained_time': 5.0, 'judged_share': 0.75}),
               ('healthy_1', {'faults': [], 'false_alarms': [3.5], 'wall_time': 1.0, **lost,
                              'task': {'name': 'outside_vacuum', 'kind': 'hold', 'period': float('inf')},
                              'judged_time': 0.0, 'untrained_time': 20.0, 'judged_share': 0.0})]
    calibration = {'thresholds': [1.0] * 6, 'rule': 'rate', 'target_rate_per_hour': 0.01, 'runs': 1,
                   'monitored_time': 50.0, 'blocks': 12, 'block_length': 4.0, 'predicted_rate_per_hour': 0.01,
                   'model_id': 'abc', 'rules': {'margin': {'thresholds': [2.0] * 6, 'predicted_rate_per_hour': 1e-9}}}
    measured = {'observer': {'gain': 2.0, 'nrmse': [0.1] * 6}, 'open_loop': {'horizon': 1.0, 'nrmse': [0.2] * 6}}
    evaluation = {'channels': ['x', 'y', 'z', 'vx', 'vy', 'vz'], **measured,
                  'baselines': {'linear': {'observer': {'gain': 2.0, 'nrmse': [0.3] * 6},
                                           'open_loop': {'horizon': 1.0, 'nrmse': [None] * 6}}}}
    summary = demo.summary(results, calibration, evaluation)
    assert '| linear | diverged | diverged | diverged | diverged | diverged | diverged |' in summary['evaluation_table']
    assert '| softfd identifier | 0.100 | 0.100 | 0.100 | 0.100 | 0.100 | 0.100 |' in summary['evaluation_table']
    assert not summary['all_detected'] and summary['false_alarms_total'] == 1
    assert summary['samples_lost_total'] == 4                     # what fd_monitor missed, over both runs
    table = demo.table(summary)
    assert ('| fault_segment_stuck | task_1000 (orbit, 8.0 s) | 75% | segment_stuck (segment 0) | 10.00 | - | missed | - '
            '| 2.89 | - | 0 | 0 / 2 |') in table
    assert '| healthy_1 | outside_vacuum (hold) | 0% | none | - | - | - | - | - | - | 1 | 0 / 2 |' in table
    assert summary['judged_share'] == pytest.approx(15.0 / 40.0)      # pooled over the runs' time
    assert summary['isolation'] is None                            # no bank: no isolation counted


@pytest.mark.parametrize('isolated, cell', [
    (None, 'no answer'),
    ({'type': None, 'segment': None, 'at': 11.5}, 'unknown at 11.50'),
    ({'type': 'tube_blocked', 'segment': 1, 'at': 11.25}, 'tube_blocked (segment 1) at 11.25: right'),
    ({'type': 'tube_blocked', 'segment': 2, 'at': 11.25}, 'tube_blocked (segment 2) at 11.25: type right'),
    ({'type': 'tube_blocked', 'segment': None, 'at': 12.0}, 'tube_blocked (segment not told) at 12.00: type right'),
    ({'type': 'segment_stuck', 'segment': 1, 'at': 11.0}, 'segment_stuck (segment 1) at 11.00: wrong')])
def test_the_table_says_how_each_alarm_was_isolated(tmp_path, isolated, cell):
    from softfd_monitor.demo import isolated_as
    demo = Demo(Plan.quick(), tmp_path)
    lost = {'samples_lost': {'mocap_state': 0, 'fd_monitor': 0}, 'gaps': {'mocap_state': 0, 'fd_monitor': 0}}
    fault = {'type': 'tube_blocked', 'segment': 1, 'onset': 10.0, 'detected_at': 10.5, 'delay': 0.5, 'isolated': isolated}
    task = {'task': {'name': 'task_1000', 'kind': 'orbit', 'period': 8.0}}
    results = [('fault_tube_blocked', {'faults': [fault], 'false_alarms': [], 'wall_time': 1.0, **lost, **task}),
               ('healthy_1', {'faults': [], 'false_alarms': [], 'wall_time': 1.0, **lost, **task})]
    calibration = {'thresholds': [1.0] * 6, 'rule': 'rate', 'target_rate_per_hour': 0.01, 'runs': 1,
                   'monitored_time': 50.0, 'blocks': 12, 'block_length': 4.0, 'predicted_rate_per_hour': 0.01,
                   'model_id': 'abc', 'rules': {'margin': {'thresholds': [2.0] * 6, 'predicted_rate_per_hour': 1e-9}}}
    evaluation = {'channels': ['x', 'y', 'z', 'vx', 'vy', 'vz'], 'observer': {'gain': 2.0, 'nrmse': [0.1] * 6},
                  'open_loop': {'horizon': 1.0, 'nrmse': [0.2] * 6}, 'baselines': {}}
    summary = demo.summary(results, calibration, evaluation)
    assert f'| 0.50 | - | 1.09 | {cell} | 0 | 0 / 0 |' in demo.table(summary)
    assert isolated_as(summary['rows'][1]) == '-'                   # a healthy run has no diagnosis to show
    right = isolated is not None and isolated['type'] == 'tube_blocked'
    assert summary['isolation'] == {'faults': 1, 'type_right': int(right),
                                    'type_and_segment_right': int(right and isolated['segment'] == 1),
                                    'unknown': int(isolated is not None and isolated['type'] is None)}


@pytest.mark.slow
def test_quick_demo_end_to_end(quick_demo):
    """The quick plan on the demo's plant (the converged trunk, reduced): trained on the small envelope's orbits,
    monitoring tasks drawn from it. The run itself: the ``quick_demo`` fixture (conftest.py), shared with the
    multi-host test."""
    out, returncode, stdout, stderr = quick_demo
    assert returncode == 0, stdout[-3000:] + stderr[-3000:]
    summary = json.loads((out / 'demo.json').read_text())
    (fault,) = [r for r in summary['rows'] if r['fault'] != 'none']
    assert fault['onset'] < fault['detected_at'] < fault['onset'] + 5.0
    assert summary['false_alarms_total'] == 0 and summary['healthy_runs'] == 2      # one outside the envelope
    assert [r['task'] for r in summary['rows']] == [t.name for t in Plan.quick().held_out_tasks()]
    assert summary['judged_share'] > 0.5 and not summary['plant_mismatch']
    model = json.loads((out / 'evaluation.json').read_text())
    assert model['task']['name'] == Plan.quick().held_out_tasks()[1].name      # evaluated on a held-out task
    for step in ('=== [1/8]', '=== [3/8]', '=== [4/8]', '=== [8/8]', 'train: 100%', 'tube_blocked_0: 100%',
                 'supply_overvoltage: 100%'):
        assert step in stdout + stderr
    # the bank: the healthy model and one per fault mode; the fault's alarm isolated (an answer, in time) or not
    from softfd_identify.model_bank import ModelBank
    assert len(ModelBank.load(out / 'bank').entries) == 8
    assert (fault['isolated'] is None
            or fault['detected_at'] <= fault['isolated']['at'] <= fault['detected_at'] + 3.0 + 0.1)
    assert summary['isolation']['faults'] == 1 and '| isolated as (sim s) |' in (out / 'report.md').read_text()
    report = (out / 'report.md').read_text()
    assert list(summary['timing']) == list(PHASES) and all(v > 0 for v in summary['timing'].values())
    assert timing_table(summary['timing']) in report and '| scenarios through the nodes | ' in stdout
    for model in ('softfd identifier', 'linear', 'sindy_linear', 'sindy_quadratic', 'persistence'):
        assert f'| {model} | ' in report                           # the baselines beside the learned model
    images = re.findall(r'!\[[^]]*\]\(([^)]+)\)', report)
    assert len(images) >= 6 and all((out / p).read_bytes()[:4] == b'\x89PNG' for p in images)
    for path in (out / 'scenarios').glob('*.yaml'):                 # the files a lab can re-run
        Scenario.from_yaml(path)
    result = json.loads((out / 'runs' / 'fault_segment_stuck' / 'result.json').read_text())
    assert set(result) >= {'faults', 'false_alarms', 'alarm_count', 'duration', 'wall_time'}
    logs = {p.name for p in (out / 'runs' / 'fault_segment_stuck').glob('*.log')}
    assert logs == {'fem_sim.log', 'mocap_state.log', 'fd_monitor.log', 'excitation.log'}


def test_the_phase_table_gives_each_steps_wall_time_and_share():
    assert timing_table({'pod': 3.0, 'scenarios': 9.0}).splitlines() == [
        '| step | wall time (s) | share |', '| --- | ---: | ---: |', '| POD basis | 3.0 | 25% |',
        '| scenarios through the nodes | 9.0 | 75% |', '| all | 12.0 | 100% |']


def test_the_command_line_picks_the_plant(tmp_path):
    from softfd_monitor.demo import arguments
    from softfd_sim import PROTOTYPE_REDUCED_MODEL
    plan, output = arguments(['--output', str(tmp_path)])
    assert (plan.element_order, plan.reduced_model, plan.mesh, output) == (2, str(PROTOTYPE_REDUCED_MODEL), 'default',
                                                                           tmp_path)
    plan, _ = arguments(['--full-fem'])
    assert (plan.element_order, plan.reduced_model, plan.mesh) == (1, '', 'default')
    plan, _ = arguments(['--paper', '--quick'])
    assert (plan.element_order, plan.reduced_model, plan.mesh, plan.period) == (1, '', 'paper', Plan.quick().period)
    plan, _ = arguments(['--reduced-model', 'trunk.npz', '--element-order', '1'])
    assert (plan.element_order, plan.reduced_model) == (1, str((Path.cwd() / 'trunk.npz').resolve()))
    plan, _ = arguments(['--plant', 'legacy'])
    assert (plan.plant, plan.element_order, plan.reduced_model) == ('legacy', 1, '')
