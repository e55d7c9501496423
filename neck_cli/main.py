"""Entry point of the ``neck`` console script: builds the parser from the command modules and
runs the command under the one guard of ``exits``. A stdout closed by its reader exits 141
quietly, any other broken pipe is a failure (``docs/design.md``, Command line: pipes and
signals).
"""

from __future__ import annotations

import argparse
import importlib
import os
import select
import sys

from neck_cli.exits import EXIT_BROKEN_PIPE, EXIT_FAIL, EXIT_USAGE, guard
from neck_cli.hints import cli_hints
from neck_cli.signals import interrupt_name, raising

# Each module defines register(subparsers) which adds its subcommand(s) and sets
# ``func`` (a callable taking the parsed args and returning an exit code).
COMMAND_MODULES = [
    "attention_cmds",
    "emulate",
    "calibrate_cmds",
    "driver_cmds",
    "demo_cmds",
    "kg_cmds",
    "run_cmds",
    "replay_cmds",
    "servo_cmds",
    "port_cmds",
]


# `neck --help` lists the commands in the order a user meets them: the demo and the
# emulated head first, then a real head from finding it to running on it, then the tools.
HELP_ORDER = ["demo", "simulate", "emulate", "scan", "calibrate", "doctor", "look", "monitor",
              "run", "kg", "replay", "view", "config", "find-port", "udev", "reg", "torque",
              "reboot", "factory-reset"]


class _HelpFormatter(argparse.HelpFormatter):
    """Each command's help on its own line (wide enough for `factory-reset`)."""

    def __init__(self, prog: str):
        super().__init__(prog, max_help_position=24, width=100)
        # argparse measures the commands' column without their indent: room for the
        # longest command name ("    factory-reset  ") from the start.
        self._action_max_length = 19


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="neck", formatter_class=_HelpFormatter,
        description="Dynamixel pan-tilt neck: driver, emulator, attention system, calibration.",
    )
    parser.add_argument("--version", action="version", version=f"neck {_version()}",
                        help="print the version and exit")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(f"neck_cli.{name}").register(sub)
    rank = {name: k for k, name in enumerate(HELP_ORDER)}
    sub._choices_actions.sort(key=lambda a: rank.get(a.dest, len(rank)))
    return parser


def _version() -> str:
    """The installed distribution's version (pyproject.toml's)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("neck")
    except PackageNotFoundError:
        return "(not installed)"


def main(argv: list[str] | None = None) -> int:
    try:
        try:
            return _main(argv)
        finally:
            sys.stdout.flush()  # here, not at exit, where a closed pipe cannot be handled
    except BrokenPipeError as e:    # also from argparse's --help, or the flush above
        if not _stdout_broken(e):
            print(f"neck: {e}", file=sys.stderr)
            return EXIT_FAIL
        _drop_stdout()
        return EXIT_BROKEN_PIPE


def _main(argv: list[str] | None) -> int:
    parser = build_parser()
    args, unknown = parser.parse_known_args(argv)
    if unknown:
        # argparse reports a subcommand's unknown flags from the top-level parser, with the
        # top-level usage; the subcommand's own parser (its usage, exit 2) says it better.
        _command_parser(parser, args).error(f"unrecognized arguments: {' '.join(unknown)}")
    if not getattr(args, "func", None):
        parser.print_help()
        return EXIT_USAGE

    def report(exc: BaseException, code: int) -> None:
        print(f"neck {args.command}: {exc}", file=sys.stderr)
        for line in (*getattr(exc, "__notes__", ()), *cli_hints(exc, args)):
            print(f"neck {args.command}: {line}", file=sys.stderr)

    def interrupted(exc: BaseException) -> None:
        print(f"neck {args.command}: interrupted by {interrupt_name(exc)}", file=sys.stderr)
        for line in getattr(exc, "__notes__", ()):
            print(f"neck {args.command}: {line}", file=sys.stderr)

    with raising():
        return guard(lambda: int(args.func(args) or 0), report, interrupted)


def _command_parser(parser: argparse.ArgumentParser,
                    args: argparse.Namespace) -> argparse.ArgumentParser:
    """The innermost parser that parsed ``args``: the ``_parser`` a command sets (a nested
    one, e.g. a calibrate step, overrides its parent's), else the subcommand's, else the
    top level."""
    own = getattr(args, "_parser", None)
    if isinstance(own, argparse.ArgumentParser):
        return own
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return action.choices.get(getattr(args, action.dest, None) or "", parser)
    return parser


def _stdout_broken(exc: BrokenPipeError) -> bool:
    """Whether ``exc`` is stdout's: its flush fails the same way, or its descriptor polls as
    failed (``docs/design.md``, Command line: pipes and signals)."""
    try:
        sys.stdout.flush()
    except BrokenPipeError:
        return True
    except (OSError, ValueError):
        pass   # closed or not writable: the poll decides
    try:
        fd = sys.stdout.fileno()
    except (OSError, ValueError, AttributeError):
        return False   # not a descriptor (a test's capture): it cannot have broken
    if not hasattr(select, "poll"):
        return exc.filename is None
    poller = select.poll()
    poller.register(fd, select.POLLOUT)
    return any(ev & (select.POLLERR | select.POLLHUP) for _, ev in poller.poll(0))


def _drop_stdout() -> None:
    """Point stdout at /dev/null: what is still buffered for the closed pipe is dropped, and
    the interpreter's flush at exit has nowhere to fail (Python's docs, signal/SIGPIPE)."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError, AttributeError):
        pass  # stdout is not a descriptor (a test's capture): nothing to flush at exit


if __name__ == "__main__":
    sys.exit(main())
