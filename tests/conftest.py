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
"""

from __future__ import annotations

import os
import sys
import threading
import time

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


def pytest_configure(config):
    config.addinivalue_line("markers", "leaks_allowed: skip the leaked fd/port check")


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
    while True:
        leaked = [t for t in threading.enumerate() if t not in before and t.is_alive()]
        if not leaked or time.monotonic() > deadline:
            break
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
