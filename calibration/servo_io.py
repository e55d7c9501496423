"""One servo as calibration sees it: raw ticks, torque, EEPROM written only with torque off
and read back, slow moves, and the snapshot and restore with which a procedure puts back
every register it touched, even when Ctrl-C interrupts it (``preserved``, ``shielded``;
``docs/design.md``, Calibration: safety rules). The handshake is the driver's.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager

from neck_driver.bus import DynamixelBus, ServoInfo
from neck_driver.clock import Clock
from neck_driver.config import JOINTS, HeadConfig
from neck_driver.configure import check_servos, write_eeprom
from neck_driver.control_table import MS_IN_POSITION, MS_PROFILE_ONGOING, Reg
from neck_driver.errors import (
    CorruptPacket,
    EepromNotKept,
    HardwareAlert,
    NeckError,
    PortError,
    ServoError,
    ServoTimeout,
    decode_hardware_error,
)

from .errors import CalibrationError

MOTION_FIRST, MOTION_LAST = Reg.MOVING, Reg.PRESENT_POSITION   # 122..135, one read
RESTORE_ATTEMPTS = 3


class ServoIO:
    """One servo on ``bus`` by ID, named after its joint for messages."""

    def __init__(self, bus: DynamixelBus, servo_id: int, clock: Clock, joint: str = ""):
        self.bus = bus
        self.id = servo_id
        self.clock = clock
        self.joint = joint or f"servo {servo_id}"

    def __repr__(self) -> str:
        return f"ServoIO({self.joint}, id={self.id})"

    @property
    def table(self):
        return self.bus.table(self.id)

    # -- reads -------------------------------------------------------------------------

    def read(self, reg: Reg) -> int:
        return self.bus.read(self.id, reg)

    def check_alert(self) -> None:
        """``HardwareAlert`` if the latest status of this servo carried the alert flag."""
        flags = self.bus.alerts.get(self.id)
        if flags:
            raise HardwareAlert(f"the {self.joint} servo (ID {self.id}) reports "
                                f"{', '.join(decode_hardware_error(flags)) or 'an alert'}; "
                                f"torque is off until it is rebooted", servo_id=self.id,
                                flags=flags, joint=self.joint)

    def motion(self) -> dict[Reg, int]:
        """Moving, Moving Status, PWM, load, velocity and Present Position in one read;
        raises ``HardwareAlert`` when the servo reports one."""
        regs = self.bus.read_regs(self.id, MOTION_FIRST, MOTION_LAST)
        self.check_alert()
        return regs

    def position(self) -> int:
        """Present Position (ticks, with the servo's Homing Offset)."""
        value = self.read(Reg.PRESENT_POSITION)
        self.check_alert()
        return value

    def torque_enabled(self) -> bool:
        return bool(self.read(Reg.TORQUE_ENABLE))

    # -- torque and motion ----------------------------------------------------------------

    def torque_off(self) -> None:
        self.bus.write(self.id, Reg.TORQUE_ENABLE, 0)

    def torque_on(self) -> None:
        """Hold where the horn is: Goal Position := Present Position, then torque on."""
        present = self.read(Reg.PRESENT_POSITION)
        try:
            self.bus.write(self.id, Reg.GOAL_POSITION, present)
        except ServoError:
            pass  # outside the servo's limits (Data Limit): the servo holds present anyway
        self.bus.write(self.id, Reg.TORQUE_ENABLE, 1)

    def move(self, goal: int, velocity: int, acceleration: int) -> None:
        """Profile Acceleration, Profile Velocity and Goal Position in one write (108..119)."""
        self.bus.write_regs(self.id, {Reg.PROFILE_ACCELERATION: acceleration,
                                      Reg.PROFILE_VELOCITY: velocity,
                                      Reg.GOAL_POSITION: goal})

    def wait_until_at(self, goal: int, timeout_s: float, *, poll_s: float = 0.02,
                      tolerance: int = 3, on_poll: Callable[[int], None] | None = None) -> int:
        """Poll until the profile ended and the horn rests within ``tolerance`` of ``goal``
        or where the servo itself reports In-Position (Moving Status bit 0): under a P-only
        loop with friction a horn settles a few ticks short, inside the firmware's window
        but outside ``tolerance``. ``CalibrationError`` after ``timeout_s`` (the horn is
        then stopped where it is)."""
        deadline = self.clock.now() + timeout_s
        while True:
            m = self.motion()
            pos = m[Reg.PRESENT_POSITION]
            if on_poll is not None:
                on_poll(pos)
            status = m[Reg.MOVING_STATUS]
            there = abs(pos - goal) <= tolerance or status & MS_IN_POSITION
            if there and not m[Reg.MOVING] and not status & MS_PROFILE_ONGOING:
                return pos
            if self.clock.now() >= deadline:
                self.hold()
                raise CalibrationError(f"the {self.joint} servo did not reach tick {goal} within "
                                       f"{timeout_s:.1f} s (it is at {pos})", joint=self.joint,
                                       servo_id=self.id)
            self.clock.sleep(poll_s)

    def hold(self) -> int:
        """Stop where the horn is now (Goal Position := Present Position); that position."""
        present = self.read(Reg.PRESENT_POSITION)
        self.bus.write(self.id, Reg.GOAL_POSITION, present)
        return present

    # -- EEPROM ----------------------------------------------------------------------------

    def write_eeprom(self, values: Mapping[Reg, int]) -> None:
        """Write EEPROM registers with torque off (turning it off first), read them back
        (``CalibrationError`` for a value not kept; ``ValueError`` for a RAM register)."""
        if not values:
            return
        try:
            write_eeprom(self.bus, self.id, values, joint=self.joint,
                         read_back=lambda: {reg: self.read(reg) for reg in values},
                         torque_off=self._torque_off_if_on)
        except EepromNotKept as e:
            raise CalibrationError(str(e), joint=self.joint, servo_id=self.id) from e

    def _torque_off_if_on(self) -> None:
        if self.torque_enabled():
            self.torque_off()

    # -- snapshots ---------------------------------------------------------------------------

    def snapshot(self, regs: Iterable[Reg]) -> dict[Reg, int]:
        """The present values of ``regs`` and of Torque Enable."""
        out = {reg: self.read(reg) for reg in regs}
        out[Reg.TORQUE_ENABLE] = self.read(Reg.TORQUE_ENABLE)
        return out

    def restore(self, snap: Mapping[Reg, int]) -> dict[Reg, tuple[int, int]]:
        """Stop, then put ``snap`` back: EEPROM (torque off), RAM, then torque as it was.
        Returns {reg: (found, restored)} of what differed (Torque Enable included)."""
        table = self.table
        torque = self.read(Reg.TORQUE_ENABLE)
        if torque:
            self.hold()   # a joint interrupted mid-move must not go on to its old goal
        found: dict[Reg, int] = {r: self.read(r) for r in snap if r is not Reg.TORQUE_ENABLE}
        changed: dict[Reg, int] = {r: v for r, v in snap.items()
                                   if r is not Reg.TORQUE_ENABLE and found[r] != v}
        eeprom: dict[Reg, int] = {r: v for r, v in changed.items() if table[r].eeprom}
        if eeprom:
            self.write_eeprom(eeprom)
        for reg, value in changed.items():
            if not table[reg].eeprom:
                self.bus.write(self.id, reg, value)
        restored: dict[Reg, tuple[int, int]] = {r: (found[r], v) for r, v in changed.items()}
        wanted = 1 if snap.get(Reg.TORQUE_ENABLE) else 0
        if wanted and not self.bus.alerts.get(self.id):
            self.torque_on()
        elif not wanted:
            self.torque_off()
        if wanted != torque and not (wanted and self.bus.alerts.get(self.id)):
            restored[Reg.TORQUE_ENABLE] = (torque, wanted)
        return restored


def shielded(steps: Iterable[Callable[[], None]], clock: Clock,
             attempts: int = RESTORE_ATTEMPTS) -> list[BaseException]:
    """Run every step to its end; return the errors of the steps that failed.

    A ``KeyboardInterrupt`` during a step retries that step and is re-raised once all steps
    ran (a second Ctrl-C must not leave a servo half restored). A communication error is
    retried after a short pause; other driver errors are collected.
    """
    interrupted: KeyboardInterrupt | None = None
    errors: list[BaseException] = []
    for step in steps:
        last: BaseException | None = None
        for _ in range(attempts):
            try:
                step()
                last = None
                break
            except KeyboardInterrupt as e:
                interrupted, last = e, e
            except (ServoTimeout, CorruptPacket, PortError) as e:
                last = e
                clock.sleep(0.05)
            except NeckError as e:
                last = e
                break
        if last is not None and not isinstance(last, KeyboardInterrupt):
            errors.append(last)
    if interrupted is not None:
        raise interrupted
    return errors


@contextmanager
def preserved(ios: Sequence[ServoIO], regs: Sequence[Reg]) -> Iterator[dict[ServoIO, dict]]:
    """Snapshot ``regs`` (and torque) of every servo; restore them however the block ends.

    A block that raised carries what its restore put back in ``exc.restored``
    ({joint: {reg: (found, restored)}}, merged over nested blocks: ``restored_of``). If
    the restore itself fails, the error says so: on a clean exit it is raised as a
    ``CalibrationError``; when the block already raised, a note is added to that error.
    """
    snaps: dict[ServoIO, dict] = {}
    try:
        for io in ios:
            snaps[io] = io.snapshot(regs)
        yield snaps
    except BaseException as exc:
        done: dict[str, dict[Reg, tuple[int, int]]] = {}
        failed = shielded([_restorer(io, s, done) for io, s in snaps.items()], ios[0].clock)
        _merge_restored(exc, done)
        if failed:
            _add_note(exc, "restoring the servos failed too: "
                      + "; ".join(str(e) for e in failed)
                      + " - check them with `neck calibrate verify`")
        raise
    else:
        failed = shielded([_restorer(io, s, {}) for io, s in snaps.items()], ios[0].clock)
        if failed:
            raise CalibrationError("could not restore the servo settings: "
                                   + "; ".join(str(e) for e in failed)) from failed[0]


def restored_of(exc: BaseException) -> dict[str, dict[Reg, tuple[int, int]]]:
    """{joint: {reg: (found, restored)}} the restores ``exc`` passed through put back
    (every joint they restored, an empty table where nothing had changed)."""
    return getattr(exc, "restored", None) or {}


def _merge_restored(exc: BaseException, done: Mapping[str, Mapping[Reg, tuple[int, int]]]
                    ) -> None:
    """Add an outer restore's changes to those of the inner ones (which ran first): a
    register restored twice counts from what the first found to what the last wrote."""
    merged = {j: dict(regs) for j, regs in restored_of(exc).items()}
    for joint, regs in done.items():
        into = merged.setdefault(joint, {})
        for reg, (found, value) in regs.items():
            first = into[reg][0] if reg in into else found
            if first == value:
                into.pop(reg, None)
            else:
                into[reg] = (first, value)
    try:
        exc.restored = merged  # type: ignore[attr-defined]
    except AttributeError:
        pass  # an exception type without a __dict__: the restores still ran


def _add_note(exc: BaseException, note: str) -> None:
    if sys.version_info >= (3, 11):
        exc.add_note(note)
    else:  # add_note is new in 3.11; the command prints __notes__ either way
        setattr(exc, "__notes__", [*getattr(exc, "__notes__", ()), note])  # noqa: B010


def _restorer(io: ServoIO, snap: Mapping[Reg, int],
              into: dict[str, dict[Reg, tuple[int, int]]]) -> Callable[[], None]:
    def step() -> None:
        into[io.joint] = io.restore(snap)
    return step


def connect_head(bus: DynamixelBus, cfg: HeadConfig) -> dict[str, ServoInfo]:
    """Ping both joints' IDs at the bus's baud; ``ModelMismatch`` if a model differs."""
    return check_servos(bus, cfg.joints, remedy="`neck calibrate setup`")


def head_ios(bus: DynamixelBus, cfg: HeadConfig, clock: Clock) -> dict[str, ServoIO]:
    return {name: ServoIO(bus, cfg.joint(name).id, clock, name) for name in JOINTS}
