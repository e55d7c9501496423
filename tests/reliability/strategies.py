"""Hypothesis strategies shared by the reliability tests: head configurations, nasty numbers,
small scenes.

``head_configs()`` draws valid ``HeadConfig``s over the whole space the validator allows
(range anywhere in the single-turn window for the drawn zero offset and direction, any
velocity up to the model's Velocity Limit, velocity- or time-based profile, optional rest
pose). ``nasty_floats(lo, hi)`` mixes ordinary values with the ones that break code: NaN,
infinities, the limits themselves and their neighbours, huge and tiny magnitudes, ints,
bools. ``scenes()`` draws scenario dictionaries (see ``attention.trials.scenario_file``).
"""

from __future__ import annotations

import dataclasses
import math

from hypothesis import strategies as st

from neck_driver.config import BusConfig, HeadConfig, JointConfig, default_config
from neck_driver.units import RAD_PER_TICK, RAD_S_PER_VELOCITY_UNIT, ticks_to_rad

XL430_VMAX = round(265 * RAD_S_PER_VELOCITY_UNIT, 3)


@st.composite
def joint_configs(draw, servo_id: int) -> JointConfig:
    reverse = draw(st.booleans())
    zero = draw(st.integers(-1000, 1000))
    first, last = sorted((ticks_to_rad(0, reverse=reverse, zero_offset=zero),
                          ticks_to_rad(4095, reverse=reverse, zero_offset=zero)))
    a = draw(st.floats(0.0, 1.0))
    b = draw(st.floats(0.0, 1.0))
    ends = (first + 1e-9, last - 1e-9)
    lo, hi = sorted((ends[0] + a * (ends[1] - ends[0]), ends[0] + b * (ends[1] - ends[0])))
    if hi - lo < 3 * RAD_PER_TICK:
        hi = min(lo + 3 * RAD_PER_TICK, ends[1])
        lo = hi - 3 * RAD_PER_TICK
    vmax = draw(st.one_of(st.just(XL430_VMAX), st.floats(0.05, XL430_VMAX)))
    amax = draw(st.one_of(st.just(0.4), st.floats(0.4, 60.0)))
    return JointConfig(id=servo_id, model="xl430-w250", min=lo, max=hi, max_velocity=vmax,
                       max_acceleration=amax, reverse=reverse, zero_offset=zero)


@st.composite
def head_configs(draw, profiles=("velocity", "time")) -> HeadConfig:
    base = default_config()
    pan = draw(joint_configs(1))
    tilt = draw(joint_configs(2))
    profile = draw(st.sampled_from(profiles))
    rest = None
    if draw(st.booleans()):
        rest = (pan.min + draw(st.floats(0, 1)) * (pan.max - pan.min),
                tilt.min + draw(st.floats(0, 1)) * (tilt.max - tilt.min))
        rest = tuple(min(max(v, j.min), j.max) for v, j in zip(rest, (pan, tilt)))
    return dataclasses.replace(base, pan=pan, tilt=tilt, rest=rest,
                               bus=BusConfig(base.bus.baud, base.bus.latency_ms, base.bus.retries,
                                             profile))


def nasty_floats(lo: float, hi: float):
    """Numbers around and outside [lo, hi], and values that are not numbers of radians."""
    edges = [lo, hi, math.nextafter(lo, -math.inf), math.nextafter(hi, math.inf),
             lo - RAD_PER_TICK / 2, hi + RAD_PER_TICK / 2, 0.0, -0.0]
    return st.one_of(
        st.floats(lo, hi),
        st.sampled_from(edges),
        st.floats(allow_nan=True, allow_infinity=True),
        st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -1e308, 5e-324, 1e-300]),
        st.integers(-5, 5),
        st.sampled_from([True, False, None, "0.5", b"\x00", [0.1], complex(1, 0)]),
    )


def speeds(vmax: float):
    """Velocities (rad/s) and durations (s) a caller might pass: valid, odd and wrong."""
    return st.one_of(
        st.none(), st.floats(0.001, vmax), st.sampled_from([vmax, math.nextafter(vmax, 9e9)]),
        st.floats(allow_nan=True, allow_infinity=True),
        st.sampled_from([0, 0.0, -1.0, 1e-300, 1e300, math.nan, math.inf, True]))


def durations():
    return st.one_of(
        st.none(), st.floats(0.001, 40.0),
        st.floats(allow_nan=True, allow_infinity=True),
        st.sampled_from([0, 0.0, -0.5, 1e-9, 32.767, 32.768, 1e300, math.nan, math.inf]))


# -- scenes ------------------------------------------------------------------------------------

TYPES = ("table", "person", "object")


@st.composite
def scenes(draw, duration: float = 4.0, max_things: int = 4) -> dict:
    """A scenario dict: a few things around the robot, want_see edges and events."""
    n = draw(st.integers(1, max_things))
    nodes = [{"id": "robot", "type": "robot"}]
    edges = []
    names = []
    for i in range(n):
        kind = draw(st.sampled_from(TYPES))
        name = f"{kind}{i}"
        names.append(name)
        nodes.append({"id": name, "type": kind})
        r = draw(st.floats(0.6, 4.0))
        bearing = draw(st.floats(-math.pi, math.pi))
        z = draw(st.floats(-0.5, 1.0))
        edges.append({"source": "robot", "target": name,
                      "xyz": [r * math.cos(bearing), r * math.sin(bearing), z],
                      "rpy": [0.0, 0.0, draw(st.floats(-math.pi, math.pi))]})
    wanted = set(draw(st.sets(st.sampled_from(names))))
    for name in sorted(wanted):
        edges.append({"source": "robot", "target": name, "content": "want_see"})
    events = []
    times = sorted(draw(st.lists(st.floats(0.0, duration), max_size=6)))
    for at in times:
        name = draw(st.sampled_from(names))
        if name in wanted:
            events.append({"at": at, "action": "remove_edge", "source": "robot",
                           "target": name, "content": "want_see"})
            wanted.discard(name)
        else:
            events.append({"at": at, "action": "add_edge", "source": "robot", "target": name,
                           "content": "want_see"})
            wanted.add(name)
    return {"schema": 1, "duration": duration, "robot": "robot", "nodes": nodes,
            "edges": edges, "events": events}
