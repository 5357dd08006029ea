"""A broken message contract fails the colcon build loudly, naming the problem.

Each case builds a scratch copy of softfd_msgs with one defect, in its own
build and install folders, in the same environment the workspace is built in.
"""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
pytestmark = [pytest.mark.build, pytest.mark.slow]


def build_scratch_copy(tmp_path, edit):
    shutil.copytree(REPO / 'softfd_msgs', tmp_path / 'softfd_msgs')
    edit(tmp_path / 'softfd_msgs')
    python = Path(sys.executable)
    return subprocess.run(
        ['colcon', 'build', '--base-paths', 'softfd_msgs',
         '--cmake-args', f'-DPython3_EXECUTABLE={python}', '-DBUILD_TESTING=OFF'],
        cwd=tmp_path, capture_output=True, text=True, timeout=300, env=os.environ.copy())


def test_malformed_field_fails_the_build(tmp_path):
    def edit(pkg):
        (pkg / 'msg' / 'Broken.msg').write_text('float64[3 u\n')
        cmake = pkg / 'CMakeLists.txt'
        cmake.write_text(cmake.read_text().replace('"msg/Fault.msg"', '"msg/Fault.msg"\n  "msg/Broken.msg"'))

    result = build_scratch_copy(tmp_path, edit)
    output = result.stdout + result.stderr
    assert result.returncode != 0
    assert "Error processing 'float64[3 u' of 'softfd_msgs/Broken'" in ' '.join(output.split())


def test_undeclared_dependency_fails_the_build(tmp_path):
    def edit(pkg):
        msg = pkg / 'msg' / 'ActuatorCommand.msg'
        msg.write_text(msg.read_text() + 'sensor_msgs/Imu imu\n')

    result = build_scratch_copy(tmp_path, edit)
    assert result.returncode != 0
    assert "KeyError: 'sensor_msgs'" in result.stdout + result.stderr
    assert 'Failed   <<< softfd_msgs' in result.stdout + result.stderr
