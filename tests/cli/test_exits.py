"""The one mapping from errors to exit codes: each error class carries its code."""

from __future__ import annotations

import pytest

from calibration.errors import Aborted, CalibrationError
from kg.errors import GraphError, NodeNotFound
from neck_cli.exits import EXIT_FAIL, EXIT_INTERRUPTED, EXIT_OK, EXIT_USAGE, exit_code, guard
from neck_driver.errors import (
    ConfigError,
    HardwareAlert,
    LimitError,
    NeckError,
    OutsideLimits,
    PortError,
    ServoTimeout,
)


@pytest.mark.parametrize("exc,code", [
    (NeckError(), EXIT_FAIL), (PortError(), EXIT_FAIL), (ServoTimeout(), EXIT_FAIL),
    (HardwareAlert(), EXIT_FAIL), (LimitError(), EXIT_USAGE), (OutsideLimits(), EXIT_FAIL),
    (ConfigError(), EXIT_USAGE),
    (CalibrationError(), EXIT_FAIL), (Aborted(), EXIT_FAIL),
    (GraphError("x"), EXIT_USAGE), (NodeNotFound("x"), EXIT_USAGE),
])
def test_every_error_of_the_stack_has_its_exit_code(exc, code):
    assert exit_code(exc) == code


def test_the_guard_reports_ours_and_lets_others_through():
    seen = []

    def raising(exc):
        def body():
            raise exc
        return body

    assert guard(lambda: EXIT_OK, lambda e, c: seen.append(c)) == EXIT_OK
    assert guard(raising(LimitError("bad")), lambda e, c: seen.append((type(e), c))) == 2
    assert seen == [(LimitError, 2)]
    with pytest.raises(ValueError):
        guard(raising(ValueError("not ours")), lambda e, c: seen.append(c))
    with pytest.raises(KeyboardInterrupt):
        guard(raising(KeyboardInterrupt()), lambda e, c: None)
    assert guard(raising(KeyboardInterrupt()), lambda e, c: None,
                 lambda e: seen.append("interrupted")) == EXIT_INTERRUPTED
    assert seen[-1] == "interrupted"
