"""The host <-> Arduino serial protocol, version 2 (docs/serial_protocol.md): framing, CRC, messages.

A frame on the wire is 0x00, COBS(body), 0x00 (the leading delimiter keeps line noise apart from
the frame). The body is

    version (u8) | type (u8) | seq (u8) | length (u8) | payload (length bytes) | CRC-16 (u16, little endian)

with the CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF; `binascii.crc_hqx`) over everything before
it, and COBS the original byte stuffing (the `cobs` package). All multi-byte fields are little endian
(the AVR's order). `FrameDecoder` takes bytes in any chunking, resynchronises on the next delimiter
after garbage, and counts what it drops; it never returns a frame whose CRC or length does not check.
The firmware (firmware/softfd_bridge/) implements the same layout; `test_reference_host.py` checks it
against a host written from the document alone.
"""

from __future__ import annotations

import binascii
import math
import struct
from dataclasses import dataclass

from cobs import cobs

PROTOCOL_VERSION = 2
MAX_PAYLOAD = 32
MAX_BODY = 4 + MAX_PAYLOAD + 2
MAX_CHUNK = MAX_BODY + 1         # the COBS encoding of the longest body

# host -> device
HELLO, SET_COMMAND, HEARTBEAT, CONFIG = 0x01, 0x02, 0x03, 0x04
# device -> host
ACK, HELLO_ACK, TELEMETRY = 0x80, 0x81, 0x82
NAMES = {HELLO: 'hello', SET_COMMAND: 'set_command', HEARTBEAT: 'heartbeat', CONFIG: 'config',
         ACK: 'ack', HELLO_ACK: 'hello_ack', TELEMETRY: 'telemetry'}

# ACK status codes
ACK_OK, ACK_BAD_PAYLOAD, ACK_VERSION, ACK_UNKNOWN_TYPE, ACK_NO_SESSION = 0, 1, 2, 3, 4
ACK_NAMES = {ACK_OK: 'ok', ACK_BAD_PAYLOAD: 'bad payload', ACK_VERSION: 'version', ACK_UNKNOWN_TYPE: 'unknown type',
             ACK_NO_SESSION: 'no session'}

DUTY_SCALE = 1000            # duties travel as signed per mille: u = duty / 1000


def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE (check value of b'123456789' is 0x29B1)."""
    return binascii.crc_hqx(data, 0xFFFF)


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
        return b'\x00' + cobs.encode(body + struct.pack('<H', crc16(body))) + b'\x00'


@dataclass
class DecoderCounters:
    frames: int = 0
    crc_errors: int = 0
    framing_errors: int = 0     # bad COBS, wrong length, a chunk longer than MAX_CHUNK
    version_errors: int = 0     # frames of another protocol version (dropped: the host answers nothing)
    foreign_version: int | None = None  # the version of the last such frame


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
                if len(self._buffer) >= MAX_CHUNK:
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
            body = cobs.decode(chunk)
        except cobs.DecodeError:
            self.counters.framing_errors += 1
            return None
        if len(body) < 6 or body[3] > MAX_PAYLOAD or len(body) != 6 + body[3]:
            self.counters.framing_errors += 1
            return None
        if crc16(body[:-2]) != struct.unpack('<H', body[-2:])[0]:
            self.counters.crc_errors += 1
            return None
        if body[0] != PROTOCOL_VERSION:
            self.counters.version_errors += 1
            self.counters.foreign_version = body[0]
            return None
        self.counters.frames += 1
        return Frame(body[1], body[2], bytes(body[4:-2]), body[0])


# --- messages ------------------------------------------------------------------------------------
def duties(u) -> tuple[int, int, int]:
    """u in [-1, 1]^3 -> signed per mille duties: clipped to [-1, 1], then 1000 u rounded to the nearest
    integer, halves away from zero (docs/serial_protocol.md); ValueError if not 3 finite numbers."""
    values = [float(x) for x in u]
    if len(values) != 3 or not all(math.isfinite(x) for x in values):
        raise ValueError(f'a command needs 3 finite numbers, got {u!r}')
    return tuple(int(math.copysign(math.floor(abs(max(-1.0, min(1.0, x))) * DUTY_SCALE + 0.5), x))
                 for x in values)


def set_command(seq: int, u) -> Frame:
    return Frame(SET_COMMAND, seq, struct.pack('<3h', *duties(u)))


def config(seq: int, timeout_ms: int, max_duty: float, max_inflate_ms: int) -> Frame:
    """CONFIG; max_duty in (0, 1] travels in per mille (at least 1)."""
    duty = int(math.floor(max_duty * DUTY_SCALE + 0.5)) if math.isfinite(max_duty) else -1
    if not (20 <= timeout_ms <= 5000 and 1 <= duty <= DUTY_SCALE and 100 <= max_inflate_ms <= 60000):
        raise ValueError('config: timeout_ms in [20, 5000], max_duty in [0.001, 1], max_inflate_ms in [100, 60000]')
    return Frame(CONFIG, seq, struct.pack('<3H', timeout_ms, duty, max_inflate_ms))


TELEMETRY_FORMAT = '<3hBBHHHHHIBB'     # applied duties, valves, safe, watchdog trips, crc, framing, refused,
#                                          inflation-limit trips, uptime, firmware major, minor


@dataclass
class Telemetry:
    u_applied: tuple                   # (3,) in [-1, 1]
    valves_open: tuple                 # (3,) bool
    safe: bool                         # no session: every output in the safe state (start-up or a watchdog trip)
    watchdog_trips: int
    crc_errors: int
    framing_errors: int
    refused: int                       # frames refused with an ACK (version, type, payload, no session)
    inflate_limit_trips: int
    uptime_ms: int
    firmware: tuple                    # (major, minor)

    @classmethod
    def unpack(cls, payload: bytes) -> 'Telemetry':
        d0, d1, d2, valves, safe, trips, crc, framing, refused, inflate, uptime, major, minor = struct.unpack(
            TELEMETRY_FORMAT, payload)
        return cls((d0 / DUTY_SCALE, d1 / DUTY_SCALE, d2 / DUTY_SCALE), tuple(bool(valves >> i & 1) for i in range(3)),
                   bool(safe), trips, crc, framing, refused, inflate, uptime, (major, minor))


@dataclass
class HelloAck:
    seq: int                           # of the HELLO it answers
    protocol: int
    firmware_major: int
    firmware_minor: int

    @classmethod
    def unpack(cls, payload: bytes) -> 'HelloAck':
        return cls(*struct.unpack('<4B', payload))


@dataclass
class Ack:
    seq: int                           # of the frame it answers
    status: int
    protocol: int                      # the device's protocol version

    @classmethod
    def unpack(cls, payload: bytes) -> 'Ack':
        return cls(*struct.unpack('<3B', payload))


def parse(frame: Frame):
    """A device frame as its message object; ValueError if the payload does not fit the type."""
    kinds = {TELEMETRY: Telemetry, HELLO_ACK: HelloAck, ACK: Ack}
    if frame.type not in kinds:
        raise ValueError(f'unknown device message type 0x{frame.type:02x}')
    try:
        return kinds[frame.type].unpack(frame.payload)
    except struct.error:
        raise ValueError(f'{NAMES[frame.type]} payload of {len(frame.payload)} bytes does not fit') from None
