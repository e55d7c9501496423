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
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="neck",
        description="Dynamixel pan-tilt neck: driver, emulator, attention system, calibration.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(f"neck_cli.{name}").register(sub)
    return parser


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

    return guard(lambda: int(args.func(args) or 0), report,
                 lambda: print("interrupted", file=sys.stderr))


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
