"""The signals that stop a command - SIGINT (Ctrl-C), SIGTERM (``timeout``, ``systemctl
stop``) and SIGHUP (a dropped ssh session) - handled alike, in this one place.

``main`` runs every command under ``raising()``: each of them raises ``Interrupted`` in the
main thread, a ``KeyboardInterrupt``, so whatever already unwinds safely on Ctrl-C (the
calibration's restores, a look's stop, the port's ``finally``) does the same on the other
two, and the guard ends the command with 128 + the signal's number. A loop that stops at
its next tick instead (``neck run``) swaps in a callback with ``calling()``
(``docs/design.md``, Command line: pipes and signals).
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager

STOP_SIGNALS = tuple(getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGHUP")
                     if hasattr(signal, name))


class Interrupted(KeyboardInterrupt):
    """A stop signal arrived; ``signum`` says which, ``exit_code`` is 128 + it."""

    def __init__(self, signum: int = signal.SIGINT):
        super().__init__(signal_name(signum))
        self.signum = int(signum)

    @property
    def name(self) -> str:
        return signal_name(self.signum)

    @property
    def exit_code(self) -> int:
        return 128 + self.signum


def signal_name(signum: int) -> str:
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


def interrupt_code(exc: BaseException) -> int:
    """The exit code of an interruption: 128 + its signal (a bare KeyboardInterrupt is
    SIGINT's, 130)."""
    return exc.exit_code if isinstance(exc, Interrupted) else 128 + signal.SIGINT


def interrupt_name(exc: BaseException) -> str:
    return exc.name if isinstance(exc, Interrupted) else "SIGINT"


def _raise(signum: int, frame) -> None:
    raise Interrupted(signum)


@contextmanager
def _handlers(handler) -> Iterator[None]:
    if threading.current_thread() is not threading.main_thread():
        yield   # only the main thread may set handlers (a test calling main() in a thread)
        return
    previous = {sig: signal.signal(sig, handler) for sig in STOP_SIGNALS}
    try:
        yield
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)


@contextmanager
def raising() -> Iterator[None]:
    """While the block runs, every stop signal raises ``Interrupted`` in the main thread."""
    with _handlers(_raise):
        yield


@contextmanager
def calling(callback: Callable[[int], None]) -> Iterator[None]:
    """While the block runs, a stop signal calls ``callback(signum)`` instead of raising
    (a loop that stops at its next tick)."""
    with _handlers(lambda signum, frame: callback(signum)):
        yield


def finish(step: Callable[[], object], attempts: int = 3):
    """``step()`` run to its end even if stop signals arrive meanwhile: an interrupted
    attempt is tried again (up to ``attempts``), and the last interruption is raised
    only if no attempt finished. What a command does to stop the head (a hold) must not
    be cut short by the second Ctrl-C of an impatient user."""
    last: KeyboardInterrupt | None = None
    for _ in range(attempts):
        try:
            return step()
        except KeyboardInterrupt as exc:
            last = exc
    assert last is not None
    raise last


def note(exc: BaseException, text: str) -> None:
    """Add ``text`` to what a command says about ``exc`` (``__notes__``; the guard's report
    prints them)."""
    import sys

    if sys.version_info >= (3, 11):
        exc.add_note(text)
    else:  # add_note is new in 3.11
        setattr(exc, "__notes__", [*getattr(exc, "__notes__", ()), text])  # noqa: B010
