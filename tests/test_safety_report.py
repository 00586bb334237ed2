"""The safety report (issue 7.4): clearance, entries, the guidance margin, the margin search.

The default-suite tests use small sets (about 20 s in all on 2 cores); the full-size report
(10,000 unicycle and 1,000 Otter encounters, about an hour on 2 cores) is marked ``slow``.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch

from safeguard_nn.assembly.build import build_scenarios, build_setup
from safeguard_nn.errors import ConfigError
from safeguard_nn.geometry.obstacles import ENTRY_TOLERANCE_M, entered
from safeguard_nn.saturation.laws import TanhSaturation
from safeguard_nn.sim.solve import run_setup
from safeguard_nn.studies.safety import (
    count_entries,
    find_margin,
    simulate_clearance,
    with_overrides,
)
from safeguard_nn.studies.safety_otter import margin_section
from safeguard_nn.studies.safety_render import FILES, markdown_report, save_report
from safeguard_nn.studies.safety_report import (
    QUICK,
    ReportSettings,
    main,
    safety_report,
    unicycle_section,
)
from tests.hydra_config import ROOT, compose_config

#: One obstacle (centre 30 m North, radius 5 m) ahead of three starts on northbound lines.
ENCOUNTERS = """\
obstacles: [{center: [30.0, 0.0], radius: 5.0}]
encounters:
  - {start: [0.0, 0.5], speed: 4.0, path: {type: line, origin: [0.0, 0.0], heading_deg: 0.0}}
  - {start: [0.0, -1.5], speed: 3.0, path: {type: line, origin: [0.0, 0.0], heading_deg: 0.0}}
  - {start: [0.0, 3.0], speed: 4.0, path: {type: line, origin: [0.0, 3.0], heading_deg: 0.0}}
"""
CENTER, RADIUS = np.array([30.0, 0.0]), 5.0


def unicycle_file_cfg(tmp_path: Path, step: float, horizon: float = 20.0, a: float = 1.0):  # type: ignore[no-untyped-def]
    f = tmp_path / "enc.yaml"
    f.write_text(ENCOUNTERS)
    return compose_config(
        "evaluate",
        [
            "vehicle=unicycle",
            "safeguard=paper",  # the law on the true discs: coarse steps enter (the margin's case)
            "scenario=file",
            f"scenario.path={f}",
            "saturation=tanh",
            f"saturation.a={a}",
            "checkpoint=null",
            f"sim.horizon_s={horizon}",
            f"sim.step_s={step}",
            f"sim.samples={round(horizon / step) + 1}",
            "sim.compile=false",
        ],
    )


def test_margin_inflates_the_guidance_radius_only(tmp_path: Path) -> None:
    """A 2 m margin moves the trajectory out by ≈ 2 m; clearance still uses the true 5 m radius.

    Independent hand computation: |p − (30, 0)| − 5 from the simulated positions with numpy.
    The guidance's B is r + margin − |p − p_o| (eq. 12 with the inflated radius) at every sample.
    """
    cfg = unicycle_file_cfg(tmp_path, step=0.1)
    sc = build_scenarios(cfg)
    out = {}
    for m in (0.0, 2.0):
        c = with_overrides(cfg, guidance__safety_margin_m=m)
        setup = build_setup(c, scenarios=sc, saturation=TanhSaturation(1.0))
        with torch.no_grad():
            traj = run_setup(setup)
        p = traj.p.numpy()  # (N, S, 2)
        dist = np.hypot(p[..., 0] - CENTER[0], p[..., 1] - CENTER[1])
        np.testing.assert_allclose(traj.B.numpy(), RADIUS + m - dist, atol=1e-9)
        hand = (dist - RADIUS).min(axis=0)
        res = simulate_clearance(c, sc, TanhSaturation(1.0), chunk=2)  # 2 chunks
        np.testing.assert_allclose(res.min_clearance_m, hand, atol=1e-12)
        t = traj.t.numpy()
        np.testing.assert_allclose(res.time_s, t[(dist - RADIUS).argmin(axis=0)], atol=1e-12)
        out[m] = (p, hand)
    (p0, c0), (p2, c2) = out[0.0], out[2.0]
    assert np.abs(p2 - p0).max() > 1.0  # the margin changed the trajectories
    assert (c0 >= -ENTRY_TOLERANCE_M).all() and c0.min() < 0.2  # close passes without margin
    # Theorem 2 for the inflated disc: true clearance ≥ margin (rk4 error aside), and the score
    # is against the true radius (the guidance radius would give ≈ 0 here)
    assert (c2 >= 2.0 - 1e-3).all() and c2.min() < 2.2


def test_with_overrides_is_a_typed_replace(tmp_path: Path) -> None:
    """Dotted keys on the typed config: a new config, the original unchanged, unknown keys fail."""
    cfg = unicycle_file_cfg(tmp_path, step=0.1)
    out = with_overrides(cfg, guidance__safety_margin_m=1.5, sim__compile=True)
    assert type(out) is type(cfg) and out.guidance.safety_margin_m == 1.5 and out.sim.compile
    assert cfg.guidance.safety_margin_m == 0.0 and not cfg.sim.compile
    assert out.vehicle is cfg.vehicle  # untouched groups are shared
    with pytest.raises(ConfigError, match="no field 'margin'"):
        with_overrides(cfg, guidance__margin=1.0)


def test_count_entries_and_tolerance() -> None:
    c = np.array([0.3, 0.0, -0.5 * ENTRY_TOLERANCE_M, -2 * ENTRY_TOLERANCE_M, math.nan])
    assert count_entries(c) == 2  # the deep one and NaN
    # one definition (geometry.obstacles.entered): the tolerance, not the sign, decides, so the
    # clearance just below zero is not an entry although three values are below zero or NaN
    assert entered(c).tolist() == [False, False, False, True, True]
    assert int(np.sum(~(c >= 0.0))) == 3 and not entered(c[2:3]).any()


def test_find_margin_grid_then_bisection() -> None:
    """On a stub: an encounter with threshold τ enters for every margin below τ."""
    thresholds = np.array([0.3, 0.77, 0.05])

    def evaluate(m: float) -> tuple[int, float]:
        return int((m < thresholds).sum()), float((m - thresholds).min())

    res = find_margin(evaluate, (0.0, 0.5, 1.0, 2.0), tol_m=0.01)
    assert res.margin_m is not None and res.lower_m is not None
    assert 0.77 <= res.margin_m < 0.78 and res.margin_m - res.lower_m < 0.01
    assert [h["margin_m"] for h in res.history][:3] == [0.0, 0.5, 1.0]  # grid stops at 1.0
    assert find_margin(evaluate, (0.0, 0.1)).margin_m is None
    assert find_margin(evaluate, (0.8, 1.0)).margin_m == 0.8  # safe at the first grid value


def test_margin_search_on_a_constructed_set(tmp_path: Path) -> None:
    """Coarse rk4 (h = 0.5 s) overshoots into the obstacle; a small margin removes every entry.

    The search result is re-simulated: zero entries at the margin, ≥ 1 entry just below it.
    """
    cfg = unicycle_file_cfg(tmp_path, step=0.5)
    sc = build_scenarios(cfg)
    sat = TanhSaturation(1.0)
    base = simulate_clearance(cfg, sc, sat)
    assert base.entries >= 1
    s = ReportSettings(margin_grid_m=(0.0, 0.25, 0.5), margin_tol_m=0.005, candidate_m=10.0)
    res = margin_section(s, cfg, sc, sat, base)
    margin = res["margin_m"]
    assert res["verified_on_full_set"] and 0 < margin <= 0.25
    assert res["largest_unsafe_m"] < margin <= res["largest_unsafe_m"] + 0.005
    at = simulate_clearance(with_overrides(cfg, guidance__safety_margin_m=margin), sc, sat)
    below = simulate_clearance(
        with_overrides(cfg, guidance__safety_margin_m=res["largest_unsafe_m"]), sc, sat
    )
    assert at.entries == 0 and below.entries >= 1
    assert res["min_clearance_m"] == pytest.approx(float(at.min_clearance_m.min()), abs=1e-12)


def test_unicycle_fresh_network_has_no_entries() -> None:
    """Theorem 2 on 100 random encounters: a fresh network never enters (zero tolerance)."""
    s = ReportSettings(
        unicycle_count=100, fresh_seeds=(5,), unicycle_horizon_s=25.0, seed=3, compile=False
    )
    rows, results = unicycle_section(s, None)
    (row,) = rows
    assert row["encounters"] == 100 and row["entries"] == 0 and row["below_zero"] == 0
    assert row["min_clearance_m"] >= 0.0
    assert row["min_clearance_m"] < 0.5  # the guarantee was exercised: close passes
    assert row["refinement"] is None
    assert int((results[row["network"]].min_clearance_m < 2.0).sum()) >= 10


def test_small_report_files_and_numbers(tmp_path: Path) -> None:
    """The whole report on tiny sets: files, structure and self-consistent numbers."""
    s = ReportSettings(
        unicycle_count=12,
        otter_count=6,
        fresh_seeds=(1,),
        unicycle_horizon_s=8.0,
        otter_horizon_s=12.0,
        margin_grid_m=(0.0, 1.0),
        refine=3,
        compile=False,
    )
    payload, results = safety_report(s)
    files = save_report(payload, tmp_path)
    assert sorted(p.name for p in files.values()) == sorted(FILES)
    data = json.loads((tmp_path / "report.json").read_text())
    assert data["meta"]["complete"] is True
    assert [r["network"] for r in data["unicycle"]][1] == "fresh seed=1 a_max=10 m"
    av = data["avoidability"]
    assert av["encounters"] == 6 and av["avoidable"] + av["unavoidable"] == 6
    assert len(av["unavoidable_encounters"]) == av["unavoidable"]
    rows = data["otter_variants"]
    assert [r["variant"] for r in rows] == [v.label for v in s.variants]
    for row in rows:
        c = results[f"otter: {row['variant']}"].min_clearance_m
        assert sum(row["histogram"]["counts"]) == 6
        assert row["entries_avoidable"] + row["entries_unavoidable"] == count_entries(c)
        assert row["min_clearance_m"] == float(c.min())
    worst = next(r["worst"] for r in rows if "worst" in r)
    c = results[f"otter: {rows[1]['variant']}"].min_clearance_m
    assert [w["min_clearance_m"] for w in worst] == sorted(c)[:5]
    assert {"speed_mps", "surge_force_n", "current_mps", "start_offset_m"} <= set(worst[0])
    assert all(w["current_mps"] <= 0.5 for w in worst)
    assert rows[2]["a_m"] in [g["a_m"] for g in data["tanh_search"]["grid"]]
    assert data["margin"]["variant"] == rows[0]["variant"]
    md = (tmp_path / "report.md").read_text()
    assert md == markdown_report(data) and "## Otter" in md and "## Unicycle" in md
    assert (tmp_path / "clearance_histogram.png").read_bytes()[:4] == b"\x89PNG"


@pytest.mark.slow
def test_full_safety_report(tmp_path: Path) -> None:
    """The documented full report (docs/safety.md): about an hour on 2 cores."""
    assert main([f"out={tmp_path}"]) == 0
    data = json.loads((tmp_path / "report.json").read_text())
    assert data["unicycle"][0]["encounters"] >= 10_000
    assert data["avoidability"]["encounters"] >= 1_000
    for row in data["unicycle"]:
        assert row["entries"] == 0, row
    for row in data["otter_variants"][1:]:  # the Otter safeguard: no avoidable encounter enters
        assert row["entries_avoidable"] == 0, row
    assert QUICK.unicycle_count < ReportSettings().unicycle_count
    assert (ROOT / "docs" / "safety.md").is_file()
