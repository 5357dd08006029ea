"""The model bank's files and labels: a round trip, and every malformed bank or labels file refused with its reason."""

import numpy as np
import pytest

from softfd_identify.model import ConstantModel
from softfd_identify.model_bank import HEALTHY, ModelBank, mode, mode_name, read_labels
from softfd_identify.rbf_lattice import LatticeSpec
from softfd_sim.npz_io import FileFormatError


def model(scale, basis_id='basis-a'):
    return ConstantModel(LatticeSpec(6, 9, 0.25, 1e-5), np.array([3]), np.full((1, 6), scale, np.float32),
                         np.zeros((1, 6, 3), np.float32), np.eye(6), np.zeros(6), np.zeros(6), np.ones(6),
                         basis_id=basis_id)


def test_a_bank_round_trips_with_its_modes(tmp_path):
    bank = ModelBank([(HEALTHY, model(0.0)), (('tube_blocked', 1), model(1.0)), (('supply_overvoltage', None), model(2.0))])
    written = bank.save(tmp_path / 'bank')
    assert sorted(written) == ['none.npz', 'supply_overvoltage.npz', 'tube_blocked_1.npz']
    loaded = ModelBank.load(tmp_path / 'bank')
    assert sorted(loaded.modes, key=mode_name) == sorted(bank.modes, key=mode_name)
    for m, original in bank.entries:
        got = dict(loaded.entries)[m]
        np.testing.assert_array_equal(got.W1_bar, original.W1_bar)
        assert got.model_id == written[f'{mode_name(m)}.npz']
    assert loaded.healthy.W1_bar[0, 0] == 0.0


def test_malformed_banks_are_refused(tmp_path):
    with pytest.raises(ValueError, match='one model per mode'):
        ModelBank([(HEALTHY, model(0.0)), (('tube_blocked', 0), model(1.0)), (('tube_blocked', 0), model(2.0))])
    with pytest.raises(ValueError, match='needs the healthy model'):
        ModelBank([(('tube_blocked', 0), model(1.0))])
    with pytest.raises(ValueError, match='different POD bases'):
        ModelBank([(HEALTHY, model(0.0)), (('tube_blocked', 0), model(1.0, 'basis-b'))])
    with pytest.raises(FileFormatError, match='no model files'):
        ModelBank.load(tmp_path)
    model(0.0).save(tmp_path / 'plain.npz')                            # a model, but no bank's
    with pytest.raises(FileFormatError, match='without a fault_mode'):
        ModelBank.load(tmp_path)


def test_modes_are_checked_as_a_scenario_file_names_them():
    assert mode({'type': 'segment_stuck', 'segment': 2}) == ('segment_stuck', 2)
    assert mode({'type': 'supply_overvoltage', 'segment': 'all'}) == ('supply_overvoltage', None)
    assert mode({'type': 'none'}) == HEALTHY
    for entry, message in [({'type': 'tube_blocked'}, 'needs segment 0, 1 or 2'),
                           ({'type': 'tube_blocked', 'segment': 3}, 'needs segment 0, 1 or 2'),
                           ({'type': 'supply_overvoltage', 'segment': 1}, 'acts on no single segment'),
                           ({'type': 'leak'}, 'unknown type'), ({'type': 'none', 'onset': 3}, 'need a mapping'),
                           ('tube_blocked', 'need a mapping')]:
        with pytest.raises(ValueError, match=message):
            mode(entry)


def test_labels_name_each_bag_and_bad_labels_say_where(tmp_path):
    for name in ('a', 'b', 'c'):
        (tmp_path / name).mkdir()
    (tmp_path / 'labels.yaml').write_text('bags:\n  a: {type: tube_blocked, segment: 0}\n'
                                          '  b: {type: tube_blocked, segment: 0}\n  c: {type: none}\n')
    assert read_labels(tmp_path) == {('tube_blocked', 0): [tmp_path / 'a', tmp_path / 'b'], HEALTHY: [tmp_path / 'c']}
    (tmp_path / 'labels.yaml').write_text('bags:\n  d: {type: none}\n')
    with pytest.raises(ValueError, match="bag 'd' is not a folder"):
        read_labels(tmp_path)
    (tmp_path / 'labels.yaml').write_text('bags:\n  a: {type: tube_blocked, segment: 7}\n')
    with pytest.raises(ValueError, match='labels.yaml: a: tube_blocked needs segment'):
        read_labels(tmp_path)
    (tmp_path / 'labels.yaml').write_text('bags: [a, b]\n')
    with pytest.raises(ValueError, match='need a mapping "bags"'):
        read_labels(tmp_path)
    (tmp_path / 'labels.yaml').unlink()
    with pytest.raises(ValueError, match='no labels file'):
        read_labels(tmp_path)
