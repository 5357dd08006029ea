"""pod_basis -> train -> evaluate on simulator data, as a lab runs them; bad inputs exit 2 and write nothing."""

import json

import numpy as np
import pytest

from softfd_identify import evaluate, pod_basis, train, training_data
from softfd_identify.model import ConstantModel
from softfd_identify.pod import PODBasis
from softfd_identify.tasks import default_envelope_path
from softfd_sim import snapshots
from softfd_sim.input_program import InputProgram
from softfd_sim.trunk import TrunkSimulator

pytestmark = pytest.mark.slow          # pytest.ini: node processes or long simulations

PNG = b'\x89PNG\r\n\x1a\n'


def _states(path):
    arrays, _ = snapshots.load(path)
    return arrays['q'], arrays['v']


@pytest.fixture(scope='module')
def sim_files(tmp_path_factory):
    folder = tmp_path_factory.mktemp('cli')
    program = InputProgram.from_mapping({'type': 'sine', 'amplitude': [0.6] * 3, 'offset': [0.0] * 3,
                                         'period': [4.0] * 3, 'phase': [0.0, 2.0944, 4.1888]})
    path = folder / 'snapshots.npz'
    sim = TrunkSimulator('default', dt=0.01)
    snapshots.save(path, snapshots.record(sim, program, 16.0, 1, None), {'source': 'test'})
    assert pod_basis.main([str(path), '--output', str(folder / 'basis.npz'), '--plot', str(folder / 'fig4.png')]) == 0
    return folder, path


def test_pipeline_writes_a_model_that_tracks_its_data(sim_files, capsys):
    folder, snaps = sim_files
    assert (folder / 'fig4.png').read_bytes()[:8] == PNG
    model_path, plots = folder / 'model.npz', folder / 'plots'
    assert train.main([str(snaps), '--basis', str(folder / 'basis.npz'), '--output', str(model_path),
                       '--passes', '15', '--skip', '4', '--plots', str(plots), '--threads', '1', '--plant', 'trunk A',
                       '--envelope', default_envelope_path(), '--task', 'orbit_a']) == 0
    model, basis = ConstantModel.load(model_path), PODBasis.load(folder / 'basis.npz')
    assert model.metadata['plant'] == 'trunk A' and model.metadata['input_envelope']['period'] == [4.0, 16.0]
    assert model.metadata['task'] == 'orbit_a'            # one of a repertoire's task patterns
    # the coverage: the training's own states are covered, and the commands predict them
    x = np.array([model.coverage.judge(xk) for xk in basis.project(*_states(snaps))[-400::20]])
    assert x.min() > 0.5
    assert model.basis_id == basis.basis_id and model.metadata['training']['passes'] == 15
    np.testing.assert_array_equal(model.C_r, basis.C_r)
    for name in ('identifier_tracking', 'weight_norms', 'observer_tracking'):
        assert (plots / f'{name}.png').read_bytes()[:8] == PNG
    assert evaluate.main([str(model_path), str(snaps), '--skip', '4', '--json', str(folder / 'eval.json')]) == 0
    result = json.loads((folder / 'eval.json').read_text())
    assert result['model_id'] == model.model_id and result['samples'] == 1200
    # on its own training data the observer-driven model tracks the tip position closely
    assert max(result['observer']['nrmse'][:2]) < 0.1
    assert 'train: 100%' in capsys.readouterr().err          # progress line


def test_corrupt_basis_exits_2_and_leaves_the_old_model(sim_files, tmp_path, capsys):
    folder, snaps = sim_files
    bad = tmp_path / 'basis.npz'
    bad.write_bytes((folder / 'basis.npz').read_bytes()[:1000])
    out = tmp_path / 'model.npz'
    out.write_bytes(b'previous model')
    assert train.main([str(snaps), '--basis', str(bad), '--output', str(out)]) == 2
    assert 'train:' in capsys.readouterr().err
    assert out.read_bytes() == b'previous model'


def test_state_feedback_without_reduced_state_is_refused(sim_files, tmp_path, capsys):
    folder, snaps = sim_files
    # snapshot files carry the full state, so state feedback works from them; a bag without reduced_state does not
    t = np.arange(0, 2, 0.01)
    training_data.write_bag(tmp_path / 'bag', [0.0], [[0, 0, 0]], t, np.zeros((len(t), 6)))
    assert train.main([str(tmp_path / 'bag'), '--basis', str(folder / 'basis.npz'), '--output',
                       str(tmp_path / 'm.npz'), '--feedback', 'state']) == 2
    assert 'state feedback needs x_r' in capsys.readouterr().err
    assert not (tmp_path / 'm.npz').exists()


def test_evaluate_refuses_data_that_does_not_fit_the_model(sim_files, tmp_path, capsys):
    folder, snaps = sim_files
    assert evaluate.main([str(tmp_path / 'missing.npz'), str(snaps), '--json', str(tmp_path / 'e.json')]) == 2
    assert not (tmp_path / 'e.json').exists()


def test_train_bank_trains_one_model_per_labelled_mode(sim_files, tmp_path, capsys):
    from softfd_identify import train_bank
    from softfd_identify.model_bank import ModelBank
    folder, snaps = sim_files
    arrays, _ = snapshots.load(snaps)
    t, u, y = arrays['t'], arrays['u'], arrays['y']
    bags = tmp_path / 'bags'
    bags.mkdir()
    for name, scale in (('healthy', 1.0), ('stuck', 0.5)):            # labels, not physics, are the point here
        training_data.write_bag(bags / name, t, u * scale, t, y)
    (bags / 'labels.yaml').write_text('bags:\n  healthy: {type: none}\n  stuck: {type: segment_stuck, segment: 1}\n')
    out = tmp_path / 'bank'
    assert train_bank.main([str(bags), '--basis', str(folder / 'basis.npz'), '--output', str(out),
                            '--passes', '3', '--average-passes', '1', '--skip', '4']) == 0
    bank = ModelBank.load(out)
    assert sorted(bank.modes, key=str) == [('none', None), ('segment_stuck', 1)]
    assert bank.healthy.basis_id == PODBasis.load(folder / 'basis.npz').basis_id
    assert 'wrote' in capsys.readouterr().out
    # no healthy bag and no --healthy model: refused, nothing written
    (bags / 'labels.yaml').write_text('bags:\n  stuck: {type: segment_stuck, segment: 1}\n')
    assert train_bank.main([str(bags), '--basis', str(folder / 'basis.npz'), '--output', str(tmp_path / 'b2')]) == 2
    assert 'needs the healthy model' in capsys.readouterr().err and not (tmp_path / 'b2').exists()
