"""The recorder's queue: the loop's put never waits (drops counted by kind) unless the pipe
is lossless; a consumer's error stops it without reaching the producer."""

from __future__ import annotations

import threading
import time

import pytest

from recording.pipe import Pipe


class Blocked:
    """A consumer that holds on its first item until released."""

    def __init__(self) -> None:
        self.started = threading.Event()
        self.release = threading.Event()
        self.items: list = []

    def __call__(self, item) -> None:
        self.started.set()
        self.release.wait(10)
        self.items.append(item)


def test_a_full_lossy_pipe_drops_and_counts_without_waiting():
    consumer = Blocked()
    pipe = Pipe(consumer, maxsize=8)
    assert pipe.put(0)
    assert consumer.started.wait(5)
    assert all(pipe.put(i) for i in range(1, 9))       # the queue holds 8
    t0 = time.perf_counter()
    results = [pipe.put(float(i)) for i in range(5)] + [pipe.put("x")]
    assert time.perf_counter() - t0 < 0.05
    assert results == [False] * 6
    consumer.release.set()
    stats = pipe.close(5)
    assert consumer.items == list(range(9))
    assert stats.handled == 9 and dict(stats.dropped) == {"float": 5, "str": 1}
    assert stats.error is None and not pipe.alive


def test_a_lossless_pipe_waits_for_room_and_loses_nothing():
    consumer = Blocked()
    pipe = Pipe(consumer, maxsize=2, lossless=True)
    done = threading.Event()

    def produce() -> None:
        for i in range(20):
            pipe.put(i)
        done.set()

    t = threading.Thread(target=produce)
    t.start()
    assert consumer.started.wait(5)
    assert not done.wait(0.2)          # held back by the full queue
    consumer.release.set()
    t.join(5)
    stats = pipe.close(5)
    assert consumer.items == list(range(20)) and stats.dropped_total == 0


def test_a_consumer_error_stops_it_and_later_items_count_as_dropped():
    seen: list = []

    def consume(item) -> None:
        if item == 3:
            raise OSError(28, "No space left on device")
        seen.append(item)

    idle_calls: list = []
    pipe = Pipe(consume, maxsize=100, idle=lambda: idle_calls.append(1), idle_s=0.01)
    for i in range(5):
        pipe.put(i)
    deadline = time.monotonic() + 5
    while pipe.alive and time.monotonic() < deadline:
        time.sleep(0.01)
    assert not pipe.put(99)             # never raises into the producer
    stats = pipe.close()
    assert seen == [0, 1, 2] and isinstance(stats.error, OSError)
    assert stats.dropped["int"] == 2    # 4 (queued behind the error) and 99


def test_idle_and_finish_run_on_the_consumer_thread():
    threads: list = []
    pipe = Pipe(lambda item: None, idle=lambda: threads.append(threading.current_thread()),
                idle_s=0.01, finish=lambda: threads.append("finish"))
    time.sleep(0.1)
    pipe.close()
    assert threads[-1] == "finish" and threads[0] is not threading.current_thread()
    assert len(threads) >= 2


def test_bad_size():
    with pytest.raises(ValueError):
        Pipe(lambda item: None, maxsize=0)
