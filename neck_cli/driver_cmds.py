"""The driver commands' parsers, and ``neck scan``, ``look`` and ``monitor`` (``doctor`` and
``config`` are ``driver_doctor`` and ``driver_config``). Contracts::

    neck scan    --port URL [--baud BAUD | --all-bauds] [--json]
    neck look    --port URL --pan RAD --tilt RAD [--config FILE] [--wait] [--json]
    neck monitor --port URL [--config FILE] [--once] [--json] [--record PATH]
    neck doctor  --port URL [--config FILE] [--strict]
    neck config  --default | --check FILE | --apply --port URL [--config FILE]

Bad input is checked before the port is opened: nothing moves on it (exit 2).
"""

from __future__ import annotations

import argparse
import json
import math

from neck_cli.common import add_port_option, baud_arg, connect_neck, need_port
from neck_cli.driver_config import cmd_config
from neck_cli.driver_doctor import cmd_doctor
from neck_cli.driver_session import err, head_config
from neck_cli.exits import EXIT_FAIL, EXIT_OK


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

    p = subparsers.add_parser("look", help="move the head to a pan/tilt pose",
                              description="Move both joints (radians: pan + left, tilt + up).")
    add_port_option(p)
    p.add_argument("--pan", required=True, metavar="RAD")
    p.add_argument("--tilt", required=True, metavar="RAD")
    _add_config(p)
    p.add_argument("--wait", action="store_true", help="return when arrived; print the state")
    p.add_argument("--json", action="store_true", help="print JSON")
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


# -- scan ---------------------------------------------------------------------------------------

def cmd_scan(args) -> int:
    url = need_port(args)
    from neck_driver.bus import DynamixelBus
    with DynamixelBus.open(url, baud=args.baud) as bus:
        found = bus.scan_bauds() if args.all_bauds else bus.scan()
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

def _target(name: str, text: str, lo: float, hi: float) -> float:
    from neck_driver.errors import LimitError
    try:
        value = float(text)
    except (TypeError, ValueError):  # argparse hands ``--pan=--`` over as [] (CPython 3.11)
        value = None
    if value is None or not math.isfinite(value) or not lo <= value <= hi:
        raise LimitError(f"{name} target {text!r} must be a number of radians in the {name} "
                         f"range [{lo:g}, {hi:g}]", joint=name, value=value, allowed=(lo, hi))
    return value


def cmd_look(args) -> int:
    url = need_port(args)
    cfg = head_config(args)
    # Validate both targets before the port is even opened: nothing moves on bad input.
    pan = _target("pan", args.pan, cfg.pan.min, cfg.pan.max)
    tilt = _target("tilt", args.tilt, cfg.tilt.min, cfg.tilt.max)
    with connect_neck(url, cfg) as neck:
        start = neck.clock.now()
        arrival = neck.move_to(pan, tilt)
        if args.wait:
            st = neck.wait(timeout=arrival - start + 5.0)
            if args.json:
                print(json.dumps(state_json(st)))
            else:
                print("\n".join(_state_lines(st)))
            if st.moving:
                err("look", "the head has not settled 5 s after its predicted arrival")
                return EXIT_FAIL
            return EXIT_OK
        if args.json:
            print(json.dumps({"pan": pan, "tilt": tilt, "arrival_s": arrival - start}))
        else:
            print(f"moving to pan {pan:+.3f} rad, tilt {tilt:+.3f} rad; "
                  f"arrives in {arrival - start:.3f} s")
    return EXIT_OK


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

