"""The calibrated head file: the driver's head configuration plus a ``[calibration]`` table
(the date, each servo's serial data and the measurements behind each value), read as
(``HeadConfig``, record) and written back atomically with the previous version kept as
``FILE.bak``. The configuration's own keys are ``neck_driver.config``'s. Layout (each
sub-table present once its step has run)::

    [calibration]
    date = 2025-06-01T10:12:00Z            # last write
    tool = "neck calibrate"

    [calibration.setup]                    # baud, mode, per joint changes (before, after)
    [calibration.pan.servo]                # id, model, model_number, firmware, baud
    [calibration.pan.zero]                 # method, raw_ticks, homing_offset, zero_offset, ...
    [calibration.pan.direction]            # reverse, method, observed, test_move_deg
    [calibration.pan.range]                # method, stops, margin_deg, min, max, limit ticks
    [calibration.pan.timing]               # excess_s, poll_s, and the moves:
    [[calibration.pan.timing.moves]]       # distance_rad, predicted_s, measured_s, excess_s
"""

from __future__ import annotations

import os
from dataclasses import replace
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from neck_driver.config import JOINTS, HeadConfig, dumps_config
from neck_driver.errors import ConfigError
from neck_driver.files import atomic_write_text, parse_toml, read_toml

KEY = "calibration"
TOOL = "neck calibrate"


def utc_now() -> datetime:
    return datetime.now(timezone.utc).replace(microsecond=0)


def new_record() -> dict:
    return {"date": utc_now(), "tool": TOOL}


def stamp(record: dict, step: str, data: dict, joint: str | None = None) -> dict:
    """Store ``data`` as ``record[joint][step]`` (or ``record[step]``), dated; returns it."""
    entry = dict(data)
    entry["date"] = utc_now()
    if joint is None:
        record[step] = entry
    else:
        record.setdefault(joint, {})[step] = entry
    record["date"] = entry["date"]
    return entry


def _clean(value: Any) -> Any:
    """TOML has no null: drop None entries; tuples become arrays."""
    if isinstance(value, dict):
        return {str(k): _clean(v) for k, v in value.items() if v is not None}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value if v is not None]
    return value


def _check_record(rec: Any, path: str | None) -> dict:
    if not isinstance(rec, dict):
        raise ConfigError(f"{KEY} must be a table ([{KEY}])", key=KEY, path=path)
    for name in JOINTS:
        if name in rec and not isinstance(rec[name], dict):
            raise ConfigError(f"{KEY}.{name} must be a table", key=f"{KEY}.{name}", path=path)
    if "date" in rec and not isinstance(rec["date"], (datetime, str)):
        raise ConfigError(f"{KEY}.date must be a date-time", key=f"{KEY}.date", path=path)
    return rec


def split(data: dict, path: str | None = None) -> tuple[HeadConfig, dict]:
    """(configuration, record) of a parsed head file (the record may be empty)."""
    try:
        cfg = HeadConfig.from_dict(data)
    except ConfigError as e:
        raise ConfigError(f"{path}: {e}" if path else str(e), key=e.key, path=path) from None
    return cfg, _check_record(cfg.calibration or {}, path)


def load_head(path: str | os.PathLike) -> tuple[HeadConfig, dict]:
    """Read a head file: its configuration and its calibration record ({} if none)."""
    p = Path(path)
    return split(read_toml(p), str(p))


def dumps_head(cfg: HeadConfig, record: dict) -> str:
    """The file's text: the configuration as the driver writes it, then the record."""
    text = dumps_config(replace(cfg, calibration=_clean(record) or None))
    split(parse_toml(text))  # never write a file that does not load back
    return text


def check_writable(path: str | os.PathLike) -> None:
    """``ConfigError`` (bad input) unless ``save_head`` can write ``path``: checked before a
    procedure moves anything, so no calibration is lost to a file it cannot write. The
    test is a real one: a temporary file is created beside it and removed."""
    import tempfile

    p = Path(path)
    parent = p.parent if str(p.parent) else Path(".")
    if p.exists() and not p.is_file():
        raise ConfigError(f"{p} is not a regular file: give the path of a head file to write",
                          path=str(p))
    if not parent.is_dir():
        raise ConfigError(f"cannot write {p}: the directory {parent} does not exist",
                          path=str(p))
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".check", dir=parent)
    except OSError as e:
        raise ConfigError(f"cannot write {p}: {e.strerror or e} (in {parent}); choose a "
                          "writable place", path=str(p)) from None
    os.close(fd)
    os.unlink(tmp)


def save_head(cfg: HeadConfig, record: dict, path: str | os.PathLike) -> Path | None:
    """Write atomically; the previous file (if any) becomes ``FILE.bak``. Returns its path."""
    return atomic_write_text(path, dumps_head(cfg, record), backup=True)
