"""The seed registry: disjoint ranges, and reported figures on test seeds only."""

import itertools

import pytest

from softfd_identify import seeds


def test_the_ranges_never_overlap():
    for (a, ra), (b, rb) in itertools.combinations(seeds.RANGES.items(), 2):
        assert not set(ra) & set(rb), f'{a} and {b} overlap'


def test_take_gives_seeds_of_the_asked_range_and_refuses_more_than_it_holds():
    assert seeds.take('calibration', 3) == [100, 101, 102]
    assert all(seeds.use_of(s) == 'test' for s in seeds.take('test', 10, start=5))
    with pytest.raises(ValueError, match='the training range holds 100 seeds'):
        seeds.take('training', 101)
    with pytest.raises(ValueError, match='seed use must be one of'):
        seeds.take('tuning', 1)


def test_a_figure_on_a_calibration_or_validation_seed_is_refused():
    seeds.check_reported(seeds.take('test', 4))
    with pytest.raises(ValueError, match=r'seeds \[101, 250\] are not test seeds \(101: calibration, 250: validation\)'):
        seeds.check_reported([1000, 101, 250])
