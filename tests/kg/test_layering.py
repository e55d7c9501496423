"""kg depends on the standard library, numpy and tomli-w only, and imports nothing of ours."""

from __future__ import annotations

import ast
import doctest
import subprocess
import sys
from pathlib import Path

import kg

KG = Path(kg.__file__).parent
ALLOWED = {"numpy", "tomli_w", "tomli", "kg"}
FORBIDDEN = ("neck_driver", "attention", "calibration", "neck_cli", "serial", "dynamixel_sdk")


def test_kg_imports_only_stdlib_numpy_and_tomli_w():
    for path in sorted(KG.glob("*.py")):
        tree = ast.parse(path.read_text(), str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                names = [node.module or ""]
            else:
                continue
            for name in names:
                top = name.split(".")[0]
                assert top in sys.stdlib_module_names or top in ALLOWED, f"{path.name} imports {name}"


def test_importing_kg_loads_no_other_package():
    code = f"import sys, kg; print(','.join(m for m in sys.modules if m.split('.')[0] in {FORBIDDEN!r}))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         cwd=KG.parent)
    assert out.stdout.strip() == ""


def test_package_docstring_example():
    assert doctest.testmod(kg).failed == 0
