"""The Otter safeguard keeps freshly initialised networks out of every obstacle (issues 17, 30).

Proposition 1 of docs/otter_safety.md: with σ = sin ē on the true boundary (for any weights), the
side from the vessel's course and a_φ ≥ T_a·max(Ḃ, 0) (the approach floor, the default since issue
30), no obstacle is entered while the course error on the boundary stays below ē. The test runs the
default configuration (``safeguard=otter``) on random encounters with 1–3 obstacles, currents up to
0.5 m/s and every boundary at least 30 m from the start, keeps those the avoidability oracle calls
avoidable (an independent check: full turns within the yaw-moment limit), and asserts no entry for
three fresh networks, one of them with its weights ×10 (the slow tier adds one ×30). The paper's law
on the same encounters does enter, so the test can fail. The default suite runs 150
avoidable encounters (drawn 160); the slow tier the full 500 (drawn 520).
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from safeguard_nn.assembly.build import build_autopilot, build_saturation
from safeguard_nn.scenarios.random import random_encounter_set
from safeguard_nn.scenarios.sets import ScenarioSet
from safeguard_nn.scoring.avoidability import avoidability
from safeguard_nn.studies.safety import simulate_clearance
from safeguard_nn.vehicles.otter.equilibrium import steady_speed, surge_force_for_speed
from safeguard_nn.vehicles.otter.model import Otter
from tests.hydra_config import compose_config

HORIZON_S = 60.0
#: avoidable encounters kept → drawn (the oracle finds ≥ 96 % of these draws avoidable)
SIZES = {150: 160, 500: 520}


def _config(*overrides: str):  # type: ignore[no-untyped-def]
    return compose_config(
        "evaluate",
        [
            "checkpoint=null",
            f"sim.horizon_s={HORIZON_S}",
            f"sim.samples={round(HORIZON_S / 0.1) + 1}",
            "sim.compile=false",
            "logger.tensorboard=false",
            "logger.progress=false",
            *overrides,
        ],
    )


@pytest.fixture(
    scope="module",
    params=[pytest.param(150, id="150"), pytest.param(500, id="500", marks=pytest.mark.slow)],
)
def encounters(request: pytest.FixtureRequest) -> ScenarioSet:
    size: int = request.param
    otter = Otter()
    sc = random_encounter_set(
        SIZES[size],
        20261217,
        0.5,
        lambda f: steady_speed(otter, f),
        lambda v: surge_force_for_speed(otter, v),
        max_obstacles=3,
        min_gap_m=30.0,
    )
    cfg = _config()
    verdict = avoidability(otter, build_autopilot(cfg, otter), sc, HORIZON_S)
    keep = torch.nonzero(verdict.avoidable).flatten().tolist()
    assert len(keep) >= size, f"only {len(keep)} of {SIZES[size]} encounters are avoidable"
    return sc.subset(keep[:size])


@pytest.mark.parametrize(
    ("seed", "scale"),
    [
        (101, 1.0),
        (102, 1.0),
        pytest.param(103, 10.0, id="103-weights-x10"),
        pytest.param(104, 30.0, id="104-weights-x30", marks=pytest.mark.slow),
    ],
)
def test_fresh_networks_never_enter_with_the_otter_safeguard(
    encounters: ScenarioSet, seed: int, scale: float
) -> None:
    """Fresh networks, and fresh networks whose weights are scaled up (their a_φ then jumps
    between its floor and a_max across the state space), under the default safeguard."""
    cfg = _config(f"saturation.seed={seed}")
    assert cfg.safeguard.side == "course" and cfg.safeguard.tracking_error_deg > 0
    assert cfg.safeguard.floor == "approach"
    sat = build_saturation(cfg)
    with torch.no_grad():
        for p in sat.parameters():
            p.mul_(scale)
    r = simulate_clearance(cfg, encounters, sat, chunk=len(encounters))
    worst = int(np.argmin(r.min_clearance_m))
    assert r.entries == 0, (
        f"{r.entries} entries; worst {encounters.labels[worst]}: {r.min_clearance_m[worst]:.3f} m"
    )


def test_the_papers_law_enters_the_same_encounters(encounters: ScenarioSet) -> None:
    """The contrast that shows the test above can fail: the paper's law with a fresh network."""
    cfg = _config("safeguard=paper", "saturation.seed=101")
    r = simulate_clearance(cfg, encounters, build_saturation(cfg), chunk=len(encounters))
    assert r.entries > 0
