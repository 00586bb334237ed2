"""Output of the safety report (:mod:`safeguard_nn.studies.safety_report`): Markdown, figure, files.

:func:`save_report` writes ``report.json``, ``report.md`` and ``clearance_histogram.png`` into a
folder, each atomically (:mod:`safeguard_nn.common.files`); ``report.json`` is written last.
"""

from __future__ import annotations

import io
import json
from pathlib import Path
from typing import Any

import numpy as np

from safeguard_nn.common.files import atomic_write_bytes, atomic_write_text
from safeguard_nn.common.tables import fmt, table_lines
from safeguard_nn.geometry.obstacles import ENTRY_TOLERANCE_M

__all__ = ["FILES", "markdown_report", "save_report"]

FILES = ("report.json", "report.md", "clearance_histogram.png")


#: The columns of the report's tables.
UNICYCLE_COLUMNS = (
    "network",
    "entries",
    "clearance < 0",
    "min clearance [m]",
    "max excursion at h/2 [m]",
    "passed all obstacles",
    "wall [s]",
)
WORST_COLUMNS = (
    *("label", "path", "obstacles", "radii [m]", "start offset [m]", "heading offset [deg]"),
    *("speed [m/s]", "surge force [N]", "current [m/s]", "current dir [deg]"),
    *("min clearance [m]", "at t [s]"),
)
MARGIN_COLUMNS = ("round", "margin [m]", "entries among the candidates", "min clearance [m]")


def markdown_report(p: dict[str, Any]) -> str:
    """The report as Markdown (tables with units)."""
    st = p["meta"]["settings"]
    out = [
        "# Safety report\n",
        f"Entry: {p['meta']['entry_definition']}. Machine: {p['meta']['machine']}; "
        f"wall time {p['meta']['wall_s']:.0f} s.\n",
    ]
    if "unicycle" in st.get("parts", ("unicycle",)):
        out.append(
            f"## Unicycle: {st['unicycle_count']} random encounters, "
            f"T = {st['unicycle_horizon_s']:g} s, "
            f"rk4 h = {st['unicycle_step_s']:g} s\n"
        )
        out += table_lines(
            UNICYCLE_COLUMNS,
            "lrrrrrr",
            (
                [
                    r["network"],
                    r["entries"],
                    r["below_zero"],
                    f"{r['min_clearance_m']:.3g}",
                    fmt((r["refinement"] or {}).get("max_excursion_half_step_m")),
                    r["passed_all_obstacles"],
                    f"{r['wall_s']:.0f}",
                ]
                for r in p.get("unicycle", [])
            ),
        )
    if not p["meta"].get("complete", True):
        out.insert(1, "**Partial report: the run has not finished.**\n")
    if "avoidability" in p:
        out += _otter_lines(p)
    return "\n".join(out) + "\n"


#: The columns of the Otter variants' table.
VARIANT_COLUMNS = (
    "variant",
    "a [m]",
    "entries (avoidable)",
    "entries (unavoidable)",
    "min clearance, avoidable [m]",
    "min clearance, all [m]",
    "total loss (avoidable)",
    "max course error within 1 m, closing [deg]",
)


def _otter_lines(p: dict[str, Any]) -> list[str]:
    st, av = p["meta"]["settings"], p["avoidability"]
    out = [
        f"\n## Otter ({av.get('actuators', 'generalised forces')}): {av['encounters']} random "
        "encounters, currents up to "
        f"{st['current_speed_max']:g} m/s, T = {st['otter_horizon_s']:g} s, rk4 h = "
        f"{st['otter_step_s']:g} s\n",
        f"Avoidable (a manoeuvre within the actuator limits avoids every obstacle, "
        f"`safeguard_nn.scoring.avoidability`): **{av['avoidable']}**; unavoidable: "
        f"**{av['unavoidable']}**"
        + (
            " (" + ", ".join(f"{u['label']}" for u in av["unavoidable_encounters"][:25]) + ")"
            if av["unavoidable"]
            else ""
        )
        + ".\n",
    ]
    rows = p.get("otter_variants", [])
    out += _otter_variant_table(rows)
    search = p.get("tanh_search")
    if search is not None:
        out.append(_tanh_search_line(search))
    worst = next((r["worst"] for r in rows if "worst" in r), None)
    if worst is not None:
        out += ["\nThe five smallest clearances of the default variant:\n"]
        out += _worst_table(worst)
    m = p.get("margin")
    return out if m is None else out + _margin_lines(m, int(av["avoidable"]))


def _otter_variant_table(rows: list[dict[str, Any]]) -> list[str]:
    """The Otter variants: a, entries (avoidable, unavoidable), clearances, loss, course error."""
    return table_lines(
        VARIANT_COLUMNS,
        "lrrrrrrr",
        (
            [
                r["variant"],
                fmt(r["a_m"], ".3f"),
                r["entries_avoidable"],
                r["entries_unavoidable"],
                fmt(r["min_clearance_avoidable_m"], ".3f"),
                f"{r['min_clearance_m']:.3f}",
                f"{r['loss_avoidable']:.4g}",
                f"{r['max_course_error_near_boundary_deg']:.1f}",
            ]
            for r in rows
        ),
    )


def _tanh_search_line(search: dict[str, Any]) -> str:
    """The best safe tanh: the smallest safe a of the bisection, or that none was found."""
    grid = ", ".join(
        f"{g['a_m']:.3f} m: {g['entries']} entries, loss {g['loss_avoidable']:.4g}"
        for g in search["grid"]
    )
    if search["a_min_m"] is None:
        return (
            f"\nBest safe tanh: **no a up to {search['no_safe_a_up_to_m']:g} m is safe** on "
            f"the avoidable encounters ({len(search['bisection'])} evaluations); the row shows "
            "the a with the largest clearance.\n"
        )
    return (
        f"\nBest safe tanh: smallest safe a = {search['a_min_m']:.3f} m (bisection on "
        f"the avoidable encounters, {len(search['bisection'])} evaluations); grid {grid}.\n"
    )


def _worst_table(worst: list[dict[str, Any]]) -> list[str]:
    """The encounters with the smallest clearances: geometry, speed, current, clearance."""
    return table_lines(
        WORST_COLUMNS,
        "llrl" + "r" * 8,
        (
            [
                w["label"],
                w["path"],
                w["obstacles"],
                ", ".join(f"{x:.2f}" for x in w["radii_m"]),
                f"{w['start_offset_m']:.2f}",
                f"{w['heading_offset_deg']:.1f}",
                f"{w['speed_mps']:.2f}",
                f"{w['surge_force_n']:.1f}",
                f"{w['current_mps']:.2f}",
                f"{w['current_direction_deg']:.0f}",
                f"{w['min_clearance_m']:.3f}",
                f"{w['time_s']:.1f}",
            ]
            for w in worst
        ),
    )


def _margin_lines(m: dict[str, Any], avoidable: int) -> list[str]:
    """The guidance-margin search: its result and every evaluation."""
    out = [
        f"\n## Guidance margin for {m.get('variant', 'the first variant')} "
        "(`guidance.safety_margin_m`, guidance radius only, avoidable encounters)\n"
    ]
    if m["margin_m"] is not None:
        out.append(
            f"Smallest margin with zero entries: **{m['margin_m']:.3f} m** (entries at "
            f"{fmt(m['largest_unsafe_m'], '.3f')} m); min clearance with it "
            f"{m['min_clearance_m']:.3f} m (true radius), verified on all {avoidable} "
            "avoidable encounters.\n"
        )
    else:
        out.append("No margin of the grid removes every entry (see the evaluations below).\n")
    out += table_lines(
        MARGIN_COLUMNS,
        "rrrr",
        (
            [
                k,
                f"{h['margin_m']:.3f}",
                f"{h['entries']}/{rnd['candidates']}",
                f"{h['min_clearance_m']:.3f}",
            ]
            for k, rnd in enumerate(m["rounds"])
            for h in rnd["history"]
        ),
    )
    return out


def _bars(ax: Any, hist: dict[str, list[float]], **kw: Any) -> float:
    """Draw a histogram; returns the upper edge of its last non-empty bin [m]."""
    edges, counts = np.array(hist["edges_m"]), np.array(hist["counts"])
    ax.stairs(counts, edges, **kw)
    return float(edges[np.flatnonzero(counts)[-1] + 1]) if counts.any() else float(edges[-1])


def _figure(payload: dict[str, Any]) -> bytes:
    """Histograms of the per-encounter minimum clearance: the Otter and every unicycle network."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 3.8))
    variants = payload.get("otter_variants", [])
    if variants:
        lo = min(v["histogram"]["edges_m"][0] for v in variants)
        right = 1.0
        for v in variants:
            n = v["entries_avoidable"]
            label = f"{v['variant']}: {n} avoidable enter"
            right = max(right, _bars(ax1, v["histogram"], label=label))
        ax1.set_xlim(lo, right + 0.5)
        ax1.axvspan(lo, 0.0, color="tab:red", alpha=0.12, label="inside an obstacle")
        ax1.axvline(0, color="k", lw=0.8)
        ax1.set(
            xlabel="min clearance [m] (true radius)",
            ylabel="encounters",
            yscale="log",
            title=f"Otter, {payload['avoidability']['encounters']} random encounters",
        )
        ax1.legend(fontsize=7)
    rows = [r for r in payload.get("unicycle", []) if "histogram" in r]
    right = 1.0
    for r in rows:
        label = f"{r['network'].replace('pretrained/', '')[:36]}: {r['entries']} entries"
        right = max(right, _bars(ax2, r["histogram"], label=label))
    ax2.set_xlim(-0.25, right + 0.25)
    ax2.axvline(0, color="k", lw=0.8)
    tol = ENTRY_TOLERANCE_M
    ax2.axvspan(-0.25, -tol, color="tab:red", alpha=0.12, label=f"entry: clearance < −{tol:g} m")
    ax2.set(
        xlabel=f"min clearance [m] (bins of 0.25 m; entry below −{tol:g} m)",
        yscale="log",
        title=f"Unicycle: clearances in [−{tol:g}, 0) m count as 0 (rk4 error, not entries)",
    )
    if rows:
        ax2.legend(fontsize=7)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90, bbox_inches="tight")
    plt.close(fig)
    return buf.getvalue()


def save_report(payload: dict[str, Any], out_dir: str | Path) -> dict[str, Path]:
    """Write ``report.json``, ``report.md`` and ``clearance_histogram.png`` atomically."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = {name: out / name for name in FILES}
    atomic_write_bytes(files["clearance_histogram.png"], _figure(payload))
    atomic_write_text(files["report.md"], markdown_report(payload))
    atomic_write_text(files["report.json"], json.dumps(payload, indent=1, allow_nan=False) + "\n")
    return files
