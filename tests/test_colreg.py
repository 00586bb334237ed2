"""COLREG situations and compliance (safeguard_nn.guidance.colreg) on hand-built geometries.

Every encounter is built analytically: a target that meets own ship (straight lines, constant
speeds) at time T starts at c0 = p0 + (v_o − v_t)·T, so bearings and CPA follow from the chosen
courses and speeds. NED convention: vectors (north, east), courses from North towards East.
"""

from __future__ import annotations

import math

import pytest
import torch
from torch import Tensor

from safeguard_nn.guidance import colreg
from safeguard_nn.guidance.colreg import (
    CROSSING_GIVE_WAY,
    CROSSING_STAND_ON,
    HEAD_ON,
    OVERTAKEN,
    OVERTAKING,
    PORT,
    RULES,
    SAFE,
    SITUATIONS,
    STARBOARD,
    STATIC,
    classify,
    compliance,
    required_side,
)
from safeguard_nn.guidance.kappa import safeguard

F64 = torch.float64
NAN = math.nan
deg = math.radians


def heading(course_deg: float) -> tuple[float, float]:
    return math.cos(deg(course_deg)), math.sin(deg(course_deg))


def meeting(
    own_course: float,
    own_speed: float,
    tgt_course: float,
    tgt_speed: float,
    T: float = 50.0,
    radius: float = 20.0,
    miss: tuple[float, float] = (0.0, 0.0),
    own_pos: tuple[float, float] = (0.0, 0.0),
) -> tuple[list[float], list[float]]:
    """Target row (north, east, r) and velocity meeting own ship at time T (plus a miss offset)."""
    on, oe = heading(own_course)
    tn, te = heading(tgt_course)
    vt = [tgt_speed * tn, tgt_speed * te]
    c = [
        own_pos[0] + (own_speed * on - vt[0]) * T + miss[0],
        own_pos[1] + (own_speed * oe - vt[1]) * T + miss[1],
    ]
    return [c[0], c[1], radius], vt


def classify_one(
    own_course: float,
    own_speed: float,
    row: list[float],
    vel: list[float],
    own_pos: tuple[float, float] = (0.0, 0.0),
    **kw: float,
) -> int:
    code = classify(
        torch.tensor([own_pos], dtype=F64),
        torch.tensor([deg(own_course)], dtype=F64),
        torch.tensor([own_speed], dtype=F64),
        torch.tensor([[row]], dtype=F64),
        torch.tensor([[vel]], dtype=F64),
        **kw,
    )
    assert code.shape == (1, 1) and code.dtype == torch.long
    return int(code.item())


def name(code: int) -> str:
    return SITUATIONS[code]


# --- constants --------------------------------------------------------------------------------


def test_situation_names_and_rules_are_indexed_by_code() -> None:
    codes = [SAFE, STATIC, HEAD_ON, CROSSING_GIVE_WAY, CROSSING_STAND_ON, OVERTAKING, OVERTAKEN]
    assert sorted(codes) == list(range(len(SITUATIONS))) == list(range(len(RULES)))
    for code in codes:
        assert getattr(colreg, SITUATIONS[code]) == code
    assert RULES[SAFE] == RULES[STATIC] == "-"
    assert RULES[HEAD_ON] == "Rule 14"
    assert RULES[CROSSING_GIVE_WAY] == "Rule 15"
    assert RULES[CROSSING_STAND_ON] == "Rule 15/17"
    assert RULES[OVERTAKING] == "Rule 13"
    assert RULES[OVERTAKEN] == "Rule 13/17"


# --- the STARBOARD sign, through κ = sζ + side·√(1 − s²)·Sζ --------------------------------------


def kappa(zeta: Tensor, s: float, side: int) -> Tensor:
    s_zeta = torch.stack((-zeta[..., 1], zeta[..., 0]), dim=-1)  # S = [[0, -1], [1, 0]]
    return s * zeta + side * math.sqrt(1.0 - s * s) * s_zeta


@pytest.mark.parametrize("own_course", [0.0, 90.0, -135.0, 200.0])
@pytest.mark.parametrize("s", [-0.6, 0.0, 0.5])
def test_starboard_side_turns_right_for_an_obstacle_dead_ahead(own_course: float, s: float) -> None:
    h = torch.tensor(heading(own_course), dtype=F64)
    p = torch.tensor([10.0, -4.0], dtype=F64)
    centre = p + 100.0 * h  # obstacle dead ahead
    zeta = (p - centre) / torch.linalg.norm(p - centre)
    for side, sign in ((STARBOARD, 1.0), (PORT, -1.0)):
        k = kappa(zeta, s, side)
        turn = math.remainder(math.atan2(k[1], k[0]) - deg(own_course), 2 * math.pi)
        assert sign * turn > 0, (side, turn)  # course increases: a starboard turn
    # North-heading check written out: ζ = (-1, 0), Sζ = West, side −1 gives an eastward κ.
    k = kappa(torch.tensor([-1.0, 0.0], dtype=F64), 0.0, STARBOARD)
    assert torch.allclose(k, torch.tensor([0.0, 1.0], dtype=F64))


@pytest.mark.parametrize("zeta_deg", [0.0, 37.0, 150.0, -100.0])
@pytest.mark.parametrize("s", [-0.9, -0.2, 0.3, 0.95])
def test_starboard_side_keeps_the_obstacle_on_the_port_side(zeta_deg: float, s: float) -> None:
    zeta = torch.tensor(heading(zeta_deg), dtype=F64)
    to_obstacle = -zeta
    for side, port_side in ((STARBOARD, True), (PORT, False)):
        k = kappa(zeta, s, side)
        cross = k[0] * to_obstacle[1] - k[1] * to_obstacle[0]  # (S κ)ᵀ d > 0: starboard
        assert (cross < 0) == port_side
        assert math.isclose(float(k @ zeta), s, abs_tol=1e-12)


def test_package_law_evades_to_starboard_for_a_course_already_starboard_of_the_obstacle() -> None:
    zeta = torch.tensor([[-1.0, 0.0]], dtype=F64)  # obstacle dead ahead of a North heading
    z = torch.tensor([heading(5.0)], dtype=F64)  # nominal course 5° to starboard
    s = torch.tensor([0.3], dtype=F64)
    out = safeguard(z, zeta, s)
    assert torch.allclose(out[0], kappa(zeta[0], 0.3, STARBOARD))


# --- classify ---------------------------------------------------------------------------------


def test_head_on_reciprocal_courses() -> None:
    row, vel = meeting(0.0, 5.0, 180.0, 5.0)
    assert row[:2] == pytest.approx([500.0, 0.0])
    assert name(classify_one(0.0, 5.0, row, vel)) == "HEAD_ON"


@pytest.mark.parametrize(
    ("tgt_course", "expected"),
    [(170.0, HEAD_ON), (194.0, HEAD_ON), (166.0, HEAD_ON), (164.0, CROSSING_STAND_ON),
     (196.0, CROSSING_GIVE_WAY), (150.0, CROSSING_STAND_ON)],
)  # fmt: skip
def test_head_on_tolerance_is_15_degrees(tgt_course: float, expected: int) -> None:
    row, vel = meeting(0.0, 5.0, tgt_course, 5.0)
    assert name(classify_one(0.0, 5.0, row, vel)) == name(expected)


def test_head_on_needs_own_ship_nearly_ahead_of_the_target_too() -> None:
    # target 10° on the starboard bow on a course 10° off reciprocal, opening to the East: own
    # ship sees it nearly ahead, but it sees own ship 20° on its port bow (Rule 14(b) fails)
    bn, be = heading(10.0)
    row, vel = [500.0 * bn, 500.0 * be, 70.0], list(5.0 * x for x in heading(170.0))
    assert name(classify_one(0.0, 5.0, row, vel)) == "CROSSING_GIVE_WAY"
    row, vel = [500.0 * bn, 500.0 * be, 70.0], list(5.0 * x for x in heading(182.0))
    assert name(classify_one(0.0, 5.0, row, vel)) == "HEAD_ON"  # sees own ship 8° off its bow


def test_crossing_from_starboard_gives_way_and_from_port_stands_on() -> None:
    row, vel = meeting(0.0, 5.0, -90.0, 5.0, T=60.0)  # target heading West
    assert row[:2] == pytest.approx([300.0, 300.0])  # bearing 45°, starboard bow
    assert name(classify_one(0.0, 5.0, row, vel)) == "CROSSING_GIVE_WAY"
    row, vel = meeting(0.0, 5.0, 90.0, 5.0, T=60.0)  # target heading East
    assert row[:2] == pytest.approx([300.0, -300.0])  # bearing −45°, port bow
    assert name(classify_one(0.0, 5.0, row, vel)) == "CROSSING_STAND_ON"


def relative_target(
    bearing_deg: float, closing: float = 8.0, own_speed: float = 5.0
) -> tuple[list[float], list[float]]:
    """Target on a collision course, at relative bearing ``bearing_deg`` from a North course."""
    bn, be = heading(bearing_deg)
    vt = [own_speed - closing * bn, -closing * be]  # v_o − v_t points at the target
    return [closing * 50.0 * bn, closing * 50.0 * be, 20.0], vt


@pytest.mark.parametrize(
    ("bearing", "expected"),
    [(100.0, CROSSING_GIVE_WAY), (110.0, CROSSING_GIVE_WAY), (115.0, OVERTAKEN),
     (-100.0, CROSSING_STAND_ON), (-115.0, OVERTAKEN), (180.0, OVERTAKEN)],
)  # fmt: skip
def test_beam_sector_boundary_is_22_5_degrees_abaft_the_beam(bearing: float, expected: int) -> None:
    row, vel = relative_target(bearing)
    assert name(classify_one(0.0, 5.0, row, vel)) == name(expected)


def test_own_ship_overtakes_a_slower_ship_ahead() -> None:
    row, vel = meeting(0.0, 6.0, 0.0, 2.0)
    assert row[:2] == pytest.approx([200.0, 0.0])
    assert name(classify_one(0.0, 6.0, row, vel)) == "OVERTAKING"
    row, vel = meeting(0.0, 6.0, 20.0, 2.0)  # target on a diverging course, still overtaken
    assert name(classify_one(0.0, 6.0, row, vel)) == "OVERTAKING"


def test_faster_ship_overtakes_from_astern_and_from_the_port_quarter() -> None:
    row, vel = meeting(0.0, 2.0, 0.0, 6.0)
    assert row[:2] == pytest.approx([-200.0, 0.0])
    assert name(classify_one(0.0, 2.0, row, vel)) == "OVERTAKEN"
    row, vel = meeting(0.0, 2.0, 30.0, 8.0)  # seen at bearing ≈ −141°
    assert name(classify_one(0.0, 2.0, row, vel)) == "OVERTAKEN"


def test_static_obstacle_is_static_even_on_a_collision_course() -> None:
    for speed in (0.0, 0.01, 0.049):
        row, vel = meeting(0.0, 5.0, 180.0, speed)
        assert name(classify_one(0.0, 5.0, row, vel)) == "STATIC"
    row, vel = meeting(0.0, 5.0, 180.0, 0.06)
    assert name(classify_one(0.0, 5.0, row, vel)) == "HEAD_ON"
    assert name(classify_one(0.0, 5.0, row, vel, static_speed=0.1)) == "STATIC"


def test_diverging_and_wide_passing_pairs_are_safe() -> None:
    # target astern, heading South: diverging, time to CPA < 0
    assert name(classify_one(0.0, 5.0, [-100.0, 0.0, 20.0], [-5.0, 0.0])) == "SAFE"
    # same course, same speed: no relative motion
    assert name(classify_one(0.0, 5.0, [100.0, 0.0, 20.0], [5.0, 0.0])) == "SAFE"
    # reciprocal courses 50 m apart, radius 20: CPA 50 > 2 · 20, but ≤ 3 · 20
    row, vel = meeting(0.0, 5.0, 180.0, 5.0, miss=(0.0, 50.0))
    assert name(classify_one(0.0, 5.0, row, vel)) == "SAFE"
    assert name(classify_one(0.0, 5.0, row, vel, risk_factor=3.0)) == "HEAD_ON"


CASES = [  # (own course, own speed, target course, target speed, own code, target's code)
    (0.0, 5.0, 180.0, 5.0, HEAD_ON, HEAD_ON),
    (0.0, 5.0, 172.0, 4.0, HEAD_ON, HEAD_ON),
    (0.0, 5.0, -90.0, 5.0, CROSSING_GIVE_WAY, CROSSING_STAND_ON),
    (0.0, 5.0, 90.0, 5.0, CROSSING_STAND_ON, CROSSING_GIVE_WAY),
    (0.0, 5.0, -120.0, 7.0, CROSSING_GIVE_WAY, CROSSING_STAND_ON),
    (0.0, 6.0, 0.0, 2.0, OVERTAKING, OVERTAKEN),
    (0.0, 6.0, 25.0, 2.0, OVERTAKING, OVERTAKEN),
    (0.0, 2.0, -30.0, 8.0, OVERTAKEN, OVERTAKING),
]


@pytest.mark.parametrize("case", CASES)
def test_roles_swap_when_seen_from_the_target(case: tuple[float, ...]) -> None:
    oc, os_, tc, ts, own_code, tgt_code = case
    row, vel = meeting(oc, os_, tc, ts)
    assert name(classify_one(oc, os_, row, vel)) == name(int(own_code))
    # the target's view: own ship is the target, at the origin with own velocity
    on, oe = heading(oc)
    code = classify_one(tc, ts, [0.0, 0.0, 20.0], [os_ * on, os_ * oe], own_pos=(row[0], row[1]))
    assert name(code) == name(int(tgt_code))


@pytest.mark.parametrize("rot", [37.0, -123.0, 181.0])
def test_classification_is_invariant_under_rotation_and_translation(rot: float) -> None:
    shift = (1234.0, -567.0)
    for oc, os_, tc, ts, own_code, _ in CASES:
        row, vel = meeting(oc + rot, os_, tc + rot, ts, own_pos=shift)
        assert name(classify_one(oc + rot, os_, row, vel, own_pos=shift)) == name(int(own_code))


def test_batch_shapes_mix_situations() -> None:
    specs = [  # per scenario: own (course, speed, position), two targets (course, speed, T, miss)
        ((0.0, 5.0, (0.0, 0.0)), [(180.0, 5.0, 50.0, (0, 0)), (180.0, 0.0, 50.0, (0, 0))]),
        ((90.0, 5.0, (100.0, 50.0)), [(0.0, 5.0, 60.0, (0, 0)), (180.0, 5.0, 60.0, (0, 0))]),
        ((-45.0, 6.0, (-30.0, 80.0)), [(-45.0, 2.0, 50.0, (0, 0)), (135.0, 5.0, -20.0, (0, 0))]),
    ]
    pos, crs, spd, obs, vel = [], [], [], [], []
    for (oc, os_, op), targets in specs:
        pos.append(op)
        crs.append(deg(oc))
        spd.append(os_)
        rows = [meeting(oc, os_, tc, ts, T=T, miss=m, own_pos=op) for tc, ts, T, m in targets]
        obs.append([r for r, _ in rows])
        vel.append([v for _, v in rows])

    def run(dtype: torch.dtype) -> Tensor:
        args = [torch.tensor(x, dtype=dtype) for x in (pos, crs, spd, obs, vel)]
        return classify(args[0], args[1], args[2], args[3], args[4])

    code = run(F64)
    expected = [
        [HEAD_ON, STATIC],
        [CROSSING_GIVE_WAY, CROSSING_STAND_ON],  # heading East: North-bound target from starboard
        [OVERTAKING, SAFE],  # T < 0: the pair met 20 s ago and now diverges
    ]
    assert code.shape == (3, 2) and code.dtype == torch.long
    assert code.tolist() == expected
    side = required_side(code, dtype=F64)
    assert side.shape == (3, 2) and side.dtype == F64
    assert side.tolist() == [[-1.0, 0.0], [-1.0, -1.0], [0.0, 0.0]]
    assert run(torch.float32).tolist() == expected


def test_required_side_per_code() -> None:
    codes = torch.arange(len(SITUATIONS)).reshape(1, -1)
    side = required_side(codes)
    assert side.dtype == torch.get_default_dtype()
    expected = {SAFE: 0, STATIC: 0, HEAD_ON: -1, CROSSING_GIVE_WAY: -1, CROSSING_STAND_ON: -1,
                OVERTAKING: 0, OVERTAKEN: 0}  # fmt: skip
    assert side[0].tolist() == [float(expected[c]) for c in range(len(SITUATIONS))]
    assert STARBOARD == -1


# --- compliance -------------------------------------------------------------------------------


def trajectory(
    speed: float, legs: list[tuple[float, float]], t_end: float = 120.0, dt: float = 0.5
) -> tuple[Tensor, Tensor, Tensor]:
    """Piecewise-straight run from the origin: legs (start time [s], course [deg]), exact steps."""
    t = torch.arange(0.0, t_end + dt / 2, dt, dtype=F64)
    course = torch.empty_like(t)
    for start, c in legs:
        course[t >= start - 1e-9] = deg(c)
    step = dt * speed * torch.stack((torch.cos(course), torch.sin(course)), dim=-1)
    p = torch.cat((torch.zeros(1, 2, dtype=F64), step[:-1].cumsum(0)))
    return t, p.unsqueeze(1), course.unsqueeze(1)


def judge(
    traj: tuple[Tensor, Tensor, Tensor],
    own: tuple[float, float],
    target: tuple[list[float], list[float]],
    expected_code: int,
) -> float:
    obs = torch.tensor([[target[0]]], dtype=F64)
    vel = torch.tensor([[target[1]]], dtype=F64)
    code = classify(
        torch.zeros(1, 2, dtype=F64),
        torch.tensor([deg(own[0])], dtype=F64),
        torch.tensor([own[1]], dtype=F64),
        obs,
        vel,
    )
    assert name(int(code.item())) == name(expected_code)
    out = compliance(*traj, obs, vel, code)
    assert out.shape == (1, 1) and out.dtype == F64
    return float(out.item())


def test_head_on_starboard_turn_passes_port_to_port_and_port_turn_does_not() -> None:
    target = meeting(0.0, 5.0, 180.0, 5.0, T=40.0)
    assert judge(trajectory(5.0, [(0.0, 30.0)]), (0.0, 5.0), target, HEAD_ON) == 1.0
    assert judge(trajectory(5.0, [(0.0, 0.0), (10.0, 40.0), (30.0, 0.0)]), (0.0, 5.0), target,
                 HEAD_ON) == 1.0  # fmt: skip
    assert judge(trajectory(5.0, [(0.0, -30.0)]), (0.0, 5.0), target, HEAD_ON) == 0.0


def test_give_way_passing_astern_complies_crossing_ahead_does_not() -> None:
    target = meeting(0.0, 5.0, -90.0, 5.0, T=60.0)  # from (300, 300), heading West
    own = (0.0, 5.0)
    astern = trajectory(5.0, [(0.0, 90.0), (40.0, 0.0)])  # run East, then North behind it
    assert judge(astern, own, target, CROSSING_GIVE_WAY) == 1.0
    away = trajectory(5.0, [(0.0, 135.0)])  # turn away to starboard, never crosses its track
    assert judge(away, own, target, CROSSING_GIVE_WAY) == 1.0
    ahead = trajectory(10.0, [(0.0, 0.0)])  # speed up and cross its bow
    assert judge(ahead, own, target, CROSSING_GIVE_WAY) == 0.0
    port = trajectory(5.0, [(0.0, -45.0)])  # turn to port
    assert judge(port, own, target, CROSSING_GIVE_WAY) == 0.0


def test_stand_on_must_not_turn_to_port_before_the_cpa() -> None:
    target = meeting(0.0, 5.0, 90.0, 5.0, T=60.0)  # from (300, -300), heading East
    own = (0.0, 5.0)
    cases = [
        ([(0.0, 0.0)], 1.0),  # keeps course (and collides: Rule 17(b) is not judged here)
        ([(0.0, 0.0), (10.0, -5.0)], 1.0),  # 5° to port: within PORT_ALTERATION_RAD
        ([(0.0, 0.0), (10.0, 30.0)], 1.0),  # to starboard
        ([(0.0, 0.0), (10.0, -30.0)], 0.0),  # to port before the CPA
        ([(0.0, 0.0), (70.0, -30.0)], 1.0),  # to port only after the CPA (t = 60 s)
        ([(0.0, 0.0), (0.5, 345.0)], 0.0),  # 15° to port, written as 345°
        ([(0.0, 0.0), (0.5, 20.0)], 1.0),  # 20° to starboard: no port alteration
    ]
    for legs, expected in cases:
        traj = trajectory(5.0, legs)
        assert judge(traj, own, target, CROSSING_STAND_ON) == expected, legs


def test_overtaking_and_overtaken_must_keep_clear() -> None:
    target = meeting(0.0, 6.0, 0.0, 2.0, radius=10.0)  # slower ship 200 m ahead
    own = (0.0, 6.0)
    assert judge(trajectory(6.0, [(0.0, 0.0)]), own, target, OVERTAKING) == 0.0
    offset = trajectory(6.0, [(0.0, 30.0), (10.0, 0.0)])  # 30 m to starboard, then pass
    assert judge(offset, own, target, OVERTAKING) == 1.0
    offset_port = trajectory(6.0, [(0.0, -30.0), (10.0, 0.0)])  # either side is allowed
    assert judge(offset_port, own, target, OVERTAKING) == 1.0
    target = meeting(0.0, 2.0, 0.0, 6.0, radius=10.0)  # faster ship 200 m astern
    own = (0.0, 2.0)
    assert judge(trajectory(2.0, [(0.0, 0.0)]), own, target, OVERTAKEN) == 0.0
    assert judge(trajectory(2.0, [(0.0, 30.0), (20.0, 0.0)]), own, target, OVERTAKEN) == 1.0


def test_no_rule_gives_nan_and_batches_keep_their_pairs() -> None:
    t, p0, c0 = trajectory(5.0, [(0.0, 30.0)])  # starboard turn, head-on complied
    _, p1, c1 = trajectory(6.0, [(0.0, 0.0)])  # straight, overtaking violated
    p = torch.cat((p0, p1), dim=1)
    course = torch.cat((c0, c1), dim=1)
    rows = [
        [meeting(0.0, 5.0, 180.0, 5.0, T=40.0), meeting(0.0, 5.0, 180.0, 0.0)],
        [meeting(0.0, 6.0, 0.0, 2.0, radius=10.0), ([-100.0, 0.0, 20.0], [-5.0, 0.0])],
    ]
    obs = torch.tensor([[r for r, _ in s] for s in rows], dtype=F64)
    vel = torch.tensor([[v for _, v in s] for s in rows], dtype=F64)
    code = classify(
        torch.zeros(2, 2, dtype=F64),
        torch.zeros(2, dtype=F64),
        torch.tensor([5.0, 6.0], dtype=F64),
        obs,
        vel,
    )
    assert code.tolist() == [[HEAD_ON, STATIC], [OVERTAKING, SAFE]]
    out = compliance(t, p, course, obs, vel, code)
    assert out.shape == (2, 2)
    assert out[0, 0] == 1.0 and out[1, 0] == 0.0
    assert torch.isnan(out[:, 1]).all()
    with pytest.raises(ValueError, match="sample count"):
        compliance(t[:-1], p, course, obs, vel, code)
