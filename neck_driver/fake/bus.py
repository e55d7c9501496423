"""The emulated half-duplex Dynamixel line: many servos, one host, one clock.

Owns: framing of the host's bytes (``protocol.StreamDecoder``), who hears a packet (baud
rate, ID, Secondary ID, vanished servos), the instructions that involve several servos
(broadcast ping, sync / bulk read and write, fast sync / fast bulk read), the timing of
every reply on the bus clock, the fault knobs, the history, and the receive queue that the
pyserial face (``protocol_fake``) and the pty bridge (``pty_bridge``) read from. One
re-entrant lock guards all of it; servos share it for their test hooks.

It does not own what a single servo does with a packet (``servo``), nor ports or threads.

Timing: a packet ends arriving at ``max(now, line free) + wire time`` (10 bits per byte at
the baud, only when ``wire_time`` is on); a servo processes it then, and its reply is ready
(whole, at once) at ``start + wire time of the reply``, where ``start`` is the receive time
plus the servo's Return Delay Time, and never before the previous reply has left the line.
Replies to a sync or bulk read follow in the order of the instruction's ID list, each
servo waiting for the previous reply plus its own Return Delay; a servo that does not answer
(absent, vanished, silenced by Status Return Level) is skipped. Broadcast ping answers come
in ID order, servo ``k`` no earlier than ``k`` ping-status wire times after the request, so
that replies of any set of IDs never overlap. A Fast Sync / Fast Bulk Read with a listed
servo missing yields a reply that is shorter than its LEN field (the host sees a truncated,
corrupt packet), as on a real line where that servo's slot stays silent. A slot whose
read fails carries its error byte and zeros, to keep the layout; a combined reply longer
than a packet may be is never sent.

CRC errors: a packet whose header, ID and LEN are intact but whose CRC fails is answered by
the addressed servo with CRC Error (3) when its Status Return Level would answer that
instruction byte; broadcast packets with a bad CRC are dropped silently.

Reply hook (tests): ``bus.reply_filter``, when set, is called as ``reply_filter(packet,
ready)`` with the bytes of every reply (after the fault knobs) and the bus-clock time they
become readable; what it returns is sent instead (``b""`` or ``None``: nothing). It runs
under the bus lock and may return any bytes at all - noise, a truncated or foreign packet,
a flood - which is how tests script the servo side of the line.
"""

from __future__ import annotations

import random
import threading
from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass
from typing import NamedTuple

from neck_driver import protocol as p
from neck_driver.clock import RealClock
from neck_driver.fake.servo import EmulatedServo

_PING_STATUS_BYTES = 14


@dataclass
class Faults:
    """Fault probabilities, each applied independently to every reply packet."""

    drop: float = 0.0      # the reply never arrives
    corrupt: float = 0.0   # one bit of one byte flips
    garbage: float = 0.0   # 1..8 noise bytes arrive before the reply
    truncate: float = 0.0  # the reply is cut short

    def __post_init__(self) -> None:
        for name in ("drop", "corrupt", "garbage", "truncate"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"fault probability {name}={value} outside 0..1")

    def any(self) -> bool:
        return bool(self.drop or self.corrupt or self.garbage or self.truncate)


class HistoryEntry(NamedTuple):
    time: float
    instruction: p.Instruction


class GoalEntry(NamedTuple):
    time: float
    servo_id: int
    goal: int


class FakeBus:
    """The shared line. ``handle(data)`` feeds host bytes; replies become readable at their
    ready time on ``clock`` through ``receive`` / ``take_ready``."""

    def __init__(self, servos: Iterable[EmulatedServo] = (), *, clock=None, seed: int = 0,
                 wire_time: bool = False, faults: Faults | None = None,
                 history_limit: int | None = 100_000):
        self.clock = clock if clock is not None else RealClock()
        self.simulated = bool(getattr(self.clock, "simulated", False))
        self.faults = faults if faults is not None else Faults()
        self.rng = random.Random(seed)
        self.wire_time = wire_time
        self.history: deque[HistoryEntry] = deque(maxlen=history_limit)
        self.goal_history: deque[GoalEntry] = deque(maxlen=history_limit)
        self.corrupt_instructions = 0   # packets from the host that failed their CRC
        self.reply_filter = None        # test hook: replaces reply bytes (module docstring)
        self.lock = threading.RLock()
        self._cond = threading.Condition(self.lock)
        self._servos: list[EmulatedServo] = []
        self._vanished: dict[EmulatedServo, float] = {}
        self._decoder = p.StreamDecoder()
        self._decoder_baud: int | None = None
        self._pending: list[tuple[float, bytes]] = []   # (ready time, bytes), in time order
        self._ready = bytearray()
        self._host_line = 0.0
        self._servo_line = 0.0
        for s in servos:
            self.add(s)

    # ------------------------------------------------------------------ servos
    @property
    def servos(self) -> list[EmulatedServo]:
        return list(self._servos)

    def add(self, servo: EmulatedServo) -> EmulatedServo:
        with self.lock:
            servo.clock = self.clock
            servo.lock = self.lock
            servo.on_goal = self._record_goal
            self._servos.append(servo)
        return servo

    def remove(self, servo_id: int) -> EmulatedServo:
        with self.lock:
            s = self.servo(servo_id)
            self._servos.remove(s)
            self._vanished.pop(s, None)
            return s

    def servo(self, servo_id: int) -> EmulatedServo:
        for s in self._servos:
            if s.id == servo_id:
                return s
        raise KeyError(f"no emulated servo with id {servo_id}")

    def __getitem__(self, servo_id: int) -> EmulatedServo:
        return self.servo(servo_id)

    def vanish(self, servo_id: int, seconds: float | None = None) -> None:
        """The servo stops hearing and answering (a loose cable) for ``seconds`` of bus
        clock, or until ``restore``. It keeps its state and keeps moving meanwhile."""
        with self.lock:
            until = float("inf") if seconds is None else self.clock.now() + seconds
            self._vanished[self.servo(servo_id)] = until

    def restore(self, servo_id: int) -> None:
        with self.lock:
            self._vanished.pop(self.servo(servo_id), None)

    def is_vanished(self, servo_id: int) -> bool:
        """Whether the servo is vanished now (bus clock)."""
        with self.lock:
            return self._is_vanished(self.servo(servo_id), self.clock.now())

    def _record_goal(self, t: float, servo_id: int, goal: int) -> None:
        self.goal_history.append(GoalEntry(t, servo_id, goal))

    # ------------------------------------------------------------------ host -> servos
    def handle(self, data: bytes, *, baud: int | None = None) -> None:
        """Bytes the host put on the line at ``baud`` (None: whatever the servos use)."""
        with self.lock:
            if baud != self._decoder_baud:
                self._decoder = p.StreamDecoder()
                self._decoder_baud = baud
            if baud is not None and not any(s.baud == baud for s in self._servos):
                return  # at a foreign baud rate every servo sees only framing garbage
            now = self.clock.now()
            queued = len(self._pending)
            for item in self._decoder.feed(bytes(data)):
                if isinstance(item, p.Instruction):
                    t = self._arrival(now, 10 + len(item.params), baud)
                    self.history.append(HistoryEntry(t, item))
                    self._dispatch(item, t, baud)
                elif isinstance(item, p.DecodeError) and item.kind == "crc":
                    self.corrupt_instructions += 1
                    self._crc_error(item, self._arrival(now, len(item.raw), baud), baud)
            if len(self._pending) != queued:
                self._cond.notify_all()

    def _wire(self, nbytes: int, baud: int | None) -> float:
        if not self.wire_time or not baud:
            return 0.0
        return nbytes * 10.0 / baud

    def _arrival(self, now: float, nbytes: int, baud: int | None) -> float:
        if not self.wire_time:
            return now
        start = max(now, self._host_line)
        self._host_line = start + self._wire(nbytes, baud or self._line_baud())
        return self._host_line

    def _line_baud(self) -> int | None:
        return self._servos[0].baud if self._servos else None

    def _listeners(self, baud: int | None, t: float) -> list[EmulatedServo]:
        out = []
        for s in self._servos:
            if baud is not None and s.baud != baud:
                continue
            if self._vanished and self._is_vanished(s, t):
                continue
            out.append(s)
        return out

    def _is_vanished(self, s: EmulatedServo, t: float) -> bool:
        until = self._vanished.get(s)
        if until is None:
            return False
        if t >= until:
            del self._vanished[s]
            return False
        return True

    def _dispatch(self, inst: p.Instruction, t: float, baud: int | None) -> None:
        pid = inst.id
        if pid != p.BROADCAST_ID:
            for s in self._listeners(baud, t):
                if s.id == pid:
                    result = s.execute(inst, t)
                    err = result[0] if result is not None else 0
                    if result is not None and s.answers(inst.instruction):
                        self._emit(p.Status(s.id, s.error_byte(err), result[1]).encode(),
                                   t + s.return_delay, baud)
                    s.after_status(inst, err, t)
                elif s.secondary_id == pid:
                    # Addressed through the Secondary ID: obey, never answer (e-manual).
                    result = s.execute(inst, t)
                    s.after_status(inst, result[0] if result else 0, t)
            return
        code = inst.instruction
        listeners = self._listeners(baud, t)
        if code == p.PING:
            slot = self._wire(_PING_STATUS_BYTES, baud or self._line_baud())
            for s in sorted(listeners, key=lambda s: s.id):
                s.sync(t)
                status = p.Status(s.id, s.error_byte(), s.ping_params()).encode()
                self._emit(status, t + s.return_delay + s.id * slot, baud)
        elif code in (p.SYNC_READ, p.FAST_SYNC_READ):
            if len(inst.params) >= 4:
                address, length = _u16(inst.params, 0), _u16(inst.params, 2)
                requests = [(i, address, length) for i in inst.params[4:]]
                self._group_read(requests, code == p.FAST_SYNC_READ, t, baud, listeners)
        elif code in (p.BULK_READ, p.FAST_BULK_READ):
            q = inst.params
            if q and len(q) % 5 == 0:
                requests = [(q[i], _u16(q, i + 1), _u16(q, i + 3)) for i in range(0, len(q), 5)]
                self._group_read(requests, code == p.FAST_BULK_READ, t, baud, listeners)
        elif code == p.SYNC_WRITE:
            q = inst.params
            if len(q) >= 4:
                address, length = _u16(q, 0), _u16(q, 2)
                step = 1 + length
                for i in range(4, len(q) - step + 1, step):
                    self._group_write(listeners, q[i], address, q[i + 1:i + step], t)
        elif code == p.BULK_WRITE:
            q, i = inst.params, 0
            while i + 5 <= len(q):
                length = _u16(q, i + 3)
                self._group_write(listeners, q[i], _u16(q, i + 1), q[i + 5:i + 5 + length], t)
                i += 5 + length
        else:
            for s in listeners:
                s.execute_broadcast(inst, t)

    def _group_write(self, listeners, servo_id: int, address: int, data: bytes, t: float) -> None:
        for s in listeners:
            if s.id == servo_id:
                s.sync(t)
                s.touch(t)
                s.write_block(address, data, t)
                s.commit()

    def _group_read(self, requests, fast: bool, t: float, baud, listeners) -> None:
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
                t = self._emit(status, t + s.return_delay, baud)
        if fast and start is not None:
            if 1 + sum(4 + len(slot.data) for slot in slots) > p.MAX_LENGTH:
                return  # no packet can be that long: the servos cannot build the reply
            self._emit(_fast_reply(slots, missing), start, baud)

    def _crc_error(self, err: p.DecodeError, t: float, baud: int | None) -> None:
        raw = err.raw
        if len(raw) < 8 or raw[4] == p.BROADCAST_ID:
            return
        for s in self._listeners(baud, t):
            if s.id == raw[4] and s.answers(raw[7]):
                s.sync(t)
                self._emit(p.Status(s.id, s.error_byte(p.ERR_CRC)).encode(),
                           t + s.return_delay, baud)

    # ------------------------------------------------------------------ servos -> host
    def _emit(self, packet: bytes, earliest: float, baud: int | None) -> float:
        """Queue a reply that starts no earlier than ``earliest``; its ready time."""
        start = max(earliest, self._servo_line) if self.wire_time else earliest
        ready = start + self._wire(len(packet), baud or self._line_baud())
        self._servo_line = ready
        if self.faults.any():
            packet = self._mangle(packet)
            if packet is None:
                return ready
        if self.reply_filter is not None:
            packet = self.reply_filter(packet, ready)
            if not packet:
                return ready
        pending = self._pending
        if pending and pending[-1][0] > ready:
            pending.append((ready, packet))
            pending.sort(key=lambda item: item[0])
        else:
            pending.append((ready, packet))
        return ready

    def _mangle(self, packet: bytes) -> bytes | None:
        f, rng = self.faults, self.rng
        if f.drop and rng.random() < f.drop:
            return None
        out = bytearray(packet)
        if f.truncate and rng.random() < f.truncate:
            del out[rng.randrange(1, len(out)):]
        if f.corrupt and rng.random() < f.corrupt:
            out[rng.randrange(len(out))] ^= 1 << rng.randrange(8)
        if f.garbage and rng.random() < f.garbage:
            out[0:0] = bytes(rng.randrange(0xFF) for _ in range(rng.randint(1, 8)))
        return bytes(out)

    def _collect(self, now: float) -> None:
        pending = self._pending
        if pending and pending[0][0] <= now:
            n = 0
            for ready, data in pending:
                if ready > now:
                    break
                self._ready += data
                n += 1
            del pending[:n]

    def next_ready_at(self) -> float | None:
        """Ready time of the next reply still in flight (None: nothing is coming)."""
        with self.lock:
            return self._pending[0][0] if self._pending else None

    def take_ready(self) -> bytes:
        """Every byte readable now (the pty bridge's read)."""
        with self.lock:
            self._collect(self.clock.now())
            out = bytes(self._ready)
            self._ready.clear()
            return out

    def in_waiting(self) -> int:
        with self.lock:
            self._collect(self.clock.now())
            return len(self._ready)

    def discard_input(self) -> None:
        """Drop what has arrived (replies still in flight keep coming, as on a real port)."""
        with self.lock:
            self._collect(self.clock.now())
            self._ready.clear()

    def receive(self, size: int, timeout: float | None) -> bytes:
        """Up to ``size`` bytes with pyserial's ``timeout`` semantics on the bus clock.

        Under a simulated clock a wait never sleeps: the clock jumps to the next ready time,
        or by the whole timeout when nothing more will arrive in it.
        """
        with self.lock:
            clock = self.clock
            now = clock.now()
            self._collect(now)
            ready = self._ready
            if len(ready) < size and timeout != 0:
                deadline = None if timeout is None else now + timeout
                if self.simulated:
                    self._sim_wait(size, deadline)
                else:
                    self._real_wait(size, deadline)
            out = bytes(ready[:size])
            del ready[:size]
            return out

    def _sim_wait(self, size: int, deadline: float | None) -> None:
        clock = self.clock
        while len(self._ready) < size:
            nxt = self._pending[0][0] if self._pending else None
            if nxt is None or (deadline is not None and nxt > deadline):
                if deadline is not None and deadline > clock.now():
                    clock.set(deadline)
                return
            if nxt > clock.now():
                clock.set(nxt)
            self._collect(nxt)

    def _real_wait(self, size: int, deadline: float | None) -> None:
        clock = self.clock
        while len(self._ready) < size:
            now = clock.now()
            wait = None if deadline is None else deadline - now
            if wait is not None and wait <= 0:
                return
            if self._pending:
                until = self._pending[0][0] - now
                wait = until if wait is None else min(wait, until)
            if wait is None or wait > 0:
                self._cond.wait(wait)
            self._collect(clock.now())


def _u16(buf: bytes, i: int) -> int:
    return buf[i] | buf[i + 1] << 8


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
