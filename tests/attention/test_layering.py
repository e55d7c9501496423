"""The runtime (attention.system, attention.server and what they use) never imports the
experiment harness attention.trials, not even lazily; the harness reaches it by injection."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

import attention

pytestmark = pytest.mark.ideal_only("builds no servo in this process")

PACKAGE = Path(attention.__file__).parent
RUNTIME = sorted(p for p in PACKAGE.rglob("*.py") if "trials" not in p.relative_to(PACKAGE).parts)


def _package_of(path: Path) -> list[str]:
    """The package a module's relative imports start from (``__init__`` is its own)."""
    return list(path.relative_to(PACKAGE.parent).with_suffix("").parts)[:-1]


def _imported(path: Path) -> list[str]:
    """Every module name ``path`` imports, resolved to absolute names, wherever the import
    statement is (module level or inside a function), and every module name given to
    ``importlib.import_module`` or ``__import__`` as a string."""
    tree = ast.parse(path.read_text(), str(path))
    package = _package_of(path)
    names: list[str] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names += [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[:len(package) - node.level + 1]
                module = ".".join(base + ([node.module] if node.module else []))
            else:
                module = node.module or ""
            names.append(module)
            names += [f"{module}.{alias.name}" for alias in node.names]
        elif isinstance(node, ast.Call):
            func = node.func
            called = getattr(func, "attr", None) or getattr(func, "id", None)
            if called in ("import_module", "__import__"):
                names += [a.value for a in node.args
                          if isinstance(a, ast.Constant) and isinstance(a.value, str)]
    return names


def test_the_walker_sees_relative_and_lazy_imports():
    loop = PACKAGE / "server" / "loop.py"
    assert "attention.faults" in _imported(loop)                   # from ..faults import
    assert "attention.server.ticker" in _imported(loop)            # from .ticker import
    bounds = PACKAGE / "trials" / "bounds.py"
    assert any(n.startswith("attention.trials.scenario") for n in _imported(bounds))
    scenario = PACKAGE / "trials" / "scenario.py"
    assert "attention.trials.bounds" in _imported(scenario)        # a lazy import


def test_no_runtime_module_imports_the_harness():
    assert len(RUNTIME) > 30
    offenders = {str(p.relative_to(PACKAGE)): name for p in RUNTIME for name in _imported(p)
                 if name == "attention.trials" or name.startswith("attention.trials.")}
    assert offenders == {}


def test_importing_and_running_the_runtime_loads_no_harness_module():
    code = ("import sys\n"
            "import attention.system, attention.server\n"
            "from attention import AttentionSystem, FaultPolicy, SystemStatus\n"
            "from kg import Graph\n"
            "from neck_driver.neck import Neck\n"
            "g = Graph(); g.add_node('robot', 'robot'); g.add_node('cup', 'object')\n"
            "g.set_transform('robot', 'cup', xyz=(1.0, 0.2, 0.0))\n"
            "g.add_edge('robot', 'cup', 'want_see')\n"
            "from neck_driver.clock import SimClock\n"
            "from neck_driver.fake import EmulatedServo, FakeBus, register_bus\n"
            "clock = SimClock()\n"
            "register_bus('layering', FakeBus([EmulatedServo(1), EmulatedServo(2)], clock=clock))\n"
            "with Neck.connect('fake://layering', clock=clock) as neck:\n"
            "    s = AttentionSystem(g, neck).run(2.0)\n"
            "assert s['attended'] >= 1 and s['lower_bound_s'] is None, s\n"
            "print(','.join(m for m in sys.modules if m.startswith('attention.trials')))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=PACKAGE.parent)
    assert out.stdout.strip() == ""
