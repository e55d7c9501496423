"""kg's TOML reader refuses what would exhaust memory or block: devices, pipes, directories,
files over ``MAX_FILE_BYTES``, and TOML nested deeper than the parser can follow - each a
``SchemaError`` with the path, before anything is parsed (a missing file stays an OSError).
A device (``/dev/zero``) is tried only in a memory-limited subprocess, in tests/cli."""

from __future__ import annotations

import os
import threading

import pytest

import kg
from kg.files import MAX_FILE_BYTES, read_toml


def test_a_directory_is_refused_as_not_a_regular_file(tmp_path):
    with pytest.raises(kg.SchemaError) as info:
        kg.load_graph(tmp_path)
    assert info.value.path == str(tmp_path)


def test_a_fifo_is_refused_without_waiting_for_a_writer(tmp_path):
    fifo = tmp_path / "graph.toml"
    os.mkfifo(fifo)
    outcome: list[BaseException | None] = []

    def load() -> None:
        try:
            kg.load_graph(fifo)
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
    assert isinstance(outcome[0], kg.SchemaError) and outcome[0].path == str(fifo)


def test_a_file_over_the_limit_is_refused_unparsed(tmp_path):
    big = tmp_path / "big.toml"
    with open(big, "w") as f:
        f.write("schema = 1\n")
        line = "#" * 1023 + "\n"
        for _ in range(MAX_FILE_BYTES // len(line) + 1):
            f.write(line)
    assert big.stat().st_size > MAX_FILE_BYTES
    with pytest.raises(kg.SchemaError) as info:
        kg.load_graph(big)
    assert info.value.path == str(big)
    (tmp_path / "small.toml").write_text("schema = 1\n" + "# x\n" * 10)
    assert read_toml(tmp_path / "small.toml", limit=100) == {"schema": 1}
    with pytest.raises(kg.SchemaError):
        read_toml(tmp_path / "small.toml", limit=20)


@pytest.mark.parametrize("text", ["schema = 1\nnodes = " + "[" * 5000 + "]" * 5000 + "\n",
                                  "schema = 1\nx = " + "{ a = " * 5000 + "1" + " }" * 5000 + "\n"])
def test_deeply_nested_toml_is_a_schema_error(tmp_path, text):
    path = tmp_path / "deep.toml"
    path.write_text(text)
    with pytest.raises(kg.SchemaError) as info:
        kg.load_graph(path)
    assert info.value.path == str(path)


def test_a_missing_file_is_still_an_os_error(tmp_path):
    with pytest.raises(FileNotFoundError):
        read_toml(tmp_path / "missing.toml")
