"""The bridge through the simulated firmware (simavr, about 1x real time): command-to-pin latency and the
sustained command rate.

    ./softfd exec python bench/bridge_bench.py --json bench/results/bridge_bench.json

Latency: a SET_COMMAND with a new duty for segment 0 is written to the pty; the time until the harness
reports the write of its PWM register (OCR2B, pin D3), on the host clock, over 200 commands 20 ms apart.
Rate: commands paced at R Hz for 2 s; ACKs received per command sent (1.0: none lost) and the device's
error counters.
"""

import argparse
import sys
import tempfile
import time

import numpy as np
import serial

from softfd_arduino_bridge import protocol as P
from softfd_arduino_bridge.firmware_sim import FirmwareSim, build
from softfd_sim.sim_bench import write_results


def open_session(port, decoder):
    """HELLO until the HELLO_ACK that names it (protocol v2: commands are acted on only in a session)."""
    for seq in range(1, 6):
        port.write(P.Frame(P.HELLO, seq).encode())
        deadline = time.monotonic() + 0.5
        while time.monotonic() < deadline:
            if any(f.type == P.HELLO_ACK and P.parse(f).seq == seq for f in decoder.feed(port.read(4096))):
                return
    raise RuntimeError('the firmware did not answer HELLO')


def latency(sim, port, n=200):
    decoder, out = P.FrameDecoder(), []
    open_session(port, decoder)
    for k in range(n):
        duty = 0.2 + 0.6 * ((k % 7) / 7)
        expected = int((int(round(duty * 1000)) * 255 + 500) / 1000)
        seen = len(sim.events)
        sent = time.monotonic()
        port.write(P.set_command(k + 8, [duty, 0.0, 0.0]).encode())
        deadline = sent + 1.0
        hit = None
        while hit is None and time.monotonic() < deadline:
            for t, kind, name, value, _ in sim.events[seen:]:
                if name == 'OCR2B' and value == expected:
                    hit = t
                    break
            time.sleep(0.0005)
        if hit is not None:
            out.append(hit - sent)
        decoder.feed(port.read(4096))
        time.sleep(0.02)
    return np.array(out)


def rate(port, hz, seconds=2.0):
    decoder = P.FrameDecoder()
    open_session(port, decoder)
    sent, acks, telemetry = 0, 0, None
    start = next_send = time.monotonic()
    while time.monotonic() - start < seconds:
        now = time.monotonic()
        if now >= next_send:
            port.write(P.set_command(sent & 0xFF, [0.3, -0.3, 0.1]).encode())
            sent += 1
            next_send += 1.0 / hz
        for f in decoder.feed(port.read(4096)):
            if f.type == P.ACK:
                acks += 1
            elif f.type == P.TELEMETRY:
                telemetry = P.parse(f)
    end = time.monotonic() + 0.3
    while time.monotonic() < end:
        for f in decoder.feed(port.read(4096)):
            acks += f.type == P.ACK
            if f.type == P.TELEMETRY:
                telemetry = P.parse(f)
    return {'rate_hz': hz, 'sent': sent, 'acked_fraction': acks / sent,
            'device_errors': telemetry.crc_errors + telemetry.framing_errors + telemetry.refused if telemetry else None,
            'watchdog_trips': telemetry.watchdog_trips if telemetry else None}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('--json', required=True)
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        build(tmp)
        sim = FirmwareSim(tmp)
        try:
            port = serial.Serial(sim.port, 115200, timeout=0)
            lat = latency(sim, port)
            rates = [rate(port, hz) for hz in (50, 100, 200, 400, 800)]
        finally:
            sim.close()
    results = [{'case': 'command_to_pin_latency', 'commands': int(len(lat)), 'median_ms': 1e3 * float(np.median(lat)),
                'p99_ms': 1e3 * float(np.percentile(lat, 99)), 'max_ms': 1e3 * float(lat.max())}]
    results += [{'case': 'sustained_rate', **r} for r in rates]
    print(f'command -> pin: median {results[0]["median_ms"]:.2f} ms, p99 {results[0]["p99_ms"]:.2f} ms '
          f'({len(lat)} commands)')
    for r in rates:
        print(f'{r["rate_hz"]:4d} Hz: {r["sent"]} sent, {100 * r["acked_fraction"]:.1f} % acknowledged, '
              f'device errors {r["device_errors"]}')
    write_results(args.json, 'bridge_bench', results)
    return 0


if __name__ == '__main__':
    sys.exit(main())
