"""Faults survived: a faulty line, a servo that vanishes, hardware alerts - the run goes on
(or stops) exactly as the fault policy (``attention.faults``) documents, every attend event
is genuine, and nothing unsafe is written meanwhile.

Every trial is the whole simulated stack (``attention.trials.simulate.Simulation`` on the bundled
``exp1`` scene, SimClock), observed by ``trials``: a reply filter that damages the line, a
listener that checks each attend event against the emulated servos' *physical* positions
and the head's kinematics, and the wire checker drained at every sample.

* 1 % of reply bytes corrupted and 1 % of replies dropped: 10 simulated minutes here (the
  full hour, and eight, run in ``tools/soak.py``); the run completes, the retries are
  counted in the report, no attend event is false.
* A servo that vanishes for 2 s mid-run: the run resumes when it returns.
* Overload at a hard stop, overheating, undervoltage injected mid-run: detected at the first
  state read after they latch (one read cycle: the server reads at least every tick) and
  handled by the policy (overload: recover, at most 3 in 60 s; the others: torque off on
  both joints, ``AlertStop``).
* Points behind a hard stop: after the overload recovery they are blocked for the
  cool-down (reported unreachable, never credited), so the run goes on with the others
  instead of overloading again until the recovery budget stops it.
"""

from __future__ import annotations

import logging
import math

import pytest
import trials

from attention.faults import AlertStop, FaultPolicy
from attention.server import ServerListener
from neck_driver.control_table import HW_INPUT_VOLTAGE, HW_OVERLOAD, Reg

TICK = 0.025
READ_CYCLE = TICK + 0.010   # one tick plus the read itself (and its retries) on the bus clock


@pytest.fixture(autouse=True)
def quiet_faults(caplog):
    # Thousands of "transaction failed" warnings: keep them out of the report.
    caplog.set_level(logging.ERROR, logger="attention")


def _genuine(result):
    g = result.genuine
    assert g.false == [], f"{len(g.false)} attend events without the head there: {g.false[:3]}"
    assert g.events == result.report["attended"] > 0


def test_ten_simulated_minutes_with_1pct_of_bytes_corrupted_and_1pct_of_replies_dropped():
    result = trials.run_trial(600.0, byte_error=0.01, drop=0.01, seed=1)
    rep = result.report
    assert result.error is None, rep["error"]
    assert rep["simulated_s"] >= 600.0
    _genuine(result)
    result.wire.assert_safe()
    inj = rep["injected"]
    # The damage really happened, at the rates asked for...
    assert 0.008 < inj["dropped_replies"] / inj["replies"] < 0.012
    assert inj["corrupted_bytes"] > 10_000 and inj["corrupted_replies"] > 0.2 * inj["replies"]
    # ... and the report counts what it cost: retries, timeouts, corrupt replies, cycles
    # ridden out at the loop's rate.
    bus = rep["bus"]
    assert bus["retries"] > 1000 and bus["timeouts"] > 0 and bus["corrupt"] > 1000
    assert rep["faults"]["failed_cycles"] > 0 and rep["faults"]["outages"] > 0
    assert rep["faults"]["longest_outage_s"] < FaultPolicy().lost_after_s
    # Every point keeps being looked at.
    assert rep["max_unattended_s"] < 60.0


def test_the_port_budget_stays_that_of_the_wire_in_a_fast_simulated_loop(rig):
    # Regression: the backlog of unanswered bytes was measured against a real clock that an
    # emulated loop outruns, so budgets grew without bound (259 ms per read after a few
    # minutes) and a dropped reply cost that much simulated time.
    from neck_driver.neck import Neck

    r = rig()
    with Neck.connect(r.url, r.config, clock=r.clock) as neck:
        for i in range(3000):
            neck.state()
            if i % 10 == 0:
                neck.move_to(0.001 * (i % 100), 0.0)
        assert neck.bus.port.last_timeout_s < 0.010


def vanish(servo_id, seconds):
    def action(sim):
        sim.bus.vanish(servo_id, seconds)
    action.__name__ = f"vanish {servo_id} for {seconds} s"
    return action


@pytest.mark.parametrize("servo_id", [1, 2])
def test_a_servo_vanishing_for_2_s_mid_run_is_resumed_when_it_returns(servo_id):
    result = trials.run_trial(60.0, events=[(20.0, vanish(servo_id, 2.0))])
    rep = result.report
    assert result.error is None, rep["error"]
    assert rep["simulated_s"] >= 60.0
    f = rep["faults"]
    assert f["outages"] == 1 and 1.8 <= f["longest_outage_s"] <= 2.05
    assert f["reconfigured"] >= 1      # silent for more than 0.5 s: configuration re-applied
    after = [t for t in result.genuine.times if t - result.genuine.t0 > 22.5]
    assert len(after) >= 10, "attention did not resume after the servo came back"
    _genuine(result)
    result.wire.assert_safe()


# -- hardware alerts --------------------------------------------------------------------------

def _alert_faults(result):
    return [(t, info) for t, kind, info in result.genuine.faults if kind == "alert"]


@pytest.mark.ideal_only("the overload at a stop is the ideal model's push rule; on motor the "
                        "P loop presses below the overload current and the head stalls "
                        "(tests/attention/test_system_faults.py)")
def test_an_overload_at_a_hard_stop_is_detected_at_once_and_recovered_by_the_policy():
    # The second table (t2, wanted for the first 30 s) lies beyond the pan joint's hard
    # stop: moving there the head pushes against it and overloads in 0.3 s.
    pushes: list[float] = []

    def watch(sim):
        servo = sim.bus.servo(sim.config.pan.id)

        def hook(now):
            since = servo.pushing_since
            if since is not None and (not pushes or pushes[-1] != since):
                pushes.append(since)
        sim.server.tick_hooks.insert(0, hook)

    result = trials.run_trial(
        30.0, servo_options={"pan": {"stops": (-0.6, 0.6), "overload_time": 0.3}}, setup=watch)
    alerts = _alert_faults(result)
    assert alerts, "no overload was detected"
    latched = [p + 0.3 for p in pushes]
    for t, info in alerts:
        assert info["joint"] == "pan" and info["names"] == ["overload"]
        # The alert is detected by the first read after it latched.
        assert any(0.0 <= t - lt <= READ_CYCLE for lt in latched), (t, latched)
    policy = FaultPolicy()
    actions = [info["action"] for _, info in alerts]
    # Recover up to max_recoveries times in any recovery window, then stop.
    assert actions[:policy.max_recoveries] == ["recover"] * min(len(actions),
                                                                policy.max_recoveries)
    if len(actions) > policy.max_recoveries:
        assert actions[policy.max_recoveries] == "stop"
        assert isinstance(result.error, AlertStop)
    else:
        assert result.error is None
    assert result.report["faults"]["recoveries"] == actions.count("recover")
    _genuine(result)
    result.wire.assert_safe()


def test_points_behind_a_hard_stop_are_blocked_after_the_overload_and_the_run_goes_on():
    # Same head and scene: the second table and the first one's far corners lie beyond
    # the pan stops. It used to overload 4 times in ~5 s and end with AlertStop.
    stop = 0.6
    blocked: dict[str, tuple[float, float]] = {}     # id -> (time, its pan aim then)
    attended: list[tuple[float, str]] = []
    pans: dict[str, float] = {}                      # id -> its latest pan aim

    class Watch(ServerListener):
        def __init__(self, sim):
            self.server = sim.server

        def _pan(self, pid):
            server = self.server
            return float(server.head.aim(server.positions()).pan[server.store.index(pid)])

        def on_unreachable(self, pid, reason, t):
            if reason == "blocked: overload":
                blocked.setdefault(pid, (t, self._pan(pid)))

        def on_attend(self, ids, t, how):
            for pid in ids:
                attended.append((t, pid))
                pans[pid] = self._pan(pid)

        def on_points_added(self, ids, t):
            for pid in ids:
                pans.setdefault(pid, math.nan)

    def setup(sim):
        sim.server.listeners.append(Watch(sim))

    # 34 s: the first block's cool-down (30 s) has not ended yet (then they are tried again).
    result = trials.run_trial(
        34.0, servo_options={"pan": {"stops": (-stop, stop), "overload_time": 0.3}},
        setup=setup)
    rep = result.report
    assert result.error is None, rep["error"]                       # no AlertStop
    assert rep["simulated_s"] >= 34.0
    alerts = _alert_faults(result)
    assert 1 <= len(alerts) <= 2 and all(i["action"] == "recover" for _, i in alerts)
    assert rep["faults"]["recoveries"] == len(alerts)
    # Every point reported blocked is behind a stop, and is not credited in its cool-down
    # (the rest of the run).
    assert blocked
    for pid, (t, pan) in blocked.items():
        assert abs(pan) > stop - 0.01, (pid, pan)
        assert not [a for a in attended if a[1] == pid and a[0] > t], pid
    # The others go on being attended: the first table's points well inside the stops
    # (every attend event is genuine: the head physically there).
    t1 = {pid for pid, pan in pans.items() if pid.startswith("table.t1.")
          and abs(pan) < stop - 0.05}
    t_last = max(t for t, _ in blocked.values())
    assert t1 and t1 <= {pid for t, pid in attended if t > t_last}
    _genuine(result)
    result.wire.assert_safe()


def heat(servo_id, celsius):
    def action(sim):
        sim.bus.servo(servo_id).set_temperature(celsius)
    return action


def low_voltage(servo_id, volts):
    def action(sim):
        sim.bus.servo(servo_id).set_voltage(volts)
    return action


@pytest.mark.parametrize("what, servo_id, action, options", [
    ("overheating", 2, heat(2, 99), {}),
    ("input voltage", 1, low_voltage(1, 5.0),
     {"pan": {"registers": {Reg.SHUTDOWN: 0x34 | HW_INPUT_VOLTAGE}}}),
])
def test_overheating_and_undervoltage_stop_the_run_with_torque_off(what, servo_id, action,
                                                                   options):
    result = trials.run_trial(40.0, events=[(12.0, action)], servo_options=options, keep=True)
    sim = result.sim
    try:
        (t, info), = _alert_faults(result)
        assert info["names"] == [what] and info["servo_id"] == servo_id
        assert info["action"] == "stop"
        assert 0.0 <= t - (sim.t0 + 12.0) <= READ_CYCLE      # one read cycle
        assert isinstance(result.error, AlertStop) and result.error.names == (what,)
        assert not any(s.torque for s in sim.bus.servos)     # torque off on both joints
        # Nothing moved the head after the alert was seen.
        assert not [g for g in sim.bus.goal_history if g.time > t]
        assert result.report["simulated_s"] < 12.0 + 1.0
        _genuine(result)
        result.wire.assert_safe()
    finally:
        sim.close()


def test_an_undervoltage_the_servo_is_not_set_to_shut_down_for_is_no_alert():
    # Factory Shutdown (0x34) does not include the input voltage bit: the servo reports
    # nothing, and the policy (which acts on Hardware Error Status) has nothing to act on.
    # The measured voltage still shows it at the next sample.
    volts = []

    class Volts(ServerListener):
        def on_sample(self, t, state, ids, xyz):
            volts.append(state.pan.voltage)

    def watch(sim):
        sim.server.listeners.append(Volts())

    result = trials.run_trial(20.0, events=[(5.0, low_voltage(1, 5.0))], setup=watch)
    assert result.error is None and _alert_faults(result) == []
    assert 5.0 in volts


# -- regressions of what the soak found -------------------------------------------------------

def test_damaged_replies_are_an_answer_not_silence():
    # A noisy line (CorruptPacket after the retries) used to count as silence: 2 s of it
    # ended the run with ServoLost although the servo answered all along.
    from attention.faults import FaultMonitor, ServoLost
    from neck_driver.errors import CorruptPacket, ServoTimeout

    m = FaultMonitor()
    for i in range(40):                                   # 4 s of damaged replies
        m.comm_failed(CorruptPacket("damaged", servo_id=1), 0.1 * i)
    for i in range(19):                                   # then silence, 1.9 s of it
        m.comm_failed(ServoTimeout("lost", servo_id=1), 4.0 + 0.1 * i)
    m.comm_failed(ServoTimeout("lost", servo_id=2), 5.95)  # another servo: silent from now
    with pytest.raises(ServoLost) as e:
        m.comm_failed(ServoTimeout("lost", servo_id=1), 6.0)
    assert e.value.servo_id == 1 and e.value.silent_s == pytest.approx(2.0)


def test_a_recovery_that_meets_a_damaged_reply_is_tried_again():
    # Recovery after an overload reads the whole control table twice; a damaged reply then
    # used to stop the run (AlertStop) although the alert itself was curable.
    def trip(sim):
        sim.bus.servo(2).trip_alert(HW_OVERLOAD)

    def setup(sim):
        clean = sim.bus.reply_filter

        def damage(packet, ready):
            # For 0.2 s after the alert every long reply arrives damaged.
            if 10.0 <= ready - sim.t0 <= 10.2 and len(packet) > 100:
                packet = packet[:-1] + bytes((packet[-1] ^ 1,))
            return clean(packet, ready)
        sim.bus.reply_filter = damage

    result = trials.run_trial(20.0, events=[(10.0, trip)], setup=setup)
    (t, info), = _alert_faults(result)
    assert info["action"] == "recover" and result.error is None, result.report["error"]
    assert result.report["faults"]["recoveries"] == 1
    assert [g for g in result.genuine.times if g > 11.0], "attention did not resume"
    result.wire.assert_safe()
