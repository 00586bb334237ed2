"""The figure of the unicycle's moving encounters outside the theorem's hypotheses.

Reference: the hypotheses re-derived here by brute force (obstacle speed against the vehicle's,
the discs' distance sampled densely in time), and the clearance recomputed from the set.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from safeguard_nn.assembly.build import build_scenarios
from safeguard_nn.studies.moving import QUICK
from safeguard_nn.studies.moving_figure import outside_encounters
from safeguard_nn.studies.safety_report import report_config


def test_outside_encounters_are_those_failing_a_hypothesis() -> None:
    s = replace(QUICK, unicycle_count=40, unicycle_horizon_s=20.0)
    summary, fig = outside_encounters(s, count=2)
    cfg = report_config(
        "unicycle", s.unicycle_count, s.report(s.unicycle_speeds_mps), s.unicycle_step_s, 20.0
    )
    sc = build_scenarios(cfg)
    obs, w = sc.obstacles.numpy(), sc.obstacle_velocity.numpy()
    slower = (np.linalg.norm(w, axis=-1) < sc.speed.numpy()[:, None]).all(axis=1)
    t = np.linspace(0.0, 20.0, 4001)
    disjoint = np.ones(len(sc), dtype=bool)
    for i in range(obs.shape[1]):
        for j in range(i + 1, obs.shape[1]):
            same = (obs[:, i] == obs[:, j]).all(-1) & (w[:, i] == w[:, j]).all(-1)
            d = (
                obs[:, None, j, :2]
                - obs[:, None, i, :2]
                + t[None, :, None] * (w[:, j] - w[:, i])[:, None]
            )
            gap = np.linalg.norm(d, axis=-1).min(axis=1) - obs[:, i, 2] - obs[:, j, 2]
            disjoint &= same | (gap > 1e-6)
    expected = np.flatnonzero(~(slower & disjoint)).tolist()
    assert [r["index"] for r in summary["rows"]] == expected
    assert summary["outside"] == len(expected) > 0
    assert summary["entries"] == sum(r["entered"] for r in summary["rows"])
    assert all(r["entered"] == (r["min_clearance_m"] < -1e-6) for r in summary["rows"])
    assert len(summary["shown"]) == min(2, summary["entries"]) == len(fig.axes)
