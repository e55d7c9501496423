"""``neck doctor``: check the port, the bus and the servos, and print a complete command that
fixes each problem. EEPROM settings that differ from the configuration fail, never warn
(``docs/design.md``, Command line: neck doctor).
"""

from __future__ import annotations

import os
import shlex

from neck_cli.common import need_port
from neck_cli.driver_session import head_config
from neck_cli.exits import EXIT_FAIL, EXIT_OK


class _Report:
    def __init__(self):
        self.failed = 0

    def ok(self, what: str, detail: str) -> None:
        print(f"[ OK ] {what}: {detail}")

    def warn(self, what: str, detail: str, fix: str, strict: bool) -> None:
        if strict:
            self.fail(what, detail, fix)
        else:
            print(f"[WARN] {what}: {detail}\n       fix: {fix}")

    def fail(self, what: str, detail: str, fix: str) -> None:
        self.failed += 1
        print(f"[FAIL] {what}: {detail}\n       fix: {fix}")


def _command(*words: str) -> str:
    """A command line to copy as written (every word shell-quoted)."""
    return " ".join(shlex.quote(w) for w in words)


def _apply_fix(url: str, config: str | None) -> str:
    """The fix for settings that differ from the configuration: a complete command, with
    the port and the file that doctor checked against, that leaves the head where it is."""
    words = ["neck", "config", "--apply", "--port", url, *(["--config", config] if config else [])]
    fix = (f"`{_command(*words)}` writes the configuration to the servos and exits; the head "
           "stays where it is (torque is off only while it writes, then as it was)")
    if not config:
        fix += ("; this is the built-in demo head's configuration: give your head file "
                "with --config, here and to neck doctor")
    return fix


def cmd_doctor(args) -> int:
    url = need_port(args)
    from neck_driver.bus import SDK_BAUDS, DynamixelBus
    from neck_driver.errors import NeckError, PortError, ServoTimeout
    cfg = head_config(args)
    record = (cfg.calibration or {}) if args.config else {}
    rep = _Report()
    try:
        bus = DynamixelBus.open(url, baud=cfg.bus.baud, latency_ms=cfg.bus.latency_ms,
                                retries=cfg.bus.retries)
    except PortError as e:
        rep.fail("port access", e.reason or "cannot open", str(e).split("fix: ")[-1])
        return EXIT_FAIL
    rep.ok("port access", f"{url} opened")
    port = bus.port
    if port.latency_source == "sysfs":
        if port.latency_ms > 2:
            dev = os.path.basename(os.path.realpath(url.replace("spy://", "")))
            rep.fail("latency timer", f"the USB adapter holds replies {port.latency_ms:g} ms",
                     f"echo 1 | sudo tee /sys/bus/usb-serial/devices/{dev}/latency_timer "
                     "(or a udev rule: ATTR{latency_timer}=\"1\")")
        else:
            rep.ok("latency timer", f"{port.latency_ms:g} ms")
    else:
        rep.ok("latency timer", f"none to read (not an FTDI ttyUSB); assuming "
                                f"[bus] latency_ms = {port.latency_ms:g}")
    ids = {n: cfg.joint(n).id for n in ("pan", "tilt")}
    try:
        found = {s.id: s for s in bus.scan(ids.values())}
        if len(found) < len(ids):
            others = [b for b in SDK_BAUDS if b != cfg.bus.baud]
            elsewhere = [s for s in bus.scan_bauds(others, ids.values()) if s.id not in found]
            if elsewhere:
                rep.fail("baud", ", ".join(f"ID {s.id} answers at {s.baud} bps"
                                           for s in elsewhere)
                         + f"; the configuration says {cfg.bus.baud}",
                         f"set [bus] baud in {args.config or 'your head file (--config)'}"
                         f", or move the servos to {cfg.bus.baud} bps: `"
                         + _command("neck", "calibrate", "setup", "--port", url,
                                    "--pan-id", str(ids["pan"]),
                                    "--tilt-id", str(ids["tilt"]),
                                    "--baud", str(cfg.bus.baud)) + "`")
            else:
                rep.fail("baud", f"no servo of IDs {sorted(ids.values())} answers at any "
                                 f"baud rate", "check power (the LED blinks at power-on), "
                                               "the cable and the adapter")
        else:
            rep.ok("baud", f"both servos answer at {cfg.bus.baud} bps")
        for name, sid in ids.items():
            j = cfg.joint(name)
            s = found.get(sid)
            if s is None:
                rep.fail(f"{name} servo", f"ID {sid} does not answer at {cfg.bus.baud} bps",
                         "check its cable and ID: `"
                         + _command("neck", "scan", "--port", url, "--all-bauds") + "`")
            elif s.model_number != j.model_number:
                rep.fail(f"{name} servo", f"ID {sid} is a {s.model}, the configuration "
                                          f"says {j.model}",
                         f"fix [{name}] model in {args.config or 'your head file (--config)'}"
                         ", or the ID assignment")
            else:
                rep.ok(f"{name} servo", f"ID {sid} {s.model}, firmware {s.firmware}")
        if not rep.failed:
            _doctor_servos(bus, cfg, rep, args.strict, _apply_fix(url, args.config),
                           _recorded_eeprom(record), url, args.config)
    except ServoTimeout as e:
        rep.fail("bus", str(e), "check the cable, power and baud rate")
    except NeckError as e:
        rep.fail("bus", str(e), "see the message")
    finally:
        bus.close()
    print("all checks passed" if not rep.failed else f"{rep.failed} check(s) failed")
    return EXIT_OK if not rep.failed else EXIT_FAIL


def _recorded_eeprom(record: dict) -> dict[str, dict]:
    """{joint: {Reg: value}} of the EEPROM values the file's calibration record implies and
    the configuration itself does not hold: the Homing Offset its zero step wrote."""
    from neck_driver.control_table import Reg

    out: dict[str, dict] = {}
    for name in ("pan", "tilt"):
        zero = (record.get(name) or {}).get("zero") or {}
        if isinstance(zero.get("homing_offset"), int):
            out[name] = {Reg.HOMING_OFFSET: zero["homing_offset"]}
    return out


def _doctor_servos(bus, cfg, rep: _Report, strict: bool, apply_fix: str,
                   recorded: dict[str, dict], url: str, config: str | None) -> None:
    from neck_driver.control_table import Reg
    from neck_driver.errors import decode_hardware_error
    from neck_driver.neck import Neck
    from neck_driver.units import voltage_volts
    neck = Neck(bus, cfg)
    for name, diff in neck.eeprom_differences().items():
        found = neck.read_settings(name)
        # The zero the calibration stored: a Homing Offset other than the record's puts the
        # joint's whole frame elsewhere, so the file's limits would be at other angles.
        zero = {r: (found[r], v) for r, v in recorded.get(name, {}).items() if found[r] != v}
        if diff:
            # Not a warning: until they are written, the servos enforce other limits than
            # the file's (a program that connects with apply=False, or another tool, sees
            # them), and the first connect writes EEPROM - an unexpected wear and pause.
            rep.fail(f"{name} EEPROM", ", ".join(f"{r.value} is {f}, the configuration wants {w}"
                                                 for r, (f, w) in diff.items()), apply_fix)
        if zero:
            sid = cfg.joint(name).id
            rep.fail(f"{name} zero", ", ".join(f"{r.value} is {f}, the file's calibration "
                                               f"record says {w}" for r, (f, w) in zero.items()),
                     "write the recorded value back (torque off: the head goes limp): `"
                     + _command("neck", "torque", "off", "--port", url, "--id", str(sid))
                     + "` then `" + _command("neck", "reg", "write", "--port", url, "--id",
                                             str(sid), "homing_offset",
                                             str(zero[Reg.HOMING_OFFSET][1]))
                     + "`; or calibrate the zero again: `"
                     + _command("neck", "calibrate", "zero", "--port", url,
                                *(["--config", config] if config else [])) + "`")
        if not diff and not zero:
            rep.ok(f"{name} EEPROM", "matches the configuration"
                   + (" and its calibration record" if recorded.get(name) else ""))
    for name in ("pan", "tilt"):
        sid = cfg.joint(name).id
        s = neck.read_settings(name)
        if s[Reg.STATUS_RETURN_LEVEL] != 2:
            rep.warn(f"{name} status return level", f"{s[Reg.STATUS_RETURN_LEVEL]}: writes "
                     "are not answered", "any connect sets it to 2 (a RAM setting, back to "
                     "the servo's default at power-on); now: " + apply_fix, strict)
        flags = s[Reg.HARDWARE_ERROR_STATUS]
        if flags:
            rep.fail(f"{name} alerts", f"ID {sid}: {', '.join(decode_hardware_error(flags))}; "
                     "torque is off until a reboot",
                     "remove the cause (a blocked joint, heat, the supply), then reboot it: `"
                     + _command("neck", "reboot", "--port", url, "--id", str(sid)) + "`")
        else:
            rep.ok(f"{name} alerts", "none")
        volts = voltage_volts(s[Reg.PRESENT_INPUT_VOLTAGE])
        lo = voltage_volts(s[Reg.MIN_VOLTAGE_LIMIT])
        hi = voltage_volts(s[Reg.MAX_VOLTAGE_LIMIT])
        if not lo <= volts <= hi:
            rep.fail(f"{name} voltage", f"{volts:.1f} V outside the servo's {lo:.1f}..{hi:.1f} V",
                     "check the power supply (XL430: 6.5-12 V, 11.1 V recommended; "
                     "XM430: 10-14.8 V, 12 V recommended)")
        else:
            rep.ok(f"{name} voltage", f"{volts:.1f} V")
        temp, limit = s[Reg.PRESENT_TEMPERATURE], s[Reg.TEMPERATURE_LIMIT]
        if temp >= limit - 10:
            rep.fail(f"{name} temperature", f"{temp} C, the limit is {limit} C",
                     "let it cool; lower the load or the duty cycle")
        else:
            rep.ok(f"{name} temperature", f"{temp} C (limit {limit} C)")

