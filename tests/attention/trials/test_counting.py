"""The other counts of a run: fovea entries and the intervals out of the fovea they end."""

from __future__ import annotations

import numpy as np
import pytest

from attention.kinematics import HeadModel
from attention.trials.counting import CreditLog, FoveaLog, count_listeners, counts
from neck_driver.config import default_config
from neck_driver.state import JointState, NeckState

POINT = np.array([[3.0, 0.0, 1.0]])


def state(pan: float, tilt: float = 0.0) -> NeckState:
    def joint(p: float) -> JointState:
        return JointState(p, 0.0, False, 0.0, 0, 30.0, 12.0)
    return NeckState(joint(pan), joint(tilt), 0.0)


def aim(head: HeadModel) -> tuple[float, float]:
    pan, tilt, _reason = head.aim_one(POINT[0])
    return pan, tilt


def test_an_entry_closes_the_interval_out_of_the_fovea_since_it_left_or_was_added():
    head = HeadModel.from_config(default_config())
    pan, tilt = aim(head)
    log = FoveaLog(head)
    ids = ["t.a.0"]
    log.on_points_added(ids, 1.0)
    log.on_sample(1.0, state(pan + 1.0, tilt), ids, POINT)      # out since it was added
    log.on_sample(2.5, state(pan, tilt), ids, POINT)            # in: 1.5 s out
    log.on_sample(3.0, state(pan, tilt), ids, POINT)            # still in: no new entry
    log.on_sample(4.0, state(pan - 1.0, tilt), ids, POINT)      # leaves at 4.0
    log.on_sample(4.5, state(pan, tilt), ids, POINT)            # back after 0.5 s
    assert log.intervals == pytest.approx([1.5, 0.5])
    assert log.entries() == 2 and log.entries(longer_than=1.0) == 1
    assert log.stats(1.0)["max"] == pytest.approx(1.5)
    log.on_points_removed(ids, 5.0)
    log.on_sample(6.0, state(pan + 1.0, tilt), [], np.zeros((0, 3)))
    assert log.entries() == 2


def test_a_point_in_the_image_but_not_the_fovea_enters_only_the_image_log():
    config = default_config()
    logs = count_listeners(config)
    head = HeadModel.from_config(config)
    pan, tilt = aim(head)
    # Half way between the fovea's edge and the image's: in the image, out of the fovea.
    half_fov = np.radians(config.camera.hfov_deg) / 2.0
    off = pan + 0.75 * half_fov
    ids = ["t.a.0"]
    for log in (logs["fovea"], logs["image"]):
        log.on_points_added(ids, 0.0)
    for t in (0.0, 2.0):
        pose = state(pan + 1.5, tilt) if t == 0.0 else state(off, tilt)
        for log in (logs["fovea"], logs["image"]):
            log.on_sample(t, pose, ids, POINT)
    out = counts(logs)
    assert out["fovea_entries"] == 0
    assert out["code_log_entries"] == 1 and out["code_log_unattended_s"]["max"] == 2.0


def test_credit_gaps_run_from_the_arrival_and_between_credits():
    log = CreditLog()
    log.on_points_added(["a", "b"], 0.0)
    log.on_attend(["a"], 2.0, "fixation")
    log.on_attend(["a", "b"], 5.0, "fovea")
    log.on_points_removed(["a"], 6.0)
    log.on_attend(["a"], 7.0, "fixation")                      # gone: not counted
    assert log.gaps == [2.0, 3.0, 5.0]
