"""Property tests: random mutation sequences against a reference model, and replay.

The model is the rules written the slow, obvious way (sets and a BFS). After every
step the graph must hold exactly the model's content, keep its own indexes coherent
(no dangling edge) and a subscriber that mirrors the events, from the start or from
a late ``replay=True``, must hold the same graph.
"""

from __future__ import annotations

from hypothesis import event, given, settings
from hypothesis import strategies as st

import kg
from kg import Graph

IDS = ["a", "b", "c", "d"]
TYPES = ["x", "y"]
CONTENTS = ["want_see", "is_at", "need_check"]

ids = st.sampled_from(IDS)
xyz = st.tuples(*[st.sampled_from([0.0, 1.0, -2.5])] * 3)

add_node = st.builds(lambda i, t: ("add_node", i, t), ids, st.sampled_from(TYPES))
remove_node = st.builds(lambda i: ("remove_node", i), ids)
add_edge = st.builds(lambda s, t, c: ("add_edge", s, t, c), ids, ids, st.sampled_from(CONTENTS))
remove_edge = st.builds(lambda s, t, c: ("remove_edge", s, t, c), ids, ids, st.sampled_from(CONTENTS))
set_transform = st.builds(lambda s, t, p: ("set_transform", s, t, p), ids, ids, xyz)
remove_transform = st.builds(lambda s, t: ("remove_transform", s, t), ids, ids)
# Weighted towards the operations that build structure, so that most runs reach
# a non-trivial graph before removals take it apart.
_weights = {add_node: 2, remove_node: 1, add_edge: 3, remove_edge: 1, set_transform: 4, remove_transform: 1}
mutation = st.sampled_from([s for s, w in _weights.items() for _ in range(w)]).flatmap(lambda s: s)
step = st.sampled_from(["one"] * 4 + ["transaction"]).flatmap(
    lambda kind: mutation if kind == "one"
    else st.lists(mutation, min_size=1, max_size=4).map(lambda ms: ("transaction", ms))
)


class Model:
    """The graph rules, written without any cleverness."""

    def __init__(self) -> None:
        self.nodes: dict[str, str] = {}
        self.text: set[tuple[str, str, str]] = set()
        self.tf: dict[tuple[str, str], tuple[float, ...]] = {}

    def copy(self) -> Model:
        m = Model()
        m.nodes, m.text, m.tf = dict(self.nodes), set(self.text), dict(self.tf)
        return m

    def connected(self, a: str, b: str) -> bool:
        seen, todo = {a}, [a]
        while todo:
            f = todo.pop()
            for s, t in self.tf:
                for u, v in ((s, t), (t, s)):
                    if u == f and v not in seen:
                        seen.add(v)
                        todo.append(v)
        return b in seen

    def apply(self, m: tuple) -> bool:
        """Apply; return False (and change nothing) where the graph must raise."""
        op = m[0]
        if op == "add_node":
            _, i, t = m
            if i in self.nodes:
                return self.nodes[i] == t
            self.nodes[i] = t
        elif op == "remove_node":
            i = m[1]
            if i not in self.nodes:
                return False
            del self.nodes[i]
            self.text = {e for e in self.text if i not in e[:2]}
            self.tf = {k: v for k, v in self.tf.items() if i not in k}
        elif op in ("add_edge", "set_transform"):
            s, t = m[1], m[2]
            if s not in self.nodes or t not in self.nodes:
                return False
            if op == "add_edge":
                self.text.add((s, t, m[3]))
            elif (s, t) in self.tf:
                self.tf[(s, t)] = m[3]
            elif s == t or (t, s) in self.tf or self.connected(s, t):
                return False
            else:
                self.tf[(s, t)] = m[3]
        elif op == "remove_edge":
            if m[1:] not in self.text:
                return False
            self.text.discard(m[1:])
        elif op == "remove_transform":
            if (m[1], m[2]) not in self.tf:
                return False
            del self.tf[(m[1], m[2])]
        return True


def apply_to_graph(g: Graph, m: tuple) -> bool:
    op = m[0]
    try:
        if op == "set_transform":
            g.set_transform(m[1], m[2], xyz=m[3])
        else:
            getattr(g, op)(*m[1:])
        return True
    except kg.GraphError:
        return False


def content_of(g: Graph):
    return (
        {n.id: n.type for n in g.nodes()},
        {(e.source, e.target, e.content) for e in g.edges(kind="text")},
        {(e.source, e.target): e.content.xyz for e in g.edges(kind="transform")},
    )


def normalised(d: dict):
    return sorted(map(repr, d["nodes"])), sorted(map(repr, d["edges"]))


@settings(max_examples=150, deadline=None)
@given(st.lists(add_node, min_size=2, max_size=6),
       st.lists(step, min_size=10, max_size=60), st.integers(0, 60))
def test_random_mutations_match_the_model_and_replay(seed_nodes, steps, late_at):
    g = Graph()
    model = Model()
    mirror = Graph()
    g.subscribe(lambda e: mirror.apply(e.as_mutation()))
    late: Graph | None = None
    n_events = []
    g.subscribe(n_events.append)

    # Start from a few nodes so that most edge operations have something to act on.
    for index, st_ in enumerate(seed_nodes + steps):
        if index == late_at:
            late = Graph()
            g.subscribe(lambda e, target=late: target.apply(e.as_mutation()), replay=True)
        before = len(n_events)
        if st_[0] == "transaction":
            trial = model.copy()
            expected = all(trial.apply(m) for m in st_[1])
            try:
                with g.transaction():
                    for m in st_[1]:
                        if not apply_to_graph(g, m):
                            raise RuntimeError("abort")
                ok = True
            except RuntimeError:
                ok = False
            assert ok == expected
            if ok:
                model = trial
            else:
                assert len(n_events) == before  # a rolled-back transaction is silent
        else:
            assert apply_to_graph(g, st_) == model.copy().apply(st_)
            model.apply(st_)
        nodes, text, tf = content_of(g)
        assert (nodes, text, tf) == (model.nodes, model.text, model.tf)
        g._check_invariants()

    data = g.to_dict()
    event(f"transforms at the end: {min(len(model.tf), 3)}+")
    event(f"events: {min(len(n_events) // 5 * 5, 30)}+")
    event(f"updates: {min(sum(e.action == 'updated' for e in n_events), 1)}+")
    assert normalised(mirror.to_dict()) == normalised(data)
    if late is not None:
        assert normalised(late.to_dict()) == normalised(data)
    seqs = [e.seq for e in n_events]
    assert seqs == sorted(seqs) and len(set(seqs)) == len(seqs)
    assert normalised(Graph.from_dict(data).to_dict()) == normalised(data)
