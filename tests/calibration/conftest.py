"""Fixtures for the calibration tests: emulated heads on a SimClock, a scripted person.

``head(...)`` builds a registered ``FakeBus`` of emulated servos and opens the driver's
``DynamixelBus`` on it; both are torn down after the test. ``Person`` is an ``Interaction``
that answers by the words of the question and can act on the emulator while the procedure
waits (move a horn by hand, plug servos in and out, press Ctrl-C).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable

import pytest

import neck_driver.fake as fake
from calibration.interaction import Unattended
from neck_driver.bus import DynamixelBus
from neck_driver.clock import SimClock
from neck_driver.fake import EmulatedServo, FakeBus

_names = itertools.count()

# Physical hard stops of the test head, radians from the servo centre.
PAN_STOPS = (-2.3, 2.1)
TILT_STOPS = (-0.8, 0.9)


def ticks(rad: float) -> float:
    return 2048 + rad * 4096 / (2 * math.pi)


class Person(Unattended):
    """Answers questions by substring (first match wins; default ``answer``), runs
    ``on_readout`` at every live value and ``on_question`` before answering."""

    def __init__(self, answers: dict[str, bool] | None = None, answer: bool = True, *,
                 on_readout: Callable[[Person, dict], None] | None = None,
                 on_question: Callable[[Person, str], None] | None = None,
                 stop_after: int = 0):
        super().__init__(answer)
        self.answers = answers or {}
        self.on_readout = on_readout
        self.on_question = on_question
        self.stop_after = stop_after   # should_stop is True from this many polls on
        self.polls = 0

    def confirm(self, question: str, *, observation: bool = False) -> bool:
        self.questions.append(question)
        if self.on_question is not None:
            self.on_question(self, question)
        for words, answer in self.answers.items():
            if words.lower() in question.lower():
                return answer
        return self.answer

    def readout(self, values) -> None:
        super().readout(values)
        if self.on_readout is not None:
            self.on_readout(self, dict(values))

    def should_stop(self) -> bool:
        self.polls += 1
        return self.polls > self.stop_after


@pytest.fixture
def clock() -> SimClock:
    return SimClock()


@pytest.fixture
def head(clock):
    """head(*servos, baud=1_000_000, **bus_kwargs) -> (fake_bus, bus, url)."""
    made = []

    def make(*servos: EmulatedServo, baud: int = 1_000_000, **kwargs):
        if not servos:
            servos = (EmulatedServo(1, return_delay=0, stops=PAN_STOPS),
                      EmulatedServo(2, return_delay=0, stops=TILT_STOPS))
        kwargs.setdefault("clock", clock)
        fb = FakeBus(servos, **kwargs)
        name = f"cal{next(_names)}"
        fake.register_bus(name, fb)
        url = f"fake://{name}"
        bus = DynamixelBus.open(url, baud=baud)
        made.append((name, bus))
        return fb, bus, url

    yield make
    for name, bus in made:
        bus.close()
        fake.unregister_bus(name)
