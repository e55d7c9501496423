"""The driver commands' parsers, and ``neck scan``, ``look`` and ``monitor`` (``doctor`` and
``config`` are ``driver_doctor`` and ``driver_config``). Contracts::

    neck scan    --port URL [--baud BAUD | --all-bauds] [--json]
    neck look    --port URL [--pan A] [--tilt A] [--deg] [--velocity V | --duration S]
                 [--config FILE] [--wait] [--recover] [--json]
    neck monitor --port URL [--config FILE] [--once] [--json] [--record PATH]
    neck doctor  --port URL [--config FILE] [--strict]
    neck config  --default | --check FILE | --apply --port URL [--config FILE]

Bad input is checked before the port is opened: nothing moves on it (exit 2).
"""

from __future__ import annotations

import argparse
import json
import math
import sys

from neck_cli.common import add_port_option, baud_arg, connect_neck, need_port
from neck_cli.driver_config import cmd_config
from neck_cli.driver_doctor import cmd_doctor
from neck_cli.driver_session import err, head_config
from neck_cli.exits import EXIT_FAIL, EXIT_OK
from neck_cli.hints import reboot_hint
from neck_cli.signals import finish, note


def _add_config(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", metavar="FILE",
                   help="head configuration file (default: the built-in demo head)")


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("scan", help="find the servos on a bus",
                              description="Ping every ID (broadcast, then one by one if "
                                          "needed) and list the servos that answer.")
    add_port_option(p)
    g = p.add_mutually_exclusive_group()
    g.add_argument("--baud", type=baud_arg, default=1_000_000, help="baud rate (default 1000000)")
    g.add_argument("--all-bauds", action="store_true", help="try every baud rate")
    p.add_argument("--json", action="store_true", help="print a JSON list")
    p.set_defaults(func=cmd_scan, _parser=p)

    p = subparsers.add_parser(
        "look", help="move the head to a pan/tilt pose",
        description="Move the head: pan + left, tilt + up, in radians (or degrees with "
                    "--deg). A joint not given keeps its present position. With --wait "
                    "the command returns once the head is still and fails (exit 1) when a "
                    "joint stopped short of its goal; Ctrl-C, SIGTERM or SIGHUP then stop "
                    "the head where it is.")
    add_port_option(p)
    p.add_argument("--pan", metavar="ANGLE",
                   help="pan target (rad, or deg with --deg; + left); default: where it is")
    p.add_argument("--tilt", metavar="ANGLE",
                   help="tilt target (rad, or deg with --deg; + up); default: where it is")
    p.add_argument("--deg", action="store_true",
                   help="--pan, --tilt and --velocity are in degrees (and deg/s)")
    speed = p.add_mutually_exclusive_group()
    speed.add_argument("--velocity", metavar="V",
                       help="peak speed of the longer move, rad/s (deg/s with --deg); "
                            "default and maximum: the head file's max_velocity")
    speed.add_argument("--duration", metavar="S",
                       help="seconds the move should take (both joints arrive together)")
    _add_config(p)
    p.add_argument("--wait", action="store_true",
                   help="return when the head is still; print its state; exit 1 if a joint "
                        "stopped short of its goal (an obstacle, a hard stop, an alert)")
    p.add_argument("--recover", action="store_true",
                   help="first reboot a servo with a latched alert (overload, ...), which "
                        "clears it, then move")
    p.add_argument("--json", action="store_true", help="print JSON instead of text")
    p.set_defaults(func=cmd_look, _parser=p)

    p = subparsers.add_parser("monitor", help="show the live state of the head",
                              description="Positions, velocities, load, temperature, "
                                          "voltage and alerts, about 10 times a second.")
    add_port_option(p)
    _add_config(p)
    p.add_argument("--once", action="store_true", help="print one reading and exit")
    p.add_argument("--json", action="store_true", help="print JSON (one object a line)")
    from neck_cli.capture import add_capture_options

    add_capture_options(p, view=False)
    p.set_defaults(func=cmd_monitor, _parser=p)

    p = subparsers.add_parser("doctor", help="diagnose the port, the bus and the servos",
                              description="Check port access, latency timer, baud, the "
                                          "servos, their EEPROM settings, alerts, voltage "
                                          "and temperature; say how to fix each problem.")
    add_port_option(p)
    _add_config(p)
    p.add_argument("--strict", action="store_true",
                   help="also fail on warnings (a Status Return Level other than 2, which "
                        "any connect resets); EEPROM settings that differ from the "
                        "configuration always fail")
    p.set_defaults(func=cmd_doctor, _parser=p)

    p = subparsers.add_parser(
        "config", help="print, check or apply a head configuration file",
        description="Print the demo head's file, validate a file, or apply one to the "
                    "servos: --apply connects to --port, writes the EEPROM settings that "
                    "differ from the configuration (torque off only while writing, read "
                    "back to verify) and exits with the head where it was: a joint with "
                    "torque on gets it back holding its present position; one with torque "
                    "on outside the file's range is refused (exit 1) and nothing is "
                    "written.")
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--default", action="store_true", help="print the demo head's file")
    g.add_argument("--check", metavar="FILE", help="validate FILE")
    g.add_argument("--apply", action="store_true",
                   help="write the configuration (--config, default the demo head) to the "
                        "servos on --port; nothing moves")
    p.add_argument("--port", metavar="URL",
                   help="with --apply: serial device or pyserial URL (default: $NECK_PORT)")
    p.add_argument("--config", metavar="FILE",
                   help="with --apply: head configuration file (default: the built-in demo "
                        "head)")
    p.set_defaults(func=cmd_config, _parser=p)


# -- the head's state as JSON and text ----------------------------------------------------------

def joint_json(js) -> dict:
    return {"position": js.position, "position_deg": math.degrees(js.position),
            "velocity": js.velocity, "moving": js.moving, "load": js.load,
            "temperature": js.temperature, "voltage": js.voltage,
            "hardware_error": js.hardware_error, "alerts": list(js.alerts), "ticks": js.ticks}


def state_json(st) -> dict:
    return {"timestamp": st.timestamp, "pan": joint_json(st.pan), "tilt": joint_json(st.tilt)}


def _state_lines(st) -> list[str]:
    out = []
    for name in ("pan", "tilt"):
        j = st.joint(name)
        alerts = ", ".join(j.alerts) if j.hardware_error else "ok"
        out.append(f"{name:<4} {j.position:+7.3f} rad {math.degrees(j.position):+7.1f} deg  "
                   f"vel {j.velocity:+6.2f} rad/s  load {100 * j.load:+6.1f} %  "
                   f"{j.temperature:4.0f} C  {j.voltage:5.1f} V  "
                   f"{'moving' if j.moving else 'still '}  {alerts}")
    return out


class _Progress:
    """A progress line on ``stream``: rewritten in place on a terminal, a line each else."""

    def __init__(self, stream):
        self.stream = stream
        self.tty = bool(getattr(stream, "isatty", lambda: False)())
        self.shown = False

    def __call__(self, text: str) -> None:
        if self.tty:
            self.stream.write("\r" + text + "\x1b[K")
            self.shown = True
        else:
            self.stream.write(text + "\n")
        self.stream.flush()

    def end(self) -> None:
        if self.shown:
            self.stream.write("\r\x1b[K")
            self.stream.flush()
            self.shown = False


# -- scan ---------------------------------------------------------------------------------------

def cmd_scan(args) -> int:
    url = need_port(args)
    from neck_driver.bus import DynamixelBus
    with DynamixelBus.open(url, baud=args.baud) as bus:
        if args.all_bauds:
            show = _Progress(sys.stderr)
            try:
                found = bus.scan_bauds(progress=lambda k, n, b: show(
                    f"scanning at {b} bps ({k + 1}/{n}) ..."))
            finally:
                show.end()
        else:
            found = bus.scan()
    rows = [{"id": s.id, "model": s.model, "model_number": s.model_number,
             "firmware": s.firmware, "baud": s.baud} for s in found]
    if args.json:
        print(json.dumps(rows))
    elif rows:
        print(f"{'ID':>3}  {'MODEL':<12} {'NUMBER':>6}  {'FW':>3}  BAUD")
        for r in rows:
            print(f"{r['id']:>3}  {r['model']:<12} {r['model_number']:>6}  "
                  f"{r['firmware']:>3}  {r['baud']}")
    if not rows:
        where = "at any baud rate" if args.all_bauds else f"at {args.baud} bps"
        err("scan", f"no servo answered on {url} {where}; check power and cable"
             + ("" if args.all_bauds else ", or try --all-bauds"))
        return EXIT_FAIL
    return EXIT_OK


# -- look ---------------------------------------------------------------------------------------

ARRIVED_RAD = 0.01      # within this of its goal a joint has arrived (about 6 ticks)
PUSHING_LOAD = 0.5      # a joint short of its goal at this load is pushing against something


def _angle(name: str, text: str | None, deg: bool, lo: float, hi: float) -> float | None:
    """``--pan``/``--tilt`` in radians, None when not given; ``LimitError`` (exit 2) for a
    text that is not a number inside the joint's range."""
    from neck_driver.errors import LimitError
    if text is None:
        return None
    try:
        value = float(text)
    except (TypeError, ValueError):  # argparse hands ``--pan=--`` over as [] (CPython 3.11)
        value = None
    rad = None if value is None else (math.radians(value) if deg else value)
    if rad is None or not math.isfinite(rad) or not lo <= rad <= hi:
        unit, a, b = ("degrees", math.degrees(lo), math.degrees(hi)) if deg else \
            ("radians", lo, hi)
        raise LimitError(f"--{name} {text!r} must be a number of {unit} in the {name} range "
                         f"[{a:g}, {b:g}]", joint=name, value=value, allowed=(a, b))
    return rad


def _positive(flag: str, text: str | None, scale: float = 1.0) -> float | None:
    from neck_driver.errors import LimitError
    if text is None:
        return None
    try:
        value = float(text)
    except (TypeError, ValueError):
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise LimitError(f"{flag} {text!r} must be a positive number", value=None)
    return value * scale


def stopped_short(st, goals: dict[str, float]) -> list[dict]:
    """The joints of ``st`` that came to rest away from their goals, with why: an alert,
    or pushing (load at or above PUSHING_LOAD: a hard stop or an obstacle)."""
    out = []
    for name, goal in goals.items():
        j = st.joint(name)
        if abs(j.position - goal) <= ARRIVED_RAD and not j.hardware_error:
            continue
        if j.hardware_error:
            why = f"alert: {', '.join(j.alerts)} (torque is off)"
        elif abs(j.load) >= PUSHING_LOAD:
            why = (f"pushing at {100 * abs(j.load):.0f} % load: a hard stop or an obstacle "
                   "is in the way")
        else:
            why = f"held short at {100 * abs(j.load):.0f} % load"
        out.append({"joint": name, "position": j.position, "goal": goal,
                    "load": j.load, "hardware_error": j.hardware_error, "reason": why})
    return out


def cmd_look(args) -> int:
    url = need_port(args)
    cfg = head_config(args)
    if args.pan is None and args.tilt is None:
        args._parser.error("give --pan, --tilt or both (a joint not given stays where it is)")
    # Every value is checked before the port is even opened: nothing moves on bad input.
    pan = _angle("pan", args.pan, args.deg, cfg.pan.min, cfg.pan.max)
    tilt = _angle("tilt", args.tilt, args.deg, cfg.tilt.min, cfg.tilt.max)
    velocity = _positive("--velocity", args.velocity,
                         math.radians(1.0) if args.deg else 1.0)
    duration = _positive("--duration", args.duration)
    with connect_neck(url, cfg) as neck:
        if args.recover:
            for name, flags in neck.recover().items():
                from neck_driver.errors import decode_hardware_error
                err("look", f"{name} (ID {cfg.joint(name).id}): cleared "
                            f"{', '.join(decode_hardware_error(flags))} by a reboot")
        if pan is None or tilt is None:
            here = neck.state()
            pan = _clamped(cfg.pan, here.pan.position) if pan is None else pan
            tilt = _clamped(cfg.tilt, here.tilt.position) if tilt is None else tilt
        start = neck.clock.now()
        arrival = neck.move_to(pan, tilt, velocity=velocity, duration=duration)
        if not args.wait:
            if args.json:
                print(json.dumps({"pan": pan, "tilt": tilt, "arrival_s": arrival - start}))
            else:
                print(f"moving to pan {pan:+.3f} rad, tilt {tilt:+.3f} rad; "
                      f"arrives in {arrival - start:.3f} s")
            return EXIT_OK
        try:
            st = neck.wait(timeout=arrival - start + 5.0)
        except KeyboardInterrupt as exc:
            held = finish(neck.stop)
            note(exc, "the head was stopped: " + _pose_text(held))
            raise
        short = stopped_short(st, {"pan": pan, "tilt": tilt})
        if short:
            finish(neck.stop)   # no more pushing: hold where it came to rest
        if args.json:
            print(json.dumps({**state_json(st), "goal": {"pan": pan, "tilt": tilt},
                              "arrived": not short and not st.moving, "short": short}))
        else:
            print("\n".join(_state_lines(st)))
        for s in short:
            err("look", f"{s['joint']} stopped at {s['position']:+.3f} rad "
                        f"({math.degrees(s['position']):+.1f} deg), short of its goal "
                        f"{s['goal']:+.3f} rad ({math.degrees(s['goal']):+.1f} deg): "
                        f"{s['reason']}; it now holds there")
            if s["hardware_error"]:
                err("look", reboot_hint(args, cfg.joint(s["joint"]).id))
        if short:
            return EXIT_FAIL
        if st.moving:
            err("look", "the head has not settled 5 s after its predicted arrival")
            return EXIT_FAIL
        return EXIT_OK


def _clamped(j, position: float) -> float:
    return min(max(position, j.min), j.max)


def _pose_text(st) -> str:
    return ", ".join(f"{n} {st.joint(n).position:+.3f} rad "
                     f"({math.degrees(st.joint(n).position):+.1f} deg)" for n in ("pan", "tilt"))


# -- monitor ------------------------------------------------------------------------------------

def cmd_monitor(args) -> int:
    from neck_cli.capture import check_capture
    from neck_cli.exits import EXIT_USAGE
    from neck_cli.monitor import run_monitor

    url = need_port(args)
    problem = check_capture(args)
    if problem:
        err("monitor", problem)
        return EXIT_USAGE
    cfg = head_config(args)
    with connect_neck(url, cfg, apply=False, torque=False) as neck:
        return run_monitor(args, neck, url)
