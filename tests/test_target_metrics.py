"""What collision-avoidance studies score by (issue 31, item 5), against hand-computed passes.

CPA per target (centre distance and time, passing clearance to the disc, near miss below one
Otter hull length) and the course changes (runs turning one way faster than 1 °/s, apparent
from 20°, COLREG Rule 8(b)) on trajectories written down by hand.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from safeguard_nn.scoring.encounter_metrics import (
    APPARENT_DEG,
    NEAR_MISS_M,
    course_changes,
    target_passes,
)


def test_thresholds_are_the_stated_ones() -> None:
    assert NEAR_MISS_M == 2.0 and APPARENT_DEG == 20.0  # one Otter hull length; Rule 8(b)


def test_cpa_of_a_static_and_a_crossing_target() -> None:
    """Own ship along North at 1 m/s, 1-s samples. A static disc at (10, 3), r = 1: CPA 3 m at
    10 s, passing clearance 2 m (not a near miss: below 2 m is). A target from (20, 5) at 1 m/s
    southbound: relative (2t − 20, −5), CPA 5 m at 10 s; r = 3.5 m: passing 1.5 m, a near miss.
    The padding's copy of the last target is reported once."""
    t = np.arange(0.0, 21.0)
    p = np.stack((t, np.zeros_like(t)), axis=-1)[None]  # (1, N, 2)
    obstacles = np.array([[[10.0, 3.0, 1.0], [20.0, 5.0, 3.5], [20.0, 5.0, 3.5]]])
    velocity = np.array([[[0.0, 0.0], [-1.0, 0.0], [-1.0, 0.0]]])
    rows = target_passes(t, p, obstacles, velocity)[0]
    assert [r["target"] for r in rows] == [0, 1]
    assert rows[0]["cpa_m"] == pytest.approx(3.0) and rows[0]["tcpa_s"] == 10.0
    assert rows[0]["passing_m"] == pytest.approx(2.0) and rows[0]["near_miss"] is False
    assert rows[1]["cpa_m"] == pytest.approx(5.0) and rows[1]["tcpa_s"] == 10.0
    assert rows[1]["passing_m"] == pytest.approx(1.5) and rows[1]["near_miss"] is True


def test_course_changes_and_whether_each_is_apparent() -> None:
    """Hold 0° for 5 s, turn to starboard at 5 °/s for 5 s (+25°, apparent), hold, turn back
    at 2 °/s for 5 s (−10°, not apparent), hold; a second scenario turns from 170° through
    180° to −170° (+20° over the wrap: apparent)."""
    t = np.arange(0.0, 30.5, 0.5)
    chi = np.piecewise(
        t,
        [t < 5, (t >= 5) & (t < 10), (t >= 10) & (t < 15), (t >= 15) & (t < 20), t >= 20],
        [0.0, lambda x: 5.0 * (x - 5), 25.0, lambda x: 25.0 - 2.0 * (x - 15), 15.0],
    )
    wrap = np.where(t < 10, 170.0, np.minimum(170.0 + 4.0 * (t - 10), 190.0))
    wrap = (wrap + 180.0) % 360.0 - 180.0  # as a course is stored: (−180°, 180°]
    out = course_changes(t, np.radians(np.stack((chi, wrap))))
    first = out[0]
    assert first["count"] == 2 and first["apparent_count"] == 1
    a, b = first["changes"]
    assert (a["start_s"], a["end_s"], a["apparent"]) == (5.0, 10.0, True)
    assert a["change_deg"] == pytest.approx(25.0)
    assert (b["start_s"], b["end_s"], b["apparent"]) == (15.0, 20.0, False)
    assert b["change_deg"] == pytest.approx(-10.0)
    second = out[1]
    assert second["count"] == 1 and second["changes"][0]["change_deg"] == pytest.approx(20.0)
    assert second["changes"][0]["apparent"] is True
    assert math.isclose(second["changes"][0]["start_s"], 10.0)
