"""The fairness cursor on its own: cyclic walk, skipping, cycles, splicing."""

import pytest

from attention.planning.cursor import Cursor

pytestmark = pytest.mark.ideal_only("builds no servo")


def test_walk_skip_cycle_and_splice():
    ids = {1: ["a"], 2: ["b", "c"], 3: ["d"], 4: ["e"]}
    tour = [1, 2, 3, 4]
    c = Cursor()
    seen = [c.next(tour, ids.get, start=2) for _ in range(4)]
    assert [k for k, _ in seen] == [3, 4, 1, 2]
    assert [cr for _, cr in seen] == [("d",), ("e",), ("a",), ("b", "c")]
    assert c.cycle == 0
    assert c.next(tour, ids.get) == (3, ("d",)) and c.cycle == 1      # everyone done: new cycle
    c.mark(["e"])                                    # seen elsewhere this cycle: skip 4
    assert c.next(tour, ids.get)[0] == 1
    c.spliced(tour, 1)                               # the last one goes: resume after 4
    assert tour == [2, 3, 4] and c.last == 4
    ids[5] = ["f"]
    tour.insert(2, 5)                                # a new point joins the current cycle
    assert [c.next(tour, ids.get)[0] for _ in range(2)] == [2, 5]
    assert c.cycle == 1
    assert c.next(tour, ids.get) == (4, ("e",)) and c.cycle == 2
    c.forget(["e"])
    c.keep_only(["b"])
    assert c.done == set()


def test_single_fixation_repeats_every_cycle():
    c = Cursor()
    assert [c.next([7], {7: ["x"]}.get) for _ in range(3)] == [(7, ("x",))] * 3
    assert c.cycle == 2
