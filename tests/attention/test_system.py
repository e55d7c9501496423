"""AttentionSystem, the embedding API: the README's example, the lifecycle, the summary.

The README's example and the thread lifecycle run in real time; the summaries on a
SimClock over fake://. The fault policy's tests are in ``test_system_faults.py``.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from system_rig import (  # on sys.path: conftest.py
    bus_names,
    demo_graph,
    run_with,
    scene,
)

from attention import AttentionSystem, FaultPolicy, SystemStatus
from kg import Graph
from neck_driver.fake import unregister_bus
from neck_driver.neck import Neck

ROOT = Path(__file__).resolve().parents[2]


# -- the README's example -----------------------------------------------------------------

def readme_example() -> str:
    text = (ROOT / "README.md").read_text()
    section = text.split("## Embedding the attention system", 1)[1]
    m = re.search(r"```python\n(.*?)```", section, re.S)
    assert m, "the README's embedding section has no python block"
    return m.group(1)


def test_the_readme_embedding_example_runs_as_written(tmp_path):
    code = readme_example()
    assert "SECONDS = 6.0" in code
    path = tmp_path / "example.py"
    path.write_text(code.replace("SECONDS = 6.0", "SECONDS = 2.0"))
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.run([sys.executable, str(path)], capture_output=True, text=True,
                          cwd=tmp_path, env=env, timeout=60)
    assert proc.returncode == 0, proc.stderr
    last = proc.stdout.strip().splitlines()[-1]
    m = re.match(r"(\d+) attend events, max unattended ([\d.]+) s, 0 retries", last)
    assert m and int(m.group(1)) >= 1, proc.stdout
    assert "looking at person.alice.0" in proc.stdout or "looking at object.cup.0" in proc.stdout


# -- lifecycle ----------------------------------------------------------------------------------

def test_start_stop_repeatedly_leaves_no_thread_and_the_same_system_restarts():
    from neck_driver.fake.protocol_fake import open_ports

    g = demo_graph()
    name = f"sys-rt-{next(bus_names)}"
    with Neck.connect(f"fake://{name}") as neck:
        system = AttentionSystem(g, neck, rest=None)
        assert system.stop() is None and system.status() == SystemStatus(running=False)
        for _ in range(3):
            system.start()
            assert system.running
            assert [t.name for t in threading.enumerate()].count("attention-server") == 1
            with pytest.raises(RuntimeError):
                system.start()
            time.sleep(0.05)
            summary = system.stop()
            assert system.stop() is summary          # idempotent
            assert not system.running and summary["stopped"] == "stop"
            assert "attention-server" not in [t.name for t in threading.enumerate()]
        for _ in range(3):                            # and fresh systems on the same neck
            with AttentionSystem(g, neck, rest=None) as s:
                assert s.running
            assert s.summary()["error"] is None
    unregister_bus(name)
    assert not [p for p in open_ports() if name in p.port]


def test_a_real_time_run_follows_graph_changes_from_another_thread_and_rests():
    class MyGraph(Graph):                            # any kg graph subclass will do
        pass

    g = MyGraph()
    g.add_node("robot", "robot")
    name = f"sys-thr-{next(bus_names)}"
    with Neck.connect(f"fake://{name}") as neck:
        with AttentionSystem(g, neck) as system:
            def writer():
                g.add_node("cup", "object")
                g.set_transform("robot", "cup", xyz=(1.0, 0.5, 0.0))
                g.add_edge("robot", "cup", "want_see")

            t = threading.Thread(target=writer)
            t.start()
            t.join()
            deadline = time.monotonic() + 5.0
            while system.status().attended == 0 and time.monotonic() < deadline:
                time.sleep(0.02)
            st = system.status()
            assert st.attended >= 1 and st.points == 1 and st.running
            aim = system.head.aim(np.array([[1.0, 0.5, 0.0]]))
            assert st.target_pose == pytest.approx((aim.pan[0], aim.tilt[0]), abs=1e-6)
            assert st.head == pytest.approx(st.target_pose, abs=0.02)   # it looks at the cup
        summary = system.summary()
        assert summary["scenario"] == "embedded" and summary["clock"] == "real"
        assert summary["attended"] >= 1 and summary["error"] is None
        # stopped at the default config's rest pose
        assert neck.state().position == pytest.approx(neck.config.rest, abs=0.01)
    unregister_bus(name)


def test_bad_arguments_are_refused_before_anything_runs(sim_head):
    neck, bus, _ = sim_head()
    g = demo_graph()
    with pytest.raises(ValueError):
        AttentionSystem(g, neck, policy="no-such-policy")
    with pytest.raises(TypeError):
        AttentionSystem(object(), neck)
    with pytest.raises(TypeError):
        AttentionSystem(g, neck, faults={"lost_after_s": 1})
    with pytest.raises(ValueError):
        AttentionSystem(g, neck, rest="somewhere")
    with pytest.raises(ValueError):
        AttentionSystem(g, neck).run(-1.0)
    with pytest.raises(ValueError):
        FaultPolicy(recover_alerts={"sadness"})
    with pytest.raises(ValueError):
        FaultPolicy(lost_after_failures=0)


def test_simulated_run_gives_the_simulate_summary_plus_fault_counters(sim_head):
    from attention.trials.simulate import simulate

    neck, bus, clock = sim_head()
    sc = scene(duration=20.0)
    system, s, _ = run_with(neck, bus, duration=20.0, sc=sc)
    ref = simulate(sc, duration=20.0).summary()
    for key in ("points", "attended", "unattended_s", "epoch_times_s", "fovea_fraction",
                "rotation_rad", "cycles", "duration_s", "policy"):
        assert s[key] == ref[key], key
    assert s["faults"]["failed_cycles"] == 0 and s["faults"]["retries"] == 0
    assert s["stopped"] == "duration" and s["error"] is None and s["clock"] == "simulated"


def test_the_summary_is_the_neck_simulate_json_object_lower_bound_included(sim_head):
    # The README's claim: summary() is the `neck simulate --json` object plus the fault keys.
    from attention.trials.bounds import lower_bound_reporter
    from attention.trials.simulate import simulate

    neck, bus, clock = sim_head()
    sc = scene(duration=10.0, tables=(("t1", (2.0, 0.0, 0.0)), ("t2", (1.5, 1.5, 0.0))))
    _, s, _ = run_with(neck, bus, duration=10.0, sc=sc)
    ref = simulate(sc, duration=10.0, reporters=[lower_bound_reporter]).summary()
    assert set(ref) <= set(s)
    assert s["lower_bound_s"] == ref["lower_bound_s"] > 0
    assert s["lower_bound"] == ref["lower_bound"]
    assert s["bound_ratio"] == pytest.approx(s["unattended_s"]["max"] / s["lower_bound_s"])
    # Without a scenario there is no scene to bound; the keys are there, null.
    neck2, _, _ = sim_head()
    e = AttentionSystem(sc.build_graph(), neck2).run(2.0)
    assert set(ref) <= set(e)
    assert e["lower_bound_s"] is None and e["bound_ratio"] is None
    # reporters=() adds nothing.
    neck3, _, _ = sim_head()
    bare = AttentionSystem(sc.build_graph(), neck3, reporters=()).run(2.0)
    assert "lower_bound_s" not in bare
