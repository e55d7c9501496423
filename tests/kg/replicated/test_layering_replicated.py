"""Zenoh stays optional and inside kg.replicated; kg.replicated imports no upper package."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import kg

PKG = Path(kg.__file__).parent / "replicated"
FORBIDDEN = {"neck_driver", "attention", "calibration", "neck_cli", "serial", "dynamixel_sdk"}

# Run with Zenoh made unimportable (as on a machine without the optional extra).
NO_ZENOH = "import sys; sys.modules['zenoh'] = None\n"


def _imports(path: Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0:
            names.add((node.module or "").split(".")[0])
    return names


def test_only_the_transport_imports_zenoh_and_nothing_imports_upwards():
    for path in sorted(PKG.glob("*.py")):
        names = _imports(path)
        assert not names & FORBIDDEN, f"{path.name} imports {names & FORBIDDEN}"
        if path.name != "transport.py":
            assert "zenoh" not in names, f"{path.name} imports zenoh"
    assert "zenoh" not in _imports(Path(kg.__file__).parent / "__init__.py")


def _run(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", NO_ZENOH + code], capture_output=True, text=True,
                          cwd=PKG.parents[1])


def test_kg_and_detached_replicas_work_without_zenoh():
    out = _run("import kg, kg.replicated\n"
               "from kg.replicated import ReplicatedGraph\n"
               "a, b = ReplicatedGraph(detached=True), ReplicatedGraph(detached=True)\n"
               "a.add_node('robot', 'robot')\n"
               "[b.receive(p) for p in a.take_outgoing()]\n"
               "print(b.nodes())")
    assert out.returncode == 0, out.stderr
    assert "robot" in out.stdout


def test_a_networked_replica_without_zenoh_says_what_to_install():
    out = _run("from kg.replicated import ReplicatedGraph\n"
               "try:\n    ReplicatedGraph()\nexcept ImportError as e:\n    print('ImportError', e)")
    assert out.returncode == 0, out.stderr
    # from the checkout: `neck` on the package index is somebody else's package
    assert "ImportError" in out.stdout and "-e '.[zenoh]'" in out.stdout
    assert "neck[zenoh]" not in out.stdout


def test_importing_kg_does_not_load_zenoh():
    out = subprocess.run([sys.executable, "-c", "import sys, kg, kg.replicated; print('zenoh' in sys.modules)"],
                         capture_output=True, text=True, cwd=PKG.parents[1])
    assert out.stdout.strip() == "False", out.stderr
