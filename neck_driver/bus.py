"""DynamixelBus: typed, snake_case Protocol 2.0 transactions over the SDK's PacketHandler.

Each transaction is one attempt (``_*_once``) that raises for what went wrong, retried when the
status was missing or malformed; ``_raise_for`` is the one place where SDK result codes become
exceptions. An alert is data plus an alert: Hardware Error Status is then read once to decode
it (``docs/design.md``, Driver: the bus). Vendor camelCase stays here and in ``port``."""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import TypeVar

from dynamixel_sdk import (
    COMM_NOT_AVAILABLE,
    COMM_PORT_BUSY,
    COMM_RX_CORRUPT,
    COMM_RX_TIMEOUT,
    COMM_SUCCESS,
    COMM_TX_ERROR,
    COMM_TX_FAIL,
)
from dynamixel_sdk.protocol2_packet_handler import Protocol2PacketHandler

from . import pings
from . import protocol as p
from .clock import Clock
from .control_table import BAUD_CODES, BAUD_RATES, Reg
from .errors import CorruptPacket, LimitError, NeckError, PortError, ServoError, ServoTimeout
from .port import NeckPort, open_port
from .registers import HARDWARE_ERROR_STATUS, RegisterAccess
from .retries import FastSyncChoice, poll_until_answers, retried
from .status import (
    FAST_SLOT_OVERHEAD,
    STATUS_OVERHEAD,
    FastUnsupported,
    Reply,
    ServoInfo,
    alert_error,
    check_error,
    check_reply,
    fast_replies,
    servo_info,
)

SDK_BAUDS = tuple(b for b in sorted(BAUD_RATES.values()) if b != 4_500_000)
T = TypeVar("T")


class _Handler(Protocol2PacketHandler):
    """The SDK's Protocol 2.0 handler, noting the LEN of the last status it accepted: its
    reads slice the requested length from wherever the packet ends (a late reply to an
    earlier, shorter read hands its CRC over as data), so the bus checks LEN itself."""

    rx_len = -1

    def rxPacket(self, port, fast_option):  # noqa: N802 (SDK name)
        packet, result = super().rxPacket(port, fast_option)
        self.rx_len = packet[5] | packet[6] << 8 if result == COMM_SUCCESS else -1
        return packet, result


class DynamixelBus(RegisterAccess):
    """Protocol 2.0 transactions on one ``NeckPort``."""

    def __init__(self, port: NeckPort, *, retries: int = 2, raise_alerts: bool = False,
                 on_alert: Callable[[int, int], None] | None = None):
        self.port = port
        self.ph = _Handler()  # what PacketHandler(2.0) builds, plus rx_len
        self.retries = int(retries)
        self.raise_alerts = raise_alerts
        self.on_alert = on_alert
        self.servos: dict[int, ServoInfo] = {}
        self.alerts: dict[int, int] = {}     # servo id -> latched Hardware Error Status
        self.counters = {"transactions": 0, "retries": 0, "timeouts": 0, "corrupt": 0,
                         "servo_errors": 0, "alerts": 0, "fast_fallbacks": 0}
        self._fast = FastSyncChoice()

    @classmethod
    def open(cls, url: str, *, baud: int = 1_000_000, latency_ms: float | None = None,
             retries: int = 2, **kwargs) -> DynamixelBus:
        return cls(open_port(url, baudrate=baud, latency_ms=latency_ms), retries=retries,
                   **kwargs)

    def close(self) -> None:
        self.port.closePort()

    def __enter__(self) -> DynamixelBus:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    @property
    def baud(self) -> int:
        return self.port.baudrate

    @property
    def clock(self) -> Clock:
        """The clock the line runs on (``NeckPort.clock``)."""
        return self.port.clock

    def change_baud(self, baud: int) -> bool:
        """Switch the port to ``baud`` (the servos stay as they are); False when the port
        cannot use that rate."""
        return bool(self.port.setBaudRate(baud))

    def set_return_delay_us(self, us: float) -> None:
        """Tell the port the servos' Return Delay Time, for its timeouts."""
        self.port.return_delay_us = float(us)

    def _retried(self, attempt: Callable[[], T]) -> T:
        return retried(self.counters, self.retries, attempt)

    # -- the one translation point of SDK result codes ------------------------------------

    def _raise_for(self, result: int, servo_id: int | None, what: str) -> None:
        if result == COMM_SUCCESS:
            return
        if result == COMM_RX_TIMEOUT:
            self.counters["timeouts"] += 1
            raise ServoTimeout(f"no status packet from servo {servo_id} for {what} within "
                               f"{self.port.last_timeout_s * 1e3:.1f} ms at {self.baud} bps "
                               f"(wrong ID or baud, power, cable?)", servo_id=servo_id)
        if result == COMM_RX_CORRUPT:
            self.counters["corrupt"] += 1
            raise CorruptPacket(f"incorrect status packet from servo {servo_id} for {what}",
                                servo_id=servo_id)
        if result in (COMM_TX_FAIL, COMM_TX_ERROR, COMM_PORT_BUSY):
            raise PortError(f"cannot send {what} on {self.port.port_name}: "
                            f"{self.ph.getTxRxResult(result)}", port=self.port.port_name,
                            reason="transmit failed", servo_id=servo_id)
        if result == COMM_NOT_AVAILABLE:
            raise NeckError(f"{what} is not available", servo_id=servo_id)
        raise NeckError(f"{what}: SDK result {result}", servo_id=servo_id)

    # -- alerts ------------------------------------------------------------------------------

    def _note_alerts(self, statuses: Iterable[tuple[int, int]]) -> None:
        """Keep ``alerts`` true to the error bytes of (servo id, error) statuses: a new
        alert is decoded once from Hardware Error Status and reported; a gone one (a
        reboot cleared it) is dropped. With ``raise_alerts`` an alert raises."""
        for sid, error in statuses:
            if not error & p.ALERT_BIT:
                self.alerts.pop(sid, None)
                continue
            if sid not in self.alerts:
                self.counters["alerts"] += 1
                flags = self._alert_flags(sid)
                self.alerts[sid] = flags
                if self.on_alert is not None:
                    self.on_alert(sid, flags)
            if self.raise_alerts:
                raise alert_error(sid, self.alerts[sid])

    def _alert_flags(self, servo_id: int) -> int:
        # Plain read attempts: their statuses carry this same alert.
        return self._retried(lambda: self._read_once(servo_id, HARDWARE_ERROR_STATUS, 1)).data[0]

    # -- identity ---------------------------------------------------------------------------

    def ping(self, servo_id: int) -> ServoInfo:
        """Model number and firmware of ``servo_id`` (one Ping, retried)."""
        if not 0 <= servo_id <= p.MAX_ID:
            raise LimitError(f"servo id {servo_id} outside 0..{p.MAX_ID}", servo_id=servo_id,
                             value=servo_id, allowed=(0, p.MAX_ID))
        info, error = self._retried(lambda: self._ping_once(servo_id))
        self.servos[servo_id] = info
        self._note_alerts([(servo_id, error)])
        return info

    def _ping_once(self, servo_id: int) -> tuple[ServoInfo, int]:
        heard = pings.ping_one(self.port, servo_id)
        if not heard.sent:
            self._raise_for(COMM_TX_FAIL, servo_id, "ping")
        for status in heard.statuses:
            if status.id == servo_id:
                check_error(self.counters, servo_id, status.error, "ping")
                return servo_info(self.counters, status, self.baud), status.error
        self._raise_for(COMM_RX_CORRUPT if heard.garbled else COMM_RX_TIMEOUT, servo_id, "ping")
        raise AssertionError("unreachable")

    def scan(self, ids: Iterable[int] | None = None, *, broadcast: bool = True
             ) -> list[ServoInfo]:
        """Servos answering at the current baud among ``ids`` (default 0..252).

        One broadcast ping, listened to only as long as the highest wanted ID needs (0..252
        at 1 Mbps: ~40 ms with Return Delay 0, ~165 ms at 500 us; the SDK's waits ~800 ms).
        If the replies collided or were corrupt, or ``broadcast`` is False, the missing IDs
        are pinged one by one.
        """
        wanted = list(range(p.MAX_ID + 1)) if ids is None else sorted(set(ids))
        found: dict[int, ServoInfo] = {}
        suspicious = not broadcast
        if broadcast and wanted:
            found, suspicious = self._broadcast_ping(wanted)
        if suspicious:
            for sid in wanted:
                if sid in found:
                    continue
                try:
                    self.counters["transactions"] += 1
                    found[sid], error = self._ping_once(sid)
                    self._note_alerts([(sid, error)])
                except (ServoTimeout, CorruptPacket, ServoError):
                    pass
        result = [found[i] for i in sorted(found) if i in wanted]
        for info in result:
            self.servos[info.id] = info
        return result

    def _broadcast_ping(self, wanted: list[int]) -> tuple[dict[int, ServoInfo], bool]:
        self.counters["transactions"] += 1
        heard = pings.ping_broadcast(self.port, wanted)
        found: dict[int, ServoInfo] = {}
        bad = heard.garbled
        for status in heard.statuses:
            try:
                found[status.id] = servo_info(self.counters, status, self.baud)
            except CorruptPacket:
                bad = True
        return found, bad

    def count_answers(self, servo_id: int) -> int:
        """How many servos answer a ping of ``servo_id`` at the port's baud: ping and scan
        keep the first reply per ID, this listens for two, and replies that collided (bytes
        that do not decode) count as several."""
        self.counters["transactions"] += 1
        heard = pings.ping_listening(self.port, servo_id)
        statuses = sum(1 for s in heard.statuses if s.id == servo_id)
        return max(2, statuses) if heard.garbled else statuses

    def scan_bauds(self, bauds: Iterable[int] = SDK_BAUDS, ids: Iterable[int] | None = None,
                   *, progress: Callable[[int, int, int], None] | None = None
                   ) -> list[ServoInfo]:
        """``scan`` at every baud rate in turn; the port is left at its original baud.
        ``progress(k, n, baud)`` is called before the k-th of n rates is tried."""
        original = self.baud
        found: list[ServoInfo] = []
        bauds = tuple(bauds)
        try:
            for k, b in enumerate(bauds):
                if progress is not None:
                    progress(k, len(bauds), b)
                if self.change_baud(b):
                    found.extend(self.scan(ids))
        finally:
            self.change_baud(original)
        return found

    def wait_for(self, servo_id: int, timeout_s: float = 1.0, clock: Clock | None = None
                 ) -> ServoInfo:
        """Ping until ``servo_id`` answers (after a reboot), up to ``timeout_s`` of ``clock``."""
        info, error = poll_until_answers(self.counters, lambda: self._ping_once(servo_id),
                                         timeout_s, clock)
        self.servos[servo_id] = info
        self._note_alerts([(servo_id, error)])
        return info

    # -- block read / write -------------------------------------------------------------------

    def read_block(self, servo_id: int, address: int, length: int) -> Reply:
        reply = self._retried(lambda: self._read_once(servo_id, address, length))
        self._note_alerts([(servo_id, reply.error)])
        return reply

    def _read_once(self, servo_id: int, address: int, length: int) -> Reply:
        with self.port.transaction(replies=1) as port:
            data, result, error = self.ph.readTxRx(port, servo_id, address, length)
        self._raise_for(result, servo_id, f"read {address}+{length}")
        check_error(self.counters, servo_id, error, f"read {address}+{length}")
        return check_reply(self.counters, servo_id, error, data, length, self.ph.rx_len)

    def write_block(self, servo_id: int, address: int, data: bytes) -> None:
        """Raw write: no range check. Prefer ``write`` / ``write_regs``."""
        error = self._retried(lambda: self._write_once(servo_id, address, bytes(data)))
        self._note_alerts([(servo_id, error)])

    def _write_once(self, servo_id: int, address: int, data: bytes) -> int:
        with self.port.transaction(replies=1) as port:
            result, error = self.ph.writeTxRx(port, servo_id, address, len(data), list(data))
        self._raise_for(result, servo_id, f"write {address}+{len(data)}")
        check_error(self.counters, servo_id, error, f"write {address}+{len(data)}")
        if self.ph.rx_len != STATUS_OVERHEAD:  # a write's status has no parameters
            self.counters["corrupt"] += 1
            raise CorruptPacket(f"servo {servo_id} answered a write with a status of "
                                f"LEN {self.ph.rx_len}", servo_id=servo_id)
        return error

    def write_block_no_reply(self, servo_id: int, address: int, data: bytes) -> None:
        """Raw write without waiting for a status: no range check (``write_no_reply``)."""
        self.counters["transactions"] += 1
        with self.port.transaction(replies=0) as port:
            result = self.ph.writeTxOnly(port, servo_id, address, len(data), list(data))
        self._raise_for(result, servo_id, "write")

    # -- group transactions -----------------------------------------------------------------

    def sync_write(self, address: int, length: int, data: Mapping[int, bytes]) -> None:
        """One Sync Write (broadcast: no status, so nothing to retry)."""
        param: list[int] = []
        for sid, d in data.items():
            if len(d) != length:
                raise ValueError(f"sync write of {length} bytes got {len(d)} for servo {sid}")
            param.append(sid)
            param.extend(d)
        self.counters["transactions"] += 1
        with self.port.transaction(replies=0) as port:
            result = self.ph.syncWriteTxOnly(port, address, length, param, len(param))
        self._raise_for(result, None, "sync write")

    def sync_read(self, ids: Iterable[int], address: int, length: int, *,
                  fast: bool | None = None) -> dict[int, Reply]:
        """One Sync Read (or Fast Sync Read) of ``length`` bytes at ``address``.

        ``fast=None`` uses Fast Sync Read when every servo's firmware has it and it has not
        kept failing on these IDs (``retries.FastSyncChoice``). A fast attempt that fails
        falls back at once to the plain Sync Read, retried, which tells which servo is
        missing. Every servo's error byte is kept in its ``Reply``.
        """
        ids = tuple(ids)
        if fast is None:
            fast = self._fast.wanted(ids, self.servos)
        replies = None
        if fast:
            try:
                self.counters["transactions"] += 1
                replies = self._fast_sync_read_once(ids, address, length)
                self._fast.succeeded(ids)
            except (ServoTimeout, CorruptPacket):
                self.counters["fast_fallbacks"] += 1
                self._fast.failed(ids)
            except FastUnsupported:
                self.counters["fast_fallbacks"] += 1
                self._fast.unsupported(ids)
        if replies is None:
            replies = self._retried(lambda: self._sync_read_once(ids, address, length))
        self._note_alerts([(sid, r.error) for sid, r in replies.items()])
        return replies

    def _sync_read_once(self, ids: tuple[int, ...], address: int, length: int
                        ) -> dict[int, Reply]:
        out: dict[int, tuple[int, Sequence[int], int]] = {}
        ph = self.ph
        with self.port.transaction(replies=len(ids)) as port:
            result = ph.syncReadTx(port, address, length, list(ids), len(ids), False)
            self._raise_for(result, None, "sync read")
            for sid in ids:
                data, result, error = ph.readRx(port, sid, length)
                self._raise_for(result, sid, f"sync read {address}+{length}")
                out[sid] = (error, data, ph.rx_len)
        replies = {}
        for sid, (error, data, size) in out.items():
            check_error(self.counters, sid, error, "sync read")
            replies[sid] = check_reply(self.counters, sid, error, data, length, size)
        return replies

    def _fast_sync_read_once(self, ids: tuple[int, ...], address: int, length: int
                             ) -> dict[int, Reply]:
        size = (length + FAST_SLOT_OVERHEAD) * len(ids)
        with self.port.transaction(replies=len(ids)) as port:
            result = self.ph.syncReadTx(port, address, length, list(ids), len(ids), True)
            self._raise_for(result, None, "fast sync read")
            raw, result, _ = self.ph.fastSyncReadRx(port, p.BROADCAST_ID, size)
        self._raise_for(result, None, "fast sync read")
        return fast_replies(self.counters, raw, self.ph.rx_len, ids, length)

    # -- maintenance ------------------------------------------------------------------------

    def reboot(self, servo_id: int) -> None:
        """Reboot (clears a latched alert; torque comes back off). Not retried: a lost reply
        does not mean it did not happen, and a booting servo ignores a second one."""
        self.counters["transactions"] += 1
        self._simple_once("reboot", servo_id, self.ph.reboot, ())
        self.alerts.pop(servo_id, None)

    def factory_reset(self, servo_id: int, option: int = 0x02) -> None:
        """Factory Reset: 0xFF everything, 0x01 all but ID, 0x02 all but ID and baud; not retried."""
        if option not in (0x01, 0x02, 0xFF):
            raise LimitError(f"factory reset option must be 0x01, 0x02 or 0xFF, got {option}",
                             servo_id=servo_id, value=option)
        self.counters["transactions"] += 1
        self._simple_once("factory reset", servo_id, self.ph.factoryReset, (option,))
        self.servos.pop(servo_id, None)
        self.alerts.pop(servo_id, None)

    def _simple_once(self, what: str, servo_id: int, fn: Callable, args: tuple) -> None:
        with self.port.transaction(replies=1) as port:
            result, error = fn(port, servo_id, *args)
        self._raise_for(result, servo_id, what)
        check_error(self.counters, servo_id, error, what)

    def set_baud(self, servo_id: int, baud: int, *, follow: bool = False) -> None:
        """Write Baud Rate (8, EEPROM: torque must be off). ``follow`` switches the port too."""
        if baud not in BAUD_CODES or baud == 4_500_000:
            raise LimitError(f"baud must be one of {', '.join(map(str, SDK_BAUDS))}, got {baud}",
                             servo_id=servo_id, value=baud)
        self.write(servo_id, Reg.BAUD_RATE, BAUD_CODES[baud])
        if follow:
            self.change_baud(baud)
