"""The host link against a device written in Python on a pty: what the firmware test cannot reach quickly
(a device that vanishes and comes back, one that stalls, one that answers slowly or speaks another version,
one whose watchdog ended the session)."""

import os
import struct
import threading
import time

import pytest

from softfd_arduino_bridge import protocol as P
from softfd_arduino_bridge.link import Link, LinkConfig


class FakeDevice:
    """A pty whose master side speaks protocol v2 (sessions, replies that name their frame), or answers
    as a device of another ``protocol`` would; ``path`` is a stable symlink to the current slave."""

    def __init__(self, folder, hello_delay=0.0, protocol=P.PROTOCOL_VERSION, header_version=None):
        self.path = str(folder / 'ttyFAKE')
        self.hello_delay, self.protocol = hello_delay, protocol
        self.header_version = protocol if header_version is None else header_version   # v1 devices: their own
        self.commands, self.hellos, self.configs = [], 0, 0
        self.stalled = False
        self.session = False
        self._plug()

    def _plug(self):
        self.master, slave = os.openpty()
        name = os.ttyname(slave)
        self._slave = slave
        if os.path.lexists(self.path):
            os.remove(self.path)
        os.symlink(name, self.path)
        self.alive = True
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def unplug(self):
        self.alive = False
        self.thread.join(2)
        os.close(self.master)
        os.close(self._slave)
        os.remove(self.path)

    def replug(self):
        self._plug()

    def trip(self):
        """The device's watchdog ends the session."""
        self.session = False

    def _send(self, type_, payload):
        try:
            os.write(self.master, P.Frame(type_, 0, payload, version=self.header_version).encode())
        except BlockingIOError:          # the host stopped reading (refused, backing off): the line drops it
            pass

    def _ack(self, frame, status):
        self._send(P.ACK, bytes([frame.seq, status, self.protocol]))

    def _serve(self):
        decoder, last_telemetry = P.FrameDecoder(), 0.0
        os.set_blocking(self.master, False)
        while self.alive:
            try:
                data = os.read(self.master, 256)
            except OSError:                                   # BlockingIOError included: nothing to read
                data = b''
            for f in decoder.feed(data):
                if self.stalled:
                    continue
                if self.protocol != P.PROTOCOL_VERSION:
                    self._ack(f, P.ACK_VERSION)
                elif f.type == P.HELLO:
                    self.hellos += 1
                    self.session = True
                    time.sleep(self.hello_delay)
                    self._send(P.HELLO_ACK, bytes([f.seq, self.protocol, 2, 0]))
                elif not self.session:
                    self._ack(f, P.ACK_NO_SESSION)
                elif f.type == P.SET_COMMAND:
                    self.commands.append(tuple(x / 1000 for x in struct.unpack('<3h', f.payload)))
                    self._ack(f, P.ACK_OK)
                elif f.type == P.CONFIG:
                    self.configs += 1
                    self._ack(f, P.ACK_OK)
            if not self.stalled and time.monotonic() - last_telemetry > 0.05:
                last_telemetry = time.monotonic()
                u = self.commands[-1] if self.commands else (0, 0, 0)
                payload = struct.pack(P.TELEMETRY_FORMAT, *(int(x * 1000) for x in u), 0, int(not self.session),
                                      0, 0, 0, 0, 0, 0, 2, 0)
                self._send(P.TELEMETRY, payload)
            time.sleep(0.002)


def wait(predicate, timeout):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and not predicate():
        time.sleep(0.01)
    return predicate()


@pytest.fixture
def link_to(tmp_path):
    links = []

    def make(device, **kw):
        link = Link(LinkConfig(port=device.path, backoff_initial=0.05, backoff_max=0.4, **kw))
        link.start()
        links.append(link)
        return link
    yield make
    for link in links:
        link.close()


def test_commands_flow_and_stale_commands_become_zeros(tmp_path, link_to):
    device = FakeDevice(tmp_path)
    link = link_to(device, command_timeout=0.2)
    assert wait(lambda: link.status().link_up, 5), link.status().message
    link.set_command([0.25, -0.5, 1.0])
    assert wait(lambda: device.commands and device.commands[-1] == (0.25, -0.5, 1.0), 2)
    assert wait(lambda: device.commands[-1] == (0.0, 0.0, 0.0), 2)      # no new command for 0.2 s: zeros
    with pytest.raises(ValueError):
        link.set_command([float('inf'), 0, 0])
    rate = len(device.commands)
    time.sleep(0.5)
    assert 15 <= len(device.commands) - rate <= 35                      # 50 Hz


def test_device_vanishes_and_comes_back(tmp_path, link_to):
    device = FakeDevice(tmp_path)
    link = link_to(device)
    assert wait(lambda: link.status().link_up, 5)
    device.unplug()                                                     # USB cable pulled
    assert wait(lambda: not link.status().link_up, 3)
    assert wait(lambda: 'cannot open' in link.status().message, 3)      # retrying with backoff
    device.replug()
    assert wait(lambda: link.status().link_up, 5), link.status().message
    assert link.status().connects >= 2 and link.status().disconnects >= 1 and device.hellos == 2   # re-handshaken


def test_a_stalled_device_is_declared_lost_and_handshaken_again(tmp_path, link_to):
    device = FakeDevice(tmp_path)
    link = link_to(device, telemetry_timeout=0.3)
    assert wait(lambda: link.status().link_up, 5)
    device.stalled = True
    assert wait(lambda: not link.status().link_up, 2)
    device.stalled = False
    assert wait(lambda: link.status().link_up, 5) and device.hellos >= 2


def test_a_slow_device_still_handshakes_and_the_caller_never_blocks(tmp_path, link_to):
    device = FakeDevice(tmp_path, hello_delay=0.3)
    link = link_to(device, handshake_timeout=0.2)
    start = time.monotonic()
    for _ in range(100):
        link.set_command([0.1, 0.1, 0.1])
        link.status()
    assert time.monotonic() - start < 0.1                               # no serial I/O on the caller's thread
    assert wait(lambda: link.status().link_up, 5), link.status().message


def test_another_protocol_version_is_refused_and_named(tmp_path, link_to):
    device = FakeDevice(tmp_path, protocol=3, header_version=P.PROTOCOL_VERSION)   # answers in our version
    link = link_to(device)
    assert wait(lambda: link.status().state == 'refused', 5)
    assert link.status().message == 'device speaks protocol 3, this host 2: refused' and not link.status().link_up
    assert not device.commands


def test_a_version_1_device_is_named_though_it_answers_in_its_own_version(tmp_path, link_to):
    device = FakeDevice(tmp_path, protocol=1)
    link = link_to(device, handshake_timeout=0.1)
    assert wait(lambda: 'protocol 1 frames' in link.status().message, 5), link.status().message
    assert not link.status().link_up and not device.commands


def test_a_session_ended_by_the_device_watchdog_is_opened_again(tmp_path, link_to):
    device = FakeDevice(tmp_path)
    link = link_to(device)
    assert wait(lambda: link.status().link_up, 5) and device.configs == 1
    link.set_command([0.2, 0.0, 0.0])
    assert wait(lambda: device.commands and device.commands[-1] == (0.2, 0.0, 0.0), 2)
    device.trip()                                                       # the host was starved: NO_SESSION
    assert wait(lambda: device.hellos == 2 and link.status().sessions == 2, 5), link.status()
    assert device.configs == 2 and link.status().connects == 1          # on the open port
    count = len(device.commands)
    link.set_command([0.3, 0.0, 0.0])
    assert wait(lambda: len(device.commands) > count and device.commands[-1] == (0.3, 0.0, 0.0), 2)


def test_bad_configuration_is_refused():
    with pytest.raises(ValueError, match='parameter command_rate'):
        Link(LinkConfig(command_rate=0.0))
    with pytest.raises(ValueError, match='parameter port'):
        Link(LinkConfig(port=''))


def test_the_node_reports_the_link_in_diagnostics_through_an_unplug(tmp_path, processes, ros_node, installed):
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from softfd_msgs.msg import ActuatorCommand

    from softfd_arduino_bridge.arduino_bridge_node import STREAM
    device = FakeDevice(tmp_path)
    proc = processes.start([str(installed('softfd_arduino_bridge', 'arduino_bridge')), '--ros-args',
                            '-p', f'port:={device.path}', '-p', 'backoff_max:=0.5'])
    diags = []
    ros_node.node.create_subscription(
        DiagnosticArray, '/diagnostics',
        lambda m: diags.extend(s for s in m.status if s.name.startswith('arduino_bridge')), STREAM)
    pub = ros_node.node.create_publisher(ActuatorCommand, 'actuator_cmd', STREAM)
    values = lambda: {kv.key: kv.value for kv in diags[-1].values}   # noqa: E731
    assert ros_node.spin_until(lambda: diags and diags[-1].level == DiagnosticStatus.OK, 30), processes.output(proc)
    for _ in range(20):
        pub.publish(ActuatorCommand(u=[0.1, 0.2, 0.3]))
        ros_node.spin_for(0.02)
    assert ros_node.spin_until(lambda: float(values()['rtt_ms']) > 0, 5)
    assert values()['firmware'] == '2.0' and values()['connects'] == '1' and values()['sessions'] == '1'
    assert device.commands and (0.1, 0.2, 0.3) in device.commands
    device.unplug()
    assert ros_node.spin_until(lambda: diags[-1].level == DiagnosticStatus.ERROR, 10)
    assert 'link down' in diags[-1].message
    device.replug()
    assert ros_node.spin_until(lambda: diags[-1].level == DiagnosticStatus.OK and values()['connects'] == '2', 15)
    assert proc.poll() is None                                           # it never died
