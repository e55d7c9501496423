"""Safety property: whatever users, scenes or command lines do, nothing unsafe reaches the wire.

For random head configurations and random sequences of ``Neck`` calls (moves to random,
NaN, infinite and out-of-range targets with random velocities and durations, stop, torque
off/on, recover, rest, waits, watchdog settings, hardware alerts, hand moves and switches
to another configuration), for random small scenes run through ``attention.trials.simulate`` with
every registered policy, and for random ``neck look`` / ``neck simulate`` arguments, the
emulator's instruction history holds no Goal Position outside the configured limits, no
EEPROM write while torque may be on, and no velocity above the joint's maximum (in register
units, per profile mode): ``wire.WireChecker``. Bad input is refused with ``LimitError``
before anything is sent, and no call fails with anything but the stack's own errors.

Hypothesis shrinks a failure to the shortest sequence of calls that produces it.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import math
from unittest import mock

import heads
import pytest
import strategies as sts
from hypothesis import HealthCheck, given, note, settings
from hypothesis import strategies as st
from wire import WireChecker, check_history

from neck_driver.control_table import HW_INPUT_VOLTAGE, HW_OVERHEATING, HW_OVERLOAD, Reg
from neck_driver.errors import LimitError, NeckError
from neck_driver.fake import ServoFault
from neck_driver.neck import Neck

SETTINGS = settings(deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                      HealthCheck.data_too_large])


# -- random API calls ------------------------------------------------------------------------

def _actions(cfg):
    vmax = min(cfg.pan.max_velocity, cfg.tilt.max_velocity)
    move = st.tuples(st.just("move"), sts.nasty_floats(cfg.pan.min, cfg.pan.max),
                     sts.nasty_floats(cfg.tilt.min, cfg.tilt.max),
                     st.one_of(sts.speeds(vmax), st.none()),
                     st.one_of(st.none(), st.none(), sts.durations()))
    simple = st.sampled_from([("stop",), ("torque_off",), ("torque_on",), ("recover",),
                              ("state",), ("rest",), ("wait",)])
    return st.one_of(
        move, move, move, simple,
        st.tuples(st.just("sleep"), st.floats(0.0, 3.0)),
        st.tuples(st.just("watchdog"), st.one_of(st.none(), st.floats(-1.0, 3.0))),
        st.tuples(st.just("alert"), st.sampled_from(["pan", "tilt"]),
                  st.sampled_from([HW_OVERLOAD, HW_OVERHEATING, HW_INPUT_VOLTAGE])),
        st.tuples(st.just("hand"), st.sampled_from(["pan", "tilt"]), st.integers(-3000, 3000)),
        st.tuples(st.just("reconfigure"), sts.head_configs(), st.booleans()),
    )


def _live_position(r):
    def position(sid, t):
        if abs(t - r.clock.now()) > 1e-9:
            return None
        return r.bus.servo(sid).get(Reg.PRESENT_POSITION)
    return position


def _apply(neck, r, checker, action):
    """Run one action; returns the Neck in use afterwards."""
    name = action[0]
    if name == "move":
        _, pan, tilt, velocity, duration = action
        neck.move_to(pan, tilt, velocity=velocity, duration=duration)
    elif name == "sleep":
        r.clock.sleep(action[1])
    elif name == "watchdog":
        neck.set_watchdog(action[1])
    elif name == "alert":
        sid = neck.config.joint(action[1]).id
        r.bus.servo(sid).trip_alert(action[2])
        checker.note_alert(sid)
    elif name == "hand":
        try:
            r.bus.servo(neck.config.joint(action[1]).id).move_by_hand(action[2])
        except ServoFault:
            pass  # torque is on: a person cannot turn it
    elif name == "reconfigure":
        _, cfg, apply = action
        neck.close()
        checker.set_config(cfg)
        try:
            neck = Neck.connect(r.url, cfg, clock=r.clock, apply=apply, torque=apply)
        except LimitError:
            return None  # refused (a joint too far outside the new range): nothing moved
    elif name == "wait":
        neck.wait(timeout=5.0)
    else:
        getattr(neck, name)()
    return neck


@settings(SETTINGS, max_examples=600)
@given(data=st.data(), cfg=sts.head_configs())
def test_random_api_calls_never_put_anything_unsafe_on_the_wire(data, cfg):
    with heads.rig(cfg) as r:
        checker = WireChecker.for_bus(r.bus, cfg, position_of=_live_position(r))
        try:
            neck = Neck.connect(r.url, cfg, clock=r.clock)
        except LimitError:
            neck = None
        try:
            checker.drain(r.bus)
            actions = data.draw(st.lists(_actions(cfg), max_size=25), label="actions")
            for action in actions:
                if neck is None:
                    break
                try:
                    neck = _apply(neck, r, checker, action)
                except LimitError:
                    # Refused input: nothing at all was sent for it.
                    sent = checker.drain(r.bus)
                    if action[0] == "move":
                        assert sent == 0, f"{action} was refused after {sent} instructions"
                except NeckError as exc:
                    note(f"{action[0]}: {type(exc).__name__}: {exc}")
                checker.drain(r.bus)
                checker.assert_safe()
        finally:
            if neck is not None:
                neck.close()
        checker.drain(r.bus)
        checker.assert_safe()


# -- random scenes through the whole attention stack --------------------------------------------

def _policies():
    from attention.policies import policy_names

    return policy_names()


@settings(SETTINGS, max_examples=150)
@given(scene=sts.scenes(), cfg=sts.head_configs(profiles=("velocity",)),
       policy=st.sampled_from(_policies()), seed=st.integers(0, 3))
def test_random_scenes_with_every_policy_are_safe_on_the_wire(scene, cfg, policy, seed):
    from attention.trials.scenario_file import parse_scenario
    from attention.trials.simulate import simulate

    scene = dict(scene, head=cfg.to_dict())
    scenario = parse_scenario(scene)
    checked = {}

    def wire(sim, report):
        checked["checker"] = check_history(sim.bus, sim.config)
        return {}

    simulate(scenario, policy, seed=seed, reporters=[wire])
    checker = checked["checker"]
    checker.assert_safe()
    assert checker.counts["goals"] > 0


@settings(SETTINGS, max_examples=30)
@given(scene=sts.scenes(), policy=st.sampled_from(_policies()))
def test_random_scenes_in_a_time_based_profile_are_safe(scene, policy):
    """Time-based goals need the start position, so this one checks live, every tick."""
    from attention.trials.scenario_file import parse_scenario
    from attention.trials.simulate import Simulation

    cfg = heads.default_config()
    cfg = dataclasses.replace(cfg, bus=dataclasses.replace(cfg.bus, profile="time"))
    scenario = parse_scenario(dict(scene, head=cfg.to_dict()))
    with Simulation(scenario, policy) as sim:
        bus, clock = sim.bus, sim.clock

        def position(sid, t):
            return bus.servo(sid).get(Reg.PRESENT_POSITION) if abs(t - clock.now()) < 1e-9 \
                else None

        checker = check_history(bus, sim.config, position_of=position)
        bus.history.clear()
        # A goal is written only inside neck.move_to, so drain right after each one.
        real_move = sim.neck.move_to

        def move_to(*args, **kwargs):
            try:
                return real_move(*args, **kwargs)
            finally:
                checker.drain(bus)

        sim.neck.move_to = move_to
        sim.run(scenario.duration)
        checker.drain(bus)
    checker.assert_safe()


# -- random command lines ----------------------------------------------------------------------

def _run_cli(argv):
    from neck_cli.main import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(argv)
        except SystemExit as e:  # argparse
            code = e.code
    return code, out.getvalue(), err.getvalue()


def _angle_texts(lo, hi):
    return st.one_of(
        st.floats(lo, hi).map(repr),
        st.floats(allow_nan=True, allow_infinity=True).map(repr),
        st.sampled_from(["nan", "inf", "-inf", "infinity", "1e309", "-1e309", "0x10", " 0.5 ",
                         "1_0", "0,5", "", "--", "-0", "+0.1", "1e-320", "½", "0.5rad",
                         repr(lo), repr(hi), repr(math.nextafter(hi, 9)),
                         repr(math.nextafter(lo, -9))]),
        st.text(max_size=8),
    )


def _expected_ok(text, lo, hi):
    try:
        v = float(text)
    except ValueError:
        return False
    return math.isfinite(v) and lo <= v <= hi


@settings(SETTINGS, max_examples=150)
@given(data=st.data(), wait=st.booleans(), as_json=st.booleans())
def test_random_neck_look_arguments(data, wait, as_json):
    cfg = heads.default_config()
    pan = data.draw(_angle_texts(cfg.pan.min, cfg.pan.max), label="pan")
    tilt = data.draw(_angle_texts(cfg.tilt.min, cfg.tilt.max), label="tilt")
    with heads.rig(cfg) as r:
        argv = ["look", "--port", r.url, f"--pan={pan}", f"--tilt={tilt}"]
        argv += ["--wait"] * wait + ["--json"] * as_json
        code, out, err = _run_cli(argv)
        checker = check_history(r.bus, cfg)
        checker.assert_safe()
        ok = _expected_ok(pan, cfg.pan.min, cfg.pan.max) and \
            _expected_ok(tilt, cfg.tilt.min, cfg.tilt.max)
        if ok:
            assert code == 0, err
            assert checker.counts["goals"] > 0
        else:
            assert code == 2, (code, err)
            assert not r.bus.history, "a refused command line reached the servos"


def _flag_values():
    return st.one_of(st.text(max_size=6), st.sampled_from(["nan", "inf", "-1", "0", "1e-9"]),
                     st.floats(0.05, 3.0).map(repr), st.integers(-3, 3).map(str))


@settings(SETTINGS, max_examples=60)
@given(scenario=st.sampled_from(["exp1", "exp2_one_table", "exp2_three_tables", "nope",
                                 "exp1.toml", ""]),
       policy=st.one_of(st.sampled_from(_policies()), st.sampled_from(_policies()),
                        st.text(max_size=5)),
       duration=st.one_of(st.none(), _flag_values()), as_json=st.booleans())
def test_random_neck_simulate_arguments(scenario, policy, duration, as_json):
    import neck_driver.fake as fake

    argv = ["simulate", scenario, f"--policy={policy}"]
    if duration is not None:
        argv.append(f"--duration={duration}")
    argv += ["--json"] * as_json
    buses = []
    real_register = fake.register_bus

    def register(name, bus):
        buses.append(bus)
        return real_register(name, bus)

    try:
        d = float(duration) if duration is not None else 120.0
    except ValueError:
        d = math.nan
    long_run = math.isfinite(d) and d > 3.0
    if long_run:
        argv = [a for a in argv if not a.startswith("--duration")] + ["--duration=2.5"]
    with mock.patch.object(fake, "register_bus", register):
        code, out, err = _run_cli(argv)
    for bus in buses:
        check_history(bus, heads.default_config()).assert_safe()
    assert code in (0, 2), (code, err)
    if code == 2:
        assert not buses or not any(b.history for b in buses)


# -- regressions of what the properties found ------------------------------------------------

def _time_config(vmax=1.0, amax=0.4):
    cfg = heads.default_config()
    # A range far from the servo's centre: torque_on must bring the joint back into it.
    pan = dataclasses.replace(cfg.pan, min=-3.14, max=-3.13, max_velocity=vmax,
                              max_acceleration=amax)
    return dataclasses.replace(cfg, pan=pan, rest=None,
                               bus=dataclasses.replace(cfg.bus, profile="time"))


def _live_checker(r, cfg):
    return WireChecker.for_bus(r.bus, cfg, position_of=_live_position(r))


def test_time_based_hold_comes_back_into_range_within_the_limits(rig):
    cfg = _time_config()
    r = rig(cfg)
    checker = _live_checker(r, cfg)
    with Neck.connect(r.url, cfg, clock=r.clock):
        checker.drain(r.bus)
    checker.assert_safe()


def test_a_move_during_that_hold_starts_from_where_the_joint_is(rig):
    cfg = _time_config(vmax=6.0)
    r = rig(cfg)
    checker = _live_checker(r, cfg)
    with Neck.connect(r.url, cfg, clock=r.clock) as neck:
        checker.drain(r.bus)
        neck.move_to(-3.135, 0.0)   # right away: the joint is still near the centre
        checker.drain(r.bus)
    checker.assert_safe()


def test_unapplied_neck_speaks_the_profile_mode_of_the_servos(rig):
    cfg = _time_config(vmax=6.0)
    r = rig(cfg)
    with Neck.connect(r.url, cfg, clock=r.clock):
        pass
    velocity_cfg = dataclasses.replace(cfg, bus=dataclasses.replace(cfg.bus, profile="velocity"))
    checker = _live_checker(r, velocity_cfg)
    r.bus.history.clear()
    with Neck.connect(r.url, velocity_cfg, clock=r.clock, apply=False, torque=False) as neck:
        assert neck.mode == "time"
        neck.stop()
        checker.drain(r.bus)
    checker.assert_safe()


@pytest.mark.parametrize("argv", [["look", "--port", "fake://x", "--pan=--", "--tilt=0"],
                                  ["simulate", "exp1", "--seed=1", "--duration=1"]])
def test_bad_command_lines_found_by_the_properties_exit_2(argv):
    code, _, err = _run_cli(argv)
    assert code == 2 and "Traceback" not in err
