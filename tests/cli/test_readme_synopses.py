"""The README's command synopses name every option the command takes."""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import pytest

from neck_cli.main import build_parser

ROOT = Path(__file__).resolve().parents[2]


def subparser(*names: str) -> argparse.ArgumentParser:
    parser = build_parser()
    for name in names:
        action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        parser = action.choices[name]
    return parser


def synopsis(command: str) -> str:
    """The first `` `neck COMMAND ...` `` code span of the README (it may wrap lines)."""
    text = (ROOT / "README.md").read_text()
    m = re.search(rf"`{re.escape(command)} ([-[][^`]*)`", text)
    assert m, f"the README has no synopsis of {command}"
    return m.group(1)


@pytest.mark.parametrize("names", [("emulate",), ("kg", "serve"), ("kg", "dump")])
def test_the_readme_synopsis_lists_every_option(names):
    parser = subparser(*names)
    flags = {s for a in parser._actions for s in a.option_strings if s.startswith("--")} - {"--help"}
    shown = set(re.findall(r"--[a-z][a-z0-9-]*", synopsis("neck " + " ".join(names))))
    assert flags <= shown, f"missing from the README: {sorted(flags - shown)}"
