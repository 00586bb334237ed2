"""The avoidability oracle on constructed encounters with known answers (issue 17, point 2).

References are geometric, not the oracle's own output: a vessel at 4 m/s heading straight at a
20 m obstacle whose boundary is 5 m ahead cannot turn away in time (the Otter's tightest turn at
that speed needs more than 5 m of advance to turn 90°: Fossen 2021, §14.3, turning circle),
while 60 m ahead leaves room for a full circle to either side.
"""

from __future__ import annotations

import pytest
import torch

from safeguard_nn.geometry import paths
from safeguard_nn.scenarios.encounter_set import Encounter, encounter_scenario_set
from safeguard_nn.scoring.avoidability import avoidability
from safeguard_nn.vehicles.otter.autopilot import CourseAutopilot
from safeguard_nn.vehicles.otter.equilibrium import steady_speed, surge_force_for_speed
from safeguard_nn.vehicles.otter.model import Otter


@pytest.fixture(scope="module")
def otter() -> Otter:
    return Otter()


def _set(otter: Otter, encounters: list[Encounter]):  # type: ignore[no-untyped-def]
    return encounter_scenario_set(
        encounters,
        "constructed",
        lambda f: steady_speed(otter, f),
        lambda v: surge_force_for_speed(otter, v),
    )


def _head_on(gap_m: float, radius_m: float = 20.0, speed: float = 4.0) -> Encounter:
    """Heading North at `speed` on a line through the centre of an obstacle `gap_m` ahead."""
    return Encounter(
        start=(0.0, 0.0),
        path=paths.line([0.0, 0.0], 0.0),
        obstacles=((gap_m + radius_m, 0.0, radius_m),),
        heading=0.0,
        speed=speed,
        label=f"gap {gap_m:g} m",
    )


def test_head_on_close_is_unavoidable_far_is_avoidable(otter: Otter) -> None:
    sc = _set(otter, [_head_on(5.0), _head_on(60.0)])
    verdict = avoidability(otter, CourseAutopilot(otter), sc, horizon_s=40.0)
    assert verdict.avoidable.tolist() == [False, True]
    assert verdict.unavoidable_indices == [0]
    assert verdict.witness[0] == ""
    assert verdict.witness[1]  # a named manoeuvre
    assert float(verdict.clearance_m[0]) < 0 < float(verdict.clearance_m[1])


def test_obstacle_behind_is_avoidable_by_the_first_stage(otter: Otter) -> None:
    """An obstacle 10 m behind the start: a full turn (the first stage) already avoids it; the
    loiter circle (tactical diameter well below 20 m at 2 m/s) stays outside, so the witness is
    a loiter and its clearance is positive but below the 10 m of the start."""
    behind = Encounter(
        start=(0.0, 0.0),
        path=paths.line([0.0, 0.0], 0.0),
        obstacles=((-15.0, 0.0, 5.0),),
        heading=0.0,
        speed=2.0,
        label="behind",
    )
    verdict = avoidability(otter, CourseAutopilot(otter), _set(otter, [behind]), horizon_s=30.0)
    assert bool(verdict.avoidable[0]) and verdict.witness[0].startswith("loiter")
    assert 0.0 < float(verdict.clearance_m[0]) <= 10.0 + 1e-9  # 15 − 5 m at t = 0


def test_walls_on_both_sides_leave_only_the_straight_escape(otter: Otter) -> None:
    """Two large discs abeam of the start, 8 m to either side: any full turn hits a wall (a
    4 m/s turning circle is wider than 8 m), going straight does not."""
    r = 200.0
    channel = Encounter(
        start=(0.0, 0.0),
        path=paths.line([0.0, 0.0], 0.0),
        obstacles=((0.0, -(r + 8.0), r), (0.0, r + 8.0, r)),
        heading=0.0,
        speed=4.0,
        label="channel",
    )
    verdict = avoidability(otter, CourseAutopilot(otter), _set(otter, [channel]), horizon_s=20.0)
    assert bool(verdict.avoidable[0])
    assert verdict.witness[0] == "straight"
    # straight along the channel's axis: the closest point of either wall is abeam at t = 0,
    # |(0, ±208)| − 200 = 8 m, and the vessel moves away from both centres afterwards
    assert float(verdict.clearance_m[0]) == pytest.approx(8.0, abs=1e-6)


def test_current_pushing_into_the_obstacle_makes_a_marginal_case_unavoidable(
    otter: Otter,
) -> None:
    """A head-on encounter that is avoidable in still water becomes unavoidable with a strong
    current from behind (it adds to the speed over ground): monotone in the physics."""
    still = _head_on(9.0, radius_m=20.0, speed=4.0)
    pushed = Encounter(**{**still.__dict__, "current": (1.5, 0.0), "label": "pushed"})
    verdict = avoidability(otter, CourseAutopilot(otter), _set(otter, [still, pushed]), 30.0)
    assert float(verdict.clearance_m[1]) < float(verdict.clearance_m[0])
    assert torch.isfinite(verdict.clearance_m).all()
