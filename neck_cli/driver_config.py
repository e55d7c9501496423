"""``neck config``: print the demo head's file (``--default``), validate one (``--check``), or
apply one to the servos (``--apply``), which leaves the head where it was: torque is off
only while writing (``docs/design.md``, Driver: applying a configuration).
"""

from __future__ import annotations

import os
import sys

from neck_cli.common import connect_neck, need_port
from neck_cli.driver_session import head_config
from neck_cli.exits import EXIT_OK


def cmd_config(args) -> int:
    from neck_driver.config import default_config, dumps_config, load_config
    if not args.apply:
        extra = [f for f, v in (("--port", args.port), ("--config", args.config)) if v]
        if extra:
            args._parser.error(f"{' and '.join(extra)} go{'es' if len(extra) == 1 else ''} "
                               "with --apply only")
    if args.apply:
        return _config_apply(args)
    if args.default:
        sys.stdout.write(dumps_config(default_config()))
        return EXIT_OK
    load_config(args.check)   # a ConfigError is exit 2 (main's guard)
    print(f"{args.check}: valid")
    return EXIT_OK


def _config_apply(args) -> int:
    if not args.port:
        args.port = os.environ.get("NECK_PORT")
    url = need_port(args)
    cfg = head_config(args)
    # apply=True writes what differs (torque off, verified; a joint that had torque on
    # gets it back holding its present position, one outside the file's range is
    # refused first); torque=False: nothing else is switched on or sent.
    neck = connect_neck(url, cfg, torque=False)
    try:
        written = neck.applied
    finally:
        neck.close()
    for name in ("pan", "tilt"):
        diff = written.get(name) or {}
        if diff:
            print(f"{name} (ID {cfg.joint(name).id}): " + ", ".join(
                f"{r.value} {old} -> {new}" for r, (old, new) in diff.items()))
        else:
            print(f"{name} (ID {cfg.joint(name).id}): EEPROM already matches")
    print(f"configuration {args.config or '(built-in demo head)'} applied on {url}; "
          "the head stays where it was (torque as it was found)")
    return EXIT_OK
