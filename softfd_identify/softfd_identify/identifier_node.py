"""``identifier``: the adaptive identifier (eqs. 15-18) online, on live or replayed topics.

    identifier --ros-args -p basis_file:=basis.npz -p model_path:=model.npz [-p feedback:=state]

Subscribes ``actuator_cmd`` and ``end_effector`` (output feedback, the
high-gain observer of eq. 17) or ``reduced_state`` (state feedback, eq. 15);
publishes x_hat on ``identifier/x_hat`` (ReducedState). The service
``identifier/save_model`` (SaveModel) writes the constant model of eq. (16)
averaged so far; it is also written at shutdown. Stamps are the messages'
header stamps. The core is `online_identifier.OnlineIdentifier`.
"""

from __future__ import annotations

import sys

from rclpy.node import Node
from softfd_msgs.msg import ActuatorCommand, EndEffectorState, ReducedState
from softfd_msgs.srv import SaveModel

from softfd_identify.identifier import IdentifierParams
from softfd_identify.online_identifier import OnlineIdentifier
from softfd_identify.pod import PODBasis
from softfd_identify.rbf_lattice import LatticeSpec
from softfd_identify.trainer import TrainConfig
from softfd_sim.ros_qos import STREAM
from softfd_sim.ros_spin import run
from softfd_sim.ros_time import to_seconds


class IdentifierNode(Node):
    def __init__(self):
        super().__init__('identifier')
        d, di, dl = TrainConfig(), IdentifierParams(), LatticeSpec()
        params = {'basis_file': '', 'model_path': 'model.npz', 'feedback': d.feedback,
                  'observer_gain': d.observer_gain, 'average_after': 60.0, 'max_gap': 0.1,
                  'n_per_dim': dl.n_per_dim, 'eta': dl.eta, 'cutoff': dl.cutoff,
                  'K': di.K, 'P': di.P, 'gamma': di.gamma, 'sigma': di.sigma, 'dt': di.dt, 'affine': di.affine}
        p = {name: self.declare_parameter(name, value).value for name, value in params.items()}
        if not p['basis_file']:
            raise ValueError('parameter basis_file: the POD basis .npz is required')
        basis = PODBasis.load(p['basis_file'])
        config = TrainConfig(feedback=p['feedback'], observer_gain=p['observer_gain'],
                             lattice=LatticeSpec(basis.r, p['n_per_dim'], p['eta'], p['cutoff']),
                             identifier=IdentifierParams(p['K'], p['P'], p['gamma'], p['sigma'], p['dt'],
                                                         p['affine']))
        self.core = OnlineIdentifier(basis, config, average_after=p['average_after'], max_gap=p['max_gap'])
        self.model_path, self.basis = p['model_path'], basis
        self.create_subscription(ActuatorCommand, 'actuator_cmd', self.on_command, STREAM)
        if config.feedback == 'state':
            self.create_subscription(ReducedState, 'reduced_state', self.on_reduced_state, STREAM)
        else:
            self.create_subscription(EndEffectorState, 'end_effector', self.on_end_effector, STREAM)
        self.x_hat_pub = self.create_publisher(ReducedState, 'identifier/x_hat', STREAM)
        self.create_service(SaveModel, 'identifier/save_model', self.on_save_model)
        self.get_logger().info(f'{config.feedback} feedback on basis {basis.basis_id[:12]}, '
                               f'{config.lattice.n_nodes} nodes; averaging after {p["average_after"]:g} s')

    def on_command(self, msg: ActuatorCommand) -> None:
        if not self.core.command(to_seconds(msg.header.stamp), msg.u):
            self.get_logger().warn('actuator_cmd with a non-finite entry ignored', throttle_duration_sec=5.0)

    def on_end_effector(self, msg: EndEffectorState) -> None:
        if msg.valid and msg.velocity_valid:
            p, v = msg.position, msg.velocity
            self._publish(msg.header, self.core.sample(to_seconds(msg.header.stamp), [p.x, p.y, p.z, v.x, v.y, v.z]))

    def on_reduced_state(self, msg: ReducedState) -> None:
        if msg.basis_id != self.basis.basis_id:
            self.get_logger().error(f'reduced_state in basis {msg.basis_id[:12]!r}, not {self.basis.basis_id[:12]!r}:'
                                    ' ignored', throttle_duration_sec=5.0)
            return
        self._publish(msg.header, self.core.sample(to_seconds(msg.header.stamp), list(msg.x_r)))

    def _publish(self, header, x_hat) -> None:
        if x_hat is None:
            return
        out = ReducedState(header=header, x_r=x_hat.tolist(), r_q=self.basis.r_q, basis_id=self.basis.basis_id)
        self.x_hat_pub.publish(out)

    def save(self, path: str) -> str:
        model_id = self.core.model({'node': self.get_fully_qualified_name()}).save(path)
        self.get_logger().info(f'model {model_id[:12]} written to {path}')
        return model_id

    def on_save_model(self, request, response):
        path = request.path or self.model_path
        try:
            self.save(path)
            response.success, response.path, response.message = True, path, 'saved'
        except (RuntimeError, OSError) as exc:
            response.success, response.path, response.message = False, path, str(exc)
        return response

    def destroy_node(self):
        if self.core.can_save:
            try:
                self.save(self.model_path)
            except OSError as exc:
                self.get_logger().error(f'model not saved at shutdown: {exc}')
        return super().destroy_node()


def main(args=None) -> int:
    return run(IdentifierNode, 'identifier', args)


if __name__ == '__main__':
    sys.exit(main())
