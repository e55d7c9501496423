"""The two conditions only calibration has: a procedure that cannot go on with the hardware it
found (``CalibrationError``) and a person who answered "no" (``Aborted``). Both are
``NeckError`` and exit 1; wire, servo and file problems stay the driver's types.
"""

from __future__ import annotations

from neck_driver.errors import NeckError


class CalibrationError(NeckError):
    """The head is not in a state the procedure can work with (``step``, ``joint`` tell
    where). Nothing is left modified: the procedure restored what it changed."""

    def __init__(self, message: str = "", *, step: str | None = None, joint: str | None = None,
                 servo_id: int | None = None):
        super().__init__(message, servo_id=servo_id)
        self.step = step
        self.joint = joint


class Aborted(CalibrationError):
    """The person answered no (or closed the input); nothing was written to the file."""
