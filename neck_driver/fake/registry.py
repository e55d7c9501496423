"""Named emulated buses, so that a URL (``fake://NAME``) can find the bus a test built.

Owns: the process-wide name -> ``FakeBus`` map, the demo bus (the ready pan/tilt pair) and
building a bus from ``fake://`` query options. It does not own the pyserial face
(``protocol_fake``), which only looks buses up here.

Query options of ``fake://NAME?...`` (all optional; they configure a bus only when NAME is
not registered yet, and the bus is then registered under NAME so reopening shares it):

==============  ======================================================================
``servos``      ``ID:MODEL`` list, comma separated, e.g. ``1:xl430-w250,2:xm430-w350``
                (default: ``1:xl430-w250,2:xl430-w250``)
``baud``        the servos' baud rate in bps (default 1000000)
``return_delay``  Return Delay Time register value for every servo (default 0)
``stops``       hard stops ``ID:LO:HI`` in radians from the centre, comma separated,
                e.g. ``1:-1.5:1.5,2:-0.5:0.8``
``drop``, ``corrupt``, ``garbage``, ``truncate``   fault probabilities 0..1
``seed``        seed of the fault generator (default 0)
``wire_time``   1 to add wire time at the baud to every packet (default 0)
``clock``       ``real`` (default) or ``sim`` (a fresh ``SimClock``; reach it with
                ``get_bus(NAME).clock``)
``dynamics``    every servo's model: ``ideal`` (default, exact) or ``motor`` (PID, motor,
                load, heat; ``neck_driver.fake.motor``)
``load``        what the horns carry under ``dynamics=motor``: ``horn`` (default) or
                ``camera``
==============  ======================================================================

Example: ``fake://x?servos=1:xl430-w250,2:xm430-w350&baud=57600&drop=0.01&seed=3``.

``servos`` and ``stops`` are lists of entries that each name their servo, so they may also
be given once per servo: ``stops=1:-1.5:1.5&stops=2:-0.5:0.8`` means the same as
``stops=1:-1.5:1.5,2:-0.5:0.8``. Blank entries are skipped in both (``servos=`` alone, or
only blank entries, is the default pair). A servo ID listed twice in either, hard stops for an ID
that is not on the bus, and any other option given more than once (which of two bauds?)
are errors, never a silent choice.
``fake://demo`` with no options is the demo pair: IDs 1 (pan) and 2 (tilt), XL430-W250,
1 Mbps, Return Delay 0, factory profile registers (0: no profile), no hard stops.
"""

from __future__ import annotations

import threading
from urllib.parse import parse_qs

from neck_driver.clock import RealClock, SimClock
from neck_driver.control_table import BAUD_CODES
from neck_driver.fake.bus import FakeBus
from neck_driver.fake.dynamics import check_name
from neck_driver.fake.faults import Faults
from neck_driver.fake.plant import load_by_name
from neck_driver.fake.servo import EmulatedServo

DEMO_NAME = "demo"
_OPTIONS = {"servos", "baud", "return_delay", "stops", "drop", "corrupt", "garbage",
            "truncate", "seed", "wire_time", "clock", "dynamics", "load"}
_LISTS = ("servos", "stops")  # lists of per-servo entries: repeating the key adds entries

_lock = threading.Lock()
_buses: dict[str, FakeBus] = {}
_origin: dict[str, str] = {}  # name -> the query string that built it ("" = registered)


def register_bus(name: str, bus: FakeBus) -> FakeBus:
    """Make ``bus`` reachable as ``fake://name`` (replacing any bus of that name)."""
    with _lock:
        _buses[name] = bus
        _origin[name] = ""
    return bus


def unregister_bus(name: str) -> FakeBus | None:
    """Forget the bus of that name (a later ``fake://demo`` builds a fresh demo)."""
    with _lock:
        _origin.pop(name, None)
        return _buses.pop(name, None)


def get_bus(name: str) -> FakeBus:
    """The registered bus of that name (``KeyError`` if none)."""
    with _lock:
        try:
            return _buses[name]
        except KeyError:
            raise KeyError(f"no emulated bus named {name!r}; registered: "
                           f"{sorted(_buses) or 'none'}") from None


def demo_bus(clock=None, *, stops: dict[int, tuple[float, float]] | None = None,
             seed: int = 0) -> FakeBus:
    """The demo pan/tilt pair: ID 1 pan and ID 2 tilt, XL430-W250, 1 Mbps, Return Delay 0."""
    stops = stops or {}
    servos = [EmulatedServo(i, "xl430-w250", baud=1_000_000, return_delay=0, stops=stops.get(i))
              for i in (1, 2)]
    return FakeBus(servos, clock=clock, seed=seed)


def bus_for_url(name: str, query: str = "") -> FakeBus:
    """The bus a ``fake://name?query`` URL means: the registered one, else a new one."""
    with _lock:
        bus = _buses.get(name)
        if bus is not None:
            if query and query != _origin.get(name):
                raise ValueError(f"fake://{name} is already registered; its options cannot "
                                 f"be changed by a URL (got {query!r})")
            return bus
        bus = build_bus(query) if query or name != DEMO_NAME else demo_bus()
        _buses[name] = bus
        _origin[name] = query
        return bus


def build_bus(query: str) -> FakeBus:
    """A bus from ``fake://`` query options (see the module docstring)."""
    opts = _options(query)
    baud = _int(opts, "baud", 1_000_000)
    if baud not in BAUD_CODES:
        raise ValueError(f"baud={baud} is not a Dynamixel rate: {sorted(BAUD_CODES)}")
    delay = _int(opts, "return_delay", 0)
    stops: dict[int, tuple[float, float]] = {}
    for item in filter(None, opts.get("stops", "").split(",")):
        try:
            sid, lo, hi = item.split(":")
            servo_id, stop = int(sid), (float(lo), float(hi))
        except ValueError:
            raise ValueError(f"stops entry {item!r} is not ID:LO:HI") from None
        if servo_id in stops:
            raise ValueError(f"stops gives servo {servo_id} twice; give one ID:LO:HI per servo")
        stops[servo_id] = stop
    dynamics = check_name(opts.get("dynamics", "ideal"))
    load = opts.get("load", "horn")
    load_by_name(load)
    servos: list[EmulatedServo] = []
    # Blank entries are skipped, as in stops (``servos=&servos=1:...``); none left is the default.
    items = [item for item in opts.get("servos", "").split(",") if item]
    for item in items or ["1:xl430-w250", "2:xl430-w250"]:
        try:
            sid, model = item.split(":")
            servo_id = int(sid)
        except ValueError:
            raise ValueError(f"servos entry {item!r} is not ID:MODEL") from None
        if any(s.id == servo_id for s in servos):
            raise ValueError(f"servos lists ID {servo_id} twice; give each servo once")
        model_key: str | int = int(model) if model.isdigit() else model
        servos.append(EmulatedServo(servo_id, model_key, baud=baud, return_delay=delay,
                                    stops=stops.get(servo_id), dynamics=dynamics, load=load))
    strays = sorted(set(stops) - {s.id for s in servos})
    if strays:
        raise ValueError(f"stops for servo(s) {strays}, which are not on the bus (servos: "
                         f"{', '.join(str(s.id) for s in servos)})")
    clock_name = opts.get("clock", "real")
    if clock_name not in ("real", "sim"):
        raise ValueError(f"clock={clock_name!r}: expected 'real' or 'sim'")
    faults = Faults(**{k: _float(opts, k) for k in ("drop", "corrupt", "garbage", "truncate")})
    return FakeBus(servos, clock=SimClock() if clock_name == "sim" else RealClock(),
                   seed=_int(opts, "seed", 0), wire_time=bool(_int(opts, "wire_time", 0)),
                   faults=faults)


def _options(query: str) -> dict[str, str]:
    """The query's options, one value each: a repeated list option joins its entries."""
    parsed = parse_qs(query, keep_blank_values=True)
    unknown = set(parsed) - _OPTIONS
    if unknown:
        raise ValueError(f"unknown fake:// option(s) {sorted(unknown)}; known: {sorted(_OPTIONS)}")
    for key, values in parsed.items():
        if len(values) > 1 and key not in _LISTS:
            given = ", ".join(f"{key}={v}" for v in values)
            raise ValueError(f"fake:// option {key} is given {len(values)} times ({given}); "
                             f"it takes one value, give it once")
    return {key: ",".join(values) for key, values in parsed.items()}


def _int(opts: dict, key: str, default: int) -> int:
    try:
        return int(opts[key]) if key in opts else default
    except ValueError:
        raise ValueError(f"fake:// option {key}={opts[key]!r} is not an integer") from None


def _float(opts: dict, key: str) -> float:
    try:
        return float(opts.get(key, 0.0))
    except ValueError:
        raise ValueError(f"fake:// option {key}={opts[key]!r} is not a number") from None
