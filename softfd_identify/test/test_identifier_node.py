"""The identifier node over DDS: learns from end_effector and actuator_cmd, saves on request and at shutdown."""

import signal
import subprocess

import numpy as np
from softfd_msgs.msg import ActuatorCommand, EndEffectorState, ReducedState
from softfd_msgs.srv import SaveModel

from softfd_identify.model import ConstantModel
from softfd_identify.pod import PODBasis
from softfd_sim.ros_qos import STREAM
from softfd_sim.ros_time import to_stamp
import pytest

pytestmark = pytest.mark.slow          # pytest.ini: node processes or long simulations


def identity_basis(path) -> PODBasis:
    """r = 3 + 3 on a 'mesh' of one node: x_r = y - y_ref, so C_r = I."""
    basis = PODBasis(np.eye(3), np.eye(3), np.zeros(3), np.eye(6), np.array([0, 0, 0.1, 0, 0, 0]), np.ones(3),
                     np.ones(3), np.zeros(6), np.full(6, 0.02))
    basis.save(path, {'source': 'test'})
    return PODBasis.load(path)


def test_learns_online_and_saves_on_request_and_at_shutdown(processes, ros_node, installed, tmp_path):
    basis = identity_basis(tmp_path / 'basis.npz')
    model_path = tmp_path / 'model.npz'
    proc = processes.start([str(installed('softfd_identify', 'identifier')), '--ros-args',
                            '-p', f'basis_file:={tmp_path / "basis.npz"}', '-p', f'model_path:={model_path}',
                            '-p', 'average_after:=0.5'])
    node = ros_node.node
    cmd = node.create_publisher(ActuatorCommand, 'actuator_cmd', STREAM)
    ee = node.create_publisher(EndEffectorState, 'end_effector', STREAM)
    x_hat = []
    node.create_subscription(ReducedState, 'identifier/x_hat', x_hat.append, STREAM)
    assert ros_node.spin_until(lambda: ee.get_subscription_count() and cmd.get_subscription_count(), 30), \
        processes.output(proc)
    for k in range(200):                                   # 2 s of a circling tip at 100 Hz
        t = 0.01 * k
        stamp = to_stamp(100.0 + t)
        command = ActuatorCommand(u=[np.sin(t), 0.0, 0.0])
        command.header.stamp = stamp
        cmd.publish(command)
        msg = EndEffectorState(valid=True, velocity_valid=True)
        msg.header.stamp = stamp
        msg.position.x, msg.position.y, msg.position.z = 0.01 * np.cos(t), 0.01 * np.sin(t), 0.1
        msg.velocity.x, msg.velocity.y = -0.01 * np.sin(t), 0.01 * np.cos(t)
        ee.publish(msg)
        ros_node.spin_for(0.01)
    assert ros_node.spin_until(lambda: len(x_hat) > 150, 10), processes.output(proc)
    assert x_hat[-1].basis_id == basis.basis_id and len(x_hat[-1].x_r) == 6
    client = node.create_client(SaveModel, 'identifier/save_model')
    assert client.wait_for_service(timeout_sec=10)
    response = ros_node.call(client, SaveModel.Request(path=str(tmp_path / 'requested.npz')), 30)
    assert response is not None and response.success, response
    model = ConstantModel.load(tmp_path / 'requested.npz')
    assert model.basis_id == basis.basis_id and model.metadata['online'] and len(model.nodes) > 0
    assert model.metadata['steps'] > 150
    proc.send_signal(signal.SIGINT)
    proc.wait(timeout=30)
    assert proc.returncode == 0, processes.output(proc)
    assert ConstantModel.load(model_path).basis_id == basis.basis_id


def test_save_before_averaging_is_refused_with_the_reason(processes, ros_node, installed, tmp_path):
    identity_basis(tmp_path / 'basis.npz')
    processes.start([str(installed('softfd_identify', 'identifier')), '--ros-args',
                     '-p', f'basis_file:={tmp_path / "basis.npz"}'])
    client = ros_node.node.create_client(SaveModel, 'identifier/save_model')
    assert client.wait_for_service(timeout_sec=30)
    response = ros_node.call(client, SaveModel.Request(path=str(tmp_path / 'm.npz')), 30)
    assert response is not None and not response.success and 'no averaged weights yet' in response.message
    assert not (tmp_path / 'm.npz').exists()


def test_missing_or_corrupt_basis_exits_2(installed, tmp_path):
    exe = str(installed('softfd_identify', 'identifier'))
    result = subprocess.run([exe], capture_output=True, text=True, timeout=60)
    assert result.returncode == 2 and 'parameter basis_file' in result.stderr
    (tmp_path / 'basis.npz').write_bytes(b'not a zip')
    result = subprocess.run([exe, '--ros-args', '-p', f'basis_file:={tmp_path / "basis.npz"}'],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2 and 'basis.npz' in result.stderr
