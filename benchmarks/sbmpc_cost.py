"""The cost of one SB-MPC decision against one evaluation of the closed-form law (15)
(docs/benchmarks.md, "SB-MPC"; issue 31).

On the 22 Imazu cases at t = 0 (``scenario=imazu``, one batch): ``law`` times the default
guidance law (LOS + κ + the shipped network σ, and on the Otter the velocity-obstacle filter,
its default; ``law_without_filter_s`` without it) at the 22 states — what a boat running the
learned guidance computes per control step; ``sbmpc`` times
:func:`safeguard_nn.sim.sbmpc.decide` at the same states — every behaviour (13 offsets × 3
speed factors) simulated over the 30 s horizon on the vehicle's own closed loop (rk4,
0.1 s) and scored. Medians of ``--repeats`` after a warm-up, on ``--threads`` threads; and
``prediction_error_m``: how far the prediction at its step is from rk4 at 0.02 s.

Usage::

    python benchmarks/sbmpc_cost.py [--vehicle otter|unicycle] [--repeats 5] [--json]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from collections.abc import Callable
from typing import Any

import torch

from safeguard_nn.assembly.build import build_setup
from safeguard_nn.config.composition import compose, to_typed
from safeguard_nn.config.schema import EvaluateConfig
from safeguard_nn.sim.sbmpc import behaviour_states, decide
from safeguard_nn.sim.solve import integrate


def _config(vehicle: str, extra: list[str]) -> EvaluateConfig:
    base = [f"vehicle={vehicle}", "scenario=imazu", "sim.horizon_s=50", "sim.samples=501"]
    base += ["sim.compile=false", "logger.tensorboard=false", *extra]
    if vehicle == "unicycle":
        base.append("checkpoint=null")
    return to_typed(compose("evaluate", base), EvaluateConfig)


def _median_s(fn: Callable[[], Any], repeats: int) -> float:
    fn()  # warm-up
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def prediction_error(vehicle: str, steps: tuple[float, ...] = (0.25, 0.1)) -> dict[str, float]:
    """Worst predicted-position error [m] over the horizon of every behaviour on imazu01, 02,
    05 and 12 at each prediction step, against rk4 at 0.02 s (the step's accuracy)."""
    cases = "scenario.cases=[imazu01,imazu02,imazu05,imazu12]"
    setup = build_setup(_config(vehicle, ["guidance=sbmpc", cases]))
    assert setup.controller is not None
    loop: Any = setup.system
    x = behaviour_states(loop, setup.controller, setup.x0)[0]
    t = torch.linspace(0.0, setup.controller.horizon_s, 61, dtype=x.dtype)
    with torch.no_grad():
        at = {
            h: loop.position_velocity(integrate(loop, x, t, "rk4", {"step_size": h}))[0]
            for h in (*steps, 0.02)
        }
    return {f"{h:g}": float((at[h] - at[0.02]).norm(dim=-1).max()) for h in steps}


def measure(vehicle: str, repeats: int) -> dict[str, Any]:
    """Median wall times [s] of one law evaluation and one SB-MPC decision on the 22 cases."""
    law = build_setup(_config(vehicle, []))
    bare = build_setup(_config(vehicle, ["safeguard.velocity_obstacle=false"]))
    mpc = build_setup(_config(vehicle, ["guidance=sbmpc"]))
    assert mpc.controller is not None
    params, system = mpc.controller, mpc.system
    zero = torch.zeros(mpc.x0.shape[0], dtype=mpc.x0.dtype)
    guide = getattr(law.system, "guide")  # noqa: B009 - both closed loops have guide(x)

    def one_law() -> None:
        with torch.no_grad():
            guide(law.x0)

    def one_bare() -> None:  # the law without the velocity-obstacle filter
        with torch.no_grad():
            getattr(bare.system, "guide")(bare.x0)  # noqa: B009

    def one_decision() -> None:
        decide(system, params, mpc.x0, 0.0, zero, zero + 1, integrate)  # type: ignore[arg-type]

    law_s, mpc_s = _median_s(one_law, repeats), _median_s(one_decision, repeats)
    bare_s = _median_s(one_bare, repeats)
    behaviours = len(params.course_offsets_rad) * len(params.speed_factors)
    return {
        "vehicle": vehicle,
        "scenarios": int(mpc.x0.shape[0]),
        "behaviours": behaviours,
        "prediction_steps": params.prediction_samples,
        "law_s": law_s,
        "law_without_filter_s": bare_s,
        "decision_s": mpc_s,
        "ratio": mpc_s / law_s,
        "decision_per_scenario_s": mpc_s / mpc.x0.shape[0],
        "prediction_error_m": prediction_error(vehicle),
        "threads": torch.get_num_threads(),
        "torch": torch.__version__,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--vehicle", default="otter", choices=("otter", "unicycle"))
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    out = measure(args.vehicle, args.repeats)
    if args.json:
        sys.stdout.write(json.dumps(out, indent=1) + "\n")
    else:
        sys.stdout.write(
            f"{out['vehicle']}: law {out['law_s'] * 1e3:.2f} ms, SB-MPC decision "
            f"{out['decision_s']:.3f} s ({out['ratio']:.0f}x) on {out['scenarios']} scenarios\n"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
