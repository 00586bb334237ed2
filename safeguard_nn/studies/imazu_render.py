"""Output of the Imazu study (:mod:`safeguard_nn.studies.imazu`): Markdown, figure, files.

The figure is drawn on matplotlib's Agg canvas directly (no pyplot state).

:func:`save_study` writes ``report.json``, ``report.md`` and ``imazu.png`` into a folder, each
atomically (:mod:`safeguard_nn.common.files`), ``report.json`` last.
"""

from __future__ import annotations

import io
import json
import math
import os
import platform
import subprocess
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import torch
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle

from safeguard_nn.common.files import atomic_write_bytes, atomic_write_text
from safeguard_nn.common.tables import fmt, table_lines
from safeguard_nn.scoring.encounter_metrics import APPARENT_DEG, NEAR_MISS_M, STEADY_RATE_DEG_S


class StudyResult(Protocol):
    """What :func:`save_study` reads of a study (:class:`~safeguard_nn.studies.imazu.ImazuResult`;
    a protocol, so that this module does not import the study)."""

    payload: dict[str, Any]
    arrays: dict[str, dict[str, np.ndarray]]
    reference: dict[str, np.ndarray]


__all__ = ["FILES", "StudyResult", "figure_imazu", "machine", "markdown_report", "save_study"]

FILES = ("report.json", "report.md", "imazu.png", "imazu_sbmpc.png")
#: Each variant's colour in the figure.
COLOURS = {
    "paper": "tab:blue",
    "otter": "tab:green",
    "colreg": "tab:orange",
    "tanh": "tab:purple",
    "learned": "tab:red",
    "sbmpc": "tab:brown",
    "vo": "tab:cyan",
    "no_vo": "tab:cyan",
    "vo_colreg": "tab:pink",
}
SHORT = {
    "SAFE": "safe",
    "STATIC": "static",
    "HEAD_ON": "head-on",
    "CROSSING_GIVE_WAY": "give-way",
    "CROSSING_STAND_ON": "stand-on",
    "OVERTAKING": "overtaking",
    "OVERTAKEN": "overtaken",
}
TOTAL_COLUMNS = (
    *("variant", "collisions", "collisions in avoidable cases"),
    *("collisions where the hypotheses hold", "min CPA [m]"),
    *("min clearance [m]", "mean extra path [m]", "mean extra time [s]"),
    *("mean max abs cross-track [m]", "COLREG complied (head-on, give-way, overtaking)"),
    *("stand-on complied", "no solution"),
)


def _yes(x: bool) -> str:
    return "yes" if x else "**no**"


def _tanh_text(p: dict[str, Any]) -> str:
    b = p["best_safe_tanh"]
    if not b:
        return ""
    lo, hi = b["bracket_m"]
    if b["collision_free"]:
        text = (
            f"Best safe tanh: a = {b['a_m']:.4g} m, the smallest a in [{lo:g}, {hi:g}] m "
            f"(bracket search to {b['tol_m']:g} m) with no collision on the selected cases"
        )
        if b["a_m"] == lo:
            text += f" (already collision-free at the bracket's lower end; below {lo:g} m untried)"
    else:
        row = next(h for h in b["history"] if h["a_m"] == b["a_m"])
        text = (
            f"Best safe tanh: **no a up to {hi:g} m is collision-free** on the selected cases; "
            f"the row shows a = {b['a_m']:.4g} m, the a of the grid {lo:g}, {2 * lo:g}, ... "
            f"{hi:g} m with the fewest collisions ({row['collisions']})"
        )
    if b["floor_m"] > 0:
        text += (
            f". The safeguard's speed floor a_φ ≥ T_a·U = {b['floor_m']:.3g} m makes every "
            f"a ≤ {b['floor_m']:.3g} m the same law"
        )
    tried = ", ".join(f"{h['a_m']:.4g} ({h['collisions']})" for h in b["history"])
    return f"{text}. Tried a [m] (collisions): {tried}.\n"


def _hypotheses_text(p: dict[str, Any]) -> str:
    cases = p["cases"]
    n = len(cases)
    fast = [c["name"] for c in cases if not c["slower"]]
    crossing = [c["name"] for c in cases if not c["disjoint"]]
    multi = [c["name"] for c in cases if c["targets"] > 1]
    multi_ok = [m for m in multi if m not in crossing]
    factor = p["meta"]["slower_factor"]
    bound = "|w| < U" if factor == 1.0 else f"|w| < U cos ē = {factor:.3g} U"
    out = [
        "## Hypotheses of the guarantee (docs/moving_obstacles.md)\n",
        f"- **slower** ({bound}, (M1)/(M1′)): fails on {len(fast)} of {n} cases "
        f"({', '.join(fast) or 'none'}): their targets sail at the own ship's speed (or, for "
        "the Otter, above U cos ē), so the threshold of κ can be infeasible.",
        f"- **disjoint** discs over the horizon ((M2)): fails on {len(crossing)} of {n} cases "
        f"({', '.join(crossing) or 'none'}).",
    ]
    if multi:
        tail = f"; {', '.join(multi_ok)} keep their discs apart" if multi_ok else ""
        out.append(
            f"- The multi-ship cases violate the disjointness hypothesis: in "
            f"{len(multi) - len(multi_ok)} of the {len(multi)} cases with several targets "
            f"the targets' discs cross each other{tail}. Equal-speed targets violate "
            '"slower". **Collisions in cases where a hypothesis fails are outside the '
            "guarantee**; the totals count them, and separately those where both hold."
        )
    if p["meta"]["vehicle"] == "otter":
        out.append(
            "- These are the hypotheses of the Otter safeguard (Proposition 1 with moving "
            f"obstacles, ē = {math.degrees(math.acos(factor)):.0f}°, plus its measured tracking "
            "hypothesis (A1)). The paper law "
            "(ē = 0, nominal side) has no guarantee on the Otter at all: its collisions where "
            "both hold contradict no theorem."
        )
    return "\n".join(out) + "\n"


def _cell(r: dict[str, Any]) -> str:
    comp = [c["complied"] for c in r["colreg"] if c["complied"] is not None]
    comp = [c for c in comp if not math.isnan(c)]
    colreg = f"{int(sum(comp))}/{len(comp)}" if comp else "—"
    hit = "**HIT**" if r["collision"] else "ok"
    return f"{hit} · {min(r['cpa_m']):.2f} · {colreg}"


def markdown_report(p: dict[str, Any]) -> str:
    """The report as Markdown: settings, hypotheses, totals, per-case tables."""
    m, sc = p["meta"], p["meta"]["scaling"]
    variants = p["variants"]
    mach = m["machine"]
    out = [
        f"# Imazu benchmark: {m['vehicle']}\n",
        f"{len(p['cases'])} cases of benchmarks/imazu.json scaled to the vehicle (lengths × "
        f"{sc['length_scale']:g}, speeds × {sc['speed_scale']:g}, times × "
        f"{sc['time_scale']:g}; own ship {sc['own_speed_mps']:g} m/s; target discs "
        f"{sc['radius_m']:g} m sailing along their {sc['target_course']}; docs/imazu.md). "
        f"Horizon T = {m['horizon_s']:g} s, rk4 h = {m['step_s']:g} s, one output sample per "
        f"step. Collision: {m['collision']}. Machine: {mach['cpu']}, {mach['threads']} "
        f"thread(s), torch {mach['torch']}; tree {mach['tree']}; wall time "
        f"{m['wall_s']:.0f} s.\n",
        *(f"Note: {n}.\n" for n in m["notes"]),
        "## Variants\n",
        *table_lines(
            ("variant", "overrides (on top of the study's base)"),
            "ll",
            [(v["label"], " ".join(f"`{o}`" for o in v["overrides"])) for v in variants],
        ),
        "",
        _tanh_text(p),
        _hypotheses_text(p),
        "## Totals\n",
    ]
    rows = []
    for v in variants:
        t = p["totals"][v["key"]]
        rule, stand = t["colreg_rule"], t["colreg_stand_on"]
        rate = fmt(None if rule["rate"] is None else 100 * rule["rate"], ".0f")
        rows.append(
            (
                v["label"],
                f"{t['collisions']}/{t['cases']}",
                fmt(t.get("collisions_avoidable"), "d"),
                str(t["collisions_hypotheses_hold"]),
                fmt(t["min_cpa_m"], ".2f"),
                fmt(t["min_clearance_m"], ".3f"),
                fmt(t["mean_extra_path_m"], ".2f"),
                fmt(t["mean_extra_time_s"], ".2f"),
                fmt(t["mean_max_cross_track_m"], ".2f"),
                f"{rule['complied']}/{rule['applicable']} ({rate} %)",
                f"{stand['complied']}/{stand['applicable']}",
                str(t["no_solution"]),
            )
        )
    out += table_lines(TOTAL_COLUMNS, "lrrrrrrrrrrr", rows)
    out += [
        "",
        "## What collision-avoidance studies score by\n",
        f"Near miss: a pass closer than {NEAR_MISS_M:g} m to a target's disc (one Otter hull "
        f"length); a course change: a run turning one way faster than {STEADY_RATE_DEG_S:g} °/s, "
        f"apparent from {APPARENT_DEG:g}° (COLREG Rule 8(b)); return: from the closest approach "
        "until |cross-track| stays below 0.5 m (scoring.encounter_metrics).\n",
    ]
    scored = []
    for v in variants:
        t = p["totals"][v["key"]]
        counts = (
            t.get(k, "–") for k in ("near_misses", "course_changes", "apparent_course_changes")
        )
        back = fmt(t.get("mean_return_after_cpa_s"), ".1f")
        scored.append(
            (v["label"], *map(str, counts), f"{t.get('returned', '–')}/{t['cases']}", back)
        )
    columns = ("variant", "near misses", "course changes", "apparent", "returned")
    out += table_lines((*columns, "mean return after CPA [s]"), "lrrrrr", scored)
    out += [
        "",
        "## Per case: collision · min CPA [m] · COLREG targets complied / applicable\n",
        "CPA: closest distance own ship ↔ target centre (a collision is CPA < the disc "
        f"radius {sc['radius_m']:g} m).\n",
    ]
    header: tuple[str, ...] = ("case", "type", "avoidable", "slower", "disjoint", "situations")
    header += tuple(str(v["label"]) for v in variants)
    default = m["default_variant"]
    case_rows = []
    for c in p["cases"]:
        sit = ", ".join(SHORT[x["situation"]] for x in c["rows"][default]["colreg"])
        oracle = "–" if c.get("avoidable") is None else _yes(c["avoidable"])
        flags = (oracle, _yes(c["slower"]), _yes(c["disjoint"]), sit)
        cells = [_cell(c["rows"][v["key"]]) for v in variants]
        case_rows.append((c["name"], c["type"], *flags, *cells))
    out += table_lines(header, "llllll" + "r" * len(variants), case_rows)
    out += ["", "## Per case: extra time [s] · extra path [m] · max abs cross-track [m]\n"]
    detail = []
    for c in p["cases"]:
        cells = [
            f"{r['extra_time_s']:.2f} · {r['extra_path_m']:.2f} · {r['max_cross_track_m']:.2f}"
            for r in (c["rows"][v["key"]] for v in variants)
        ]
        detail.append((c["name"], *cells))
    out += table_lines(("case", *(v["label"] for v in variants)), "l" + "r" * len(variants), detail)
    return "\n".join(out) + "\n"


def _panel(
    ax: Any, i: int, p: dict[str, Any], arrays: dict[str, dict[str, np.ndarray]], ref: Any
) -> None:
    c, m = p["cases"][i], p["meta"]
    t = ref["t"]
    ax.plot(ref["p"][i, :, 1], ref["p"][i, :, 0], "--", color="0.3", lw=0.8)
    for key, arr in arrays.items():
        ax.plot(arr["p"][i, :, 1], arr["p"][i, :, 0], color=COLOURS.get(key, "k"), lw=1.1)
        row = c["rows"][key]
        if row["collision"]:
            k = int(np.argmin(np.abs(t - row["cpa_time_s"][int(np.argmin(row["cpa_m"]))])))
            ax.plot(arr["p"][i, k, 1], arr["p"][i, k, 0], "x", color=COLOURS.get(key, "k"), ms=6)
    any_arr = next(iter(arrays.values()))
    obs, w = any_arr["obstacles"][i], any_arr["obstacle_velocity"][i]
    cpa_t = c["rows"][m["default_variant"]]["cpa_time_s"]
    for j in range(c["targets"]):
        track = obs[j, :2] + t[:, None] * w[j]
        ax.plot(track[:, 1], track[:, 0], color="0.5", lw=0.5)
        for tt, style in ((0.0, "--"), (cpa_t[j], "-")):
            centre = obs[j, :2] + tt * w[j]
            disc = Circle((centre[1], centre[0]), obs[j, 2], fill=False, ls=style, lw=0.7)
            ax.add_patch(disc)
    ax.plot(ref["p"][i, 0, 1], ref["p"][i, 0, 0], "k.", ms=4)
    ax.set_title(f"{c['name']} ({c['type']})", fontsize=8)
    ax.set_aspect("equal", adjustable="datalim")
    ax.tick_params(labelsize=6)


def figure_imazu(
    p: dict[str, Any], arrays: dict[str, dict[str, np.ndarray]], reference: dict[str, np.ndarray]
) -> Figure:
    """One panel per case: each variant's own-ship track, the targets' tracks (thin), their
    discs at t = 0 (dashed) and at the default variant's CPA time (solid), the own path."""
    n = len(p["cases"])
    cols = min(6, n)
    rows = math.ceil((n + (1 if n > cols else 0)) / cols)
    fig = Figure(figsize=(2.6 * cols, 2.6 * rows + 0.6))
    FigureCanvasAgg(fig)  # the Agg canvas: no pyplot, no global backend
    axes = fig.subplots(rows, cols, squeeze=False)
    flat: list[Any] = list(axes.ravel())
    for i in range(n):
        _panel(flat[i], i, p, arrays, reference)
    for ax in flat[n:]:
        ax.axis("off")
    labels = {v["key"]: v["label"] for v in p["variants"]}
    handles = [Line2D([], [], color=COLOURS.get(k, "k"), label=labels[k]) for k in arrays]
    handles += [
        Line2D([], [], color="0.3", ls="--", label="own path (no targets)"),
        Line2D([], [], color="0.5", lw=0.5, label="target track"),
        Line2D([], [], color="k", ls="--", lw=0.7, label="target disc, t = 0"),
        Line2D([], [], color="k", lw=0.7, label="target disc at CPA (default variant)"),
        Line2D([], [], color="k", ls="", marker="x", label="collision (deepest CPA)"),
    ]
    title = f"Imazu cases, {p['meta']['vehicle']} (north up, east right, m)"
    fig.suptitle(title, fontsize=10)
    if len(flat) > n:  # a spare panel holds the legend
        flat[n].legend(handles=handles, loc="center", fontsize=7, frameon=False)
        fig.tight_layout()
    else:
        fig.set_figheight(fig.get_figheight() + 0.8)
        fig.legend(handles=handles, loc="lower center", ncol=4, fontsize=7, frameon=False)
        fig.tight_layout(rect=(0.0, 0.2, 1.0, 1.0))
    return fig


def machine() -> dict[str, Any]:
    """Where the study ran: CPU model, counts, versions, threads, ``git describe --dirty``."""
    model = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        cwd = Path(__file__).resolve().parent
        cmd = ["git", "describe", "--always", "--dirty"]
        tree = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        tree = ""
    return {
        "cpu": model,
        "cpus": os.cpu_count(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "torch": torch.__version__,
        "threads": torch.get_num_threads(),
        "tree": tree.strip() or None,
    }


def _clean(x: Any) -> Any:
    """JSON-ready copy: numpy scalars to Python, NaN/inf to None."""
    if isinstance(x, dict):
        return {str(k): _clean(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_clean(v) for v in x]
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def save_study(result: StudyResult, out_dir: str | Path) -> dict[str, Path]:
    """Write :data:`FILES` into ``out_dir`` (``report.json`` last); returns name → path."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = {name: out / name for name in FILES}
    payload = _clean(result.payload)
    pair = (payload["meta"]["default_variant"], "sbmpc")  # the README's figure (issue 31)
    for name, keys in (("imazu.png", tuple(result.arrays)), ("imazu_sbmpc.png", pair)):
        fig = figure_imazu(payload, {k: result.arrays[k] for k in keys}, result.reference)
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=130, bbox_inches="tight")
        atomic_write_bytes(files[name], buf.getvalue())
    atomic_write_text(files["report.md"], markdown_report(payload))
    text = json.dumps(payload, indent=1, allow_nan=False) + "\n"
    atomic_write_text(files["report.json"], text)
    return files
