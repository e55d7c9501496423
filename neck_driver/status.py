"""What a status packet says: the records the bus returns, and the checks every status gets.

The checks are functions of the status and the bus's ``counters`` (which they count into):
an error number is ``ServoError``; a payload of the wrong length, or a LEN that does not
match it, is ``CorruptPacket``. The Alert bit (bit 7) is not a failure - "the data in that
packet is still valid" (e-manual, Protocol 2.0 "Status Packet") - so the checks keep the
error byte in the ``Reply`` and the bus decides what the alert means.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from . import protocol as p
from .control_table import MODELS
from .errors import ERROR_NAMES, CorruptPacket, HardwareAlert, ServoError, decode_hardware_error

# LEN of a status = its parameters + INST, ERR and CRC 2. A Fast Sync Read reply's LEN is
# INST + its slots (ERR ID DATA CRC each; the last CRC is the packet's).
STATUS_OVERHEAD = 4
FAST_HEAD = 1
FAST_SLOT_OVERHEAD = 4  # ERR, ID and CRC 2 around each servo's DATA (e-manual, Fast Sync Read)
PING_PARAMS = 3         # model number (2) and firmware (1)

Counters = dict[str, int]


@dataclass(frozen=True)
class ServoInfo:
    id: int
    model_number: int
    firmware: int
    baud: int

    @property
    def model(self) -> str:
        m = MODELS.get(self.model_number)
        return m.name if m else f"unknown ({self.model_number})"


@dataclass(frozen=True)
class Reply:
    """One status packet's payload: the raw error byte is kept (alert bit + number)."""

    servo_id: int
    error: int
    data: bytes

    @property
    def alert(self) -> bool:
        return bool(self.error & p.ALERT_BIT)


class FastUnsupported(Exception):
    """The servos answered Fast Sync Read with ordinary statuses (bus-internal)."""


def check_error(counters: Counters, servo_id: int, error: int, what: str) -> None:
    """``ServoError`` when the status error byte holds an error number (bits 6..0)."""
    number = error & 0x7F
    if number:
        counters["servo_errors"] += 1
        raise ServoError(f"servo {servo_id} answered {what} with "
                         f"{ERROR_NAMES.get(number, 'error')} ({number})",
                         servo_id=servo_id, error=number)


def check_reply(counters: Counters, servo_id: int, error: int, data: Sequence[int],
                length: int, rx_len: int) -> Reply:
    """The ``Reply`` of a read of ``length`` bytes whose status had LEN ``rx_len`` (its
    error number already checked)."""
    # The SDK slices the requested length from wherever the packet ends (a late reply to
    # an earlier, shorter read): LEN is what tells.
    if len(data) != length or rx_len != STATUS_OVERHEAD + length:
        counters["corrupt"] += 1
        raise CorruptPacket(f"servo {servo_id} returned {len(data)} of {length} bytes",
                            servo_id=servo_id)
    return Reply(servo_id, error, bytes(data))


def fast_replies(counters: Counters, raw: Sequence[int], rx_len: int, ids: tuple[int, ...],
                 length: int) -> dict[int, Reply]:
    """One ``Reply`` per slot of a Fast Sync Read reply, in ``ids`` order."""
    step = length + FAST_SLOT_OVERHEAD
    if not raw:
        raise FastUnsupported()  # an ordinary status came back (Instruction Error)
    if len(raw) != step * len(ids) or rx_len != FAST_HEAD + step * len(ids):
        counters["corrupt"] += 1
        raise CorruptPacket(f"fast sync read reply of {len(raw)} bytes, expected "
                            f"{step * len(ids)}")
    replies = {}
    for i in range(len(ids)):
        base = i * step
        sid = raw[base + 1]
        if sid not in ids or sid in replies:
            counters["corrupt"] += 1
            raise CorruptPacket(f"fast sync read slot {i} names servo {sid}")
        replies[sid] = Reply(sid, raw[base], bytes(raw[base + 2:base + 2 + length]))
    for sid in ids:
        check_error(counters, sid, replies[sid].error, "fast sync read")
    return {sid: replies[sid] for sid in ids}


def servo_info(counters: Counters, status: p.Status, baud: int) -> ServoInfo:
    """A ping's status as ``ServoInfo`` (``CorruptPacket`` unless it has 3 parameters)."""
    if len(status.params) != PING_PARAMS:
        counters["corrupt"] += 1
        raise CorruptPacket(f"ping reply of servo {status.id} of {len(status.params)} "
                            f"parameters, not {PING_PARAMS}", servo_id=status.id)
    return ServoInfo(status.id, status.params[0] | (status.params[1] << 8), status.params[2],
                     baud)


def alert_error(servo_id: int, flags: int) -> HardwareAlert:
    return HardwareAlert(f"servo {servo_id} hardware alert: "
                         f"{', '.join(decode_hardware_error(flags)) or 'unknown'}",
                         servo_id=servo_id, flags=flags)
