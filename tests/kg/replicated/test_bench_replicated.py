"""tools/bench_replicated.py runs (small sizes) and prints one JSON object with every number."""

from __future__ import annotations

import importlib.util
import json

from kg_replicas import ROOT

BENCH = ROOT / "tools" / "bench_replicated.py"


def test_bench_replicated_json(capsys):
    spec = importlib.util.spec_from_file_location("bench_replicated", BENCH)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert module.main(["--mutations", "90", "--edges", "500", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    mesh, joiner, base = result["mesh"], result["late_joiner"], result["baseline"]
    assert mesh["mutations"] == 90 and mesh["replicas"] == 3
    assert 0 < mesh["visible_everywhere_s"] < 10
    assert mesh["puts_per_mutation"] == 1.0 and mesh["samples_per_mutation"] == 2.0
    assert joiner["edges"] == 500 and joiner["complete_at_join"] and joiner["fetched_bytes"] > 0
    assert base["mutations"] == 90 and base["graph_mutations_s"] > 0 and base["detached_merge_s"] > 0
