"""``neck monitor``: the head's live state, as one table redrawn in place on a terminal.

Each reading takes the state (one sync read) and, per joint, its Goal Position and Torque
Enable (two plain reads): present and goal position in rad and deg, velocity, load,
temperature, voltage, torque, moving, the configured limits, and a warning when a joint
lies outside them (a pan turned by hand past its limit) or reports a hardware alert. On a
terminal the table is redrawn in place about 10 times a second; otherwise (a pipe, a file)
plain lines as before, the state word saying ``OUTSIDE LIMITS`` where it applies; ``--json``
one object a line. ``--record PATH`` records every reading (``/joint_states``, ``/tf``,
``/diagnostics``). Ctrl-C ends it with 130 (a signal: 128 + it). Monitoring never writes to a servo.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Any

from neck_cli.exits import EXIT_OK

PERIOD_S = 0.1
HEADER = ("joint", "present rad", "deg", "goal rad", "deg", "vel rad/s", "load %", "temp C",
          "volt V", "torque", "moving", "limits deg", "state")


def read_health(neck: Any, st: Any) -> Any:
    """The :class:`recording.records.Health` of a state reading: goal and torque read now,
    limits from the configuration."""
    from neck_driver.control_table import Reg
    from recording.records import Health, JointHealth

    joints = []
    for name in ("pan", "tilt"):
        j = st.joint(name)
        cfg = neck.config.joint(name)
        goal = cfg.units.to_rad(neck.bus.read(cfg.id, Reg.GOAL_POSITION))
        torque = bool(neck.bus.read(cfg.id, Reg.TORQUE_ENABLE))
        joints.append(JointHealth(name, j.position, goal, j.velocity, j.load, j.temperature,
                                  j.voltage, torque, j.moving, neck.limits[name],
                                  j.hardware_error, tuple(j.alerts)))
    return Health(st.timestamp, tuple(joints))


def state_word(j: Any) -> str:
    if j.hardware_error:
        return "ALERT " + ", ".join(j.alerts)
    if j.outside:
        lo, hi = j.limits
        edge = hi if j.position > hi else lo
        return (f"OUTSIDE LIMITS ({math.degrees(j.position):+.1f} "
                f"{'>' if j.position > hi else '<'} {math.degrees(edge):+.1f} deg)")
    return "ok"


def table_rows(health: Any) -> list[tuple[str, ...]]:
    rows: list[tuple[str, ...]] = [HEADER]
    for j in health.joints:
        lo, hi = j.limits
        rows.append((j.name, f"{j.position:+.3f}", f"{math.degrees(j.position):+.1f}",
                     f"{j.goal:+.3f}", f"{math.degrees(j.goal):+.1f}", f"{j.velocity:+.2f}",
                     f"{100 * j.load:+.1f}", f"{j.temperature:.0f}", f"{j.voltage:.1f}",
                     "on" if j.torque else "off", "yes" if j.moving else "no",
                     f"{math.degrees(lo):+.1f} .. {math.degrees(hi):+.1f}", state_word(j)))
    return rows


def format_table(health: Any, title: str) -> list[str]:
    rows = table_rows(health)
    widths = [max(len(r[i]) for r in rows) for i in range(len(HEADER))]
    lines = [title]
    for r in rows:
        lines.append("  ".join(c.ljust(w) if i in (0, 9, 10, 12) else c.rjust(w)
                               for i, (c, w) in enumerate(zip(r, widths))).rstrip())
    return lines


def plain_lines(health: Any) -> list[str]:
    out = []
    for j in health.joints:
        out.append(f"{j.name:<4} {j.position:+7.3f} rad {math.degrees(j.position):+7.1f} deg  "
                   f"vel {j.velocity:+6.2f} rad/s  load {100 * j.load:+6.1f} %  "
                   f"{j.temperature:4.0f} C  {j.voltage:5.1f} V  "
                   f"{'moving' if j.moving else 'still '}  {state_word(j)}")
    return out


def health_json(st: Any, health: Any) -> dict[str, Any]:
    from neck_cli.driver_cmds import state_json

    out = state_json(st)
    for j in health.joints:
        out[j.name].update({"goal": j.goal, "goal_deg": math.degrees(j.goal),
                            "torque": j.torque, "limits": list(j.limits),
                            "outside_limits": j.outside})
    return out


class Screen:
    """The table redrawn in place: the cursor goes back up over the last drawing."""

    def __init__(self, stream: Any):
        self.stream = stream
        self.lines = 0

    def draw(self, lines: list[str]) -> None:
        up = f"\x1b[{self.lines}F" if self.lines else ""
        self.stream.write(up + "".join(line + "\x1b[K\n" for line in lines))
        self.stream.flush()
        self.lines = len(lines)


def run_monitor(args: argparse.Namespace, neck: Any, url: str) -> int:
    tty = not args.json and sys.stdout.isatty()
    screen = Screen(sys.stdout) if tty else None
    capture = None
    if args.record:
        from neck_cli.capture import Capture

        capture = Capture(args, "monitor", neck.config,
                          simulated=bool(getattr(neck.clock, "simulated", False)),
                          now=neck.clock.now(), start={"port": url})
    readings = 0
    try:
        while True:
            st = neck.state()
            health = read_health(neck, st)
            readings += 1
            if capture is not None:
                from recording.records import JointSample

                capture.put(JointSample(st.timestamp, ("pan", "tilt"),
                                        (st.pan.position, st.tilt.position),
                                        (st.pan.velocity, st.tilt.velocity),
                                        (st.pan.load, st.tilt.load)))
                capture.put(health)
            if args.json:
                print(json.dumps(health_json(st, health)), flush=True)
            elif screen is not None:
                screen.draw(format_table(health, f"neck monitor {url}  t {st.timestamp:.1f} s"
                                                 "  (Ctrl-C to stop)"))
            else:
                print("\n".join(plain_lines(health)) + ("" if args.once else "\n"),
                      flush=True)
            if args.once:
                return EXIT_OK
            neck.clock.sleep(PERIOD_S)
    finally:    # Ctrl-C, SIGTERM, SIGHUP: the guard exits 128 + the signal
        if capture is not None:
            capture.finish(neck.clock.now(), {"readings": readings}, wait_view=False)
