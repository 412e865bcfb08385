"""The APPROACH trace tool's summary (tests/approach_trace.py): phantom touching from the ground truth."""

from __future__ import annotations

import numpy as np
import pytest

from tests.approach_trace import summarize


def _record(touch_t, end="ready", t_end=5.0):
    return {"t_start": 0.0, "face": "+x", "t_touch": touch_t[0] if len(touch_t) else None, "t_end": t_end,
            "end": end, "moment": False, "last_true": {"weight": touch_t[0] + 0.3 if len(touch_t) else 0.0},
            "prev": {}, "touch_samples": list(touch_t)}


def test_touching_without_a_true_contact_is_phantom() -> None:
    ts = np.round(np.arange(1.0, 3.0, 0.004), 3)  # 2 s of touching samples at 250 Hz
    truth = np.round(np.arange(1.0, 2.0, 0.001), 3)  # the ground truth has the cage touching for the first second
    row = summarize([_record(ts)], truth)[0]
    assert row["touching_s"] == pytest.approx(2.0, abs=0.01)
    assert row["phantom_touching_s"] == pytest.approx(1.0 - 0.05, abs=0.02)  # within 50 ms of a true contact: true
    assert row["to_touch_s"] == pytest.approx(1.0) and row["last_true_after_touch_s"] == {"weight": pytest.approx(0.3)}
    assert summarize([_record(ts)], np.empty(0))[0]["phantom_touching_s"] == pytest.approx(2.0, abs=0.01)
    assert summarize([_record(ts)], None)[0]["phantom_touching_s"] is None  # no ground truth: unknown


def test_an_approach_that_never_touched() -> None:
    row = summarize([_record([], end=None, t_end=None) | {"t_last": 20.0}], np.empty(0))[0]
    assert row["end"] == "left" and row["to_touch_s"] is None and row["touching_s"] == 0.0
    assert row["duration_s"] == pytest.approx(20.0)
