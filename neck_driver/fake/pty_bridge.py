"""Serve an emulated bus on a pseudo-terminal, in real time, for other processes.

Owns: the pty pair (raw mode, starting at the servos' baud rate), one serving thread that
moves bytes between the pty master and a ``FakeBus`` and writes each reply when its ready
time comes, and the mapping of the client's termios speed onto the host baud rate.

It does not own the bus or the command line (``neck emulate`` in ``neck_cli.emulate``).

Baud rate: a pty carries bytes at any speed, but a client that sets the wrong speed must
see silence, as on a real line. The bridge keeps its own descriptor of the slave side open
(so a client may close and reopen the path without the master seeing EIO) and reads the
slave's termios output speed before handing each chunk to the bus; a speed termios cannot
name (custom rates set through BOTHER) is taken to match the servos. The slave starts at the
servos' rate, so a client that never sets a speed talks to them.
"""

from __future__ import annotations

import errno
import os
import select
import termios
import threading
import tty

from neck_driver.fake.bus import FakeBus

_SPEEDS = {getattr(termios, f"B{rate}"): rate
           for rate in (9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000, 576000,
                        921600, 1000000, 1152000, 1500000, 2000000, 2500000, 3000000, 3500000,
                        4000000) if hasattr(termios, f"B{rate}")}
_CODES = {rate: code for code, rate in _SPEEDS.items()}


class PtyBridge:
    """``start()`` opens the pty and serves; ``path`` is the device clients open."""

    def __init__(self, bus: FakeBus, *, honour_termios: bool = True):
        self.bus = bus
        self.honour_termios = honour_termios
        self.path: str | None = None
        self._master = self._slave = -1
        self._wake_r = self._wake_w = -1
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self.error: BaseException | None = None

    def __enter__(self) -> PtyBridge:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()

    def start(self) -> PtyBridge:
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)
        baud = self.bus.servos[0].baud if self.bus.servos else 1_000_000
        if baud in _CODES:
            attrs = termios.tcgetattr(self._slave)
            attrs[4] = attrs[5] = _CODES[baud]
            termios.tcsetattr(self._slave, termios.TCSANOW, attrs)
        os.set_blocking(self._master, False)
        self.path = os.ttyname(self._slave)
        self._wake_r, self._wake_w = os.pipe()
        self._thread = threading.Thread(target=self._serve, name=f"pty-bridge {self.path}",
                                        daemon=True)
        self._thread.start()
        return self

    def close(self) -> None:
        if self._thread is None:
            return
        self._stop.set()
        os.write(self._wake_w, b"x")
        self._thread.join(timeout=5)
        self._thread = None
        for fd in (self._master, self._slave, self._wake_r, self._wake_w):
            try:
                os.close(fd)
            except OSError:
                pass
        self._master = self._slave = self._wake_r = self._wake_w = -1

    def host_baud(self) -> int | None:
        """The speed the client set on the slave side, if termios can name it."""
        if not self.honour_termios:
            return None
        try:
            return _SPEEDS.get(termios.tcgetattr(self._slave)[5])
        except termios.error:
            return None

    def _serve(self) -> None:
        bus, master, clock = self.bus, self._master, self.bus.clock
        try:
            while not self._stop.is_set():
                nxt = bus.next_ready_at()
                timeout = None if nxt is None else max(0.0, nxt - clock.now())
                readable, _, _ = select.select([master, self._wake_r], [], [], timeout)
                if master in readable:
                    try:
                        data = os.read(master, 4096)
                    except OSError as exc:
                        if exc.errno not in (errno.EAGAIN, errno.EIO):
                            raise
                        data = b""
                    if data:
                        bus.handle(data, baud=self.host_baud())
                out = bus.take_ready()
                if out:
                    self._write(out)
        except BaseException as exc:  # surfaced by the caller; the thread must not die quietly
            self.error = exc

    def _write(self, data: bytes) -> None:
        view = memoryview(data)
        while view:
            try:
                n = os.write(self._master, view)
            except BlockingIOError:
                return  # nobody reads the slave: the bytes are lost, as on a real line
            view = view[n:]
