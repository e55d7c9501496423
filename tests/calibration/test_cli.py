"""``neck calibrate`` end to end on fake:// with scripted answers: in-process with a
monkeypatched ``input`` (the person can act on the emulator), and one real subprocess."""

from __future__ import annotations

import builtins
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from calibration import record as rec
from neck_cli.main import main
from neck_driver.config import load_config
from neck_driver.control_table import Reg
from neck_driver.fake import EmulatedServo

from .conftest import PAN_STOPS, TILT_STOPS

ROOT = Path(__file__).resolve().parents[2]


class Script:
    """Answers ``input()`` prompts in order, after running an action for the prompt."""

    def __init__(self, monkeypatch, answers: list, actions: dict | None = None):
        self.answers = list(answers)
        self.actions = actions or {}
        self.prompts: list[str] = []
        monkeypatch.setattr(builtins, "input", self)

    def __call__(self, prompt: str = "") -> str:
        self.prompts.append(prompt)
        for words, action in self.actions.items():
            if words in prompt:
                action()
        if not self.answers:
            raise EOFError
        answer = self.answers.pop(0)
        if isinstance(answer, BaseException):
            raise answer
        return answer


def test_help_lists_the_steps_in_order(capsys):
    with pytest.raises(SystemExit) as e:
        main(["calibrate", "--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    where = [out.index(f"    {step}  ") for step in
             ("setup", "zero", "direction", "range", "timing", "verify")]
    assert where == sorted(where)
    assert "--auto --output FILE" in out


def test_from_a_box_of_servos_step_by_step(head, monkeypatch, tmp_path, capsys):
    pan, tilt = EmulatedServo(1, baud=57600, stops=PAN_STOPS), \
        EmulatedServo(1, baud=57600, stops=TILT_STOPS)
    fb, bus, url = head(pan, tilt)
    bus.close()
    cfg_path = tmp_path / "head.toml"

    def only(servo):
        def go():
            for s in fb.servos:
                fb.remove(s.id)
            fb.add(servo)
        return go

    Script(monkeypatch, ["y"] * 5, {"ONLY the pan": only(pan), "ONLY the tilt": only(tilt),
                                    "connect both": lambda: fb.add(pan)})
    assert main(["calibrate", "setup", "--port", url, "--config", str(cfg_path)]) == 0
    cfg = load_config(cfg_path)
    assert (cfg.pan.id, cfg.tilt.id, cfg.bus.baud) == (1, 2, 1_000_000)
    assert (pan.get(Reg.ID), tilt.get(Reg.ID)) == (1, 2)

    # zero: Enter after placing the head (pan 10 degrees off its centre), then "y".
    Script(monkeypatch, ["", "y"], {"": lambda: None})
    pan.move_by_hand(to=2048 + 114)
    assert main(["calibrate", "zero", "--port", url, "--config", str(cfg_path)]) == 0
    assert pan.get(Reg.HOMING_OFFSET) == -114
    assert cfg_path.with_name("head.toml.bak").exists()

    # direction: left? yes; up? no; down? yes -> tilt reversed.
    Script(monkeypatch, ["y", "n", "y"])
    assert main(["calibrate", "direction", "--port", url, "--config", str(cfg_path)]) == 0
    cfg = load_config(cfg_path)
    assert not cfg.pan.reverse and cfg.tilt.reverse

    # range by hand: each joint starts at one end and is at the other when Enter is pressed.
    pan.move_by_hand(to=800)
    tilt.move_by_hand(to=1700)

    def other_ends():
        pan.move_by_hand(to=3300)
        tilt.move_by_hand(to=2500)

    script = Script(monkeypatch, ["", "y"])
    script.actions = {"": lambda: other_ends() if len(script.prompts) == 1 else None}
    assert main(["calibrate", "range", "--manual", "--margin-deg", "2", "--port", url,
                 "--config", str(cfg_path)]) == 0
    cfg, record = rec.load_head(cfg_path)
    assert record["pan"]["range"]["stop_ticks"] == [800 - 114, 3300 - 114]
    assert record["tilt"]["range"]["method"] == "manual"
    assert cfg.tilt.min < 0 < cfg.tilt.max

    Script(monkeypatch, [])
    assert main(["calibrate", "timing", "--port", url, "--config", str(cfg_path)]) == 0
    assert "timing" in rec.load_head(cfg_path)[1]["tilt"]
    assert main(["calibrate", "verify", "--port", url, "--config", str(cfg_path)]) == 0
    out = capsys.readouterr().out
    assert "the head matches the file" in out

    pan.set(Reg.MIN_POSITION_LIMIT, pan.get(Reg.MIN_POSITION_LIMIT) + 5)
    assert main(["calibrate", "verify", "--port", url, "--config", str(cfg_path)]) == 1
    out = capsys.readouterr().out
    assert "FAIL  pan min_position_limit" in out


def _setup_file(head, tmp_path, monkeypatch):
    fb, bus, url = head(EmulatedServo(1, return_delay=0, stops=PAN_STOPS),
                        EmulatedServo(2, return_delay=0, stops=TILT_STOPS))
    bus.close()
    path = tmp_path / "head.toml"
    Script(monkeypatch, ["y"])
    assert main(["calibrate", "setup", "--port", url, "--config", str(path)]) == 0
    return fb, url, path


def test_range_auto_from_the_command(head, tmp_path, monkeypatch):
    fb, url, path = _setup_file(head, tmp_path, monkeypatch)
    Script(monkeypatch, ["y"])
    assert main(["calibrate", "range", "--auto", "--port", url, "--config", str(path)]) == 0
    r = rec.load_head(path)[1]["pan"]["range"]
    assert r["method"] == "auto" and r["stops_found"] == [True, True]
    assert fb[1].get(Reg.PWM_LIMIT) == 885


def test_range_auto_warns_of_an_end_without_a_stop(head, tmp_path, monkeypatch, capsys):
    fb, bus, url = head(EmulatedServo(1, return_delay=0, stops=(PAN_STOPS[0], math.inf)),
                        EmulatedServo(2, return_delay=0, stops=TILT_STOPS))
    bus.close()
    path = tmp_path / "my head.toml"
    Script(monkeypatch, ["y"])
    assert main(["calibrate", "setup", "--port", url, "--config", str(path)]) == 0
    capsys.readouterr()
    Script(monkeypatch, ["y"])
    assert main(["calibrate", "range", "--auto", "--port", url, "--config", str(path)]) == 0
    out = capsys.readouterr().out
    warnings = [ln for ln in out.splitlines() if ln.startswith("WARNING")]
    assert len(warnings) == 1, out                     # pan's left end only; tilt is fine
    w = warnings[0]
    assert "pan" in w and "no mechanical stop" in w and "left" in w and "max" in w
    assert "servo's own range" in w and "margin" in w and "cables" in w
    assert w.endswith(f"`neck calibrate range --manual --port {url} --config '{path}'`")
    assert rec.load_head(path)[1]["pan"]["range"]["stops_found"] == [True, False]
    # the summary ends with it, after "wrote FILE"
    lines = out.rstrip().splitlines()
    assert lines[-1] == w and lines[-2].startswith(f"wrote {path}")
    # a margin the user gave is in the command it suggests
    Script(monkeypatch, ["y"])
    assert main(["calibrate", "range", "--auto", "--port", url, "--config", str(path),
                 "--margin-deg", "5"]) == 0
    lines = capsys.readouterr().out.rstrip().splitlines()
    assert lines[-2].startswith(f"wrote {path}") and lines[-1].startswith("WARNING")
    assert lines[-1].endswith(f"--config '{path}' --margin-deg 5`")


def test_the_unattended_run_warns_of_an_end_without_a_stop(head, tmp_path, capsys):
    fb, bus, url = head(EmulatedServo(1, baud=57600, stops=PAN_STOPS),
                        EmulatedServo(2, baud=57600, stops=(-math.inf, TILT_STOPS[1])))
    bus.close()
    path = tmp_path / "head.toml"
    assert main(["calibrate", "--port", url, "--auto", "--output", str(path), "--yes"]) == 0
    out = capsys.readouterr().out
    warnings = [ln for ln in out.splitlines() if ln.startswith("WARNING")]
    assert len(warnings) == 1, out
    assert "tilt" in warnings[0] and "down" in warnings[0] and "min" in warnings[0]
    assert "--manual" in warnings[0] and "--margin-deg" not in warnings[0]
    assert out.rstrip().splitlines()[-1] == warnings[0]  # the last word of the summary
    assert out.rstrip().splitlines()[-2].startswith(f"wrote {path}")


def test_the_unattended_run_suggests_the_margin_it_was_given(head, tmp_path, capsys):
    from calibration.ranges import DEFAULT_MARGIN_DEG
    from neck_cli.calibrate_cmds import DEFAULT_MARGIN_DEG as CLI_DEFAULT
    assert CLI_DEFAULT == DEFAULT_MARGIN_DEG
    fb, bus, url = head(EmulatedServo(1, baud=57600, stops=PAN_STOPS),
                        EmulatedServo(2, baud=57600, stops=(-math.inf, TILT_STOPS[1])))
    bus.close()
    path = tmp_path / "head.toml"
    assert main(["calibrate", "--port", url, "--auto", "--output", str(path), "--yes",
                 "--margin-deg", "4.5"]) == 0
    lines = capsys.readouterr().out.rstrip().splitlines()
    assert lines[-2].startswith(f"wrote {path}") and lines[-1].startswith("WARNING")
    assert lines[-1].endswith(f"--config {path} --margin-deg 4.5`")


@pytest.mark.parametrize("answer,code", [(KeyboardInterrupt(), 130), ("n", 1), (EOFError(), 1)])
def test_ctrl_c_or_no_leaves_file_and_servos_untouched(head, tmp_path, monkeypatch, capsys,
                                                       answer, code):
    fb, url, path = _setup_file(head, tmp_path, monkeypatch)
    before_file = path.read_bytes()
    before = {s.id: (s.get(Reg.HOMING_OFFSET), s.get(Reg.MIN_POSITION_LIMIT),
                     s.get(Reg.PWM_LIMIT), s.torque) for s in fb.servos}
    for step, answers in (("zero", ["", answer]), ("range", [answer])):
        Script(monkeypatch, answers)
        args = ["calibrate", step, "--port", url, "--config", str(path)]
        assert main(args + (["--auto"] if step == "range" else [])) == code
        assert path.read_bytes() == before_file
        assert {s.id: (s.get(Reg.HOMING_OFFSET), s.get(Reg.MIN_POSITION_LIMIT),
                       s.get(Reg.PWM_LIMIT), s.torque) for s in fb.servos} == before
    err = capsys.readouterr().err
    assert ("interrupted" if code == 130 else "aborted") in err


def test_unattended_run_writes_the_file_and_keeps_the_previous(head, tmp_path, capsys):
    fb, bus, url = head(EmulatedServo(1, baud=57600, stops=PAN_STOPS),
                        EmulatedServo(2, baud=57600, stops=TILT_STOPS))
    bus.close()
    path = tmp_path / "head.toml"
    args = ["calibrate", "--port", url, "--auto", "--output", str(path), "--yes"]
    assert main(args) == 0
    first = load_config(path)
    assert first.calibration["verify"]["ok"] is True
    assert main(args) == 0
    assert load_config(path.with_name("head.toml.bak")) == first


def test_usage_errors(head, tmp_path, capsys, monkeypatch):
    fb, bus, url = head()
    bus.close()
    assert main(["calibrate", "zero", "--port", url, "--config", str(tmp_path / "no.toml")]) == 2
    assert main(["calibrate", "--port", url, "--auto"]) == 2
    monkeypatch.delenv("NECK_PORT", raising=False)
    with pytest.raises(SystemExit) as e:
        main(["calibrate", "range", "--auto", "--manual", "--config", "x"])
    assert e.value.code == 2
    Script(monkeypatch, ["n"])
    assert main(["calibrate", "--port", url, "--auto", "--output",
                 str(tmp_path / "h.toml")]) == 1
    assert not (tmp_path / "h.toml").exists()


def test_the_console_command_in_a_subprocess(tmp_path):
    path = tmp_path / "head.toml"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    url = ("fake://sub?clock=sim&baud=57600&servos=1:xl430-w250,2:xm430-w350"
           "&stops=1:-2.0:2.0,2:-0.7:0.9")
    setup = subprocess.run([sys.executable, "-m", "neck_cli.main", "calibrate", "setup",
                            "--port", url, "--baud", "57600", "--config", str(path)],
                           input="y\n", capture_output=True, text=True, env=env, timeout=60)
    assert setup.returncode == 0, setup.stderr
    run = subprocess.run([sys.executable, "-m", "neck_cli.main", "calibrate", "--port", url,
                          "--auto", "--output", str(path), "--yes"],
                         capture_output=True, text=True, env=env, timeout=60)
    assert run.returncode == 0, run.stderr
    cfg = load_config(path)
    assert cfg.tilt.model == "xm430-w350" and cfg.bus.baud == 57600


@pytest.mark.parametrize("where", ["after the step", "before the step"])
def test_yes_is_taken_by_every_step_before_or_after_its_name(head, tmp_path, monkeypatch,
                                                            capsys, where):
    fb, bus, url = head()
    bus.close()
    path = tmp_path / "head.toml"
    assert main(["config", "--default"]) == 0
    path.write_text(capsys.readouterr().out)
    Script(monkeypatch, [])                          # no answer at all: end of input
    step = ["range", "--auto", "--port", url, "--config", str(path)]
    argv = ["calibrate", *step, "--yes"] if where == "after the step" else \
        ["calibrate", "--yes", *step]
    assert main(argv) == 0
    assert load_config(path).pan.max < 2.1           # the stops were found and written
    # A question only the person can answer is still asked: where did the joint go?
    assert main(["calibrate", "direction", "--yes", "--port", url, "--config", str(path)]) == 1
