"""The seam between a calibration procedure and the person doing it.

Owns the ``Interaction`` protocol the procedures call instead of printing or reading a
terminal, the ``Progress`` record they report, and ``Unattended``, the interaction of the
all-in-one ``--auto`` run (and a handy base for scripted tests). It does not own any terminal
code: ``neck_cli.calibrate_terminal`` implements the protocol with ``input()`` and live lines.

The contract a procedure relies on:

* ``confirm(question) -> bool``: a yes/no question; False (or an exception such as
  ``KeyboardInterrupt`` / ``EOFError``) must always be a safe answer. Procedures turn "no"
  into ``Aborted`` unless the question offers an alternative.
* ``report(progress)``: what is happening now (a step started, a stop was found, ...).
* ``readout(values)``: live values during a phase that waits for the person (degrees per
  joint, named keys); called at every poll, so it must be cheap.
* ``should_stop() -> bool``: polled during live phases; True when the person is done
  (pressed Enter). An implementation may block until then.

Any callback may raise (``KeyboardInterrupt`` from Ctrl-C above all): the procedures restore
what they changed on the servos in ``finally`` blocks before the exception goes on.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Protocol, runtime_checkable


@dataclass(frozen=True)
class Progress:
    """One progress event. ``fraction`` is 0..1 within the step when it is known."""

    step: str                      # "setup", "zero", "direction", "range", "timing", "verify"
    message: str
    joint: str | None = None
    fraction: float | None = None


@runtime_checkable
class Interaction(Protocol):
    def confirm(self, question: str) -> bool: ...

    def report(self, progress: Progress) -> None: ...

    def readout(self, values: Mapping[str, float]) -> None: ...

    def should_stop(self) -> bool: ...


class Unattended:
    """No person: every question gets ``answer``, live phases end at once.

    Keeps what it was told (``questions``, ``events``, ``readouts``) so a run can be
    inspected afterwards; subclass it to script a person in tests.
    """

    def __init__(self, answer: bool = True):
        self.answer = answer
        self.questions: list[str] = []
        self.events: list[Progress] = []
        self.readouts: list[dict[str, float]] = []

    def confirm(self, question: str) -> bool:
        self.questions.append(question)
        return self.answer

    def report(self, progress: Progress) -> None:
        self.events.append(progress)

    def readout(self, values: Mapping[str, float]) -> None:
        self.readouts.append(dict(values))

    def should_stop(self) -> bool:
        return True
