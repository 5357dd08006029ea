"""The serial codec: known values, round trips, and hostile bytes (property-based)."""

import struct

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from cobs import cobs

from softfd_arduino_bridge import protocol as P

frames = st.builds(P.Frame, st.integers(0, 255), st.integers(0, 255), st.binary(max_size=P.MAX_PAYLOAD))


def test_frames_encode_as_the_documents_examples():
    assert P.crc16(b'123456789') == 0x29B1                       # CRC-16/CCITT-FALSE check value
    # docs/serial_protocol.md, "Examples": a leading and a trailing delimiter around COBS(body)
    examples = {P.Frame(P.HELLO, 0): '00 03 02 01 01 03 98 5e 00',
                P.set_command(1, [0.5, -0.25, 0.0]): '00 09 02 02 01 06 f4 01 06 ff 01 03 94 ca 00',
                P.Frame(P.HELLO_ACK, 6, bytes([0, 2, 2, 0])): '00 05 02 81 06 04 03 02 02 03 e5 a1 00',
                P.Frame(P.ACK, 7, bytes([1, 0, 2])): '00 06 02 80 07 03 01 04 02 77 ae 00'}
    for frame, wire in examples.items():
        assert frame.encode() == bytes.fromhex(wire)
        assert P.FrameDecoder().feed(bytes.fromhex(wire)) == [frame]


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
    bit = data.draw(st.integers(8, 8 * (len(wire) - 1) - 1))     # any bit but the two delimiters
    wire[bit // 8] ^= 1 << (bit % 8)
    decoder = P.FrameDecoder()
    got = decoder.feed(bytes(wire) + P.Frame(P.HEARTBEAT, 9).encode())
    assert frame not in got[:-1] and all(f == P.Frame(P.HEARTBEAT, 9) for f in got[-1:])
    assert got and got[-1] == P.Frame(P.HEARTBEAT, 9)              # resynchronised on the next good frame


@given(frames, st.data())
def test_truncated_frames_are_dropped_and_counted(frame, data):
    wire = frame.encode()
    cut = data.draw(st.integers(2, len(wire) - 2))                # after the leading delimiter
    decoder = P.FrameDecoder()
    assert decoder.feed(wire[:cut] + b'\x00') == []
    assert decoder.counters.crc_errors + decoder.counters.framing_errors == 1


@given(st.binary(max_size=2000))
def test_random_bytes_never_crash_and_never_make_a_frame_of_a_bad_crc(noise):
    decoder = P.FrameDecoder()
    for frame in decoder.feed(noise):
        body = bytes([frame.version, frame.type, frame.seq, len(frame.payload)]) + frame.payload
        assert frame.encode() == b'\x00' + cobs.encode(body + struct.pack('<H', P.crc16(body))) + b'\x00'


@given(frames, st.binary(min_size=1, max_size=60).filter(lambda b: 0 not in b))
def test_noise_without_a_delimiter_costs_only_itself(frame, noise):
    """The leading delimiter keeps noise that did not end in 0x00 apart from the next frame."""
    decoder = P.FrameDecoder()
    assert decoder.feed(noise + frame.encode()) == [frame]
    assert decoder.counters.crc_errors + decoder.counters.framing_errors == 1


def test_garbage_without_delimiter_is_bounded_and_resyncs():
    decoder = P.FrameDecoder()
    assert decoder.feed(b'\x55' * 5000) == []
    good = P.set_command(3, [0.5, -1.0, 0.0])
    assert decoder.feed(b'\x00' + good.encode()) == [good]
    assert decoder.counters.framing_errors == 1


def test_chunks_longer_than_the_longest_frame_are_framing_errors():
    longest = P.Frame(P.TELEMETRY, 1, bytes(range(1, 33)))
    assert len(longest.encode()) == P.MAX_CHUNK + 2                 # 39 bytes between the delimiters
    decoder = P.FrameDecoder()
    assert decoder.feed(longest.encode() + b'\x11' * 40 + b'\x00') == [longest]
    assert decoder.counters.framing_errors == 1


def test_other_protocol_versions_are_refused_and_named():
    decoder = P.FrameDecoder()
    assert decoder.feed(P.Frame(P.TELEMETRY, 1, b'', version=1).encode()) == []
    assert decoder.counters.version_errors == 1 and decoder.counters.foreign_version == 1


def test_messages_pack_and_unpack():
    cmd = P.set_command(7, [0.5, -0.25, 2.0])
    assert struct.unpack('<3h', cmd.payload) == (500, -250, 1000)          # clipped to |u| <= 1
    # per mille, halves away from zero (the documented rounding; Python's round() would give 0 and 2)
    assert P.duties([0.0005, -0.0005, 0.0025]) == (1, -1, 3)
    with pytest.raises(ValueError, match='3 finite numbers'):
        P.set_command(1, [float('nan'), 0, 0])
    with pytest.raises(ValueError, match='config'):
        P.config(1, 10, 1.0, 5000)
    with pytest.raises(ValueError, match='config'):
        P.config(1, 250, 0.0, 5000)                                        # max_duty 0 would silence every pump
    assert struct.unpack('<3H', P.config(1, 250, 0.6, 5000).payload) == (250, 600, 5000)
    payload = struct.pack(P.TELEMETRY_FORMAT, 500, -250, 0, 0b011, 1, 2, 3, 4, 5, 6, 123456, 2, 1)
    t = P.parse(P.Frame(P.TELEMETRY, 1, payload))
    assert t.u_applied == (0.5, -0.25, 0.0) and t.valves_open == (True, True, False) and t.safe
    assert (t.watchdog_trips, t.crc_errors, t.framing_errors, t.refused, t.inflate_limit_trips, t.uptime_ms) \
        == (2, 3, 4, 5, 6, 123456)
    assert t.firmware == (2, 1)
    assert P.parse(P.Frame(P.HELLO_ACK, 3, bytes([9, 2, 2, 0]))) == P.HelloAck(9, 2, 2, 0)
    assert P.parse(P.Frame(P.ACK, 3, bytes([9, P.ACK_NO_SESSION, 2]))) == P.Ack(9, P.ACK_NO_SESSION, 2)
    with pytest.raises(ValueError, match='does not fit'):
        P.parse(P.Frame(P.TELEMETRY, 1, payload[:-1]))
    with pytest.raises(ValueError, match='unknown device message'):
        P.parse(P.Frame(0x55, 1))
