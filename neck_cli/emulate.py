"""``neck emulate``: serve emulated servos on a pseudo-terminal until SIGINT or SIGTERM.

    neck emulate [--servo ID=MODEL[,stops=LO:HI]]... [--baud BAUD] [--corrupt P] [--drop P]
                 [--seed N] [--return-delay N] [--dynamics ideal|motor] [--control]

``--dynamics`` picks every servo's model: ``ideal`` (default: the profile followed exactly)
or ``motor`` (the firmware's PID on a DC motor, with lag, load, heat and supply sag;
``neck_driver.fake.motor``).

The pty path goes alone on stdout's first line. Defaults: two XL430-W250 (IDs 1, 2) at 1
Mbps with Return Delay 0 and the hard stops of a pan-tilt (``DEFAULT_SERVOS``). ``--control`` reads ``neck_driver.fake.control``'s fault commands
from stdin, one reply line each; a bad one never stops the emulator (``docs/design.md``,
Command line: neck emulate --control).
"""

from __future__ import annotations

import argparse
import math
import os
import select
import signal
import sys
import threading

from neck_cli.common import number_arg
from neck_driver.control_table import BAUD_CODES, MODEL_BY_NAME

# A real pan-tilt's hard stops, a little (0.1 rad) beyond the default head file's limits
# (pan -1.9..1.9, tilt -1.3..0.6), so a calibration of the default head finds them.
DEFAULT_SERVOS = ("1=xl430-w250,stops=-2.0:2.0", "2=xl430-w250,stops=-1.4:0.7")
_POLL_S = 0.2    # how often the control reader looks at the stop event
MAX_LINE = 4096  # bytes of a control command line; a longer one is dropped, not buffered


def control_epilog() -> str:
    """The ``--control`` part of ``neck emulate --help``: the command table comes from the
    control grammar, so the help cannot drift from what is parsed."""
    from neck_driver.fake.control import command_table

    return ("--control: fault-injection commands on stdin, one per line, each answered by one\n"
            'line on stdout ("ok COMMAND" or "error MESSAGE"); EOF does not stop the emulator.\n'
            + command_table(indent=2)
            + "example: printf 'sleep 5\\nalert 1 overload\\n' | neck emulate --control\n")


# Stands for control_epilog() in the parser until help is shown: rendering it imports the
# emulator, which building the parser for every other command should not.
_EPILOG = "(the --control commands)"


class _HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Raw layout (for the command table), and the epilog rendered only when shown."""

    def add_text(self, text):
        super().add_text(control_epilog() if text is _EPILOG else text)


_probability = number_arg(float, lambda v: 0.0 <= v <= 1.0, "{value} is outside 0..1")


def _baud(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value not in BAUD_CODES:
        raise argparse.ArgumentTypeError(
            f"{value} is not a Dynamixel baud rate; choose one of "
            + ", ".join(str(b) for b in sorted(BAUD_CODES)))
    return value


def _dynamics(text: str) -> str:
    from neck_driver.fake.dynamics import MODELS

    if text not in MODELS:
        raise argparse.ArgumentTypeError(f"{text!r} unknown; choose one of {', '.join(MODELS)}")
    return text


_return_delay = number_arg(int, lambda v: 0 <= v <= 254, "{value} is outside 0..254 (2 us units)")


def parse_servo(text: str) -> tuple[int, str, tuple[float, float] | None]:
    """``ID=MODEL[,stops=LO:HI]`` -> (id, model, stops)."""
    head, _, rest = text.partition(",")
    sid, eq, model = head.partition("=")
    if not eq:
        raise argparse.ArgumentTypeError(f"{text!r}: expected ID=MODEL[,stops=LO:HI]")
    try:
        servo_id = int(sid)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: ID {sid!r} is not an integer") from None
    if not 0 <= servo_id <= 252:
        raise argparse.ArgumentTypeError(f"{text!r}: ID {servo_id} is outside 0..252")
    model = model.strip().lower()
    if model not in MODEL_BY_NAME:
        raise argparse.ArgumentTypeError(
            f"{text!r}: model {model!r} unknown; choose one of {', '.join(sorted(MODEL_BY_NAME))}")
    stops = None
    if rest:
        key, eq, value = rest.partition("=")
        if key.strip() != "stops" or not eq:
            raise argparse.ArgumentTypeError(f"{text!r}: expected ',stops=LO:HI' after the model")
        try:
            lo, hi = (float(v) for v in value.split(":"))
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{text!r}: stops {value!r} is not LO:HI in radians") from None
        if not (-math.pi <= lo < hi <= math.pi):
            raise argparse.ArgumentTypeError(
                f"{text!r}: stops need -pi <= LO < HI <= pi (radians from the centre)")
        stops = (lo, hi)
    return servo_id, model, stops


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "emulate", help="serve emulated Dynamixel servos on a pseudo-terminal",
        # Raw layout (for the command table below), so the description is broken by hand.
        description="Serve emulated X-series servos on a pseudo-terminal in real time.\n"
                    "Prints the device path on the first line, then serves until SIGINT\n"
                    "or SIGTERM.",
        epilog=_EPILOG, formatter_class=_HelpFormatter)
    p.add_argument("--servo", action="append", type=parse_servo, metavar="ID=MODEL[,stops=LO:HI]",
                   help="a servo to emulate (repeatable); MODEL is "
                        + " or ".join(sorted(MODEL_BY_NAME))
                        + "; stops in radians from the centre. Default: "
                        + " ".join(f"--servo {s}" for s in DEFAULT_SERVOS))
    p.add_argument("--baud", type=_baud, default=1_000_000, help="baud rate (default 1000000)")
    p.add_argument("--corrupt", type=_probability, default=0.0, metavar="P",
                   help="probability that a reply has a flipped bit (0..1)")
    p.add_argument("--drop", type=_probability, default=0.0, metavar="P",
                   help="probability that a reply is lost (0..1)")
    p.add_argument("--seed", type=int, default=0, metavar="N", help="seed of the fault knobs")
    p.add_argument("--return-delay", type=_return_delay, default=0, metavar="N",
                   help="Return Delay Time of every servo, 2 us units (default 0)")
    p.add_argument("--dynamics", type=_dynamics, default="ideal", metavar="MODEL",
                   help="every servo's dynamics: ideal (default; the profile followed "
                        "exactly) or motor (PID, DC motor, load, heat, supply sag)")
    p.add_argument("--control", action="store_true",
                   help="read fault-injection commands from stdin while serving (below)")
    p.set_defaults(func=run, _parser=p)


def run(args) -> int:
    servos = args.servo or [parse_servo(s) for s in DEFAULT_SERVOS]
    ids = [s[0] for s in servos]
    if len(set(ids)) != len(ids):
        args._parser.error(f"servo IDs must be unique, got {ids}")

    stdin_fd = None
    if args.control:
        try:
            stdin_fd = sys.stdin.fileno()
        except (AttributeError, OSError, ValueError):
            args._parser.error("--control needs a standard input to read commands from")

    from neck_driver.clock import RealClock
    from neck_driver.fake import EmulatedServo, FakeBus, Faults
    from neck_driver.fake.pty_bridge import PtyBridge

    bus = FakeBus([EmulatedServo(i, model, baud=args.baud, return_delay=args.return_delay,
                                 stops=stops, dynamics=args.dynamics)
                   for i, model, stops in servos],
                  clock=RealClock(), seed=args.seed,
                  faults=Faults(drop=args.drop, corrupt=args.corrupt))
    stop = threading.Event()
    previous = {sig: signal.signal(sig, lambda *_: stop.set())
                for sig in (signal.SIGINT, signal.SIGTERM)}
    bridge = PtyBridge(bus).start()
    control = None
    try:
        print(bridge.path, flush=True)
        print(f"emulating {len(servos)} servo(s) "
              + ", ".join(f"{i}={m}" for i, m, _ in servos)
              + f" at {args.baud} baud ({args.dynamics} dynamics) on {bridge.path}; "
              "Ctrl-C or SIGTERM stops",
              file=sys.stderr, flush=True)
        if args.control:
            control = threading.Thread(target=_serve_control, args=(bus, stop, stdin_fd),
                                       name="emulate-control", daemon=True)
            control.start()
        while not stop.wait(0.5):
            if bridge.error is not None:
                print(f"emulator failed: {bridge.error!r}", file=sys.stderr)
                return 1
    finally:
        stop.set()
        if control is not None:
            control.join(timeout=5)
        bridge.close()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return 0


def _serve_control(bus, stop: threading.Event, fd: int) -> None:
    """Answer the commands on ``fd`` until ``stop``; EOF ends reading, not serving."""
    pending = b""
    overlong = 0        # bytes of a line too long to be a command, dropped as they come
    while not stop.is_set():
        # select with a timeout, not a blocking read: the thread must see ``stop``.
        if not select.select([fd], [], [], _POLL_S)[0]:
            continue
        try:
            chunk = os.read(fd, 4096)
        except OSError:
            chunk = b""   # a stdin that fails is read as EOF
        lines = (pending + chunk).split(b"\n")
        pending = lines.pop() if chunk else b""   # at EOF the last line needs no newline
        for raw in lines:
            if stop.is_set():
                return
            if overlong:
                _say(f"error a line of {overlong + len(raw)} bytes is no command (at most "
                     f"{MAX_LINE} bytes); ignored")
                overlong = 0
            else:
                _reply(bus, stop, raw.decode("utf-8", "replace"))
        if len(pending) > MAX_LINE:   # memory stays bounded whatever comes on stdin
            overlong += len(pending)
            pending = b""
        if not chunk:
            return


def _reply(bus, stop: threading.Event, line: str) -> None:
    from neck_driver.fake.control import respond

    try:
        reply = respond(bus, line, wait=stop.wait)
    except Exception as exc:  # a bad command must never stop the emulator
        reply = f"error {line.strip()!r} failed: {exc!r}"
    if reply is not None:
        _say(reply)


def _say(reply: str) -> None:
    try:
        print(reply, flush=True)
    except (OSError, ValueError):
        pass  # nobody reads the replies any more; keep serving
