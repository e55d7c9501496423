"""Suite-wide fixtures: every test must leave no thread, file descriptor or port behind.

The autouse check compares what exists after a test with what existed before it:

* threads: any new live thread (after a grace period of up to 2 s for threads that are
  finishing);
* file descriptors: the entries of ``/proc/self/fd``. Pytest's own descriptors (capture
  files, the terminal) exist before the test and are not counted; a descriptor number that
  was reused for another file counts only if the new target is new. Linux only: elsewhere
  the check is skipped;
* ``fake://`` serial ports still open (``neck_driver.fake.protocol_fake.open_ports``), which
  is what a ``Neck``, ``DynamixelBus`` or ``NeckPort`` that was never closed leaves behind.

It costs one directory listing (plus a ``readlink`` per descriptor) before and after each
test. A test that must keep something open on purpose can say so with
``@pytest.mark.leaks_allowed``.

Both emulator models: every test under ``MOTOR_SUITES`` runs once per model of
``--dynamics`` (``ideal``, ``motor`` or ``ideal,motor``), as the process default of the
servos it builds (``neck_driver.fake.dynamics.set_default``; ``motor`` carries the
``camera`` load, the head these suites stand for), restored after the test. Without
``--dynamics`` the modules of ``MOTOR_BY_DEFAULT`` run on both and the rest on ``ideal``:
the whole suites on motor add minutes (``--dynamics ideal,motor`` runs them). A test exact by nature (predicted
arrivals to 1e-13, golden packets) or a module that builds no servo says so with
``@pytest.mark.ideal_only(reason)``: it runs on ``ideal`` only, and the run's summary
counts those per reason.
"""

from __future__ import annotations

import math
import os
import sys
import threading
import time
from dataclasses import dataclass

import pytest

_FD_DIR = "/proc/self/fd"

# Hypothesis: the suite is deterministic by default ("ci": the same examples on every run,
# so a red CI is reproducible and a green one is not luck). "explore" draws new examples on
# each run, to hunt for bugs (run it often): `pytest --hypothesis-profile=explore` or
# NECK_HYPOTHESIS=explore. A failure prints the example and a reproduce blob.
try:
    from hypothesis import settings as _hyp_settings

    _hyp_settings.register_profile("ci", derandomize=True, print_blob=True)
    _hyp_settings.register_profile("explore", derandomize=False, print_blob=True)
    _hyp_settings.load_profile(os.environ.get("NECK_HYPOTHESIS", "ci"))
except ImportError:  # hypothesis is a test extra; the tests that use it import it
    pass


# The suites run on both models (tests/neck_driver/fake tests the models themselves).
MOTOR_SUITES = ("neck_driver", "attention", "calibration", "reliability")
MOTOR_EXCLUDED = ("neck_driver/fake",)
# What runs on motor without --dynamics (about 20 s of CPU): the checks the issue names -
# arrivals and rests (neck, limits, wire), timing calibration and the moves calibration
# makes, stall and overload handling at hard stops, the server's waits and credits (also
# on a lossy line), whole trials and the observed metric. The soak's motor run is a test
# of its own (tests/reliability/test_soak.py).
MOTOR_BY_DEFAULT = ("neck_driver/test_neck.py", "neck_driver/test_neck_limits.py",
                    "neck_driver/test_review_wire.py", "calibration/test_timing_verify_run.py",
                    "calibration/test_zero_direction.py", "attention/test_system_faults.py",
                    "attention/server/test_server.py", "attention/server/test_lossy.py",
                    "attention/trials/test_simulate.py")
DYNAMICS_LOAD = {"ideal": "horn", "motor": "camera"}
_TESTS = os.path.dirname(os.path.abspath(__file__))


def pytest_addoption(parser):
    parser.addoption("--dynamics", default=None, metavar="MODELS",
                     help="emulator models the driver, attention, calibration and "
                          "reliability suites run on: ideal, motor or ideal,motor "
                          "(default: both for the modules of MOTOR_BY_DEFAULT, else ideal)")


def pytest_configure(config):
    config.addinivalue_line("markers", "leaks_allowed: skip the leaked fd/port check")
    config.addinivalue_line("markers", "ideal_only(reason): exact by nature or builds no "
                                       "servo: runs on the ideal emulator model only")
    given = config.getoption("--dynamics")
    models = [m for m in (given or "ideal,motor").split(",") if m]
    if not models or set(models) - set(DYNAMICS_LOAD):
        raise pytest.UsageError(f"--dynamics {given!r}: give ideal, motor or ideal,motor")
    config._neck_dynamics = models
    config._neck_dynamics_given = given is not None
    config._neck_ideal_only = {}


def _rel(path) -> str:
    return os.path.relpath(str(path), _TESTS).replace(os.sep, "/")


def _in_motor_suites(path) -> bool:
    rel = _rel(path)
    return (rel.split("/", 1)[0] in MOTOR_SUITES
            and not any(rel.startswith(x + "/") for x in MOTOR_EXCLUDED))


def pytest_generate_tests(metafunc):
    if "emulator_dynamics" not in metafunc.fixturenames:
        return
    if not _in_motor_suites(metafunc.definition.path):
        return
    models = metafunc.config._neck_dynamics
    if not metafunc.config._neck_dynamics_given \
            and _rel(metafunc.definition.path) not in MOTOR_BY_DEFAULT:
        models = ["ideal"]
    mark = metafunc.definition.get_closest_marker("ideal_only")
    params = []
    for name in models:
        marks = []
        if mark is not None and name != "ideal":
            reason = mark.args[0] if mark.args else mark.kwargs.get("reason", "")
            if not reason:
                raise pytest.UsageError(f"{metafunc.definition.nodeid}: ideal_only needs a "
                                        f"reason")
            if len(models) > 1:
                seen = metafunc.config._neck_ideal_only
                seen[reason] = seen.get(reason, 0) + 1
                continue   # the ideal run is the test
            marks = [pytest.mark.skip(reason=f"ideal only: {reason}")]
        params.append(pytest.param(name, marks=marks, id=name))
    metafunc.parametrize("emulator_dynamics", params, indirect=True)


def pytest_terminal_summary(terminalreporter, config):
    seen = config._neck_ideal_only
    if seen:
        terminalreporter.write_line(
            f"ideal-only (not run on motor): {sum(seen.values())} tests; "
            + "; ".join(f"{n} {reason}" for reason, n in sorted(seen.items())))


@dataclass(frozen=True)
class Slack:
    """What the model a test runs on adds to the exact model's tolerances, measured on
    the motor model with the ``camera`` load (docs/design.md, Motor model: what code
    running on motor must allow for)."""

    rest_ticks: float   # a joint at rest may lie this much further from its goal
    settle_s: float     # In-Position may come this long after the profile's end, and a
    #                     re-planned arrival this much after the host's prediction
    exact_replan: bool  # a goal sent mid-move re-plans from the state the host predicted

    @property
    def rest_rad(self) -> float:
        return self.rest_ticks * 2 * math.pi / 4096


# motor: the In-Position window is 10 ticks and In-Position comes at most 70 ms after the
# profile's end (the moves of tests/neck_driver/test_neck.py, both profiles, XL430 with the
# camera load; 38 ms on a bare horn); friction then leaves the horn 4-5 ticks short. A
# goal sent mid-move re-plans from the lagging horn, not from the host's plan: arrivals
# 11-73 ms after the prediction for a goal sent at or near rest, 0.1-0.8 s off for a fast
# joint reversed or given a duration (tests/neck_driver/test_moves_midway.py).
SLACK = {"ideal": Slack(0.0, 0.0, True), "motor": Slack(10.0, 0.1, False)}


@pytest.fixture
def slack(emulator_dynamics) -> Slack:
    """The tolerances the test's model adds (none on ``ideal``)."""
    return SLACK[emulator_dynamics]


@pytest.fixture(autouse=True)
def emulator_dynamics(request):
    """The emulator model the servos this test builds default to (``ideal`` outside the
    suites run on both)."""
    name = getattr(request, "param", None)
    if name is None:
        yield "ideal"
        return
    from neck_driver.fake.dynamics import set_default

    previous = set_default(name, DYNAMICS_LOAD[name])
    try:
        yield name
    finally:
        set_default(*previous)


def _fds() -> dict[int, str]:
    out: dict[int, str] = {}
    try:
        names = os.listdir(_FD_DIR)
    except OSError:
        return out
    for name in names:
        try:
            out[int(name)] = os.readlink(f"{_FD_DIR}/{name}")
        except OSError:
            pass  # the descriptor listdir itself used, already closed
    return out


def _open_fake_ports() -> set:
    mod = sys.modules.get("neck_driver.fake.protocol_fake")
    return set(mod.open_ports()) if mod is not None else set()


@pytest.fixture(autouse=True)
def no_leaked_threads(request):
    before = set(threading.enumerate())
    fds_before = _fds()
    ports_before = _open_fake_ports()
    yield
    deadline = time.monotonic() + 2.0
    collected = False
    while True:
        leaked = [t for t in threading.enumerate() if t not in before and t.is_alive()]
        if not leaked or time.monotonic() > deadline:
            break
        if not collected and time.monotonic() > deadline - 1.0:
            # A callback thread (zenoh's pyo3 closures) can end only once the garbage
            # collector drops the closure it serves (a reference cycle): give it one.
            import gc

            gc.collect()
            collected = True
        time.sleep(0.01)
    assert not leaked, f"test leaked threads: {[t.name for t in leaked]}"
    if request.node.get_closest_marker("leaks_allowed"):
        return
    ports = _open_fake_ports() - ports_before
    assert not ports, f"test left fake:// ports open: {[p.port for p in ports]}"
    fds = {fd: target for fd, target in _fds().items() if fds_before.get(fd) != target}
    if fds:
        # A closed file may wait for the garbage collector (a reference cycle); give it one.
        import gc

        gc.collect()
        fds = {fd: target for fd, target in _fds().items() if fds_before.get(fd) != target}
    assert not fds, f"test leaked file descriptors: {sorted(fds.items())}"
