"""The unicycle's avoidability oracle (issue 31, item 3) against hand-computed geometry.

A straight leg's closest approach to a disc moving at constant velocity is exact
(t* = −Δᵀv/|v|², clamped to the leg), so the verdict and its clearance are checked against
closed forms: running away from a static disc, four courses past a head-on target moving at
twice the own speed, a disc too large and fast to escape by any manoeuvre (no witness may
exist), and a box whose only exit needs a bend (no one-course witness, a two-leg one).
"""

from __future__ import annotations

import math

import pytest
import torch

from safeguard_nn.geometry import paths
from safeguard_nn.scenarios.encounter_set import Encounter, encounter_scenario_set
from safeguard_nn.scenarios.sets import ScenarioSet
from safeguard_nn.scoring.unicycle_avoidability import unicycle_avoidability


def _set(encounters: list[Encounter]) -> ScenarioSet:
    return encounter_scenario_set(
        encounters, "constructed", lambda f: f, lambda v: v, vehicle="unicycle"
    )


def _enc(
    obstacles: tuple[tuple[float, float, float], ...],
    velocity: tuple[tuple[float, float], ...] = (),
    speed: float = 1.0,
) -> Encounter:
    return Encounter(
        start=(0.0, 0.0),
        path=paths.line([0.0, 0.0], 0.0),
        obstacles=obstacles,
        heading=0.0,
        speed=speed,
        obstacle_velocity=velocity,
    )


def test_running_away_from_a_static_disc() -> None:
    """Disc 100 m ahead, r = 10 m: any course that does not close (90°–270°) keeps the start's
    90 m, which no course can beat; the witness is one of them."""
    v = unicycle_avoidability(_set([_enc(((100.0, 0.0, 10.0),))]), horizon_s=50.0)
    assert bool(v.avoidable[0]) and float(v.clearance_m[0]) == pytest.approx(90.0, abs=1e-9)
    course = math.radians(float(v.witness[0].split()[1]))
    assert math.cos(course) <= 1e-12


def test_four_courses_past_a_fast_head_on_target() -> None:
    """Target 40 m ahead, r = 2 m, closing at 2 m/s; U = 1 m/s, four courses. North and south
    meet it (relative velocity along the line of centres); east and west pass at 40/√5 m."""
    sc = _set([_enc(((40.0, 0.0, 2.0),), ((-2.0, 0.0),))])
    v = unicycle_avoidability(sc, horizon_s=30.0, headings=4, first_leg_s=())
    assert bool(v.avoidable[0])
    assert float(v.clearance_m[0]) == pytest.approx(40.0 / math.sqrt(5.0) - 2.0, rel=1e-12)
    assert v.witness[0] in ("course 90 deg", "course 270 deg")


def test_a_disc_too_large_and_fast_to_escape_is_unavoidable() -> None:
    """r = 25 m, front 5 m ahead, closing at 5 m/s against U = 1 m/s: relative to the disc the
    vessel closes at ≥ 4 m/s and moves sideways at ≤ 1 m/s, so it is caught within ≈ 1.25 s
    whatever it does; the oracle must find no witness."""
    sc = _set([_enc(((30.0, 0.0, 25.0),), ((-5.0, 0.0),))])
    v = unicycle_avoidability(sc, horizon_s=20.0)
    assert not bool(v.avoidable[0]) and v.witness[0] == ""
    assert float(v.clearance_m[0]) < 0


def _box() -> tuple[tuple[float, float, float], ...]:
    """Walls of overlapping r = 1 m discs (1.5 m apart) at ±10 m, an exit in the north wall
    between east 5.5 and 10 m, and a blocker (5, 3.75) r = 1.5 m on every straight line from
    the origin through that exit (angles 29°–45° from North; it covers 23°–51°)."""
    step = [-10.0 + 1.5 * i for i in range(14)]  # −10 … 9.5
    discs = [(10.0, e, 1.0) for e in step if not 4.0 < e < 10.0]
    discs += [(-10.0, e, 1.0) for e in step] + [(n, 10.0, 1.0) for n in step]
    discs += [(n, -10.0, 1.0) for n in step] + [(10.0, 10.0, 1.0), (-10.0, 10.0, 1.0)]
    return (*discs, (5.0, 3.75, 1.5))


def test_an_exit_that_needs_a_bend_is_found_by_two_legs() -> None:
    sc = _set([_enc(_box())])
    one = unicycle_avoidability(sc, horizon_s=40.0, first_leg_s=())
    assert not bool(one.avoidable[0])  # every straight line of 40 m meets a disc
    two = unicycle_avoidability(sc, horizon_s=40.0)
    assert bool(two.avoidable[0]) and "then" in two.witness[0], two.witness
    # the witness re-simulated by hand on a fine time grid stays out of every disc
    a, rest = two.witness[0].removeprefix("course ").split(" deg for ")
    t1, b = rest.split(" s, then ")
    th1, th2, t1f = math.radians(float(a)), math.radians(float(b.split()[0])), float(t1)
    t = torch.linspace(0.0, 40.0, 40001, dtype=torch.float64)
    leg1 = torch.stack((t.clamp(max=t1f) * math.cos(th1), t.clamp(max=t1f) * math.sin(th1)), -1)
    after = (t - t1f).clamp(min=0.0)
    p = leg1 + torch.stack((after * math.cos(th2), after * math.sin(th2)), -1)
    obs = torch.tensor(_box(), dtype=torch.float64)
    gap = torch.cdist(p, obs[:, :2]) - obs[:, 2]
    assert float(gap.min()) >= -1e-9
