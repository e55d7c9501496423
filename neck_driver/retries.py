"""When the bus asks again: the retry policy, the choice of Fast Sync Read, polling a servo.

A missing (``ServoTimeout``) or malformed (``CorruptPacket``) status is retried; a status
with an error number is an answer and is not. Every attempt counts as a transaction.
No SDK here: the attempts are the bus's, passed in.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import TypeVar

from .clock import Clock
from .errors import CorruptPacket, ServoTimeout
from .status import Counters, ServoInfo

T = TypeVar("T")

# Fast Sync Read (0x8A) exists from firmware 45 on the X430 series (e-manual, Protocol 2.0).
FAST_SYNC_MIN_FIRMWARE = 45
FAST_SYNC_GIVE_UP = 3           # consecutive failed fast attempts before using plain ones
POLL_S = 0.02                   # between the pings of ``poll_until_answers``


def retried(counters: Counters, retries: int, attempt: Callable[[], T]) -> T:
    """``attempt()``, tried again up to ``retries`` times while it times out or is corrupt."""
    last: Exception | None = None
    for k in range(retries + 1):
        if k:
            counters["retries"] += 1
        try:
            counters["transactions"] += 1
            return attempt()
        except (ServoTimeout, CorruptPacket) as e:
            last = e
    assert last is not None
    raise last


def poll_until_answers(counters: Counters, ping: Callable[[], T], timeout_s: float,
                       clock: Clock | None) -> T:
    """``ping()`` every 20 ms of ``clock`` (default the real one) until it answers, for up
    to ``timeout_s`` (after a reboot, a servo is silent while it boots)."""
    now = clock.now if clock is not None else time.monotonic
    sleep = clock.sleep if clock is not None else time.sleep
    deadline = now() + timeout_s
    while True:
        try:
            counters["transactions"] += 1
            return ping()
        except (ServoTimeout, CorruptPacket):
            if now() >= deadline:
                raise
            sleep(POLL_S)


class FastSyncChoice:
    """Whether a group read of a set of IDs uses Fast Sync Read: where every servo's
    firmware has it, until it failed ``FAST_SYNC_GIVE_UP`` times in a row on those IDs or
    the servos answered it with ordinary statuses."""

    def __init__(self) -> None:
        self._failures: dict[tuple[int, ...], int] = {}

    def wanted(self, ids: tuple[int, ...], servos: dict[int, ServoInfo]) -> bool:
        return (self._failures.get(ids, 0) < FAST_SYNC_GIVE_UP
                and all(s in servos and servos[s].firmware >= FAST_SYNC_MIN_FIRMWARE
                        for s in ids))

    def succeeded(self, ids: tuple[int, ...]) -> None:
        self._failures[ids] = 0

    def failed(self, ids: tuple[int, ...]) -> None:
        self._failures[ids] = self._failures.get(ids, 0) + 1

    def unsupported(self, ids: tuple[int, ...]) -> None:
        self._failures[ids] = FAST_SYNC_GIVE_UP
