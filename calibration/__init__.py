"""calibration: from a box of servos to a calibrated head.

Procedures are functions that print nothing: setup, zero, direction, range, timing and
verify, and ``run.calibrate_all`` for all of them unattended; the ``neck calibrate``
commands put the prompts on top. The rule for every procedure: EEPROM only with torque off
and read back, and every register changed for its own purposes restored however it ends
(``docs/design.md``, Calibration: safety rules).
"""

from .errors import Aborted, CalibrationError
from .interaction import Interaction, Progress, Unattended

__all__ = ["Aborted", "CalibrationError", "Interaction", "Progress", "Unattended"]
