"""Pytest set-up shared by every softfd test.

- DDS isolation: each test session claims its own ``ROS_DOMAIN_ID`` (a lock
  file per id, so concurrent sessions on one machine never share one) and
  restricts discovery to this host, before any test can initialise rclpy.
- Processes: the ``processes`` fixture starts helper processes in their own
  process groups and stops every one of them (SIGINT, then SIGTERM, then
  SIGKILL) when the test ends, passed or failed.
- ``ros_context``: an initialised rclpy context for in-process nodes;
  ``ros_node``: a test node in it with an executor and ``spin_until``.
- ``installed``: the path of an installed executable, as ``ros2 run`` finds it.
- Threads: numba's parallel loops run on one thread in the test process (a
  parallel region waits for its slowest thread, so on a busy CI machine
  in-process simulations stalled); the tests of threaded code ask for their
  threads explicitly (`test_identifier.py`, `test_elasticity.py`).
"""

from __future__ import annotations

import fcntl
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent
DOMAIN_RANGE = range(1, 101)   # 0, the default domain, is left to people's own nodes
_domain_lock = None


def _claim_domain_id() -> int:
    global _domain_lock
    for domain in DOMAIN_RANGE:
        handle = open(f'/tmp/softfd-test-domain-{domain}.lock', 'w')
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.close()
            continue
        _domain_lock = handle   # held until this process exits
        return domain
    raise RuntimeError(f'every ROS_DOMAIN_ID in {DOMAIN_RANGE} is taken by another test session')


def pytest_configure(config):
    import numba
    numba.set_num_threads(1)
    os.environ['ROS_DOMAIN_ID'] = str(_claim_domain_id())
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ.pop('ROS_STATIC_PEERS', None)


def pytest_report_header(config):
    return f"ROS_DOMAIN_ID={os.environ['ROS_DOMAIN_ID']} (discovery: localhost only)"


class ProcessGroup:
    """Processes started for one test, each in its own session; all stopped at the end."""

    def __init__(self, logdir: Path):
        self._logdir = logdir
        self._procs: list[tuple[subprocess.Popen, Path]] = []

    def start(self, argv: list[str], **popen_kw) -> subprocess.Popen:
        """Start ``argv`` with stdout and stderr in a log file (see `output`)."""
        log = self._logdir / f'proc{len(self._procs)}-{Path(argv[0]).name}.log'
        handle = open(log, 'wb')
        popen_kw.setdefault('stdout', handle)
        popen_kw.setdefault('stderr', subprocess.STDOUT)
        proc = subprocess.Popen(argv, start_new_session=True, env=popen_kw.pop('env', os.environ.copy()),
                                **popen_kw)
        handle.close()
        self._procs.append((proc, log))
        return proc

    def start_python(self, script: str | Path, *args: str, **popen_kw) -> subprocess.Popen:
        return self.start([sys.executable, str(script), *map(str, args)], **popen_kw)

    def output(self, proc: subprocess.Popen) -> str:
        for candidate, log in self._procs:
            if candidate is proc:
                return log.read_text(errors='replace')
        raise KeyError(proc)

    def stop_all(self, grace: float = 5.0) -> None:
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
            alive = [p for p, _ in self._procs if p.poll() is None]
            if not alive:
                return
            for proc in alive:
                try:
                    os.killpg(proc.pid, sig)
                except ProcessLookupError:
                    pass
            deadline = time.monotonic() + grace
            for proc in alive:
                try:
                    proc.wait(max(0.0, deadline - time.monotonic()))
                except subprocess.TimeoutExpired:
                    pass


@pytest.fixture
def processes(tmp_path):
    group = ProcessGroup(tmp_path)
    try:
        yield group
    finally:
        group.stop_all()


@pytest.fixture
def ros_context():
    """An initialised rclpy context, shut down after the test."""
    import rclpy
    context = rclpy.context.Context()
    rclpy.init(context=context)
    try:
        yield context
    finally:
        rclpy.shutdown(context=context)


class TestNode:
    """An rclpy node for a test, with an executor to spin it."""

    def __init__(self, context, name='softfd_test'):
        import rclpy
        self.node = rclpy.create_node(name, context=context)
        self.executor = rclpy.executors.SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)

    def spin_until(self, predicate, timeout: float, poll: float = 0.02) -> bool:
        """Spin until ``predicate()`` is true (returns True) or ``timeout`` s pass (returns False)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return True
            self.executor.spin_once(timeout_sec=poll)
        return bool(predicate())

    def call(self, client, request, timeout: float, resend_after: float = 5.0):
        """The response to ``request`` (None after ``timeout`` s), resent every ``resend_after`` s: a
        request made right after discovery can be lost before the server's reply path has matched the
        client (then neither side ever hears of it). For services where a repeated request does no
        harm (a query, a refusal, a save to the same path)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            future = client.call_async(request)
            if self.spin_until(future.done, min(resend_after, deadline - time.monotonic())):
                return future.result()
            client.remove_pending_request(future)
        return None

    def spin_for(self, seconds: float) -> None:
        self.spin_until(lambda: False, seconds)


@pytest.fixture
def ros_node(ros_context):
    node = TestNode(ros_context)
    try:
        yield node
    finally:
        node.executor.shutdown()
        node.node.destroy_node()


@pytest.fixture(scope='session')
def installed():
    """installed(pkg, exe) -> the executable's path in install/<pkg>/lib/<pkg>/."""
    def path(package: str, executable: str) -> Path:
        exe = REPO / 'install' / package / 'lib' / package / executable
        if not exe.is_file():
            raise FileNotFoundError(f'{exe} is not built (run ./softfd setup)')
        return exe
    return path
