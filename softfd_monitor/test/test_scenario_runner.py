"""The scenario runner's clean-up (every process it started is gone after Ctrl-C and after an error) and its
data path (no sample lost beside a busy core)."""

import os
import signal
import subprocess
import time

import pytest
import yaml

pytestmark = pytest.mark.slow          # pytest.ini: node processes or long simulations

SCENARIO = {'seed': 0, 'duration': 60.0,
            'input': {'type': 'sine', 'amplitude': 0.6, 'period': 8.0, 'phase': [0.0, 2.0944, 4.1888]},
            'mocap': {'noise_std': 0.0}, 'model': None, 'faults': []}


def children_of(folder):
    """PIDs of processes whose command line names the run folder (fem_sim and excitation do)."""
    out = subprocess.run(['pgrep', '-f', str(folder)], capture_output=True, text=True).stdout
    return [int(p) for p in out.split()]


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_ctrl_c_or_kill_stops_every_process(installed, tmp_path, sig):
    path = tmp_path / 'run.yaml'
    path.write_text(yaml.safe_dump(SCENARIO))
    out = tmp_path / 'out'
    proc = subprocess.Popen([str(installed('softfd_monitor', 'scenario')), str(path), '--output', str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and not (out / 'fem_sim.log').exists():
        time.sleep(0.2)
    time.sleep(3.0)                                         # running
    assert children_of(out), 'the runner should have started its nodes'
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130 and 'every process stopped' in err
    assert children_of(out) == []


def test_a_node_that_fails_ends_the_run_with_its_log_and_stops_the_rest(installed, tmp_path):
    (tmp_path / 'broken.npz').write_bytes(b'not a model')
    path = tmp_path / 'run.yaml'
    path.write_text(yaml.safe_dump({**SCENARIO, 'model': 'broken.npz'}))
    out = tmp_path / 'out'
    result = subprocess.run([str(installed('softfd_monitor', 'scenario')), str(path), '--output', str(out)],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 2 and 'fd_monitor exited with code 2' in result.stderr
    assert 'broken.npz' in result.stderr                   # the node's own reason, from its log
    assert children_of(out) == []


def test_a_stalled_simulation_ends_the_run_and_stops_every_process(installed, tmp_path):
    """--stall 0.3: the simulator's start-up alone (mesh, factor, discovery) keeps sim time at 0 longer."""
    path = tmp_path / 'run.yaml'
    path.write_text(yaml.safe_dump(SCENARIO))
    out = tmp_path / 'out'
    result = subprocess.run([str(installed('softfd_monitor', 'scenario')), str(path), '--output', str(out),
                             '--stall', '0.3'], capture_output=True, text=True, timeout=120)
    assert result.returncode == 2 and 'the simulation stalled: sim time 0.00 s has not moved for 0.3 s' in result.stderr
    assert children_of(out) == []


def test_no_sample_is_lost_beside_a_busy_core(installed, tmp_path):
    """The whole pipeline (fem_sim as fast as it goes, mocap_state, fd_monitor, excitation, the runner) on a
    machine where one core is taken by an unrelated loop: mocap_state and fd_monitor count no gap; the result
    says how fast it ran and each node's CPU time."""
    import json
    from test_fault_detector import zero_model
    zero_model().save(tmp_path / 'model.npz')
    path = tmp_path / 'run.yaml'
    path.write_text(yaml.safe_dump({**SCENARIO, 'duration': 8.0, 'model': 'model.npz', 'monitor': {'warmup': 1.0},
                                    'mocap': {'noise_std': 2e-5}}))
    busy = subprocess.Popen(['timeout', '600', 'sh', '-c', 'while :; do :; done'], start_new_session=True)
    try:
        result = subprocess.run([str(installed('softfd_monitor', 'scenario')), str(path), '--output',
                                 str(tmp_path / 'out')], capture_output=True, text=True, timeout=500)
    finally:
        os.killpg(busy.pid, signal.SIGKILL)             # the loop's shell too, not only timeout
        busy.wait()
    assert result.returncode == 0, result.stderr
    out = json.loads((tmp_path / 'out' / 'result.json').read_text())
    assert out['gaps'] == {'mocap_state': 0, 'fd_monitor': 0}, out
    assert out['samples_lost'] == {'mocap_state': 0, 'fd_monitor': 0}
    # how fast it ran and where the CPU went: every node's process, the running stretch within the whole
    assert set(out['cpu_seconds']) == {'fem_sim', 'mocap_state', 'fd_monitor', 'excitation'}, out['cpu_seconds']
    assert all(t > 0 for t in out['cpu_seconds'].values()), out['cpu_seconds']
    assert 0 < out['duration'] / out['sim_per_wall'] < out['wall_time']


def scenario_with_monitor(tmp_path, **extra):
    from test_fault_detector import zero_model
    from softfd_monitor.scenario import Scenario
    zero_model().save(tmp_path / 'model.npz')
    (tmp_path / 'thresholds.yaml').write_text(yaml.safe_dump({'fd_monitor': {'ros__parameters': {
        'thresholds': [1e-3, 2e-3, 3e-3, 4e-3, 5e-3, 6e-3], 'window_length': 1.5, 'observer_gain': 2.0,
        'warmup': 10.0}}}))
    return Scenario.from_mapping({**SCENARIO, 'model': 'model.npz', 'thresholds': 'thresholds.yaml', **extra},
                                 tmp_path)


def test_the_scenarios_parameters_are_what_the_nodes_run_with(installed, processes, ros_node, tmp_path):
    """A scenario's mocap_state and monitor settings override the shipped config and the thresholds file in
    the running nodes (rcl orders a node's parameter entries by where each key, /** or the node's name,
    first appears on the command line: the runner once passed -p use_sim_time:=true, then the shipped
    config, then -p velocity_window:=0.2, and mocap_state ran the config's 0.05 s)."""
    from rcl_interfaces.srv import GetParameters
    from softfd_monitor.ros_scenario import commands
    sc = scenario_with_monitor(tmp_path, mocap_state={'velocity_window': 0.2, 'max_gap': 0.25},
                               monitor={'warmup': 7.0})
    (tmp_path / 'run').mkdir()
    argv = commands(sc, tmp_path / 'run')
    expected = {'mocap_state': {'velocity_window': 0.2, 'max_gap': 0.25, 'min_markers': 3, 'use_sim_time': True},
                'fd_monitor': {'warmup': 7.0, 'window_length': 1.5, 'use_sim_time': True,
                               'model_file': str(tmp_path / 'model.npz'),
                               'thresholds': [1e-3, 2e-3, 3e-3, 4e-3, 5e-3, 6e-3]}}
    for node, want in expected.items():
        proc = processes.start(argv[node])
        client = ros_node.node.create_client(GetParameters, f'/{node}/get_parameters')
        assert client.wait_for_service(timeout_sec=30), processes.output(proc)
        response = ros_node.call(client, GetParameters.Request(names=list(want)), 30)
        assert response is not None, processes.output(proc)
        got = {}
        for name, v in zip(want, response.values):
            got[name] = {1: v.bool_value, 2: v.integer_value, 3: v.double_value, 4: v.string_value,
                         8: list(v.double_array_value)}[v.type]
        assert got == want, node


def test_a_scenario_may_not_run_the_monitor_otherwise_than_its_thresholds_were_calibrated(installed, tmp_path):
    from softfd_monitor.ros_scenario import commands
    sc = scenario_with_monitor(tmp_path, monitor={'window_length': 1.0})
    with pytest.raises(ValueError, match=r'monitor.window_length 1 differs from the 1.5 the thresholds in '
                                         r'.*thresholds.yaml were calibrated with'):
        commands(sc, tmp_path)
