"""The host side of the serial link to the pump/valve Arduino (protocol v1, `protocol`), without ROS.

`Link` owns the serial port in its own thread, so no caller ever blocks on serial I/O:

- connect: open the port (any pyserial URL); on failure retry with exponential backoff
  (``backoff_initial`` doubling up to ``backoff_max``);
- handshake: HELLO until a HELLO_ACK of protocol version 1 (another version: refused, link
  down, reported), then CONFIG (device watchdog timeout, duty limit, maximum inflation time);
- run: every ``1 / command_rate`` s a SET_COMMAND with the latest command, or zeros once the
  command is older than ``command_timeout`` (the pumps stop when commands stop; the device's
  own watchdog covers a dead host); ACKs give the round-trip time; TELEMETRY the applied state;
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
    handshake_timeout: float = 0.5       # s to wait for HELLO_ACK per attempt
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
        self._update(state='handshaking', link_up=False)
        self._decoder = P.FrameDecoder()
        deadline = time.monotonic() + 5 * self.config.handshake_timeout
        while not self._stop.is_set() and time.monotonic() < deadline:
            port.write(P.Frame(P.HELLO, self._next_seq()).encode())
            until = time.monotonic() + self.config.handshake_timeout
            while time.monotonic() < until:
                for frame in self._read(port):
                    if frame.type != P.HELLO_ACK:
                        continue
                    hello = P.parse(frame)
                    if hello.protocol != P.PROTOCOL_VERSION:
                        self._update(state='refused', message=f'device speaks protocol {hello.protocol}, '
                                     f'this host {P.PROTOCOL_VERSION}: refused')
                        self._stop.wait(self.config.backoff_max)
                        return False
                    c = self.config
                    port.write(P.config(self._next_seq(), int(round(c.device_timeout * 1000)), c.max_duty,
                                        int(round(c.max_inflate_time * 1000))).encode())
                    self._update(firmware=f'{hello.firmware_major}.{hello.firmware_minor}', state='up', link_up=True,
                                 message='connected', telemetry_time=time.monotonic())
                    return True
        self._update(message=f'no answer to HELLO on {self.config.port}')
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
            for frame in self._read(port):
                self._handle(frame)
            if time.monotonic() - self.status().telemetry_time > self.config.telemetry_timeout:
                self._update(message=f'no telemetry for {self.config.telemetry_timeout:g} s: device lost')
                return

    def _handle(self, frame) -> None:
        try:
            msg = P.parse(frame)
        except ValueError:
            return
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
