"""The moving-obstacle safety study: Theorem 2 with moving obstacles on the unicycle, and the Otter.

``python -m safeguard_nn.studies.moving out=docs/moving`` (docs/moving_obstacles.md) writes
``report.json`` and ``report.md`` (atomically) with:

1. **Unicycle**: ``--unicycle-count`` (5,000) random encounters, every obstacle moving
   (``scenario.moving_share=1``) at U(``--unicycle-speeds``) = U(0.3, 3.0) m/s, so that a share
   of them is faster than the vehicle (1.4–4.0 m/s). One row per freshly initialised network
   (``fresh_seeds``, the moving-obstacle network ``saturation.inputs=moving``; plus the
   paper's 5-input network and the COLREG side for the first seed). Each row splits the
   encounters by the hypotheses of the theorem (:mod:`safeguard_nn.scoring.existence`):
   **(M1)** every obstacle slower than the vehicle and **(M2)** the discs pairwise disjoint
   over the horizon. Entries among the encounters where both hold (the theorem: none), and
   separately among those where one fails, with the count of encounters where the law met
   no feasible threshold (``no_solution``).
2. **Otter**: ``--otter-count`` (1,000) random encounters with moving obstacles at
   U(``--otter-speeds``) = U(0.3, 1.5) m/s and currents up to 0.5 m/s; the avoidability
   oracle's verdict against the moving discs, then one row per variant of
   :data:`MOVING_VARIANTS`: entries among the avoidable and the unavoidable encounters, worst
   clearance, total loss, no-solution count, entries where (M1′) |w| < U cos ē and (M2) hold;
   the best safe tanh(B/a) is bisected on the avoidable encounters
   (:func:`~safeguard_nn.studies.safety_otter.best_safe_tanh`) and rerun on all of them.

Every simulation goes through :func:`safeguard_nn.assembly.build.build_setup` on
``conf/evaluate.yaml`` with one output sample per integrator step.
"""

from __future__ import annotations

import json
import logging
import math
import os
import platform
import sys
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray

from safeguard_nn.assembly.build import build_scenarios, tanh_saturation, tracking_error
from safeguard_nn.common.files import atomic_write_text
from safeguard_nn.common.options import option, parse_options
from safeguard_nn.common.tables import fmt, table_lines
from safeguard_nn.saturation.laws import NeuralSaturation
from safeguard_nn.scenarios.sets import ScenarioSet
from safeguard_nn.scoring.existence import disjoint_discs, slower_obstacles
from safeguard_nn.scoring.unicycle_avoidability import unicycle_avoidability
from safeguard_nn.studies.safety import ClearanceResult, count_entries, simulate_clearance
from safeguard_nn.studies.safety_otter import (
    OtterVariant,
    avoidability_section,
    best_safe_tanh,
    variant_saturation,
)
from safeguard_nn.studies.safety_report import ReportSettings, report_config

log = logging.getLogger(__name__)

__all__ = ["MOVING_VARIANTS", "QUICK", "MovingSettings", "moving_study", "split_row"]

#: The Otter rows: the paper's law with its model, the Otter safeguard with the default model,
#: with the COLREG side, the network trained on moving encounters (if shipped), the best safe
#: tanh, and three fresh networks. (SB-MPC is not a row: on the 1,000 encounters × 90 s it did
#: not finish within 60 min on two cores; docs/sbmpc.md has its measurement on the first 100.)
MOVING_VARIANTS = (
    OtterVariant("paper law, paper model", ("safeguard=paper",), "pretrained/paper_otter.ckpt"),
    OtterVariant("Otter safeguard, default model", (), "pretrained/otter.ckpt"),
    OtterVariant(
        "Otter safeguard, COLREG side, default model",
        ("safeguard.side=colreg",),
        "pretrained/otter.ckpt",
    ),
    OtterVariant(
        "Otter safeguard, moving model",
        ("saturation.inputs=moving",),
        "pretrained/moving_otter.ckpt",
    ),
    OtterVariant("Otter safeguard, best safe tanh", (), None),
    OtterVariant("Otter safeguard, fresh network seed=0", (), None, fresh_seed=0),
    OtterVariant("Otter safeguard, fresh network seed=1", (), None, fresh_seed=1),
    OtterVariant("Otter safeguard, fresh network seed=2", (), None, fresh_seed=2),
)


#: Key of the Otter's (M1′) count in the report.
SLOWER_OTTER = "M1' slower than U cos e"


@dataclass(frozen=True)
class MovingSettings:
    """Sizes of the study (SI units; defaults: the full study)."""

    unicycle_count: int = 5_000
    fresh_seeds: tuple[int, ...] = (0, 1, 2)
    unicycle_speeds_mps: tuple[float, float] = (0.3, 3.0)
    otter_count: int = 1_000
    otter_speeds_mps: tuple[float, float] = (0.3, 1.5)
    max_obstacles: int = 2
    seed: int = 0
    current_speed_max: float = 0.5
    unicycle_horizon_s: float = 90.0
    unicycle_step_s: float = 0.02
    otter_horizon_s: float = 90.0
    otter_step_s: float = 0.1
    unicycle_chunk: int = 500
    otter_chunk: int = 250
    compile: bool = True
    variants: tuple[OtterVariant, ...] = MOVING_VARIANTS
    parts: tuple[str, ...] = ("unicycle", "otter")

    def report(self, speeds: tuple[float, float], extra: Sequence[str] = ()) -> ReportSettings:
        """The :class:`ReportSettings` that compose this study's configs."""
        moving = (
            "scenario.moving_share=1.0",
            f"scenario.moving_speed_mps=[{speeds[0]},{speeds[1]}]",
            f"scenario.max_obstacles={self.max_obstacles}",
        )
        return ReportSettings(
            seed=self.seed,
            current_speed_max=self.current_speed_max,
            compile=self.compile,
            overrides=(*moving, *extra),
        )


#: ``quick=true``: small sets and short horizons (for tests and a first look).
QUICK = MovingSettings(
    unicycle_count=200,
    fresh_seeds=(0,),
    otter_count=24,
    unicycle_horizon_s=40.0,
    otter_horizon_s=40.0,
    compile=False,
)


def split_row(
    r: ClearanceResult, holds: NDArray[np.bool_], label: str, key: str = "hypotheses hold"
) -> dict[str, Any]:
    """Entries and worst clearance where ``holds`` and where not, and the no-solution count."""
    c = r.min_clearance_m
    out: dict[str, Any] = {
        "variant": label,
        "encounters": int(c.size),
        key: int(holds.sum()),
        f"entries where {key}": count_entries(c[holds]),
        f"min clearance where {key} [m]": float(c[holds].min()) if holds.any() else None,
        "outside": int((~holds).sum()),
        "entries outside": count_entries(c[~holds]),
        "entries": r.entries,
        "no solution": int(r.no_solution.sum()) if r.no_solution is not None else 0,
        "wall_s": r.wall_s,
    }
    if r.loss is not None:
        out["total loss"] = float(np.nansum(r.loss))
    if r.max_abs_cross_track_m is not None:
        out["mean max |cross-track| [m]"] = float(np.mean(r.max_abs_cross_track_m))
    if r.return_after_cpa_s is not None:
        back = r.return_after_cpa_s[np.isfinite(r.return_after_cpa_s)]
        out["returned"] = int(back.size)
        out["mean return after CPA [s]"] = float(back.mean()) if back.size else None
    return out


def _hypotheses(sc: ScenarioSet, horizon_s: float, factor: float = 1.0) -> dict[str, Any]:
    slower = slower_obstacles(sc, factor).numpy()
    disjoint = disjoint_discs(sc, horizon_s).numpy()
    return {"slower": slower, "disjoint": disjoint, "both": slower & disjoint}


def unicycle_part(s: MovingSettings) -> dict[str, Any]:
    """Section 1 of the module docstring."""
    rs = s.report(s.unicycle_speeds_mps)
    cfg = report_config("unicycle", s.unicycle_count, rs, s.unicycle_step_s, s.unicycle_horizon_s)
    sc = build_scenarios(cfg)
    h = _hypotheses(sc, s.unicycle_horizon_s)
    avoidable = unicycle_avoidability(sc, s.unicycle_horizon_s).avoidable.numpy()
    nets: list[tuple[str, str, NeuralSaturation, tuple[str, ...]]] = []
    for seed in s.fresh_seeds:
        sat = NeuralSaturation(seed=int(seed), inputs="moving").double()
        nets.append((f"fresh seed={seed}, inputs=moving", "moving", sat, ()))
    first = int(s.fresh_seeds[0])
    nets.append(
        (f"fresh seed={first}, inputs=paper", "paper", NeuralSaturation(seed=first).double(), ())
    )
    colreg = NeuralSaturation(seed=first, inputs="moving").double()
    nets.append((f"fresh seed={first}, inputs=moving, COLREG side", "moving", colreg, ("colreg",)))
    rows = []
    for label, inputs, sat, side in nets:
        extra = [f"saturation.inputs={inputs}"] + [f"safeguard.side={v}" for v in side]
        ncfg = report_config(
            "unicycle", s.unicycle_count, s.report(s.unicycle_speeds_mps, extra),
            s.unicycle_step_s, s.unicycle_horizon_s,
        )  # fmt: skip
        log.info("unicycle: %s on %d moving encounters", label, len(sc))
        r = simulate_clearance(ncfg, sc, sat, s.unicycle_chunk)
        row = split_row(r, h["both"], label)
        row["entries where M1 fails"] = count_entries(r.min_clearance_m[~h["slower"]])
        row["entries where M2 fails"] = count_entries(r.min_clearance_m[~h["disjoint"]])
        row["entries where avoidable"] = count_entries(r.min_clearance_m[avoidable])
        rows.append(row)
        log.info("unicycle %s: %s", label, row)
    return {
        "encounters": len(sc),
        "obstacle_speeds_mps": list(s.unicycle_speeds_mps),
        "M1 slower obstacles": int(h["slower"].sum()),
        "M2 disjoint discs": int(h["disjoint"].sum()),
        "both": int(h["both"].sum()),
        "avoidable": int(avoidable.sum()),  # the unicycle's oracle (issue 31)
        "rows": rows,
    }


def otter_part(s: MovingSettings) -> dict[str, Any]:
    """Section 2 of the module docstring."""
    base = report_config(
        "otter", s.otter_count, s.report(s.otter_speeds_mps), s.otter_step_s, s.otter_horizon_s
    )
    sc = build_scenarios(base)
    section, verdict = avoidability_section(base, sc, s.otter_step_s)
    avoidable = verdict.avoidable.numpy()
    factor = math.cos(tracking_error(base))
    h = _hypotheses(sc, s.otter_horizon_s, factor)
    rows = []
    for v in s.variants:
        if v.checkpoint is not None and not Path(v.checkpoint).is_file():
            log.warning("otter: %s skipped (no %s)", v.label, v.checkpoint)
            rows.append({"variant": v.label, "skipped": f"no {v.checkpoint}"})
            continue
        rs = s.report(s.otter_speeds_mps, v.overrides)
        cfg = report_config("otter", s.otter_count, rs, s.otter_step_s, s.otter_horizon_s)
        log.info("otter: %s", v.label)
        a_m, search = None, None
        sat = variant_saturation(v, cfg)
        if sat is None:  # tanh(B/a) at its best safe a on the avoidable encounters
            a_m, _, search = best_safe_tanh(cfg, sc, avoidable, s.otter_chunk)
            r = simulate_clearance(cfg, sc, tanh_saturation(cfg, a_m), s.otter_chunk)
        else:
            r = simulate_clearance(cfg, sc, sat, s.otter_chunk)
        row = split_row(r, avoidable, v.label, "avoidable")
        if sat is None:
            row["a_m"] = a_m
            row["a_search"] = search
        row["entries where M1' and M2 hold"] = count_entries(r.min_clearance_m[h["both"]])
        if r.course_error_rad is not None:
            row["max course error within 1 m [deg]"] = float(np.degrees(r.course_error_rad.max()))
        rows.append(row)
        log.info("otter %s: %s", v.label, row)
    return {
        **section,
        "obstacle_speeds_mps": list(s.otter_speeds_mps),
        SLOWER_OTTER: int(h["slower"].sum()),
        "M2 disjoint discs": int(h["disjoint"].sum()),
        "both": int(h["both"].sum()),
        "avoidable": int(avoidable.sum()),  # the unicycle's oracle (issue 31)
        "rows": rows,
    }


def moving_study(s: MovingSettings) -> dict[str, Any]:
    """Run the parts of ``s`` (module docstring); returns the JSON payload."""
    t0 = time.perf_counter()
    payload: dict[str, Any] = {
        "meta": {
            "settings": {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(s).items()},
            "machine": f"{platform.machine()}, {os.cpu_count()} CPUs, torch {torch.__version__}, "
            f"{torch.get_num_threads()} thread(s)",
        }
    }
    if "unicycle" in s.parts:
        payload["unicycle"] = unicycle_part(s)
    if "otter" in s.parts:
        payload["otter"] = otter_part(s)
    payload["meta"]["wall_s"] = time.perf_counter() - t0
    return payload


def _table(rows: Sequence[dict[str, Any]]) -> list[str]:
    keys: list[str] = []
    for r in rows:  # scalar columns only (the tanh search's history stays in report.json)
        keys += [
            k for k, v in r.items() if k not in keys and k != "wall_s" and not isinstance(v, dict)
        ]
    cells = [
        [fmt(v, ".4g") if isinstance(v, float) else str(v) for v in (r.get(k, "") for k in keys)]
        for r in rows
    ]
    return table_lines(keys, "l" * len(keys), cells)


def markdown(payload: dict[str, Any]) -> str:
    """The report as Markdown."""
    out = ["# Moving obstacles: measured safety", "", f"Machine: {payload['meta']['machine']}; "]
    out[-1] += f"wall time {payload['meta']['wall_s']:.0f} s"
    for part in ("unicycle", "otter"):  # a part kept from an earlier run (parts=[...])
        earlier = payload["meta"].get(f"{part}_from", {}).get("wall_s")
        if earlier is not None:
            out[-1] += f" (the {part} part: an earlier run, {earlier:.0f} s)"
    out[-1] += "."
    if "unicycle" in payload:
        u = payload["unicycle"]
        out += ["", "## Unicycle (Theorem 2 with moving obstacles)", ""]
        out += [
            f"{u['encounters']} random encounters, every obstacle moving at "
            f"U({u['obstacle_speeds_mps'][0]:g}, {u['obstacle_speeds_mps'][1]:g}) m/s: "
            f"(M1) slower than the vehicle in {u['M1 slower obstacles']}, (M2) discs disjoint "
            f"over the horizon in {u['M2 disjoint discs']}, both in {u['both']}; avoidable by "
            f"the unicycle's oracle in {u.get('avoidable', '–')}.",
            "",
            *_table(u["rows"]),
        ]
    if "otter" in payload:
        o = payload["otter"]
        out += ["", "## Otter (Proposition 1 with moving obstacles)", ""]
        out += [
            f"{o['encounters']} random encounters (moving obstacles at "
            f"U({o['obstacle_speeds_mps'][0]:g}, {o['obstacle_speeds_mps'][1]:g}) m/s, currents "
            f"up to 0.5 m/s): {o['avoidable']} avoidable by the oracle, {o['unavoidable']} not; "
            f"(M1') |w| < U cos e in {o[SLOWER_OTTER]}, "
            f"(M2) in {o['M2 disjoint discs']}, both in {o['both']}.",
            "",
            *_table(o["rows"]),
        ]
    return "\n".join(out) + "\n"


def _finite(x: Any) -> Any:
    """``x`` with non-finite floats as None (JSON has no NaN)."""
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_finite(v) for v in x]
    return x


@dataclass
class MovingOptions:
    """The command line's options (``key=value``; ``--help``)."""

    out: str = option("docs/moving", "output folder")
    quick: bool = option(False, "small sets (QUICK)")
    parts: list[str] | None = option(
        None,
        "run these parts only, e.g. [otter]; the other part's section of an existing report is "
        "kept",
        ("unicycle", "otter"),
    )
    unicycle_count: int | None = option(None, "unicycle encounters (null: the settings')")
    otter_count: int | None = option(None, "Otter encounters (null: the settings')")
    fresh_seeds: list[int] | None = option(None, "seeds of the fresh networks")
    threads: int | None = option(None, "torch threads (null: torch's default)")


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: ``python -m safeguard_nn.studies.moving out=DIR [quick=true] ...``."""
    a, _ = parse_options(
        MovingOptions, argv, "python -m safeguard_nn.studies.moving", __doc__.split("\n")[0]
    )
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    if a.threads:
        torch.set_num_threads(int(a.threads))
    s = QUICK if a.quick else MovingSettings()
    changes: dict[str, Any] = {}
    if a.parts:
        changes["parts"] = tuple(a.parts)
    if a.unicycle_count:
        changes["unicycle_count"] = a.unicycle_count
    if a.otter_count:
        changes["otter_count"] = a.otter_count
    if a.fresh_seeds:
        changes["fresh_seeds"] = tuple(a.fresh_seeds)
    s = replace(s, **changes)
    payload = moving_study(s)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    old = out / "report.json"
    if a.parts and old.is_file():  # one part rerun: keep the other part's section
        kept = json.loads(old.read_text(encoding="utf-8"))
        for part in ("unicycle", "otter"):
            if part not in payload and part in kept:
                payload[part] = kept[part]
                payload["meta"][f"{part}_from"] = kept.get("meta", {})
    atomic_write_text(out / "report.json", json.dumps(_finite(payload), indent=1) + "\n")
    atomic_write_text(out / "report.md", markdown(payload))
    log.info("wrote %s", out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
