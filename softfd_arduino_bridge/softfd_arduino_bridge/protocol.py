"""The host <-> Arduino serial protocol, version 1 (docs/serial_protocol.md): framing, CRC, messages.

A frame on the wire is COBS(body) followed by one 0x00 delimiter. The body is

    version (u8) | type (u8) | seq (u8) | length (u8) | payload (length bytes) | CRC-16 (u16, little endian)

with the CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF) over everything before it. All
multi-byte fields are little endian (the AVR's order). `FrameDecoder` takes bytes in any
chunking, resynchronises on the next delimiter after garbage, and counts what it drops; it
never returns a frame whose CRC or length does not check. The firmware
(firmware/softfd_bridge/) implements the same layout; `test_protocol.py` checks both.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field

PROTOCOL_VERSION = 1
MAX_PAYLOAD = 32
MAX_BODY = 4 + MAX_PAYLOAD + 2

# host -> device
HELLO, SET_COMMAND, HEARTBEAT, CONFIG = 0x01, 0x02, 0x03, 0x04
# device -> host
ACK, HELLO_ACK, TELEMETRY = 0x80, 0x81, 0x82
NAMES = {HELLO: 'hello', SET_COMMAND: 'set_command', HEARTBEAT: 'heartbeat', CONFIG: 'config',
         ACK: 'ack', HELLO_ACK: 'hello_ack', TELEMETRY: 'telemetry'}

# ACK status codes
ACK_OK, ACK_BAD_PAYLOAD, ACK_VERSION, ACK_UNKNOWN_TYPE = 0, 1, 2, 3

DUTY_SCALE = 1000            # duties travel as signed per mille: u = duty / 1000


def crc16(data: bytes, crc: int = 0xFFFF) -> int:
    """CRC-16/CCITT-FALSE (check value of b'123456789' is 0x29B1)."""
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
    return crc


def cobs_encode(data: bytes) -> bytes:
    out, block = bytearray([0]), 0
    code_at = 0
    for byte in data:
        if byte == 0:
            out[code_at] = block + 1
            code_at, block = len(out), 0
            out.append(0)
        else:
            out.append(byte)
            block += 1
            if block == 254:
                out[code_at] = 255
                code_at, block = len(out), 0
                out.append(0)
    out[code_at] = block + 1
    return bytes(out)


def cobs_decode(data: bytes) -> bytes:
    """Inverse of `cobs_encode`; ValueError on a malformed encoding (a zero, or a block past the end)."""
    out, k, n = bytearray(), 0, len(data)
    while k < n:
        code = data[k]
        if code == 0 or k + code > n:
            raise ValueError('malformed COBS block')
        block = data[k + 1:k + code]
        if 0 in block:
            raise ValueError('zero inside a COBS block')
        out += block
        k += code
        if code < 255 and k < n:
            out.append(0)
    return bytes(out)


@dataclass(frozen=True)
class Frame:
    type: int
    seq: int
    payload: bytes = b''
    version: int = PROTOCOL_VERSION

    def encode(self) -> bytes:
        if len(self.payload) > MAX_PAYLOAD:
            raise ValueError(f'payload of {len(self.payload)} bytes > {MAX_PAYLOAD}')
        body = bytes([self.version, self.type, self.seq & 0xFF, len(self.payload)]) + self.payload
        return cobs_encode(body + struct.pack('<H', crc16(body))) + b'\x00'


@dataclass
class DecoderCounters:
    frames: int = 0
    crc_errors: int = 0
    framing_errors: int = 0     # bad COBS, wrong length, too long
    version_errors: int = 0


class FrameDecoder:
    """Bytes in (any chunking) -> valid frames out; everything else counted and dropped."""

    def __init__(self):
        self._buffer = bytearray()
        self._overflow = False
        self.counters = DecoderCounters()

    def feed(self, data: bytes) -> list[Frame]:
        frames = []
        for byte in data:
            if byte != 0:
                if len(self._buffer) > 2 * MAX_BODY:
                    self._overflow = True          # garbage or a lost delimiter: drop until the next 0
                else:
                    self._buffer.append(byte)
                continue
            chunk, overflow = bytes(self._buffer), self._overflow
            self._buffer.clear()
            self._overflow = False
            if not chunk and not overflow:
                continue                            # empty frame: idle delimiter
            frame = None if overflow else self._parse(chunk)
            if overflow:
                self.counters.framing_errors += 1
            if frame is not None:
                frames.append(frame)
        return frames

    def _parse(self, chunk: bytes) -> Frame | None:
        try:
            body = cobs_decode(chunk)
        except ValueError:
            self.counters.framing_errors += 1
            return None
        if len(body) < 6 or len(body) != 6 + body[3] or body[3] > MAX_PAYLOAD:
            self.counters.framing_errors += 1
            return None
        if crc16(body[:-2]) != struct.unpack('<H', body[-2:])[0]:
            self.counters.crc_errors += 1
            return None
        if body[0] != PROTOCOL_VERSION:
            self.counters.version_errors += 1
            return None
        self.counters.frames += 1
        return Frame(body[1], body[2], bytes(body[4:-2]), body[0])


# --- messages ------------------------------------------------------------------------------------
def duties(u) -> tuple[int, int, int]:
    """u in [-1, 1]^3 -> signed per mille duties (clipped); ValueError if not 3 finite numbers."""
    import math
    values = [float(x) for x in u]
    if len(values) != 3 or not all(math.isfinite(x) for x in values):
        raise ValueError(f'a command needs 3 finite numbers, got {u!r}')
    return tuple(int(round(max(-1.0, min(1.0, x)) * DUTY_SCALE)) for x in values)


def set_command(seq: int, u) -> Frame:
    return Frame(SET_COMMAND, seq, struct.pack('<3h', *duties(u)))


def config(seq: int, timeout_ms: int, max_duty: float, max_inflate_ms: int) -> Frame:
    if not (20 <= timeout_ms <= 5000 and 0 <= max_duty <= 1 and 100 <= max_inflate_ms <= 60000):
        raise ValueError('config: timeout_ms in [20, 5000], max_duty in [0, 1], max_inflate_ms in [100, 60000]')
    return Frame(CONFIG, seq, struct.pack('<3H', timeout_ms, int(round(max_duty * DUTY_SCALE)), max_inflate_ms))


TELEMETRY_FORMAT = '<3hBBHHHHHIBB'     # duties, valves, watchdog, trips, crc, framing, unknown, inflate trips,
#                                          uptime, firmware major, minor (the protocol version is in every header)


@dataclass
class Telemetry:
    u_applied: tuple                   # (3,) in [-1, 1]
    valves_open: tuple                 # (3,) bool
    watchdog_tripped: bool
    watchdog_trips: int
    crc_errors: int
    framing_errors: int
    unknown_frames: int
    inflate_limit_trips: int
    uptime_ms: int
    firmware: tuple                    # (major, minor)

    @classmethod
    def unpack(cls, payload: bytes) -> 'Telemetry':
        d0, d1, d2, valves, wd, trips, crc, framing, unknown, inflate, uptime, major, minor = struct.unpack(
            TELEMETRY_FORMAT, payload)
        return cls((d0 / DUTY_SCALE, d1 / DUTY_SCALE, d2 / DUTY_SCALE), tuple(bool(valves >> i & 1) for i in range(3)),
                   bool(wd), trips, crc, framing, unknown, inflate, uptime, (major, minor))


@dataclass
class HelloAck:
    firmware_major: int
    firmware_minor: int
    protocol: int

    @classmethod
    def unpack(cls, payload: bytes) -> 'HelloAck':
        return cls(*struct.unpack('<3B', payload))


@dataclass
class Ack:
    seq: int
    status: int

    @classmethod
    def unpack(cls, payload: bytes) -> 'Ack':
        return cls(*struct.unpack('<2B', payload))


def parse(frame: Frame):
    """A device frame as its message object; ValueError if the payload does not fit the type."""
    kinds = {TELEMETRY: Telemetry, HELLO_ACK: HelloAck, ACK: Ack}
    if frame.type not in kinds:
        raise ValueError(f'unknown device message type 0x{frame.type:02x}')
    try:
        return kinds[frame.type].unpack(frame.payload)
    except struct.error:
        raise ValueError(f'{NAMES[frame.type]} payload of {len(frame.payload)} bytes does not fit') from None
