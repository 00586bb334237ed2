"""The Imazu benchmark as scaled encounters (safeguard_nn/scenarios/imazu.py).

Expected values are computed here from the raw JSON (or by hand), not with the module's helpers.
"""

from __future__ import annotations

import copy
import json
import logging
import math
from pathlib import Path
from typing import Any

import pytest
import torch

from safeguard_nn.errors import ConfigError
from safeguard_nn.scenarios.encounter_set import encounter_scenario_set
from safeguard_nn.scenarios.imazu import (
    ImazuScale,
    imazu_encounters,
    imazu_horizon_s,
    load_imazu,
    packaged_imazu,
    parse_imazu,
    scaled_t_end_s,
)

ROOT = Path(__file__).resolve().parents[1]
REPO_FILE = ROOT / "benchmarks" / "imazu.json"
#: The shared copy, beside the checkout (../shared); the comparison skips, with this reason, where
#: it is absent.
SHARED_FILE = ROOT.parent / "shared" / "benchmarks" / "imazu.json"
RAW: dict[str, Any] = json.loads(REPO_FILE.read_text(encoding="utf-8"))


def bearing_deg(dn: float, de: float) -> float:
    return math.degrees(math.atan2(de, dn)) % 360.0


def angle_close(a: float, b: float, tol: float = 1e-9) -> bool:
    return abs(math.remainder(a - b, 360.0)) < tol


@pytest.mark.skipif(not SHARED_FILE.is_file(), reason=f"no shared Imazu file at {SHARED_FILE}")
def test_packaged_cases_are_the_shared_file() -> None:
    assert packaged_imazu().read_bytes() == SHARED_FILE.read_bytes()


def test_packaged_cases_are_the_checkout_file_and_parse() -> None:
    assert packaged_imazu().read_bytes() == REPO_FILE.read_bytes()
    assert "Imazu" in RAW["source"]
    assert [c.name for c in load_imazu()] == [c.name for c in load_imazu(REPO_FILE)]
    cases = load_imazu(REPO_FILE)
    assert [c.name for c in cases] == [f"imazu{i:02d}" for i in range(1, 23)]
    assert [len(c.target_ships) for c in cases] == [1] * 4 + [2] * 7 + [3] * 11
    assert {c.type for c in cases} == {"HO", "CR_GW", "CR_SO", "OT_ing", "MS"}
    assert len(imazu_encounters(cases)) == 22


def test_imazu01_scaling_by_hand() -> None:
    (case,) = [c for c in load_imazu(REPO_FILE) if c.name == "imazu01"]
    scale = ImazuScale()  # 2 m/s, 1 : 100, 850 m
    assert scale.speed_scale(10.0) == pytest.approx(0.2)
    assert scale.time_scale(10.0) == pytest.approx(0.05)
    assert scaled_t_end_s(case, scale) == pytest.approx(35.0)  # 700 s × 0.01 / 0.2
    (enc,) = imazu_encounters([case], scale)
    assert enc.start == (0.0, 0.0)
    assert enc.heading == 0.0 and enc.speed == 2.0
    assert enc.label == "imazu01 (HO)"
    ((n, e, r),) = enc.obstacles
    assert (n, e, r) == pytest.approx((130.6, 0.0, 8.5))  # 13,060 m ahead, 850 m radius
    ((vn, ve),) = enc.obstacle_velocity
    assert (vn, ve) == pytest.approx((-2.0, 0.0), abs=1e-12)  # 10 m/s due South → 2 m/s
    # the path: the own ship's first leg (due North through the origin)
    p, dp = enc.path.evaluate(torch.tensor([[50.0]], dtype=torch.float64))
    assert p[0, 0].tolist() == pytest.approx([50.0, 0.0])
    assert dp[0, 0].tolist() == pytest.approx([1.0, 0.0])
    # head-on at 4 m/s closing: the discs touch the own ship at (130.6 − 8.5) / 4 s
    t_touch = (130.6 - 8.5) / 4.0
    own = 2.0 * t_touch
    assert n + vn * t_touch - own == pytest.approx(8.5)


def test_other_scales() -> None:
    case = load_imazu(REPO_FILE)[2]  # imazu03: target 2060 m ahead at 5 m/s
    scale = ImazuScale(own_speed_mps=3.0, length_scale=0.02, target_radius_m=500.0)
    (enc,) = imazu_encounters([case], scale)
    assert enc.obstacles[0] == pytest.approx((41.2, 0.0, 10.0))
    assert enc.obstacle_velocity[0] == pytest.approx((1.5, 0.0), abs=1e-12)
    assert enc.speed == 3.0
    assert scaled_t_end_s(case, scale) == pytest.approx(1000.0 * 0.02 / 0.3)


@pytest.mark.parametrize("index", range(22))
def test_speed_ratios_bearings_and_angles_are_kept(index: int) -> None:
    raw = RAW["cases"][index]
    own = raw["own_ship"]
    scale = ImazuScale(own_speed_mps=1.7, length_scale=0.013)
    (enc,) = imazu_encounters(load_imazu(REPO_FILE)[index : index + 1], scale, None, "course")
    assert enc.heading is not None
    heading_deg = math.degrees(enc.heading)
    assert heading_deg == pytest.approx(own["course_deg"])
    assert enc.speed == pytest.approx(1.7)
    assert len(enc.obstacles) == len(raw["target_ships"])
    for t, (n, e, r), (vn, ve) in zip(
        raw["target_ships"], enc.obstacles, enc.obstacle_velocity, strict=True
    ):
        assert r == pytest.approx(850.0 * 0.013)
        full = math.hypot(t["north"] - own["north"], t["east"] - own["east"])
        model = math.hypot(n - enc.start[0], e - enc.start[1])
        assert model / full == pytest.approx(0.013)
        # relative bearing of the target from the own ship (bearing − own course)
        rel_full = (
            bearing_deg(t["north"] - own["north"], t["east"] - own["east"]) - own["course_deg"]
        )
        rel_model = bearing_deg(n - enc.start[0], e - enc.start[1]) - heading_deg
        assert angle_close(rel_full, rel_model)
        # speed ratio and encounter angle (target course − own course)
        assert math.hypot(vn, ve) / 1.7 == pytest.approx(t["speed_mps"] / own["speed_mps"])
        assert angle_close(
            bearing_deg(vn, ve) - heading_deg,
            t["course_deg"] - own["course_deg"],
        )


def test_horizons() -> None:
    cases = load_imazu(REPO_FILE)
    scale = ImazuScale()
    assert [scaled_t_end_s(c, scale) for c in cases] == pytest.approx([35.0] + [50.0] * 21)
    assert imazu_horizon_s(cases, scale) == pytest.approx(50.0)
    assert imazu_horizon_s(cases, scale, ["imazu01"]) == pytest.approx(35.0)


def test_scenario_set_pads_velocities() -> None:
    encs = imazu_encounters(load_imazu(REPO_FILE))
    sc = encounter_scenario_set(
        encs, "imazu", lambda f: f / 100, lambda v: v * 100, vehicle="unicycle"
    )
    assert tuple(sc.obstacle_velocity.shape) == (22, 3, 2)
    assert tuple(sc.obstacles.shape) == (22, 3, 3)
    assert sc.speed.tolist() == pytest.approx([2.0] * 22)
    assert sc.theta0.tolist() == pytest.approx([0.0] * 22)
    # imazu01 has one target: rows 1, 2 repeat row 0
    assert torch.equal(sc.obstacle_velocity[0, 1], sc.obstacle_velocity[0, 0])
    assert torch.equal(sc.obstacle_velocity[0, 2], sc.obstacle_velocity[0, 0])
    assert sc.obstacle_velocity[0, 0].tolist() == pytest.approx([-2.0, 0.0], abs=1e-12)
    # imazu12 has three distinct targets
    v12 = sc.obstacle_velocity[11]
    assert not torch.equal(v12[0], v12[1]) and not torch.equal(v12[1], v12[2])
    assert sc.labels[11] == "imazu12 (MS)"


def test_names_select_in_order() -> None:
    cases = load_imazu(REPO_FILE)
    encs = imazu_encounters(cases, names=["imazu12", "imazu01"])
    assert [e.label for e in encs] == ["imazu12 (MS)", "imazu01 (HO)"]
    with pytest.raises(ConfigError, match=r"unknown Imazu cases \['imazu99'\]"):
        imazu_encounters(cases, names=["imazu01", "imazu99"])
    with pytest.raises(ConfigError, match=r"scenario\.cases"):
        imazu_encounters(cases, names=[])


HELD_OUT: dict[str, Any] = {
    "cases": [
        {
            "name": "held_out",
            "type": "MS",
            "t_end_s": 600.0,
            "own_ship": {"speed_mps": 8.0, "course_deg": 90.0},  # at the origin, heading East
            "target_ships": [
                {"north": 0.0, "east": 4000.0, "speed_mps": 8.0, "course_deg": 270.0},
                {  # no course_deg: its waypoint leg gives 0° (North)
                    "north": -3000.0,
                    "east": 2000.0,
                    "speed_mps": 4.0,
                    "waypoints": [[-3000.0, 2000.0], [3000.0, 2000.0]],
                },
                {
                    "north": 2000.0,
                    "east": 2000.0,
                    "speed_mps": 6.0,
                    "course_deg": 180.0,
                    "waypoints": [[2000.0, 2000.0], [-2000.0, 2000.0]],
                },
            ],
        }
    ]
}


def test_held_out_file_parses(tmp_path: Path) -> None:
    path = tmp_path / "held_out.json"
    path.write_text(json.dumps(HELD_OUT), encoding="utf-8")
    (case,) = load_imazu(path)
    assert (case.name, case.type, len(case.target_ships)) == ("held_out", "MS", 3)
    assert case.target_ships[0].waypoints == ()
    assert case.target_ships[1].course_deg == pytest.approx(0.0)
    scale = ImazuScale()  # speed scale 2 / 8 = 0.25, time scale 0.04
    assert scaled_t_end_s(case, scale) == pytest.approx(24.0)
    (enc,) = imazu_encounters([case], scale)
    assert enc.heading == pytest.approx(math.pi / 2)
    assert [o[:2] for o in enc.obstacles] == [
        pytest.approx((0.0, 40.0)),
        pytest.approx((-30.0, 20.0)),
        pytest.approx((20.0, 20.0)),
    ]
    expected = [(0.0, -2.0), (1.0, 0.0), (-1.5, 0.0)]
    for got, want in zip(enc.obstacle_velocity, expected, strict=True):
        assert got == pytest.approx(want, abs=1e-12)
    # no own waypoints: a line from the start along the course (East)
    p, _ = enc.path.evaluate(torch.tensor([[10.0]], dtype=torch.float64))
    assert p[0, 0].tolist() == pytest.approx([0.0, 10.0], abs=1e-12)


def test_held_out_yaml_with_defaults(tmp_path: Path) -> None:
    path = tmp_path / "one.yaml"
    path.write_text(
        "cases:\n"
        "  - t_end_s: 100\n"
        "    own_ship: {speed_mps: 5, waypoints: [[0, 0], [1000, 0], [1000, 1000]]}\n"
        "    target_ships: [{north: 500, east: 500, speed_mps: 0, course_deg: 0}]\n",
        encoding="utf-8",
    )
    (case,) = load_imazu(path)
    assert (case.name, case.type) == ("case01", "")
    assert case.own_ship.course_deg == pytest.approx(0.0)  # the first leg's direction
    (enc,) = imazu_encounters([case], ImazuScale(1.0, 0.1, 100.0))
    assert enc.label == "case01"
    assert enc.obstacle_velocity == ((0.0, 0.0),)
    # three waypoints: a biarc path through the scaled waypoints (100 m, then 100 m East)
    theta = enc.path.project(torch.tensor([[100.0, 100.0]], dtype=torch.float64))
    p, _ = enc.path.evaluate(theta[None])
    assert p[0, 0].tolist() == pytest.approx([100.0, 100.0], abs=1e-9)
    assert enc.path.start.shape[1] > 1


def mutate(path: str, value: Any) -> dict[str, Any]:
    """HELD_OUT with the field at ``path`` (dotted, ints index lists) set (None: deleted)."""
    data = copy.deepcopy(HELD_OUT)
    node: Any = data
    keys = [int(k) if k.isdigit() else k for k in path.split(".")]
    for k in keys[:-1]:
        node = node[k]
    if value is None:
        del node[keys[-1]]
    else:
        node[keys[-1]] = value
    return data


@pytest.mark.parametrize(
    ("path", "value", "match"),
    [
        ("cases.0.t_end_s", None, r"cases\[0\] \(held_out\)\.t_end_s is required"),
        ("cases.0.t_end_s", -5.0, r"\.t_end_s must be > 0"),
        ("cases.0.own_ship", None, r"\.own_ship is required"),
        ("cases.0.own_ship.speed_mps", 0.0, r"\.own_ship\.speed_mps must be > 0"),
        ("cases.0.own_ship.speed_mps", "fast", r"\.own_ship\.speed_mps must be a finite number"),
        ("cases.0.own_ship.course_deg", None, r"\.own_ship\.course_deg is required"),
        ("cases.0.own_ship.speed", 3.0, r"\.own_ship\.speed is not a known field.*speed_mps"),
        ("cases.0.target_ships", [], r"\.target_ships must be a non-empty list"),
        ("cases.0.target_ships.0.north", None, r"\.target_ships\[0\]\.north is required"),
        ("cases.0.target_ships.1.speed_mps", -1.0, r"target_ships\[1\]\.speed_mps must be >= 0"),
        ("cases.0.target_ships.2.course_deg", float("nan"), r"\[2\]\.course_deg must be a finite"),
        ("cases.0.target_ships.1.waypoints", [[1.0]], r"\[1\]\.waypoints\[0\] must be \[north"),
        ("cases.0.target_ships.1.waypoints", [[0, 0], [0, 0]], r"waypoints\[1\] coincides"),
        ("cases.0.target_ships.0.course_deg", None, r"target_ships\[0\]\.course_deg is required"),
        ("cases.0.type", 3, r"\.type must be a string"),
        ("cases", [], r"non-empty list `cases`"),
    ],
)
def test_bad_files_name_the_field(path: str, value: Any, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        parse_imazu(mutate(path, value), "bad.json")


def test_load_errors(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="not found"):
        load_imazu(tmp_path / "missing.json")
    bad = tmp_path / "bad.json"
    bad.write_text('{"cases": [', encoding="utf-8")
    with pytest.raises(ConfigError, match=r"bad\.json:1: invalid JSON"):
        load_imazu(bad)
    twice = {"cases": [HELD_OUT["cases"][0], HELD_OUT["cases"][0]]}
    with pytest.raises(ConfigError, match=r"cases\[1\] \(held_out\)\.name: 'held_out' appears"):
        parse_imazu(twice)


def test_target_disc_over_the_start_is_an_error() -> None:
    data = copy.deepcopy(HELD_OUT)
    target = data["cases"][0]["target_ships"][2]  # 500 m North of the own ship → 5 m
    target.update(north=500.0, east=0.0, waypoints=[[500.0, 0.0], [-2000.0, 0.0]])
    (case,) = parse_imazu(data)
    with pytest.raises(ConfigError, match=r"Imazu case held_out: target_ships\[2\] starts 5 m"):
        imazu_encounters([case])
    assert len(imazu_encounters([case], ImazuScale(target_radius_m=400.0))) == 1


@pytest.mark.parametrize("field", ["own_speed_mps", "length_scale", "target_radius_m"])
@pytest.mark.parametrize("bad", [0.0, -1.0, math.inf, True])
def test_scale_validation(field: str, bad: Any) -> None:
    with pytest.raises(ConfigError, match=rf"scenario\.{field}"):
        ImazuScale(**{field: bad})


def test_turning_and_mismatched_targets_warn_once(caplog: pytest.LogCaptureFixture) -> None:
    data = mutate("cases.0.target_ships.2.waypoints", [[2000, 2000], [0, 2000], [0, 0]])
    data["cases"][0]["target_ships"][0]["course_deg"] = 260.0
    data["cases"][0]["target_ships"][0]["waypoints"] = [[0.0, 4000.0], [0.0, 0.0]]  # leg 270°
    (case,) = parse_imazu(data)
    with caplog.at_level(logging.WARNING, logger="safeguard_nn.scenarios.imazu"):
        (enc,) = imazu_encounters([case], target_course="course")
    records = [r for r in caplog.records if "held_out" in r.getMessage()]
    assert len(records) == 1
    msg = records[0].getMessage()
    assert "target_ships[2]'s waypoints turn" in msg
    assert "target_ships[0] course 260° vs first leg 270.0°" in msg
    a = math.radians(260.0)  # "course": constant velocity along course_deg
    assert enc.obstacle_velocity[0] == pytest.approx((2 * math.cos(a), 2 * math.sin(a)))
    assert enc.obstacle_velocity[2] == pytest.approx((-1.5, 0.0), abs=1e-12)  # first leg: South
    (leg,) = imazu_encounters([case])  # the default: the first waypoint leg
    assert leg.obstacle_velocity[0] == pytest.approx((0.0, -2.0), abs=1e-12)
    with pytest.raises(ConfigError, match="target_course"):
        imazu_encounters([case], target_course="sideways")  # type: ignore[arg-type]


def test_benchmark_course_versus_leg() -> None:
    """The shipped file: no target turns; its courses and first legs differ by up to 22.7°."""
    cases = load_imazu(REPO_FILE)
    diffs = [
        abs(math.remainder(t.course_deg - bearing_deg(w[1][0] - w[0][0], w[1][1] - w[0][1]), 360))
        for c in cases
        for t in c.target_ships
        for w in [t.waypoints]
    ]
    assert not any(t.turns() for c in cases for t in c.target_ships)
    assert len(diffs) == 51
    assert sum(d > 1.0 for d in diffs) == 32
    assert max(diffs) == pytest.approx(22.7, abs=0.05)


@pytest.mark.parametrize("index", range(22))
def test_targets_sail_their_first_waypoint_leg_by_default(index: int) -> None:
    """The source's ships sail their waypoints: the default velocity is along the first leg,
    at the scaled speed (computed here from the raw JSON)."""
    raw = json.loads(REPO_FILE.read_text(encoding="utf-8"))["cases"][index]
    (enc,) = imazu_encounters(load_imazu(REPO_FILE)[index : index + 1])
    gain = 2.0 / raw["own_ship"]["speed_mps"]
    for t, (vn, ve) in zip(raw["target_ships"], enc.obstacle_velocity, strict=True):
        (n0, e0), (n1, e1) = t["waypoints"][0], t["waypoints"][1]
        leg = math.hypot(n1 - n0, e1 - e0)
        u = t["speed_mps"] * gain
        assert (vn, ve) == pytest.approx((u * (n1 - n0) / leg, u * (e1 - e0) / leg), abs=1e-12)
