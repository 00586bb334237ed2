"""Beyond the paper (issue 8, points 3–4): tables under ocean currents and on curved routes.

Command line (writes ``<name>.json`` and ``<name>.md`` into ``out`` and prints the table)::

    python -m safeguard_nn.studies.currents_and_bends table=currents out=docs/beyond_paper \\
        models=[default=pretrained/otter.ckpt,current-trained=pretrained/current_otter.ckpt]
    python -m safeguard_nn.studies.currents_and_bends table=curved out=docs/beyond_paper \\
        models=[default=pretrained/otter.ckpt,curved-trained=pretrained/curved_otter.ckpt]

``currents``: every model on the current evaluation set ``scenario=paper_eval_current`` (the nine
evaluation starts, each in eight 0.5 m/s currents towards 0°, 45°, …, 315°) at each ``--speed``
(default 2.2 and 3.5 m/s), and on the same starts in still water (``paper_eval``), side by side.

``curved``: on the bend set ``scenario=bend`` (``conf/encounters/bend.yaml``) the smallest safe a
of tanh(B/a) by the bisection of :func:`safeguard_nn.studies.paper_comparison.tanh_a_min`, ten
values a_k = a_min·(1 + 0.25 k) (under the Otter safeguard's speed floor T_a, with a_min below
T_a·min U: a_min, then T_a·min U·(1 + 0.25 k), k = 1 … 9, as
:func:`~safeguard_nn.studies.paper_comparison.tanh_values` says), the *best safe tanh*
(lowest total loss among the a values that never enter), and every model. Rows come from
:func:`safeguard_nn.studies.paper_comparison.simulate_variant` (same columns and definitions as
docs/paper_comparison.md). Further arguments are Hydra overrides of ``conf/evaluate.yaml``
(e.g. ``sim.horizon_s=60``).
"""

from __future__ import annotations

import json
import math
import os
import random
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from safeguard_nn.assembly.build import a_min_time, build_scenarios, tanh_saturation
from safeguard_nn.common.files import atomic_write_text
from safeguard_nn.common.options import option, parse_options, required
from safeguard_nn.common.rng import rng_state
from safeguard_nn.common.tables import fmt, markdown_table
from safeguard_nn.config.composition import CONF_DIR, compose, to_typed
from safeguard_nn.config.replace import replace_path
from safeguard_nn.config.schema import EvaluateConfig
from safeguard_nn.saturation.checkpoint import (
    load_checkpoint,
    load_saturation,
    saturation_spec,
    save_checkpoint,
)
from safeguard_nn.studies.paper_comparison import simulate_variant, tanh_a_min, tanh_values

__all__ = [
    "bend_comparison",
    "beyond_config",
    "current_comparison",
    "fine_tune_start",
    "markdown",
    "save_table",
]

BASE_OVERRIDES = ("sim.compile=false", "logger.tensorboard=false", "logger.progress=false")


def beyond_config(
    overrides: Sequence[str] = (), config_dir: str | Path = CONF_DIR
) -> EvaluateConfig:
    """``conf/evaluate.yaml`` with ``overrides``, eager and without TensorBoard, typed."""
    return to_typed(compose("evaluate", [*BASE_OVERRIDES, *overrides], config_dir), EvaluateConfig)


def current_comparison(
    models: dict[str, str], speeds: Sequence[float] = (2.2, 3.5), overrides: Sequence[str] = ()
) -> dict[str, Any]:
    """Every model (name → checkpoint) at every speed [m/s], in the currents and in still water.

    Each set's config is composed once (``overrides`` apply to both); the speed is set with
    :func:`dataclasses.replace`.

    Returns:
        ``{"meta": ..., "rows": [...]}``; each row is a :func:`simulate_variant` row plus
        ``set`` ("currents" or "still water") and ``speed_mps``.
    """
    rows: list[dict[str, Any]] = []
    meta: dict[str, Any] = {"models": dict(models), "speeds_mps": list(speeds)}
    sets = {
        "currents": beyond_config(["scenario=paper_eval_current", *overrides]),
        "still water": beyond_config(["scenario=paper_eval_3_5", *overrides]),
    }
    for speed in speeds:
        for label, base in sets.items():
            cfg = replace_path(base, "scenario.speed_mps", float(speed))
            sc = build_scenarios(cfg)
            if label == "currents":  # one entry per speed (the set's name holds the speed)
                speeds_mps = sorted({round(float(v), 6) for v in sc.current.norm(dim=-1)})
                meta.setdefault("current_sets", []).append(
                    {
                        "speed_mps": float(speed),
                        "scenario_set": sc.name,
                        "scenarios": len(sc),
                        "current_speeds_mps": speeds_mps,
                    }
                )
            for name, ckpt in models.items():
                row = simulate_variant(cfg, sc, load_saturation(ckpt), name).row
                rows.append({"set": label, "speed_mps": float(speed), **row})
    meta["horizon_s"] = float(cfg.sim.horizon_s)
    return {"meta": meta, "rows": rows}


def bend_comparison(
    models: dict[str, str],
    overrides: Sequence[str] = (),
    count: int = 10,
    step: float = 0.25,
    bracket: tuple[float, float] = (1.0, 8.0),
) -> dict[str, Any]:
    """Learned models against tanh(B/a) on the bend set (see the module docstring).

    Returns:
        ``{"meta", "a_min", "a_values", "bisection", "best_safe_a", "rows"}``; the rows are the
        tanh variants in order of a, then the models; ``best`` marks the best safe tanh row.
    """
    cfg = beyond_config(["scenario=bend", *overrides])
    sc = build_scenarios(cfg)
    a_min, history = tanh_a_min(cfg, sc, bracket)
    values = tanh_values(cfg, sc, a_min, count, step)
    tanh = [
        simulate_variant(cfg, sc, tanh_saturation(cfg, a), f"tanh a={a:.4g} m").row for a in values
    ]
    safe = [r for r in tanh if r["entered"] == 0 and r["loss_total"] is not None]
    best = min(safe, key=lambda r: r["loss_total"]) if safe else None
    for r in tanh:
        r["best"] = r is best
    learned = [simulate_variant(cfg, sc, load_saturation(c), n).row for n, c in models.items()]
    for r in learned:
        r["best"] = False
    meta = {
        "scenario_set": sc.name,
        "scenarios": len(sc),
        "horizon_s": float(cfg.sim.horizon_s),
        "models": dict(models),
        "spacing": (  # tanh_values: below the speed floor T_a·min U every a is one law
            f"a_k = a_min*(1 + {step:g}*k), k = 0..{count - 1}"
            if a_min_time(cfg) * float(sc.speed.min()) <= a_min
            else f"a_min, then T_a*min U*(1 + {step:g}*k), k = 1..{count - 1}"
        ),
    }
    return {
        "meta": meta,
        "a_min": a_min,
        "a_values": values,
        "bisection": history,
        "best_safe_a": None if best is None else best["a"],
        "rows": tanh + learned,
    }


def fine_tune_start(source: str | Path, out: str | Path) -> Path:
    """A training checkpoint at iteration 0 with the weights of ``source`` and a fresh Adam state.

    ``python train.py resume=OUT ...`` then fine-tunes the trained network on another scenario
    set with the configured schedule from its first iteration (the run's loss, best loss and
    learning rates start afresh; the network shape must match the config).
    """
    state = load_checkpoint(source)
    sat = load_saturation(source)
    torch.manual_seed(0)
    random.seed(0)
    fresh = torch.optim.Adam(sat.parameters(), lr=1e-3).state_dict()
    new = {
        **state,
        "optimizer": fresh,
        "saturation": saturation_spec(sat),
        "iteration": 0,
        "rng": rng_state(),
        "metrics": {},
        "best_loss": math.inf,
        "config": f"# fine-tuning start from {source}\n" + str(state.get("config", "")),
    }
    save_checkpoint(Path(out), new)
    return Path(out)


#: The columns of :func:`markdown` after the leading ones (``set``, speed and variant for the
#: currents; variant and a for the bend set).
COLUMNS = (
    "entered",
    "min clearance [m]",
    "total loss",
    "max abs cross-track [m]",
    "return time [s]",
    "max abs turn rate [deg/s]",
)


def markdown(result: dict[str, Any]) -> str:
    """The rows of :func:`current_comparison` or :func:`bend_comparison` as a Markdown table."""
    rows = result["rows"]
    with_set = "set" in rows[0]
    lead, align = (
        (("set", "speed [m/s]", "variant"), "lrl") if with_set else (("variant", "a [m]"), "lr")
    )
    cells = []
    for r in rows:
        name = r["variant"] + (" (best safe tanh)" if r.get("best") else "")
        first = [r["set"], f"{r['speed_mps']:g}", name] if with_set else [name, fmt(r["a"], ".3f")]
        cells.append(
            [
                *first,
                f"{r['entered']}/{r['scenarios']}",
                fmt(r["min_clearance_m"], ".3f"),
                fmt(r["loss_total"], ".1f"),
                fmt(r["max_abs_cross_track_m"], ".2f"),
                fmt(r["return_time_s"], ".1f"),
                fmt(r["max_abs_turn_rate_deg_s"], ".2f"),
            ]
        )
    return markdown_table([*lead, *COLUMNS], align + "r" * len(COLUMNS), cells)


def save_table(result: dict[str, Any], out_dir: str | Path, name: str) -> dict[str, Path]:
    """Write ``<name>.json`` and ``<name>.md`` into ``out_dir`` (atomically)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = {"json": out / f"{name}.json", "md": out / f"{name}.md"}
    atomic_write_text(files["json"], json.dumps(result, indent=1, allow_nan=False) + "\n")
    atomic_write_text(files["md"], markdown(result))
    return files


def _models(specs: Sequence[str]) -> dict[str, str]:
    out = {}
    for spec in specs:
        name, sep, path = spec.partition("=")
        if not sep or not name or not path:
            raise SystemExit(f"models: each entry must be NAME=CHECKPOINT, got {spec!r}")
        out[name] = path
    return out


@dataclass
class TablesOptions:
    """The command line's options (``key=value``; ``--help``)."""

    table: str = required("the table to write", ("currents", "curved", "fine-tune-start"))
    source: str = option("pretrained/otter.ckpt", "fine-tune-start: the network it starts from")
    models: list[str] = option([], "the networks, e.g. [a=pretrained/otter.ckpt] (NAME=CHECKPOINT)")
    speed: list[float] = option([2.2, 3.5], "currents: the surge speeds [m/s]")
    out: str = option("outputs/beyond_paper", "output folder")
    threads: int = option(0, "torch threads (0: up to 4)")


def main(argv: list[str] | None = None) -> int:
    args, overrides = parse_options(
        TablesOptions,
        argv,
        "python -m safeguard_nn.studies.currents_and_bends",
        (__doc__ or "").splitlines()[0],
    )
    torch.set_num_threads(args.threads or max(1, min(4, os.cpu_count() or 1)))
    if args.table == "fine-tune-start":
        out = fine_tune_start(args.source, Path(args.out) / "fine_tune_start.ckpt")
        sys.stdout.write(f"wrote {out}\n")
        return 0
    models = _models(args.models) or {"default": "pretrained/otter.ckpt"}
    if args.table == "currents":
        result = current_comparison(models, args.speed, overrides)
    else:
        result = bend_comparison(models, overrides)
        sys.stdout.write(f"a_min = {result['a_min']:.4f} m\n")
    files = save_table(result, args.out, args.table)
    sys.stdout.write(markdown(result))
    sys.stdout.write("".join(f"wrote {p}\n" for p in files.values()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
