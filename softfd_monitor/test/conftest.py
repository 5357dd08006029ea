"""Fixtures of softfd_monitor's tests: the quick demo, run once per session for the tests that need its
outputs (its own end-to-end test, and the multi-host test, which re-runs its fault scenario across hosts)."""

import signal
import subprocess

import pytest


@pytest.fixture(scope='session')
def quick_demo(installed, tmp_path_factory):
    """(output folder, exit code, stdout, stderr) of ``demo --quick`` (the demo's plant)."""
    out = tmp_path_factory.mktemp('quick_demo') / 'demo'
    proc = subprocess.Popen([str(installed('softfd_monitor', 'demo')), '--quick', '--output', str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        stdout, stderr = proc.communicate(timeout=1800)
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGINT)        # the demo stops every node it started (SIGKILL would orphan them)
        stdout, stderr = proc.communicate(timeout=60)
    return out, proc.returncode, stdout, stderr
