"""``tools/bench_reproduction.py``: a short run as JSON, and its tables from the saved file."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

BENCH = Path(__file__).resolve().parents[3] / "tools" / "bench_reproduction.py"


def bench(*argv: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(BENCH), *argv], capture_output=True, text=True,
                          timeout=300)


def test_a_short_run_saves_every_claim_and_its_tables_come_from_the_saved_result(tmp_path):
    done = bench("--heads", "default", "--variants", "count=entries", "--duration", "8",
                 "--jobs", "1", "--json")
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout)
    entry = result["heads"]["default"]
    claims = entry["baseline"]["claims"]
    assert claims and all(isinstance(c["holds"], bool) for c in claims)
    assert list(entry["variants"]) == ["count=entries"]
    assert result["trials"] == 24              # 4 scenes x 6 baseline policies, no reruns
    saved = tmp_path / "r.json"
    saved.write_text(done.stdout)
    md = bench("--from", str(saved), "--markdown")
    assert md.returncode == 0, md.stderr
    for c in claims:
        assert f"`{c['id'].removesuffix('.code')}`" in md.stdout
    assert bench("--variants", "nosuch").returncode == 2
    assert bench("--from", str(tmp_path / "missing.json")).returncode == 2
