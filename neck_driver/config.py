"""The head configuration: a TOML file shared by the driver, calibration and attention.

Frozen dataclasses of the file, each field validated on construction (``ConfigError``: the
dotted key and the allowed values), loading, atomic saving, the demo head. Format (schema 1)::

    schema = 1

    [pan]                       # and [tilt], same keys
    id = 1                      # Dynamixel ID, 0..252
    model = "xl430-w250"        # or "xm430-w350"
    min = -1.9                  # joint range, radians (pan + left, tilt + up)
    max = 1.9
    max_velocity = 2.0          # rad/s, also written to Velocity Limit (44)
    max_acceleration = 8.0      # rad/s^2
    reverse = false             # joint angle grows against the servo's ticks
    zero_offset = 0             # ticks: the joint is at 0 rad at tick 2048 + zero_offset
    timing_excess_s = 0.0       # optional: measured lateness of real arrivals

    [bus]
    baud = 1000000
    latency_ms = 1.0            # USB latency when sysfs does not tell (FTDI: 1 after setup)
    retries = 2                 # extra attempts after a timeout or a corrupt reply
    profile = "velocity"        # optional: "velocity" (default) or "time" (Drive Mode bit 2)

    [geometry]                  # metres, ROS axes (x forward, y left, z up)
    pan_axis = [0.18, 0.0, 1.1] # pan axis in the robot frame
    tilt_offset = [0.0, 0.0, 0.05]     # tilt axis from the pan axis, frame turned by pan
    camera_offset = [0.05, 0.0, 0.05]  # camera from the tilt axis, turned by pan and tilt

    [camera]
    hfov_deg = 58.0
    vfov_deg = 45.0
    fovea = 0.5                 # fraction of the image (the paper: the central half)

    [names]                     # optional: joint and frame names (neck_driver.names)
    [rest]                      # optional; absent means "hold where you are"
    pan = 0.0
    tilt = 0.0

    [calibration]               # optional, written by `neck calibrate`; kept as a table,
    date = 2025-06-01T10:12:00Z # validated by calibration.record
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import MISSING, asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

from .control_table import BAUD_CODES, MODEL_BY_NAME
from .errors import ConfigError
from .names import Names
from .profile import PROFILE_MODES, VELOCITY_BASED
from .units import (
    MAX_TICK,
    RAD_PER_TICK,
    RAD_S2_PER_ACCELERATION_UNIT,
    RAD_S_PER_VELOCITY_UNIT,
    JointUnits,
    ticks_to_rad,
)

SCHEMA_VERSION = 1
JOINTS = ("pan", "tilt")
# The Python SDK refuses 4.5 Mbps, so it is not offered.
ALLOWED_BAUDS = tuple(sorted(b for b in BAUD_CODES if b != 4_500_000))


def keyed(key: str | None, message: str) -> str:
    """``message`` reported under ``key``: as it is when it already begins by naming the key
    (``pan.id = 300 is outside ...``), else ``key: message`` - never the key twice."""
    if not key or (message.startswith(key) and message[len(key):len(key) + 1] in ("", " ", ":")):
        return message
    return f"{key}: {message}"


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _real(obj: Any, name: str, lo: float, hi: float, *, lo_open: bool = False,
          what: str = "") -> None:
    """Check ``obj.name`` is a finite number in [lo, hi] (or (lo, hi]); store it as float."""
    v = getattr(obj, name)
    rng = f"{'(' if lo_open else '['}{lo:g}, {hi:g}]"
    if not _is_number(v) or not math.isfinite(v):
        raise ConfigError(f"{name} must be a finite number {what}in {rng}, got {v!r}", key=name)
    if v < lo or v > hi or (lo_open and v == lo):
        raise ConfigError(f"{name} = {v!r} is outside the allowed range {rng} {what}".rstrip(),
                          key=name)
    object.__setattr__(obj, name, float(v))


def _integer(obj: Any, name: str, lo: int, hi: int) -> None:
    v = getattr(obj, name)
    if not isinstance(v, int) or isinstance(v, bool):
        raise ConfigError(f"{name} must be an integer in [{lo}, {hi}], got {v!r}", key=name)
    if not lo <= v <= hi:
        raise ConfigError(f"{name} = {v} is outside the allowed range [{lo}, {hi}]", key=name)


def _xyz(obj: Any, name: str) -> None:
    v = getattr(obj, name)
    if (not isinstance(v, (list, tuple)) or len(v) != 3
            or not all(_is_number(x) and math.isfinite(x) and abs(x) <= 10.0 for x in v)):
        raise ConfigError(f"{name} must be [x, y, z] in metres, each finite within +-10 m, "
                          f"got {v!r}", key=name)
    object.__setattr__(obj, name, tuple(float(x) for x in v))


@dataclass(frozen=True)
class JointConfig:
    """One joint: servo identity, range (rad), motion limits, direction and zero."""

    id: int
    model: str
    min: float
    max: float
    max_velocity: float
    max_acceleration: float
    reverse: bool = False
    zero_offset: int = 0
    timing_excess_s: float = 0.0

    def __post_init__(self) -> None:
        _integer(self, "id", 0, 252)
        if not isinstance(self.model, str) or self.model.lower() not in MODEL_BY_NAME:
            raise ConfigError(f"model must be one of {', '.join(sorted(MODEL_BY_NAME))}, "
                              f"got {self.model!r}", key="model")
        object.__setattr__(self, "model", self.model.lower())
        if not isinstance(self.reverse, bool):
            raise ConfigError(f"reverse must be true or false, got {self.reverse!r}",
                              key="reverse")
        # Keep the centre reachable: the zero may move by at most half a turn.
        _integer(self, "zero_offset", -2047, 2047)
        # Single-turn Position mode reaches ticks 0..4095 only (e-manual, Operating Mode).
        ends = sorted((ticks_to_rad(0, reverse=self.reverse, zero_offset=self.zero_offset),
                       ticks_to_rad(MAX_TICK, reverse=self.reverse,
                                    zero_offset=self.zero_offset)))
        what = "(single-turn Position mode with this zero_offset and reverse) "
        _real(self, "min", ends[0], ends[1], what=what)
        _real(self, "max", ends[0], ends[1], what=what)
        if self.max - self.min < 2 * RAD_PER_TICK:
            raise ConfigError(f"max ({self.max}) must exceed min ({self.min}) by at least two "
                              f"ticks", key="max")
        vmax = MODEL_BY_NAME[self.model].velocity_limit * RAD_S_PER_VELOCITY_UNIT
        _real(self, "max_velocity", RAD_S_PER_VELOCITY_UNIT, round(vmax, 3),
              what=f"rad/s (one velocity unit up to the {self.model}'s Velocity Limit) ")
        _real(self, "max_acceleration", RAD_S2_PER_ACCELERATION_UNIT, 1000.0,
              what="rad/s^2 (one Profile Acceleration unit up to 1000) ")
        _real(self, "timing_excess_s", 0.0, 1.0, what="s ")

    @property
    def units(self) -> JointUnits:
        return JointUnits(self.reverse, self.zero_offset)

    @property
    def model_number(self) -> int:
        return MODEL_BY_NAME[self.model].number

    @property
    def limits(self) -> tuple[float, float]:
        return (self.min, self.max)


@dataclass(frozen=True)
class BusConfig:
    baud: int = 1_000_000
    latency_ms: float = 1.0
    retries: int = 2
    profile: str = VELOCITY_BASED

    def __post_init__(self) -> None:
        if not isinstance(self.baud, int) or isinstance(self.baud, bool) \
                or self.baud not in ALLOWED_BAUDS:
            raise ConfigError(f"baud must be one of {', '.join(map(str, ALLOWED_BAUDS))}, "
                              f"got {self.baud!r}", key="baud")
        _real(self, "latency_ms", 0.0, 255.0, what="ms ")
        _integer(self, "retries", 0, 10)
        if self.profile not in PROFILE_MODES:
            raise ConfigError(f"profile must be one of {', '.join(PROFILE_MODES)}, got "
                              f"{self.profile!r}", key="profile")


@dataclass(frozen=True)
class Geometry:
    """Metres. Pan axis in the robot frame; tilt axis from the pan axis (frame turned by
    pan); camera from the tilt axis (frame turned by pan and tilt)."""

    pan_axis: tuple[float, float, float]
    tilt_offset: tuple[float, float, float]
    camera_offset: tuple[float, float, float]

    def __post_init__(self) -> None:
        for f in fields(self):
            _xyz(self, f.name)


@dataclass(frozen=True)
class CameraConfig:
    hfov_deg: float
    vfov_deg: float
    fovea: float

    def __post_init__(self) -> None:
        _real(self, "hfov_deg", 0.0, 179.0, lo_open=True, what="degrees ")
        _real(self, "vfov_deg", 0.0, 179.0, lo_open=True, what="degrees ")
        _real(self, "fovea", 0.0, 1.0, lo_open=True, what="(fraction of the image) ")


def _prefixed(prefix: str, build, *args, **kwargs):
    """Run ``build`` and give any ConfigError the full dotted key (``pan.max_velocity``)."""
    try:
        return build(*args, **kwargs)
    except ConfigError as e:
        key = f"{prefix}.{e.key}" if e.key else prefix
        msg = str(e)
        msg = f"{prefix}.{msg}" if e.key and keyed(e.key, msg) == msg else keyed(key, msg)
        raise ConfigError(msg, key=key) from None


@dataclass(frozen=True)
class HeadConfig:
    schema: int
    pan: JointConfig
    tilt: JointConfig
    bus: BusConfig = field(default_factory=BusConfig)
    geometry: Geometry = field(default_factory=lambda: DEFAULT_GEOMETRY)
    camera: CameraConfig = field(default_factory=lambda: DEFAULT_CAMERA)
    rest: tuple[float, float] | None = None
    names: Names = field(default_factory=lambda: Names())
    # The [calibration] record: metadata, so it takes no part in comparisons or hashing.
    calibration: dict | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        if self.calibration is not None and not isinstance(self.calibration, dict):
            raise ConfigError("calibration must be a table ([calibration])", key="calibration")
        if self.schema != SCHEMA_VERSION or isinstance(self.schema, bool):
            raise ConfigError(f"schema {self.schema!r} is not supported; this version reads "
                              f"schema {SCHEMA_VERSION}", key="schema")
        if self.pan.id == self.tilt.id:
            raise ConfigError(f"tilt.id must differ from pan.id ({self.pan.id})", key="tilt.id")
        if self.rest is not None:
            if not isinstance(self.rest, (tuple, list)) or len(self.rest) != 2:
                raise ConfigError("rest must be (pan, tilt)", key="rest")
            for name, v in zip(JOINTS, self.rest):
                j = self.joint(name)
                if not _is_number(v) or not math.isfinite(v) or not j.min <= v <= j.max:
                    raise ConfigError(f"rest.{name} = {v!r} must lie in the {name} range "
                                      f"[{j.min:g}, {j.max:g}] rad", key=f"rest.{name}")
            object.__setattr__(self, "rest", tuple(float(v) for v in self.rest))

    def joint(self, name: str) -> JointConfig:
        if name not in JOINTS:
            raise KeyError(f"no joint {name!r}; joints are {JOINTS}")
        return self.pan if name == "pan" else self.tilt

    @property
    def joints(self) -> dict[str, JointConfig]:
        return {"pan": self.pan, "tilt": self.tilt}

    # -- dict form ------------------------------------------------------------------------

    @classmethod
    def from_dict(cls, d: dict) -> HeadConfig:
        if not isinstance(d, dict):
            raise ConfigError("a head configuration is a table of tables", key=None)
        _refuse_unknown(d, {"schema", "pan", "tilt", "bus", "geometry", "camera", "rest",
                            "names", "calibration"}, "")
        if "schema" not in d:
            raise ConfigError(f"missing schema (this version reads schema {SCHEMA_VERSION})",
                              key="schema")
        if d["schema"] != SCHEMA_VERSION or isinstance(d["schema"], bool):
            raise ConfigError(f"schema {d['schema']!r} is not supported; this version reads "
                              f"schema {SCHEMA_VERSION}", key="schema")
        joints = {name: _prefixed(name, _build, JointConfig, _table(d, name, True), name)
                  for name in JOINTS}
        bus = _prefixed("bus", _build, BusConfig, _table(d, "bus", False), "bus")
        geometry = _prefixed("geometry", _build, Geometry, _table(d, "geometry", True),
                             "geometry")
        camera = _prefixed("camera", _build, CameraConfig, _table(d, "camera", True), "camera")
        rest = None
        if "rest" in d:
            r = _table(d, "rest", True)
            _refuse_unknown(r, {"pan", "tilt"}, "rest.")
            for name in JOINTS:
                if name not in r:
                    raise ConfigError(f"rest.{name} is missing (give both pan and tilt, or "
                                      f"leave [rest] out to hold position)", key=f"rest.{name}")
            rest = (r["pan"], r["tilt"])
        return cls(d["schema"], joints["pan"], joints["tilt"], bus, geometry, camera, rest,
                   _prefixed("names", _build, Names, _table(d, "names", False), "names"),
                   d.get("calibration"))

    def to_dict(self) -> dict:
        out: dict[str, Any] = {"schema": self.schema}
        for name, j in self.joints.items():
            out[name] = {f.name: getattr(j, f.name) for f in fields(j)}
        out["bus"] = {f.name: getattr(self.bus, f.name) for f in fields(self.bus)}
        out["geometry"] = {f.name: list(getattr(self.geometry, f.name))
                           for f in fields(self.geometry)}
        out["camera"] = {f.name: getattr(self.camera, f.name) for f in fields(self.camera)}
        if self.rest is not None:
            out["rest"] = {"pan": self.rest[0], "tilt": self.rest[1]}
        out.update({"names": asdict(self.names)} if self.names != Names() else {})
        if self.calibration:
            out["calibration"] = self.calibration
        return out


def _table(d: dict, name: str, required: bool) -> dict:
    t = d.get(name)
    if t is None:
        if required:
            raise ConfigError(f"missing table [{name}]", key=name)
        return {}
    if not isinstance(t, dict):
        raise ConfigError(f"{name} must be a table ([{name}]), got {type(t).__name__}", key=name)
    return t


def _refuse_unknown(t: dict, allowed: set[str], prefix: str) -> None:
    for k in t:
        if k not in allowed:
            raise ConfigError(f"{prefix}{k} is not a known key; allowed keys: "
                              f"{', '.join(sorted(allowed))}", key=f"{prefix}{k}")


def _build(cls, t: dict, name: str):
    names = {f.name for f in fields(cls)}
    _refuse_unknown(t, names, "")
    required = [f.name for f in fields(cls)
                if f.default is MISSING and f.default_factory is MISSING]
    for k in required:
        if k not in t:
            raise ConfigError(f"missing key (required: {', '.join(required)})", key=k)
    return cls(**t)


# ---------------------------------------------------------------------------------------
# Files

def load_config(path: str | os.PathLike) -> HeadConfig:
    """Read and validate a head configuration file (``ConfigError`` with key and path)."""
    from neck_driver.files import read_toml

    p = Path(path)
    data = read_toml(p)
    try:
        return HeadConfig.from_dict(data)
    except ConfigError as e:
        raise ConfigError(f"{p}: {keyed(e.key, str(e))}", key=e.key, path=str(p)) from None


def dumps_config(cfg: HeadConfig) -> str:
    import tomli_w

    head = (f"# Head configuration of the neck stack (schema {cfg.schema}).\n"
            "# Angles in radians (pan + left, tilt + up), velocities rad/s, accelerations\n"
            "# rad/s^2, lengths metres. Omit [rest] to hold position when idle.\n\n")
    text = tomli_w.dumps(cfg.to_dict())
    # tomli-w writes every array one item a line; numeric xyz reads better inline.
    text = _NUMERIC_ARRAY.sub(
        lambda m: "[" + ", ".join(x.strip().rstrip(",") for x in m.group(1).splitlines()) + "]",
        text)
    return head + text


_NUMERIC_ARRAY = re.compile(r"\[\n((?:[ ]+[-+0-9.eE]+,\n)+)\]")


def save_config(cfg: HeadConfig, path: str | os.PathLike) -> None:
    """Write ``cfg`` atomically: a temporary file in the same directory, then os.replace."""
    from neck_driver.files import atomic_write_text

    atomic_write_text(path, dumps_config(cfg))


# The demo head: the paper's TIAGo-like neck on two XL430-W250 at 1 Mbps.
# Pan axis 0.18 m ahead of the robot origin at 1.1 m height; tilt axis 0.05 m above the
# pan axis; camera 0.05 m ahead of and 0.05 m above the tilt axis.
DEFAULT_GEOMETRY: Geometry = Geometry((0.18, 0.0, 1.1), (0.0, 0.0, 0.05), (0.05, 0.0, 0.05))
# An Xtion-class RGB-D camera as on TIAGo: 58 x 45 deg; the fovea is the central half.
DEFAULT_CAMERA: CameraConfig = CameraConfig(58.0, 45.0, 0.5)


def default_config() -> HeadConfig:
    """The demo head. Its ranges cover every point of the three demo tables at (1, 0, 0),
    (1.5, 2, 0) and (1.5, -2, 0) (points up to 0.6 m from a table centre, z 0.75..1.0);
    a test checks that with the head's kinematics."""
    pan = JointConfig(id=1, model="xl430-w250", min=-1.9, max=1.9, max_velocity=2.0,
                      max_acceleration=8.0)
    tilt = JointConfig(id=2, model="xl430-w250", min=-1.3, max=0.6, max_velocity=2.0,
                       max_acceleration=8.0)
    return HeadConfig(SCHEMA_VERSION, pan, tilt, BusConfig(), DEFAULT_GEOMETRY, DEFAULT_CAMERA,
                      rest=(0.0, 0.0))
