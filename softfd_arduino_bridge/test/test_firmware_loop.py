"""Firmware in the loop: the real sketch, compiled with avr-gcc, running in simavr; the host's own Link
and node talk to it over its UART pty. Pins are read as a motor driver sees them (firmware_sim)."""

import signal
import struct
import time

import pytest
import serial
from softfd_msgs.msg import ActuatorCommand, ActuatorState

from softfd_arduino_bridge import protocol as P
from softfd_arduino_bridge.arduino_bridge_node import STREAM
from softfd_arduino_bridge.firmware_sim import pins_for
from softfd_arduino_bridge.link import Link, LinkConfig


def telemetry(link):
    """The link's latest telemetry (None until the first frame arrives)."""
    return link.status().telemetry


def segment_outputs(device, segment):
    inflate, deflate, valve = pins_for(segment)
    return device.duty(inflate), device.duty(deflate), device.duty(valve)


class Raw:
    """The host side by hand: exact control over what is sent and when."""

    def __init__(self, device):
        self.device = device
        self.serial = serial.Serial(device.port, 115200, timeout=0.01)
        self.decoder = P.FrameDecoder()
        self.seq = 0
        self.frames = []

    def send(self, frame_or_bytes):
        self.serial.write(frame_or_bytes if isinstance(frame_or_bytes, bytes) else frame_or_bytes.encode())

    def command(self, u):
        self.seq += 1
        self.send(P.set_command(self.seq, u))

    def hello(self):
        """HELLO, and the HELLO_ACK that names it: a session is open."""
        self.seq += 1
        self.send(P.Frame(P.HELLO, self.seq))
        self.frames = []
        end = self.device.sim_time + 1.0
        while self.device.sim_time < end:
            self.pump(0.02)
            if any(f.type == P.HELLO_ACK and P.parse(f).seq == self.seq for f in self.frames):
                return
        raise AssertionError('no HELLO_ACK')

    def pump(self, seconds):
        """Read frames for `seconds` of the MCU's time."""
        end, wall_end = self.device.sim_time + seconds, time.monotonic() + 60.0
        while self.device.sim_time < end and time.monotonic() < wall_end:
            self.frames += self.decoder.feed(self.serial.read(256))

    def telemetry(self):
        self.frames = []
        self.pump(0.15)
        return [P.parse(f) for f in self.frames if f.type == P.TELEMETRY][-1]

    def acks(self):
        return [P.parse(f) for f in self.frames if f.type == P.ACK]


def test_commands_reach_the_right_pins_and_telemetry_reports_them(device):
    # a 5 s device watchdog: a host thread starved on a busy machine must not end the session mid-check
    link = Link(LinkConfig(port=device.port, command_rate=50.0, device_timeout=5.0))
    link.start()
    try:
        assert device.wait_for(lambda: link.status().link_up, 10), link.status().message
        assert link.status().firmware == '2.0' and link.status().sessions == 1
        link.set_command([0.5, -0.25, 0.0])
        assert device.wait_for(lambda: segment_outputs(device, 0)[0] > 0 and segment_outputs(device, 1)[1] > 0, 5)
        assert segment_outputs(device, 0) == (pytest.approx(128 / 255), 0.0, 1.0)    # inflate, valve open
        assert segment_outputs(device, 1) == (0.0, pytest.approx(64 / 255), 1.0)     # deflate, valve open
        assert segment_outputs(device, 2) == (0.0, 0.0, 0.0)                         # hold: sealed
        link.set_command([-1.0, 0.0, 1.0])
        assert device.wait_for(lambda: segment_outputs(device, 2)[0] == 1.0, 5)      # 255: a plain HIGH
        assert segment_outputs(device, 0) == (0.0, 1.0, 1.0) and segment_outputs(device, 1) == (0.0, 0.0, 0.0)
        # 10 s of the MCU's time: the harness paces it to the wall clock, and a host starved on a loaded machine
        # reads the telemetry late (2 s failed once with five heavy processes on two cores)
        assert device.wait_for(lambda: telemetry(link) is not None and telemetry(link).u_applied == (-1.0, 0.0, 1.0), 10)
        s = link.status()
        assert s.telemetry.valves_open == (True, False, True) and not s.telemetry.safe
        assert s.telemetry.firmware == (2, 0)
        assert 0 < s.rtt < link.config.telemetry_timeout       # measured; its size is bridge_bench's (load)
    finally:
        link.close()
    # closing the link sends a zero command: every pump stops, every valve closes
    assert device.wait_for(lambda: all(segment_outputs(device, k) == (0.0, 0.0, 0.0) for k in range(3)), 2)


def test_watchdog_trips_when_commands_stop_and_a_new_session_recovers(device):
    raw = Raw(device)
    raw.hello()
    raw.command([0.8, 0.0, 0.0])
    assert device.wait_for(lambda: segment_outputs(device, 0)[0] > 0.7, 2)
    assert device.wait_for(lambda: segment_outputs(device, 0)[0] == 0.0, 3)           # silence: tripped
    # in simulated time (the MCU's own clock; wall time depends on the machine's load): the PWM of the
    # inflate pin (D3 = OC2B, COM2B1 = bit 5 of TCCR2A) ran from the command until the 250 ms watchdog. The
    # watchdog counts in millis(), which timer 0's overflow advances every 1.024 ms (16 MHz / 64 / 256),
    # by 2 now and then to keep up: the command's stamp can be a tick old when read, and the count can skip a
    # tick, so the pumps run at least 250 ms less two ticks (this ran 249.6 ms once beside a busy core)
    connection = [(us, value & 0x20) for _, kind, name, value, us in device.events if name == 'TCCR2A']
    on = next(us for us, c in connection if c)
    off = next(us for us, c in connection if us > on and not c)
    tick = 64 * 256 / 16e6
    assert 0.25 - 2 * tick <= (off - on) * 1e-6 < 0.27
    t = raw.telemetry()
    assert t.safe and t.watchdog_trips == 1 and t.u_applied == (0.0, 0.0, 0.0)
    assert segment_outputs(device, 0) == (0.0, 0.0, 0.0)
    raw.frames = []
    for _ in range(5):                                   # commands resume: refused, the session is over
        raw.command([0.8, 0.0, 0.0])
        raw.pump(0.05)
    assert [a.status for a in raw.acks()] == [P.ACK_NO_SESSION] * 5
    assert segment_outputs(device, 0) == (0.0, 0.0, 0.0)
    raw.hello()                                          # a new session, with a 5 s watchdog from here on
    raw.seq += 1
    raw.send(P.config(raw.seq, 5000, 1.0, 5000))
    for _ in range(5):
        raw.command([0.8, 0.0, 0.0])
        raw.pump(0.05)
    assert segment_outputs(device, 0)[0] == pytest.approx(204 / 255)
    t = raw.telemetry()
    assert not t.safe and t.watchdog_trips == 1 and t.u_applied == (0.8, 0.0, 0.0) and t.refused == 5


def test_garbage_and_corrupted_frames_are_counted_and_never_acted_on(device):
    raw = Raw(device)
    raw.hello()
    raw.seq += 1
    raw.send(P.config(raw.seq, 5000, 1.0, 5000))                 # a 5 s watchdog: no feeding on the wall clock
    raw.command([0.4, 0.0, 0.0])
    raw.pump(0.1)
    corrupted = bytearray(P.set_command(50, [-1.0, -1.0, -1.0]).encode())
    corrupted[3] ^= 0x10
    raw.send(bytes(corrupted))                                    # CRC error
    raw.send(b'\x13\x37' * 40 + b'\x00')                          # framing error (too long)
    raw.send(P.set_command(51, [1.0, 1.0, 1.0]).encode()[:-4] + b'\x00')   # truncated
    raw.send(P.Frame(0x42, 52).encode())                          # unknown type
    raw.send(P.Frame(P.SET_COMMAND, 53, struct.pack('<3h', -900, 0, 0), version=3).encode())   # other version
    t = raw.telemetry()
    assert t.crc_errors == 1 and t.framing_errors == 2 and t.refused == 2
    assert segment_outputs(device, 0)[0] == pytest.approx(102 / 255)   # still the good command
    assert all(segment_outputs(device, k)[1] == 0.0 for k in range(3))
    raw.frames = []
    raw.send(P.Frame(0x42, 60).encode())
    raw.send(P.Frame(P.SET_COMMAND, 61, struct.pack('<3h', -900, 0, 0), version=3).encode())
    raw.pump(0.1)
    statuses = {a.seq: a.status for a in raw.acks()}
    assert statuses.get(60) == P.ACK_UNKNOWN_TYPE and 61 not in statuses
    # the VERSION refusal comes in the refused frame's version (3), which this v2 decoder drops and names
    assert raw.decoder.counters.foreign_version == 3


def test_continuous_inflation_is_cut_after_the_limit(device):
    link = Link(LinkConfig(port=device.port, max_inflate_time=0.3, device_timeout=5.0))
    link.start()
    try:
        assert device.wait_for(lambda: link.status().link_up, 10)
        link.set_command([0.5, 0.0, 0.0])
        assert device.wait_for(lambda: segment_outputs(device, 0)[0] > 0, 2)
        end = device.sim_time + 3.0
        while device.sim_time < end and segment_outputs(device, 0)[0] > 0:
            link.set_command([0.5, 0.0, 0.0])
            time.sleep(0.02)
        assert segment_outputs(device, 0)[0] == 0.0
        connection = [(us, value & 0x20) for _, kind, name, value, us in device.events if name == 'TCCR2A']
        start = next(us for us, c in connection if c)                 # in simulated time, as above
        cut = next(us for us, c in connection if us > start and not c)
        assert 0.29 <= (cut - start) * 1e-6 < 0.32                     # millis() ticks are 1.024 ms
        assert device.wait_for(lambda: telemetry(link) is not None and telemetry(link).inflate_limit_trips == 1, 2)
    finally:
        link.close()


def test_a_new_host_reconnects_and_handshakes_again(device):
    for _ in range(2):
        link = Link(LinkConfig(port=device.port))
        link.start()
        try:
            assert device.wait_for(lambda: link.status().link_up, 10), link.status().message
            link.set_command([0.0, 0.3, 0.0])
            assert device.wait_for(lambda: segment_outputs(device, 1)[0] > 0.29, 3)
        finally:
            link.close()
        assert device.wait_for(lambda: segment_outputs(device, 1)[0] == 0.0, 2)


def test_the_node_drives_the_firmware_and_stops_the_pumps(device, processes, ros_node, installed):
    proc = processes.start([str(installed('softfd_arduino_bridge', 'arduino_bridge')), '--ros-args',
                            '-p', f'port:={device.port}'])
    node = ros_node.node
    pub = node.create_publisher(ActuatorCommand, 'actuator_cmd', STREAM)
    states = []
    node.create_subscription(ActuatorState, 'actuator_state', states.append, STREAM)
    assert ros_node.spin_until(lambda: states and states[-1].link_ok, 30), processes.output(proc)
    end = time.monotonic() + 1.0
    while time.monotonic() < end:
        pub.publish(ActuatorCommand(u=[0.0, 0.0, -0.6]))
        ros_node.spin_for(0.02)
    assert segment_outputs(device, 2) == (0.0, pytest.approx(153 / 255), 1.0)
    assert ros_node.spin_until(lambda: list(states[-1].u_applied) == [0.0, 0.0, -0.6], 5)
    assert states[-1].source == ActuatorState.SOURCE_HARDWARE
    assert list(states[-1].valve_state) == [ActuatorState.VALVE_CLOSED, ActuatorState.VALVE_CLOSED,
                                            ActuatorState.VALVE_OPEN]
    # commands stop: the host sends zeros after command_timeout (0.25 s), and had it not, the firmware's own
    # watchdog stops the pumps after 250 ms of its time: judged in the MCU's time (a fixed 0.6 s of wall time
    # failed once with the node starved on a loaded machine)
    assert device.wait_for(lambda: segment_outputs(device, 2) == (0.0, 0.0, 0.0), 1.0)
    pub.publish(ActuatorCommand(u=[0.0, 0.0, -0.6]))
    pub.publish(ActuatorCommand(u=[float('nan'), 0.0, 0.0]))       # rejected, not sent
    ros_node.spin_for(0.1)
    proc.send_signal(signal.SIGINT)
    assert proc.wait(20) == 0, processes.output(proc)
    assert device.wait_for(lambda: segment_outputs(device, 2) == (0.0, 0.0, 0.0), 2)
