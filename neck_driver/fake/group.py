"""Sync and bulk instructions: one packet from the host, several servos acting on it.

Replies to a sync or bulk read follow in the order of the instruction's ID list, each servo
waiting for the previous reply plus its own Return Delay; a servo that does not answer
(absent, vanished, silenced by Status Return Level) is skipped. A Fast Sync / Fast Bulk
Read with a listed servo missing yields a reply shorter than its LEN field (the host sees
a truncated packet), as on a real line where that servo's slot stays silent. A slot whose
read fails carries its error byte and zeros, to keep the layout; a combined reply longer
than a packet may be is never sent. ``emit(packet, earliest, baud)`` queues a reply and
returns the time it is ready (the bus's).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence

from neck_driver import protocol as p
from neck_driver.fake.servo import EmulatedServo

Emit = Callable[[bytes, float, "int | None"], float]
Request = tuple[int, int, int]   # (servo id, address, length)


def _u16(buf: bytes, i: int) -> int:
    return buf[i] | buf[i + 1] << 8


def read_requests(inst: p.Instruction) -> list[Request]:
    """The (id, address, length) list of a sync or bulk read ([] if malformed)."""
    q = inst.params
    if inst.instruction in (p.SYNC_READ, p.FAST_SYNC_READ):
        if len(q) < 4:
            return []
        address, length = _u16(q, 0), _u16(q, 2)
        return [(i, address, length) for i in q[4:]]
    if not q or len(q) % 5:
        return []
    return [(q[i], _u16(q, i + 1), _u16(q, i + 3)) for i in range(0, len(q), 5)]


def write_items(inst: p.Instruction) -> list[tuple[int, int, bytes]]:
    """The (id, address, data) list of a sync or bulk write."""
    q, out = inst.params, []
    if inst.instruction == p.SYNC_WRITE:
        if len(q) >= 4:
            address, length = _u16(q, 0), _u16(q, 2)
            step = 1 + length
            out = [(q[i], address, q[i + 1:i + step]) for i in range(4, len(q) - step + 1, step)]
        return out
    i = 0
    while i + 5 <= len(q):
        length = _u16(q, i + 3)
        out.append((q[i], _u16(q, i + 1), q[i + 5:i + 5 + length]))
        i += 5 + length
    return out


def write(listeners: Iterable[EmulatedServo], items: list[tuple[int, int, bytes]],
          t: float) -> None:
    """Apply a sync or bulk write (no status is ever sent)."""
    servos = list(listeners)
    for servo_id, address, data in items:
        for s in servos:
            if s.id == servo_id:
                s.sync(t)
                s.touch(t)
                s.write_block(address, data, t)
                s.commit()


def read(listeners: Sequence[EmulatedServo], requests: list[Request], fast: bool, t: float,
         baud: int | None, emit: Emit) -> None:
    """Answer a sync or bulk read, fast or not (see the module docstring)."""
    by_id = {s.id: s for s in listeners}
    code = p.FAST_SYNC_READ if fast else p.SYNC_READ
    slots: list[p.FastSlot] = []
    missing: list[int] = []
    start = None
    for servo_id, address, length in requests:
        s = by_id.get(servo_id)
        if s is None or not s.answers(code):
            missing.append(len(slots))
            slots.append(p.FastSlot(servo_id, 0, bytes(length)))
            continue
        s.sync(t)
        s.touch(t)
        err, data = s.read_block(address, length, t)
        if fast:
            slots.append(p.FastSlot(s.id, s.error_byte(err), data or bytes(length)))
            if start is None:
                start = t + s.return_delay
        else:
            status = p.Status(s.id, s.error_byte(err), data or b"").encode()
            t = emit(status, t + s.return_delay, baud)
    if fast and start is not None:
        if 1 + sum(4 + len(slot.data) for slot in slots) > p.MAX_LENGTH:
            return  # no packet can be that long: the servos cannot build the reply
        emit(_fast_reply(slots, missing), start, baud)


def _fast_reply(slots: list[p.FastSlot], missing: list[int]) -> bytes:
    """The combined Fast Sync/Bulk Read reply; silent slots are cut out of it."""
    whole = p.encode_fast_sync_reply(slots)
    if not missing:
        return whole
    out = bytearray(whole[:8])
    i = 8
    for k, slot in enumerate(slots):
        n = 4 + len(slot.data)
        if k not in missing:
            out += whole[i:i + n]
        i += n
    return bytes(out)
