"""The serial codec: known values, round trips, and hostile bytes (property-based)."""

import struct

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from softfd_arduino_bridge import protocol as P

frames = st.builds(P.Frame, st.integers(0, 255), st.integers(0, 255), st.binary(max_size=P.MAX_PAYLOAD))


def test_crc_check_value_and_cobs_known_vectors():
    assert P.crc16(b'123456789') == 0x29B1                       # CRC-16/CCITT-FALSE check value
    assert P.cobs_encode(b'\x11\x22\x00\x33') == b'\x03\x11\x22\x02\x33'
    assert P.cobs_encode(b'\x00') == b'\x01\x01' and P.cobs_encode(b'') == b'\x01'
    assert P.cobs_encode(bytes(range(1, 255))) == b'\xff' + bytes(range(1, 255)) + b'\x01'


@given(st.binary(max_size=600))
def test_cobs_round_trip_has_no_zero(data):
    encoded = P.cobs_encode(data)
    assert 0 not in encoded and P.cobs_decode(encoded) == data


@given(st.lists(frames, max_size=8), st.integers(1, 50))
def test_concatenated_frames_in_any_chunking_decode_exactly(sent, chunk):
    wire = b''.join(f.encode() for f in sent)
    decoder = P.FrameDecoder()
    got = []
    for k in range(0, len(wire), chunk):
        got += decoder.feed(wire[k:k + chunk])
    assert got == sent and decoder.counters.crc_errors == decoder.counters.framing_errors == 0


@settings(max_examples=300)
@given(frames, st.data())
def test_a_flipped_bit_is_never_accepted(frame, data):
    wire = bytearray(frame.encode())
    bit = data.draw(st.integers(0, 8 * (len(wire) - 1) - 1))     # any bit but the delimiter's
    wire[bit // 8] ^= 1 << (bit % 8)
    decoder = P.FrameDecoder()
    got = decoder.feed(bytes(wire) + P.Frame(P.HEARTBEAT, 9).encode())
    assert frame not in got[:-1] and all(f == P.Frame(P.HEARTBEAT, 9) for f in got[-1:])
    assert got and got[-1] == P.Frame(P.HEARTBEAT, 9)              # resynchronised on the next good frame


@given(frames, st.data())
def test_truncated_frames_are_dropped_and_counted(frame, data):
    wire = frame.encode()
    cut = data.draw(st.integers(1, len(wire) - 2))
    decoder = P.FrameDecoder()
    assert decoder.feed(wire[:cut] + b'\x00') == []
    assert decoder.counters.crc_errors + decoder.counters.framing_errors == 1


@given(st.binary(max_size=2000))
def test_random_bytes_never_crash_and_never_make_a_frame_of_a_bad_crc(noise):
    decoder = P.FrameDecoder()
    for frame in decoder.feed(noise):
        body = frame.encode()[:-1]
        assert P.cobs_decode(body)[-2:] == struct.pack('<H', P.crc16(P.cobs_decode(body)[:-2]))


def test_garbage_without_delimiter_is_bounded_and_resyncs():
    decoder = P.FrameDecoder()
    assert decoder.feed(b'\x55' * 5000) == []
    good = P.set_command(3, [0.5, -1.0, 0.0])
    assert decoder.feed(b'\x00' + good.encode()) == [good]
    assert decoder.counters.framing_errors == 1


def test_other_protocol_versions_are_refused():
    decoder = P.FrameDecoder()
    assert decoder.feed(P.Frame(P.TELEMETRY, 1, b'', version=2).encode()) == []
    assert decoder.counters.version_errors == 1


def test_messages_pack_and_unpack():
    cmd = P.set_command(7, [0.5, -0.25, 2.0])
    assert struct.unpack('<3h', cmd.payload) == (500, -250, 1000)          # clipped to |u| <= 1
    with pytest.raises(ValueError, match='3 finite numbers'):
        P.set_command(1, [float('nan'), 0, 0])
    with pytest.raises(ValueError, match='config'):
        P.config(1, 10, 1.0, 5000)
    payload = struct.pack(P.TELEMETRY_FORMAT, 500, -250, 0, 0b011, 1, 2, 3, 4, 5, 6, 123456, 1, 2)
    t = P.parse(P.Frame(P.TELEMETRY, 1, payload))
    assert t.u_applied == (0.5, -0.25, 0.0) and t.valves_open == (True, True, False) and t.watchdog_tripped
    assert (t.watchdog_trips, t.crc_errors, t.framing_errors, t.unknown_frames, t.inflate_limit_trips, t.uptime_ms) \
        == (2, 3, 4, 5, 6, 123456)
    assert t.firmware == (1, 2)
    with pytest.raises(ValueError, match='does not fit'):
        P.parse(P.Frame(P.TELEMETRY, 1, payload[:-1]))
    with pytest.raises(ValueError, match='unknown device message'):
        P.parse(P.Frame(0x55, 1))
