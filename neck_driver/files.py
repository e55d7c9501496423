"""Files people edit: atomic text writes and TOML reads whose errors name the file.

A write goes to a temporary file in the same directory, is fsync'ed and renamed over the
target (optionally keeping the previous version as ``FILE.bak``), so a process killed at
any moment leaves the old or the new complete file. Validating the data is the caller's.
``kg`` has its own copy of the write because it must not import the driver.
"""

from __future__ import annotations

import os
import shutil
import sys
import tempfile
from pathlib import Path
from typing import Any

from neck_driver.errors import ConfigError

if sys.version_info >= (3, 11):
    import tomllib
else:  # the same parser before 3.11 (a dependency there)
    import tomli as tomllib

TOMLDecodeError = tomllib.TOMLDecodeError


def parse_toml(text: str) -> dict[str, Any]:
    """``text`` as TOML (``TOMLDecodeError`` when it is not)."""
    return tomllib.loads(text)


def read_toml(path: str | os.PathLike) -> dict:
    """Parse a TOML file; ``ConfigError(path=...)`` when it cannot be read or parsed."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as e:
        raise ConfigError(f"cannot read {p}: {e.strerror or e}", path=str(p)) from None
    except UnicodeDecodeError as e:  # TOML is UTF-8 text
        raise ConfigError(f"{p} is not UTF-8 text: {e.reason} at byte {e.start}",
                          path=str(p)) from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{p} is not valid TOML: {e}", path=str(p)) from None


def _unlink(path: str) -> None:
    try:
        os.unlink(path)
    except OSError:
        pass


def _temp_beside(p: Path) -> tuple[int, str]:
    # Same directory, so the final os.replace is a rename within one file system.
    return tempfile.mkstemp(prefix=f".{p.name}.", suffix=".tmp", dir=p.parent or Path("."))


def atomic_write_text(path: str | os.PathLike, text: str, *, backup: bool = False) -> Path | None:
    """Write ``text`` to ``path`` atomically. With ``backup``, the previous file (if any)
    is first copied (itself atomically) to ``FILE.bak``; returns the backup's path."""
    p = Path(path)
    fd, tmp = _temp_beside(p)
    kept = None
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        if backup and p.exists():
            kept = p.with_name(p.name + ".bak")
            bfd, btmp = _temp_beside(kept)
            os.close(bfd)
            try:
                shutil.copy2(p, btmp)
                os.replace(btmp, kept)
            except BaseException:
                _unlink(btmp)
                raise
        os.replace(tmp, p)
    except BaseException:
        _unlink(tmp)
        raise
    return kept
