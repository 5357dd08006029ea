"""``demo``: the whole method from nothing, on the embedded simulator (the README's first command).

    demo --output demo_output [--paper] [--quick]

1. simulate the training run headless (full FEM state: the POD snapshots);
2. POD basis, r = 3 + 3 (paper Section IV-A, Fig. 4);
3. record the training run through the real nodes (fem_sim -> markers -> mocap_state) to a bag;
4. train the output-feedback identifier on the bag (eqs. 17-18, 16; Figs. 5-6);
5. record each fault mode forked off healthy runs (two mocap seeds) at several onsets and train the model bank on
   those bags (issue #16: one model per mode, the same trainer);
6. record healthy runs (several seeds, one long) and calibrate the FD thresholds on them for a
   stated false-alarm rate;
7. evaluate the model on a held-out healthy run (Fig. 10);
8. run the paper's three fault scenarios (Figs. 12-14) and healthy runs through the real nodes,
   fd_monitor isolating each alarm with the bank;
9. print the summary table and write ``report.md`` with the figures and ``demo.json``.

Every scenario file it runs is written to ``<output>/scenarios`` (re-run one
with ``scenario``). ``--paper`` uses the paper-size mesh (9273 nodes, about
15x slower); ``--quick`` a shortened plan (4 s input period, shorter runs,
one fault) for CI. The choices (onsets, noise, margins) and why: docs/demo.md.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass, fields, replace
from pathlib import Path

import numpy as np
import yaml

from softfd_sim import PROTOTYPE_REDUCED_MODEL

PAPER_DELAY = {'tube_blocked': 1.09, 'segment_stuck': 2.89, 'supply_overvoltage': 3.72}   # s, Figs. 12-14


@dataclass(frozen=True)
class Plan:
    """What the demo runs. Times in s of sim time; noise in m per marker coordinate."""

    mesh: str = 'default'
    element_order: int = 2                # 1: linear tetrahedra, 2: quadratic (softfd_sim.elements)
    reduced_model: str = str(PROTOTYPE_REDUCED_MODEL)   # a reduced_model file (bench/reduced_plant.py) the plant
                                          # steps in ('': the full FEM); this one: the converged trunk, 30 modes
    plant: str = 'prototype'              # softfd_sim.trunk.PLANTS
    period: float = 8.0                   # input period
    offset: float = 0.2                   # of every chamber's command
    amplitude: float = 0.4                # of three sines 120 deg apart (the tip circles), at period / 2
    common_amplitude: float = 0.4         # of a sine common to the chambers at the period (the trunk extends)
    train_duration: float = 32.0          # 4 periods; the first (start from rest) is skipped in training
    passes: int = 20
    run_duration: float = 30.0
    onset: float = 18.0                   # after the 10 s warm-up and one monitored period
    warmup: float = 10.0
    calibration: tuple = (30.0, 30.0, 240.0)   # healthy runs (s) the thresholds are calibrated on
    healthy_runs: int = 3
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
        """The simulated trunk in words: its mesh, its elements and what steps it."""
        elements = 'quadratic' if self.element_order == 2 else 'linear'
        stepped = f', stepped by the reduced model {Path(self.reduced_model).name}' if self.reduced_model else ''
        return f'mesh {self.mesh}, {elements} tetrahedra{stepped}'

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
                 bank=None) -> dict:
        doc = {'seed': seed, 'duration': duration, 'input': self.program(),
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


def _flushed(line: str) -> None:
    print(line, flush=True)


def _answer(row: dict) -> tuple:
    """(type, segment) of a row's diagnosis (the scenario result's ``isolated``); (None, None) without one."""
    iso = row.get('isolated') or {}
    return iso.get('type'), iso.get('segment')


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
    def simulate_training(self) -> Path:
        from softfd_sim import snapshots
        from softfd_sim.input_program import InputProgram
        from softfd_sim.threads import single_threaded_blas
        from softfd_sim.progress import sim_time_bar
        from softfd_sim.sim_driver import simulator
        path = self.folder / 'training_snapshots.npz'
        if path.exists():
            print(f'{path} exists: reused')
            return path
        single_threaded_blas()
        sim = simulator(self.plan.driver_config())
        program = InputProgram.from_mapping(self.plan.program())
        with sim_time_bar(round(self.plan.train_duration / sim.dt), 'sim_snapshots', sim.dt) as progress:
            arrays = snapshots.record(sim, program, self.plan.train_duration, 2, progress)
        snapshots.save(path, arrays, {'source': 'demo', 'program': program.source, 'plant': self.plan.plant,
                                      'duration': self.plan.train_duration, 'every': 2, **snapshots.sim_metadata(sim)})
        return path

    def pod(self, snapshots_path: Path) -> Path:
        from softfd_identify import pod_basis
        path = self.folder / 'basis.npz'
        self._check(pod_basis.main([str(snapshots_path), '--output', str(path),
                                    '--plot', str(self.figures / 'fig4_singular_values.png')]), 'pod_basis')
        return path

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
            import shutil
            shutil.rmtree(out / 'bag')
        print(f'scenario {name} ({doc["duration"]:g} s)', flush=True)
        result = run_scenario(Scenario.from_yaml(path), out)
        return result

    def record_training(self) -> Path:
        self.run('training', self.plan.scenario(0, self.plan.train_duration, None,
                                                record=('actuator_cmd', 'end_effector')))
        return self.runs / 'training' / 'bag'

    def train(self, bag: Path, basis: Path) -> Path:
        from softfd_identify import train
        path = self.folder / 'model.npz'
        self._check(train.main([str(bag), '--basis', str(basis), '--output', str(path), '--skip',
                                str(self.plan.period), '--passes', str(self.plan.passes), '--plots',
                                str(self.figures)]), 'train')
        return path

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

    def calibrate(self, model: Path) -> tuple[Path, dict]:
        from softfd_monitor import calibrate
        bags = []
        for k, duration in enumerate(self.plan.calibration):
            self.run(f'calibration_{k + 1}', self.plan.scenario(1 + k, duration, str(model),
                                                                record=('actuator_cmd', 'end_effector')))
            bags.append(str(self.runs / f'calibration_{k + 1}' / 'bag'))
        path, report = self.folder / 'thresholds.yaml', self.folder / 'calibration.json'
        p = self.plan
        self._check(calibrate.main([str(model), *bags, '--rule', 'rate', '--false-alarm-rate', str(p.false_alarm_rate),
                                    '--block', str(p.block), '--margin', str(p.margin), '--warmup', str(p.warmup),
                                    '--output', str(path), '--json', str(report)]), 'calibrate_thresholds')
        return path, json.loads(report.read_text())

    def evaluate(self, model: Path) -> dict:
        from softfd_identify import evaluate
        bag = self.runs / 'calibration_1' / 'bag'
        path = self.folder / 'evaluation.json'
        self._check(evaluate.main([str(model), str(bag), '--skip', str(self.plan.warmup), '--json', str(path),
                                   '--plot', str(self.figures / 'fig10_observer_tracking.png'),
                                   '--train', str(self.runs / 'training' / 'bag')]), 'evaluate')
        return json.loads(path.read_text())

    def scenarios_run(self, model: Path, thresholds: Path, bank: Path | None) -> list[tuple[str, dict]]:
        results, p = [], self.plan
        bank = None if bank is None else str(bank)
        for k, (kind, segment) in enumerate(p.faults):
            name = f'fault_{kind}'
            results.append((name, self.run(name, p.scenario(20 + k, p.run_duration, str(model), [(kind, segment)],
                                                            thresholds=str(thresholds), bank=bank))))
        for k in range(p.healthy_runs):
            name = f'healthy_{k + 1}'
            results.append((name, self.run(name, p.scenario(30 + k, p.run_duration, str(model),
                                                            thresholds=str(thresholds), bank=bank))))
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
            rows.append({'scenario': name, 'fault': fault['type'] if fault else 'none',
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
                'timing': self.timing}

    def table(self, summary: dict) -> str:
        lines = ['| scenario | fault | onset (s) | detected at (s) | delay (s) | margin-rule delay (s) | paper delay (s) '
                 '| isolated as (sim s) | false alarms | samples lost (mocap_state / fd_monitor) |',
                 '| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |']
        fmt = lambda v: '-' if v is None else f'{v:.2f}'   # noqa: E731
        for row in summary['rows']:
            fault = row['fault'] if row['fault'] == 'none' else f'{row["fault"]} (segment {row["segment"]})'
            lines.append(f'| {row["scenario"]} | {fault} | {fmt(row["onset"])} | {fmt(row["detected_at"])} | '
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
            f'Plant `{p.plant}` ({p.plant_model()}), input period {p.period:g} s, training run {p.train_duration:g} s x {p.passes} passes, '
            f'runs of {p.run_duration:g} s with the fault at {p.onset:g} s, warm-up {p.warmup:g} s, mocap noise '
            f'{p.mocap_noise * 1e3:g} mm per marker coordinate ({p.mocap_dropout:.0%} of markers hidden, latency '
            f'{p.mocap_latency * 1e3:g} ms). Thresholds: {summary["thresholds_note"]}; the '
            f'margin rule ({p.margin:g} x the largest healthy FD signal) is predicted to give '
            f'{_rate(summary["rules"]["margin"]["predicted_rate_per_hour"])} false alarms per hour. '
            'Method: docs/demo.md.', '',
            '## Fault detection', '', self.table(summary), '',
            f'All faults detected: **{summary["all_detected"]}**; every one faster than in the paper: '
            f'**{summary["faster_than_paper"]}**; false alarms over all runs: **{summary["false_alarms_total"]}** '
            f'({summary["healthy_runs"]} healthy runs); samples lost in transport: **{summary["samples_lost_total"]}**.',
            '', isolation_note(summary['isolation'], p), '',
            '## The model against the baselines', '',
            'On a held-out healthy run (`calibration_1`, after the warm-up), the learned model beside models '
            'fitted on the same training bag (`evaluate --train`, softfd_identify/baselines.py):', '',
            summary['evaluation_table'], '',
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
        total = 9
        t = self.step(1, total, f'simulating the training run ({self.plan.train_duration:g} s, plant {self.plan.plant}, '
                                f'{self.plan.plant_model()})')
        snaps = self.simulate_training()
        self.timing['simulate'] = time.monotonic() - t
        t = self.step(2, total, 'POD basis')
        basis = self.pod(snaps)
        self.timing['pod'] = time.monotonic() - t
        t = self.step(3, total, 'recording the training run through the nodes')
        bag = self.record_training()
        self.timing['record'] = time.monotonic() - t
        t = self.step(4, total, f'training the identifier ({self.plan.passes} passes)')
        model = self.train(bag, basis)
        self.timing['train'] = time.monotonic() - t
        from softfd_monitor.fault_recordings import BANK_MODES       # (it imports this module: here, not above)
        t = self.step(5, total, f'the model bank: {len(self.plan.bank_onsets)} onsets x {len(BANK_MODES)} fault modes, '
                                f'{self.plan.bank_after:g} s each, then training' if self.plan.bank_onsets else
                      'the model bank: none in this plan')
        bank = self.train_bank(basis, model)
        self.timing['bank'] = time.monotonic() - t
        t = self.step(6, total, f'calibrating thresholds on {len(self.plan.calibration)} healthy run(s) '
                                f'({sum(self.plan.calibration):g} s)')
        thresholds, calibration = self.calibrate(model)
        self.timing['calibrate'] = time.monotonic() - t
        t = self.step(7, total, 'evaluating the model on a healthy run')
        evaluation = self.evaluate(model)
        self.timing['evaluate'] = time.monotonic() - t
        t = self.step(8, total, f'{len(self.plan.faults)} fault scenarios and {self.plan.healthy_runs} healthy runs')
        results = self.scenarios_run(model, thresholds, bank)
        self.timing['scenarios'] = time.monotonic() - t
        self.step(9, total, 'summary')
        summary = self.summary(results, calibration, evaluation)
        (self.folder / 'demo.json').write_text(json.dumps(summary, indent=1))
        print(self.table(summary))
        report = self.report(summary)
        print(f'\nall detected: {summary["all_detected"]}, faster than the paper: {summary["faster_than_paper"]}, '
              f'false alarms: {summary["false_alarms_total"]}; report: {report}')
        print(isolation_note(summary['isolation'], self.plan))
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
