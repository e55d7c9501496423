"""What the driver commands (``scan``, ``look``, ``monitor``, ``doctor``, ``config``) share:
the ``neck CMD: ...`` error line and the head configuration a command runs with
(``--config`` or the built-in demo head). Errors that escape a command are reported by
``main``'s guard in the same words.
"""

from __future__ import annotations

import sys


def err(cmd: str, message: str) -> None:
    print(f"neck {cmd}: {message}", file=sys.stderr)


def head_config(args):
    from neck_driver.config import default_config, load_config
    return load_config(args.config) if args.config else default_config()
