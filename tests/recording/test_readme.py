"""The README's section on recording, replay and the live view runs as written: every
command of its shell block (in order, in a scratch directory; the ones that run until
Ctrl-C get it), and its Python block on the file the commands recorded."""

from __future__ import annotations

import os
import re
import select
import shlex
import signal
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SECTION = "## Recording, replay and the live view"


def blocks(kind: str) -> list[str]:
    text = (ROOT / "README.md").read_text().split(SECTION, 1)[1].split("\n## ", 1)[0]
    return re.findall(rf"```{kind}\n(.*?)```", text, re.S)


def commands() -> list[list[str]]:
    (sh,) = blocks("sh")
    return [shlex.split(line, comments=True) for line in sh.splitlines() if line.strip()]


def env() -> dict[str, str]:
    e = dict(os.environ, PYTHONPATH=str(ROOT))
    e.pop("DISPLAY", None)          # headless: the view is rerun's web viewer
    e.pop("WAYLAND_DISPLAY", None)
    return e


def until_interrupted(argv: list[str], cwd: Path, ready: bytes, stream: str) -> int:
    """Run ``argv`` until ``ready`` shows on ``stream``; GET a served view; then Ctrl-C."""
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=cwd,
                            env=env())
    try:
        pipe = proc.stdout if stream == "stdout" else proc.stderr
        assert pipe is not None
        seen, deadline = b"", time.monotonic() + 180
        while ready not in seen:
            assert time.monotonic() < deadline, seen
            if select.select([pipe], [], [], 1.0)[0]:
                chunk = os.read(pipe.fileno(), 4096)
                assert chunk, (proc.wait(), seen)
                seen += chunk
        url = re.search(rb"(http://127\.0\.0\.1:\d+/\S*)", seen)
        if url:
            with urllib.request.urlopen(url.group(1).decode(), timeout=30) as page:
                assert b"<html" in page.read().lower()
        proc.send_signal(signal.SIGINT)
        proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        for p in (proc.stdout, proc.stderr):
            if p is not None:
                p.close()
    return proc.returncode


def test_the_readme_recording_section_runs_as_written(tmp_path):
    cmds = commands()
    assert all(c[0] == "neck" for c in cmds) and len(cmds) >= 8
    for argv in cmds:
        full = [sys.executable, "-m", "neck_cli.main", *argv[1:]]
        if argv[1] == "monitor":
            code = until_interrupted(full, tmp_path, b"pan", "stdout")
        elif "--view" in argv or argv[1] == "view":
            code = until_interrupted(full, tmp_path, b"serving the view at", "stderr")
        else:
            proc = subprocess.run(full, cwd=tmp_path, env=env(), capture_output=True,
                                  timeout=600)
            assert proc.returncode == 0, (argv, proc.stderr.decode(errors="replace"))
            continue
        assert code == 130, argv
    assert (tmp_path / "run.mcap").is_file() and (tmp_path / "monitor.mcap").is_file()
    assert sorted(p.name for p in (tmp_path / "bag").iterdir()) == ["bag.mcap",
                                                                    "metadata.yaml"]
    assert {"scene_exp1.png", "scene_exp2_two_tables.png"} <= {
        p.name for p in (tmp_path / "figs").iterdir()}
    (python,) = blocks("python")
    (tmp_path / "example.py").write_text(python)
    proc = subprocess.run([sys.executable, "example.py"], cwd=tmp_path, env=env(),
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    topic, stamp, names, _ = proc.stdout.split(" ", 3)
    assert topic == "/joint_states" and int(stamp) >= 0 and "pan" in names
