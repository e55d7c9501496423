"""What several commands need alike: the ``--port`` option and its check, connecting a
``Neck``, the argparse types of ``--baud`` and of bounded numbers, the emulated head's
``--dynamics``/``--load``, and a shared-graph configuration error in the command line's
words.
"""

from __future__ import annotations

from collections.abc import Mapping


def add_port_option(parser, dest: str = "port") -> None:
    """``--port URL``, defaulting to $NECK_PORT (checked by ``need_port``)."""
    import os

    parser.add_argument("--port", dest=dest, metavar="URL", default=os.environ.get("NECK_PORT"),
                        help="serial device or pyserial URL, e.g. /dev/ttyUSB0 or fake://demo "
                             "(default: $NECK_PORT)")


def need_port(args, dest: str = "port") -> str:
    """The URL of ``args.<dest>`` (``--port``, which defaults to $NECK_PORT); a usage error
    (exit 2) when there is none."""
    url = getattr(args, dest)
    if not url:
        args._parser.error("--port URL is required (or set NECK_PORT)")
    return url


def connect_neck(url: str, cfg, **kwargs):
    """``Neck.connect`` on ``url``; the neck runs on the port's clock (an emulated bus's
    simulated clock, else the real one)."""
    from neck_driver.neck import Neck

    return Neck.connect(url, cfg, **kwargs)


def add_dynamics_options(parser) -> None:
    """``--dynamics MODEL`` and ``--load LOAD`` of an emulated head's two joints (checked
    together by ``dynamics_problem``)."""
    from neck_driver.fake.dynamics import MODELS
    from neck_driver.fake.plant import LOADS

    parser.add_argument("--dynamics", choices=MODELS, default="ideal",
                        help="the emulated servos' model: ideal (default; the profile "
                             "followed exactly) or motor (PID, DC motor, load, heat, "
                             "supply sag)")
    parser.add_argument("--load", choices=tuple(LOADS), default=None,
                        help="what the horns carry under --dynamics motor: "
                             + " or ".join(LOADS) + " (default horn)")


def dynamics_problem(args) -> str | None:
    """Why ``--dynamics``/``--load`` do not go together, or None: a load is a motor
    model's (the ideal model follows its profile whatever it carries)."""
    if args.load is not None and args.dynamics != "motor":
        return f"--load {args.load} needs --dynamics motor (the ideal model carries no load)"
    return None


def number_arg(kind: type, ok, outside: str, *, not_number: str | None = None):
    """An argparse type: the text as ``kind`` (int or float), refused unless ``ok(value)``.

    The refusals name the text and what is allowed: ``not_number`` (default "is not an
    integer" / "is not a number") after the quoted text, or ``outside`` formatted with
    ``value``.
    """
    import argparse

    noun = not_number or ("is not an integer" if kind is int else "is not a number")

    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} {noun}") from None
        if not ok(value):
            raise argparse.ArgumentTypeError(outside.format(value=value))
        return value

    return parse


def scenario_arg(text: str) -> str:
    """argparse type of a SCENARIO argument: a file or a bundled scene's name, never blank
    (an empty path would name the current directory)."""
    import argparse

    if not text.strip():
        from attention.trials.scenario_file import bundled_scenarios

        raise argparse.ArgumentTypeError(
            "the scenario is empty: give a scenario file, or one of the bundled scenes: "
            + ", ".join(sorted(bundled_scenarios())))
    return text


def baud_arg(text: str) -> int:
    """argparse type of ``--baud``: a rate the driver (and so the SDK) can open."""
    import argparse

    from neck_driver.bus import SDK_BAUDS

    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value not in SDK_BAUDS:
        raise argparse.ArgumentTypeError(f"{value} is not a baud rate the driver supports; "
                                         f"choose one of {', '.join(map(str, SDK_BAUDS))}")
    return value


# The Python keywords kg.replicated's configuration errors tell the caller to pass; a
# command names its own flag instead (``allow_remote`` -> ``--allow-remote``).
_KG_KEYWORDS = {"allow_remote": "allow_remote=True"}


def kg_option_error(exc: Exception, flags: Mapping[str, str], default: str) -> str:
    """A ``kg.replicated`` configuration error as ``"FLAG: message"`` in a command's words.

    ``flags`` maps the replica's option names (``listen``, ``connect``, ``name``,
    ``zenoh_config``, ``allow_remote``) to the command's flags (``--listen`` or
    ``--kg-listen``): the error's ``where`` picks the flag it is reported under
    (``default`` when it names none), and an option the message tells the caller to pass
    (``pass allow_remote=True``) is spelled as the command's flag (``pass --allow-remote``).
    """
    message = getattr(exc, "message", None) or str(exc)
    for option, spelling in _KG_KEYWORDS.items():
        if option in flags:
            message = message.replace(spelling, flags[option])
    flag = flags.get(getattr(exc, "where", "") or "", default)
    return f"{flag}: {message}"
