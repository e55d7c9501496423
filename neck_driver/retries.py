"""When the bus asks again: the retry policy and the choice of Sync Read.

Owns ``Retrying``, the base class of ``DynamixelBus`` that decides how often a transaction
is tried again and what it counts: a missing (``ServoTimeout``) or malformed
(``CorruptPacket``) status is retried ``retries`` times; a status with an error number is
an answer and is not. It also owns which Sync Read a group read uses (``sync_read``): Fast
Sync Read where every servo's firmware has it, one fast attempt and then the plain Sync
Read (with retries) that tells which servo is missing, and fast given up for a set of IDs
after repeated failures or ordinary statuses; and ``wait_for``, the ping loop after a reboot.

It does not own the transactions themselves (``bus``: ``_ping_once``, ``_sync_read_once``,
``_fast_sync_read_once``) nor what a status means (``status``). No SDK here.
"""

from __future__ import annotations

import time
from collections.abc import Iterable

from .errors import CorruptPacket, ServoTimeout
from .status import FastUnsupported, Reply, ServoInfo

# Fast Sync Read (0x8A) exists from firmware 45 on the X430 series (e-manual, Protocol 2.0).
FAST_SYNC_MIN_FIRMWARE = 45
FAST_SYNC_GIVE_UP = 3           # consecutive failed fast attempts before using plain ones


class Retrying:
    """Retries and the Fast Sync Read fallback, for ``DynamixelBus``.

    The subclass provides ``retries``, ``counters``, ``servos``, ``_fast_failures`` and the
    single attempts ``_ping_once``, ``_sync_read_once`` and ``_fast_sync_read_once``.
    """

    def _retry(self, fn, *args):
        last: Exception | None = None
        for attempt in range(self.retries + 1):
            if attempt:
                self.counters["retries"] += 1
            try:
                self.counters["transactions"] += 1
                return fn(*args)
            except (ServoTimeout, CorruptPacket) as e:
                last = e
        assert last is not None
        raise last

    def sync_read(self, ids: Iterable[int], address: int, length: int, *,
                  fast: bool | None = None) -> dict[int, Reply]:
        """One Sync Read (or Fast Sync Read) of ``length`` bytes at ``address``.

        ``fast=None`` uses Fast Sync Read when every servo's firmware supports it and it has
        not failed before on these IDs; a fast attempt that fails falls back to the plain
        Sync Read at once. Every servo's error byte is kept in its ``Reply``.
        """
        ids = tuple(ids)
        if fast is None:
            fast = self._fast_failures.get(ids, 0) < FAST_SYNC_GIVE_UP and \
                self._fast_supported(ids)
        if fast:
            # One fast attempt; on failure the plain Sync Read (with retries) tells which
            # servo is missing. Repeated failures, or plain statuses, turn fast off.
            try:
                self.counters["transactions"] += 1
                replies = self._fast_sync_read_once(ids, address, length)
                self._fast_failures[ids] = 0
                return replies
            except (ServoTimeout, CorruptPacket):
                self.counters["fast_fallbacks"] += 1
                self._fast_failures[ids] = self._fast_failures.get(ids, 0) + 1
            except FastUnsupported:
                self.counters["fast_fallbacks"] += 1
                self._fast_failures[ids] = FAST_SYNC_GIVE_UP
        return self._retry(self._sync_read_once, ids, address, length)

    def _fast_supported(self, ids: tuple[int, ...]) -> bool:
        return all(s in self.servos and self.servos[s].firmware >= FAST_SYNC_MIN_FIRMWARE
                   for s in ids)

    def wait_for(self, servo_id: int, timeout_s: float = 1.0, clock=None) -> ServoInfo:
        """Ping until ``servo_id`` answers (after a reboot), up to ``timeout_s`` of ``clock``."""
        now = clock.now if clock is not None else time.monotonic
        sleep = clock.sleep if clock is not None else time.sleep
        deadline = now() + timeout_s
        while True:
            try:
                self.counters["transactions"] += 1
                info = self._ping_once(servo_id)
                self.servos[servo_id] = info
                return info
            except (ServoTimeout, CorruptPacket):
                if now() >= deadline:
                    raise
                sleep(0.02)
