"""A model's coverage: the nodes its training excited, the coverage at a state, the command-driven predictor."""

import numpy as np
import pytest

import oscillator
from softfd_identify.coverage import Coverage, CommandState, fit_predictor, history, lags
from softfd_identify.identifier import IdentifierParams
from softfd_identify.model import ConstantModel
from softfd_identify.rbf_lattice import LatticeSpec
from softfd_identify.trainer import TrainConfig, Trainer
from softfd_sim.npz_io import FileFormatError


@pytest.fixture(scope='module')
def trained():
    data = oscillator.simulate(200.0)
    basis = oscillator.basis(data.x_r)
    config = TrainConfig(passes=1, average_passes=1, feedback='state', lattice=LatticeSpec(2, 15, 0.15, 1e-6),
                         identifier=IdentifierParams.paper(K=-2.0, gamma=10.0, sigma=1e-4))
    trainer = Trainer(basis, config).fit([data])
    return data, basis, trainer, Coverage.fit(trainer)


def test_a_lag_follows_a_held_command_exactly():
    taus = (0.5, 2.0)
    U = np.zeros((401, 1))
    U[100:] = 1.0                                       # a step at t = 1 s
    L = lags(U, 0.01, taus)
    t = 0.01 * np.arange(401)
    for j, tau in enumerate(taus):
        expected = np.where(t >= 1.01, 1 - np.exp(-(t - 1.0) / tau), 0.0)
        np.testing.assert_allclose(L[:, j, 0], expected, atol=1e-12)


def test_the_predictor_recovers_a_first_order_plant_with_one_of_its_time_constants():
    rng = np.random.default_rng(3)
    U = [np.repeat(rng.uniform(-1, 1, size=(60, 2)), 50, axis=0)]    # 2 inputs, held 0.5 s each, 30 s
    L = lags(U[0], 0.01, (0.3, 1.0, 3.0))
    X = [np.column_stack([2.0 * L[:, 1, 0] - 0.5, L[:, 2, 1] ** 2])]   # x1 linear, x2 quadratic in the lags
    B = fit_predictor(U, X, 0.01, (0.3, 1.0, 3.0))
    predictor = CommandState((0.3, 1.0, 3.0), B, 2)
    np.testing.assert_allclose(predictor.run(U[0], 0.01)[1000:], X[0][1000:], atol=1e-4)   # the ridge: 1e-5
    live = CommandState((0.3, 1.0, 3.0), B, 2)        # stepped live gives the same states
    live.reset(U[0][0])
    for u in U[0][:1500]:
        live.step(u, 0.01)
    np.testing.assert_allclose(live.x, X[0][1500], atol=1e-4)


def test_the_trained_share_is_high_on_the_orbit_and_low_away_from_it(trained):
    data, _, _, coverage = trained
    on = [coverage.share(x) for x in data.x_r[-2000::50]]
    assert min(on) > 0.9
    # the limit cycle has |x1| up to 2: its inside (the origin) and far outside were never visited
    assert coverage.share(np.zeros(2)) < 0.1
    assert coverage.share(3.0 * data.x_r.max(axis=0)) == 0.0
    assert coverage.share(np.array([np.nan, 0.0])) == 0.0
    # judge: the share relative to the training's own (its 5th percentile at the predicted states), at most 1
    x = data.x_r[-1000]
    assert coverage.judge(x) == pytest.approx(min(1.0, coverage.share(x) / coverage.c_train))
    assert coverage.judge(3.0 * data.x_r.max(axis=0)) == 0.0


def test_the_learning_exponents_add_up_to_the_training_time_the_gaussians_cover(trained):
    data, _, trainer, coverage = trained
    # the squared Gaussians of the 2-D lattice sum to about pi (eta^2 / 2) / spacing^2 everywhere inside it,
    # so the exponents sum to Gamma passes duration times that
    spec, cfg = trainer.config.lattice, trainer.config
    duration = len(trainer.series[0].t) * cfg.identifier.dt
    expected = cfg.identifier.gamma * cfg.passes * duration * np.pi * spec.eta ** 2 / 2 / spec.spacing ** 2
    assert coverage.excitation.sum() == pytest.approx(expected, rel=0.05)


def test_a_model_file_keeps_its_coverage_and_refuses_a_broken_one(trained, tmp_path):
    _, basis, trainer, coverage = trained
    model = trainer.model()
    model.coverage = coverage
    model.save(tmp_path / 'm.npz')
    back = ConstantModel.load(tmp_path / 'm.npz')
    np.testing.assert_array_equal(back.coverage.nodes, coverage.nodes)
    np.testing.assert_allclose(back.coverage.B, coverage.B)
    x = basis.x_center + 0.3 * basis.x_scale
    assert back.coverage.judge(x) == pytest.approx(coverage.judge(x), abs=1e-6)
    arrays = dict(np.load(tmp_path / 'm.npz'))
    arrays['coverage_B'] = arrays['coverage_B'][:, :1]
    np.savez(tmp_path / 'broken.npz', **arrays)
    with pytest.raises(FileFormatError):
        ConstantModel.load(tmp_path / 'broken.npz')


def test_the_command_distance_is_small_on_the_training_commands_and_large_on_others(trained):
    data, _, trainer, coverage = trained
    L = lags(data.u, 0.01, coverage.taus)
    h = history(L, None, coverage.taus, None, coverage.rate_span)
    # the kept histories are every settled training sample
    assert max(coverage.command_distance(h[k]) for k in range(2000, 6000, 397)) < 1e-5   # float32
    held = history(np.full((len(coverage.taus), 1), 0.95), None, coverage.taus, None, coverage.rate_span)
    assert coverage.command_distance(held) > 0.3                  # the training's input never held still


def test_a_coverage_with_the_air_estimate_keeps_it_in_the_model_file_and_reads_a_file_without_it(trained, tmp_path):
    from softfd_identify.air_estimate import AirEstimate
    from softfd_sim.pneumatics import PneumaticParams
    data, _, trainer, plain = trained
    air = AirEstimate(PneumaticParams(stall_pressure=5e4, vacuum_pressure=-5e3), (3e-5,), (7e-10,))
    coverage = Coverage.fit(trainer, air)
    # m = 1: a lag per tau, the fastest lag's rate, the air
    assert coverage.histories.shape[1] == len(coverage.taus) + 2 == plain.histories.shape[1] + 1
    model = trainer.model(air=air)
    model.save(tmp_path / 'm.npz')
    back = ConstantModel.load(tmp_path / 'm.npz').coverage
    assert back.air == air
    # the live predictor's history is the one the training kept, at the same sample
    live = back.predictor()
    k = 3000
    live.run(data.u[:k + 1], 0.01)
    assert back.command_distance(live.h) < 1e-5
    # a version-3 file: the same arrays without coverage_air, the rate's and the air's columns and the rate
    # span in the settings, read as lags alone
    from softfd_sim import npz_io
    arrays, metadata, _ = npz_io.load(tmp_path / 'm.npz', 'model', (4,))
    del arrays['coverage_air']
    arrays['coverage_lags'] = arrays['coverage_lags'][:, :-2]
    arrays['coverage_settings'] = arrays['coverage_settings'][:2]
    npz_io.save(tmp_path / 'v3.npz', 'model', 3, arrays, metadata)
    old = ConstantModel.load(tmp_path / 'v3.npz').coverage
    assert old.air is None and old.rate_span == 0.0 and old.predictor().air is None
    lags_only = Coverage.fit(trainer, rate_span=0.0)
    np.testing.assert_array_equal(old.histories, lags_only.histories.astype(np.float32))
    # a coverage that keeps no histories writes an empty array of their width, and reads back without them
    bare = ConstantModel.load(tmp_path / 'm.npz')
    bare.coverage.histories = None
    bare.save(tmp_path / 'bare.npz')
    assert ConstantModel.load(tmp_path / 'bare.npz').coverage.histories is None
    # histories that do not fit the lags and the air are refused
    arrays['coverage_air'] = air.arrays()
    npz_io.save(tmp_path / 'broken.npz', 'model', 4, arrays, metadata)
    with pytest.raises(FileFormatError, match='coverage arrays do not fit'):
        ConstantModel.load(tmp_path / 'broken.npz')


@pytest.mark.parametrize('rate_span', [0.0, 0.6])
def test_the_commands_rate_tells_two_orbits_apart_that_join_without_a_jump(rate_span):
    from softfd_identify.coverage import TAUS
    dt, taus = 0.01, np.asarray(TAUS)
    t = dt * np.arange(4000)
    fast = 0.3 * np.sin(2 * np.pi * t / 2.0)[:, None]              # the trained orbit: period 2 s, 40 s
    L = lags(fast, dt, taus)
    kept = history(L, None, taus, None, rate_span)[900:]
    spec = LatticeSpec(2, 5, 0.5, 1e-6)
    coverage = Coverage(spec, np.array([0]), np.array([10.0]), taus, np.zeros((1 + 2 * len(taus), 2)),
                        np.zeros(2), np.ones(2), histories=kept, rate_span=rate_span)
    # at 40 s (phase 0) the task changes to the same orbit four times slower: the command goes on without a jump
    slow = 0.3 * np.sin(2 * np.pi * t[:100] / 8.0)[:, None]
    U = np.vstack([fast, slow])
    state = coverage.predictor()
    state.reset(U[0])
    distance = []
    for k, u in enumerate(U):
        state.step(u, dt)
        if k >= 3999:
            distance.append(coverage.command_distance(state.h))
    assert max(distance[:1]) < 1e-3                                 # on the trained orbit up to the change
    left = next((k * dt for k, d in enumerate(distance) if d > 0.05), np.inf)
    if rate_span:
        assert left <= 0.2                          # the rate changed by 0.7 u/s: out of reach within 0.2 s
    else:
        assert left > 0.3                           # the lags alone keep the old orbit in reach


def test_a_command_a_sample_late_moves_the_history_by_a_hundredth_of_the_rates_range():
    from softfd_identify.coverage import RATE_SPAN, TAUS
    dt, taus = 0.01, np.asarray(TAUS)
    t = dt * np.arange(1500)
    U = np.sin(2 * np.pi * t / 2.0)[:, None]                        # the fastest orbit's command: 3.1 u/s at most
    late = U.copy()
    late[1000] = late[999]                                           # one command held a sample too long
    h, h_late = (history(lags(u, dt, taus), None, taus, None, RATE_SPAN) for u in (U, late))
    rate_range = RATE_SPAN * 2 * np.pi / 2.0 * 2                     # the rate feature spans +-T du/dt
    assert np.abs(h_late - h).max() < 0.01 * rate_range
    assert np.abs(h_late - h).max() < 0.05 / 2                       # well within max_command_distance
