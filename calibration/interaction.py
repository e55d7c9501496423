"""The seam between a procedure and the person doing it: the ``Interaction`` protocol the
procedures call instead of a terminal, the ``Progress`` record, and ``Unattended`` (the
``--auto`` run's). "No" must always be a safe answer (``docs/design.md``, Calibration: the
procedures).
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
    def confirm(self, question: str, *, observation: bool = False) -> bool:
        """A yes/no question. ``observation``: only the person can answer it (what they
        saw, or that they did what was asked); a standing "yes to everything" must not."""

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

    def confirm(self, question: str, *, observation: bool = False) -> bool:
        self.questions.append(question)
        return self.answer

    def report(self, progress: Progress) -> None:
        self.events.append(progress)

    def readout(self, values: Mapping[str, float]) -> None:
        self.readouts.append(dict(values))

    def should_stop(self) -> bool:
        return True
