"""What to do next, in the command line's words: for an error the driver raises, the
``neck`` command that deals with it (with the ``--port`` the failing command used), where
the driver's own message cannot know it was a command that failed.
"""

from __future__ import annotations

import shlex


def port_words(args) -> list[str]:
    """``--port URL`` as the failing command had it (empty when it had none)."""
    url = getattr(args, "port", None) or getattr(args, "all_port", None)
    return ["--port", url] if url else ["--port", "URL"]


def command(*words: str) -> str:
    """A command line to copy as written, every word shell-quoted, in backquotes."""
    return "`" + " ".join(shlex.quote(str(w)) for w in words) + "`"


def reboot_hint(args, servo_id: int | None) -> str:
    ids = ["--id", str(servo_id)] if servo_id is not None else []
    return ("fix: remove the cause (a blocked joint, heat, the supply), then clear the alert "
            "with " + command("neck", "reboot", *port_words(args), *ids)
            + " or move with `neck look --recover ...`")


def cli_hints(exc: BaseException, args) -> list[str]:
    """The command lines that deal with ``exc``, one hint a line (none for most errors)."""
    from neck_driver.errors import HardwareAlert, TorqueOff

    if isinstance(exc, HardwareAlert):
        return [reboot_hint(args, exc.servo_id)]
    if isinstance(exc, TorqueOff):
        return ["fix: " + command("neck", "torque", "on", *port_words(args))
                + " holds the head where it is"]
    return []
