"""Benchmark the emulator: round trips, the pty, and the motor model's cost and fidelity.

Measures, in one run:
- ``sdk_ping_fake_us``: median round trip of ``PacketHandler.ping`` through ``fake://``
  (the real SDK over a ``serial_for_url`` PortHandler; aim: under 100 us);
- ``raw_ping_fake_us``: our own baseline on the same bus: write the ping bytes, read the
  14-byte status through the pyserial face;
- ``bus_ping_us``: the bus alone (``FakeBus.handle`` + ``receive``), no pyserial;
- ``pty_tps`` and ``pty_read_us``: SDK ``read4ByteTxRx`` transactions per second (aim: at
  least 2,000) and their median latency against ``neck emulate`` running as a subprocess
  on a pseudo-terminal (a separate process, so client and emulator do not share a GIL);
- ``motor``: the cost of ``dynamics=motor`` against ``ideal`` - CPU per simulated second
  (a servo moving back and forth, a servo holding), per transaction (a Present Position
  read 10 ms after the last), and the wall time of a 120 s attention trial (scene exp1,
  the paper's policy; aim: under 2 x the ideal model's) - and its fidelity: the step
  response of the default gains (rise 10-90 %, overshoot, settling, a profiled move's lag
  and late arrival) and torque-speed points against the e-manual's data sheet.

Usage: ``python tools/bench_emulator.py [--count N] [--seconds S] [--no-trial] [--json]``.
With ``--json`` the only output is one JSON object. Not a test: numbers depend on the machine.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import signal
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import math  # noqa: E402

from dynamixel_sdk import COMM_SUCCESS, PacketHandler  # noqa: E402

import neck_driver.fake as fake  # noqa: E402
from neck_driver import protocol as p  # noqa: E402
from neck_driver.clock import RealClock, SimClock  # noqa: E402
from neck_driver.control_table import MS_IN_POSITION, Reg  # noqa: E402
from neck_driver.fake.plant import SPECS, Supply  # noqa: E402
from neck_driver.port import SpinningUrlPort  # noqa: E402

UrlPort = SpinningUrlPort  # the SDK's PortHandler over a pyserial URL


def median_us(fn, count: int) -> float:
    for _ in range(min(200, count)):
        fn()
    samples = []
    clock = time.perf_counter
    for _ in range(count):
        t0 = clock()
        fn()
        samples.append(clock() - t0)
    return statistics.median(samples) * 1e6


def bench_fake(count: int) -> dict:
    bus = fake.demo_bus(RealClock())
    fake.register_bus("bench", bus)
    try:
        port = UrlPort("fake://bench")
        assert port.openPort()
        ph = PacketHandler(2.0)

        def sdk_ping():
            model, result, error = ph.ping(port, 1)
            assert result == COMM_SUCCESS and model == 1060

        ser = port.ser
        ping = p.encode_instruction(1, p.PING)

        def raw_ping():
            ser.write(ping)
            assert len(ser.read(14)) == 14

        def bus_ping():
            bus.handle(ping)
            assert len(bus.receive(14, 0)) == 14

        out = {"sdk_ping_fake_us": median_us(sdk_ping, count),
               "raw_ping_fake_us": median_us(raw_ping, count),
               "bus_ping_us": median_us(bus_ping, count)}
        port.closePort()
        return out
    finally:
        fake.unregister_bus("bench")


def bench_pty(seconds: float) -> dict:
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.Popen([sys.executable, "-m", "neck_cli.main", "emulate"], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        assert proc.stdout is not None
        path = proc.stdout.readline().strip()
        port = UrlPort(path)
        assert port.openPort()
        ph = PacketHandler(2.0)
        for _ in range(100):
            assert ph.read4ByteTxRx(port, 1, 132)[1] == COMM_SUCCESS
        samples = []
        failures = 0
        end = time.perf_counter() + seconds
        start = time.perf_counter()
        while time.perf_counter() < end:
            t0 = time.perf_counter()
            _, result, _ = ph.read4ByteTxRx(port, 1, 132)
            samples.append(time.perf_counter() - t0)
            failures += result != COMM_SUCCESS
        elapsed = time.perf_counter() - start
        port.closePort()
        return {"pty_tps": len(samples) / elapsed,
                "pty_read_us": statistics.median(samples) * 1e6,
                "pty_transactions": len(samples), "pty_failures": failures, "pty_path": path}
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.wait(10)
        if proc.stdout is not None:
            proc.stdout.close()


# ------------------------------------------------------------------ the motor model
class Rig:
    """One emulated servo on its own SimClock, driven through the bus's wire."""

    def __init__(self, dynamics: str, model: str = "xl430-w250", **servo):
        self.clock = SimClock()
        self.servo = fake.EmulatedServo(1, model, return_delay=0, dynamics=dynamics, **servo)
        self.bus = fake.FakeBus([self.servo], clock=self.clock)
        self._read = p.encode_instruction(1, p.READ, bytes((132, 0, 4, 0)))

    def write(self, reg: Reg, value: int) -> None:
        r = self.servo.table[reg]
        data = (value & ((1 << 8 * r.size) - 1)).to_bytes(r.size, "little")
        self.bus.handle(p.encode_instruction(1, p.WRITE, p.u16(r.address) + data))
        self.bus.receive(11, 0)

    def position(self) -> int:
        self.bus.handle(self._read)
        return int.from_bytes(self.bus.receive(15, 0)[9:13], "little", signed=True)


def cpu_per_sim_second(dynamics: str, moving: bool, seconds: float = 20.0) -> float:
    rig = Rig(dynamics)
    rig.write(Reg.TORQUE_ENABLE, 1)
    rig.write(Reg.PROFILE_ACCELERATION, 20)
    rig.write(Reg.PROFILE_VELOCITY, 100)
    c0 = time.process_time()
    for k in range(int(seconds / 0.01)):
        if moving and k % 150 == 0:          # a 90-degree move every 1.5 s
            rig.write(Reg.GOAL_POSITION, 2048 + (1024 if k % 300 == 0 else 0))
        rig.clock.advance(0.01)
        rig.position()
    return (time.process_time() - c0) / seconds


def read_us(dynamics: str, count: int = 3000) -> float:
    rig = Rig(dynamics)
    rig.write(Reg.TORQUE_ENABLE, 1)
    rig.write(Reg.PROFILE_VELOCITY, 50)
    rig.write(Reg.GOAL_POSITION, 2048 + 4000)
    c0 = time.process_time()
    for _ in range(count):
        rig.clock.advance(0.01)
        rig.position()
    return (time.process_time() - c0) / count * 1e6


def trial(dynamics: str, duration: float = 120.0) -> tuple[float, dict]:
    """(wall s, max unattended seen / observed s and attended count) of one trial."""
    from attention.trials.scenario_file import bundled_scenarios, load_scenario
    from attention.trials.simulate import simulate

    scenario = load_scenario(bundled_scenarios()["exp1"])
    opts = {name: {"dynamics": dynamics} for name in ("pan", "tilt")}
    result = simulate(scenario, "paper", duration=duration, servo_options=opts)
    s = result.summary()
    return result.wall_s, {"max_seen_s": round(s["unattended_s"]["max"], 3),
                           "max_observed_s": round(s["unattended_observed_s"]["max"], 3),
                           "attended": s["attended"]}


def step_response(model: str, p_gain: int | None = None, size: int = 256) -> dict:
    rig = Rig("motor", model)
    if p_gain is not None:
        rig.write(Reg.POSITION_P_GAIN, p_gain)
    rig.write(Reg.TORQUE_ENABLE, 1)
    rig.write(Reg.GOAL_POSITION, 2048 + size)     # Profile Velocity 0: a step for the PID
    xs = []
    for _ in range(800):
        rig.clock.advance(0.001)
        xs.append(rig.position() - 2048)
    first = lambda level: next(k for k, x in enumerate(xs) if x >= level)  # noqa: E731
    settled = next(k for k in range(len(xs), 0, -1) if abs(xs[k - 1] - size) > 2)
    return {"rise_ms": first(0.9 * size) - first(0.1 * size),
            "overshoot_pct": round(100.0 * (max(xs) - size) / size, 2),
            "settle_ms": settled + 1, "final_error_ticks": xs[-1] - size}


def profiled_move(model: str) -> dict:
    """1024 ticks at Profile Velocity 100, Acceleration 20 (the e-manual's example)."""
    rig = Rig("motor", model)
    rig.write(Reg.TORQUE_ENABLE, 1)
    rig.write(Reg.PROFILE_ACCELERATION, 20)
    rig.write(Reg.PROFILE_VELOCITY, 100)
    t0 = rig.clock.now()
    rig.write(Reg.GOAL_POSITION, 2048 + 1024)
    t3 = fake.profile_time(1024, 100, 20)
    lag, arrived = 0, None
    while rig.clock.now() < t0 + t3 + 1.0 and arrived is None:
        rig.clock.advance(0.001)
        lag = max(lag, rig.servo.get(Reg.POSITION_TRAJECTORY) - rig.position())
        if rig.clock.now() > t0 + t3 and rig.servo.get(Reg.MOVING_STATUS) & MS_IN_POSITION:
            arrived = rig.clock.now() - t0
    return {"profile_s": round(t3, 4), "max_lag_ticks": lag,
            "late_s": None if arrived is None else round(arrived - t3, 4)}


def torque_speed(model: str, volts: float) -> dict:
    """No-load speed, stall torque and slope from speeds under 0, 1/4, 1/2, 3/4 of the
    published stall torque, against the published numbers."""
    spec = SPECS[model]
    data = next(d for d in spec.published if d.volts == volts)
    loads = [f * data.stall_torque for f in (0.0, 0.25, 0.5, 0.75)]
    speeds = []
    for torque in loads:
        rig = Rig("motor", model, supply=Supply(volts, 0.0),
                  registers={Reg.VELOCITY_LIMIT: 1023, Reg.OPERATING_MODE: 4})
        rig.write(Reg.TORQUE_ENABLE, 1)
        rig.servo.set_external_torque(-torque)
        rig.write(Reg.GOAL_POSITION, 2048 + 1_000_000)
        rig.clock.advance(0.5)
        x0 = rig.position()
        rig.clock.advance(0.5)
        speeds.append((rig.position() - x0) * 2 * math.pi / 4096 / 0.5)
    n = len(loads)
    mt, mw = sum(loads) / n, sum(speeds) / n
    slope = sum((t - mt) * (w - mw) for t, w in zip(loads, speeds)) / \
        sum((t - mt) ** 2 for t in loads)
    rpm = speeds[0] * 60 / (2 * math.pi)
    stall = mt - mw / slope
    published_slope = data.stall_torque / (data.no_load_rpm * 2 * math.pi / 60)
    return {"volts": volts, "no_load_rpm": round(rpm, 2), "published_rpm": data.no_load_rpm,
            "stall_torque_nm": round(stall, 3), "published_nm": data.stall_torque,
            "slope_nms_per_rad": round(-1 / slope, 4),
            "published_slope": round(published_slope, 4),
            "points": [[round(t, 3), round(w * 60 / (2 * math.pi), 2)]
                       for t, w in zip(loads, speeds)]}


def bench_motor(with_trial: bool) -> dict:
    out: dict = {}
    for dyn in ("ideal", "motor"):
        out[f"{dyn}_moving_cpu_ms_per_sim_s"] = round(1e3 * cpu_per_sim_second(dyn, True), 3)
        out[f"{dyn}_holding_cpu_ms_per_sim_s"] = round(1e3 * cpu_per_sim_second(dyn, False), 3)
        out[f"{dyn}_read_after_10ms_us"] = round(read_us(dyn), 2)
    if with_trial:
        walls: dict[str, list[float]] = {"ideal": [], "motor": []}
        for _ in range(2):                         # interleaved; the best of two each
            for dyn in walls:
                wall, metrics = trial(dyn)
                walls[dyn].append(wall)
                out[f"trial_120s_{dyn}_metrics"] = metrics
        out["trial_120s_ideal_wall_s"] = round(min(walls["ideal"]), 3)
        out["trial_120s_motor_wall_s"] = round(min(walls["motor"]), 3)
        out["trial_ratio"] = round(min(walls["motor"]) / min(walls["ideal"]), 3)
    for model in ("xl430-w250", "xm430-w350"):
        default = step_response(model)
        stiff = step_response(model, p_gain=8 * (640 if model == "xl430-w250" else 800))
        out[model] = {"step_256": default, "step_256_8x_p": stiff,
                      "profiled_1024": profiled_move(model),
                      "torque_speed": [torque_speed(model, v) for v in (11.1, 12.0)]}
    return out


def print_motor(m: dict) -> None:
    print("motor model cost (CPU ms per simulated s; us per read 10 ms after the last):")
    for dyn in ("ideal", "motor"):
        moving, holding = m[f"{dyn}_moving_cpu_ms_per_sim_s"], m[f"{dyn}_holding_cpu_ms_per_sim_s"]
        print(f"  {dyn:6} moving {moving:8.2f}   holding {holding:8.2f}   read "
              f"{m[f'{dyn}_read_after_10ms_us']:8.1f}")
    if "trial_ratio" in m:
        print(f"  120 s attention trial: ideal {m['trial_120s_ideal_wall_s']:.2f} s, motor "
              f"{m['trial_120s_motor_wall_s']:.2f} s wall: {m['trial_ratio']:.2f} x (aim < 2)")
        for dyn in ("ideal", "motor"):
            print(f"    {dyn}: {m[f'trial_120s_{dyn}_metrics']}")
    for model in ("xl430-w250", "xm430-w350"):
        r = m[model]
        for name in ("step_256", "step_256_8x_p"):
            s = r[name]
            print(f"  {model} {name:14} rise {s['rise_ms']:4d} ms, overshoot "
                  f"{s['overshoot_pct']:5.2f} %, settled (+-2 ticks) {s['settle_ms']:4d} ms, "
                  f"final error {s['final_error_ticks']:+d}")
        pm = r["profiled_1024"]
        print(f"  {model} profiled 1024 ticks: profile {pm['profile_s']:.3f} s, max lag "
              f"{pm['max_lag_ticks']} ticks, in position {pm['late_s']} s after it")
        for ts in r["torque_speed"]:
            print(f"  {model} {ts['volts']:4.1f} V: no-load {ts['no_load_rpm']:6.2f} rpm "
                  f"(data sheet {ts['published_rpm']}), stall {ts['stall_torque_nm']:.3f} N m "
                  f"({ts['published_nm']}), slope {ts['slope_nms_per_rad']:.4f} N m s/rad "
                  f"({ts['published_slope']})")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=5000, help="round trips per fake:// metric")
    parser.add_argument("--seconds", type=float, default=3.0, help="duration of the pty run")
    parser.add_argument("--no-trial", action="store_true",
                        help="skip the 120 s attention trials (ideal vs motor)")
    parser.add_argument("--json", action="store_true", help="print one JSON object only")
    args = parser.parse_args(argv)
    result = {"python": platform.python_version(), "machine": platform.machine(),
              "cpus": os.cpu_count(), "count": args.count, "seconds": args.seconds}
    result.update(bench_fake(args.count))
    result.update(bench_pty(args.seconds))
    result["targets_met"] = result["sdk_ping_fake_us"] < 100 and result["pty_tps"] >= 2000
    result["motor"] = motor = bench_motor(not args.no_trial)
    if "trial_ratio" in motor:
        result["motor_aim_met"] = motor["trial_ratio"] < 2.0
    if args.json:
        print(json.dumps(result, sort_keys=True))
    else:
        print(f"SDK ping through fake://          median {result['sdk_ping_fake_us']:8.1f} us  "
              f"(aim < 100 us)")
        print(f"raw ping bytes through fake://    median {result['raw_ping_fake_us']:8.1f} us")
        print(f"bus alone (handle + receive)      median {result['bus_ping_us']:8.1f} us")
        print(f"SDK read4ByteTxRx through the pty {result['pty_tps']:8.0f} transactions/s  "
              f"(aim >= 2000), median {result['pty_read_us']:.0f} us, "
              f"{result['pty_failures']} failures of {result['pty_transactions']}")
        print_motor(motor)
    return 0 if result["targets_met"] else 1


if __name__ == "__main__":
    sys.exit(main())
