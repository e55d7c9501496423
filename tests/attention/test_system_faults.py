"""The fault policy AttentionSystem shares with simulated runs, on the embedded system.

Every test runs the whole stack in the caller's thread on a SimClock over fake:// (the
emulator on the same clock), with faults scripted at clock times through ``hooks``: they
are deterministic and fast.
"""

from __future__ import annotations

import logging
import threading
import time

import pytest
from system_rig import bus_names, demo_graph, run_with, scene  # on sys.path: conftest.py

from attention import AttentionSystem, FaultPolicy
from attention.clients import ObjectClient
from attention.faults import AdapterLost, AlertStop, FaultMonitor, ServoLost, classify
from attention.server import ServerListener
from neck_driver.control_table import HW_INPUT_VOLTAGE, HW_OVERHEATING, HW_OVERLOAD
from neck_driver.errors import CorruptPacket, HardwareAlert, PortError, ServoTimeout
from neck_driver.fake import EmulatedServo, FakeBus, unregister_bus
from neck_driver.neck import Neck

# -- communication faults -----------------------------------------------------------------------

def test_a_drop_burst_is_ridden_out_at_the_loop_rate(sim_head):
    neck, bus, clock = sim_head()

    def drop(p):
        def fn(b):
            b.faults.drop = p
        return fn

    system, s, script = run_with(neck, bus, [(3.0, drop(1.0)), (3.3, drop(0.0))])
    f = s["faults"]
    assert s["error"] is None and s["stopped"] == "duration"
    assert f["failed_cycles"] >= 3 and f["outages"] == 1 and f["retries"] >= 6
    assert 0.25 <= f["longest_outage_s"] <= 0.4
    # the loop kept its rate: one failed transaction per tick at most, ~12 in 0.3 s
    assert f["failed_cycles"] <= 0.3 / system.tick + 2
    assert s["attended"] >= 6


def test_random_drops_and_corruption_are_retried_and_counted(sim_head):
    neck, bus, clock = sim_head()

    def noisy(b):
        b.faults.drop = b.faults.corrupt = 0.01

    _, s, _ = run_with(neck, bus, [(0.0, noisy)], duration=60.0)
    f = s["faults"]
    assert s["error"] is None and f["retries"] > 0 and (f["timeouts"] + f["corrupt"]) > 0
    assert s["attended"] > 30


def test_a_servo_that_returns_within_the_grace_period_is_resumed(sim_head):
    neck, bus, clock = sim_head()
    _, s, _ = run_with(neck, bus, [(3.0, lambda b: b.vanish(1, 1.5))])
    f = s["faults"]
    assert s["error"] is None and f["outages"] == 1 and f["reconfigured"] >= 1
    assert 1.4 <= f["longest_outage_s"] <= 1.6
    assert s["attended"] >= 6


def test_the_grace_period_is_configurable(sim_head):
    neck, bus, clock = sim_head()
    _, s, _ = run_with(neck, bus, [(2.0, lambda b: b.vanish(2, 3.0))],
                       faults=FaultPolicy(lost_after_s=4.0))
    assert s["error"] is None and s["faults"]["outages"] == 1


def test_a_vanished_servo_ends_the_run_after_the_grace_period(sim_head):
    neck, bus, clock = sim_head()
    system, s, _ = run_with(neck, bus, [(3.0, lambda b: b.vanish(2))], duration=30.0)
    assert isinstance(system.error, ServoLost) and system.error.servo_id == 2
    assert system.error.silent_s >= 2.0 and system.error.failures >= 3
    assert s["stopped"] == "fault" and s["error"]["kind"] == "servo_lost"
    assert 5.0 <= s["duration_s"] <= 5.5       # vanished at 3 s, 2 s of grace
    assert not system.running


# -- hardware alerts ----------------------------------------------------------------------------

def trip(servo_id, flags):
    def fn(b):
        b[servo_id].trip_alert(flags)
    return fn


def test_an_overload_is_reported_with_joint_and_flags_and_recovered(sim_head):
    neck, bus, clock = sim_head()
    system, s, script = run_with(neck, bus, [(3.0, trip(1, HW_OVERLOAD))], duration=10.0)
    assert s["error"] is None and s["faults"]["recoveries"] == 1
    (a,) = s["alerts"]
    assert a["joint"] == "pan" and a["servo_id"] == 1 and a["names"] == ["overload"]
    assert a["flags"] == HW_OVERLOAD and a["action"] == "recover"
    assert 0 <= a["time"] - 3.0 <= system.tick + 1e-6   # seen on the next read
    assert bus[1].torque and bus[2].torque
    assert s["watchdog"] == 0                           # the head settled before moving on
    assert s["attended"] >= 6


def test_more_overloads_than_the_budget_stop_with_torque_off(sim_head):
    neck, bus, clock = sim_head()
    steps = [(t, trip(1, HW_OVERLOAD)) for t in (2.0, 3.0, 4.0, 5.0)]
    system, s, _ = run_with(neck, bus, steps, duration=20.0)
    assert isinstance(system.error, AlertStop)
    assert system.error.joint == "pan" and system.error.names == ("overload",)
    assert [a["action"] for a in s["alerts"]] == ["recover"] * 3 + ["stop"]
    assert s["faults"]["recoveries"] == 3 and s["error"]["kind"] == "alert"
    assert not bus[1].torque and not bus[2].torque


def test_the_budget_is_per_window(sim_head):
    neck, bus, clock = sim_head()
    steps = [(t, trip(1, HW_OVERLOAD)) for t in (2.0, 4.0, 6.0, 8.0, 10.0)]
    _, s, _ = run_with(neck, bus, steps, duration=12.0,
                       faults=FaultPolicy(max_recoveries=2, recovery_window_s=3.0))
    assert s["error"] is None and s["faults"]["recoveries"] == 5


@pytest.mark.parametrize("flags, name", [(HW_OVERHEATING, "overheating"),
                                         (HW_INPUT_VOLTAGE, "input voltage")])
def test_alerts_a_reboot_does_not_cure_stop_at_once(sim_head, flags, name):
    neck, bus, clock = sim_head()
    system, s, _ = run_with(neck, bus, [(3.0, trip(2, flags))])
    assert isinstance(system.error, AlertStop) and system.error.names == (name,)
    assert system.error.joint == "tilt" and s["faults"]["recoveries"] == 0
    assert not bus[1].torque and not bus[2].torque


def test_the_policy_may_recover_from_other_alerts(sim_head):
    neck, bus, clock = sim_head()
    _, s, _ = run_with(neck, bus, [(3.0, trip(2, HW_OVERHEATING))],
                       faults=FaultPolicy(recover_alerts={"overload", "overheating"}))
    assert s["error"] is None and s["faults"]["recoveries"] == 1


def test_an_alert_latched_before_the_start_is_handled_by_the_policy(sim_head):
    neck, bus, clock = sim_head()
    bus[1].trip_alert(HW_OVERLOAD)
    _, s, _ = run_with(neck, bus, duration=5.0)
    assert s["error"] is None and s["faults"]["recoveries"] == 1 and s["attended"] >= 2


class Faults(ServerListener):
    """Records what the server reports: unreachable points and fault events."""

    def __init__(self):
        self.unreachable: list[tuple[str, str, float]] = []
        self.faults: list[tuple[str, dict, float]] = []
        self.targets: list[tuple[tuple[str, ...], float]] = []
        self.attended: set[str] = set()

    def on_attend(self, ids, t, how):
        self.attended.update(ids)

    def on_unreachable(self, pid, reason, t):
        self.unreachable.append((pid, reason, t))

    def on_fault(self, kind, info, t):
        self.faults.append((kind, info, t))

    def on_fixation(self, decision, t):
        self.targets.append((tuple(decision.targets), t))


# The near table's two near points (tilt -0.94 rad) lie beyond a tilt hard stop at -0.7
# rad; every other point (the near table's others down to -0.5, the far table's) is above.
HARD_STOP_SCENE = (("t1", (1.0, 0.0, 0.0)), ("t2", (2.0, 0.0, 0.0)))
LOW = {"table.t1.4", "table.t1.5"}
TILT_STOP = {"stops": (-0.7, 1.0), "overload_time": 0.3}


def test_a_target_behind_a_hard_stop_is_blocked_after_the_overload_and_the_run_goes_on(
        sim_head, emulator_dynamics):
    # On the ideal model pressing on the stop overloads the servo; the motor model presses
    # with the P loop's 5 PWM units per tick, under the 90 % of stall current its overload
    # needs (the goals lie 0.24 rad past the stop): the head stalls instead, and the same
    # points are blocked as stalled, with no alert.
    neck, bus, clock = sim_head(tilt=TILT_STOP)
    rec = Faults()
    sc = scene(duration=25.0, tables=HARD_STOP_SCENE)
    system, s, _ = run_with(neck, bus, duration=25.0, sc=sc, listeners=[rec])
    assert s["error"] is None and s["stopped"] == "duration"      # no AlertStop
    alerts = [a for a in s["alerts"] if a["action"] != "warn"]
    why = "blocked: overload" if emulator_dynamics == "ideal" else "blocked: stalled"
    if emulator_dynamics == "ideal":
        assert alerts and all(a["joint"] == "tilt" and a["names"] == ["overload"]
                              and a["action"] == "recover" for a in alerts)
        assert 1 <= s["faults"]["recoveries"] <= 2                 # not 4 in 1.2 s
        assert s["faults"]["blocked"] == s["faults"]["recoveries"]  # one block per overload
    else:
        assert alerts == [] and s["faults"]["stalls"] >= 1 and s["faults"]["blocked"] >= 1
    # The points the head was stopped on are reported, as blocked, and nothing else is.
    blocked = {pid for pid, reason, _ in rec.unreachable if reason == why}
    assert blocked == LOW
    assert set(s["unreachable"]) == blocked
    # Once blocked, never targeted again within the cool-down (30 s > the run).
    t_blocked = {pid: t for pid, reason, t in rec.unreachable if reason == why}
    for targets, t in rec.targets:
        for pid in targets:
            assert pid not in t_blocked or t < t_blocked[pid], (pid, t)
    # Every other point is attended (the blocked ones only before they were blocked).
    others = {f"table.{t}.{k}" for t in ("t1", "t2") for k in range(10)} - LOW
    assert s["points"] == 20 and others <= rec.attended
    assert s["attended"] >= 2 * len(others)


def test_a_blocked_target_is_tried_again_after_the_cool_down(sim_head):
    neck, bus, clock = sim_head(tilt=TILT_STOP)
    rec = Faults()
    sc = scene(duration=30.0, tables=HARD_STOP_SCENE)
    policy = FaultPolicy(blocked_s=5.0, max_recoveries=20)
    system, s, _ = run_with(neck, bus, duration=30.0, sc=sc, listeners=[rec], faults=policy)
    assert s["error"] is None
    blocks = [(info["ids"], t) for kind, info, t in rec.faults if kind == "blocked"]
    assert blocks
    ids, t0 = blocks[0]
    # After the cool-down the same points are targeted again (and overload again).
    again = [t for targets, t in rec.targets if set(targets) & set(ids) and t > t0]
    assert again and min(again) >= t0 + 5.0 - 1e-6
    assert any(set(i) & set(ids) and t >= t0 + 5.0 for i, t in blocks[1:])


def test_blocking_can_be_turned_off(sim_head, emulator_dynamics):
    neck, bus, clock = sim_head(tilt=TILT_STOP)
    sc = scene(duration=25.0, tables=HARD_STOP_SCENE)
    system, s, _ = run_with(neck, bus, duration=25.0, sc=sc, faults=FaultPolicy(blocked_s=0))
    if emulator_dynamics == "ideal":
        assert isinstance(system.error, AlertStop)  # the old behaviour: the budget stops it
    else:   # no overload on motor (above): the head stalls, unblocked, and the run goes on
        assert system.error is None and s["faults"]["stalls"] >= 1
    assert s["unreachable"] == []


def test_an_input_voltage_out_of_range_without_an_alert_is_warned_about_and_the_run_goes_on(
        sim_head, caplog):
    # Factory Shutdown (0x34): no input voltage bit, the servo raises no alert.
    neck, bus, clock = sim_head()
    caplog.set_level(logging.WARNING, logger="attention")
    low = lambda b: b[1].set_voltage(5.0)       # noqa: E731
    good = lambda b: b[1].set_voltage(12.0)     # noqa: E731
    high = lambda b: b[2].set_voltage(15.0)     # noqa: E731
    system, s, _ = run_with(neck, bus, [(3.0, low), (5.0, good), (7.0, high)], duration=10.0)
    assert s["error"] is None and s["stopped"] == "duration"
    assert s["faults"]["voltage_warnings"] == 2 and s["faults"]["alerts"] == 0
    warns = [a for a in s["alerts"] if a["action"] == "warn"]
    assert [(a["joint"], a["voltage"]) for a in warns] == [("pan", 5.0), ("tilt", 15.0)]
    assert warns[0]["window"] == pytest.approx([6.0, 14.0])     # the XL430's range
    assert 3.0 < warns[0]["time"] <= 3.0 + 2 * system.tick + 0.01  # the second read
    assert system.status().alerts == tuple(s["alerts"])
    logged = [r.getMessage() for r in caplog.records if "input voltage" in r.getMessage()]
    assert any("pan" in m and "5.0 V" in m for m in logged)
    assert bus[1].torque and bus[2].torque and s["attended"] >= 6


def test_one_read_out_of_range_is_not_warned_about_and_the_window_is_configurable(sim_head):
    neck, bus, clock = sim_head()
    reads = []

    def blip(b):
        b[1].set_voltage(5.0)
        reads.append(0)

    class Restore(ServerListener):
        def on_sample(self, t, state, ids, xyz):
            if reads and state.pan.voltage == 5.0:
                bus[1].set_voltage(12.0)          # back after one read

    _, s, _ = run_with(neck, bus, [(2.0, blip)], duration=4.0, listeners=[Restore()])
    assert s["faults"]["voltage_warnings"] == 0
    neck, bus, clock = sim_head()
    _, s, _ = run_with(neck, bus, duration=3.0, faults=FaultPolicy(voltage_window=(12.5, 14)))
    assert s["faults"]["voltage_warnings"] == 2          # 12.0 V on both joints
    with pytest.raises(ValueError):
        FaultPolicy(voltage_window=(14.0, 6.0))
    with pytest.raises(ValueError):
        FaultPolicy(blocked_s=-1)


# -- clients --------------------------------------------------------------------------------------

def test_a_client_that_raises_is_disabled_alone_and_named(sim_head, monkeypatch, caplog):
    neck, bus, clock = sim_head()

    def broken(self, instance):
        raise ZeroDivisionError("bad point list")

    monkeypatch.setattr(ObjectClient, "points_for", broken)
    sc = scene(objects=(("cup", (1.0, 0.5, 0.0)),))
    with caplog.at_level("ERROR", logger="attention.clients"):
        _, s, _ = run_with(neck, bus, sc=sc, duration=10.0)
    assert s["error"] is None
    assert s["client_errors"] == [{"client": "object",
                                   "error": "ZeroDivisionError: bad point list"}]
    assert s["faults"]["client_errors"] == 1
    assert s["points"] == 10 and s["attended"] >= 6        # the table client kept working
    msgs = [r.getMessage() for r in caplog.records if r.name == "attention.clients"]
    assert any("object client" in m and "ZeroDivisionError" in m for m in msgs)


def test_a_client_failing_mid_run_takes_only_its_points_out(sim_head, monkeypatch):
    from attention.server import ServerListener

    neck, bus, clock = sim_head()
    sc = scene(objects=(("cup", (1.0, 0.5, 0.0)),))
    g = sc.build_graph()
    removed = []

    class Removed(ServerListener):
        def on_points_removed(self, ids, t):
            removed.extend((round(t, 3), pid) for pid in ids)

    def broken(self, instance):
        raise KeyError(instance)

    def break_it(now):
        if now >= 3.0 and not removed and "mug" not in [n.id for n in g.nodes()]:
            monkeypatch.setattr(ObjectClient, "points_for", broken)
            g.add_node("mug", "object")
            g.set_transform("robot", "mug", xyz=(1.0, -0.5, 0.0))
            g.add_edge("robot", "mug", "want_see")

    system = AttentionSystem(g, neck, hooks=[break_it], listeners=[Removed()])
    s = system.run(8.0)
    assert s["client_errors"] == [{"client": "object", "error": "KeyError: 'mug'"}]
    assert [pid for _, pid in removed] == ["object.cup.0"]     # the table's stay
    assert s["error"] is None and s["attended"] >= 4


# -- the adapter ------------------------------------------------------------------------------

def test_an_adapter_that_disappears_ends_the_run_cleanly():
    from neck_driver.clock import RealClock
    from neck_driver.fake.pty_bridge import PtyBridge

    bus = FakeBus([EmulatedServo(1), EmulatedServo(2)], clock=RealClock())
    bridge = PtyBridge(bus).start()
    try:
        with Neck.connect(bridge.path) as neck:
            system = AttentionSystem(demo_graph(), neck).start()
            time.sleep(0.3)
            bridge.close()                          # the USB cable is pulled
            assert system.wait(5.0)
            s = system.stop()
            assert isinstance(system.error, AdapterLost)
            assert s["error"]["kind"] == "adapter_lost" and s["stopped"] == "fault"
            assert not system.running
    finally:
        bridge.close()


# -- the policy's pieces ------------------------------------------------------------------------

def test_classify_sorts_errors_into_the_policy_kinds():
    assert classify(ServoTimeout("x", servo_id=1)) == "comm"
    assert classify(CorruptPacket("x")) == "comm"
    assert classify(HardwareAlert("x", flags=HW_OVERLOAD)) == "alert"
    assert classify(PortError("x", reason="disconnected")) == "adapter"
    assert classify(OSError(5, "Input/output error")) == "adapter"
    assert classify(ZeroDivisionError()) is None


def test_the_monitor_needs_both_time_and_count_to_declare_a_servo_lost():
    m = FaultMonitor(FaultPolicy(lost_after_s=1.0, lost_after_failures=3))
    e = ServoTimeout("silent", servo_id=2)
    m.comm_failed(e, 0.0)
    m.comm_failed(e, 5.0)                           # long, but only two failures
    with pytest.raises(ServoLost) as lost:
        m.comm_failed(e, 5.1)
    assert lost.value.servo_id == 2 and lost.value.failures == 3
    m = FaultMonitor(FaultPolicy(lost_after_s=1.0, lost_after_failures=3))
    for t in (0.0, 0.1, 0.2, 0.3):
        m.comm_failed(e, t)                          # many, but short
    assert m.comm_ok(0.4) == pytest.approx(0.4) and m.outages == 1 and m.streak == 0


def test_stop_during_a_silent_start_ends_the_run_without_an_error():
    name = f"sys-silent-{next(bus_names)}"
    with Neck.connect(f"fake://{name}") as neck:
        from neck_driver.fake import get_bus

        get_bus(name).vanish(2)
        system = AttentionSystem(demo_graph(), neck, faults=FaultPolicy(lost_after_s=30.0))
        timer = threading.Timer(0.3, system.stop)
        timer.start()
        t0 = time.monotonic()
        system.start()                                  # waits for the head, until stopped
        timer.join()
        s = system.stop()
        assert time.monotonic() - t0 < 3.0
        assert s["error"] is None and s["stopped"] == "stop" and s["faults"]["failed_cycles"] >= 3
        assert not system.running
    unregister_bus(name)
