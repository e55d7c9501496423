"""Named heads: the built-in demo head and the bundled head files, and the ``--head`` rule.

:func:`load_head` is what a ``--head`` option means: a preset's name (:data:`PRESETS`:
``default``, the demo head of :func:`neck_driver.config.default_config`; ``tiago``, the
paper's robot from ``heads/tiago.toml``, which cites where each number comes from) or the
path of a head file. A name that is neither is a ``ConfigError`` listing the presets.
"""

from __future__ import annotations

import os
from pathlib import Path

from .config import HeadConfig, default_config, load_config
from .errors import ConfigError

__all__ = ["PRESETS", "load_head", "load_preset", "preset_names", "preset_path"]

_HEADS = Path(__file__).with_name("heads")

#: Preset name -> bundled head file (``None``: the built-in demo head).
PRESETS: dict[str, Path | None] = {"default": None, "tiago": _HEADS / "tiago.toml"}


def preset_names() -> list[str]:
    return list(PRESETS)


def preset_path(name: str) -> Path | None:
    """The bundled file of a preset (``None`` for the built-in head)."""
    if name not in PRESETS:
        raise ConfigError(f"unknown head preset {name!r}; presets: {', '.join(PRESETS)}",
                          key="head")
    return PRESETS[name]


def load_preset(name: str) -> HeadConfig:
    path = preset_path(name)
    return default_config() if path is None else load_config(path)


def load_head(spec: str | os.PathLike) -> HeadConfig:
    """A preset by name, else a head file by path (validated by ``load_config``)."""
    text = os.fspath(spec)
    if text in PRESETS:
        return load_preset(text)
    path = Path(text)
    if not path.is_file():
        raise ConfigError(f"--head {text!r} is neither a preset ({', '.join(PRESETS)}) nor "
                          f"a head file", key="head", path=text)
    return load_config(path)
