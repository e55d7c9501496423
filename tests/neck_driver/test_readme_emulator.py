"""The README's "Testing your code against the emulated bus" example runs as written."""

from __future__ import annotations

import ast
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.ideal_only("builds no servo in this process")

ROOT = Path(__file__).resolve().parents[2]


def readme_block() -> str:
    section = (ROOT / "README.md").read_text().split(
        "## Testing your code against the emulated bus", 1)[1]
    m = re.search(r"```python\n(.*?)```", section, re.S)
    assert m, "the README's emulator section has no python block"
    return m.group(1)


def test_the_readme_emulator_example_runs_as_written(tmp_path):
    path = tmp_path / "example.py"
    path.write_text(readme_block())
    proc = subprocess.run([sys.executable, str(path)], capture_output=True, text=True,
                          cwd=tmp_path, env=dict(os.environ, PYTHONPATH=str(ROOT)), timeout=60)
    assert proc.returncode == 0, proc.stderr
    goals = ast.literal_eval(proc.stdout.strip().splitlines()[-1])
    # the hold at connect, then 0.5 rad = 2048 + 0.5 * 4096 / (2 pi) ticks
    assert goals[-1] == round(2048 + 0.5 * 4096 / (2 * 3.141592653589793))
