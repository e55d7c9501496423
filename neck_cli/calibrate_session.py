"""How a ``neck calibrate`` step runs: the ``neck calibrate STEP: ...`` error line, the guard
in a step's words, opening the bus a head file describes, and ``step_session`` (load FILE,
run the step's work, write FILE back only when it returns).
"""

from __future__ import annotations

import sys
from collections.abc import Callable

from calibration.servo_io import restored_of
from neck_cli.calibrate_summary import wrote_line
from neck_cli.calibrate_terminal import TerminalInteraction
from neck_cli.common import need_port
from neck_cli.exits import EXIT_OK, EXIT_USAGE, guard
from neck_cli.signals import interrupt_name


def err(step: str, message: str) -> None:
    print(f"neck calibrate{' ' + step if step else ''}: {message}", file=sys.stderr)


def guarded(step: str, body: Callable[[], int]) -> int:
    """``body()`` under the command line's guard, in a calibration step's words: "no" and
    an interruption (Ctrl-C, SIGTERM, SIGHUP) say the file was not changed and what the
    restore put back; a bad input is reported as it is, a failure with its type and
    notes."""
    from calibration import Aborted
    from neck_driver.errors import ConfigError, LimitError

    def report(e: BaseException, code: int) -> None:
        if isinstance(e, Aborted):
            err(step, f"aborted: {e}; the file was not changed")
        elif isinstance(e, (ConfigError, LimitError)):
            err(step, str(e))
        else:
            err(step, f"{type(e).__name__}: {e}")
            for note in getattr(e, "__notes__", ()):
                err(step, note)
        if restored_of(e):
            err(step, restored_line(e))

    def interrupted(e: BaseException) -> None:
        print(file=sys.stderr)
        err(step, f"interrupted by {interrupt_name(e)}: the head was stopped; "
                  f"{restored_line(e)}; the file was not changed")
        for note in getattr(e, "__notes__", ()):
            err(step, note)

    return guard(body, report, interrupted)


def restored_line(e: BaseException) -> str:
    """What the restores an error or interruption passed through put back, per joint."""
    from neck_cli.calibrate_summary import restored_text

    return restored_text(restored_of(e))


def terminal(args) -> TerminalInteraction:
    """The person at the terminal; ``--yes`` given before or after the step's name
    answers the questions that ask leave to go on."""
    return TerminalInteraction(yes=bool(getattr(args, "yes", False)
                                        or getattr(args, "all_yes", False)))


def open_bus(url: str, cfg):
    from neck_driver.bus import DynamixelBus

    bus = DynamixelBus.open(url, baud=cfg.bus.baud, latency_ms=cfg.bus.latency_ms,
                            retries=cfg.bus.retries)
    return bus, bus.clock


def step_session(args, step: str, work, *, writes: bool = True) -> int:
    """Load FILE, open the bus, run ``work(bus, cfg, record, ia, clock) -> (cfg, record)``
    or ``(cfg, record, last_lines)``, write FILE back when it returns, say so, then print
    ``last_lines`` (warnings that end the summary)."""
    from calibration import record as rec

    url = need_port(args)

    def body() -> int:
        if not args.config.exists():
            err(step, f"{args.config} does not exist: write one with `neck calibrate setup "
                      f"--port URL --config {args.config}` (or `neck config --default`)")
            return EXIT_USAGE
        cfg, record = rec.load_head(args.config)
        if writes:   # the step writes it back: known before anything moves
            rec.check_writable(args.config)
        bus, clock = open_bus(url, cfg)
        try:
            out = work(bus, cfg, dict(record) or rec.new_record(), terminal(args), clock)
        finally:
            bus.close()
        if out is None:
            return EXIT_OK
        cfg, record, *last = out
        backup = rec.save_head(cfg, record, args.config)
        print(wrote_line(args.config, backup))
        for line in (last[0] if last else ()):
            print(line)
        return EXIT_OK

    return guarded(step, body)


def servos_into(record: dict, bus, cfg) -> None:
    """Stamp what ``connect_head`` finds on the bus into the record, per joint."""
    from calibration import record as rec
    from calibration.run import servo_record
    from calibration.servo_io import connect_head

    for name, info in connect_head(bus, cfg).items():
        rec.stamp(record, "servo", servo_record(info, bus.baud), name)
