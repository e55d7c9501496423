"""Only port.py and bus.py import dynamixel_sdk or serial, nothing above the driver does, and
the emulator (a pyserial URL handler, so it has serial) never imports the SDK."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

pytestmark = pytest.mark.ideal_only("builds no servo")

ROOT = Path(__file__).resolve().parents[2]
VENDOR = {"dynamixel_sdk", "serial"}
ALLOWED = {ROOT / "neck_driver" / "port.py", ROOT / "neck_driver" / "bus.py"}


def vendor_imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            names.add(node.module.split(".")[0])
    return names & VENDOR


def _offenders(package: str) -> list[str]:
    fake = ROOT / "neck_driver" / "fake"
    return [str(p.relative_to(ROOT)) for p in sorted((ROOT / package).rglob("*.py"))
            if p not in ALLOWED and fake not in p.parents and vendor_imports(p)]


@pytest.mark.parametrize("package", ["neck_driver", "calibration", "neck_cli", "attention",
                                     "kg"])
def test_the_vendor_libraries_are_imported_only_by_port_and_bus(package):
    assert _offenders(package) == []


def test_the_emulator_never_imports_the_sdk():
    assert [str(p.relative_to(ROOT)) for p in sorted((ROOT / "neck_driver" / "fake").rglob("*.py"))
            if "dynamixel_sdk" in vendor_imports(p)] == []
