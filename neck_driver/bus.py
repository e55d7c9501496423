"""DynamixelBus: typed, snake_case Protocol 2.0 transactions over the SDK's PacketHandler.

Owns every conversation with the servos as the SDK carries it: ping and scan (our own ping
packets on the port), block read and write, Sync Write, the single attempts of Sync Read and
Fast Sync Read (each servo's error byte kept), reboot, factory reset and baud changes; and
``_raise_for``, the one place where SDK result codes become the exceptions of ``errors``.
Vendor camelCase stays here and in ``port``.

``DynamixelBus`` is assembled from three SDK-free bases, each its own module:
``registers.RegisterAccess`` (read and write by ``Reg``: model-aware, signed decoding, range
checks before anything is sent), ``retries.Retrying`` (the retry policy, the choice of Fast
or plain Sync Read, ``wait_for``) and ``status.StatusChecks`` (a status packet into data,
``ServoError`` or a reported ``HardwareAlert``; the records ``ServoInfo`` and ``Reply``).
The names those modules define are re-exported here, where callers import them.

It does not own units, limits in radians or the two-joint logic (``neck``), nor port timing
(``port``).

Result codes (e-manual, Protocol 2.0 "Status Packet"): no complete status in time ->
``ServoTimeout``; a malformed one -> ``CorruptPacket``. Both are retried (``retries``) and
counted in ``counters``. The SDK's GroupSyncRead throws every servo's error byte away; here a
sync read sends the SDK's Sync Read instruction and then collects each status with
``readRx``, which returns the error byte, so a latched alert on one joint shows up in the
same round trip.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping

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

from . import protocol as p
from .control_table import BAUD_CODES, BAUD_RATES, Reg
from .errors import CorruptPacket, LimitError, NeckError, PortError, ServoError, ServoTimeout
from .port import NeckPort, open_port
from .registers import RegisterAccess
from .retries import Retrying

# Reply and ServoInfo are re-exported: callers import them from ``neck_driver.bus``.
from .status import FAST_SLOT_OVERHEAD, STATUS_OVERHEAD, Reply, ServoInfo, StatusChecks

PING_REPLY_BYTES = 14           # header 4, id, len 2, inst, err, model 2, fw, crc 2
SDK_BAUDS = tuple(b for b in sorted(BAUD_RATES.values()) if b != 4_500_000)


class _Handler(Protocol2PacketHandler):
    """The SDK's Protocol 2.0 handler, noting the LEN of the last status it accepted.

    Its reads slice the requested length from wherever the packet ends: a shorter status
    of the right servo (a late reply to an earlier, shorter read) hands its CRC over as
    data, a longer one a prefix. The bus checks LEN itself (``rx_len``, after unstuffing:
    the SDK rewrites the field).
    """

    rx_len = -1

    def rxPacket(self, port, fast_option):  # noqa: N802 (SDK name)
        packet, result = super().rxPacket(port, fast_option)
        self.rx_len = packet[5] | packet[6] << 8 if result == COMM_SUCCESS else -1
        return packet, result


class DynamixelBus(RegisterAccess, Retrying, StatusChecks):
    """Protocol 2.0 transactions on one ``NeckPort``."""

    def __init__(self, port: NeckPort, *, retries: int = 2, raise_alerts: bool = False,
                 on_alert: Callable[[int, int], None] | None = None):
        self.port = port
        self.ph = _Handler()  # what PacketHandler(2.0) builds, plus rx_len
        self.retries = int(retries)
        self.raise_alerts = raise_alerts
        self.on_alert = on_alert
        self.servos: dict[int, ServoInfo] = {}
        self.alerts: dict[int, int] = {}
        self.counters = {"transactions": 0, "retries": 0, "timeouts": 0, "corrupt": 0,
                         "servo_errors": 0, "alerts": 0, "fast_fallbacks": 0}
        self._fast_failures: dict[tuple[int, ...], int] = {}
        self._reading_alert = False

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

    def set_return_delay_us(self, us: float) -> None:
        """Tell the port the servos' Return Delay Time, for its timeouts."""
        self.port.return_delay_us = float(us)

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

    # -- identity ---------------------------------------------------------------------------

    def ping(self, servo_id: int) -> ServoInfo:
        """Model number and firmware of ``servo_id`` (one Ping, retried)."""
        if not 0 <= servo_id <= p.MAX_ID:
            raise LimitError(f"servo id {servo_id} outside 0..{p.MAX_ID}", servo_id=servo_id,
                             value=servo_id, allowed=(0, p.MAX_ID))
        info = self._retry(self._ping_once, servo_id)
        self.servos[servo_id] = info
        return info

    def _ping_once(self, servo_id: int) -> ServoInfo:
        # Our own ping (one round trip for model *and* firmware; the SDK's drops firmware).
        packet = p.encode_instruction(servo_id, p.PING)
        dec = p.StreamDecoder()
        bad = False
        with self.port.transaction(replies=1) as port:
            port.clearPort()
            if port.writePort(packet) != len(packet):
                self._raise_for(COMM_TX_FAIL, servo_id, "ping")
            port.set_timeout(port.timeout_for(PING_REPLY_BYTES, 1, len(packet)))
            while True:
                chunk = port.readPort(max(1, PING_REPLY_BYTES - dec.pending()))
                for item in dec.feed(chunk) if chunk else ():
                    if isinstance(item, p.DecodeError):
                        bad = True
                    elif isinstance(item, p.Status) and item.id == servo_id:
                        self._status(servo_id, item.error, "ping")
                        return self._info_from(item)
                if port.isPacketTimeout():
                    break
        bad = bad or any(isinstance(i, p.DecodeError) for i in dec.flush())
        self._raise_for(COMM_RX_CORRUPT if bad else COMM_RX_TIMEOUT, servo_id, "ping")
        raise AssertionError("unreachable")

    def scan(self, ids: Iterable[int] | None = None, *, broadcast: bool = True
             ) -> list[ServoInfo]:
        """Servos answering at the current baud among ``ids`` (default 0..252).

        One broadcast ping, listened to only as long as the highest wanted ID needs: the
        answers come in ID order, ID k's after k slots of a status packet's wire time plus
        the Return Delay Time (the port's, the factory 500 us until it is known; the SDK's
        broadcastPing allows 3 ms an ID, which is that slot at 57600), so scanning 0..252
        at 1 Mbps takes ~40 ms with Return Delay 0 and ~165 ms at 500 us (the SDK's always
        waits ~800 ms), and it stops at once when every wanted ID has answered. If the replies
        collided or were corrupt, or ``broadcast`` is False, the missing IDs are pinged one
        by one (the per-ID fallback).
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
                    found[sid] = self._ping_once(sid)
                except (ServoTimeout, CorruptPacket, ServoError):
                    pass
        result = [found[i] for i in sorted(found) if i in wanted]
        for info in result:
            self.servos[info.id] = info
        return result

    def _broadcast_ping(self, wanted: list[int]) -> tuple[dict[int, ServoInfo], bool]:
        packet = p.encode_instruction(p.BROADCAST_ID, p.PING)
        dec = p.StreamDecoder()
        found: dict[int, ServoInfo] = {}
        bad = False
        missing = set(wanted)
        self.counters["transactions"] += 1
        with self.port.transaction(replies=1) as port:
            slot = PING_REPLY_BYTES * 10.0 / port.baudrate + port.return_delay_us * 1e-6
            port.clearPort()
            port.writePort(packet)
            port.set_timeout(port.timeout_for(PING_REPLY_BYTES, 1, len(packet))
                             + (max(wanted) + 1) * slot)
            while missing:
                chunk = port.readPort(PING_REPLY_BYTES)
                for item in dec.feed(chunk) if chunk else ():
                    if isinstance(item, p.DecodeError):
                        bad = True
                    elif isinstance(item, p.Status):
                        try:
                            found[item.id] = self._info_from(item)
                            missing.discard(item.id)
                        except CorruptPacket:
                            bad = True
                if port.isPacketTimeout():
                    break
        if any(isinstance(i, p.DecodeError) for i in dec.flush()) or dec.skipped:
            bad = True
        return found, bad

    def scan_bauds(self, bauds: Iterable[int] = SDK_BAUDS, ids: Iterable[int] | None = None
                   ) -> list[ServoInfo]:
        """``scan`` at every baud rate in turn; the port is left at its original baud."""
        original = self.baud
        found: list[ServoInfo] = []
        try:
            for b in bauds:
                if not self.port.setBaudRate(b):
                    continue
                found.extend(self.scan(ids))
        finally:
            self.port.setBaudRate(original)
        return found

    # -- block read / write (register access by name: ``registers``) -----------------------

    def read_block(self, servo_id: int, address: int, length: int) -> Reply:
        return self._retry(self._read_once, servo_id, address, length)

    def _read_once(self, servo_id: int, address: int, length: int) -> Reply:
        with self.port.transaction(replies=1) as port:
            data, result, error = self.ph.readTxRx(port, servo_id, address, length)
        self._raise_for(result, servo_id, f"read {address}+{length}")
        self._status(servo_id, error, f"read {address}+{length}")
        return self._reply(servo_id, error, data, length, self.ph.rx_len)

    def write_block(self, servo_id: int, address: int, data: bytes) -> None:
        """Raw write: no range check. Prefer ``write`` / ``write_regs``."""
        self._retry(self._write_once, servo_id, address, bytes(data))

    def _write_once(self, servo_id: int, address: int, data: bytes) -> None:
        with self.port.transaction(replies=1) as port:
            result, error = self.ph.writeTxRx(port, servo_id, address, len(data), list(data))
        self._raise_for(result, servo_id, f"write {address}+{len(data)}")
        self._status(servo_id, error, f"write {address}+{len(data)}")
        if self.ph.rx_len != STATUS_OVERHEAD:  # a write's status has no parameters
            self.counters["corrupt"] += 1
            raise CorruptPacket(f"servo {servo_id} answered a write with a status of "
                                f"LEN {self.ph.rx_len}", servo_id=servo_id)

    def write_block_no_reply(self, servo_id: int, address: int, data: bytes) -> None:
        """Raw write without waiting for a status: no range check (``write_no_reply``)."""
        self.counters["transactions"] += 1
        with self.port.transaction(replies=0) as port:
            result = self.ph.writeTxOnly(port, servo_id, address, len(data), list(data))
        self._raise_for(result, servo_id, "write")

    # -- group transactions (the choice of Sync Read and its fallback: ``retries``) ----------

    def sync_write(self, address: int, length: int, data: Mapping[int, bytes]) -> None:
        """One Sync Write (broadcast: no status, so nothing to retry)."""
        param = []
        for sid, d in data.items():
            if len(d) != length:
                raise ValueError(f"sync write of {length} bytes got {len(d)} for servo {sid}")
            param.append(sid)
            param.extend(d)
        self.counters["transactions"] += 1
        with self.port.transaction(replies=0) as port:
            result = self.ph.syncWriteTxOnly(port, address, length, param, len(param))
        self._raise_for(result, None, "sync write")

    def _sync_read_once(self, ids: tuple[int, ...], address: int, length: int
                        ) -> dict[int, Reply]:
        out: dict[int, tuple[int, list]] = {}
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
            self._status(sid, error, "sync read")
            replies[sid] = self._reply(sid, error, data, length, size)
        return replies

    def _fast_sync_read_once(self, ids: tuple[int, ...], address: int, length: int
                             ) -> dict[int, Reply]:
        size = (length + FAST_SLOT_OVERHEAD) * len(ids)
        with self.port.transaction(replies=len(ids)) as port:
            result = self.ph.syncReadTx(port, address, length, list(ids), len(ids), True)
            self._raise_for(result, None, "fast sync read")
            raw, result, _ = self.ph.fastSyncReadRx(port, p.BROADCAST_ID, size)
        self._raise_for(result, None, "fast sync read")
        return self._fast_replies(raw, self.ph.rx_len, ids, length)

    # -- maintenance ------------------------------------------------------------------------

    def reboot(self, servo_id: int) -> None:
        """Reboot (clears a latched Hardware Error Status; torque comes back off).

        Not retried: a lost reply does not mean it did not happen, and a servo that is
        booting does not answer a second one (``wait_for`` tells when it is back).
        """
        self.counters["transactions"] += 1
        self._simple_once("reboot", servo_id, self.ph.reboot, ())
        self.alerts.pop(servo_id, None)

    def factory_reset(self, servo_id: int, option: int = 0x02) -> None:
        """Factory Reset: 0xFF everything, 0x01 all but ID, 0x02 all but ID and baud.

        Not retried: a lost reply does not mean it did not happen.
        """
        if option not in (0x01, 0x02, 0xFF):
            raise LimitError(f"factory reset option must be 0x01, 0x02 or 0xFF, got {option}",
                             servo_id=servo_id, value=option)
        self.counters["transactions"] += 1
        self._simple_once("factory reset", servo_id, self.ph.factoryReset, (option,))
        self.servos.pop(servo_id, None)
        self.alerts.pop(servo_id, None)

    def _simple_once(self, what: str, servo_id: int, fn, args) -> None:
        with self.port.transaction(replies=1) as port:
            result, error = fn(port, servo_id, *args)
        self._raise_for(result, servo_id, what)
        self._status(servo_id, error, what)

    def set_baud(self, servo_id: int, baud: int, *, follow: bool = False) -> None:
        """Write Baud Rate (8, EEPROM: torque must be off). ``follow`` switches the port too."""
        if baud not in BAUD_CODES or baud == 4_500_000:
            raise LimitError(f"baud must be one of {', '.join(map(str, SDK_BAUDS))}, got {baud}",
                             servo_id=servo_id, value=baud)
        self.write(servo_id, Reg.BAUD_RATE, BAUD_CODES[baud])
        if follow:
            self.port.setBaudRate(baud)
