"""How a ``neck calibrate`` step runs: the ``neck calibrate STEP: ...`` error line, the guard
in a step's words, opening the bus a head file describes, and ``step_session`` (load FILE,
run the step's work, write FILE back only when it returns).
"""

from __future__ import annotations

import sys
from collections.abc import Callable

from neck_cli.calibrate_summary import wrote_line
from neck_cli.calibrate_terminal import TerminalInteraction
from neck_cli.common import need_port
from neck_cli.exits import EXIT_OK, EXIT_USAGE, guard


def err(step: str, message: str) -> None:
    print(f"neck calibrate{' ' + step if step else ''}: {message}", file=sys.stderr)


def guarded(step: str, body: Callable[[], int]) -> int:
    """``body()`` under the command line's guard, in a calibration step's words: "no" and
    Ctrl-C say the file was not changed; a bad input is reported as it is, a failure with
    its type and notes."""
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

    def interrupted() -> None:
        print(file=sys.stderr)
        err(step, "interrupted: the servos were restored (torque as it was found) and the "
                  "file was not changed")

    return guard(body, report, interrupted)


def open_bus(url: str, cfg):
    from neck_driver.bus import DynamixelBus

    bus = DynamixelBus.open(url, baud=cfg.bus.baud, latency_ms=cfg.bus.latency_ms,
                            retries=cfg.bus.retries)
    return bus, bus.clock


def step_session(args, step: str, work) -> int:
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
        bus, clock = open_bus(url, cfg)
        try:
            out = work(bus, cfg, dict(record) or rec.new_record(), TerminalInteraction(), clock)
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
