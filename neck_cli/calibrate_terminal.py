"""The terminal side of ``calibration.Interaction``: questions answered with ``input()``
(anything but y/yes is no, and so is end of input), progress lines, a live readout line
rewritten in place on a terminal, and "press Enter when done".
"""

from __future__ import annotations

import math
import select
import sys
import time
from collections.abc import Mapping

PLAIN_EVERY_S = 3.0   # readout lines when the output is not a terminal


class TerminalInteraction:
    """Questions with ``input()``, progress and live readouts on ``out``.

    ``yes`` (``--yes``) answers yes (echoing it) to every question that asks leave to go on
    (move the head, write the servos or the file), not to one only the person can answer
    (what they saw, that they connected a servo); ``unattended`` answers all and ends live
    phases at once instead of waiting for Enter (the ``--auto`` run).
    """

    def __init__(self, *, yes: bool = False, unattended: bool = False, out=None,
                 readout_period_s: float = 0.1):
        self.yes = yes or unattended
        self.unattended = unattended
        self.out = out if out is not None else sys.stdout
        self.tty = bool(getattr(self.out, "isatty", lambda: False)())
        self.period = readout_period_s
        self._live = False
        self._last = -math.inf

    def _print(self, text: str) -> None:
        self._end_live()
        print(text, file=self.out, flush=True)

    def _end_live(self) -> None:
        if self._live:
            print(file=self.out, flush=True)
            self._live = False

    def confirm(self, question: str, *, observation: bool = False) -> bool:
        if self.yes and not (observation and not self.unattended):
            self._print(f"{question} yes ({'auto' if self.unattended else '--yes'})")
            return True
        self._end_live()
        try:
            answer = input(f"{question} [y/N] ")
        except EOFError:
            self._print("")
            return False
        return answer.strip().lower() in ("y", "yes")

    def report(self, progress) -> None:
        pct = f" {progress.fraction * 100:3.0f}%" if progress.fraction is not None else ""
        self._print(f"[{progress.step}{pct}] {progress.message}")

    def readout(self, values: Mapping[str, float]) -> None:
        # A progress line: rewritten in place on a terminal; otherwise (a log, a pipe) one
        # line every PLAIN_EVERY_S, not one per poll.
        now = time.monotonic()
        if now - self._last < (self.period if self.tty else PLAIN_EVERY_S):
            return
        self._last = now
        line = "  ".join(f"{k} {v:+7.2f} deg" for k, v in values.items())
        if self.tty:
            print("\r" + line + "\x1b[K", end="", file=self.out, flush=True)
            self._live = True
        else:
            print(line, file=self.out, flush=True)

    def should_stop(self) -> bool:
        if self.unattended:
            return True
        stdin = sys.stdin
        try:
            interactive = stdin.isatty()
        except (AttributeError, ValueError, OSError):
            interactive = False
        if interactive:
            ready, _, _ = select.select([stdin], [], [], 0)
            if ready:
                stdin.readline()
                self._end_live()
                return True
            return False
        # Not a terminal (a script, a test): wait for its Enter line, or end of input.
        self._end_live()
        try:
            input()
        except EOFError:
            pass
        return True
