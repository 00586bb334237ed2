"""The Imazu benchmark study: the guidance variants on the 22 scaled Imazu encounters.

``python -m safeguard_nn.studies.imazu vehicle=otter out=docs/imazu`` (docs/imazu.md)
simulates, on the selected cases (``scenario=imazu``, :mod:`safeguard_nn.scenarios.imazu`; one
horizon for all: the largest scaled ``t_end_s``, 50 s; one output sample per rk4 step), the
variants of :func:`variant_list` (the paper's law, the Otter safeguard, the COLREG side, the
velocity-obstacle filter — on the Otter the row without it, the filter being its default —, the
best safe tanh(B/a), the learned network with moving inputs, the
SB-MPC baseline ``guidance=sbmpc``) and one reference per case with
the targets removed. Per case and variant (:func:`case_rows`): collision, CPA per target,
minimum clearance, extra path and time against the reference, max |ε₂|, no solution, and the
COLREG situation, rule and compliance of each target; totals per variant (:func:`totals`),
the hypotheses of the guarantee per case (:mod:`safeguard_nn.scoring.existence`) and the
avoidability oracle's verdict per case (the Otter's :mod:`safeguard_nn.scoring.avoidability`,
the unicycle's :mod:`safeguard_nn.scoring.unicycle_avoidability`).
:mod:`safeguard_nn.studies.imazu_render` writes ``report.json``, ``report.md`` and
``imazu.png`` (every variant) and ``imazu_sbmpc.png`` (the default variant and SB-MPC).
``quick=true``: imazu01, imazu02 and imazu05, bisection tolerance 1 m.
"""

from __future__ import annotations

import logging
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from safeguard_nn.assembly.build import (
    a_min_time,
    build_scenarios,
    build_setup,
    imazu_cases,
    tracking_error,
)
from safeguard_nn.common.device import HOST
from safeguard_nn.common.options import option, parse_options
from safeguard_nn.common.summary import files_summary
from safeguard_nn.config.composition import compose, to_typed
from safeguard_nn.config.scenario_kinds import ImazuScenario
from safeguard_nn.config.schema import EvaluateConfig
from safeguard_nn.config.vehicle_kinds import VEHICLES
from safeguard_nn.evaluation.evaluator import build_variant, trajectory_arrays
from safeguard_nn.geometry.obstacles import ENTRY_TOLERANCE_M
from safeguard_nn.guidance.colreg import classify
from safeguard_nn.scenarios.imazu import (
    ImazuScale,
    imazu_horizon_s,
    scaled_t_end_s,
    select_cases,
)
from safeguard_nn.scenarios.sets import ScenarioSet
from safeguard_nn.scoring.existence import disjoint_discs, slower_obstacles
from safeguard_nn.scoring.unicycle_avoidability import unicycle_avoidability
from safeguard_nn.sim.solve import run_setup
from safeguard_nn.studies.imazu_render import machine, save_study
from safeguard_nn.studies.imazu_rows import case_rows, lengths, search_tanh, totals
from safeguard_nn.studies.safety_otter import avoidability_section

log = logging.getLogger(__name__)

__all__ = ["QUICK_CASES", "ImazuResult", "ImazuSettings", "Variant", "case_rows", "imazu_study"]
__all__ += ["search_tanh", "variant_list", "without_targets"]

Arrays = dict[str, np.ndarray]
#: ``quick=true``: head-on, crossing (give way) and the first multi-ship case.
QUICK_CASES = ("imazu01", "imazu02", "imazu05")
#: The learned network with moving inputs, used for the Otter when the file exists.
MOVING_CHECKPOINT = "pretrained/moving_otter.ckpt"
#: Distance [m] of the reference run's one static disc (radius 1 m) behind the start.
FAR_M = 1e6


@dataclass(frozen=True)
class ImazuSettings:
    """What the study runs. ``cases`` None: all 22; ``checkpoint_moving`` None: the vehicle's
    default (:data:`MOVING_CHECKPOINT` for the Otter, none for the unicycle); ``step_s`` None:
    the vehicle's rk4 step (Otter 0.1 s, unicycle 0.02 s); ``a_bracket_m`` / ``a_tol_m``: the
    search of the best safe tanh [m]; ``overrides``: extra Hydra overrides for every run."""

    vehicle: str = "otter"
    cases: tuple[str, ...] | None = None
    checkpoint_moving: str | None = None
    a_bracket_m: tuple[float, float] = (0.5, 64.0)
    a_tol_m: float = 0.05
    step_s: float | None = None
    compile: bool = True
    overrides: tuple[str, ...] = ()


@dataclass(frozen=True)
class Variant:
    """A row of the study: ``key`` (short id), ``label``, Hydra overrides of
    ``conf/evaluate.yaml`` on top of the study's base overrides."""

    key: str
    label: str
    overrides: tuple[str, ...]


@dataclass
class ImazuResult:
    """The study: ``payload`` (``report.json``), each simulated variant's arrays
    (:func:`~safeguard_nn.evaluation.evaluator.trajectory_arrays`), the reference runs', the
    scenario set."""

    payload: dict[str, Any]
    arrays: dict[str, Arrays]
    reference: Arrays
    scenarios: ScenarioSet


def variant_list(vehicle: str, checkpoint_moving: str | None) -> list[Variant]:
    """The variants (module docstring; the tanh row's ``saturation.a`` is added by the search)."""
    if vehicle == "otter":
        paper = ("safeguard=paper", "checkpoint=pretrained/paper_otter.ckpt")
        default: tuple[str, ...] = ("checkpoint=pretrained/otter.ckpt",)
        rows = [Variant("paper", "paper law", paper), Variant("otter", "Otter safeguard", default)]
    else:
        default = ("saturation=tanh", "saturation.a=3.0", "checkpoint=null")
        rows = [Variant("paper", "paper law", default)]
    rows.append(Variant("colreg", "COLREG side", (*default, "safeguard.side=colreg")))
    if vehicle == "otter":  # the filter is the Otter's default: the row without it
        off = (*default, "safeguard.velocity_obstacle=false")
        rows.append(Variant("no_vo", "without the velocity-obstacle filter", off))
    else:
        on = (*default, "safeguard.velocity_obstacle=true")
        rows.append(Variant("vo", "velocity obstacle", on))
        both = (*on, "safeguard.side=colreg")
        rows.append(Variant("vo_colreg", "velocity obstacle, COLREG side", both))
    rows.append(Variant("tanh", "best safe tanh", ("saturation=tanh", "checkpoint=null")))
    if checkpoint_moving:
        learned = (f"checkpoint={checkpoint_moving}", "saturation.inputs=moving")
        rows.append(Variant("learned", "learned (moving)", learned))
    rows.append(Variant("sbmpc", "SB-MPC", ("guidance=sbmpc", "checkpoint=null")))
    return rows


def without_targets(sc: ScenarioSet) -> ScenarioSet:
    """``sc`` with its targets replaced by one static disc (radius 1 m) :data:`FAR_M` behind
    each start: the reference run (the safeguard never acts, the law is the static one)."""
    back = sc.start - FAR_M * torch.stack((torch.cos(sc.heading), torch.sin(sc.heading)), -1)
    obs = torch.cat((back, torch.ones_like(back[:, :1])), -1).unsqueeze(1)
    zero = torch.zeros_like(obs[..., :2])
    return replace(sc, name=f"{sc.name}_no_targets", obstacles=obs, obstacle_velocity=zero)


def simulate(cfg: EvaluateConfig, sc: ScenarioSet) -> Arrays:
    """The configured variant on ``sc``: the arrays of ``trajectories.npz`` (scenario-first)."""
    sat, _ = build_variant(cfg)
    setup = build_setup(cfg, scenarios=sc, saturation=sat)
    with torch.no_grad():
        traj = run_setup(setup).to(HOST)
    return trajectory_arrays(traj, setup.scenarios.to(device=HOST), str(cfg.vehicle.name))


@dataclass(frozen=True)
class _Context:
    """What every run of a study shares: base overrides, set, reference, targets, situations."""

    base: tuple[str, ...]
    sc: ScenarioSet
    reference: Arrays
    targets: tuple[int, ...]
    situation: np.ndarray

    def config(self, extra: Sequence[str]) -> EvaluateConfig:
        return to_typed(compose("evaluate", [*self.base, *extra]), EvaluateConfig)

    def rows(self, overrides: Sequence[str]) -> tuple[Arrays, list[dict[str, Any]]]:
        arr = simulate(self.config(overrides), self.sc)
        return arr, case_rows(arr, self.reference, self.targets, self.situation)


def _best_tanh(ctx: _Context, s: ImazuSettings, v: Variant) -> dict[str, Any]:
    """:func:`search_tanh` of the ``tanh`` variant ``v``, with the safeguard's speed floor."""

    def run(a: float) -> tuple[int, float]:
        r = ctx.rows((*v.overrides, f"saturation.a={a}"))[1]
        return sum(x["collision"] for x in r), min(x["min_clearance_m"] for x in r)

    search = search_tanh(run, *s.a_bracket_m, s.a_tol_m)
    floor = a_min_time(ctx.config(v.overrides)) * float(ctx.sc.speed.min())
    return {**search, "floor_m": floor, "bracket_m": list(s.a_bracket_m), "tol_m": s.a_tol_m}


def _setup(s: ImazuSettings) -> tuple[list[str], dict[str, Any]]:
    """Base overrides of every run and the scaling / horizon / cases meta."""
    base = [f"vehicle={s.vehicle}", "scenario=imazu"]
    probe = to_typed(compose("evaluate", [*base, *s.overrides]), EvaluateConfig)
    sc = probe.scenario
    assert isinstance(sc, ImazuScenario)  # scenario=imazu
    scale = ImazuScale(float(sc.own_speed_mps), float(sc.length_scale), float(sc.target_radius_m))
    cases = select_cases(imazu_cases(sc), None if s.cases is None else list(s.cases))
    horizon = imazu_horizon_s(cases, scale)
    step = float(s.step_s if s.step_s is not None else probe.vehicle.rk4_step_s)
    samples = round(horizon / step) + 1
    base += [f"scenario.cases=[{','.join(c.name for c in cases)}]", f"sim.horizon_s={horizon}"]
    base += [f"sim.step_s={step}", f"sim.samples={samples}", f"sim.compile={s.compile}".lower()]
    base += ["logger.tensorboard=false", "logger.progress=false", *s.overrides]
    own = cases[0].own_ship.speed_mps
    info = [
        {"name": c.name, "type": c.type, "targets": len(c.target_ships)}
        | {"t_end_s": scaled_t_end_s(c, scale)}
        for c in cases
    ]
    scaling = asdict(scale) | {"radius_m": scale.radius_m, "speed_scale": scale.speed_scale(own)}
    scaling |= {"time_scale": scale.time_scale(own), "target_course": str(sc.target_course)}
    meta = {"vehicle": s.vehicle, "cases": info, "horizon_s": horizon, "step_s": step}
    meta |= {"samples": samples, "scaling": scaling, "base_overrides": base}
    meta["collision"] = f"min over samples of |p - c_k(t)| - r_k < -{ENTRY_TOLERANCE_M:g} m"
    return base, meta


def imazu_study(s: ImazuSettings) -> ImazuResult:
    """Run the study (module docstring); nothing is written (:func:`save_study` does)."""
    t0 = time.perf_counter()
    base, meta = _setup(s)
    ckpt = s.checkpoint_moving or (MOVING_CHECKPOINT if s.vehicle == "otter" else None)
    notes = []
    if not ckpt or not Path(ckpt).is_file():
        why = f"{ckpt} does not exist" if ckpt else "no checkpoint_moving given"
        notes.append(f"learned (moving): skipped, {why}")
        ckpt = None
    variants = variant_list(s.vehicle, ckpt)
    default = "otter" if s.vehicle == "otter" else "paper"
    cfg = to_typed(
        compose("evaluate", [*base, *next(v for v in variants if v.key == default).overrides]),
        EvaluateConfig,
    )
    sc = build_scenarios(cfg).to(torch.float64)
    situation = classify(sc.start, sc.heading, sc.speed, sc.obstacles, sc.obstacle_velocity)
    factor = math.cos(tracking_error(cfg))
    slower = slower_obstacles(sc, factor).tolist()
    disjoint = disjoint_discs(sc, float(meta["horizon_s"])).tolist()
    if s.vehicle == "otter":  # the oracle against the moving discs (scoring.avoidability)
        avoidable = avoidability_section(cfg, sc, float(meta["step_s"]))[1].avoidable.tolist()
    else:  # the unicycle's: straight and two-leg escapes, exact closest approaches
        avoidable = unicycle_avoidability(sc, float(meta["horizon_s"])).avoidable.tolist()
    log.info("reference runs (targets removed) on %d cases", len(sc))
    reference = simulate(cfg, without_targets(sc))
    targets = tuple(c["targets"] for c in meta["cases"])
    ctx = _Context(tuple(base), sc, reference, targets, situation.numpy())
    arrays, rows, described, search = {}, {}, [], {}
    for v in variants:
        overrides = v.overrides
        if v.key == "tanh":
            search = _best_tanh(ctx, s, v)
            overrides = (*overrides, f"saturation.a={search['a_m']}")
        log.info("%s: %s", v.label, " ".join(overrides))
        arrays[v.key], rows[v.key] = ctx.rows(overrides)
        described.append({"key": v.key, "label": v.label, "overrides": list(overrides)})
    ref_length = lengths(reference["p"])[:, -1]
    ref_eps = np.abs(reference["eps"][..., 1]).max(axis=1)
    cases = [
        info
        | {"slower": bool(slower[i]), "disjoint": bool(disjoint[i])}
        | {"avoidable": None if avoidable is None else bool(avoidable[i])}
        | {"reference": {"path_m": float(ref_length[i]), "max_cross_track_m": float(ref_eps[i])}}
        | {"rows": {k: r[i] for k, r in rows.items()}}
        for i, info in enumerate(meta.pop("cases"))
    ]
    hold = [c["slower"] and c["disjoint"] for c in cases]
    meta |= {"default_variant": default, "slower_factor": factor, "notes": notes}
    meta |= {"machine": machine(), "wall_s": time.perf_counter() - t0}
    payload = {"meta": meta, "variants": described, "best_safe_tanh": search, "cases": cases}
    payload["totals"] = {k: totals(r, hold, avoidable) for k, r in rows.items()}
    return ImazuResult(payload, arrays, reference, sc)


@dataclass
class ImazuOptions:
    """The command line's options (``key=value``; ``--help``)."""

    vehicle: str = option("otter", "the own ship", VEHICLES)
    out: str = option("outputs/imazu", "output folder")
    checkpoint_moving: str | None = option(None, f"moving-input network ({MOVING_CHECKPOINT})")
    cases: list[str] | None = option(
        None, "Imazu case names, e.g. [imazu01,imazu05] (null: all 22)"
    )
    quick: bool = option(False, f"{', '.join(QUICK_CASES)}, bisection tolerance 1 m")
    step: float | None = option(None, "rk4 step [s] (null: the vehicle's)")
    compile: bool = option(True, "sim.compile")
    threads: int = option(1, "torch threads")


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: see the module docstring and docs/imazu.md."""
    args, overrides = parse_options(
        ImazuOptions, argv, "python -m safeguard_nn.studies.imazu", (__doc__ or "").splitlines()[0]
    )
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    torch.set_num_threads(max(1, args.threads))
    s = ImazuSettings(
        vehicle=args.vehicle,
        cases=tuple(args.cases) if args.cases else (QUICK_CASES if args.quick else None),
        checkpoint_moving=args.checkpoint_moving,
        a_tol_m=1.0 if args.quick else 0.05,
        step_s=args.step,
        compile=args.compile,
        overrides=tuple(overrides),
    )
    result = imazu_study(s)
    given = sys.argv[1:] if argv is None else list(argv)
    result.payload["meta"]["command"] = ["python", "-m", "safeguard_nn.studies.imazu", *given]
    files = save_study(result, args.out)
    md = files["report.md"].absolute()
    sys.stdout.write(
        files_summary(list(files.values()), f"{md} (the tables), imazu.png, imazu_sbmpc.png")
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
