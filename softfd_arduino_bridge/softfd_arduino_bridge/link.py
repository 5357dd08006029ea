"""The host side of the serial link to the pump/valve Arduino (protocol v2, `protocol`), without ROS.

`Link` owns the serial port in its own thread, so no caller ever blocks on serial I/O:

- connect: open the port (any pyserial URL); on failure retry with exponential backoff
  (``backoff_initial`` doubling up to ``backoff_max``);
- handshake (docs/serial_protocol.md, section 5): HELLO until the HELLO_ACK that names it (a refusal
  for another version: link down, reported with the device's version), then CONFIG (device watchdog
  timeout, duty limit, maximum inflation time) until its ACK OK: the session is open;
- run: every ``1 / command_rate`` s a SET_COMMAND with the latest command, or zeros once the
  command is older than ``command_timeout`` (the pumps stop when commands stop; the device's
  own watchdog covers a dead host); ACKs give the round-trip time; TELEMETRY the applied state;
  an ACK NO_SESSION (the device's watchdog ended the session: this host was starved for longer than
  its timeout) starts a new handshake on the open port;
- the device is lost when the port fails or nothing valid arrives for ``telemetry_timeout``:
  close, link down, reconnect (a USB unplug and re-plug is survived), re-handshake;
- `close`: a final zero command, then the port is closed.

`status()` returns a consistent snapshot for the node's topics and diagnostics.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, replace

import numpy as np

from softfd_arduino_bridge import protocol as P


HANDSHAKE_ATTEMPTS = 4       # HELLOs per handshake, waiting handshake_timeout x 1, 2, 4, 8 for the answer


@dataclass(frozen=True)
class LinkConfig:
    port: str = '/dev/ttyACM0'
    baud: int = 115200
    command_rate: float = 50.0           # Hz of SET_COMMAND frames
    command_timeout: float = 0.25        # s: an older command is replaced by zeros
    device_timeout: float = 0.25         # s: the firmware watchdog (CONFIG)
    max_duty: float = 1.0                # |u| limit applied by the firmware (CONFIG)
    max_inflate_time: float = 5.0        # s of continuous inflation per segment (CONFIG)
    telemetry_timeout: float = 0.5       # s without a valid frame: device lost
    handshake_timeout: float = 0.5       # s to wait for the first HELLO_ACK (doubling per attempt) and the CONFIG ACK
    backoff_initial: float = 0.2
    backoff_max: float = 5.0

    def validate(self) -> None:
        checks = {'baud': self.baud > 0, 'command_rate': 1 <= self.command_rate <= 500,
                  'command_timeout': self.command_timeout > 0, 'device_timeout': 0.02 <= self.device_timeout <= 5,
                  'max_duty': 0 <= self.max_duty <= 1, 'max_inflate_time': 0.1 <= self.max_inflate_time <= 60,
                  'telemetry_timeout': self.telemetry_timeout > 0, 'handshake_timeout': self.handshake_timeout > 0,
                  'backoff_initial': 0 < self.backoff_initial <= self.backoff_max}
        wrong = [name for name, ok in checks.items() if not ok]
        if wrong or not self.port:
            raise ValueError(f'parameter {(wrong or ["port"])[0]}: invalid value in {self}')


@dataclass
class LinkStatus:
    state: str = 'connecting'            # connecting | handshaking | up | refused
    link_up: bool = False
    message: str = ''
    firmware: str = ''
    telemetry: P.Telemetry | None = None
    telemetry_time: float = 0.0          # monotonic time of the last telemetry
    rtt: float = float('nan')            # s, last SET_COMMAND -> ACK round trip
    connects: int = 0
    disconnects: int = 0
    sessions: int = 0                    # handshakes completed (a new one after each device watchdog trip)
    nacks: int = 0
    host_crc_errors: int = 0
    host_framing_errors: int = 0
    last_command: tuple = (0.0, 0.0, 0.0)


class Link:
    def __init__(self, config: LinkConfig, opener=None):
        config.validate()
        self.config = config
        self._open = opener or self._serial_open
        self._lock = threading.Lock()
        self._status = LinkStatus()
        self._command = np.zeros(3)
        self._command_time = -np.inf
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name='softfd-serial', daemon=True)
        self._seq = 0
        self._sent = {}

    @staticmethod
    def _serial_open(config: LinkConfig):
        import serial
        return serial.serial_for_url(config.port, baudrate=config.baud, timeout=0.005, write_timeout=0.1)

    # --- the caller's side ----------------------------------------------------------------------
    def start(self) -> None:
        self._thread.start()

    def set_command(self, u) -> None:
        """The latest command u (3,) in [-1, 1]; ValueError if not 3 finite numbers (nothing changes)."""
        duties = P.duties(u)                      # validates
        with self._lock:
            self._command = np.array(duties) / P.DUTY_SCALE
            self._command_time = time.monotonic()

    def status(self) -> LinkStatus:
        with self._lock:
            return replace(self._status)

    def close(self, timeout: float = 2.0) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout)

    # --- the serial thread ----------------------------------------------------------------------
    def _update(self, **kw) -> None:
        with self._lock:
            for k, v in kw.items():
                setattr(self._status, k, v)

    def _count(self, name: str, **kw) -> None:
        """Add one to the status counter ``name``, with the other updates ``kw`` (at once)."""
        with self._lock:
            setattr(self._status, name, getattr(self._status, name) + 1)
            for k, v in kw.items():
                setattr(self._status, k, v)

    def _next_seq(self) -> int:
        self._seq = (self._seq + 1) & 0xFF
        return self._seq

    def _run(self) -> None:
        backoff = self.config.backoff_initial
        while not self._stop.is_set():
            try:
                port = self._open(self.config)
            except Exception as exc:               # pyserial raises SerialException / OSError
                self._update(state='connecting', link_up=False, message=f'cannot open {self.config.port}: {exc}')
                self._stop.wait(backoff)
                backoff = min(2 * backoff, self.config.backoff_max)
                continue
            try:
                self._count('connects')
                self._decoder = P.FrameDecoder()
                if self._handshake(port):
                    backoff = self.config.backoff_initial
                    self._serve(port)
            except Exception as exc:               # the device vanished mid-operation
                self._update(message=f'link lost: {exc}')
            finally:
                self._shutdown(port)
            if not self._stop.is_set():
                self._count('disconnects', link_up=False, state='connecting')
                self._stop.wait(backoff)
                backoff = min(2 * backoff, self.config.backoff_max)

    def _handshake(self, port) -> bool:
        """HELLO, CONFIG, each until its answer (docs/serial_protocol.md, section 5); True once the session
        is open, False if the device refused or never answered."""
        self._update(state='handshaking', link_up=False)
        c = self.config
        for attempt in range(HANDSHAKE_ATTEMPTS):
            if self._stop.is_set():
                return False
            # each unanswered HELLO waits twice as long as the one before: a slow device that answers
            # every HELLO late still answers the last one before the next goes out
            hello = self._request(port, P.Frame(P.HELLO, self._next_seq()), c.handshake_timeout * 2 ** attempt)
            if hello is None:
                continue
            if isinstance(hello, P.Ack) or hello.protocol != P.PROTOCOL_VERSION:
                return self._refused(f'device speaks protocol {hello.protocol}, this host {P.PROTOCOL_VERSION}')
            reply = self._request(port, P.config(self._next_seq(), int(round(c.device_timeout * 1000)), c.max_duty,
                                                 int(round(c.max_inflate_time * 1000))), c.handshake_timeout)
            if reply is None:
                continue
            if reply.status != P.ACK_OK:
                return self._refused(f'device refused CONFIG ({P.ACK_NAMES.get(reply.status, reply.status)})')
            self._count('sessions', firmware=f'{hello.firmware_major}.{hello.firmware_minor}', state='up',
                        link_up=True, message='connected', telemetry_time=time.monotonic())
            return True
        foreign = self._decoder.counters.foreign_version
        self._update(message=f'no answer to HELLO on {c.port}'
                     + (f' (the device sends protocol {foreign} frames, this host {P.PROTOCOL_VERSION})'
                        if foreign is not None else ''))
        return False

    def _request(self, port, frame, timeout: float):
        """Send ``frame``; its answer (HelloAck or Ack, matched by the seq it names), or None after ``timeout`` s."""
        port.write(frame.encode())
        until = time.monotonic() + timeout
        while time.monotonic() < until and not self._stop.is_set():
            for reply in self._read(port):
                try:
                    msg = P.parse(reply)
                except ValueError:
                    continue
                if isinstance(msg, (P.HelloAck, P.Ack)) and msg.seq == frame.seq:
                    return msg
        return None

    def _refused(self, why: str) -> bool:
        self._update(state='refused', link_up=False, message=f'{why}: refused')
        self._stop.wait(self.config.backoff_max)
        return False

    def _read(self, port) -> list:
        frames = self._decoder.feed(port.read(512))
        self._update(host_crc_errors=self._decoder.counters.crc_errors,
                     host_framing_errors=self._decoder.counters.framing_errors)
        return frames

    def _serve(self, port) -> None:
        period = 1.0 / self.config.command_rate
        next_send = time.monotonic()
        while not self._stop.is_set():
            now = time.monotonic()
            if now >= next_send:
                with self._lock:
                    fresh = now - self._command_time <= self.config.command_timeout
                    u = self._command.copy() if fresh else np.zeros(3)
                seq = self._next_seq()
                port.write(P.set_command(seq, u).encode())
                self._sent[seq] = now
                self._update(last_command=tuple(u))
                next_send = max(next_send + period, now)
            if any([self._handle(frame) for frame in self._read(port)]):
                self._update(message='the device watchdog ended the session: new handshake')
                if not self._handshake(port):
                    return
                next_send = time.monotonic()
            if time.monotonic() - self.status().telemetry_time > self.config.telemetry_timeout:
                self._update(message=f'no telemetry for {self.config.telemetry_timeout:g} s: device lost')
                return

    def _handle(self, frame) -> bool:
        """Take in one device frame; True if it says the device has no session (a new handshake is due)."""
        try:
            msg = P.parse(frame)
        except ValueError:
            return False
        now = time.monotonic()
        if isinstance(msg, P.Telemetry):
            self._update(telemetry=msg, telemetry_time=now)
        elif isinstance(msg, P.Ack):
            sent = self._sent.pop(msg.seq, None)
            updates = {'telemetry_time': now}
            if sent is not None:
                updates['rtt'] = now - sent
            if msg.status != P.ACK_OK:
                self._count('nacks', **updates)
            else:
                self._update(**updates)
            if len(self._sent) > 64:
                self._sent = dict(list(self._sent.items())[-16:])
            return msg.status == P.ACK_NO_SESSION
        return False

    def _shutdown(self, port) -> None:
        try:
            if self._stop.is_set():
                port.write(P.set_command(self._next_seq(), [0.0, 0.0, 0.0]).encode())   # pumps off
                port.flush()
        except Exception:
            pass
        try:
            port.close()
        except Exception:
            pass
