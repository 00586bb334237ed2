"""The paper's comparison (Figs. 5–6) on a tiny setting, and the figure functions."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import pytest
import torch
from matplotlib.figure import Figure

from safeguard_nn.assembly.build import build_scenarios, build_setup
from safeguard_nn.geometry.obstacles import min_clearance
from safeguard_nn.saturation.laws import TanhSaturation
from safeguard_nn.sim.solve import run_setup
from safeguard_nn.studies.paper_comparison import (
    ComparisonResult,
    a_values,
    comparison_config,
    comparison_table,
    find_a_min,
    paper_comparison,
    save_comparison,
)

#: The paper's law (safeguard=paper): the comparison of Figs. 5-6; the Otter safeguard's tanh
#: family (with its speed floor) is exercised by tests/test_safety_report.py.
TINY = ["safeguard=paper", "sim.horizon_s=8.0", "sim.samples=81"]
SUBSET = [3, 5]  # starts E = -2 m and +2 m


def test_find_a_min_synthetic() -> None:
    a_min, hist = find_a_min(lambda a: a - math.sqrt(2.0), 0.25, 1.0)
    assert 0.0 <= a_min - math.sqrt(2.0) <= 0.01
    assert all(h["min_clearance_m"] < 0 for h in hist if h["a"] < math.sqrt(2.0))
    # an a-interval stop: a step in clearance at a = 1.5 never gives clearance within 1 cm
    a_min, _ = find_a_min(lambda a: -1.0 if a < 1.5 else 1.0, 0.25, 8.0, a_tol_m=1e-3)
    assert 1.5 <= a_min < 1.5 + 1e-3


def test_a_values_spacing() -> None:
    assert a_values(2.0, 4, 0.25) == [2.0, 2.5, 3.0, 3.5]


@pytest.fixture(scope="module")
def tiny() -> ComparisonResult:
    return paper_comparison(
        3.5, overrides=TINY, count=3, step=0.5, scenarios=SUBSET, bracket=(0.5, 8.0)
    )


def _independent_clearance(a: float) -> float:
    """Min clearance by the torch metric on a fresh simulation (not evaluation_metrics)."""
    cfg = comparison_config(3.5, TINY)
    sc = build_scenarios(cfg)
    setup = build_setup(cfg, saturation=TanhSaturation(a))
    with torch.no_grad():
        traj = run_setup(setup)
    return float(min_clearance(traj.p, sc.obstacles.to(traj.p.dtype))[SUBSET].min())


def test_bisection_result_within_tolerance(tiny: ComparisonResult) -> None:
    r = tiny
    c = _independent_clearance(r.a_min)
    unsafe_below = [h["a"] for h in r.bisection if h["min_clearance_m"] < 0 and h["a"] < r.a_min]
    assert c >= 0.0
    assert c <= 0.01 or r.a_min - max(unsafe_below) < 1e-3
    assert abs(c - r.tanh[0].row["min_clearance_m"]) < 1e-9


def test_clearance_monotonic_in_a(tiny: ComparisonResult) -> None:
    rows = [v.row for v in tiny.tanh]
    clear = [row["min_clearance_m"] for row in rows]
    assert all(row["entered"] == 0 for row in rows)
    assert clear == sorted(clear)
    hist = sorted(tiny.bisection, key=lambda h: h["a"])
    hc = [h["min_clearance_m"] for h in hist]
    assert all(b >= a - 1e-6 for a, b in itertools.pairwise(hc))


def test_table_and_files(tiny: ComparisonResult, tmp_path: Path) -> None:
    text = comparison_table(tiny)
    assert text.count("\n") == 2 + 3 + 1
    assert "learned" in text
    files = save_comparison(tiny, tmp_path)
    assert all(p.stat().st_size > 0 for p in files.values())


def test_figures_return_figures() -> None:
    import matplotlib.pyplot as plt

    from safeguard_nn.saturation.checkpoint import load_saturation
    from safeguard_nn.studies.figures import figure_1, figure_2, figure_3, figure_4

    for fig in (
        figure_1(),
        figure_2(),
        figure_3(),
        figure_4(load_saturation("pretrained/paper_otter.ckpt")),
    ):
        assert isinstance(fig, Figure)
        plt.close(fig)


def test_table_formatting() -> None:
    """The one table formatting (common.tables): "—" for no value, pipe tables with alignment."""
    from safeguard_nn.common.tables import fmt, markdown_table

    assert [fmt(None, ".3f"), fmt(math.nan, ".3f"), fmt(1.23456, ".3f"), fmt(2, "d")] == [
        "—",
        "—",
        "1.235",
        "2",
    ]
    assert markdown_table(["a", "b [m]"], "lr", [["x", fmt(0.5, ".2f")]]) == (
        "| a | b [m] |\n| --- | ---: |\n| x | 0.50 |\n"
    )
    with pytest.raises(ValueError, match="align"):
        markdown_table(["a"], "c", [])
