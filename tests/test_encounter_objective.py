"""The whole-encounter objective (``loss.kind=encounter``) against a hand-computed case.

Four samples one second apart beside a path that runs north; every term is
computed by hand below from the numbers of the trajectory (docs/training.md gives the formula).
"""

from __future__ import annotations

import math

import pytest
import torch

from safeguard_nn.scoring.encounter import EncounterWeights, encounter_objective


def _case(shift_m: float = 0.0) -> dict[str, torch.Tensor]:
    d = torch.float64
    return {
        "t": torch.tensor([0.0, 1.0, 2.0, 3.0], dtype=d),
        "p": torch.tensor([[0.0, 0.0], [5.0, 1.0], [10.0, 2.0 - shift_m], [15.0, 1.0]], dtype=d)[
            :, None
        ],
        "cross_track": torch.tensor([[0.0], [1.0], [2.0], [1.0]], dtype=d),
        "turn_rate": torch.deg2rad(torch.tensor([[0.0], [10.0], [0.0], [-10.0]], dtype=d)),
        "course": torch.tensor([[0.0], [0.2], [0.1], [-0.2]], dtype=d),
        "path_course": torch.zeros(4, 1, dtype=d),  # the path runs north
    }


def test_every_term_against_the_hand_computation() -> None:
    w = EncounterWeights(
        w_xt=1.0,
        w_turn=0.1,
        w_cpa=100.0,
        d_cpa_m=1.0,
        w_apparent=1.0,
        apparent_deg=20.0,
        apparent_range_m=10.0,
        c_entry=1e4,
    )
    obstacles = torch.tensor([[[10.0, 3.0, 1.0]]], dtype=torch.float64)
    e = encounter_objective(**_case(), obstacles=obstacles, weights=w)
    # samples k = 1..3, dt = 1 s
    assert float(e.cross_track) == pytest.approx(1 + 4 + 1)  # ∫ε² dt
    assert float(e.turn_rate) == pytest.approx(0.1 * (100 + 0 + 100))  # ∫ω² dt, ω in °/s
    assert float(e.cpa_m) == pytest.approx(0.0)  # (10, 2) lies on the unit circle about (10, 3)
    assert float(e.cpa) == pytest.approx(100.0 * (1.0 - 0.0) ** 2)
    # largest |course − 0| within 10 m of the boundary: 0.2 rad = 11.459°
    assert float(e.apparent) == pytest.approx((20.0 - math.degrees(0.2)) ** 2)
    assert float(e.entry) == 0.0
    assert float(e.total) == pytest.approx(6 + 20 + 100 + (20.0 - math.degrees(0.2)) ** 2)
    # half a metre inside the disc at k = 2: the CPA and entry terms grow
    inside = encounter_objective(**_case(shift_m=-0.5), obstacles=obstacles, weights=w)
    assert float(inside.cpa_m) == pytest.approx(-0.5)
    assert float(inside.cpa) == pytest.approx(100.0 * 1.5**2)
    assert float(inside.entry) == pytest.approx(1e4 * 0.25)


def test_no_obstacle_within_range_leaves_only_the_integrals() -> None:
    far = torch.tensor([[[10.0, 40.0, 1.0]]], dtype=torch.float64)
    e = encounter_objective(**_case(), obstacles=far, weights=EncounterWeights())
    assert float(e.apparent) == 0.0 and float(e.cpa) == 0.0
    assert float(e.total) == pytest.approx(6 + 0.1 * 200)
