"""The lines ``neck calibrate`` prints about a result: one per joint or check, "wrote FILE",
the verify verdict, and the ``WARNING`` lines for a joint end where probing met no stop.
Each function returns text; the steps print it.
"""

from __future__ import annotations

import math
import shlex


def deg(rad: float) -> str:
    return f"{math.degrees(rad):+.2f}"


def wrote_line(path, backup) -> str:
    return f"wrote {path}" + (f" (previous version: {backup})" if backup else "")


def setup_line(name: str, servo) -> str:
    return f"{name}: {servo.describe()}"


def zero_line(name: str, z) -> str:
    where = (f"Homing Offset {z.homing_offset}" if z.method == "homing_offset"
             else f"zero_offset {z.zero_offset} (beyond the Homing Offset's reach)")
    return (f"{name}: zero at servo tick {z.raw_ticks}, stored as {where}; "
            f"check: {z.residual_ticks:+d} ticks")


def direction_line(name: str, d) -> str:
    return (f"{name}: reverse = {str(d.reverse).lower()}"
            + (" (changed)" if d.reverse != d.previous_reverse else ""))


def range_line(name: str, r) -> str:
    return (f"{name}: stops {deg(r.stops[0])} .. {deg(r.stops[1])} deg, limits "
            f"{deg(r.min)} .. {deg(r.max)} deg (ticks {r.limit_ticks[0]}.."
            f"{r.limit_ticks[1]})")


def timing_line(name: str, t) -> str:
    return (f"{name}: arrives {t.excess_s * 1000:.1f} ms after the prediction "
            f"(worst of {len(t.moves)} moves)")


def check_line(c) -> str:
    return ("ok    " if c.ok else "FAIL  ") + c.message


def verdict_line(checks) -> str:
    return ("the head matches the file" if all(c.ok for c in checks) else
            f"{sum(not c.ok for c in checks)} difference(s)")


def joint_summary_line(name: str, j) -> str:
    """One joint of the configuration the ``--auto`` run wrote."""
    return (f"{name}: ID {j.id} {j.model}, range {deg(j.min)} .. {deg(j.max)} deg, "
            f"zero_offset {j.zero_offset}, timing excess {j.timing_excess_s * 1000:.1f} ms")


def no_stop_warnings(result, url: str, config, margin_deg: float | None = None) -> list[str]:
    """One warning per joint end where probing met no stop (``RangeResult.unfound``).

    The suggested ``neck calibrate range --manual`` command carries ``--margin-deg`` when
    ``margin_deg`` (the one the user gave) is not the default, so following it keeps it."""
    from calibration.ranges import DEFAULT_MARGIN_DEG, SIDE_WORDS

    if result is None:
        return []
    words = ["neck", "calibrate", "range", "--manual", "--port", url, "--config", config]
    if margin_deg is not None and margin_deg != DEFAULT_MARGIN_DEG:
        words += ["--margin-deg", f"{margin_deg:g}"]
    manual = " ".join(shlex.quote(str(w)) for w in words)
    lines = []
    for name, side in result.unfound():
        r = result.joints[name]
        end, limit = (r.stops[1], r.max) if side == "max" else (r.stops[0], r.min)
        lines.append(
            f"WARNING: {name}: no mechanical stop found going {SIDE_WORDS[name][side]} "
            f"({side} side): the joint ran to the end of the servo's own range "
            f"({deg(end)} deg), so its {side} limit {deg(limit)} deg is that end minus the "
            f"{r.margin_deg:g} degree margin, not a stop minus the margin. Check that the "
            f"cables allow that travel (nothing else may stop the head there), or record "
            f"the range by hand: `{manual}`")
    return lines


def restored_text(restored) -> str:
    """``{joint: {reg: (found, restored)}}`` in words: each register as found -> as put
    back, torque as it ends; "nothing to restore" when no restore ran."""
    from neck_driver.control_table import Reg

    if not restored:
        return "nothing had been changed on the servos"
    parts = []
    for joint, regs in restored.items():
        if not regs:
            parts.append(f"{joint}: nothing had changed")
            continue
        words = []
        for reg, (found, value) in regs.items():
            if reg is Reg.TORQUE_ENABLE:
                words.append(f"torque {'on' if value else 'off'} as it was found")
            else:
                words.append(f"{reg.value} {found} -> {value}")
        parts.append(f"{joint}: " + ", ".join(words))
    return "restored " + "; ".join(parts)
