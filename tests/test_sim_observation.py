"""An observation's lazy frame and regions, and a step's notes."""

from __future__ import annotations

import numpy as np

from conic_planner.sim import Observation, StepNotes


def _observation(frame, ellipses) -> Observation:
    zero = np.zeros(3)
    return Observation(0.0, zero, zero, None, frame, ellipses, zero, zero, np.eye(3), 1e3, 0.1)


def test_the_frame_and_the_regions_are_read_once_on_first_read():
    # Given as functions, each is called on the first read only, and the regions'
    # `detected` flag turns on then; given as values, they are known at once.
    calls = {"frame": 0, "ellipses": 0}
    image = np.full((8, 8), 200, np.uint8)

    def render():
        calls["frame"] += 1
        return image

    def detect():
        calls["ellipses"] += 1
        return iter(["region"])  # any iterable: it is listed once

    obs = _observation(render, detect)
    assert not obs.detected and calls == {"frame": 0, "ellipses": 0}
    assert obs.ellipses == ["region"] and obs.ellipses == ["region"]
    assert obs.detected and calls["ellipses"] == 1
    assert obs.frame is image and obs.frame is image and calls["frame"] == 1
    known = _observation(image, [])
    assert known.detected and known.frame is image and known.ellipses == []
    known.ellipses = detect  # assigned later, lazy again
    assert not known.detected and known.ellipses == ["region"] and calls["ellipses"] == 2


def test_step_notes_keep_the_first_reason():
    # explain() records a reason only when the step has none; assignment replaces it.
    notes = StepNotes()
    assert (notes.planned, notes.plan_status, notes.region, notes.reason) == (False, "", -1, "")
    notes.explain("no bright region: holding the last plan")
    notes.explain("no plan yet: hovering")
    assert notes.reason == "no bright region: holding the last plan"
    notes.reason = "MPC infeasible: braking"
    assert notes.reason == "MPC infeasible: braking"
