"""A second, independent host: written from docs/serial_protocol.md alone (its own COBS, CRC and byte
layouts; nothing from protocol.py or link.py), talking to the real firmware in simavr.

If this host and ours disagree with the firmware in the same way, the document is what they share: each
check below names the section of the document it reads. Timing is judged in the MCU's simulated time
(`FirmwareSim.sim_time`); checks not about the watchdog open their session with a 5 s timeout, so that a
host starved on a busy machine does not trip it.
"""

import struct

import pytest
import serial

from softfd_arduino_bridge.firmware_sim import pins_for

# section 2
HELLO, SET_COMMAND, HEARTBEAT, CONFIG, ACK, HELLO_ACK, TELEMETRY = 0x01, 0x02, 0x03, 0x04, 0x80, 0x81, 0x82
OK, BAD_PAYLOAD, VERSION, UNKNOWN_TYPE, NO_SESSION = 0, 1, 2, 3, 4
TELEMETRY_FIELDS = ('d0', 'd1', 'd2', 'valves', 'safe', 'watchdog_trips', 'crc_errors', 'framing_errors',
                    'refused', 'inflate_trips', 'uptime_ms', 'major', 'minor')


def crc(data: bytes) -> int:
    """Section 1: poly 0x1021, init 0xFFFF, not reflected, no final XOR."""
    value = 0xFFFF
    for byte in data:
        value ^= byte << 8
        for _ in range(8):
            value = (value << 1) ^ 0x1021 if value & 0x8000 else value << 1
            value &= 0xFFFF
    return value


def stuff(data: bytes) -> bytes:
    """Section 1: COBS, each zero-free block as (its length + 1) and its bytes (no block reaches 254 here)."""
    return b''.join(bytes([len(block) + 1]) + block for block in data.split(b'\x00'))


def unstuff(chunk: bytes) -> bytes | None:
    out, k = bytearray(), 0
    while k < len(chunk):
        code = chunk[k]
        if code == 0 or k + code > len(chunk):
            return None
        out += chunk[k + 1:k + code]
        k += code
        if k < len(chunk):
            out.append(0)
    return bytes(out)


def wire(version: int, type_: int, seq: int, payload: bytes = b'') -> bytes:
    body = bytes([version, type_, seq, len(payload)]) + payload
    return b'\x00' + stuff(body + struct.pack('<H', crc(body))) + b'\x00'


class ReferenceHost:
    """Frames in and out of the firmware's UART; replies matched by the seq they name (section 1)."""

    def __init__(self, device):
        self.device = device
        self.port = serial.Serial(device.port, 115200, timeout=0.01)
        self.seq = 0
        self.pending = b''
        self.received = []               # (version, type, payload) of every frame whose CRC checked

    def send(self, type_, payload=b'', version=2) -> int:
        self.seq = (self.seq + 1) & 0xFF
        self.port.write(wire(version, type_, self.seq, payload))
        return self.seq

    def read(self, seconds: float) -> None:
        end = self.device.sim_time + seconds
        while self.device.sim_time < end:
            self.pending += self.port.read(256)
            *chunks, self.pending = self.pending.split(b'\x00')
            for chunk in filter(None, chunks):
                body = unstuff(chunk)
                if body and len(body) == 6 + body[3] and crc(body[:-2]) == struct.unpack('<H', body[-2:])[0]:
                    self.received.append((body[0], body[1], body[4:-2]))

    def reply(self, seq: int, seconds: float = 0.5):
        """(version, type, payload) of the ACK or HELLO_ACK that names ``seq``."""
        end = self.device.sim_time + seconds
        while self.device.sim_time < end:
            self.read(0.01)
            for frame in self.received:
                if frame[1] in (ACK, HELLO_ACK) and frame[2][0] == seq:
                    return frame
        raise AssertionError(f'no reply to frame {seq}')

    def ack_status(self, type_, payload=b'', version=2) -> int:
        version_, type_back, p = self.reply(self.send(type_, payload, version))
        assert type_back == ACK and len(p) == 3 and p[2] == 2 and version_ == version    # section 1
        return p[1]

    def telemetry(self) -> dict:
        self.received = []
        self.read(0.12)
        payloads = [p for v, t, p in self.received if t == TELEMETRY]
        assert payloads and len(payloads[-1]) == 24
        return dict(zip(TELEMETRY_FIELDS, struct.unpack('<3hBBHHHHHIBB', payloads[-1])))

    def open_session(self, timeout_ms=5000, max_duty=1000, max_inflate_ms=5000) -> None:
        seq = self.send(HELLO)
        version, type_, p = self.reply(seq)
        assert (version, type_, tuple(p)) == (2, HELLO_ACK, (seq, 2, 2, 0))        # section 2
        assert self.ack_status(CONFIG, struct.pack('<3H', timeout_ms, max_duty, max_inflate_ms)) == OK

    def command(self, *duties) -> int:
        return self.ack_status(SET_COMMAND, struct.pack('<3h', *duties))


@pytest.fixture
def host(device):
    host = ReferenceHost(device)
    host.read(0.1)
    yield host
    host.port.close()


def outputs(host, segment):
    """(inflate PWM value 0-255, deflate PWM value, valve level) as the motor driver sees them (section 4)."""
    inflate, deflate, valve = pins_for(segment)
    d = host.device
    return round(255 * d.duty(inflate)), round(255 * d.duty(deflate)), d.duty(valve)


def test_the_documents_examples_are_what_this_host_sends():
    assert crc(b'123456789') == 0x29B1
    assert wire(2, HELLO, 0) == bytes.fromhex('00 03 02 01 01 03 98 5e 00')
    assert wire(2, SET_COMMAND, 1, struct.pack('<3h', 500, -250, 0)) == bytes.fromhex(
        '00 09 02 02 01 06 f4 01 06 ff 01 03 94 ca 00')
    assert unstuff(bytes.fromhex('05 02 81 06 04 03 02 02 03 e5 a1')) == bytes.fromhex('02 81 06 04 00 02 02 00 e5 a1')


def test_nothing_but_hello_is_acted_on_before_a_session(host):
    t = host.telemetry()
    assert t['safe'] == 1 and t['refused'] == 0                                    # section 2: at power-up
    assert host.command(800, -800, 800) == NO_SESSION                              # section 3
    assert host.ack_status(HEARTBEAT) == NO_SESSION
    assert host.ack_status(CONFIG, struct.pack('<3H', 250, 1000, 5000)) == NO_SESSION
    host.read(0.1)
    assert [outputs(host, k) for k in range(3)] == [(0, 0, 0.0)] * 3
    assert host.telemetry()['refused'] == 3


def test_duties_reach_the_pins_as_the_output_table_says(host):
    host.open_session()
    assert host.command(333, -1000, 0) == OK
    host.read(0.05)
    assert outputs(host, 0) == ((333 * 255 + 500) // 1000, 0, 1.0)                # section 4: d > 0
    assert outputs(host, 1) == (0, 255, 1.0)                                       # d < 0: valve open too
    assert outputs(host, 2) == (0, 0, 0.0)                                         # 0: sealed
    t = host.telemetry()
    assert (t['d0'], t['d1'], t['d2'], t['valves'], t['safe']) == (333, -1000, 0, 0b011, 0)


def test_one_rule_for_wrong_payloads_and_every_refusal_is_counted(host):
    host.open_session()
    assert host.command(400, 0, 0) == OK
    wrong = [(HELLO, b'\x01'), (HEARTBEAT, b'\x00'), (SET_COMMAND, b'\x00' * 5), (CONFIG, b'\x00' * 7),
             (SET_COMMAND, struct.pack('<3h', 1001, 0, 0)),                       # out of range: not clipped
             (CONFIG, struct.pack('<3H', 250, 0, 5000)),                           # max_duty 0
             (CONFIG, struct.pack('<3H', 19, 1000, 5000))]
    for type_, payload in wrong:
        assert host.ack_status(type_, payload) == BAD_PAYLOAD, (type_, payload)
    assert host.ack_status(0x42) == UNKNOWN_TYPE
    host.read(0.05)
    t = host.telemetry()
    assert t['refused'] == len(wrong) + 1 and t['d0'] == 400 and t['safe'] == 0   # nothing changed
    assert host.ack_status(CONFIG, struct.pack('<3H', 5000, 250, 5000)) == OK      # max_duty 250
    assert host.command(800, -800, 100) == OK
    host.read(0.05)
    t = host.telemetry()
    assert (t['d0'], t['d1'], t['d2']) == (250, -250, 100)                         # clipped to max_duty


def test_another_version_is_answered_in_its_own_version_with_the_devices(host):
    seq = host.send(HELLO, version=7)
    version, type_, p = host.reply(seq)
    assert (version, type_, tuple(p)) == (7, ACK, (seq, VERSION, 2))               # section 1
    assert host.ack_status(SET_COMMAND, struct.pack('<3h', 500, 0, 0), version=1) == VERSION
    assert host.telemetry()['safe'] == 1                                           # no session was opened


def test_noise_before_a_leading_delimiter_costs_only_itself(host):
    host.open_session()
    host.port.write(b'\x13\x37\x55')                                               # no trailing 0x00
    assert host.command(200, 0, 0) == OK
    host.read(0.05)
    t = host.telemetry()
    assert t['d0'] == 200 and t['framing_errors'] == 1


def test_the_watchdog_ends_the_session_and_a_hello_opens_a_clean_one(host):
    host.open_session(timeout_ms=250, max_duty=500)
    assert host.command(1000, 0, 0) == OK
    host.read(0.6)                                                                 # silence
    t = host.telemetry()
    assert t['safe'] == 1 and t['watchdog_trips'] == 1 and t['d0'] == 0
    # section 3: from the PWM on (set in the loop pass that took the command) to off, in simulated time
    ocr = [(us, value) for _, kind, name, value, us in host.device.events if name == 'TCCR2A']
    on = next(us for us, value in ocr if value & 0x20)
    off = next(us for us, value in ocr if us > on and not value & 0x20)
    assert 0.249 <= (off - on) * 1e-6 <= 0.252
    assert host.ack_status(HEARTBEAT) == NO_SESSION
    assert host.command(1000, 0, 0) == NO_SESSION
    seq = host.send(HELLO)
    assert host.reply(seq)[1] == HELLO_ACK
    assert host.command(1000, 0, 0) == OK                                          # CONFIG back to its defaults
    host.read(0.05)
    assert host.telemetry()['d0'] == 1000


def test_the_inflation_limit_cuts_closes_and_rearms(host):
    host.open_session(max_inflate_ms=300)
    assert host.command(600, 0, 0) == OK
    host.read(0.45)
    assert host.command(600, 0, 0) == OK                                           # still > 0: stays cut
    host.read(0.05)
    t = host.telemetry()
    assert (t['d0'], t['valves'] & 1, t['inflate_trips']) == (0, 0, 1)            # section 4
    assert outputs(host, 0) == (0, 0, 0.0)
    assert host.command(0, 0, 0) == OK and host.command(600, 0, 0) == OK           # re-armed by a 0
    host.read(0.05)
    assert host.telemetry()['d0'] == 600 and outputs(host, 0)[2] == 1.0
