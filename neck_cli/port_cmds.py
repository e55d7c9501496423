"""Finding the adapter and making it stable: ``neck find-port [--replug]`` lists the
serial adapters (with their /dev/serial/by-id names) and, with ``--replug``, finds the one
that goes away and comes back; ``neck udev [--install]`` prints (or writes, after asking)
the udev rule that gives it a stable name, the dialout group and the 1 ms latency timer on
every plug-in. Contracts::

    neck find-port [--replug] [--json]
    neck udev [--name NAME] [--vendor VID --product PID] [--serial SERIAL]
              [--install [--rules-file PATH] [--yes]]
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

from neck_cli.exits import EXIT_FAIL, EXIT_OK

U2D2 = ("0403", "6014")          # ROBOTIS U2D2: FTDI FT232H
RULES_FILE = Path("/etc/udev/rules.d/99-neck.rules")


def _pattern(regex: str, what: str):
    def parse(text: str) -> str:
        if not re.fullmatch(regex, text):
            raise argparse.ArgumentTypeError(f"{text!r} is not {what}")
        return text.lower() if "hex" in what else text
    return parse


_hex4 = _pattern(r"[0-9A-Fa-f]{4}", "a USB ID of 4 hex digits, e.g. 0403")
_name = _pattern(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,40}", "a device name (letters, digits, _ . -)")
_serial = _pattern(r"[A-Za-z0-9_.-]{1,64}", "a serial number (letters, digits, _ . -)")


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "find-port", help="list the serial adapters; --replug finds which one is the head's",
        description="List the serial ports with their stable /dev/serial/by-id names and USB "
                    "identity. With --replug: unplug the adapter when asked, plug it back in, "
                    "and the port that went away and came back is named.")
    p.add_argument("--replug", action="store_true",
                   help="find the adapter by unplugging and replugging it (asks)")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.set_defaults(func=cmd_find_port, _parser=p)

    p = subparsers.add_parser(
        "udev", help="print or install a udev rule: stable name, dialout, 1 ms latency",
        description="Print a udev rule that, on every plug-in of the adapter, names it "
                    "/dev/NAME, gives it to the dialout group and sets the FTDI latency "
                    "timer to 1 ms (the factory 16 ms holds every reply that long). "
                    "--install writes it (asks first; needs root), then reload udev.")
    p.add_argument("--name", type=_name, default="neck",
                   help="the stable device name, /dev/NAME (default: neck)")
    p.add_argument("--vendor", type=_hex4, default=U2D2[0],
                   help="USB vendor ID (default 0403, FTDI: the U2D2)")
    p.add_argument("--product", type=_hex4, default=U2D2[1],
                   help="USB product ID (default 6014, FT232H: the U2D2)")
    p.add_argument("--serial", type=_serial,
                   help="only the adapter with this USB serial number (`neck find-port` "
                        "shows it), when several of the same kind are plugged in")
    p.add_argument("--install", action="store_true",
                   help="write the rule (asks first) instead of printing it")
    p.add_argument("--rules-file", type=Path, default=RULES_FILE, metavar="PATH",
                   help=f"where --install writes (default {RULES_FILE})")
    p.add_argument("--yes", action="store_true", help="with --install: do not ask")
    p.set_defaults(func=cmd_udev, _parser=p)


# -- find-port ----------------------------------------------------------------------------------

def _row(a) -> dict:
    return {"device": a.device, "by_id": list(a.by_id), "description": a.description,
            "vid": None if a.vid is None else f"{a.vid:04x}",
            "pid": None if a.pid is None else f"{a.pid:04x}", "serial": a.serial_number}


def _line(r: dict) -> str:
    usb = f"  USB {r['vid']}:{r['pid']}" if r["vid"] else ""
    serial = f" serial {r['serial']}" if r["serial"] else ""
    names = "".join(f"\n    {n}" for n in r["by_id"])
    return f"{r['device']}  {r['description']}{usb}{serial}{names}"


def _ask(prompt: str) -> bool:
    try:
        input(prompt)
    except EOFError:
        return False
    return True


def cmd_find_port(args) -> int:
    from neck_driver.port import list_adapters

    before = [_row(a) for a in list_adapters()]
    if not args.replug:
        if args.json:
            print(json.dumps(before))
        elif before:
            print("\n".join(_line(r) for r in before))
        else:
            print("no serial port found: plug the adapter in (and check `dmesg`)")
        return EXIT_OK
    if not _ask(f"{len(before)} serial port(s) now. Unplug the head's adapter, then press "
                "Enter "):
        print("neck find-port: no answer (end of input); nothing found", file=sys.stderr)
        return EXIT_FAIL
    now = {a.device for a in list_adapters()}
    gone = [r for r in before if r["device"] not in now]
    if len(gone) != 1:
        print(f"neck find-port: {len(gone)} ports went away "
              f"({', '.join(r['device'] for r in gone) or 'none'}); unplug exactly one "
              "adapter and try again", file=sys.stderr)
        return EXIT_FAIL
    if not _ask("Plug it back in, wait a second, then press Enter "):
        print("neck find-port: no answer (end of input)", file=sys.stderr)
        return EXIT_FAIL
    known = {r["device"] for r in before} - {gone[0]["device"]}
    back = [_row(a) for a in list_adapters() if a.device not in known]
    if len(back) != 1:
        print(f"neck find-port: {gone[0]['device']} went away, but {len(back)} ports came "
              "back; plug in only that adapter and try again", file=sys.stderr)
        return EXIT_FAIL
    found = back[0]
    if args.json:
        print(json.dumps(found))
    else:
        print("the head's adapter: " + _line(found))
        stable = found["by_id"][0] if found["by_id"] else found["device"]
        print(f"use --port {stable}" + ("" if found["by_id"] else
                                        "   (or a stable name: `neck udev --install`)"))
    return EXIT_OK


# -- udev ---------------------------------------------------------------------------------------

def udev_rule(name: str, vendor: str, product: str, serial: str | None) -> str:
    """The rules file's text: one rule names the tty and gives it to dialout, one sets the
    FTDI latency timer when the usb-serial device appears (its attribute lives there)."""
    match = f'ATTRS{{idVendor}}=="{vendor}", ATTRS{{idProduct}}=="{product}"'
    if serial:
        match += f', ATTRS{{serial}}=="{serial}"'
    return (f"# written by `neck udev`: the Dynamixel adapter {vendor}:{product}"
            + (f" serial {serial}" if serial else "") + f" as /dev/{name}, group dialout,\n"
            "# the FTDI latency timer at 1 ms on every plug-in. Reload: sudo udevadm control "
            "--reload && sudo udevadm trigger\n"
            f'SUBSYSTEM=="tty", {match}, SYMLINK+="{name}", GROUP="dialout", MODE="0660"\n'
            f'ACTION=="add", SUBSYSTEM=="usb-serial", DRIVER=="ftdi_sio", {match}, '
            'ATTR{latency_timer}="1"\n')


def cmd_udev(args) -> int:
    from neck_driver.files import atomic_write_text

    text = udev_rule(args.name, args.vendor, args.product, args.serial)
    if not args.install:
        sys.stdout.write(text)
        return EXIT_OK
    if not args.yes:
        try:
            answer = input(f"Write this rule to {args.rules_file}?\n{text}[y/N] ")
        except EOFError:
            answer = ""
        if answer.strip().lower() not in ("y", "yes"):
            print("neck udev: not written (answer y, or pass --yes)", file=sys.stderr)
            return EXIT_FAIL
    try:
        atomic_write_text(args.rules_file, text)
    except OSError as exc:
        print(f"neck udev: cannot write {args.rules_file}: {exc.strerror or exc} (run it "
              "with sudo)", file=sys.stderr)
        return EXIT_FAIL
    print(f"wrote {args.rules_file}; now run: sudo udevadm control --reload && sudo udevadm "
          f"trigger, then replug the adapter: it is /dev/{args.name}")
    return EXIT_OK
