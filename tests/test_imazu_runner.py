"""The Imazu study runner (safeguard_nn/studies/imazu.py) on the unicycle, imazu01 and imazu02.

Expected values are recomputed here from the trajectories and the raw benchmark file (targets
scaled by hand: positions × 0.01, speeds × 2/10 along the first waypoint leg, discs 8.5 m),
not with the study's or the package's geometry helpers. The study runs eagerly at rk4 h = 0.1 s
(a short setup: about 25 s on one thread).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from safeguard_nn.guidance.colreg import CROSSING_GIVE_WAY
from safeguard_nn.studies.imazu import (
    ImazuResult,
    ImazuSettings,
    case_rows,
    imazu_study,
    search_tanh,
)
from safeguard_nn.studies.imazu_render import FILES, save_study

ROOT = Path(__file__).resolve().parents[1]
RAW: dict[str, Any] = json.loads((ROOT / "benchmarks" / "imazu.json").read_text("utf-8"))
CASES = ("imazu01", "imazu02")
RADIUS_M = 8.5
OWN_SPEED_MPS = 2.0
TOL_M = 1e-6


@pytest.fixture(scope="module")
def study(tmp_path_factory: pytest.TempPathFactory) -> tuple[ImazuResult, Path, dict[str, Any]]:
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        s = ImazuSettings(vehicle="unicycle", cases=CASES, a_tol_m=1.0, step_s=0.1, compile=False)
        result = imazu_study(s)
    finally:
        torch.set_num_threads(before)
    out = tmp_path_factory.mktemp("imazu")
    save_study(result, out)
    return result, out, json.loads((out / "report.json").read_text("utf-8"))


def targets_by_hand(name: str) -> tuple[np.ndarray, np.ndarray]:
    """Centres at t = 0 (K, 2) [m] and velocities (K, 2) [m/s] of the case's scaled targets."""
    (case,) = [c for c in RAW["cases"] if c["name"] == name]
    gain = OWN_SPEED_MPS / case["own_ship"]["speed_mps"]
    centres, velocity = [], []
    for ship in case["target_ships"]:
        (n0, e0), (n1, e1) = ship["waypoints"][:2]
        leg = np.array([n1 - n0, e1 - e0]) / math.hypot(n1 - n0, e1 - e0)
        centres.append([0.01 * ship["north"], 0.01 * ship["east"]])
        velocity.append(ship["speed_mps"] * gain * leg)
    return np.array(centres), np.array(velocity)


def distances(result: ImazuResult, key: str, i: int) -> tuple[np.ndarray, np.ndarray]:
    """Own ship ↔ target centre distances (N, K) [m] and the positions (N, 2) of case i."""
    arr = result.arrays[key]
    c0, w = targets_by_hand(CASES[i])
    p, t = arr["p"][i], arr["t"]
    centres = c0[None] + t[:, None, None] * w[None]
    return np.linalg.norm(p[:, None] - centres, axis=-1), p


def test_files_exist_and_agree(study: tuple[ImazuResult, Path, dict[str, Any]]) -> None:
    result, out, report = study
    for name in FILES:
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    assert (out / "imazu.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert [c["name"] for c in report["cases"]] == list(CASES)
    assert [v["key"] for v in report["variants"]] == [
        "paper",
        "colreg",
        "vo",
        "vo_colreg",
        "tanh",
        "sbmpc",
    ]
    assert "learned (moving): skipped" in report["meta"]["notes"][0]
    md = (out / "report.md").read_text("utf-8")
    labels = ("paper law", "COLREG side", "velocity obstacle", "best safe tanh", "SB-MPC")
    for text in (*CASES, *labels, "## Totals"):
        assert text in md
    assert report["meta"]["horizon_s"] == 50.0 and report["meta"]["samples"] == 501
    for c in report["cases"]:
        for key, row in c["rows"].items():
            assert row["min_clearance_m"] == pytest.approx(
                result.payload["cases"][CASES.index(c["name"])]["rows"][key]["min_clearance_m"]
            )
    for key, tot in report["totals"].items():
        assert tot["collisions"] == sum(c["rows"][key]["collision"] for c in report["cases"])
        pairs = [p for c in report["cases"] for p in c["rows"][key]["colreg"]]
        stand = [p["complied"] for p in pairs if p["situation"] == "CROSSING_STAND_ON"]
        rule = [p["complied"] for p in pairs if p["situation"] != "CROSSING_STAND_ON"]
        rule = [x for x in rule if not math.isnan(x)]
        assert tot["colreg_stand_on"]["applicable"] == len(stand)  # counted apart (issue 31)
        got = tot["colreg_rule"]
        assert (got["applicable"], got["complied"]) == (len(rule), int(sum(rule)))
        assert got["rate"] == (pytest.approx(sum(rule) / len(rule)) if rule else None)


def test_collision_agrees_with_recomputed_clearance(
    study: tuple[ImazuResult, Path, dict[str, Any]],
) -> None:
    result, _, report = study
    for key in result.arrays:
        for i, c in enumerate(report["cases"]):
            d, _ = distances(result, key, i)
            clearance = float((d - RADIUS_M).min())
            row = c["rows"][key]
            assert row["min_clearance_m"] == pytest.approx(clearance, abs=1e-9), (key, c["name"])
            assert row["collision"] == (clearance < -TOL_M), (key, c["name"])
            assert row["cpa_m"] == pytest.approx(d.min(axis=0).tolist(), abs=1e-9)


def _port_at_cpa(result: ImazuResult, key: str, i: int) -> bool:
    """Whether the target is on the own ship's port side at the CPA sample (cross product)."""
    d, p = distances(result, key, i)
    n = int(d[:, 0].argmin())
    c0, w = targets_by_hand(CASES[i])
    rel = c0[0] + result.arrays[key]["t"][n] * w[0] - p[n]  # own ship -> target
    course = result.arrays[key]["course"][i, n]
    h = np.array([math.cos(course), math.sin(course)])
    return bool(h[0] * rel[1] - h[1] * rel[0] < 0)  # (S h)ᵀ rel < 0: port


def test_head_on_colreg_side_passes_port_to_port(
    study: tuple[ImazuResult, Path, dict[str, Any]],
) -> None:
    result, _, report = study
    (colreg,) = report["cases"][0]["rows"]["colreg"]["colreg"]
    assert colreg["situation"] == "HEAD_ON" and colreg["rule"] == "Rule 14"
    assert _port_at_cpa(result, "colreg", 0)
    assert colreg["complied"] == 1.0 and report["cases"][0]["rows"]["colreg"]["colreg_complied"]
    (paper,) = report["cases"][0]["rows"]["paper"]["colreg"]
    assert paper["complied"] == float(_port_at_cpa(result, "paper", 0))
    (crossing,) = report["cases"][1]["rows"]["colreg"]["colreg"]
    assert crossing["situation"] == "CROSSING_GIVE_WAY" and crossing["rule"] == "Rule 15"


def test_extra_path_and_time_against_the_straight_reference(
    study: tuple[ImazuResult, Path, dict[str, Any]],
) -> None:
    result, _, report = study
    t_end = report["meta"]["horizon_s"]
    for key, arr in result.arrays.items():
        for i, c in enumerate(report["cases"]):
            row = c["rows"][key]
            assert row["extra_path_m"] >= -TOL_M, (key, c["name"])
            # the reference sails north from (0, 0) at 2 m/s: it reaches the run's final
            # along-path position (its north coordinate) at north / 2
            t_ref = max(arr["p"][i, -1, 0], 0.0) / OWN_SPEED_MPS
            assert row["extra_time_s"] == pytest.approx(t_end - t_ref, abs=1e-6)
            length = float(np.linalg.norm(np.diff(arr["p"][i], axis=0), axis=-1).sum())
            assert row["extra_path_m"] == pytest.approx(length - OWN_SPEED_MPS * t_ref, abs=1e-6)


def test_reference_without_targets_stays_on_its_line(
    study: tuple[ImazuResult, Path, dict[str, Any]],
) -> None:
    result, _, report = study
    ref = result.reference
    assert float(np.abs(ref["eps"][..., 1]).max()) < 1e-9
    assert float(np.abs(ref["p"][..., 1]).max()) < 1e-9  # the lines run north along east = 0
    north = ref["p"][..., 0]
    assert north[:, -1] == pytest.approx(OWN_SPEED_MPS * report["meta"]["horizon_s"], abs=1e-9)
    for c in report["cases"]:
        assert c["reference"]["max_cross_track_m"] < 1e-9


def test_case_rows_on_a_hand_made_crossing() -> None:
    """One own ship sailing north at 2 m/s through a target sailing west: a collision."""
    t = np.linspace(0.0, 10.0, 101)
    p = np.stack((2.0 * t, np.zeros_like(t)), -1)[None]  # (1, N, 2)
    obs = np.array([[[10.0, 10.0, 3.0]]])  # reaches (10, 0) at t = 5 s, with the own ship
    w = np.array([[[0.0, -2.0]]])
    zeros = np.zeros((1, t.size))
    arr = {"t": t, "p": p, "obstacles": obs, "obstacle_velocity": w, "course": zeros}
    arr |= {"theta": p[..., 0], "eps": np.stack((zeros, zeros), -1)}
    ref = {"t": t, "p": p, "theta": p[..., 0], "eps": np.stack((zeros, zeros), -1)}
    (row,) = case_rows(arr, ref, [1], np.array([[CROSSING_GIVE_WAY]]))
    assert row["collision"] and row["min_clearance_m"] == pytest.approx(-3.0)
    assert row["cpa_m"] == [pytest.approx(0.0)] and row["cpa_time_s"] == [pytest.approx(5.0)]
    assert row["extra_path_m"] == pytest.approx(0.0) and row["extra_time_s"] == pytest.approx(0)
    assert row["colreg"][0]["situation"] == "CROSSING_GIVE_WAY"
    assert row["colreg"][0]["complied"] == 0.0  # never had the target on its port side
    arr["p"] = p + np.array([0.0, -20.0])  # 20 m further west: closest at t = 10 s, √200 m
    (row,) = case_rows(arr, ref, [1], np.array([[CROSSING_GIVE_WAY]]))
    assert not row["collision"] and row["min_clearance_m"] == pytest.approx(math.sqrt(200) - 3)


def test_search_tanh_brackets_and_falls_back() -> None:
    safe_from = 3.3
    found = search_tanh(lambda a: (int(a < safe_from), a), 0.5, 64.0, 0.05)
    assert found["collision_free"] and safe_from <= found["a_m"] < safe_from + 0.05
    never = search_tanh(lambda a: (2 if a != 4.0 else 1, -a), 0.5, 64.0, 0.05)
    assert not never["collision_free"] and never["a_m"] == 4.0
    assert sorted(h["a_m"] for h in never["history"]) == [0.5 * 2**k for k in range(8)]
