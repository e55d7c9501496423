"""The pyserial face of the emulator: ``serial.serial_for_url("fake://NAME")``.

Owns: a ``SerialBase`` subclass named ``Serial`` (pyserial's URL handler convention: the
module ``<package>.protocol_<scheme>`` in a package listed in
``serial.protocol_handler_packages``; ``import neck_driver.fake`` lists it, and
``neck_driver.port`` does the same before it opens a URL). Writes go to the bus at this
port's ``baudrate``; reads follow pyserial's ``timeout`` semantics on the bus clock
(``FakeBus.receive``): ``timeout=0`` returns at once what is ready, ``None`` or a number
waits for ``size`` bytes or the timeout; under a ``SimClock`` waiting advances the simulated
clock and never sleeps.

URL options (``fake://NAME?servos=...&baud=...``) are documented in ``registry``.
It does not own buses or their names (``registry``) nor servo behaviour.

``open_ports()`` lists the ``fake://`` ports that are open now (the test suite checks that
no test leaves one open).
"""

from __future__ import annotations

from urllib.parse import urlsplit

from serial.serialutil import PortNotOpenError, SerialBase, SerialException

from neck_driver.fake.bus import FakeBus
from neck_driver.fake.registry import bus_for_url

_open: set = set()   # strong references: a port left open stays visible until closed


def open_ports() -> list:
    """The ``fake://`` ports open right now (for leak checks)."""
    return list(_open)


class Serial(SerialBase):
    """A serial port whose other end is an emulated Dynamixel bus."""

    bus: FakeBus      # set by open()
    is_open: bool     # SerialBase's flag (untyped there)

    def open(self) -> None:
        if self.is_open:
            raise SerialException("Port is already open.")
        if self._port is None:
            raise SerialException("Port must be configured before it can be used.")
        self.bus = self.from_url(self._port)
        self.is_open = True
        _open.add(self)

    def from_url(self, url: str) -> FakeBus:
        parts = urlsplit(url)
        if parts.scheme.lower() != "fake":
            raise SerialException(f"expected a fake://NAME URL, got {url!r}")
        name = parts.netloc or parts.path.lstrip("/")
        if not name:
            raise SerialException(f"{url!r} names no bus; try fake://demo")
        try:
            return bus_for_url(name, parts.query)
        except (ValueError, KeyError) as exc:
            raise SerialException(f"{url}: {exc}") from exc

    @property
    def clock(self):
        """The emulated bus's clock, which a driver on this port waits on."""
        return None if self.bus is None else self.bus.clock

    def close(self) -> None:
        self.is_open = False  # the bus lives on: reopening the same name shares it
        _open.discard(self)

    def _reconfigure_port(self, *args, **kwargs) -> None:
        pass  # the baud rate is read on every write; nothing else matters to the bus

    @property
    def in_waiting(self) -> int:
        if not self.is_open:
            raise PortNotOpenError()
        return self.bus.in_waiting()

    def read(self, size: int = 1) -> bytes:
        if not self.is_open:
            raise PortNotOpenError()
        if size <= 0:
            return b""
        return self.bus.receive(size, self._timeout)

    def write(self, data) -> int:
        if not self.is_open:
            raise PortNotOpenError()
        data = bytes(data)
        self.bus.handle(data, baud=self._baudrate)
        return len(data)

    def flush(self) -> None:
        pass

    def reset_input_buffer(self) -> None:
        if not self.is_open:
            raise PortNotOpenError()
        self.bus.discard_input()

    def reset_output_buffer(self) -> None:
        pass

    @property
    def out_waiting(self) -> int:
        return 0

    # Modem lines mean nothing on the emulated bus; accept and report "all fine".
    def _update_rts_state(self) -> None:
        pass

    def _update_dtr_state(self) -> None:
        pass

    def _update_break_state(self) -> None:
        pass

    @property
    def cts(self) -> bool:
        return True

    @property
    def dsr(self) -> bool:
        return True

    @property
    def ri(self) -> bool:
        return False

    @property
    def cd(self) -> bool:
        return True
