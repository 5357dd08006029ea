"""The shipped launch files (``launch`` cannot run here): every Node they start names an installed package and
executable, and every parameter they set is one the node really declares (asked over DDS from the running node)."""

import importlib.util
import sys
import types
from pathlib import Path

import numpy as np
import pytest
from rcl_interfaces.srv import ListParameters

from softfd_monitor.ros_scenario import executable
from test_fault_detector import zero_model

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


@pytest.mark.parametrize('path', LAUNCH_FILES, ids=lambda p: p.name)
def test_nodes_and_parameters_exist(path, monkeypatch, processes, ros_node, tmp_path):
    rec = load(path, monkeypatch)
    assert rec.nodes
    model = tmp_path / 'model.npz'
    zero_model().save(model)
    defaults = {**{k: v for k, v in rec.arguments.items() if v is not None}, 'model_file': str(model)}
    for node in rec.nodes:
        exe = executable(node['package'], node['executable'])        # raises if not installed
        argv, names = [exe, '--ros-args', '-r', f'__node:={node["name"]}'], set()
        for p in node['parameters']:
            if isinstance(p, dict):
                for key, value in p.items():
                    value = defaults[value.name] if isinstance(value, rec.LaunchConfiguration) else value
                    names.add(key)
                    argv += ['-p', f'{key}:={str(value).lower() if isinstance(value, bool) else value}']
            else:
                p = defaults[p.name] if isinstance(p, rec.LaunchConfiguration) else p
                assert Path(p).exists(), f'{path.name}: parameter file {p} does not exist'
                argv += ['--params-file', str(p)]
        proc = processes.start(argv)
        client = ros_node.node.create_client(ListParameters, f'/{node["name"]}/list_parameters')
        assert client.wait_for_service(timeout_sec=30), processes.output(proc)
        response = ros_node.call(client, ListParameters.Request(), 30)
        assert response is not None, processes.output(proc)
        declared = set(response.result.names)
        assert names <= declared, f'{path.name}: {node["executable"]} does not declare {sorted(names - declared)}'
        processes.stop_all()
