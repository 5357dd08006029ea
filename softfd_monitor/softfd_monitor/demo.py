"""``demo``: the whole method from nothing, on the embedded simulator (the README's first command).

    demo --output demo_output [--paper] [--quick]

1. run the training repertoire on the plant in process (the nodes' code: simulator, mocap, mocap_state's
   estimator), each run recorded as a bag, the full FEM state kept for the POD: by default the reference
   task (`Plan.repertoire` 'reference'), or the task envelope's training tasks ('envelope',
   `softfd_identify.tasks`);
2. POD basis on the union of the snapshots, r = 3 + 3 (paper Section IV-A, Fig. 4);
3. train the output-feedback identifier on every bag (eqs. 17-18, 16; Figs. 5-6), with the model's coverage,
   the plant and the envelope in the model file;
4. record each fault mode forked off healthy runs (two mocap seeds) at several onsets and train the model bank
   on those bags (one model per mode, the same trainer);
5. run the repertoire again with calibration mocap seeds and calibrate the FD thresholds on it for a stated
   false-alarm rate;
6. evaluate the model on a held-out task (Fig. 10) beside baselines fitted on the same repertoire;
7. run the paper's three fault scenarios (Figs. 12-14) and healthy runs through the real nodes (the reference
   task with test mocap seeds, or tasks drawn from the envelope with test seeds), and one healthy run on a task
   the model was never trained on; fd_monitor judging only where its model was trained (UNTRAINED elsewhere)
   and isolating each alarm with the bank;
8. print the summary table (with the task and the share of time judged) and write ``report.md`` with the
   figures and ``demo.json``.

Every scenario file it runs is written to ``<output>/scenarios`` (re-run one
with ``scenario``). ``--paper`` uses the paper-size mesh (9273 nodes, about
15x slower); ``--quick`` a shortened plan (a 4 s reference task, shorter runs,
one fault) for CI. The choices (onsets, noise, margins) and why: docs/demo.md.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from dataclasses import dataclass, fields, replace
from pathlib import Path

import numpy as np
import yaml

from softfd_identify.tasks import Task, TaskEnvelope, default_envelope_path
from softfd_sim import PROTOTYPE_REDUCED_MODEL

EVALUATION_SEED = 50          # the evaluation run's test seed: the 50th (the scenarios take the first ones)
PAPER_DELAY = {'tube_blocked': 1.09, 'segment_stuck': 2.89, 'supply_overvoltage': 3.72}   # s, Figs. 12-14


@dataclass(frozen=True)
class Plan:
    """What the demo runs. Times in s of sim time; noise in m per marker coordinate."""

    mesh: str = 'default'
    element_order: int = 2                # 1: linear tetrahedra, 2: quadratic (softfd_sim.elements)
    reduced_model: str = str(PROTOTYPE_REDUCED_MODEL)   # a reduced_model file (bench/reduced_plant.py) the plant
                                          # steps in ('': the full FEM); this one: the converged trunk, 30 modes
    plant: str = 'prototype'              # softfd_sim.trunk.PLANTS
    # the reference task: the tip circles twice while the trunk extends once per period (an orbit of the task
    # envelope, softfd_identify.tasks.orbit); the bank's fault recordings and the benches replay it
    period: float = 8.0                   # input period
    offset: float = 0.2                   # of every chamber's command
    amplitude: float = 0.4                # of three sines 120 deg apart (the tip circles), at period / 2
    common_amplitude: float = 0.4         # of a sine common to the chambers at the period (the trunk extends)
    # what the model is trained on (docs/demo.md): 'reference', the reference task (train_duration s; the
    # thresholds on its runs of the calibration durations; every scenario on it, with other mocap seeds, and
    # one healthy run on a task it never saw); 'envelope', the envelope's training tasks (all, or those named),
    # each for training_periods input periods after the first (at least training_minimum s), the scenarios on
    # tasks drawn from the envelope with test seeds and one outside it (bench/task_repertoire.py measures it)
    repertoire: str = 'reference'
    train_duration: float = 32.0          # 4 periods; the first (start from rest) is skipped in training
    calibration: tuple = (30.0, 30.0, 240.0)   # healthy runs (s) of the reference task the thresholds are set on
    envelope: str = ''                    # task envelope YAML ('': softfd_identify's config/task_envelope.yaml)
    training_tasks: tuple = ()
    training_periods: float = 3.0
    training_minimum: float = 40.0
    snapshot_every: int = 2               # steps between the POD's snapshots (the envelope's repertoire: 50)
    passes: int = 20
    run_duration: float = 30.0
    onset: float = 18.0                   # after the 10 s warm-up and one monitored period
    warmup: float = 10.0
    healthy_runs: int = 3                 # and one more on a task the model was not trained on
    faults: tuple = (('tube_blocked', 0), ('segment_stuck', 0), ('supply_overvoltage', 'all'))
    mocap_noise: float = 1.0e-4           # a lab's optical system (docs/demo.md)
    mocap_dropout: float = 0.01           # probability that a marker is hidden in a frame
    mocap_latency: float = 0.01           # s
    velocity_window: float = 0.05         # mocap_state, s: what every demo measured ran with (docs/demo.md)
    false_alarm_rate: float = 0.01        # per hour: the thresholds' target (calibrate_thresholds, rate rule)
    margin: float = 1.5                   # the margin rule's threshold / largest healthy FD signal, for comparison
    # the model bank's fault recordings (fault_recordings): every mode forked off healthy runs at these onsets,
    # half a second off the scenarios' onset's phase (the scenarios are not training runs), recorded for
    # bank_after s each; onset k on a healthy run with mocap seed bank_seeds[k % len(bank_seeds)] (bank_runs; two
    # noise draws generalise better than one: docs/fault_detection.md section 8); () trains no bank (the fault
    # scenarios run without isolation)
    bank_onsets: tuple = (18.5, 19.5, 20.5, 21.5, 22.5, 23.5, 24.5, 25.5)
    bank_after: float = 8.0
    bank_seeds: tuple = (7, 8)

    @classmethod
    def quick(cls) -> 'Plan':
        # warm-up 12 s = three periods: the start-up transient's FD signal on x varies between runs, and
        # with 6 s and with 8 s (two periods) live runs alarmed right at the warm-up's end (6.03 s; 8.03 s,
        # x at 1.10-1.14 x threshold, below 0.6 x by 8.5 s) on a loaded machine (docs/demo.md)
        return cls(period=4.0, train_duration=16.0, passes=12, run_duration=20.0, onset=14.0, warmup=12.0,
                   calibration=(56.0,), healthy_runs=1, faults=(('segment_stuck', 0),),
                   bank_onsets=(14.5,), bank_after=4.0)

    def on_legacy(self) -> 'Plan':
        """This plan on the 7 mm plant of sessions 1-7 (the full FEM, linear tetrahedra), as its demo ran
        (issue #14: old plant beside new): the paper's three sines (the chambers' total volume constant) and a
        well-calibrated mocap (0.02 mm, no dropouts, no latency)."""
        return replace(self, plant='legacy', element_order=1, reduced_model='', offset=0.0, amplitude=0.6,
                       common_amplitude=0.0, mocap_noise=2.0e-5, mocap_dropout=0.0, mocap_latency=0.0)

    @classmethod
    def from_dict(cls, values: dict) -> 'Plan':
        """The plan a demo ran, from its ``demo.json`` (``plan``: the fields, lists for tuples; other keys ignored)."""
        def frozen(v):
            return tuple(frozen(x) for x in v) if isinstance(v, list) else v
        return cls(**{f.name: frozen(values[f.name]) for f in fields(cls) if f.name in values})

    def driver_config(self, seed: int = 0):
        """The simulator this plan runs (`softfd_sim.sim_driver.DriverConfig`): its mesh, elements, reduced model,
        plant and mocap; ``seed`` draws the mocap's noise and dropouts."""
        from softfd_sim.sim_driver import DriverConfig
        return DriverConfig(mesh=self.mesh, element_order=self.element_order, reduced_model=self.reduced_model,
                            plant=self.plant, mocap_noise_std=self.mocap_noise, mocap_dropout_rate=self.mocap_dropout,
                            mocap_latency=self.mocap_latency, seed=seed)

    def plant_model(self) -> str:
        """The simulated trunk in one line (`softfd_sim.sim_driver.plant_identity`): what the model file records
        as the plant it was trained on, and fd_monitor is told it monitors."""
        from softfd_sim.sim_driver import plant_identity
        return plant_identity(self.driver_config())

    def task_envelope(self) -> TaskEnvelope:
        return TaskEnvelope.from_yaml(self.envelope or default_envelope_path())

    def reference_task(self, name: str = 'reference') -> Task:
        return Task(name, 'orbit', {'period': self.period, 'offset': self.offset, 'amplitude': self.amplitude,
                                    'common_amplitude': self.common_amplitude}, self.program(), self.period)

    def training_repertoire(self) -> list:
        """The tasks this plan trains on: the reference task, or the envelope's training tasks (those named)."""
        if self.repertoire == 'reference':
            return [self.reference_task()]
        if self.repertoire != 'envelope':
            raise ValueError(f"repertoire: 'reference' or 'envelope', got {self.repertoire!r}")
        tasks = self.task_envelope().training()
        if not self.training_tasks:
            return tasks
        known = {t.name: t for t in tasks}
        unknown = [n for n in self.training_tasks if n not in known]
        if unknown:
            raise ValueError(f'training_tasks: {", ".join(unknown)} not among the envelope\'s training tasks '
                             f'({", ".join(known)})')
        return [known[n] for n in self.training_tasks]

    def held_out_tasks(self) -> list:
        """The tasks the scenarios monitor: one per fault, then one per healthy run, and last one the model was
        not trained on. 'reference': the reference task (run with test mocap seeds), then
        the paper's three sines (0.6 at 8 s), which it never saw; 'envelope': each drawn from
        the envelope with its own test seed (`softfd_identify.seeds`), then the envelope's first task outside
        it."""
        from softfd_identify import seeds
        n = len(self.faults) + self.healthy_runs
        if self.repertoire == 'reference':
            untrained = {'type': 'sine', 'amplitude': [0.6] * 3, 'offset': [0.0] * 3, 'period': [8.0] * 3,
                         'phase': [0.0, 2.0944, 4.1888]}
            return [self.reference_task()] * n + [Task('paper_sines', 'orbit', {'period': 8.0}, untrained, 8.0)]
        envelope = self.task_envelope()
        drawn = [envelope.draw(np.random.default_rng(s), f'task_{s}') for s in seeds.take('test', n)]
        return drawn + envelope.outside()[:1]

    def bank_runs(self) -> list[tuple[int, tuple]]:
        """The bank's fault recordings as (mocap seed, its onsets): onset k on seed bank_seeds[k % len]."""
        n = len(self.bank_seeds)
        if self.bank_onsets and not n:
            raise ValueError(f'bank_seeds: no mocap seed to record the bank_onsets {self.bank_onsets} on')
        return [(seed, self.bank_onsets[k::n]) for k, seed in enumerate(self.bank_seeds) if self.bank_onsets[k::n]]

    @property
    def block(self) -> float:
        """Block length of the threshold calibration's maxima: one input period, so each block sees a whole cycle."""
        return self.period

    def program(self) -> dict:
        """The input: without a common term, the paper's three sines at the period; with one, the sines at half
        the period plus the common sine at the period (the tip circles twice while the trunk extends and
        shortens once; docs/demo.md)."""
        circle = {'amplitude': [self.amplitude] * 3, 'phase': [0.0, 2.0944, 4.1888]}
        if not self.common_amplitude:
            return {'type': 'sine', 'offset': [self.offset] * 3, 'period': [self.period] * 3, **circle}
        return {'type': 'sines', 'offset': [self.offset] * 3,
                'terms': [{**circle, 'period': self.period / 2}, {'amplitude': self.common_amplitude, 'period': self.period}]}

    def scenario(self, seed: int, duration: float, model: str | None, faults=(), record=(), thresholds=None,
                 bank=None, program: dict | None = None) -> dict:
        """A scenario file's mapping; ``program`` the input (default the reference task's)."""
        doc = {'seed': seed, 'duration': duration, 'input': self.program() if program is None else program,
               'mocap': {'noise_std': self.mocap_noise, 'dropout_rate': self.mocap_dropout,
                         'latency': self.mocap_latency},
               'mocap_state': {'velocity_window': self.velocity_window},
               'mesh': self.mesh, 'element_order': self.element_order, 'plant': self.plant, 'model': model,
               'faults': [{'type': t, 'segment': s, 'at': self.onset} for t, s in faults]}
        if self.reduced_model:
            doc['reduced_model'] = self.reduced_model
        if record:
            doc['record'] = list(record)
        if model is not None:
            doc['monitor'] = {'warmup': self.warmup}
        if thresholds is not None:
            doc['thresholds'] = thresholds
        if bank is not None:
            doc['bank'] = bank
        return doc


def outputs(folder: Path):
    """(plan, model, detector configuration) of the finished demo in ``folder``: its ``demo.json``, ``model.npz``
    and ``thresholds.yaml`` (what the benches replay the demo's detector with)."""
    from softfd_identify.model import ConstantModel
    from softfd_monitor.calibrate import read_thresholds
    plan = Plan.from_dict(json.loads((folder / 'demo.json').read_text())['plan'])
    config, _ = read_thresholds(folder / 'thresholds.yaml')
    return plan, ConstantModel.load(folder / 'model.npz'), config


def calibration_samples(folder: Path) -> list:
    """The (u, y) `Samples` of a finished demo's calibration runs (``runs/calibration/*.npz``, what its
    thresholds were calibrated on)."""
    from softfd_monitor import repertoire
    plan = Plan.from_dict(json.loads((folder / 'demo.json').read_text())['plan'])
    return [repertoire.samples(dict(np.load(path)), plan.driver_config().dt)
            for path in sorted((folder / 'runs' / 'calibration').glob('*.npz')) if '.partial' not in path.name]


def _share(value) -> str:
    return '-' if value is None else f'{value:.0%}'


def _rate(value) -> str:
    return 'an unestimated number of' if value is None else f'{value:.3g}'


def isolation_note(isolation: dict | None, plan: Plan) -> str:
    """The report's sentence on the model bank's answers."""
    if isolation is None:
        return 'No model bank in this plan: alarms are not isolated.'
    return (f'Isolation by the model bank (one model per fault mode, trained on the mode forked off healthy runs at '
            f'{len(plan.bank_onsets)} onsets, {plan.bank_after:g} s each, mocap seeds '
            f'{", ".join(map(str, plan.bank_seeds))}; docs/fault_detection.md section 8): '
            f'the type right in **{isolation["type_right"]} of {isolation["faults"]}** faults, type and segment in '
            f'**{isolation["type_and_segment_right"]}**, unknown in {isolation["unknown"]}. A stuck segment is '
            'often told by its type alone: the segments are parallel columns under one cap.')


def _pooled_share(rows: list, results: list) -> float | None:
    judged = sum(r.get('judged_time') or 0.0 for _, r in results)
    total = judged + sum(r.get('untrained_time') or 0.0 for _, r in results)
    return judged / total if total > 0 else None


def _flushed(line: str) -> None:
    print(line, flush=True)


def _answer(row: dict) -> tuple:
    """(type, segment) of a row's diagnosis (the scenario result's ``isolated``); (None, None) without one."""
    iso = row.get('isolated') or {}
    return iso.get('type'), iso.get('segment')


PHASES = {'repertoire': 'training repertoire (in process)', 'pod': 'POD basis', 'train': 'identifier training',
          'bank': 'model bank', 'calibrate': 'threshold calibration', 'evaluate': 'evaluation on a held-out task',
          'scenarios': 'scenarios through the nodes'}


def timing_table(timing: dict) -> str:
    """The demo's steps and their wall time (s), with each one's share of the whole, as a Markdown table."""
    total = sum(timing.values())
    lines = ['| step | wall time (s) | share |', '| --- | ---: | ---: |']
    for key, seconds in timing.items():
        lines.append(f'| {PHASES.get(key, key)} | {seconds:.1f} | {f"{seconds / total:.0%}" if total else "-"} |')
    lines.append(f'| all | {total:.1f} | 100% |')
    return '\n'.join(lines)


def task_cell(row: dict) -> str:
    """The table's "task" cell: the task's name, kind and period."""
    period = row.get('task_period')
    return f'{row["task"]} ({row["task_kind"]}{"" if period is None or not np.isfinite(period) else f", {period:.1f} s"})'


def isolated_as(row: dict) -> str:
    """The table's "isolated as" cell: the answer, the sim time it came, and whether it is right."""
    if row['fault'] == 'none' or row['detected_at'] is None or 'isolated' not in row:
        return '-'
    if row['isolated'] is None:
        return 'no answer'
    (kind, segment), at = _answer(row), row['isolated']['at']
    if kind is None:
        return f'unknown at {at:.2f}'
    right = 'right' if (kind, segment) == (row['fault'], row['segment']) else \
        'type right' if kind == row['fault'] else 'wrong'
    told = 'segment not told' if segment is None else f'segment {segment}'
    return f'{kind} ({told}) at {at:.2f}: {right}'


class Demo:
    def __init__(self, plan: Plan, folder: Path):
        self.plan, self.folder = plan, folder
        self.figures = folder / 'figures'
        self.scenarios = folder / 'scenarios'
        self.runs = folder / 'runs'
        for f in (self.figures, self.scenarios, self.runs):
            f.mkdir(parents=True, exist_ok=True)
        self.timing = {}

    def step(self, k: int, total: int, title: str):
        print(f'\n=== [{k}/{total}] {title}', flush=True)
        return time.monotonic()

    # --- the steps ---------------------------------------------------------------------------
    def repertoire_runs(self, use: str, snapshots: bool) -> tuple[list, list]:
        """(tasks, runs) of the training repertoire simulated in process (`repertoire.run_all`) with mocap seeds
        of ``use`` (`softfd_identify.seeds`): 'training', with the full state for the POD, or 'calibration'. The
        reference repertoire trains on one run of train_duration s and calibrates on runs of the calibration
        durations, each its own seed; the envelope's on every task, one seed. Cached in ``runs/<use>/`` by task,
        seed and duration (a demo re-run reuses them)."""
        from softfd_identify import seeds
        from softfd_monitor import repertoire
        p = self.plan
        if p.repertoire == 'reference':
            durations = (p.train_duration,) if use == 'training' else p.calibration
            plan = [(p.reference_task(), seed, d) for seed, d in zip(seeds.take(use, len(durations)), durations)]
        else:
            seed = seeds.take(use, 1)[0]
            plan = [(t, seed, repertoire.duration(t, p.training_periods, p.training_minimum))
                    for t in p.training_repertoire()]
        jobs = [repertoire.Job(t, seed, d, self.runs / use / f'{t.name}_seed{seed}_{d:g}s.npz',
                               p.snapshot_every if snapshots else 0) for t, seed, d in plan]
        return [t for t, _, _ in plan], repertoire.run_all(p, jobs, log=_flushed)

    def record_training(self) -> tuple[list[Path], list]:
        """The training repertoire's bags (``bags/<task>``: actuator_cmd and end_effector, as `record` writes
        them) and runs."""
        tasks, runs = self.repertoire_runs('training', snapshots=True)
        return [self._write_bag(task.name, run) for task, run in zip(tasks, runs)], runs

    def _write_bag(self, name: str, run: dict) -> Path:
        """``bags/<name>``: a run's actuator_cmd and end_effector, as `record` writes them (a bag is written
        whole from its run: an older one of that name is replaced)."""
        from softfd_identify.training_data import write_bag
        from softfd_monitor.repertoire import samples
        bag = self.folder / 'bags' / name
        if bag.exists():
            shutil.rmtree(bag)
        bag.parent.mkdir(parents=True, exist_ok=True)
        u, y = samples(run, self.plan.driver_config().dt)
        write_bag(bag, u.t, u.values, y.t, y.values)
        return bag

    def pod(self, runs: list) -> Path:
        from softfd_identify import figures
        from softfd_identify.pod import PODBasis
        path = self.folder / 'basis.npz'
        q, v = np.vstack([r['q'] for r in runs]), np.vstack([r['v'] for r in runs])
        start = time.monotonic()
        basis = PODBasis.fit(q, v, runs[0]['q_rest'], runs[0]['ee_nodes'])
        seconds = time.monotonic() - start
        basis_id = basis.save(path, {'sources': [t.name for t in self.plan.training_repertoire()],
                                     'snapshots': int(q.shape[0]), 'n': int(q.shape[1]), 'svd_seconds': seconds})
        figures.singular_values(basis, self.figures / 'fig4_singular_values.png')
        print(f'POD: {q.shape[1]} x {q.shape[0]} snapshots in {seconds:.1f} s; energy {basis.energy_q:.5f} (q) '
              f'{basis.energy_v:.5f} (v); basis {basis_id[:12]}', flush=True)
        return path

    def train(self, bags: list[Path], basis_path: Path) -> Path:
        """The identifier on every training bag (`train.fit`, the start of each skipped), with the plant
        and the envelope in the model's metadata; Figs. 5-6 and the weight norms."""
        from softfd_identify import train
        from softfd_identify.air_estimate import AirEstimate, default_air_path
        from softfd_identify.pod import PODBasis
        from softfd_identify.rbf_lattice import LatticeSpec
        from softfd_identify.trainer import TrainConfig
        from softfd_monitor.repertoire import SETTLE
        p, path = self.plan, self.folder / 'model.npz'
        basis = PODBasis.load(basis_path)
        skip = p.period if p.repertoire == 'reference' else SETTLE      # the start from rest is off the orbit
        config = TrainConfig(passes=p.passes, skip=skip, lattice=LatticeSpec(basis.r))
        # the chambers' air the coverage's command histories hold: the shipped plant's pumps and chambers (another
        # plan's plant keeps them too: the estimate is a function of the commands, the same in training and live)
        air = AirEstimate.from_yaml(default_air_path())
        trainer, model = train.fit([str(b) for b in bags], basis, basis_path, config, threads=1,
                                   metadata={'plant': p.plant_model(), 'input_envelope': p.task_envelope().as_dict()},
                                   air=air)
        model_id = model.save(path)
        train.write_plots(trainer, self.figures)
        trained = int(np.count_nonzero(model.coverage.excitation >= model.coverage.e_min))
        print(f'train: {len(trainer.series)} stretch(es), {sum(s.duration for s in trainer.series):.0f} s x {p.passes} '
              f'passes in {model.metadata["wall_time"]:.0f} s; {len(model.nodes)} nodes stored, {trained} converged '
              f'(learning exponent >= {model.coverage.e_min:g}); model {model_id[:12]}', flush=True)
        return path

    def calibrate(self, model_path: Path) -> tuple[Path, dict]:
        """Thresholds for the plan's false-alarm rate on the repertoire re-run with a calibration mocap seed
        (`calibrate.calibrate`: the offline replay is the live detector's code), written as fd_monitor's
        parameters."""
        from softfd_identify.model import ConstantModel
        from softfd_monitor import calibrate, repertoire
        from softfd_monitor.fault_detector import DetectorConfig
        p = self.plan
        tasks, runs = self.repertoire_runs('calibration', snapshots=False)
        config = DetectorConfig(warmup=p.warmup)
        report = calibrate.calibrate(ConstantModel.load(model_path), [repertoire.samples(r, p.driver_config().dt) for r in runs],
                                     config, p.margin, 'rate', p.false_alarm_rate, p.block)
        report['bags'] = [f'{t.name} (in process)' for t in tasks]
        path = self.folder / 'thresholds.yaml'
        calibrate.write_thresholds(path, report, config)
        (self.folder / 'calibration.json').write_text(json.dumps(report, indent=1))
        print(f'thresholds {[f"{x:.3g}" for x in report["thresholds"]]}: {calibrate.note(report)}', flush=True)
        return path, report

    def evaluate(self, model_path: Path, training_bags: list[Path]) -> dict:
        """The model on the first healthy run's task (simulated in process with a test seed no scenario uses,
        recorded as ``bags/held_out``), beside the baselines fitted on the training bags (`evaluate.evaluate`)."""
        from softfd_identify import baselines, evaluate, figures, training_data
        from softfd_identify.fd_observer import FDObserver
        from softfd_identify.model import ConstantModel
        from softfd_identify import seeds
        from softfd_monitor import repertoire
        p = self.plan
        task = p.held_out_tasks()[len(p.faults)]
        seed = seeds.take('test', 1, start=EVALUATION_SEED)[0]
        (run,) = repertoire.run_all(p, [repertoire.Job(task, seed, p.run_duration, self.runs / 'held_out' /
                                                       f'{task.name}_seed{seed}.npz')], log=_flushed)
        bag = self._write_bag('held_out', run)
        model = ConstantModel.load(model_path)
        dt = model.metadata['training']['identifier']['dt']
        series = training_data.load([bag], dt=dt, use_state=False)
        training = training_data.skip_start(training_data.load(training_bags, dt=dt, use_state=False),
                                            model.metadata['training']['skip'])
        result = evaluate.evaluate(model, series, skip=p.warmup, baselines=baselines.fit(training, baselines.NAMES))
        result['task'] = task.as_dict()
        (self.folder / 'evaluation.json').write_text(json.dumps(result, indent=1))
        s = training_data.skip_start(series, p.warmup)[0]
        figures.outputs(s.t, s.y, evaluate.observer_errors(FDObserver(model, 2.0), s)[0],
                        self.figures / 'fig10_observer_tracking.png', f'FD observer (19), gain 2: held-out {task.name}')
        print(evaluate.table(result))
        return result

    def run(self, name: str, doc: dict) -> dict:
        """Write the scenario file and run it through the real nodes; its result."""
        from softfd_monitor.ros_scenario import run_scenario
        from softfd_monitor.scenario import Scenario
        path = self.scenarios / f'{name}.yaml'
        doc = dict(doc)
        for key in ('model', 'thresholds', 'bank'):      # scenario paths are relative to the scenario file
            if isinstance(doc.get(key), str):
                doc[key] = str(Path(doc[key]).resolve())
        path.write_text(yaml.safe_dump(doc, sort_keys=False))
        out = self.runs / name
        if (out / 'bag').exists():
            shutil.rmtree(out / 'bag')
        print(f'scenario {name} ({doc["duration"]:g} s)', flush=True)
        result = run_scenario(Scenario.from_yaml(path), out)
        return result

    def train_bank(self, basis: Path, model: Path) -> Path | None:
        """The fault recordings (`fault_recordings.record`, in a fresh process: it forks, which is unsafe after
        this one's simulator started its threads) and the bank trained on them beside the healthy model."""
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor
        from softfd_identify import train_bank
        from softfd_monitor import fault_recordings
        p = self.plan
        if not p.bank_onsets:
            return None
        bags, bank = self.folder / 'fault_bags', self.folder / 'bank'
        with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context('spawn')) as pool:
            for seed, onsets in p.bank_runs():
                pool.submit(fault_recordings.record, p, bags, onsets, p.bank_after, seed, log=_flushed).result()
        self._check(train_bank.main([str(bags), '--basis', str(basis), '--healthy', str(model), '--output', str(bank),
                                     '--passes', str(p.passes)]), 'train_bank')
        return bank

    def scenarios_run(self, model: Path, thresholds: Path, bank: Path | None) -> list[tuple[str, dict]]:
        """The fault scenarios and healthy runs through the nodes, each on its held-out task (`Plan.held_out_tasks`,
        the task's test seed also the mocap's; the run outside the envelope on the next test seed)."""
        from softfd_identify import seeds
        results, p = [], self.plan
        bank = None if bank is None else str(bank)
        tasks = p.held_out_tasks()
        named = [(f'fault_{kind}', [(kind, segment)]) for kind, segment in p.faults]
        named += [(f'healthy_{k + 1}', []) for k in range(p.healthy_runs)] + [('untrained_task', [])]
        for (name, faults), task, seed in zip(named, tasks, seeds.take('test', len(named))):
            result = self.run(name, p.scenario(seed, p.run_duration, str(model), faults, thresholds=str(thresholds),
                                               bank=bank, program=task.program))
            results.append((name, {**result, 'task': task.as_dict()}))
        return results

    @staticmethod
    def _check(code: int, what: str) -> None:
        if code != 0:
            raise RuntimeError(f'{what} failed (exit {code})')

    # --- summary -----------------------------------------------------------------------------
    def summary(self, results, calibration: dict, evaluation: dict) -> dict:
        from softfd_identify import evaluate
        from softfd_monitor.calibrate import note
        from softfd_monitor.scenario import first_alarm
        margin_thresholds = calibration['rules']['margin']['thresholds']
        rows = []
        for name, r in results:
            fault = r['faults'][0] if r['faults'] else None
            status_file = self.runs / name / 'status.npz'
            # what the margin rule's thresholds would have done with the same FD signals
            margin_alarm = first_alarm(dict(np.load(status_file)), margin_thresholds) if status_file.exists() else None
            rows.append({'scenario': name, 'task': r['task']['name'], 'task_kind': r['task']['kind'],
                         'task_period': r['task']['period'], 'judged_share': r.get('judged_share'),
                         'plant_mismatch': r.get('plant_mismatch', False),
                         'fault': fault['type'] if fault else 'none',
                         'segment': fault['segment'] if fault else None,
                         'onset': fault['onset'] if fault else None,
                         'detected_at': fault['detected_at'] if fault else None,
                         'delay': fault['delay'] if fault else None,
                         'margin_rule_delay': (margin_alarm - fault['onset'] if fault and margin_alarm is not None
                                               else None),
                         'paper_delay': PAPER_DELAY.get(fault['type']) if fault else None,
                         'false_alarms': len(r['false_alarms']), 'wall_time': r['wall_time'],
                         'samples_lost': r['samples_lost'], 'gaps': r['gaps'],
                         **({'isolated': fault['isolated']} if fault and 'isolated' in fault else {})})
        faults = [row for row in rows if row['fault'] != 'none']
        return {'plan': {**self.plan.__dict__, 'block': self.plan.block}, 'rows': rows,
                'all_detected': all(row['delay'] is not None for row in faults),
                'faster_than_paper': all(row['delay'] is not None and row['delay'] < row['paper_delay']
                                         for row in faults),
                'false_alarms_total': sum(row['false_alarms'] for row in rows),
                # the bank's answers (None: no bank): of the faults, how many got their type, and type and segment
                'isolation': None if not any('isolated' in row for row in faults) else {
                    'faults': len(faults),
                    'type_right': sum(_answer(row)[0] == row['fault'] for row in faults),
                    'type_and_segment_right': sum(_answer(row) == (row['fault'], row['segment']) for row in faults),
                    'unknown': sum(row.get('isolated') is not None and _answer(row)[0] is None for row in faults)},
                # what detection saw: end_effector samples missing at fd_monitor (mocap frames lost included)
                'samples_lost_total': sum(row['samples_lost'].get('fd_monitor') or 0 for row in rows),
                'healthy_runs': sum(row['fault'] == 'none' for row in rows),
                'thresholds': calibration['thresholds'], 'thresholds_note': note(calibration),
                'rules': calibration['rules'],
                'leave_one_out_margin': calibration.get('leave_one_out_margin'),
                'evaluation_nrmse': evaluation['observer']['nrmse'], 'evaluation_table': evaluate.table(evaluation),
                'evaluation_task': evaluation.get('task', {}).get('name'),
                # the share of the time after the warm-up judged, over every run fd_monitor reported it for
                'judged_share': _pooled_share(rows, results),
                'plant_mismatch': any(row['plant_mismatch'] for row in rows),
                'timing': self.timing}

    def table(self, summary: dict) -> str:
        lines = ['| scenario | task | judged | fault | onset (s) | detected at (s) | delay (s) | margin-rule delay (s) '
                 '| paper delay (s) | isolated as (sim s) | false alarms | samples lost (mocap_state / fd_monitor) |',
                 '| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |']
        fmt = lambda v: '-' if v is None else f'{v:.2f}'   # noqa: E731
        for row in summary['rows']:
            fault = row['fault'] if row['fault'] == 'none' else f'{row["fault"]} (segment {row["segment"]})'
            judged = '-' if row.get('judged_share') is None else f'{row["judged_share"]:.0%}'
            lines.append(f'| {row["scenario"]} | {task_cell(row)} | {judged} | {fault} | {fmt(row["onset"])} | '
                         f'{fmt(row["detected_at"])} | '
                         f'{fmt(row["delay"]) if row["fault"] == "none" or row["delay"] is not None else "missed"} | '
                         f'{fmt(row["margin_rule_delay"])} | {fmt(row["paper_delay"])} | {isolated_as(row)} | '
                         f'{row["false_alarms"]} | '
                         f'{row["samples_lost"].get("mocap_state")} / {row["samples_lost"].get("fd_monitor")} |')
        return '\n'.join(lines)

    def report(self, summary: dict) -> Path:
        p = self.plan
        figs = sorted(self.figures.glob('*.png'))
        runs = [(name, self.runs / name / 'residuals.png') for name in (r['scenario'] for r in summary['rows'])]
        text = [
            '# softfd demo report', '',
            f'Plant: {p.plant_model()}. Trained on {len(p.training_repertoire())} tasks of the envelope '
            f'`{Path(p.envelope or default_envelope_path()).name}` ({", ".join(t.name for t in p.training_repertoire())}) '
            f'x {p.passes} passes; monitored on tasks drawn from it with test seeds, never trained or calibrated on, '
            f'and one outside it; runs of {p.run_duration:g} s with the fault at {p.onset:g} s, warm-up {p.warmup:g} s, '
            f'mocap noise '
            f'{p.mocap_noise * 1e3:g} mm per marker coordinate ({p.mocap_dropout:.0%} of markers hidden, latency '
            f'{p.mocap_latency * 1e3:g} ms). Thresholds: {summary["thresholds_note"]}; the '
            f'margin rule ({p.margin:g} x the largest healthy FD signal) is predicted to give '
            f'{_rate(summary["rules"]["margin"]["predicted_rate_per_hour"])} false alarms per hour. '
            'Method: docs/demo.md.', '',
            '## Fault detection', '', self.table(summary), '',
            f'All faults detected: **{summary["all_detected"]}**; every one faster than in the paper: '
            f'**{summary["faster_than_paper"]}**; false alarms over all runs: **{summary["false_alarms_total"]}** '
            f'({summary["healthy_runs"]} healthy runs); samples lost in transport: **{summary["samples_lost_total"]}**; '
            f'time judged over all runs: **{_share(summary["judged_share"])}** (fd_monitor judges only where its model '
            'was trained: UNTRAINED elsewhere, docs/fault_detection.md).',
            '', isolation_note(summary['isolation'], p), '',
            '## The model against the baselines', '',
            f'On a held-out task (`{summary["evaluation_task"]}`, after the warm-up), the learned model beside models '
            'fitted on the same training bags (softfd_identify/baselines.py):', '',
            summary['evaluation_table'], '',
            '## Where the time went', '', timing_table(self.timing), '',
            '## Figures', '']
        for fig in figs:
            text += [f'### {fig.stem}', '', f'![{fig.stem}](figures/{fig.name})', '']
        for name, fig in runs:
            if fig.exists():
                text += [f'### {name}: FD signals', '', f'![{name}]({fig.relative_to(self.folder)})', '']
        path = self.folder / 'report.md'
        path.write_text('\n'.join(text))
        return path

    def execute(self) -> dict:
        p, total = self.plan, 8
        tasks = p.training_repertoire()
        t = self.step(1, total, f'the training repertoire ({p.repertoire}: {", ".join(t.name for t in tasks)}) in '
                                f'process, plant {p.plant_model()}')
        bags, runs = self.record_training()
        self.timing['repertoire'] = time.monotonic() - t
        t = self.step(2, total, 'POD basis')
        basis = self.pod(runs)
        del runs
        self.timing['pod'] = time.monotonic() - t
        t = self.step(3, total, f'training the identifier on {len(bags)} bags ({p.passes} passes)')
        model = self.train(bags, basis)
        self.timing['train'] = time.monotonic() - t
        from softfd_monitor.fault_recordings import BANK_MODES       # (it imports this module: here, not above)
        t = self.step(4, total, f'the model bank: {len(p.bank_onsets)} onsets x {len(BANK_MODES)} fault modes, '
                                f'{p.bank_after:g} s each, then training' if p.bank_onsets else
                      'the model bank: none in this plan')
        bank = self.train_bank(basis, model)
        self.timing['bank'] = time.monotonic() - t
        runs_n = len(p.calibration) if p.repertoire == 'reference' else len(tasks)
        t = self.step(5, total, f'calibrating thresholds on {runs_n} healthy run(s) of the repertoire with calibration '
                                'seeds')
        thresholds, calibration = self.calibrate(model)
        self.timing['calibrate'] = time.monotonic() - t
        t = self.step(6, total, 'evaluating the model on a held-out task')
        evaluation = self.evaluate(model, bags)
        self.timing['evaluate'] = time.monotonic() - t
        t = self.step(7, total, f'{len(p.faults)} fault scenarios and {p.healthy_runs} healthy runs through the nodes '
                                '(test seeds), one healthy run on a task the model was not trained on')
        results = self.scenarios_run(model, thresholds, bank)
        self.timing['scenarios'] = time.monotonic() - t
        self.step(8, total, 'summary')
        summary = self.summary(results, calibration, evaluation)
        (self.folder / 'demo.json').write_text(json.dumps(summary, indent=1))
        print(self.table(summary))
        report = self.report(summary)
        print(f'\nall detected: {summary["all_detected"]}, faster than the paper: {summary["faster_than_paper"]}, '
              f'false alarms: {summary["false_alarms_total"]}, time judged: {_share(summary["judged_share"])}; '
              f'report: {report}')
        print(isolation_note(summary['isolation'], p))
        print(timing_table(self.timing))
        return summary


def arguments(argv=None) -> tuple[Plan, Path]:
    """The plan and the output folder the command line asks for."""
    ap = argparse.ArgumentParser(prog='demo', description=__doc__.splitlines()[0])
    ap.add_argument('--output', default='demo_output', help='folder for everything it writes')
    ap.add_argument('--paper', action='store_true', help='the full FEM on the paper-size mesh (9273 nodes, linear '
                                                         'tetrahedra; about 15x slower)')
    ap.add_argument('--quick', action='store_true', help='a shortened plan (CI)')
    ap.add_argument('--plant', choices=('prototype', 'legacy'), default='prototype',
                    help="the simulated plant; 'legacy': the 7 mm plant with the paper's sines and 0.02 mm mocap")
    ap.add_argument('--full-fem', action='store_true',
                    help='the full FEM on linear tetrahedra (the plant of sessions 8-19, 19-33 %% stiffer than the '
                         'converged trunk) instead of the converged trunk\'s reduced model')
    ap.add_argument('--reduced-model', help='another reduced_model file (bench/reduced_plant.py --save-model) for the '
                                            'plant to step in (its mesh and --element-order must match)')
    ap.add_argument('--element-order', type=int, choices=(1, 2), default=2,
                    help='of --reduced-model\'s mesh: 1 linear, 2 quadratic tetrahedra (default)')
    args = ap.parse_args(argv)
    plan = Plan.quick() if args.quick else Plan()
    if args.paper or args.full_fem:
        plan = replace(plan, element_order=1, reduced_model='', **({'mesh': 'paper'} if args.paper else {}))
    elif args.reduced_model:
        plan = replace(plan, element_order=args.element_order, reduced_model=str(Path(args.reduced_model).resolve()))
    if args.plant == 'legacy':
        plan = plan.on_legacy()
    return plan, Path(args.output)


def main(argv=None) -> int:
    plan, output = arguments(argv)
    from softfd_monitor.ros_scenario import interruptible
    interruptible()
    start = time.monotonic()
    try:
        summary = Demo(plan, output).execute()
    except (ValueError, FileNotFoundError, RuntimeError) as exc:
        print(f'demo: {exc}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print('demo: interrupted', file=sys.stderr)
        return 130
    print(f'demo finished in {time.monotonic() - start:.0f} s')
    return 0 if summary['all_detected'] and summary['false_alarms_total'] == 0 else 1


if __name__ == '__main__':
    sys.exit(main())
