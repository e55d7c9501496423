"""The soak's verdict includes attention: ``tools/soak.py`` run for a few simulated seconds.

The soak compares the faulty runs with a fault-free baseline of the same invocation:
``attention_ratio`` in ``--json`` is max unattended (faults over fault-free) and the attend
rate (faults over fault-free), and the verdict fails when either is outside its limit,
as well as on anything unsafe or lost.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

SOAK = Path(__file__).resolve().parents[2] / "tools" / "soak.py"
SHORT = ["--hours", "0.005", "--jobs", "1", "--vanish-every", "0", "--overload-every", "0",
         "--json"]


def soak(*extra: str) -> tuple[int, dict]:
    done = subprocess.run([sys.executable, str(SOAK), *SHORT, *extra], capture_output=True,
                          text=True, timeout=300)
    return done.returncode, json.loads(done.stdout)


@pytest.fixture(scope="module")
def generous():
    return soak("--max-unattended-ratio", "100", "--min-attend-rate", "0")


def test_the_json_reports_both_attention_ratios_from_its_own_numbers(generous):
    code, s = generous
    assert code == 0 and s["ok"] is True and s["attention_ok"] is True
    mu, rate = s["max_unattended_s"], s["attend_events_per_hour"]
    ratio = s["attention_ratio"]
    assert ratio["max_unattended"] == pytest.approx(mu["faults"] / mu["baseline"])
    assert ratio["attend_rate"] == pytest.approx(rate["faults"] / rate["baseline"])
    hours = s["simulated_hours"]
    assert rate["faults"] == pytest.approx(s["attend_events"]["faults"] / hours)
    assert s["attention_limits"] == {"max_unattended": 100.0, "attend_rate": 0.0}
    assert s["failed_transactions"] >= s["missing_samples_ridden_out"] > 0


def test_the_verdict_fails_when_attention_falls_outside_its_limits(generous):
    _, s = generous
    # Limits the measured ratios cannot meet: the same runs (same seeds) then fail.
    tight = s["attention_ratio"]["max_unattended"] * 0.5
    code, t = soak("--max-unattended-ratio", f"{tight}", "--min-attend-rate", "0")
    assert t["attention_ratio"] == s["attention_ratio"]
    assert code == 1 and t["ok"] is False and t["attention_ok"] is False
    assert not t["unsafe_written"] and t["lost"] == 0      # nothing else was wrong
