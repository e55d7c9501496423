"""Metrics against a hand-built timeline (every number worked out in the comments)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from attention.kinematics import HeadModel
from attention.metrics import Metrics

HEAD = HeadModel()  # camera at the origin, 58 x 45 deg, fovea 0.5
# p0 straight ahead, p1 at pan 1.0 rad: never both in the fovea.
P = np.array([[3.0, 0.0, 0.0], [3 * math.cos(1.0), 3 * math.sin(1.0), 0.0]])
IDS = ("a.x.0", "a.x.1")


def timeline(m: Metrics) -> None:
    m.add_points(IDS, 0.0)
    #           t    pan  tilt  vpan vtilt       seen      settled
    m.sample(0.0, 0.0, 0.0, 0.0, 0.0, IDS, P)    # p0       yes
    m.attend(["a.x.0"], 0.5)
    m.sample(1.0, 0.5, 0.0, 1.0, 0.0, IDS, P)    # -        no
    m.sample(2.0, 1.0, 0.0, 0.0, 0.0, IDS, P)    # p1       yes
    m.attend(["a.x.1"], 2.5)                     # epoch 1 complete: 2.5 s
    m.sample(3.0, 1.0, 0.0, 0.0, 0.0, IDS, P)    # p1       yes
    m.sample(4.0, 0.0, 0.0, 1.0, 0.0, IDS, P)    # p0       no
    m.attend(["a.x.0"], 4.5)


def test_hand_built_timeline():
    m = Metrics(HEAD, settle_velocity=0.05)
    timeline(m)
    r = m.report(5.0)
    # seen: p0 unseen [1, 4] = 3 s; p1 unseen [0, 2] = 2 s and [4, 5 (end)] = 1 s.
    assert r.unattended_s == {"max": 3.0, "mean": 2.0, "median": 2.0, "count": 3}
    assert r.per_point_max_s == {"a.x.0": 3.0, "a.x.1": 2.0}
    # observed: p0 unobserved from 1 to the end (seen at 4 while moving) = 4 s;
    # p1 unobserved [0, 2] and [4, 5].
    assert r.unattended_observed_s["max"] == 4.0
    assert r.unattended_observed_s["mean"] == pytest.approx(7 / 3)
    assert r.unattended_observed_s["median"] == 2.0
    assert r.per_point_max_observed_s == {"a.x.0": 4.0, "a.x.1": 2.0}
    # Some point seen over [0,1), [2,3), [3,4), [4,5]: 4 of 5 s. Observed: [0,1), [2,4): 3 s.
    assert r.fovea_fraction == pytest.approx(0.8)
    assert r.observed_fraction == pytest.approx(0.6)
    # Rotation: 0.5 + 0.5 + 0 + 1.0 of pan.
    assert r.rotation_rad == pytest.approx(2.0)
    assert r.epoch_times_s == [2.5]
    assert r.epochs[0]["rotation"] == pytest.approx(1.0)   # samples up to t = 2
    assert r.attended == 3 and r.points == 2 and r.samples == 5
    assert r.duration_s == 5.0 and r.unreachable == []


def test_report_does_not_disturb_the_accumulator():
    m = Metrics(HEAD)
    timeline(m)
    first = m.report(5.0)
    again = m.report(5.0)
    assert first.to_dict() == again.to_dict()
    later = m.report(7.0)               # p1's open interval grows with the end time
    assert later.unattended_s["max"] == 3.0 and later.per_point_max_s["a.x.1"] == 3.0


def test_removal_closes_the_interval_and_releases_the_epoch():
    m = Metrics(HEAD)
    m.add_points(IDS[:1], 0.0)
    m.sample(0.0, 0.0, 0.0, 0.0, 0.0, IDS[:1], P[:1])        # p0 seen at once: no interval
    m.add_points(["b.y.0"], 1.0)                             # far behind: never seen
    ids = IDS[:1] + ("b.y.0",)
    pts = np.vstack([P[:1], [[-3.0, 0.0, 0.0]]])
    m.sample(2.0, 0.0, 0.0, 0.0, 0.0, ids, pts)
    m.attend(["a.x.0"], 2.5)                                 # b.y.0 still pending
    m.remove_points(["b.y.0"], 4.5)                          # unseen 1.0 .. 4.5
    r = m.report(6.0)
    assert r.unattended_s["max"] == 3.5 and r.unattended_s["count"] == 1
    # The epoch ends when the point holding it up leaves.
    assert r.epoch_times_s == [4.5]
    assert r.points == 2


def test_unreachable_and_watchdog_are_reported():
    m = Metrics(HEAD)
    m.add_points(["a.x.0"], 0.0)
    m.unreachable("a.x.0", "outside the pan limits", 0.0)
    m.watchdog(1.0)
    r = m.report(2.0, points_ever_unreachable=["c.z.1"])
    assert r.unreachable == ["a.x.0", "c.z.1"] and r.watchdog == 1
    # Never sampled in the fovea: unattended for the whole trial.
    assert r.unattended_s["max"] == 2.0


def test_samples_must_not_go_back():
    m = Metrics(HEAD)
    m.sample(1.0, 0, 0, 0, 0, (), np.zeros((0, 3)))
    with pytest.raises(ValueError):
        m.sample(0.5, 0, 0, 0, 0, (), np.zeros((0, 3)))


def test_an_unreachable_point_never_holds_an_epoch_open():
    m = Metrics(HEAD)
    m.add_points(IDS, 0.0)
    m.unreachable("a.x.1", "no pose within the pan limits holds it in the fovea", 0.5)
    m.attend(["a.x.0"], 1.0)                      # the only reachable point: epoch 1 done
    m.attend(["a.x.0"], 2.0)                      # epoch 2 done
    m.reachable("a.x.1", 2.5)                     # back: epoch 3 waits for it
    m.attend(["a.x.0"], 3.0)
    m.attend(["a.x.1"], 4.0)
    r = m.report(5.0, points_ever_unreachable={"a.x.1": "ignored (first reason kept)"})
    assert r.epoch_times_s == [1.0, 1.0, 2.0]
    assert r.unreachable == ["a.x.1"]
    assert r.unreachable_reasons == {
        "a.x.1": "no pose within the pan limits holds it in the fovea"}


def test_a_scene_of_unreachable_points_completes_no_epoch():
    m = Metrics(HEAD)
    m.add_points(IDS, 0.0)
    m.unreachable("a.x.0", "too close to the head", 0.0)
    m.unreachable("a.x.1", "too close to the head", 0.0)
    assert m.report(3.0).epoch_times_s == []
