"""Benchmark: the driver's CPU cost per control cycle and while waiting, vs the raw SDK.

Both sides talk to the same in-process emulated bus (``neck_driver.fake``):

1. **Cycle CPU.** One cycle is ``Neck.move_to`` + ``Neck.state()`` (a Sync Write of
   108..119 and a (Fast) Sync Read of 122..146 for both joints) against the raw SDK doing
   the same Sync Write and Sync Read with ``GroupSyncWrite`` + ``GroupSyncRead`` over the
   SDK's own ``PortHandler`` (opened on the same ``fake://`` URL, still ``timeout=0``).
   The emulator answers at once; ``time.process_time`` per cycle, best of several rounds.
   Aim: ours <= 1.5 x the SDK.
2. **Waiting CPU at 100 Hz.** The emulator answers after the wire time at the baud and the
   servos' Return Delay Time (factory 250 = 500 us), on the real clock. A 100 Hz loop runs
   the same cycle and sleeps to the next tick; CPU fraction = process time / wall time. The
   cost of waiting is that fraction minus the fraction of the same loop when the emulator
   answers at once (no wire time, Return Delay 0). Aim: ours < 10 % of a core (the SDK
   spins while it waits).

The emulator runs in this process, so its own CPU is in every number, equally for both.

Usage: ``python tools/bench_driver.py [--cycles N] [--seconds S] [--baud B] [--json]``
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from dynamixel_sdk import COMM_SUCCESS, GroupSyncRead, GroupSyncWrite, PacketHandler  # noqa: E402

from neck_driver.clock import RealClock  # noqa: E402
from neck_driver.config import default_config  # noqa: E402
from neck_driver.fake import EmulatedServo, FakeBus, register_bus, unregister_bus  # noqa: E402
from neck_driver.neck import Neck  # noqa: E402
from neck_driver.port import SpinningUrlPort  # noqa: E402

IDS = (1, 2)
TARGETS = ((0.5, 0.2), (-0.5, -0.2))


SdkPort = SpinningUrlPort  # the SDK's PortHandler over a pyserial URL


class SdkCycle:
    """Sync Write 108..119 + Sync Read 122..146 for both servos, the SDK way."""

    def __init__(self, url: str, baud: int):
        self.port = SdkPort(url)
        self.port.setBaudRate(baud)
        self.ph = PacketHandler(2.0)
        self.write = GroupSyncWrite(self.port, self.ph, 108, 12)
        self.read = GroupSyncRead(self.port, self.ph, 122, 25)
        for i in IDS:
            self.read.addParam(i)
        self.k = 0

    def __call__(self) -> None:
        goal = 2048 + (300 if self.k % 2 else -300)
        self.k += 1
        self.write.clearParam()
        for i in IDS:
            data = [21, 0, 0, 0, 83, 0, 0, 0] + list(goal.to_bytes(4, "little", signed=True))
            self.write.addParam(i, data)
        if self.write.txPacket() != COMM_SUCCESS:
            raise RuntimeError("SDK sync write failed")
        if self.read.txRxPacket() != COMM_SUCCESS:
            raise RuntimeError("SDK sync read failed")
        for i in IDS:
            self.read.getData(i, 132, 4)
            self.read.getData(i, 128, 4)

    def close(self) -> None:
        self.port.closePort()


class OurCycle:
    def __init__(self, url: str, *, apply: bool = True, fast: bool | None = None,
                 baud: int = 1_000_000):
        cfg = default_config()
        cfg = dataclasses.replace(cfg, bus=dataclasses.replace(cfg.bus, baud=baud))
        self.neck = Neck.connect(url, cfg, clock=RealClock(), apply=apply)
        self.k = 0
        if fast is False:
            self.neck.bus.servos.clear()  # unknown firmware: plain Sync Read

    def __call__(self) -> None:
        self.neck.move_to(*TARGETS[self.k % 2])
        self.k += 1
        self.neck.state()

    def close(self) -> None:
        self.neck.close()


def _bus(name: str, *, wire_time: bool, baud: int, return_delay: int) -> str:
    servos = [EmulatedServo(i, baud=baud, return_delay=return_delay) for i in IDS]
    register_bus(name, FakeBus(servos, clock=RealClock(), wire_time=wire_time))
    return f"fake://{name}"


def cycle_cpu(cycles: int, rounds: int) -> dict:
    url = _bus("bench-cycle", wire_time=False, baud=1_000_000, return_delay=0)
    try:
        sides: dict[str, OurCycle | SdkCycle] = {
            "ours": OurCycle(url), "ours_plain_sync_read": OurCycle(url, fast=False),
            "sdk": SdkCycle(url, 1_000_000)}
        best = {k: float("inf") for k in sides}
        for _ in range(rounds):
            for name, cycle in sides.items():  # interleaved rounds: same conditions for all
                for _ in range(50):
                    cycle()
                t0 = time.process_time()
                for _ in range(cycles):
                    cycle()
                best[name] = min(best[name], (time.process_time() - t0) / cycles)
        for cycle in sides.values():
            cycle.close()
    finally:
        unregister_bus("bench-cycle")
    us = {k: v * 1e6 for k, v in best.items()}
    return {"cycle_cpu_us": us, "ratio_ours_to_sdk": us["ours"] / us["sdk"],
            "ratio_ours_plain_to_sdk": us["ours_plain_sync_read"] / us["sdk"]}


def loop_cpu(make, seconds: float, hz: float = 100.0) -> tuple[float, int, int]:
    """CPU fraction of a ``hz`` loop of ``make()``'s cycle, and its cycles and overruns."""
    cycle = make()
    try:
        for _ in range(20):
            cycle()
        period = 1.0 / hz
        n = overruns = 0
        wall0, cpu0 = time.monotonic(), time.process_time()
        next_tick = wall0
        while True:
            cycle()
            n += 1
            next_tick += period
            now = time.monotonic()
            if now - wall0 >= seconds:
                break
            if next_tick > now:
                time.sleep(next_tick - now)
            else:
                overruns += 1
                next_tick = now
        wall, cpu = time.monotonic() - wall0, time.process_time() - cpu0
    finally:
        cycle.close()
    return cpu / wall, n, overruns


def waiting_cpu(seconds: float, baud: int, return_delay: int) -> dict:
    out: dict = {"baud": baud, "return_delay_us": 2 * return_delay, "loop_hz": 100,
                 "seconds": seconds}
    for label, wire, delay in (("instant", False, 0), ("wire_time", True, return_delay)):
        name = f"bench-wait-{label}"
        url = _bus(name, wire_time=wire, baud=baud, return_delay=delay)
        try:
            ours, n, over = loop_cpu(lambda url=url: OurCycle(url, apply=False, baud=baud), seconds)
            sdk, n2, over2 = loop_cpu(lambda url=url: SdkCycle(url, baud), seconds)
        finally:
            unregister_bus(name)
        out[label] = {"ours_cpu_fraction": ours, "sdk_cpu_fraction": sdk,
                      "ours_cycles": n, "sdk_cycles": n2, "ours_overruns": over,
                      "sdk_overruns": over2}
    w, i = out["wire_time"], out["instant"]
    out["ours_waiting_cpu_fraction"] = max(0.0, w["ours_cpu_fraction"] - i["ours_cpu_fraction"])
    out["sdk_waiting_cpu_fraction"] = max(0.0, w["sdk_cpu_fraction"] - i["sdk_cpu_fraction"])
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cycles", type=int, default=2000, help="cycles per CPU round")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--seconds", type=float, default=3.0, help="duration of each 100 Hz loop")
    ap.add_argument("--baud", type=int, default=1_000_000)
    ap.add_argument("--return-delay", type=int, default=250,
                    help="Return Delay Time register (2 us units; factory 250)")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args(argv)
    result = cycle_cpu(args.cycles, args.rounds)
    result["waiting"] = waiting_cpu(args.seconds, args.baud, args.return_delay)
    total_ours = result["waiting"]["wire_time"]["ours_cpu_fraction"]
    result["aims"] = {
        "cycle_ratio_at_most_1_5": result["ratio_ours_to_sdk"] <= 1.5,
        "waiting_under_10_percent": result["waiting"]["ours_waiting_cpu_fraction"] < 0.10,
        "whole_100hz_loop_under_10_percent": total_ours < 0.10,
    }
    if args.json:
        print(json.dumps(result))
        return 0
    c, w = result["cycle_cpu_us"], result["waiting"]
    print("CPU per cycle (move_to + state vs GroupSyncWrite + GroupSyncRead), emulator included")
    print(f"  ours (fast sync read)   {c['ours']:8.1f} us")
    print(f"  ours (plain sync read)  {c['ours_plain_sync_read']:8.1f} us")
    print(f"  raw SDK                 {c['sdk']:8.1f} us")
    print(f"  ratio ours / SDK        {result['ratio_ours_to_sdk']:8.2f}   (aim <= 1.5)")
    print(f"100 Hz loop at {w['baud']} bps, Return Delay {w['return_delay_us']} us, "
          f"{w['seconds']:g} s each")
    for label in ("instant", "wire_time"):
        x = w[label]
        print(f"  {label:<9} ours {100 * x['ours_cpu_fraction']:5.1f} % of a core   "
              f"SDK {100 * x['sdk_cpu_fraction']:5.1f} %")
    print(f"  waiting   ours {100 * w['ours_waiting_cpu_fraction']:5.1f} % of a core   "
          f"SDK {100 * w['sdk_waiting_cpu_fraction']:5.1f} %   (aim < 10 %)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
