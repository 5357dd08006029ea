"""fem_sim's core without ROS: command handling, watchdog, mocap stand-in, reduced state."""

import numpy as np
import pytest

from softfd_sim import basis_file, reduced_model
from softfd_sim.reduced_trunk import ReducedTrunk
from softfd_sim.faults import Fault, FaultType
from softfd_sim.mocap_model import MocapModel
from softfd_sim.sim_driver import DriverConfig, SimDriver


def test_commands_are_validated_and_the_watchdog_holds_the_pumps():
    d = SimDriver(DriverConfig(command_timeout=0.05))
    r = d.step()
    assert r.watchdog_tripped and np.all(r.u_applied == 0), 'no command yet: hold'
    assert d.command([0.5, 2.0, -0.1]) is None
    r = d.step()
    np.testing.assert_array_equal(r.u_applied, [0.5, 1.0, -0.1])     # clipped to [-1, 1]
    assert 'non-finite' in d.command([np.nan, 0, 0]) and '3 values' in d.command([1, 2])
    assert d.counters.rejected_commands == 2
    np.testing.assert_array_equal(d.step().u_applied, [0.5, 1.0, -0.1]), 'a rejected command changes nothing'
    for _ in range(6):
        r = d.step()
    assert r.watchdog_tripped and np.all(r.u_applied == 0) and d.counters.watchdog_trips == 1


def test_fault_injection_reports_and_refuses():
    d = SimDriver(DriverConfig())
    ok, msg = d.inject(Fault(FaultType.SEGMENT_STUCK, segment=7))
    assert not ok and 'segment 0, 1 or 2' in msg
    ok, msg = d.inject(Fault(FaultType.SUPPLY_OVERVOLTAGE, onset=0.05))
    assert ok and 'supply_overvoltage' in msg and not d.active_faults
    # reported at the start, then by the step that begins at the onset (t = 0.05 -> 0.06)
    changed = [d.step().faults_changed for _ in range(7)]
    assert changed[0] and changed[5] and not any(changed[1:5]) and not changed[6]
    assert d.clear(FaultType.NONE, 255) == (True, 'cleared 1 fault(s)', 1)


def test_mocap_noise_dropout_and_latency():
    truth = np.tile([0.0, 0.0, 0.1], (5, 1))
    model = MocapModel(noise_std=1e-3, dropout_rate=0.2, latency=0.03, seed=1)
    frames = []
    for k in range(2000):
        model.capture(k * 0.01, truth)
        frames += model.deliver(k * 0.01)
    assert len(frames) == 1997                                   # three still in flight
    assert frames[0].stamp == 0.0
    hidden = np.array([~f.visible for f in frames])
    assert hidden.mean() == pytest.approx(0.2, abs=0.02)
    assert np.all(np.isnan(np.array([f.positions for f in frames])[hidden]))
    errors = np.concatenate([(f.positions - truth)[f.visible] for f in frames])
    assert errors.std() == pytest.approx(1e-3, rel=0.05)
    with pytest.raises(ValueError, match='dropout_rate'):
        MocapModel(dropout_rate=1.0)


def test_reduced_state_projection_and_size_check(tmp_path):
    d = SimDriver(DriverConfig())
    n = 3 * d.sim.mesh.n_nodes
    rng = np.random.default_rng(0)
    V_rq, _ = np.linalg.qr(rng.normal(size=(n, 3)))
    V_rv, _ = np.linalg.qr(rng.normal(size=(n, 3)))
    arrays = {'V_rq': V_rq, 'V_rv': V_rv, 'q_ref': d.sim.q_rest, 'C_r': np.zeros((6, 6)), 'y_ref': np.zeros(6),
              'sigma_q': np.ones(3), 'sigma_v': np.ones(3), 'x_scale': np.ones(6), 'x_center': np.zeros(6)}
    path = tmp_path / 'basis.npz'
    basis_id = basis_file.save(path, arrays, {'source': 'test'})
    d = SimDriver(DriverConfig(basis_file=str(path)))
    d.command([1.0, 0.0, 0.0])
    for _ in range(5):
        r = d.step()
    q, v = d.sim.x.reshape(-1), d.sim.v.reshape(-1)
    np.testing.assert_allclose(r.x_r, np.r_[V_rq.T @ (q - d.sim.q_rest), V_rv.T @ v])
    assert d.projector.basis_id == basis_id
    arrays['q_ref'] = np.zeros(n + 3)
    arrays['V_rq'] = np.zeros((n + 3, 3))
    arrays['V_rv'] = np.zeros((n + 3, 3))
    basis_file.save(path, arrays, {})
    with pytest.raises(ValueError, match='use the mesh the basis was computed on'):
        SimDriver(DriverConfig(basis_file=str(path)))


def test_the_plant_parameter_picks_the_trunk_model():
    """'prototype' (the default) is Yeoh silicone with ringed chambers; 'legacy' corotational linear without rings."""
    legacy, prototype = SimDriver(DriverConfig(plant='legacy')).sim, SimDriver(DriverConfig()).sim
    assert legacy.material.law == 'corotational' and legacy.elasticity.rings is None
    assert prototype.material.law == 'yeoh' and len(prototype.elasticity.rings.edges) == 324
    assert prototype.pneumatics.stall_pressure == 5.25e4


def test_bad_configuration_names_the_parameter():
    for config, name in ((DriverConfig(mesh='huge'), 'mesh'), (DriverConfig(plant='real'), 'parameter plant'),
                         (DriverConfig(dt=0.5), 'dt'),
                         (DriverConfig(command_timeout=0), 'command_timeout'),
                         (DriverConfig(mocap_noise_std=-1), 'noise_std'),
                         (DriverConfig(element_order=3), 'parameter element_order'),
                         (DriverConfig(reduced_model='/nonexistent.npz'), 'parameter reduced_model: .*no such file')):
        with pytest.raises(ValueError, match=name):
            SimDriver(config)


def test_the_reduced_model_parameter_steps_the_hyper_reduced_plant(tmp_path):
    """A reduced_model file fitted on the plant's own motion drives the trunk (its solver the reduced one);
    one of another plant is refused, naming the parameter."""
    full = SimDriver(DriverConfig())
    full.command([0.8, 0.0, 0.3])
    snapshots = []
    for _ in range(15):
        full.step()
        snapshots.append(full.sim.x.copy())
    path = tmp_path / 'trunk.reduced.npz'
    reduced_model.save(path, reduced_model.fit(full.sim, np.array(snapshots), r=6, tol=1e-3))
    driver = SimDriver(DriverConfig(reduced_model=str(path)))
    assert isinstance(driver.sim, ReducedTrunk)
    assert driver.plant_model == f'reduced: r = 6, {len(driver.sim.solver.model.cells)} of 3510 cells, from {path}'
    assert full.plant_model == 'full FEM: linear tetrahedra, 3510 cells'
    driver.command([0.8, 0.0, 0.3])
    for _ in range(15):
        result = driver.step()
    rise = full.sim.end_effector()[:3] - full.sim.rest_shape[full.sim.mesh.cap_top].mean(axis=0)
    # within 5 % of the rise: the reduction's error, and the reduced step's pressure taken at the step's end
    # where the full step takes it at its start (a step's worth of the pressure's rise apart: 3.6 % here)
    assert np.linalg.norm(result.y[:3] - full.sim.end_effector()[:3]) < 0.05 * np.linalg.norm(rise)
    with pytest.raises(ValueError, match='parameter reduced_model: the reduced model was fitted on another rest'):
        SimDriver(DriverConfig(plant='legacy', reduced_model=str(path)))


def test_a_stamped_command_acts_a_fixed_latency_after_its_stamp_whenever_it_arrived():
    d = SimDriver(DriverConfig(plant='legacy', command_latency=0.02))
    assert d.ready(), 'nothing can be due before t = latency'
    d.step(); d.step()                                   # t = 0.02: the step from here needs a command stamped 0.0
    assert not d.ready()
    assert d.command([0.3, 0.0, 0.0], stamp=0.0) is None and d.command([0.6, 0.0, 0.0], stamp=0.01) is None
    assert d.ready()
    np.testing.assert_array_equal(d.step().u_applied, [0.3, 0.0, 0.0])      # 0.02 - 0.02 = 0.0
    np.testing.assert_array_equal(d.step().u_applied, [0.6, 0.0, 0.0])      # stamped 0.01, from t = 0.03
    assert not d.ready(), 'the step from 0.04 needs a command stamped 0.02 or later'
    assert 'stamped 0.005 s after one stamped 0.010 s' in d.command([1.0, 0, 0], stamp=0.005)
    assert d.counters.rejected_commands == 1
    with pytest.raises(ValueError, match='command_latency'):
        SimDriver(DriverConfig(command_latency=0.3))


def test_the_plant_identity_names_the_plant_and_its_reduced_model_by_content(tmp_path):
    from softfd_sim import PROTOTYPE_REDUCED_MODEL, npz_io
    from softfd_sim.sim_driver import plant_identity
    assert plant_identity(DriverConfig()) == 'prototype trunk, mesh default, linear tetrahedra, full FEM'
    _, _, digest = npz_io.load(PROTOTYPE_REDUCED_MODEL, 'reduced_model', (reduced_model.VERSION,))
    identity = plant_identity(DriverConfig(element_order=2, reduced_model=str(PROTOTYPE_REDUCED_MODEL)))
    assert identity == f'prototype trunk, mesh default, quadratic tetrahedra, reduced model {digest[:12]}'
    assert plant_identity(DriverConfig(element_order=2, reduced_model='packaged')) == identity    # the shipped one
    (tmp_path / 'copy.npz').write_bytes(PROTOTYPE_REDUCED_MODEL.read_bytes())     # the same model under another name
    assert plant_identity(DriverConfig(element_order=2, reduced_model=str(tmp_path / 'copy.npz'))) == identity
    (tmp_path / 'bad.npz').write_bytes(b'not a zip')
    with pytest.raises(ValueError, match='parameter reduced_model: .*bad.npz: no softfd content hash'):
        plant_identity(DriverConfig(reduced_model=str(tmp_path / 'bad.npz')))
