"""Task patterns: one model per task, recalled by the commands; a folder of model files that names its tasks."""

import numpy as np
import pytest

from softfd_identify.coverage import Coverage
from softfd_identify.model import ConstantModel
from softfd_identify.rbf_lattice import LatticeSpec
from softfd_identify.task_patterns import TaskPatterns, recall
from softfd_sim.npz_io import FileFormatError


def held_model(u_held, basis_id='basis-a'):
    """A zero-weight model whose coverage holds the lagged commands of u held at ``u_held`` (m = 3)."""
    spec = LatticeSpec(6, 9, 0.25, 1e-5)
    model = ConstantModel(spec, np.array([0]), np.zeros((1, 6), np.float32), np.zeros((1, 6, 3), np.float32),
                          np.eye(6), np.zeros(6), np.zeros(6), np.ones(6), basis_id=basis_id)
    lags = np.tile(np.asarray(u_held, float), (4, 3))              # (kept, len(taus) m): at rest on u_held
    model.coverage = Coverage(spec, np.array([0]), np.array([10.0]), (0.3, 1.0, 3.0), np.zeros((19, 6)),
                              np.zeros(6), np.ones(6), histories=lags)
    return model


def test_recall_keeps_the_pattern_in_force_while_within_the_limit_then_takes_the_nearest():
    assert recall([0.05, 0.01], 0.1) == 1                    # nothing in force: the nearest
    assert recall([0.05, 0.01], 0.1, current=0) == 0         # in force and within reach: kept
    assert recall([0.15, 0.01], 0.1, current=0) == 1         # out of reach: the nearest within it
    assert recall([0.15, 0.12], 0.1, current=0) is None      # none within reach


def test_the_pattern_of_a_command_history_is_the_task_whose_training_saw_it():
    patterns = TaskPatterns([('push', held_model([0.5, 0, 0])), ('rest', held_model([0, 0, 0]))])
    assert patterns.names == ['push', 'rest']                 # in the order of their names
    at_rest, pushed = np.zeros((3, 3)), np.tile([0.48, 0, 0], (3, 1))
    np.testing.assert_allclose(patterns.distances(at_rest), [0.5 * np.sqrt(3), 0.0], atol=1e-12)
    assert patterns.recall(at_rest, 0.1) == 1 and patterns.recall(pushed, 0.1) == 0
    assert patterns.recall(np.full((3, 3), 0.25), 0.1) is None
    assert patterns.recall(pushed, 0.1, current=0) == 0              # in force and within reach: kept
    assert patterns.recall(pushed, 0.1, current=1) == 0              # 'rest' out of reach: the nearest


def test_patterns_round_trip_as_a_folder_of_model_files_named_for_their_tasks(tmp_path):
    saved = TaskPatterns([('rest', held_model([0, 0, 0])), ('push', held_model([0.5, 0, 0]))]).save(tmp_path)
    assert sorted(saved) == ['push.npz', 'rest.npz']
    loaded = TaskPatterns.load(tmp_path)
    assert loaded.names == ['push', 'rest']
    assert [m.model_id for m in loaded.models] == [saved['push.npz'], saved['rest.npz']]
    np.testing.assert_allclose(loaded.models[0].coverage.histories[0], np.tile([0.5, 0, 0], 3))


def test_malformed_patterns_are_refused_naming_the_problem(tmp_path):
    with pytest.raises(ValueError, match='one model per task'):
        TaskPatterns([('rest', held_model([0, 0, 0])), ('rest', held_model([0.5, 0, 0]))])
    with pytest.raises(ValueError, match='different POD bases'):
        TaskPatterns([('rest', held_model([0, 0, 0])), ('push', held_model([0.5, 0, 0], 'basis-b'))])
    rated = held_model([0.5, 0, 0])                          # its history also holds the commands' rate
    c = rated.coverage
    rated.coverage = Coverage(c.spec, c.nodes, c.excitation, c.taus, c.B, c.x_center, c.x_scale,
                              histories=np.hstack([c.histories, np.zeros((len(c.histories), 3))]), rate_span=0.6)
    with pytest.raises(ValueError, match=r"'rest': its command history \(air estimate, rate\) differs from 'push'"):
        TaskPatterns([('rest', held_model([0, 0, 0])), ('push', rated)])
    bare = held_model([0, 0, 0])
    bare.coverage = None
    with pytest.raises(ValueError, match="'rest': its model has no coverage"):
        TaskPatterns([('rest', bare)])
    held_model([0, 0, 0]).save(tmp_path / 'anonymous.npz')      # no task name in its metadata
    with pytest.raises(FileFormatError, match='without a task name'):
        TaskPatterns.load(tmp_path)
    with pytest.raises(FileNotFoundError, match='no such folder'):
        TaskPatterns.load(tmp_path / 'absent')
    (tmp_path / 'empty').mkdir()
    with pytest.raises(FileFormatError, match='no model files'):
        TaskPatterns.load(tmp_path / 'empty')
