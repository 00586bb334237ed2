"""Theorem 2 under the unicycle's default settings (issue 17, point 7).

A freshly initialised network on random unicycle encounters never enters any obstacle
(Theorem 2), and with the default step (``vehicle.rk4_step_s`` = 0.02 s) the rk4 error of a
vehicle sliding along a boundary stays below the entry tolerance, so ``entered`` (one definition,
:func:`safeguard_nn.geometry.obstacles.entered`) reports none. At the former 0.1 s step the same
runs leave the disc by more than the tolerance: the step is what makes the difference.

Both run the paper's law on the true discs (``safeguard=paper``): the unicycle's default
(``safeguard=unicycle``, issue 33) adds the discrete-time margin, under which no rk4 step enters
at any step (tests/test_discrete_guarantee.py); here the step alone is tested.
"""

from __future__ import annotations

import numpy as np

from safeguard_nn.assembly.build import build_saturation, build_scenarios
from safeguard_nn.geometry.obstacles import ENTRY_TOLERANCE_M
from safeguard_nn.studies.safety import simulate_clearance
from tests.hydra_config import compose_config

BASE = [
    "vehicle=unicycle",
    "safeguard=paper",
    "checkpoint=null",
    "scenario=random_encounters",
    "scenario.count=60",
    "scenario.seed=11",
    "sim.horizon_s=40",
    "sim.samples=2001",  # one sample per 0.02 s step: every rk4 node is scored
    "sim.compile=false",
]


def test_default_step_keeps_rk4_error_below_the_entry_tolerance() -> None:
    cfg = compose_config("evaluate", BASE)
    assert cfg.sim.step_s == 0.02 and cfg.safeguard.side == "nominal"
    sc = build_scenarios(cfg)
    r = simulate_clearance(cfg, sc, build_saturation(cfg))
    assert r.entries == 0
    assert float(r.min_clearance_m.min()) >= -ENTRY_TOLERANCE_M
    assert int(np.sum(r.min_clearance_m < 0.05)) >= 3  # close passes: the guarantee is exercised


def test_default_evaluation_set_enters_only_at_the_old_coarse_step() -> None:
    """`evaluate.py vehicle=unicycle saturation=tanh saturation.a=0.5 checkpoint=null` (the Fig. 5
    set; the steep σ makes the vehicle slide along the boundary): no entry at the default step;
    at 0.1 s the rk4 error (< 1 cm) crosses the tolerance."""
    base = [
        *("vehicle=unicycle", "safeguard=paper", "checkpoint=null"),
        *("saturation=tanh", "saturation.a=0.5"),
        *("sim.compile=false", "sim.horizon_s=40"),
    ]
    fine = compose_config("evaluate", [*base, "sim.samples=2001"])
    sc = build_scenarios(fine)
    r = simulate_clearance(fine, sc, build_saturation(fine))
    assert r.entries == 0 and float(r.min_clearance_m.min()) < 1e-3  # it does slide along
    coarse = compose_config("evaluate", [*base, "sim.step_s=0.1", "sim.samples=401"])
    rc = simulate_clearance(coarse, sc, build_saturation(coarse))
    assert -1e-2 < float(rc.min_clearance_m.min()) < -ENTRY_TOLERANCE_M
