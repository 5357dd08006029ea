"""The shipped launch files (``launch`` cannot run here): every Node they start names an installed package and
executable, every parameter they set is one the node really declares, and the node runs with the value the
file means, the last of its parameter files and dicts that sets it (asked over DDS from the running node).

The nodes are started with the arguments launch_ros gives them (launch_ros/actions/node.py, Jazzy): each
parameter file as ``--params-file``, each dict written to a temporary file under ``/**`` (a Node given no
``namespace``), in the order listed. rclpy takes a node's entries in the order each key (``/**``,
``mocap_state``) first appears on the command line, a later entry's value replacing an earlier one, so a
dict placed after a file whose entry is node-named does override it; this test checks that it holds."""

import importlib.util
import math
import sys
import types
from pathlib import Path

import pytest
import yaml
from rcl_interfaces.srv import GetParameters, ListParameters
from rclpy.parameter import parameter_value_to_python

from softfd_monitor.parameter_file import read_parameters
from softfd_monitor.ros_scenario import executable
from test_fault_detector import zero_model

pytestmark = pytest.mark.slow          # pytest.ini: node processes or long simulations

LAUNCH_FILES = sorted((Path(__file__).parents[2]).glob('softfd_*/launch/*.launch.py'))


class Recorder:
    """Stand-ins for the launch API: record what the file builds."""

    def __init__(self):
        self.nodes, self.arguments = [], {}
        rec = self

        class LaunchConfiguration:
            def __init__(self, name):
                self.name = name

        class DeclareLaunchArgument:
            def __init__(self, name, default_value=None, description=''):
                rec.arguments[name] = default_value

        class Node:
            def __init__(self, package, executable, name=None, parameters=(), condition=None, **kw):
                rec.nodes.append({'package': package, 'executable': executable, 'name': name or executable,
                                  'parameters': list(parameters)})

        def passthrough(*args, **kw):
            return (args, kw)

        self.modules = {
            'launch': types.SimpleNamespace(LaunchDescription=lambda actions: actions),
            'launch.actions': types.SimpleNamespace(DeclareLaunchArgument=DeclareLaunchArgument),
            'launch.conditions': types.SimpleNamespace(IfCondition=passthrough, UnlessCondition=passthrough),
            'launch.substitutions': types.SimpleNamespace(LaunchConfiguration=LaunchConfiguration,
                                                          PythonExpression=passthrough),
            'launch_ros.actions': types.SimpleNamespace(Node=Node),
        }
        self.LaunchConfiguration = LaunchConfiguration


def load(path, monkeypatch):
    rec = Recorder()
    for name, module in rec.modules.items():
        monkeypatch.setitem(sys.modules, name, module)
    spec = importlib.util.spec_from_file_location(path.stem.replace('.', '_'), path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    module.generate_launch_description()
    return rec


def test_there_are_launch_files():
    assert {p.name for p in LAUNCH_FILES} >= {'simulation.launch.py', 'monitoring.launch.py', 'hardware.launch.py'}


def launch_value(value):
    """A substituted string as launch_ros passes it: parsed as YAML ('true' -> True, '1.0e-4' -> 1e-4)."""
    return yaml.safe_load(value) if isinstance(value, str) else value


def python_value(value):
    """A ParameterValue as YAML gives it (arrays as lists)."""
    v = parameter_value_to_python(value)
    return list(v) if not isinstance(v, (bool, int, float, str)) else v


@pytest.mark.parametrize('path', LAUNCH_FILES, ids=lambda p: p.name)
def test_nodes_run_with_the_parameters_the_launch_file_sets(path, monkeypatch, processes, ros_node, tmp_path):
    rec = load(path, monkeypatch)
    assert rec.nodes
    model = tmp_path / 'model.npz'
    zero_model().save(model)
    defaults = {**{k: v for k, v in rec.arguments.items() if v is not None}, 'model_file': str(model)}
    for i, node in enumerate(rec.nodes):
        exe = executable(node['package'], node['executable'])        # raises if not installed
        argv, expected, names = [exe, '--ros-args', '-r', f'__node:={node["name"]}'], {}, set()
        for j, p in enumerate(node['parameters']):
            if isinstance(p, dict):
                layer = {key: launch_value(defaults[v.name]) if isinstance(v, rec.LaunchConfiguration) else v
                         for key, v in p.items()}
                names |= set(layer)
                p = tmp_path / f'launch_params_{i}_{j}.yaml'
                p.write_text(yaml.safe_dump({'/**': {'ros__parameters': layer}}))
            else:
                p = defaults[p.name] if isinstance(p, rec.LaunchConfiguration) else p
                assert Path(p).exists(), f'{path.name}: parameter file {p} does not exist'
                layer = read_parameters(Path(p), node['name'])
            expected.update(layer)
            argv += ['--params-file', str(p)]
        proc = processes.start(argv)
        client = ros_node.node.create_client(ListParameters, f'/{node["name"]}/list_parameters')
        assert client.wait_for_service(timeout_sec=30), processes.output(proc)
        response = ros_node.call(client, ListParameters.Request(), 30)
        assert response is not None, processes.output(proc)
        declared = set(response.result.names)
        assert names <= declared, f'{path.name}: {node["executable"]} does not declare {sorted(names - declared)}'
        client = ros_node.node.create_client(GetParameters, f'/{node["name"]}/get_parameters')
        keys = sorted(set(expected) & declared)
        response = ros_node.call(client, GetParameters.Request(names=keys), 30)
        assert response is not None, processes.output(proc)
        got = {k: python_value(v) for k, v in zip(keys, response.values)}
        unset = {k for k in keys if isinstance(expected[k], float) and math.isnan(expected[k])}   # .nan != .nan
        assert all(isinstance(got[k], float) and math.isnan(got[k]) for k in unset), f'{path.name}: {node["name"]}'
        assert {k: got[k] for k in keys if k not in unset} == {k: expected[k] for k in keys if k not in unset}, \
            f'{path.name}: {node["name"]}'
        processes.stop_all()
