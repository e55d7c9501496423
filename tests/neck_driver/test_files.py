"""neck_driver's TOML reader (head files, calibration results) refuses devices, pipes,
directories, files over ``MAX_TOML_BYTES`` and TOML nested too deeply, each as a
``ConfigError`` with the path; the atomic write leaves no temporary file behind."""

from __future__ import annotations

import os
import threading

import pytest

from neck_driver.errors import ConfigError
from neck_driver.files import MAX_TOML_BYTES, atomic_write_text, read_toml

pytestmark = pytest.mark.ideal_only("builds no servo")


def test_a_directory_is_refused(tmp_path):
    with pytest.raises(ConfigError) as info:
        read_toml(tmp_path)
    assert info.value.path == str(tmp_path)


def test_a_fifo_is_refused_without_waiting_for_a_writer(tmp_path):
    # A device (/dev/zero) is tried in tests/cli, in a memory-limited subprocess.
    fifo = tmp_path / "head.toml"
    os.mkfifo(fifo)
    outcome: list[BaseException | None] = []

    def load() -> None:
        try:
            read_toml(fifo)
            outcome.append(None)
        except BaseException as exc:
            outcome.append(exc)

    reader = threading.Thread(target=load, daemon=True)
    reader.start()
    reader.join(5.0)
    if reader.is_alive():  # blocked in open(): release it, then fail
        os.close(os.open(fifo, os.O_WRONLY | os.O_NONBLOCK))
        reader.join(5.0)
        pytest.fail("reading a FIFO blocked")
    assert isinstance(outcome[0], ConfigError) and outcome[0].path == str(fifo)


def test_a_file_over_the_limit_is_refused_unparsed(tmp_path):
    path = tmp_path / "head.toml"
    path.write_text('[bus]\nport = "fake://demo"\n' + "#" * MAX_TOML_BYTES + "\n")
    with pytest.raises(ConfigError) as info:
        read_toml(path)
    assert info.value.path == str(path)


def test_deeply_nested_toml_is_a_config_error(tmp_path):
    path = tmp_path / "head.toml"
    path.write_text("x = " + "[" * 5000 + "]" * 5000 + "\n")
    with pytest.raises(ConfigError) as info:
        read_toml(path)
    assert info.value.path == str(path)


def test_missing_and_malformed_files_are_config_errors(tmp_path):
    for path, text in ((tmp_path / "missing.toml", None), (tmp_path / "bad.toml", "x = = 1"),
                       (tmp_path / "latin.toml", b"x = '\xe9'")):
        if isinstance(text, str):
            path.write_text(text)
        elif text is not None:
            path.write_bytes(text)
        with pytest.raises(ConfigError) as info:
            read_toml(path)
        assert info.value.path == str(path)


def test_atomic_write_replaces_whole_and_keeps_a_backup(tmp_path):
    path = tmp_path / "head.toml"
    atomic_write_text(path, "a = 1\n")
    kept = atomic_write_text(path, "a = 2\n", backup=True)
    assert read_toml(path) == {"a": 2} and kept is not None and read_toml(kept) == {"a": 1}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["head.toml", "head.toml.bak"]
