"""softfd .npz files: round trip, and clear refusals of anything damaged or foreign."""

import zipfile

import numpy as np
import pytest

from softfd_sim import npz_io, snapshots
from softfd_sim.input_program import InputProgram
from softfd_sim.trunk import TrunkSimulator


def write(path, **arrays):
    return npz_io.save(path, 'thing', 2, arrays or {'a': np.arange(5.0), 'name': np.array('x')},
                       {'source': 'test'})


def test_round_trip_keeps_arrays_metadata_and_identity(tmp_path):
    digest = write(tmp_path / 'f.npz')
    arrays, meta, stored = npz_io.load(tmp_path / 'f.npz', 'thing', (1, 2), required=('a',))
    np.testing.assert_array_equal(arrays['a'], np.arange(5.0))
    assert stored == digest and meta['source'] == 'test' and 'created' in meta
    assert digest == npz_io.content_hash({'name': np.array('x'), 'a': np.arange(5.0)})


@pytest.mark.parametrize('damage, message', [
    (lambda p: p.write_bytes(p.read_bytes()[:200]), 'not a readable .npz'),
    (lambda p: p.write_bytes(b'garbage' * 10), 'not a readable .npz'),
    (lambda p: np.savez(p, a=np.arange(3)), 'not a softfd file'),
])
def test_corrupt_truncated_and_foreign_files_are_refused(tmp_path, damage, message):
    path = tmp_path / 'f.npz'
    write(path)
    damage(path)
    with pytest.raises(npz_io.FileFormatError, match=message):
        npz_io.load(path, 'thing', (2,))


def test_kind_version_missing_arrays_and_tampering_are_refused(tmp_path):
    path = tmp_path / 'f.npz'
    write(path)
    with pytest.raises(npz_io.FileFormatError, match="a 'thing' file, expected 'model'"):
        npz_io.load(path, 'model', (2,))
    with pytest.raises(npz_io.FileFormatError, match='format version 2 is not supported'):
        npz_io.load(path, 'thing', (1,))
    with pytest.raises(npz_io.FileFormatError, match='lacks b'):
        npz_io.load(path, 'thing', (2,), required=('a', 'b'))
    with np.load(path) as archive:
        entries = {k: archive[k] for k in archive.files}
    entries['a'] = entries['a'] + 1.0
    np.savez(path, **entries)
    with pytest.raises(npz_io.FileFormatError, match='content hash mismatch'):
        npz_io.load(path, 'thing', (2,))
    with pytest.raises(FileNotFoundError):
        npz_io.load(tmp_path / 'none.npz', 'thing', (2,))


def test_failed_write_keeps_the_previous_file(tmp_path):
    path = tmp_path / 'f.npz'
    write(path)
    before = path.read_bytes()
    with pytest.raises(ValueError, match='dtype object'):
        write(path, a=np.array([{'x': 1}], dtype=object))
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ['f.npz'], 'no temporary file left behind'
    with zipfile.ZipFile(path) as z:      # plain npz: every entry a .npy
        assert all(name.endswith('.npy') for name in z.namelist())


def test_snapshot_file_has_the_contract_layout(tmp_path):
    sim = TrunkSimulator('default')
    program = InputProgram.from_mapping({'type': 'constant', 'offset': [0.5, 0.0, 0.0]})
    arrays = snapshots.record(sim, program, duration=0.1, every=2)
    snapshots.save(tmp_path / 's.npz', arrays, {'source': 'test'})
    loaded, meta = snapshots.load(tmp_path / 's.npz')
    n = 3 * sim.mesh.n_nodes
    assert loaded['q'].shape == (5, n) and loaded['v'].shape == (5, n) and loaded['q_rest'].shape == (n,)
    np.testing.assert_allclose(loaded['t'], [0.02, 0.04, 0.06, 0.08, 0.10])
    np.testing.assert_array_equal(loaded['u'], np.tile([0.5, 0, 0], (5, 1)))
    # y is the end-effector selection of the state: y = C x
    top = sim.mesh.cap_top
    q_last = loaded['q'][-1].reshape(-1, 3)
    np.testing.assert_allclose(loaded['y'][-1, :3], q_last[top].mean(axis=0))
    assert meta['content_hash']
