"""Bringing the servos to the configuration: the connect handshake and the settings it applies.

Owns ``NeckSetup``, the part of ``Neck`` that checks both IDs answer with the configured
models (and, for time-based profiles, firmware), the EEPROM values the configuration asks
for (Position mode, Return Delay 0, position limits and Velocity Limit, the profile mode in
Drive Mode), writing those that differ with torque off and reading them back to verify
(refused, nothing written, for a joint with torque on outside the new range in the frame
the write makes; left limp when that frame shows only after the write; a joint holding
outside limits already right is brought back to the nearest one),
the RAM settings the driver relies on (Status Return Level 2, no stale Bus Watchdog), and,
when connecting without applying, reading what the servos have so the neck works with it
(their profile mode, the slowest Return Delay for the port's timeouts).

It does not own moves or torque (``motion``), recovery (``recovery``), the register layout
(``control_table``) or the file format (``config``).
"""

from __future__ import annotations

from . import profile as prof
from . import trajectory as tr
from .config import JOINTS
from .control_table import (
    DRIVE_REVERSE,
    DRIVE_TIME_BASED,
    DRIVE_TORQUE_ON_GOAL,
    MODE_POSITION,
    MODELS,
    Reg,
)
from .errors import ModelMismatch, NeckError, ServoError, ServoTimeout
from .joints import HOLD_REMEDY, HOLD_SLACK_TICKS, Joint, check_hold
from .registers import decode_block
from .units import TICKS_PER_REV

TIME_BASED_MIN_FIRMWARE = 42          # Drive Mode bit 2 (e-manual)
SETTINGS_LENGTH = 147  # 0..146: the whole control table in one read (1.6 ms at 1 Mbps)
HOMING_OFFSET_SINGLE_TURN = 1024      # larger offsets do not take effect in Position mode


def _inside(j: Joint, ticks: int, slack: int) -> bool:
    return j.tick_lo - slack <= ticks <= j.tick_hi + slack


class NeckSetup:
    """Handshake and configuration, for ``Neck`` (which provides ``bus``, ``clock``,
    ``mode``, ``_j``, ``applied``, ``firmware``, ``_mode_conflict`` and ``torque_disabled``).
    """

    def handshake(self) -> None:
        """Both IDs answer and their model numbers match the configuration."""
        for name, j in self._j.items():
            try:
                info = self.bus.ping(j.cfg.id)
            except ServoTimeout as e:
                raise ServoTimeout(f"the {name} servo (ID {j.cfg.id}) does not answer at "
                                   f"{self.bus.baud} bps: check power, cable, ID and baud "
                                   f"(`neck scan --all-bauds`)", servo_id=j.cfg.id) from e
            if info.model_number != j.cfg.model_number:
                found = MODELS[info.model_number].name if info.model_number in MODELS else \
                    f"model number {info.model_number}"
                raise ModelMismatch(f"the {name} servo (ID {j.cfg.id}) is a {found}, the "
                                    f"configuration says {j.cfg.model}", servo_id=j.cfg.id,
                                    expected=j.cfg.model_number, found=info.model_number)
            self.firmware[name] = info.firmware
            if self.mode == prof.TIME_BASED and info.firmware < TIME_BASED_MIN_FIRMWARE:
                raise NeckError(f"the {name} servo (ID {j.cfg.id}) has firmware "
                                f"{info.firmware}; time-based profiles need "
                                f"{TIME_BASED_MIN_FIRMWARE} or later: set [bus] profile = "
                                f"\"velocity\" or update the firmware", servo_id=j.cfg.id)

    def desired_eeprom(self, name: str, current_drive_mode: int = 0) -> dict[Reg, int]:
        """The EEPROM values the configuration asks of joint ``name``."""
        j = self._j[name]
        # Direction is ours (units); Torque On by Goal Update would let any goal write (a
        # stop(), a hold) switch torque on behind torque_off().
        drive = current_drive_mode & ~(DRIVE_REVERSE | DRIVE_TIME_BASED | DRIVE_TORQUE_ON_GOAL)
        if self.mode == prof.TIME_BASED:
            drive |= DRIVE_TIME_BASED
        return {Reg.RETURN_DELAY_TIME: 0, Reg.DRIVE_MODE: drive,
                Reg.OPERATING_MODE: MODE_POSITION, Reg.VELOCITY_LIMIT: j.v_cap,
                Reg.MAX_POSITION_LIMIT: j.tick_hi, Reg.MIN_POSITION_LIMIT: j.tick_lo}

    def read_settings(self, name: str) -> dict[Reg, int]:
        """The whole control table (0..146) of joint ``name``, in one read."""
        sid = self._j[name].cfg.id
        reply = self.bus.read_block(sid, 0, SETTINGS_LENGTH)
        return decode_block(self.bus.table(sid), 0, reply.data)

    def eeprom_differences(self) -> dict[str, dict[Reg, tuple[int, int]]]:
        """{joint: {reg: (found, wanted)}} of every EEPROM setting that differs."""
        out = {}
        for name in JOINTS:
            found = self.read_settings(name)
            out[name] = {r: (found[r], v) for r, v in self._eeprom_diff(name, found).items()}
        return out

    def apply_configuration(self, joints: tuple[str, ...] = JOINTS) -> None:
        """Write the EEPROM settings that differ (torque off, read back to verify) and
        reset the RAM settings this driver relies on. Records changes in ``applied``.

        A joint with torque on never holds outside its limits afterwards:

        - with EEPROM to write, it gets its torque back afterwards holding where it is (the
          hold of ``torque_on``: no goal but its present position, clamped to the limit
          within ``joints.HOLD_SLACK_TICKS``). So it is refused before anything is written
          to either joint (``OutsideLimits``) when its present position, in the tick frame
          the write makes (a Drive Mode reverse bit cleared mirrors it), is outside the
          configuration's range (unchecked where that frame cannot be known beforehand: an
          Operating Mode change, the servo folds a multi-turn count and may drop its Homing
          Offset). Present Position is read again after the write, torque still off: outside
          the new limits, the joint is left with torque off (limp) and ``OutsideLimits``
          says the settings were written (after the other joint is configured).
        - with nothing to write, a joint found holding outside its limits (torque enabled
          there by another tool) is brought back to the nearest limit, as ``torque_on``
          does (a short move at its max_velocity; ``arrival`` says when).

        No goal outside the limits is sent and EEPROM is written only with torque off.
        """
        first = {name: self._read_settings_reachable(name) for name in joints}
        for name in joints:
            found = first[name]
            if found[Reg.TORQUE_ENABLE] and self._eeprom_diff(name, found):
                ticks = self._present_after_write(name, found)
                if ticks is not None:
                    check_hold(self._j[name], ticks,
                               "its torque is on, and writing the new limits would leave it "
                               "holding there, so nothing was written", HOLD_REMEDY)
        limp = []
        for k, name in enumerate(joints):
            j = self._j[name]
            sid = j.cfg.id
            # The first read is for the check above only: the joint before this one had its
            # EEPROM written and its torque cycled since, and this one may have moved.
            found = first[name] if k == 0 else self.read_settings(name)
            if found[Reg.STATUS_RETURN_LEVEL] != 2:
                # Writes are answered only at level 2 (e-manual, Status Return Level 68).
                self.bus.write_no_reply(sid, Reg.STATUS_RETURN_LEVEL, 2)
            was_on = bool(found[Reg.TORQUE_ENABLE])
            j.torque = was_on
            diff = self._eeprom_diff(name, found)
            if diff:
                found = self._write_eeprom(name, found, diff, was_on)
            if found[Reg.BUS_WATCHDOG] != 0:
                # An expired or armed watchdog from an earlier session would refuse goals.
                self.bus.write(sid, Reg.BUS_WATCHDOG, 0)
            self._rest_at(j, found[Reg.PRESENT_POSITION])
            ticks = found[Reg.PRESENT_POSITION]
            if diff and was_on:
                if _inside(j, ticks, HOLD_SLACK_TICKS):
                    self.torque_on((name,))   # holds there (clamped to a limit in the slack)
                else:
                    limp.append((j, ticks))
            elif was_on and not _inside(j, ticks, 0):
                self.torque_on((name,))       # its hold brings it back to the nearest limit
        self.bus.set_return_delay_us(0.0)
        for j, ticks in limp:
            check_hold(j, ticks, "its settings were written with torque off, and in the tick "
                       "frame they make (Operating Mode, Drive Mode, Homing Offset) it lies "
                       "outside its new limits, so its torque was left off: the joint is "
                       "limp", "turn it into the range by hand, or let a command that holds "
                       "the head (`neck look`) bring it back to the nearest limit; nothing "
                       "holds it meanwhile", written=True)

    def _write_eeprom(self, name: str, found: dict[Reg, int], diff: dict[Reg, int],
                      was_on: bool) -> dict[Reg, int]:
        """Write ``diff`` to joint ``name`` with torque off and read it back; return the
        settings read back. Torque stays off: the caller decides whether it comes back."""
        j = self._j[name]
        sid = j.cfg.id
        if was_on:
            self.torque_off((name,))
        try:
            for reg in sorted(diff, key=lambda r: self.bus.table(sid)[r].address):
                self.bus.write(sid, reg, diff[reg])
            check = self.read_settings(name)
            bad = {r: (check[r], v) for r, v in diff.items() if check[r] != v}
            if bad:
                raise ServoError(f"the {name} servo (ID {sid}) did not keep "
                                 + ", ".join(f"{r.value} = {v} (reads {c})"
                                             for r, (c, v) in bad.items()),
                                 servo_id=sid, error=1)
        except BaseException:
            if was_on:
                self._torque_back_if_inside(name)
            raise
        self.applied[name] = {r: (found[r], v) for r, v in diff.items()}
        return check

    def _torque_back_if_inside(self, name: str) -> None:
        """After a failed write: torque back on (holding) only if the joint lies inside its
        limits (in whatever frame it is in now); otherwise, or if that cannot be read, it
        stays off rather than be driven to a limit."""
        j = self._j[name]
        try:
            ticks = self.bus.read(j.cfg.id, Reg.PRESENT_POSITION)
            if _inside(j, ticks, HOLD_SLACK_TICKS):
                self._rest_at(j, ticks)
                self.torque_on((name,))
        except Exception:
            pass  # the error being raised says what went wrong

    def _present_after_write(self, name: str, found: dict[Reg, int]) -> int | None:
        """Present Position joint ``name`` will read once its EEPROM is as the configuration
        asks (the joint not moving), or None when that cannot be known beforehand."""
        want = self.desired_eeprom(name, found[Reg.DRIVE_MODE])
        if found[Reg.OPERATING_MODE] != want[Reg.OPERATING_MODE]:
            # Leaving a multi-turn mode the servo folds its turn count, and whether a Homing
            # Offset takes effect changes: read again after the write instead.
            return None
        # Present = servo-frame tick + Homing Offset; in single-turn Position mode only an
        # offset within +-1024 takes effect, and its sign does not turn with reverse
        # (e-manual). Reverse mirrors the servo-frame tick about the centre: 4096 - x.
        offset = found[Reg.HOMING_OFFSET]
        if abs(offset) > HOMING_OFFSET_SINGLE_TURN:
            offset = 0
        ticks = found[Reg.PRESENT_POSITION] - offset
        if (found[Reg.DRIVE_MODE] ^ want[Reg.DRIVE_MODE]) & DRIVE_REVERSE:
            ticks = TICKS_PER_REV - ticks
        return ticks + offset

    def _read_settings_reachable(self, name: str) -> dict[Reg, int]:
        try:
            return self.read_settings(name)
        except ServoTimeout:
            # It answered the ping: Status Return Level 0 (ping only) silences reads.
            self.bus.write_no_reply(self._j[name].cfg.id, Reg.STATUS_RETURN_LEVEL, 2)
            return self.read_settings(name)

    def _eeprom_diff(self, name: str, found: dict[Reg, int]) -> dict[Reg, int]:
        """The EEPROM values the configuration wants that differ from ``found``."""
        want = self.desired_eeprom(name, found[Reg.DRIVE_MODE])
        return {r: v for r, v in want.items() if found[r] != v}

    def _read_initial(self) -> None:
        delay = 0
        modes = set()
        for name, j in self._j.items():
            found = self.read_settings(name)
            j.torque = bool(found[Reg.TORQUE_ENABLE])
            delay = max(delay, found[Reg.RETURN_DELAY_TIME])
            modes.add(prof.TIME_BASED if found[Reg.DRIVE_MODE] & DRIVE_TIME_BASED
                      else prof.VELOCITY_BASED)
            self._rest_at(j, found[Reg.PRESENT_POSITION])
        self.bus.set_return_delay_us(2.0 * delay)  # the slowest servo sets the budget
        # Unapplied, the servos keep their Drive Mode, and the profile registers mean what
        # it says (a velocity written as a time-based t3 would be a far faster move).
        if len(modes) == 1:
            self.mode = modes.pop()
        else:
            self._mode_conflict = True

    def _check_mode(self) -> None:
        if self._mode_conflict:
            raise NeckError("the servos disagree on the profile mode (Drive Mode bit 2): "
                            "connect with apply=True (or `neck config --apply`) before moving")

    def _rest_at(self, j: Joint, ticks: int) -> None:
        j.motion = tr.Motion.rest(self.clock.now(), float(ticks))
