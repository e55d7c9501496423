"""The serial port: the only place that opens one.

``NeckPort`` is the SDK's ``PortHandler`` over ``serial.serial_for_url`` (device paths,
``spy://``, ``socket://``, ``fake://NAME``, ...) with blocking reads whose deadline is what
the reply needs (wire time, Return Delay, USB latency) instead of the SDK's spinning, a
real lock around each transaction released in ``finally``, and every failure a
``PortError``. It reports the clock its line runs on (``docs/design.md``, Driver: the port).
"""

from __future__ import annotations

import errno
import math
import os
import threading
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import serial
from dynamixel_sdk import PortHandler

from .clock import Clock, RealClock
from .errors import NeckError, PortError

try:
    from termios import error as _TermiosError
except ImportError:  # not a POSIX system: pyserial raises SerialException only
    class _TermiosError(Exception):  # type: ignore[no-redef]
        pass

if "neck_driver.fake" not in serial.protocol_handler_packages:
    serial.protocol_handler_packages.append("neck_driver.fake")

BITS_PER_BYTE = 10  # 8N1: start + 8 data + stop (e-manual, "Communication")
DEFAULT_LATENCY_MS = 1.0
DEFAULT_MARGIN_MS = 3.0
# Until the servo's Return Delay Time is known, assume the factory 250 x 2 us.
DEFAULT_RETURN_DELAY_US = 500.0
SYSFS_USB_SERIAL = Path("/sys/bus/usb-serial/devices")


def device_path(url: str) -> str | None:
    """The local device behind ``url`` (plain path or ``spy://``), or None for others."""
    if url.startswith("spy://"):
        url = url[len("spy://"):].split("?", 1)[0]
    if "://" in url:
        return None
    return url


def usb_latency_ms(url: str, sysfs: Path = SYSFS_USB_SERIAL) -> float | None:
    """The FTDI latency timer of a ttyUSB device (ms), None if it has none or is unknown.

    FTDI adapters such as the U2D2 hold short replies until this timer expires (16 ms by
    default; 1 ms after ``echo 1 > .../latency_timer`` or a udev rule).
    """
    path = device_path(url)
    if path is None:
        return None
    name = os.path.basename(os.path.realpath(path))
    if not name.startswith("ttyUSB"):
        return None
    try:
        return float((sysfs / name / "latency_timer").read_text().strip())
    except (OSError, ValueError):
        return None


SERIAL_BY_ID = Path("/dev/serial/by-id")


@dataclass(frozen=True)
class SerialAdapter:
    """A serial port the system lists: its device, its stable /dev/serial/by-id names, and
    the USB identity udev matches on (None when it is not a USB adapter)."""

    device: str
    by_id: tuple[str, ...] = ()
    description: str = ""
    vid: int | None = None
    pid: int | None = None
    serial_number: str | None = None


def list_adapters(by_id_dir: Path = SERIAL_BY_ID) -> list[SerialAdapter]:
    """The serial ports present now (pyserial's ``comports``), each with its by-id links."""
    from serial.tools import list_ports

    links: dict[str, list[str]] = {}
    if by_id_dir.is_dir():
        for link in sorted(by_id_dir.iterdir()):
            links.setdefault(os.path.realpath(link), []).append(str(link))
    out = []
    for info in sorted(list_ports.comports(), key=lambda i: i.device):
        out.append(SerialAdapter(info.device, tuple(links.get(os.path.realpath(info.device), ())),
                                 info.description or "", info.vid, info.pid,
                                 info.serial_number))
    return out


def _explain_open_error(url: str, exc: BaseException) -> PortError:
    code = getattr(exc, "errno", None)
    text = str(exc)
    low = text.lower()
    if code in (errno.EACCES, errno.EPERM) or "permission" in low:
        reason = "permission denied"
        fix = ("add your user to the dialout group (sudo usermod -aG dialout $USER) and log in "
               "again, or fix the device's udev permissions")
    elif code in (errno.EBUSY,) or "busy" in low or "exclusively lock" in low:
        reason = "the port is busy"
        fix = (f"another program holds it: close it (find it with `fuser {device_path(url) or url}`"
               " or `lsof`), e.g. a running `neck monitor` or the Dynamixel Wizard")
    elif code in (errno.ENOENT, errno.ENODEV, errno.ENXIO) or "no such" in low \
            or "could not open port" in low or "not found" in low:
        reason = "no such device"
        fix = ("check the cable and power of the USB adapter and the device path "
               "(ls /dev/ttyUSB* /dev/ttyACM* /dev/serial/by-id/), or the URL")
    elif isinstance(exc, ValueError):
        reason = "invalid port URL"
        fix = ("use a device path or a pyserial URL such as fake://demo, spy:///dev/ttyUSB0, "
               "socket://host:port, loop://")
    else:
        reason = "cannot open the port"
        fix = "check the device path or URL, the cable, and that no other program holds it"
    return PortError(f"cannot open {url}: {reason} ({text}); fix: {fix}", port=url,
                     reason=reason)


class NeckPort(PortHandler):
    """SDK ``PortHandler`` over ``serial_for_url`` with blocking, budgeted reads."""

    is_open: bool       # the SDK's attributes, which it does not annotate
    port_name: str

    def __init__(self, url: str, *, baudrate: int = 1_000_000, latency_ms: float | None = None,
                 return_delay_us: float = DEFAULT_RETURN_DELAY_US,
                 margin_ms: float = DEFAULT_MARGIN_MS):
        super().__init__(url)
        self.baudrate = baudrate
        self.lock = threading.RLock()
        sysfs = usb_latency_ms(url)
        # sysfs wins over configuration: it is what the adapter really does.
        self.latency_ms = sysfs if sysfs is not None else (
            DEFAULT_LATENCY_MS if latency_ms is None else float(latency_ms))
        self.latency_source = "sysfs" if sysfs is not None else "config"
        self.return_delay_us = float(return_delay_us)
        self.margin_ms = float(margin_ms)
        self.replies = 1          # status packets expected for the next transaction
        self._tx_bytes = 0
        self._backlog_s = 0.0     # wire time of earlier packets still leaving at the last write
        self._line_free_at = 0.0  # monotonic time at which our last byte has left the UART
        self._deadline = 0.0
        self._expired = False
        self._late = 0             # bytes that had arrived when the deadline passed
        self._read_timeout = 0.0    # the timeout the serial object has now
        self.last_timeout_s = 0.0  # the budget of the latest transaction, for diagnostics
        self._real_clock = RealClock()

    # -- opening ---------------------------------------------------------------------------

    def setupPort(self, cflag_baud):  # noqa: N802 (SDK name)
        if self.is_open:
            self.closePort()
        kwargs = {"exclusive": True} if device_path(self.port_name) == self.port_name else {}
        try:
            ser = serial.serial_for_url(self.port_name, do_not_open=True, **kwargs)
            ser.baudrate = self.baudrate
            ser.bytesize = serial.EIGHTBITS
            ser.timeout = 0
            ser.open()
        except (serial.SerialException, OSError, ValueError) as e:
            raise _explain_open_error(self.port_name, e) from e
        self.ser = ser
        self._read_timeout = 0.0
        self.is_open = True
        ser.reset_input_buffer()
        self.tx_time_per_byte = 1000.0 * BITS_PER_BYTE / self.baudrate  # ms, as the SDK
        return True

    def openPort(self):  # noqa: N802
        if not self.setBaudRate(self.baudrate):
            raise PortError(f"cannot open {self.port_name}: {self.baudrate} bps is not a baud "
                            f"rate the SDK supports", port=self.port_name,
                            reason="unsupported baud rate")
        return True

    def closePort(self):  # noqa: N802
        with self.lock:
            if self.ser is not None:
                try:
                    self.ser.close()
                finally:
                    self.is_open = False

    def setBaudRate(self, baudrate):  # noqa: N802
        with self.lock:
            if self.is_open and self.getCFlagBaud(baudrate) > 0:
                # Reconfigure in place: no reopen, so an exclusive lock is never dropped.
                self.baudrate = baudrate
                self.ser.baudrate = baudrate
                self.tx_time_per_byte = 1000.0 * BITS_PER_BYTE / baudrate
                return True
            return super().setBaudRate(baudrate)

    # -- transactions ----------------------------------------------------------------------

    @contextmanager
    def transaction(self, replies: int = 1):
        """Hold the port for one instruction and its ``replies`` status packets."""
        with self.lock:
            self.is_using = False
            self.replies = replies
            try:
                yield self
            except (serial.SerialException, OSError, _TermiosError) as exc:
                if isinstance(exc, NeckError):
                    raise
                raise PortError(f"{self.port_name} failed while in use ({exc}): is the adapter "
                                f"still plugged in?", port=self.port_name,
                                reason="disconnected") from exc
            finally:
                self.is_using = False
                self.replies = 1
                self._expired = False

    def clearPort(self):  # noqa: N802
        self.ser.reset_input_buffer()

    def writePort(self, packet):  # noqa: N802
        data = bytes(packet)
        # write() returns once the bytes are queued, not sent. A packet without a status (a
        # Sync Write) may still be on the wire when the next one is written, and that one's
        # reply can only come after it: its deadline must include the backlog.
        now = self._time()
        self._backlog_s = max(0.0, self._line_free_at - now)
        self._line_free_at = now + self._backlog_s + len(data) * BITS_PER_BYTE / self.baudrate
        self._tx_bytes = len(data)
        return self.ser.write(data)

    def timeout_for(self, rx_bytes: int, replies: int = 1, tx_bytes: int = 0) -> float:
        """Seconds a transaction may take: wire time, return delays, USB latency, margin."""
        wire = (tx_bytes + rx_bytes) * BITS_PER_BYTE / self.baudrate
        return (wire + replies * self.return_delay_us * 1e-6
                + (self.latency_ms + self.margin_ms) * 1e-3)

    def setPacketTimeout(self, packet_length):  # noqa: N802
        # Whole milliseconds: a cycle of different transactions then shares a few budgets,
        # so the tty is rarely reconfigured (see _arm).
        budget = self.timeout_for(packet_length, self.replies, self._tx_bytes) + self._backlog_s
        self._arm(math.ceil(budget * 1000.0) / 1000.0)

    def setPacketTimeoutMillis(self, msec):  # noqa: N802
        self._arm(msec / 1000.0 + self._backlog_s)

    def set_timeout(self, seconds: float) -> None:
        """Arm the packet deadline directly (used by reads the SDK does not do for us);
        the wire time of earlier packets still being sent is added."""
        self._arm(seconds + self._backlog_s)

    def _arm(self, seconds: float) -> None:
        self.last_timeout_s = seconds
        self.packet_start_time = self._time()
        self._deadline = self.packet_start_time + seconds
        self._expired = False
        # Changing a real port's timeout reconfigures the tty (termios), so only do it when
        # the budget changes; a cycle of identical transactions sets it once.
        if self._read_timeout != seconds:
            self.ser.timeout = seconds
            self._read_timeout = seconds

    def readPort(self, length):  # noqa: N802
        if length <= 0:
            return b""
        if self._expired or self._time() >= self._deadline:
            self._expire()
            n = min(self._late, length, self.ser.in_waiting)
            data = self.ser.read(n) if n > 0 else b""
            self._late -= len(data)
            return data
        # Clamped: the deadline may pass between the check above and this line (a busy
        # machine), and pyserial refuses a negative timeout.
        remaining = max(0.0, self._deadline - self._time())
        if remaining < 0.5 * self._read_timeout:
            # Late in a long budget (a scan): do not let one read overrun the deadline.
            self.ser.timeout = remaining
            self._read_timeout = remaining
        data = self.ser.read(length)
        if data:
            # A reply has begun, so our own bytes have left the line (half duplex): no
            # backlog any more. (Without this, a loop faster than the wire - any loop on an
            # emulated bus - piles up a backlog that no line has, and budgets grow without
            # bound.)
            self._line_free_at = min(self._line_free_at, self._time())
        if len(data) < length:
            # The read blocked until its timeout (or the emulator has nothing more to give
            # on a simulated clock): nothing more will come for this packet.
            self._expire()
        return data

    def _expire(self) -> None:
        if not self._expired:
            self._expired = True
            # What had arrived by the deadline still belongs to this transaction, what comes
            # later does not: the SDK's parser reads on as long as bytes come and looks at
            # the clock only when they stop, so an endless stream (noise, a flood of other
            # servos' replies) would hold it forever.
            self._late = self.ser.in_waiting

    def isPacketTimeout(self):  # noqa: N802
        if self._expired or self._time() >= self._deadline:
            self._expire()
            return True
        return False

    def getCurrentTime(self):  # noqa: N802
        return self._time() * 1000.0

    def getTimeSinceStart(self):  # noqa: N802
        return (self._time() - self.packet_start_time) * 1000.0

    # -- helpers for the bus -----------------------------------------------------------------

    @property
    def clock(self) -> Clock:
        """The clock the line runs on: an emulated line's own (a ``fake://`` bus on a
        simulated clock), else the real clock."""
        clock = getattr(self.ser, "clock", None)
        return clock if clock is not None else self._real_clock

    def _time(self) -> float:
        # Deadlines run on the line's own clock: on a simulated line, time passes only when
        # the emulator says so, so a busy host can never make a reply late.
        return self.clock.now()

    def discard_input(self) -> None:
        self.clearPort()

    def send(self, packet: bytes) -> int:
        return self.writePort(packet)

    def receive(self, length: int) -> bytes:
        return self.readPort(length)

    def timed_out(self) -> bool:
        return self.isPacketTimeout()

    def read_until_deadline(self, length: int) -> bytes:
        """Read up to ``length`` bytes, returning early only when all have arrived."""
        out = bytearray()
        while len(out) < length:
            chunk = self.readPort(length - len(out))
            if chunk:
                out += chunk
            if self._expired:
                break
        return bytes(out)

    def read_available(self) -> bytes:
        waiting = self.ser.in_waiting
        return self.ser.read(waiting) if waiting else b""

    def __repr__(self) -> str:
        return (f"NeckPort({self.port_name!r}, baudrate={self.baudrate}, "
                f"latency_ms={self.latency_ms}, open={self.is_open})")


def open_port(url: str, *, baudrate: int = 1_000_000, latency_ms: float | None = None,
              margin_ms: float = DEFAULT_MARGIN_MS) -> NeckPort:
    """Open ``url`` (``PortError`` with the reason and the fix if it cannot be)."""
    port = NeckPort(url, baudrate=baudrate, latency_ms=latency_ms, margin_ms=margin_ms)
    port.openPort()
    return port


class SpinningUrlPort(PortHandler):
    """The SDK's own PortHandler, unchanged but for opening pyserial URLs.

    The baseline our benchmarks and tests compare ``NeckPort`` with: reads with
    ``timeout=0`` (the SDK's packet handler then spins until its padded timeout) and no lock.
    Not for use on a head.
    """

    is_open: bool

    def setupPort(self, cflag_baud):  # noqa: N802 - the SDK's name
        if self.is_open:
            self.closePort()
        self.ser = serial.serial_for_url(self.port_name, baudrate=self.baudrate, timeout=0)
        self.is_open = True
        self.ser.reset_input_buffer()
        self.tx_time_per_byte = (1000.0 / self.baudrate) * 10.0
        return True
