"""Step 1, ``setup``: from servos at factory settings to two servos with their IDs, the baud,
Return Delay 0 and Position mode, each verified by reading back. A servo is changed only
after its own confirmation, and no two servos ever share an ID and a baud on the line
(``docs/design.md``, Calibration: setup).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from itertools import permutations

from neck_driver import protocol as p
from neck_driver.bus import SDK_BAUDS, DynamixelBus
from neck_driver.clock import Clock
from neck_driver.config import JOINTS
from neck_driver.control_table import BAUD_CODES, MODE_POSITION, MODELS, Reg
from neck_driver.errors import CorruptPacket, LimitError, ModelMismatch, ServoTimeout

from .errors import Aborted, CalibrationError
from .interaction import Interaction, Progress
from .servo_io import ServoIO

STEP = "setup"
FASTEST_FIRST = tuple(sorted(SDK_BAUDS, reverse=True))
FIND_ATTEMPTS = 3           # "connect only one servo" retries before giving up


@dataclass(frozen=True)
class FoundServo:
    """A servo that answered a ping. ``answers`` > 1: several servos share this ID and baud
    (their replies collide on a real line, or arrive twice on the emulator)."""

    id: int
    model_number: int
    firmware: int
    baud: int
    answers: int = 1

    @property
    def model(self) -> str | None:
        m = MODELS.get(self.model_number)
        return m.name if m else None

    @property
    def shared(self) -> bool:
        return self.answers != 1

    def describe(self) -> str:
        model = self.model or f"model number {self.model_number}"
        return f"{model} (firmware {self.firmware}) at ID {self.id}, {self.baud} bps"


@dataclass
class SetupResult:
    """The two servos after setup, and what changed on each ({what: (before, after)})."""

    servos: dict[str, FoundServo]
    baud: int
    changes: dict[str, dict[str, tuple[int, int]]] = field(default_factory=dict)
    mode: str = "distinct"       # or "one at a time"

    def record(self) -> dict:
        out: dict = {"baud": self.baud, "mode": self.mode}
        for name, s in self.servos.items():
            out[name] = {"id": s.id, "model": s.model, "model_number": s.model_number,
                         "firmware": s.firmware,
                         "changes": {k: list(v) for k, v in self.changes.get(name, {}).items()}}
        return out


# -- finding -------------------------------------------------------------------------------

def find_servos(bus: DynamixelBus, ia: Interaction | None = None, *,
                bauds: Iterable[int] = FASTEST_FIRST) -> list[FoundServo]:
    """Every servo answering at any of ``bauds`` (a broadcast ping per baud, fastest first,
    per-ID fallback when replies collide). The port returns to its baud afterwards."""
    original = bus.baud
    found: list[FoundServo] = []
    bauds = tuple(bauds)
    try:
        for k, baud in enumerate(bauds):
            if ia is not None:
                ia.report(Progress(STEP, f"looking for servos at {baud} bps",
                                   fraction=k / len(bauds)))
            if not bus.change_baud(baud):
                continue
            for info in bus.scan():
                n = bus.count_answers(info.id)
                found.append(FoundServo(info.id, info.model_number, info.firmware, baud,
                                        max(n, 1)))
    finally:
        bus.change_baud(original)
    return found


def check_models(found: Sequence[FoundServo], models: Sequence[str] | None = None) -> None:
    """``ModelMismatch`` for a servo that is not a supported (or an allowed) model."""
    allowed = {m.lower() for m in models} if models else {m.name for m in MODELS.values()}
    for s in found:
        if s.model not in allowed:
            raise ModelMismatch(f"the servo at ID {s.id} ({s.baud} bps) is "
                                f"{s.model or f'model number {s.model_number}'}; expected "
                                f"{' or '.join(sorted(allowed))}", servo_id=s.id,
                                expected=None, found=s.model_number)


# -- assigning -------------------------------------------------------------------------------

def _free_id(used: set[int]) -> int:
    return next(i for i in range(p.MAX_ID, 0, -1) if i not in used)


def plan_assignment(current: dict[str, tuple[int, int]], wanted: dict[str, tuple[int, int]]
                    ) -> list[tuple[str, str, int]]:
    """Ordered ("joint", "id" | "baud", value) writes taking every servo from its current
    (id, baud) to the wanted one, such that no two servos ever share an (id, baud)."""
    def attempt(state: dict[str, tuple[int, int]]) -> list[tuple[str, str, int]] | None:
        for order in permutations(state):
            s = dict(state)
            ops: list[tuple[str, str, int]] = []
            for k in order:
                for what in ("id", "baud"):
                    i, b = s[k]
                    new = (wanted[k][0], b) if what == "id" else (i, wanted[k][1])
                    if new == s[k]:
                        continue
                    if any(s[o] == new for o in s if o != k):
                        break
                    ops.append((k, what, new[0] if what == "id" else new[1]))
                    s[k] = new
                else:
                    continue
                break
            else:
                return ops
        return None

    ops = attempt(current)
    if ops is not None:
        return ops
    # A swap: park the first servo on an ID nobody uses or wants, then plan again.
    first = next(iter(current))
    used = {i for i, _ in current.values()} | {i for i, _ in wanted.values()}
    temp = _free_id(used)
    state = dict(current)
    state[first] = (temp, current[first][1])
    rest = attempt(state)
    if rest is None:  # cannot happen with distinct wanted IDs; keep the error honest
        raise CalibrationError("no collision-free order to assign the IDs", step=STEP)
    return [(first, "id", temp)] + rest


def _prepare(io: ServoIO) -> dict[str, tuple[int, int]]:
    """Status Return Level 2, torque off, Return Delay 0, Position mode (EEPROM verified)."""
    changes = {}
    try:
        level = io.read(Reg.STATUS_RETURN_LEVEL)
    except ServoTimeout:
        level = 0   # level 0 answers pings only (e-manual, Status Return Level 68)
    if level != 2:
        io.bus.write_no_reply(io.id, Reg.STATUS_RETURN_LEVEL, 2)
        changes["status_return_level"] = (level, 2)
    want = {Reg.RETURN_DELAY_TIME: 0, Reg.OPERATING_MODE: MODE_POSITION}
    now = {r: io.read(r) for r in want}
    diff = {r: v for r, v in want.items() if now[r] != v}
    if io.torque_enabled():
        io.torque_off()
    io.write_eeprom(diff)
    for r, v in diff.items():
        changes[r.name.lower()] = (now[r], v)
    return changes


def _apply_plan(bus: DynamixelBus, clock: Clock, servos: dict[str, FoundServo],
                ops: list[tuple[str, str, int]]) -> dict[str, dict[str, tuple[int, int]]]:
    state = {k: (s.id, s.baud) for k, s in servos.items()}
    changes: dict[str, dict[str, tuple[int, int]]] = {k: {} for k in servos}
    for k in servos:  # settings first, at the servos' own IDs and bauds
        i, b = state[k]
        bus.change_baud(b)
        changes[k].update(_prepare(ServoIO(bus, i, clock, k)))
    for k, what, value in ops:
        i, b = state[k]
        bus.change_baud(b)
        if what == "id":
            # EEPROM: torque is off since _prepare. The status comes from the old ID.
            bus.write(i, Reg.ID, value)
            bus.servos.pop(i, None)
            state[k] = (value, b)
        else:
            bus.set_baud(i, value)   # the status comes at the old rate
            state[k] = (i, value)
        bus.change_baud(state[k][1])
        bus.wait_for(state[k][0], 1.0, clock)
        first = changes[k].get(what, (servos[k].id if what == "id" else servos[k].baud,))[0]
        changes[k][what] = (first, value)
    return changes


def _verify(bus: DynamixelBus, clock: Clock, ids: dict[str, int], baud: int,
            models: dict[str, int]) -> dict[str, FoundServo]:
    bus.change_baud(baud)
    out = {}
    for name, sid in ids.items():
        try:
            info = bus.wait_for(sid, 1.0, clock)
        except (ServoTimeout, CorruptPacket) as e:
            raise CalibrationError(f"the {name} servo does not answer as ID {sid} at {baud} bps "
                                   f"after setup", step=STEP, joint=name, servo_id=sid) from e
        if models.get(name) is not None and info.model_number != models[name]:
            raise ModelMismatch(f"ID {sid} answers as model number {info.model_number}, "
                                f"expected {models[name]}", servo_id=sid,
                                expected=models[name], found=info.model_number)
        io = ServoIO(bus, sid, clock, name)
        got = {Reg.ID: io.read(Reg.ID), Reg.BAUD_RATE: io.read(Reg.BAUD_RATE),
               Reg.RETURN_DELAY_TIME: io.read(Reg.RETURN_DELAY_TIME),
               Reg.OPERATING_MODE: io.read(Reg.OPERATING_MODE)}
        want = {Reg.ID: sid, Reg.BAUD_RATE: BAUD_CODES[baud], Reg.RETURN_DELAY_TIME: 0,
                Reg.OPERATING_MODE: MODE_POSITION}
        bad = [f"{r.value} = {got[r]} (wanted {v})" for r, v in want.items() if got[r] != v]
        if bad:
            raise CalibrationError(f"the {name} servo (ID {sid}) reads back " + ", ".join(bad),
                                   step=STEP, joint=name, servo_id=sid)
        if bus.count_answers(sid) > 1:
            raise CalibrationError(f"several servos answer as ID {sid} at {baud} bps",
                                   step=STEP, joint=name, servo_id=sid)
        out[name] = FoundServo(sid, info.model_number, info.firmware, baud)
    bus.set_return_delay_us(0.0)
    return out


# -- the procedure --------------------------------------------------------------------------

def setup_servos(bus: DynamixelBus, ia: Interaction, clock: Clock, *, pan_id: int = 1,
                 tilt_id: int = 2, baud: int = 1_000_000, models: Sequence[str] | None = None,
                 bauds: Iterable[int] = FASTEST_FIRST) -> SetupResult:
    """Find the servos, confirm, assign IDs and baud, Return Delay 0, Position mode; verify.

    Leaves the port at ``baud``. Raises ``Aborted`` on a "no", ``ModelMismatch`` for a
    servo of another model, ``CalibrationError`` when the servos found do not allow it.
    """
    for name, sid in (("pan", pan_id), ("tilt", tilt_id)):
        if not 0 <= sid <= p.MAX_ID or sid == p.BROADCAST_ID:
            raise LimitError(f"{name} ID {sid} outside 0..{p.MAX_ID}", value=sid,
                             allowed=(0, p.MAX_ID))
    if pan_id == tilt_id:
        raise LimitError(f"pan and tilt need different IDs, both are {pan_id}", value=tilt_id)
    if baud not in BAUD_CODES or baud not in SDK_BAUDS:
        raise LimitError(f"baud must be one of {', '.join(map(str, SDK_BAUDS))}, got {baud}",
                         value=baud)
    bauds = tuple(bauds)
    wanted_ids = {"pan": pan_id, "tilt": tilt_id}
    found = find_servos(bus, ia, bauds=bauds)
    if not found:
        raise CalibrationError(f"no servo answers at any baud rate ({', '.join(map(str, bauds))}"
                               f" bps): check power (the LED blinks at power-on), the cable and "
                               f"the port", step=STEP)
    check_models(found, models)
    if len(found) > 2:
        raise CalibrationError(f"{len(found)} servos answer: "
                               + "; ".join(s.describe() for s in found)
                               + ". Connect only the two of the head", step=STEP)
    if len(found) == 2 and not any(s.shared for s in found):
        result = setup_found(bus, ia, clock, found, wanted_ids, baud)
        if result is not None:
            return result
    return _setup_one_at_a_time(bus, ia, clock, found, wanted_ids, baud, models, bauds)


def setup_found(bus, ia, clock, found, wanted_ids, baud) -> SetupResult | None:
    by_id = {s.id: s for s in found}
    if set(by_id) == set(wanted_ids.values()):
        servos = {name: by_id[sid] for name, sid in wanted_ids.items()}
    else:
        lo, hi = sorted(found, key=lambda s: (s.id, s.baud))
        servos = {"pan": lo, "tilt": hi}
    question = ("Two servos answer. Set up " + " and ".join(
        f"the {servos[n].describe()} as {n} (ID {wanted_ids[n]})" for n in JOINTS)
        + f", both at {baud} bps with Return Delay 0 and Position mode?")
    if not ia.confirm(question):
        if ia.confirm("Set the servos up one at a time instead (you will connect each alone)?"):
            return None
        raise Aborted("setup declined; no servo was changed", step=STEP)
    ops = plan_assignment({n: (s.id, s.baud) for n, s in servos.items()},
                          {n: (wanted_ids[n], baud) for n in JOINTS})
    ia.report(Progress(STEP, "writing IDs, baud, Return Delay and Operating Mode"))
    changes = _apply_plan(bus, clock, servos, ops)
    verified = _verify(bus, clock, wanted_ids, baud,
                       {n: s.model_number for n, s in servos.items()})
    ia.report(Progress(STEP, "both servos verified", fraction=1.0))
    return SetupResult(verified, baud, changes, "distinct")


def _setup_one_at_a_time(bus, ia, clock, found, wanted_ids, baud, models, bauds) -> SetupResult:
    if any(s.shared for s in found):
        ia.report(Progress(STEP, "several servos answer with the same ID: setting them up one "
                                 "at a time"))
    done: dict[str, FoundServo] = {}
    changes: dict[str, dict[str, tuple[int, int]]] = {}
    for name in JOINTS:
        servo = _one_servo(bus, ia, name, models, bauds)
        target = (wanted_ids[name], baud)
        if not ia.confirm(f"Make the {servo.describe()} the {name} servo: ID {target[0]}, "
                          f"{baud} bps, Return Delay 0, Position mode?"):
            raise Aborted(f"setup of the {name} servo declined; it was not changed"
                          + (" (the pan servo is already set up)" if done else ""), step=STEP,
                          joint=name)
        ops = plan_assignment({name: (servo.id, servo.baud)}, {name: target})
        changes[name] = _apply_plan(bus, clock, {name: servo}, ops)[name]
        done[name] = servo
        ia.report(Progress(STEP, f"{name} servo set up as ID {target[0]} at {baud} bps",
                           joint=name))
    if not ia.confirm("Now connect both servos to the bus. Ready?", observation=True):
        raise Aborted("both servos are set up but were not checked together", step=STEP)
    verified = _verify(bus, clock, wanted_ids, baud, {n: s.model_number for n, s in done.items()})
    ia.report(Progress(STEP, "both servos verified", fraction=1.0))
    return SetupResult(verified, baud, changes, "one at a time")


def _one_servo(bus, ia, name, models, bauds) -> FoundServo:
    other = "tilt" if name == "pan" else "pan"
    question = (f"Connect ONLY the {name} servo to the bus (unplug the {other} servo), "
                f"with power on. Ready?")
    for _ in range(FIND_ATTEMPTS):
        if not ia.confirm(question, observation=True):
            raise Aborted(f"setup stopped before the {name} servo", step=STEP, joint=name)
        found = find_servos(bus, ia, bauds=bauds)
        check_models(found, models)
        if len(found) == 1 and not found[0].shared:
            return found[0]
        what = "no servo answers" if not found else (
            "several servos answer" + (" with the same ID" if any(s.shared for s in found)
                                       else ""))
        question = f"{what.capitalize()}. Connect ONLY the {name} servo, with power on. Retry?"
    raise CalibrationError(f"could not find the {name} servo alone on the bus after "
                           f"{FIND_ATTEMPTS} tries", step=STEP, joint=name)
