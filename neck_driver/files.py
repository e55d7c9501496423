"""Files people edit: atomic text writes and TOML reads whose errors name the file.

A write goes to a temporary file in the same directory, is fsync'ed and renamed over the
target (optionally keeping the previous version as ``FILE.bak``), so a process killed at
any moment leaves the old or the new complete file. A read takes only a regular file of at
most :data:`MAX_TOML_BYTES`; every failure is a ``ConfigError`` with the path. Validating
the data is the caller's. ``kg`` has its own copy of both because it must not import the
driver.
"""

from __future__ import annotations

import os
import shutil
import stat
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

# The largest TOML file read: a head file or a calibration result is a few kilobytes, and
# a device or an endless file must be refused, not read until memory runs out.
MAX_TOML_BYTES = 1024 * 1024


def parse_toml(text: str) -> dict[str, Any]:
    """``text`` as TOML (``TOMLDecodeError`` when it is not)."""
    return tomllib.loads(text)


def read_toml(path: str | os.PathLike) -> dict:
    """Parse a TOML file; ``ConfigError(path=...)`` when it cannot be read or parsed, is
    not a regular file, is larger than :data:`MAX_TOML_BYTES`, or nests too deeply."""
    p = Path(path)
    try:
        # Checked before opening: opening a device or a FIFO can block or act on it.
        if not stat.S_ISREG(os.stat(p).st_mode):
            raise ConfigError(f"{p} is not a regular file (a device, pipe or directory); "
                              "give a TOML file", path=str(p))
        with open(p, "rb") as f:
            if not stat.S_ISREG(os.fstat(f.fileno()).st_mode):  # replaced since the check
                raise ConfigError(f"{p} is not a regular file", path=str(p))
            data = f.read(MAX_TOML_BYTES + 1)
    except OSError as e:
        raise ConfigError(f"cannot read {p}: {e.strerror or e}", path=str(p)) from None
    if len(data) > MAX_TOML_BYTES:
        raise ConfigError(f"{p} is larger than {MAX_TOML_BYTES} bytes, the most a TOML file "
                          "read here may hold", path=str(p))
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as e:  # TOML is UTF-8 text
        raise ConfigError(f"{p} is not UTF-8 text: {e.reason} at byte {e.start}",
                          path=str(p)) from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{p} is not valid TOML: {e}", path=str(p)) from None
    except RecursionError:
        raise ConfigError(f"{p} is not valid TOML: arrays or tables nested too deeply to "
                          "read", path=str(p)) from None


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
