"""``neck run``'s stderr: the live status line and the log messages between its updates.

:class:`Console` writes from any thread without mangling: on a terminal one status line
redrawn in place (cleared before a message), otherwise a plain status line every
:data:`PLAIN_EVERY_S` seconds of the run. :class:`LogHandler` routes warnings of the
run's loggers through it; :func:`status_text` is the line.
"""

from __future__ import annotations

import logging
import math
import shutil
import threading

PLAIN_EVERY_S = 10.0     # status lines when stderr is not a terminal


class Console:
    """stderr: the status line and log messages, from any thread, without mangling."""

    def __init__(self, stream):
        self.stream = stream
        try:
            self.tty = stream.isatty()
        except (AttributeError, ValueError):
            self.tty = False
        self.lock = threading.Lock()
        self.shown = False           # a status line is on the screen, without newline
        self.last_plain = -math.inf

    def status(self, text: str, now: float) -> None:
        with self.lock:
            if self.tty:
                width = shutil.get_terminal_size((100, 20)).columns - 1
                self.stream.write("\r" + text[:width] + "\x1b[K")
                self.shown = True
            elif now - self.last_plain >= PLAIN_EVERY_S:
                self.stream.write(text + "\n")
                self.last_plain = now
            self.stream.flush()

    def message(self, text: str) -> None:
        with self.lock:
            if self.shown:
                self.stream.write("\r\x1b[K")
                self.shown = False
            self.stream.write(text + "\n")
            self.stream.flush()

    def end(self) -> None:
        with self.lock:
            if self.shown:
                self.stream.write("\r\x1b[K")
                self.stream.flush()
                self.shown = False


class LogHandler(logging.Handler):
    def __init__(self, console: Console):
        super().__init__(logging.WARNING)
        self.console = console
        self.setFormatter(logging.Formatter("neck run: %(message)s"))

    def emit(self, record: logging.LogRecord) -> None:
        try:
            self.console.message(self.format(record))
        except Exception:
            self.handleError(record)


def status_text(st, duration: float) -> str:
    target = ", ".join(st.target[:2]) + (f" +{len(st.target) - 2}" if len(st.target) > 2 else "")
    c = st.counters
    text = (f"{st.time_s:7.1f}/{duration:.0f} s  target {target or '-'}  points {st.points}  "
            f"max unattended {st.max_unattended_s:5.1f} s  alerts {len(st.alerts)}  "
            f"retries {c.get('retries', 0)}")
    if c.get("failed_cycles"):
        text += f"  failed {c['failed_cycles']}"
    return text
