"""What the attention server needs of a head: the :class:`Head` protocol and its readings.

``neck_driver.neck.Neck`` is one; a simulated head or another servo family is another, as
long as it has these members. Angles in rad, velocities in rad/s, times on ``clock``.
The server never names a concrete head class.
"""

from __future__ import annotations

from collections.abc import Collection, Mapping
from typing import Any, Protocol

__all__ = ["Head", "HeadReading", "JointReading"]


class JointReading(Protocol):
    """One joint of a reading. A reading may also carry ``voltage`` (V): when it does, the
    fault policy's input-voltage window is checked on it; and ``load`` (signed fraction of
    full scale): when it does, a joint counts as stalled against a stop only under load."""

    @property
    def position(self) -> float: ...
    @property
    def velocity(self) -> float: ...
    @property
    def hardware_error(self) -> int:
        """Hardware Error Status flags (0: healthy)."""
    @property
    def alerts(self) -> tuple[str, ...]:
        """The names of the set ``hardware_error`` flags."""


class HeadReading(Protocol):
    """One measured state of both joints, taken at ``timestamp``."""

    @property
    def pan(self) -> JointReading: ...
    @property
    def tilt(self) -> JointReading: ...
    @property
    def timestamp(self) -> float: ...
    @property
    def moving(self) -> bool: ...
    def joint(self, name: str) -> JointReading: ...


class Head(Protocol):
    """A pan-tilt head the attention loop can drive.

    ``config`` is the head file's data (joint ids, models, limits, profile, ``rest``: what
    ``attention.kinematics.HeadModel.from_config`` reads); ``clock`` has ``now()`` and
    ``sleep(s)``. A refused move raises ``neck_driver.errors.LimitError``; a failed read or
    write raises a ``neck_driver.errors.NeckError`` (the fault policy tells them apart).
    """

    @property
    def config(self) -> Any: ...
    @property
    def clock(self) -> Any: ...
    @property
    def counters(self) -> Mapping[str, int]:
        """Bus counters (retries, timeouts, ...), cumulative."""

    def state(self) -> HeadReading: ...

    def move_to(self, pan: float, tilt: float, velocity: float | None = None) -> float:
        """Start a move; return its predicted arrival time on ``clock``."""

    def stop(self) -> object:
        """Hold where the head is now."""

    def wait(self, timeout: float | None = None) -> object:
        """Block until both joints are still (or ``timeout`` seconds passed)."""

    def torque_on(self) -> None: ...
    def torque_off(self) -> None: ...

    def apply_configuration(self) -> None:
        """Write the head file's settings to the servos again (after a power loss)."""

    def recover(self, joint: str | None = None) -> Collection[str]:
        """Clear a hardware alert (reboot, reconfigure, torque on holding position);
        return the joints recovered."""
