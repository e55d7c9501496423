"""The servo-level commands a Dynamixel user reaches for: ``neck reg read|write`` (one
register by its snake_case name, with units and access checks), ``neck torque on|off``,
``neck reboot`` (clears a latched alert) and ``neck factory-reset`` (asks first). Contracts::

    neck reg read  --port URL --id N REGISTER [--baud BAUD] [--json]
    neck reg write --port URL --id N REGISTER VALUE [--baud BAUD] [--json]
    neck torque on|off --port URL [--id N]... [--config FILE] [--json]
    neck reboot        --port URL [--id N]... [--config FILE] [--json]
    neck factory-reset --port URL --id N [--all] [--baud BAUD] [--yes]

Bad input (an unknown register, a value out of its range, a read-only register) is exit 2
before anything is written; an EEPROM write to a servo with torque on is refused (exit 1).
"""

from __future__ import annotations

import argparse
import json
import math
import sys

from neck_cli.common import add_port_option, baud_arg, need_port, number_arg
from neck_cli.exits import EXIT_FAIL, EXIT_OK
from neck_cli.hints import command, port_words

_servo_id = number_arg(int, lambda v: 0 <= v <= 252, "ID {value} is outside 0..252")
_value = number_arg(int, lambda v: True, "")

# Register -> (unit of one step, its SI value per step, SI unit) for the registers that have
# a unit (e-manual); position registers also show degrees from the centre.
_POSITIONS = {"MIN_POSITION_LIMIT", "MAX_POSITION_LIMIT", "GOAL_POSITION", "PRESENT_POSITION",
              "POSITION_TRAJECTORY"}
_UNITS: dict[str, tuple[str, float, str]] = {
    **{n: ("tick", 360.0 / 4096, "deg") for n in (*_POSITIONS, "HOMING_OFFSET")},
    **{n: ("0.229 rpm", 0.229 * 2 * math.pi / 60, "rad/s")
       for n in ("VELOCITY_LIMIT", "GOAL_VELOCITY", "PRESENT_VELOCITY", "PROFILE_VELOCITY",
                 "VELOCITY_TRAJECTORY", "MOVING_THRESHOLD")},
    "PROFILE_ACCELERATION": ("214.577 rev/min^2", 214.577 * 2 * math.pi / 3600, "rad/s^2"),
    **{n: ("0.1 V", 0.1, "V")
       for n in ("MAX_VOLTAGE_LIMIT", "MIN_VOLTAGE_LIMIT", "PRESENT_INPUT_VOLTAGE")},
    **{n: ("C", 1.0, "C") for n in ("TEMPERATURE_LIMIT", "PRESENT_TEMPERATURE")},
    "RETURN_DELAY_TIME": ("2 us", 2.0, "us"),
    **{n: ("0.113 %", 0.113, "%") for n in ("PWM_LIMIT", "GOAL_PWM", "PRESENT_PWM")},
    **{n: ("2.69 mA", 2.69, "mA")
       for n in ("CURRENT_LIMIT", "GOAL_CURRENT", "PRESENT_CURRENT")},
    "PRESENT_LOAD": ("0.1 %", 0.1, "%"),
    "BUS_WATCHDOG": ("20 ms", 20.0, "ms"),
}


def register_names() -> list[str]:
    """Every register's name as the commands take it: snake_case, from the control table."""
    from neck_driver.control_table import Reg

    return [r.name.lower() for r in Reg]


def parse_register(text: str):
    """``Reg`` of a register name in any case (``present_position``, ``Present-Position``,
    ``"Present Position"``); ``LimitError`` (exit 2) naming the choices otherwise."""
    from neck_driver.control_table import Reg
    from neck_driver.errors import LimitError

    key = text.strip().upper().replace("-", "_").replace(" ", "_")
    try:
        return Reg[key]
    except KeyError:
        raise LimitError(f"no register {text!r}; choose one of {', '.join(register_names())}"
                         ) from None


def add_id_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--id", dest="ids", action="append", type=_servo_id, metavar="N",
                   help="servo ID (repeatable; default: both joints of --config)")
    p.add_argument("--config", metavar="FILE",
                   help="head configuration file whose joints' IDs and baud are used "
                        "(default: the built-in demo head, IDs 1 and 2)")


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "reg", help="read or write one register of a servo by name",
        description="Read or write one control-table register by its snake_case name "
                    "(present_position, homing_offset, ...; any case). Values are the "
                    "register's raw units; the unit and the SI value are shown. A read-only "
                    "register is refused, an EEPROM one is written only with torque off "
                    "(`neck torque off` first).")
    verbs = p.add_subparsers(dest="verb", metavar="read|write", required=True)
    for verb in ("read", "write"):
        v = verbs.add_parser(verb, help=f"{verb} one register",
                             description=f"{verb.capitalize()} REGISTER of servo --id N.")
        add_port_option(v)
        v.add_argument("--id", type=_servo_id, required=True, metavar="N", help="servo ID")
        v.add_argument("--baud", type=baud_arg, default=1_000_000,
                       help="baud rate (default 1000000)")
        v.add_argument("register", metavar="REGISTER",
                       help="register name, e.g. present_position (`neck reg read --help` "
                            "lists them: " + ", ".join(register_names()) + ")")
        if verb == "write":
            v.add_argument("value", metavar="VALUE", type=_value,
                           help="the raw value (an integer in the register's units)")
        v.add_argument("--json", action="store_true", help="print a JSON object")
        v.set_defaults(func=cmd_reg, _parser=v)

    p = subparsers.add_parser(
        "torque", help="switch torque on (holding where the horn is) or off",
        description="Torque on holds the present position (Goal Position := Present "
                    "Position first, so nothing jumps); torque off lets the joint go limp.")
    p.add_argument("state", choices=("on", "off"), help="on or off")
    add_port_option(p)
    add_id_options(p)
    p.add_argument("--json", action="store_true", help="print a JSON object")
    p.set_defaults(func=cmd_torque, _parser=p)

    p = subparsers.add_parser(
        "reboot", help="reboot servos: clears a latched alert (overload, ...)",
        description="Reboot each servo and wait until it answers again; a latched alert "
                    "(overload, overheating, ...) is cleared and torque is off afterwards. "
                    "Remove the cause first.")
    add_port_option(p)
    add_id_options(p)
    p.add_argument("--json", action="store_true", help="print a JSON object")
    p.set_defaults(func=cmd_reboot, _parser=p)

    p = subparsers.add_parser(
        "factory-reset", help="reset a servo's EEPROM to its factory settings (asks)",
        description="Factory Reset of one servo: every setting back to the factory's, except "
                    "its ID and baud rate (unless --all: then ID 1 at 57600 bps). Asks "
                    "first; --yes answers yes.")
    add_port_option(p)
    p.add_argument("--id", type=_servo_id, required=True, metavar="N", help="servo ID")
    p.add_argument("--baud", type=baud_arg, default=1_000_000,
                   help="baud rate (default 1000000)")
    p.add_argument("--all", action="store_true",
                   help="reset the ID (to 1) and the baud rate (to 57600) too")
    p.add_argument("--yes", action="store_true", help="do not ask")
    p.set_defaults(func=cmd_factory_reset, _parser=p)


def _err(cmd: str, message: str) -> None:
    print(f"neck {cmd}: {message}", file=sys.stderr)


# -- reg --------------------------------------------------------------------------------------

def describe(reg, value: int) -> dict:
    """The raw value with its unit and SI value (None for a register without a unit)."""
    from neck_driver.control_table import BAUD_CODES, Reg

    out: dict = {"register": reg.name.lower(), "name": reg.value, "value": value,
                 "unit": None, "si": None, "si_unit": None}
    if reg is Reg.BAUD_RATE:
        bps = {code: b for b, code in BAUD_CODES.items()}.get(value)
        out.update(unit="code", si=bps, si_unit="bps")
    elif reg.name in _UNITS:
        unit, per, si_unit = _UNITS[reg.name]
        centre = 2048 if reg.name in _POSITIONS else 0
        out.update(unit=unit, si=round((value - centre) * per, 6), si_unit=si_unit)
    return out


def _text(d: dict) -> str:
    if d["si"] is None:
        return f"{d['register']} = {d['value']}"
    where = " from the centre" if d["si_unit"] == "deg" and d["register"] != "homing_offset" \
        else ""
    return (f"{d['register']} = {d['value']} ({d['unit']} units) = {d['si']:g} "
            f"{d['si_unit']}{where}")


def cmd_reg(args) -> int:
    from neck_driver.bus import DynamixelBus
    from neck_driver.control_table import Reg
    from neck_driver.errors import LimitError

    url = need_port(args)
    reg = parse_register(args.register)     # exit 2 before the port is opened
    with DynamixelBus.open(url, baud=args.baud) as bus:
        table = bus.table(args.id)          # pings it: the model decides the table
        if reg not in table:
            raise LimitError(f"the {table.model.name} at ID {args.id} has no "
                             f"{reg.name.lower()}", servo_id=args.id)
        r = table[reg]
        if args.verb == "write":
            if not r.writable:
                raise LimitError(f"{reg.name.lower()} is read-only", servo_id=args.id)
            if not r.in_range(args.value):
                raise LimitError(f"{reg.name.lower()} {args.value} is outside its range "
                                 f"{r.minimum}..{r.maximum}", servo_id=args.id,
                                 value=args.value, allowed=(r.minimum, r.maximum))
            if r.eeprom and bus.read(args.id, Reg.TORQUE_ENABLE):
                _err("reg", f"{reg.name.lower()} is an EEPROM register and the servo at ID "
                            f"{args.id} has torque on, which locks EEPROM; nothing was "
                            "written. Turn it off first: "
                            + command("neck", "torque", "off", *port_words(args),
                                      "--id", str(args.id)))
                return EXIT_FAIL
            bus.write(args.id, reg, args.value)
            if reg is Reg.ID:
                bus.servos.pop(args.id, None)
                value = bus.read(args.value, reg)
            elif reg is Reg.BAUD_RATE:
                value = args.value   # it answers at the new rate only: nothing to read back
            else:
                value = bus.read(args.id, reg)
        else:
            value = bus.read(args.id, reg)
    d = {"id": args.id, "address": r.address, "size": r.size, "eeprom": r.eeprom,
         "writable": r.writable, **describe(reg, value)}
    print(json.dumps(d) if args.json else _text(d))
    return EXIT_OK


# -- torque, reboot -----------------------------------------------------------------------------

def _ids_and_bus(args):
    """The IDs (``--id`` or the head file's joints) and the opened bus."""
    from neck_driver.bus import DynamixelBus
    from neck_driver.config import default_config, load_config

    cfg = load_config(args.config) if args.config else default_config()
    ids = args.ids or [cfg.pan.id, cfg.tilt.id]
    bus = DynamixelBus.open(need_port(args), baud=cfg.bus.baud, latency_ms=cfg.bus.latency_ms,
                            retries=cfg.bus.retries)
    return ids, bus


def cmd_torque(args) -> int:
    from neck_driver.control_table import Reg
    from neck_driver.errors import ServoError

    ids, bus = _ids_and_bus(args)
    on = args.state == "on"
    with bus:
        for sid in ids:
            bus.ping(sid)
        for sid in ids:
            if on:
                present = bus.read(sid, Reg.PRESENT_POSITION)
                try:
                    bus.write(sid, Reg.GOAL_POSITION, present)
                except ServoError:
                    pass  # outside its limits (Data Limit): the servo holds present anyway
            bus.write(sid, Reg.TORQUE_ENABLE, int(on))
        found = {sid: bool(bus.read(sid, Reg.TORQUE_ENABLE)) for sid in ids}
    if args.json:
        print(json.dumps({"torque": {str(k): v for k, v in found.items()}}))
    else:
        for sid, v in found.items():
            print(f"ID {sid}: torque {'on, holding where it is' if v else 'off (limp)'}")
    return EXIT_OK if all(v == on for v in found.values()) else EXIT_FAIL


REBOOT_TIMEOUT_S = 2.0


def cmd_reboot(args) -> int:
    from neck_driver.errors import CorruptPacket, ServoTimeout, decode_hardware_error

    ids, bus = _ids_and_bus(args)
    cleared = {}
    with bus:
        for sid in ids:
            bus.ping(sid)
            flags = bus.hardware_error(sid)
            try:
                bus.reboot(sid)
            except (ServoTimeout, CorruptPacket):
                pass  # the status was lost, not necessarily the reboot: wait_for tells
            bus.wait_for(sid, REBOOT_TIMEOUT_S, bus.clock)
            cleared[sid] = {"flags": flags, "alerts": list(decode_hardware_error(flags)),
                            "now": bus.hardware_error(sid)}
    if args.json:
        print(json.dumps({"rebooted": {str(k): v for k, v in cleared.items()}}))
    else:
        for sid, c in cleared.items():
            what = f"cleared {', '.join(c['alerts'])}" if c["alerts"] else "no alert was latched"
            print(f"ID {sid}: rebooted ({what}); torque is off")
    return EXIT_OK if not any(c["now"] for c in cleared.values()) else EXIT_FAIL


def cmd_factory_reset(args) -> int:
    from neck_driver.bus import DynamixelBus

    url = need_port(args)
    keeps = "everything, its ID and baud rate too (ID 1, 57600 bps)" if args.all else \
        "every setting but its ID and baud rate"
    if not args.yes:
        try:
            answer = input(f"Factory Reset of the servo at ID {args.id} on {url}: {keeps} "
                           "goes back to the factory's (limits, offsets, modes). Go on? [y/N] ")
        except EOFError:
            answer = ""
        if answer.strip().lower() not in ("y", "yes"):
            _err("factory-reset", "not reset (answer y to go on, or pass --yes)")
            return EXIT_FAIL
    with DynamixelBus.open(url, baud=args.baud) as bus:
        bus.ping(args.id)
        bus.factory_reset(args.id, 0xFF if args.all else 0x02)
        if not args.all:
            bus.wait_for(args.id, REBOOT_TIMEOUT_S, bus.clock)
    print(f"ID {args.id}: factory settings restored ({keeps})"
          + ("; find it again with `neck scan --all-bauds`" if args.all else ""))
    return EXIT_OK
