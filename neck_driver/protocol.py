"""Dynamixel Protocol 2.0 framing as pure functions and frozen dataclasses: the CRC-16, byte
stuffing, instruction and status packets, the status error byte and a streaming decoder
that turns arbitrary chunks into whole packets or typed decode errors. No I/O: the emulator
speaks the servo side with it, tests check bytes on the wire with it.

Packet layout (e-manual, Protocol 2.0)::

    FF FF FD 00 | ID | LEN_L LEN_H | INST | params... | CRC_L CRC_H          instruction
    FF FF FD 00 | ID | LEN_L LEN_H | 55 | ERR | params... | CRC_L CRC_H     status

LEN counts INST (+ERR) + params + 2 CRC bytes after stuffing; the CRC covers every byte
from the header to the last parameter, after stuffing.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field

HEADER = b"\xff\xff\xfd\x00"
BROADCAST_ID = 0xFE
MAX_ID = 252

# Instructions
PING = 0x01
READ = 0x02
WRITE = 0x03
REG_WRITE = 0x04
ACTION = 0x05
FACTORY_RESET = 0x06
REBOOT = 0x08
CLEAR = 0x10
STATUS = 0x55
SYNC_READ = 0x82
SYNC_WRITE = 0x83
FAST_SYNC_READ = 0x8A
BULK_READ = 0x92
BULK_WRITE = 0x93
FAST_BULK_READ = 0x9A

INSTRUCTION_NAMES = {
    PING: "ping", READ: "read", WRITE: "write", REG_WRITE: "reg_write", ACTION: "action",
    FACTORY_RESET: "factory_reset", REBOOT: "reboot", CLEAR: "clear", STATUS: "status",
    SYNC_READ: "sync_read", SYNC_WRITE: "sync_write", FAST_SYNC_READ: "fast_sync_read",
    BULK_READ: "bulk_read", BULK_WRITE: "bulk_write", FAST_BULK_READ: "fast_bulk_read",
}

# Status error numbers (bits 6..0 of the error byte) and the alert flag (bit 7).
ERR_NONE = 0
ERR_RESULT_FAIL = 1
ERR_INSTRUCTION = 2
ERR_CRC = 3
ERR_DATA_RANGE = 4
ERR_DATA_LENGTH = 5
ERR_DATA_LIMIT = 6
ERR_ACCESS = 7
ALERT_BIT = 0x80

# Longest LEN we accept. The SDK's buffers are 1 KiB; anything longer is noise.
MAX_LENGTH = 1024 - 7

_CRC_TABLE: list[int] = []


def _build_crc_table() -> None:
    # CRC-16/BUYPASS-like: polynomial 0x8005, initial 0, MSB first, no reflection, no xor out.
    for i in range(256):
        crc = i << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x8005) if crc & 0x8000 else (crc << 1)
        _CRC_TABLE.append(crc & 0xFFFF)


_build_crc_table()


def crc16(data: bytes | bytearray | memoryview, crc: int = 0) -> int:
    """The e-manual's CRC-16 over ``data``, continuing from ``crc``."""
    table = _CRC_TABLE
    for b in data:
        crc = ((crc << 8) ^ table[((crc >> 8) ^ b) & 0xFF]) & 0xFFFF
    return crc


def stuff(body: bytes) -> bytes:
    """Insert an extra FD after every FF FF FD in ``body`` (INST through the last param)."""
    if b"\xff\xff\xfd" not in body:
        return bytes(body)
    return body.replace(b"\xff\xff\xfd", b"\xff\xff\xfd\xfd")


def unstuff(body: bytes) -> bytes:
    """Remove the stuffing byte: every FF FF FD FD becomes FF FF FD."""
    if b"\xff\xff\xfd\xfd" not in body:
        return bytes(body)
    return body.replace(b"\xff\xff\xfd\xfd", b"\xff\xff\xfd")


def _frame(packet_id: int, body: bytes, *, stuffed: bool = True) -> bytes:
    if not 0 <= packet_id <= 0xFE:
        raise ValueError(f"packet id {packet_id} outside 0..254")
    if stuffed:
        body = stuff(body)
    length = len(body) + 2
    if length > MAX_LENGTH:
        raise ValueError(f"packet length {length} exceeds {MAX_LENGTH}")
    head = HEADER + bytes((packet_id, length & 0xFF, length >> 8))
    crc = crc16(body, crc16(head))
    return head + body + bytes((crc & 0xFF, crc >> 8))


def error_byte(number: int = 0, alert: bool = False) -> int:
    """The status error byte for an error ``number`` (0..127) and the alert flag."""
    if not 0 <= number <= 0x7F:
        raise ValueError(f"error number {number} outside 0..127")
    return number | (ALERT_BIT if alert else 0)


@dataclass(frozen=True)
class Instruction:
    """An instruction packet (host to servo). ``params`` are unstuffed."""

    id: int
    instruction: int
    params: bytes = b""

    def encode(self) -> bytes:
        return _frame(self.id, bytes((self.instruction,)) + bytes(self.params))

    @property
    def name(self) -> str:
        return INSTRUCTION_NAMES.get(self.instruction, f"0x{self.instruction:02X}")


@dataclass(frozen=True)
class Status:
    """A status packet (servo to host). ``error`` is the raw byte; ``params`` unstuffed."""

    id: int
    error: int = 0
    params: bytes = b""

    @property
    def alert(self) -> bool:
        return bool(self.error & ALERT_BIT)

    @property
    def error_number(self) -> int:
        return self.error & 0x7F

    def encode(self) -> bytes:
        return _frame(self.id, bytes((STATUS, self.error)) + bytes(self.params))


Packet = Instruction | Status


def encode_instruction(packet_id: int, instruction: int, params: bytes = b"") -> bytes:
    return Instruction(packet_id, instruction, bytes(params)).encode()


def encode_status(packet_id: int, error: int = 0, params: bytes = b"") -> bytes:
    return Status(packet_id, error, bytes(params)).encode()


# ----------------------------------------------------------------------------------------
# Fast Sync Read reply: one status packet from ID 0xFE holding every servo's slot,
# ERR ID DATA CRC per servo, where each CRC is the running CRC of the packet up to that
# slot's data (the last one is the packet's own CRC). This reply is not stuffed.

@dataclass(frozen=True)
class FastSlot:
    id: int
    error: int
    data: bytes


def encode_fast_sync_reply(slots: list[FastSlot]) -> bytes:
    if not slots:
        raise ValueError("a fast sync read reply needs at least one slot")
    length = 1 + sum(4 + len(s.data) for s in slots)
    out = bytearray(HEADER + bytes((BROADCAST_ID, length & 0xFF, length >> 8, STATUS)))
    for s in slots:
        out += bytes((s.error, s.id)) + bytes(s.data)
        crc = crc16(out)
        out += bytes((crc & 0xFF, crc >> 8))
    return bytes(out)


def parse_fast_sync_reply(status: Status, data_length: int) -> list[FastSlot]:
    """Split a decoded Fast Sync Read status (ID 0xFE) into per-servo slots.

    The decoder hands us ``error`` = first slot's error and ``params`` = the rest with the
    final CRC removed; intermediate CRCs are checked against the slot boundaries.
    """
    raw = bytes((status.error,)) + status.params + b"\x00\x00"
    step = data_length + 4
    if len(raw) % step:
        raise ValueError(f"fast sync reply of {len(raw)} bytes is not a whole number of "
                         f"{step}-byte slots")
    return [FastSlot(raw[i + 1], raw[i], raw[i + 2:i + 2 + data_length])
            for i in range(0, len(raw), step)]


# ----------------------------------------------------------------------------------------
# Streaming decoder

@dataclass(frozen=True)
class DecodeError:
    """Something that looked like a packet but is not one. ``raw`` holds its bytes."""

    kind: str  # "crc" | "truncated" | "length" | "reserved"
    raw: bytes = b""
    id: int | None = None

    def __str__(self) -> str:
        return f"{self.kind} error in {self.raw.hex(' ')}"


Decoded = Instruction | Status | DecodeError


@dataclass
class StreamDecoder:
    """Incremental decoder: ``feed(chunk)`` returns whatever is complete.

    Noise before a header is skipped silently (counted in ``skipped``); a header followed by
    a bad CRC, an impossible length or a packet cut short by the next header yields a
    ``DecodeError`` and decoding resumes at the next possible header, so one corrupt byte
    never swallows the packets after it. ``flush()`` reports a pending partial packet as
    truncated (call it when a read times out).
    """

    max_length: int = MAX_LENGTH
    _buf: bytearray = field(default_factory=bytearray)
    skipped: int = 0

    def feed(self, chunk: bytes) -> list[Decoded]:
        self._buf += chunk
        return list(self._drain())

    def pending(self) -> int:
        return len(self._buf)

    def flush(self) -> list[Decoded]:
        out = list(self._drain())
        buf = self._buf
        while buf:
            start = _find_header(buf)
            if start < 0:
                self.skipped += len(buf)
                buf.clear()
                break
            self.skipped += start
            del buf[:start]
            inner = bytes(buf).find(HEADER, 1)
            if inner < 0:
                out.append(DecodeError("truncated", bytes(buf), buf[4] if len(buf) > 4 else None))
                buf.clear()
                break
            out.append(DecodeError("truncated", bytes(buf[:inner]), buf[4] if inner > 4 else None))
            del buf[:inner]
            out.extend(self._drain())
        return out

    def _drain(self) -> Iterator[Decoded]:
        buf = self._buf
        while True:
            start = _find_header(buf)
            if start < 0:
                # Keep a possible header prefix (up to 3 bytes) for the next chunk.
                keep = _partial_header_suffix(buf)
                self.skipped += len(buf) - keep
                del buf[:len(buf) - keep]
                return
            if start:
                self.skipped += start
                del buf[:start]
            if len(buf) < 7:
                return
            if buf[3] != 0x00:
                # FF FF FD FD is a stuffed sequence, not a header; anything else is noise.
                del buf[:1]
                continue
            length = buf[5] | (buf[6] << 8)
            if length < 3 or length > self.max_length:
                yield DecodeError("length", bytes(buf[:7]), buf[4])
                del buf[:1]
                continue
            total = 7 + length
            if len(buf) < total:
                return
            raw = bytes(buf[:total])
            crc = raw[-2] | (raw[-1] << 8)
            if crc16(memoryview(raw)[:-2]) != crc:
                # A real header inside the body means this packet was cut short and the
                # next one began; stuffing guarantees FF FF FD 00 never occurs in a body.
                inner = raw.find(HEADER, 7)
                if inner > 0:
                    yield DecodeError("truncated", raw[:inner], raw[4])
                    del buf[:inner]
                else:
                    yield DecodeError("crc", raw, raw[4])
                    del buf[:total]
                continue
            del buf[:total]
            yield _parse(raw)


def _find_header(buf: bytearray, start: int = 0, end: int | None = None) -> int:
    """Index of the next FF FF FD 00 (not FF FF FD FD) in buf[start:end], or -1."""
    end = len(buf) if end is None else end
    i = buf.find(b"\xff\xff\xfd", start, end)
    while i >= 0:
        if i + 3 >= len(buf) or buf[i + 3] != 0xFD:
            return i
        i = buf.find(b"\xff\xff\xfd", i + 1, end)
    return -1


def _partial_header_suffix(buf: bytearray) -> int:
    for n in (3, 2, 1):
        if len(buf) >= n and bytes(buf[-n:]) == HEADER[:n]:
            return n
    return 0


def _parse(raw: bytes) -> Instruction | Status:
    packet_id = raw[4]
    inst = raw[7]
    body = raw[8:-2]
    if inst == STATUS:
        if len(body) < 1:
            return Status(packet_id, 0, b"")
        # Fast Sync/Bulk Read replies come from the broadcast ID and are not stuffed.
        params = body[1:] if packet_id == BROADCAST_ID else unstuff(body[1:])
        return Status(packet_id, body[0], params)
    return Instruction(packet_id, inst, unstuff(body))


def decode_one(data: bytes) -> Instruction | Status:
    """Decode exactly one whole packet, raising ``ValueError`` on anything else."""
    dec = StreamDecoder()
    items = dec.feed(data) + dec.flush()
    packets = [p for p in items if not isinstance(p, DecodeError)]
    errors = [p for p in items if isinstance(p, DecodeError)]
    if errors:
        raise ValueError(f"not a valid packet: {errors[0]}")
    if len(packets) != 1 or dec.skipped:
        raise ValueError(f"expected one packet, found {len(packets)} and {dec.skipped} stray bytes")
    return packets[0]


def u16(value: int) -> bytes:
    return (value & 0xFFFF).to_bytes(2, "little")


def u32(value: int) -> bytes:
    return (value & 0xFFFFFFFF).to_bytes(4, "little")


def int_to_bytes(value: int, size: int) -> bytes:
    """Little-endian two's complement (as the servo stores registers)."""
    return (value & ((1 << (8 * size)) - 1)).to_bytes(size, "little")


def bytes_to_int(data: bytes, signed: bool = False) -> int:
    return int.from_bytes(data, "little", signed=signed)
