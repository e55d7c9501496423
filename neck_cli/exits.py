"""Exit codes of every ``neck`` command, and the one guard that turns errors into them.

An error class carries its own code (``exit_code``: 1 a runtime failure, 2 bad input;
``neck_driver.errors``); kg's errors cannot import the driver, so they are mapped here by
class (bad input, 2). An error without a code is not ours and is not caught.
"""

from __future__ import annotations

from collections.abc import Callable

EXIT_OK = 0
EXIT_FAIL = 1            # runtime failure: hardware, communication, a failed check
EXIT_USAGE = 2           # bad usage or input; nothing was moved
EXIT_INTERRUPTED = 130   # 128 + SIGINT; SIGTERM 143, SIGHUP 129 (neck_cli.signals)
EXIT_BROKEN_PIPE = 141   # 128 + SIGPIPE

Report = Callable[[BaseException, int], None]


def exit_code(exc: BaseException) -> int | None:
    """The exit code ``exc`` stands for, or None when it is not an error of the stack."""
    code = getattr(type(exc), "exit_code", None)
    if isinstance(code, int):
        return code
    from kg.errors import GraphError

    return EXIT_USAGE if isinstance(exc, GraphError) else None


def guard(body: Callable[[], int], report: Report,
          interrupted: Callable[[BaseException], None] | None = None) -> int:
    """``body()``; an error of the stack is handed to ``report(exc, code)`` and its code
    returned. An interruption (Ctrl-C, or SIGTERM/SIGHUP as ``neck_cli.signals`` raises
    them) is ``interrupted(exc)`` and 128 + its signal when given, else it propagates."""
    from neck_cli.signals import interrupt_code

    try:
        return body()
    except KeyboardInterrupt as exc:
        if interrupted is None:
            raise
        interrupted(exc)
        return interrupt_code(exc)
    except Exception as exc:
        code = exit_code(exc)
        if code is None:
            raise
        report(exc, code)
        return code
