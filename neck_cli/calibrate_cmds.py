"""``neck calibrate``: the parsers of the steps and of ``--auto``; the steps run in
``calibrate_steps``. Contracts::

    neck calibrate setup     --port URL [--pan-id 1 --tilt-id 2 --baud 1000000] [--config FILE]
    neck calibrate zero      --port URL --config FILE
    neck calibrate direction --port URL --config FILE
    neck calibrate range     --port URL --config FILE [--auto | --manual] [--margin-deg 3]
    neck calibrate timing    --port URL --config FILE
    neck calibrate verify    --port URL --config FILE [--check-pose] [--no-timing]
    neck calibrate --port URL --auto --output FILE [--margin-deg 3] [--yes]

Every step takes ``--yes`` too (before or after the step's name): it answers the questions
that ask leave to go on, not those about what the person saw or did.

Every step but ``setup`` reads FILE and writes it back only when it succeeds (atomically,
the previous version kept as FILE.bak); a "no", an error or Ctrl-C leave it untouched.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from neck_cli import calibrate_steps
from neck_cli.common import add_port_option, baud_arg, number_arg

YES_HELP = ("answer yes to the questions that ask leave to go on (move the head, write the "
            "servos or the file); questions about what you saw or did are still asked")

# calibration.ranges.DEFAULT_MARGIN_DEG, not imported: building the parser stays light
DEFAULT_MARGIN_DEG = 3.0


_servo_id = number_arg(int, lambda v: 0 <= v <= 252, "ID {value} is outside 0..252")
_margin = number_arg(float, lambda v: math.isfinite(v) and 0.0 <= v <= 30.0,
                     "margin {value} is outside 0..30 degrees")
_positive = number_arg(float, lambda v: math.isfinite(v) and v > 0,
                       "{value} must be a positive number")


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "calibrate", help="calibrate a head: setup, zero, direction, range, timing, verify",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="From a box of servos to a calibrated head. Run the steps in order,\n"
                    "or all of them unattended with --auto --output FILE, for a head\n"
                    "already on one bus with distinct IDs: place it straight ahead and\n"
                    "level first (its pose becomes the zero); directions are kept from\n"
                    "FILE or the defaults.",
        epilog="all steps at once:\n  neck calibrate --port URL --auto --output FILE "
               "[--margin-deg 3] [--yes]\n\nexit codes: 0 done, 1 failed or aborted, 2 bad "
               "usage or file, 130 interrupted")
    add_port_option(p, "all_port")
    p.add_argument("--auto", dest="all_auto", action="store_true",
                   help="run every step in order without questions")
    p.add_argument("--output", dest="all_output", metavar="FILE", type=Path,
                   help="the head configuration file to write (an existing one is the "
                        "template and is kept as FILE.bak)")
    p.add_argument("--margin-deg", dest="all_margin", type=_margin, default=DEFAULT_MARGIN_DEG, metavar="DEG",
                   help="joint limits lie this far inside the stops (default 3)")
    p.add_argument("--baud", dest="all_baud", type=baud_arg, default=None, metavar="BAUD",
                   help="baud rate to set (default: the template's)")
    p.add_argument("--yes", dest="all_yes", action="store_true", help=YES_HELP)
    p.set_defaults(func=calibrate_steps.run_all, _parser=p)
    steps = p.add_subparsers(dest="step", metavar="STEP", title="steps, in order")

    s = steps.add_parser("setup", help="1. find the servos at any baud, assign IDs and baud",
                         description="Find the servos at any baud (fastest first), check their "
                                     "models, and with your confirmation assign the IDs (one "
                                     "servo at a time when they share an ID) and the baud, "
                                     "Return Delay 0 and Position mode; verify by reading "
                                     "back.")
    add_port_option(s)
    s.add_argument("--yes", action="store_true", help=YES_HELP)
    s.add_argument("--pan-id", type=_servo_id, default=1, help="ID of the pan servo (default 1)")
    s.add_argument("--tilt-id", type=_servo_id, default=2,
                   help="ID of the tilt servo (default 2)")
    s.add_argument("--baud", type=baud_arg, default=1_000_000, help="baud rate (default 1000000)")
    s.add_argument("--config", type=Path, metavar="FILE",
                   help="also write IDs, models and baud into FILE (created from the defaults "
                        "if missing)")
    s.set_defaults(func=calibrate_steps.run_setup, _parser=s)

    for name, help_, desc in (
            ("zero", "2. store the straight-and-level pose as zero",
             "Torque off and a live angle readout while you place the head straight ahead "
             "and level; on your confirmation the zero is stored (Homing Offset when within "
             "+-90 degrees of the servo's centre, else the file's zero_offset) and checked."),
            ("direction", "3. check that positive is left (pan) and up (tilt)",
             "A small, slow positive move of each joint; you say where it went. A reversed "
             "joint gets reverse = true in the file (never Drive Mode bit 0)."),
            ("range", "4. find the stops; limits = stops minus the margin",
             "--manual (default): torque off, move each joint to its ends by hand, Enter to "
             "finish. --auto: with a low PWM Limit and a slow profile each joint moves until "
             "it stalls at its stops; the original settings are restored afterwards. The "
             "limits go to the file and to the servos' Min/Max Position Limit."),
            ("timing", "5. measure arrival times against the profile's prediction",
             "Moves of several sizes on each joint; the lateness of the measured arrival over "
             "the profile's prediction is stored per joint (timing_excess_s)."),
            ("verify", "6. check the head against the file",
             "Checks models, IDs, baud, settings, limits, zero and timing against FILE and "
             "reports each difference; exit 0 only when all match.")):
        s = steps.add_parser(name, help=help_, description=desc)
        add_port_option(s)
        s.add_argument("--yes", action="store_true", help=YES_HELP)
        s.add_argument("--config", type=Path, metavar="FILE", required=True,
                       help="the head configuration file")
        if name == "range":
            mode = s.add_mutually_exclusive_group()
            mode.add_argument("--auto", action="store_true", help="probe the stops")
            mode.add_argument("--manual", action="store_true",
                              help="move the joints by hand (the default)")
            s.add_argument("--margin-deg", type=_margin, default=DEFAULT_MARGIN_DEG, metavar="DEG",
                           help="limits lie this far inside the stops (default 3)")
        if name == "verify":
            s.add_argument("--zero-tolerance-deg", type=_positive, default=1.0, metavar="DEG",
                           help="allowed zero error (default 1 degree)")
            s.add_argument("--timing-tolerance-ms", type=_positive, default=30.0, metavar="MS",
                           help="allowed timing excess difference (default 30 ms)")
            s.add_argument("--no-timing", action="store_true",
                           help="skip the timing moves (nothing moves)")
            s.add_argument("--check-pose", action="store_true",
                           help="also check the zero by placing the head straight by hand")
        s.set_defaults(func=getattr(calibrate_steps, f"run_{name}"), _parser=s)
