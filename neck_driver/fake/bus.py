"""The emulated half-duplex Dynamixel line: many servos, one host, one clock.

``FakeBus.handle`` frames the host's bytes, decides who hears each packet (baud rate, ID,
Secondary ID, vanished servos), dispatches it (``instructions`` for one servo, ``group``
for sync and bulk) and queues the replies (``replies``) at their ready time, after the
fault knobs (``faults``). One re-entrant lock guards all of it; servos share it for their
test hooks.

Timing: a packet ends arriving at ``max(now, line free) + wire time`` (10 bits per byte at
the baud, only when ``wire_time`` is on); a servo processes it then, and its reply is ready
(whole, at once) at ``start + wire time of the reply``, where ``start`` is the receive time
plus the servo's Return Delay Time, and never before the previous reply has left the line.
Broadcast ping answers come in ID order, servo ``k`` no earlier than ``k`` ping-status wire
times after the request, so that replies of any set of IDs never overlap. A packet whose
header, ID and LEN are intact but whose CRC fails is answered with CRC Error (3) by the
addressed servo when its Status Return Level would answer it; broadcast ones are dropped.

Reply hook (tests): ``bus.reply_filter(packet, ready)``, when set, gets the bytes of every
reply (after the fault knobs) and the bus-clock time they become readable, and what it
returns is sent instead (``b""`` or ``None``: nothing). It runs under the bus lock and may
return any bytes at all, which is how tests script the servo side of the line.
"""

from __future__ import annotations

import random
import threading
from collections import deque
from collections.abc import Callable, Iterable
from typing import NamedTuple

from neck_driver import protocol as p
from neck_driver.clock import Clock, RealClock
from neck_driver.fake import group, instructions
from neck_driver.fake.faults import Faults, mangle
from neck_driver.fake.replies import ReplyQueue
from neck_driver.fake.servo import EmulatedServo

_PING_STATUS_BYTES = 14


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

    def __init__(self, servos: Iterable[EmulatedServo] = (), *, clock: Clock | None = None,
                 seed: int = 0, wire_time: bool = False, faults: Faults | None = None,
                 history_limit: int | None = 100_000):
        self.clock: Clock = clock if clock is not None else RealClock()
        self.simulated = bool(getattr(self.clock, "simulated", False))
        self.faults = faults if faults is not None else Faults()
        self.rng = random.Random(seed)
        self.wire_time = wire_time
        self.history: deque[HistoryEntry] = deque(maxlen=history_limit)
        self.goal_history: deque[GoalEntry] = deque(maxlen=history_limit)
        self.corrupt_instructions = 0   # packets from the host that failed their CRC
        # Test hook: replaces reply bytes (module docstring).
        self.reply_filter: Callable[[bytes, float], bytes | None] | None = None
        self.lock = threading.RLock()
        self._replies = ReplyQueue(self.clock, threading.Condition(self.lock))
        self._servos: list[EmulatedServo] = []
        self._vanished: dict[EmulatedServo, float] = {}
        self._decoder = p.StreamDecoder()
        self._decoder_baud: int | None = None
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
            queued = self._replies.pending()
            for item in self._decoder.feed(bytes(data)):
                if isinstance(item, p.Instruction):
                    t = self._arrival(now, 10 + len(item.params), baud)
                    self.history.append(HistoryEntry(t, item))
                    self._dispatch(item, t, baud)
                elif isinstance(item, p.DecodeError) and item.kind == "crc":
                    self.corrupt_instructions += 1
                    self._crc_error(item, self._arrival(now, len(item.raw), baud), baud)
            if self._replies.pending() != queued:
                self._replies.notify()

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
                    result = instructions.execute(s, inst, t)
                    err = result[0] if result is not None else 0
                    if result is not None and s.answers(inst.instruction):
                        self._emit(p.Status(s.id, s.error_byte(err), result[1]).encode(),
                                   t + s.return_delay, baud)
                    instructions.after_status(s, inst, err, t)
                elif s.secondary_id == pid:
                    # Addressed through the Secondary ID: obey, never answer (e-manual).
                    result = instructions.execute(s, inst, t)
                    instructions.after_status(s, inst, result[0] if result else 0, t)
            return
        code = inst.instruction
        listeners = self._listeners(baud, t)
        if code == p.PING:
            slot = self._wire(_PING_STATUS_BYTES, baud or self._line_baud())
            for s in sorted(listeners, key=lambda s: s.id):
                s.sync(t)
                status = p.Status(s.id, s.error_byte(), instructions.ping_params(s)).encode()
                self._emit(status, t + s.return_delay + s.id * slot, baud)
        elif code in (p.SYNC_READ, p.FAST_SYNC_READ, p.BULK_READ, p.FAST_BULK_READ):
            fast = code in (p.FAST_SYNC_READ, p.FAST_BULK_READ)
            group.read(listeners, group.read_requests(inst), fast, t, baud, self._emit)
        elif code in (p.SYNC_WRITE, p.BULK_WRITE):
            group.write(listeners, group.write_items(inst), t)
        else:
            for s in listeners:
                instructions.execute_broadcast(s, inst, t)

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
            mangled = self._mangle(packet)
            if mangled is None:
                return ready
            packet = mangled
        if self.reply_filter is not None:
            filtered = self.reply_filter(packet, ready)
            if not filtered:
                return ready
            packet = filtered
        self._replies.push(ready, packet)
        return ready

    def _mangle(self, packet: bytes) -> bytes | None:
        return mangle(self.faults, self.rng, packet)

    def next_ready_at(self) -> float | None:
        """Ready time of the next reply still in flight (None: nothing is coming)."""
        with self.lock:
            return self._replies.next_ready_at()

    def take_ready(self) -> bytes:
        """Every byte readable now (the pty bridge's read)."""
        with self.lock:
            return self._replies.take_ready()

    def in_waiting(self) -> int:
        with self.lock:
            return self._replies.in_waiting()

    def discard_input(self) -> None:
        """Drop what has arrived (replies still in flight keep coming, as on a real port)."""
        with self.lock:
            self._replies.discard()

    def receive(self, size: int, timeout: float | None) -> bytes:
        """Up to ``size`` bytes with pyserial's ``timeout`` semantics on the bus clock;
        under a simulated clock a wait never sleeps (``replies``)."""
        with self.lock:
            return self._replies.receive(size, timeout)
