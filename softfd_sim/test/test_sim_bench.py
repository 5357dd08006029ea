"""sim_bench's command line: the input program and the plant it names, refused with a clear message."""

import json

import pytest

from softfd_sim import PROTOTYPE_REDUCED_MODEL
from softfd_sim.sim_bench import main, run_case


@pytest.mark.parametrize('program, message', [
    ('{"type": "sine", "amplitude": 0.6', 'not an input program: Expecting'),
    ('{"type": "spiral"}', 'not an input program: input.type must be one of'),
])
def test_a_bad_program_is_refused_by_the_command_line(program, message, capsys):
    with pytest.raises(SystemExit) as exit_:
        main(['--json', 'unused.json', '--program', program])
    assert exit_.value.code == 2
    assert message in capsys.readouterr().err


def test_statics_are_refused_on_a_reduced_plant(capsys):
    with pytest.raises(SystemExit):
        main(['--json', 'unused.json', '--reduced-model', str(PROTOTYPE_REDUCED_MODEL), '--element-order', '2',
              '--statics'])
    assert 'the statics are of the full FEM, not with --reduced-model' in capsys.readouterr().err
    with pytest.raises(ValueError, match='statics are of the full FEM'):
        run_case('default', 1, 0.01, 'prototype', statics=True, element_order=2,
                 reduced_model=str(PROTOTYPE_REDUCED_MODEL))


def test_a_case_on_the_reduced_plant_names_its_plant_and_input(capsys):
    """One case in-process (the subprocess's entry): the reduced plant's figures, without the full FEM's
    breakdown, and the program it ran recorded as given."""
    program = {'type': 'constant', 'offset': [0.5, 0.0, 0.0]}
    assert main(['--case', 'default', '--steps', '5', '--response-seconds', '0.05', '--plant', 'prototype',
                 '--element-order', '2', '--reduced-model', str(PROTOTYPE_REDUCED_MODEL),
                 '--program', json.dumps(program)]) == 0
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert (result['element_order'], result['reduced_model'], result['input']) == (
        2, str(PROTOTYPE_REDUCED_MODEL), program)
    assert result['steps_per_s'] > 0 and 'profile_share' not in result and 'static_axial_mm' not in result
    assert result['tip_axial_mm'] > 0          # the chambers inflate: the tip rises
