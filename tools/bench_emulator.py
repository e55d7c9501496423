"""Benchmark the emulator: SDK round trips through fake:// and transactions through the pty.

Measures, in one run:
- ``sdk_ping_fake_us``: median round trip of ``PacketHandler.ping`` through ``fake://``
  (the real SDK over a ``serial_for_url`` PortHandler; aim: under 100 us);
- ``raw_ping_fake_us``: our own baseline on the same bus: write the ping bytes, read the
  14-byte status through the pyserial face;
- ``bus_ping_us``: the bus alone (``FakeBus.handle`` + ``receive``), no pyserial;
- ``pty_tps`` and ``pty_read_us``: SDK ``read4ByteTxRx`` transactions per second (aim: at
  least 2,000) and their median latency against ``neck emulate`` running as a subprocess
  on a pseudo-terminal (a separate process, so client and emulator do not share a GIL).

Usage: ``python tools/bench_emulator.py [--count N] [--seconds S] [--json]``. With ``--json``
the only output is one JSON object. Not a test: numbers depend on the machine.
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

from dynamixel_sdk import COMM_SUCCESS, PacketHandler  # noqa: E402

import neck_driver.fake as fake  # noqa: E402
from neck_driver import protocol as p  # noqa: E402
from neck_driver.clock import RealClock  # noqa: E402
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
        proc.stdout.close()


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=5000, help="round trips per fake:// metric")
    parser.add_argument("--seconds", type=float, default=3.0, help="duration of the pty run")
    parser.add_argument("--json", action="store_true", help="print one JSON object only")
    args = parser.parse_args(argv)
    result = {"python": platform.python_version(), "machine": platform.machine(),
              "cpus": os.cpu_count(), "count": args.count, "seconds": args.seconds}
    result.update(bench_fake(args.count))
    result.update(bench_pty(args.seconds))
    result["targets_met"] = result["sdk_ping_fake_us"] < 100 and result["pty_tps"] >= 2000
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
    return 0 if result["targets_met"] else 1


if __name__ == "__main__":
    sys.exit(main())
