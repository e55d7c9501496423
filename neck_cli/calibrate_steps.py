"""One function per ``neck calibrate`` step and one for ``--auto``: each runs its procedure
from ``calibration``, stamps the result into the record, prints its summary and returns
the exit code.
"""

from __future__ import annotations

from neck_cli import calibrate_summary as say
from neck_cli.calibrate_session import err, guarded, servos_into, step_session, terminal
from neck_cli.calibrate_terminal import TerminalInteraction
from neck_cli.common import need_port
from neck_cli.exits import EXIT_FAIL, EXIT_OK, EXIT_USAGE

STEPS = ("setup", "zero", "direction", "range", "timing", "verify")


def run_setup(args) -> int:
    from calibration import record as rec
    from calibration.run import servo_record, with_servos
    from calibration.setup import setup_servos
    from neck_driver.bus import DynamixelBus
    from neck_driver.config import default_config

    url = need_port(args)

    def body() -> int:
        template = record = None
        if args.config is not None:
            rec.check_writable(args.config)
        if args.config is not None and args.config.exists():
            template, record = rec.load_head(args.config)
        models = [template.pan.model, template.tilt.model] if template else None
        bus = DynamixelBus.open(url, baud=args.baud)
        try:
            result = setup_servos(bus, terminal(args), bus.clock,
                                  pan_id=args.pan_id, tilt_id=args.tilt_id, baud=args.baud,
                                  models=models)
        finally:
            bus.close()
        for name, s in result.servos.items():
            print(say.setup_line(name, s))
        if args.config is not None:
            record = dict(record or {}) or rec.new_record()
            rec.stamp(record, "setup", result.record())
            for name, s in result.servos.items():
                rec.stamp(record, "servo", servo_record(s), name)
            cfg = with_servos(template or default_config(), result.servos, args.baud)
            backup = rec.save_head(cfg, record, args.config)
            print(say.wrote_line(args.config, backup))
        return EXIT_OK

    return guarded("setup", body)


def _report(record: dict, step: str, result, line) -> None:
    """Stamp each joint's measurement into the record and print its line."""
    from calibration import record as rec

    for name, r in result.joints.items():
        rec.stamp(record, step, r.record(), name)
        print(line(name, r))


def _joint_step(args, step: str, measure, line) -> int:
    """A step that measures each joint with ``measure(bus, cfg, ia, clock)`` and applies the
    result to the file (zero, direction, timing)."""
    def work(bus, cfg, record, ia, clock):
        servos_into(record, bus, cfg)
        result = measure(bus, cfg, ia, clock)
        _report(record, step, result, line)
        return result.apply(cfg), record

    return step_session(args, step, work)


def run_zero(args) -> int:
    from calibration.zero import calibrate_zero
    return _joint_step(args, "zero", calibrate_zero, say.zero_line)


def run_direction(args) -> int:
    from calibration.direction import calibrate_direction
    return _joint_step(args, "direction", calibrate_direction, say.direction_line)


def run_range(args) -> int:
    from calibration.ranges import probe_range, record_range

    def work(bus, cfg, record, ia, clock):
        servos_into(record, bus, cfg)
        if args.auto:
            if not ia.confirm("Each joint will move slowly, with a low PWM limit, until it "
                              "meets its stops. Is the head free to move?"):
                from calibration import Aborted
                raise Aborted("range probing declined", step="range")
            result = probe_range(bus, cfg, ia, clock, margin_deg=args.margin_deg)
        else:
            result = record_range(bus, cfg, ia, clock, margin_deg=args.margin_deg)
        _report(record, "range", result, say.range_line)
        # printed after "wrote FILE": the summary ends with them
        return result.apply(cfg), record, say.no_stop_warnings(result, args.port, args.config,
                                                                args.margin_deg)

    return step_session(args, "range", work)


def run_timing(args) -> int:
    from calibration.timing import measure_timing
    return _joint_step(args, "timing", measure_timing, say.timing_line)


def run_verify(args) -> int:
    from calibration.verify import verify_head

    state = {"ok": False}

    def work(bus, cfg, record, ia, clock):
        checks = verify_head(bus, cfg, record, clock, ia,
                             zero_tolerance_deg=args.zero_tolerance_deg,
                             timing_tolerance_s=args.timing_tolerance_ms / 1000.0,
                             check_timing=not args.no_timing, check_pose=args.check_pose)
        for c in checks:
            print(say.check_line(c))
        state["ok"] = all(c.ok for c in checks)
        print(say.verdict_line(checks))
        return None

    code = step_session(args, "verify", work, writes=False)
    return code if code != EXIT_OK else (EXIT_OK if state["ok"] else EXIT_FAIL)


def run_all(args) -> int:
    if not (args.all_auto and args.all_output):
        # One line that says what is missing (the whole help buried it).
        if args.all_auto:
            err("", "error: --auto needs --output FILE (the head configuration file to write)")
        elif args.all_output:
            err("", "error: --output FILE needs --auto (the unattended run of every step)")
        else:
            err("", f"error: no step given: choose one of {', '.join(STEPS)}, or --auto "
                    "--output FILE for all of them (neck calibrate --help)")
        return EXIT_USAGE
    url = need_port(args, "all_port")

    def body() -> int:
        from calibration import Aborted
        from calibration import record as rec
        from calibration.run import calibrate_all
        from neck_driver.bus import DynamixelBus
        from neck_driver.config import default_config

        path = args.all_output
        rec.check_writable(path)   # before anything moves: exit 2 if it cannot be written
        template = rec.load_head(path)[0] if path.exists() else default_config()
        if not TerminalInteraction(yes=args.all_yes).confirm(
                "The whole calibration runs now: the head's present pose becomes its zero, "
                "and each joint moves slowly to its stops. Go on?"):
            raise Aborted("not started", step="auto")
        bus = DynamixelBus.open(url, baud=args.all_baud or template.bus.baud,
                                latency_ms=template.bus.latency_ms,
                                retries=template.bus.retries)
        try:
            result = calibrate_all(bus, TerminalInteraction(unattended=True), bus.clock,
                                   template=template,
                                   margin_deg=args.all_margin, baud=args.all_baud)
        finally:
            bus.close()
        for c in result.checks:
            if not c.ok:
                print(say.check_line(c))
        if not result.ok:
            err("", f"verification failed; {path} was not written, and the servos' EEPROM "
                    "settings were put back as setup left them")
            return EXIT_FAIL
        backup = rec.save_head(result.config, result.record, path)
        for name in ("pan", "tilt"):
            print(say.joint_summary_line(name, result.config.joint(name)))
        print(say.wrote_line(path, backup))
        for line in say.no_stop_warnings(result.ranges, url, path, args.all_margin):
            print(line)
        return EXIT_OK

    return guarded("", body)
