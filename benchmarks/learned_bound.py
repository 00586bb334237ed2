"""How far below the best tanh(B/a) can σ_φ get on the Fig. 5–6 sets under the Otter safeguard?

Issue 17, point 5 (docs/otter_safety.md, "The learned advantage: a measured ceiling"). The
network is trained *on the evaluation set itself* (the nine starts at ``--speed``), the set it
is then scored on, so its result bounds what the same network and optimiser can reach there
when trained on any other set. It is compared with the best tanh(B/a) under the same safeguard
(speed floor included), found by a fine scan of a rather than the comparison's ten values::

    python benchmarks/learned_bound.py --speed 3.5                # Adam from the default init
    python benchmarks/learned_bound.py --speed 3.5 --init floor   # start at the floor law
    python benchmarks/learned_bound.py --speed 3.5 --init floor --membership-temperature 0.05

``--init floor``: the output layer's weights × 0.1 and its bias −4, so a_φ starts within 2 % of
(a_max − floor) above the floor: near the floor law, the best tanh at 3.5 m/s. The loss (25)–(28)
counts a sample only outside 𝒩 (eq. 19), an indicator whose jumps autograd does not see;
``--membership-temperature τ`` trains on the surrogate that weights every sample by
ς((σ − z_oᵀκ̄)/τ) instead (static obstacles only), and scores with the true loss. Adam with
the config's gradient clipping (``optim.grad_clip``, 1e5, on the surrogate's gradient too). The
best iterate by the true loss is kept (the loss of iterate k is that of the weights before step
k; ``last_evaluated_loss`` is iterate N − 1's, the final step's weights are not evaluated).
Prints one JSON object, the tanh scan included. One seed per call (``--seed``); the optimum is
local, so a result is the best found, not a proof of a bound.
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import sys
import time
from typing import Any

import torch

from safeguard_nn.assembly import build_setup
from safeguard_nn.assembly.build import (
    a_min_time,
    build_loss_weights,
    build_scenarios,
    tanh_saturation,
)
from safeguard_nn.config import TrainConfig, load_config
from safeguard_nn.geometry.plane import dot
from safeguard_nn.guidance.kappa import critical_obstacle
from safeguard_nn.saturation.laws import NeuralSaturation, Saturation
from safeguard_nn.scoring.loss import LossWeights, closed_loop_loss, sample_terms
from safeguard_nn.sim.setup import SimulationSetup
from safeguard_nn.sim.solve import run_setup
from safeguard_nn.studies.paper_comparison import (
    FLOOR_LAW_A_M,
    comparison_config,
    simulate_variant,
)


def surrogate_loss(
    setup: SimulationSetup, weights: LossWeights, temperature: float | None
) -> tuple[torch.Tensor, float]:
    """(loss to differentiate, the true total loss (28) of the same simulation)."""
    traj = run_setup(setup, constant_guidance=temperature is None)
    sc = setup.scenarios
    lb = closed_loop_loss(traj, weights, sc.obstacles)
    if temperature is None:
        return lb.total, float(lb.total.detach())
    obstacles = sc.obstacles.to(traj.p.dtype)
    p = traj.p[1:]
    _, z_o, _ = critical_obstacle(p, obstacles.expand(p.shape[0], *obstacles.shape))
    slack = traj.sigma[1:] - dot(z_o, traj.nominal_course[1:])  # eq. (19): 𝒩 where ≤ 0
    membership = torch.sigmoid(slack / temperature)  # ≈ 1 outside 𝒩
    cross_term, turn_term, _ = sample_terms(traj, weights)
    per_sample = cross_term + turn_term
    return (membership * per_sample).sum() + lb.entry.sum(), float(lb.total.detach())


def best_tanh(speed: float, steps: int) -> dict[str, Any]:
    """The lowest total loss of tanh(B/a) over a = floor law and floor·(1 + 0.05 k), k = 1…steps."""
    cfg = comparison_config(speed)
    sc = build_scenarios(cfg)
    floor = a_min_time(cfg) * float(sc.speed.min())
    rows = []
    for a in [FLOOR_LAW_A_M] + [floor * (1.0 + 0.05 * k) for k in range(1, steps + 1)]:
        row = simulate_variant(cfg, sc, tanh_saturation(cfg, a), f"tanh a={a:.3f}").row
        rows.append(
            {
                "a": a,
                "floor_law": a == FLOOR_LAW_A_M,
                "loss_total": row["loss_total"],
                "entered": row["entered"],
            }
        )
    safe = [r for r in rows if r["entered"] == 0]
    return {"floor_m": floor, "best": min(safe, key=lambda r: r["loss_total"]), "scan": rows}


def score(speed: float, sat: Saturation) -> dict[str, Any]:
    cfg = comparison_config(speed)
    row = simulate_variant(cfg, build_scenarios(cfg), sat, "learned").row
    return {"loss_total": row["loss_total"], "entered": row["entered"]}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--speed", type=float, default=3.5, help="steady surge speed [m/s]")
    parser.add_argument("--init", choices=("default", "floor"), default="default")
    parser.add_argument("--lr", type=float, default=0.01)
    parser.add_argument("--iterations", type=int, default=120)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--membership-temperature", type=float, default=None)
    parser.add_argument("--scan", type=int, default=30, help="tanh values above the floor")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    start = time.perf_counter()
    cfg = load_config(
        "train",
        ["scenario=paper_eval_3_5", f"scenario.speed_mps={args.speed}", f"seed={args.seed}"],
    )
    assert isinstance(cfg, TrainConfig)
    setup = build_setup(cfg)
    if setup.scenarios.velocity_if_moving is not None:
        raise SystemExit("learned_bound: static obstacles only (the surrogate's z_o)")
    sat = setup.saturation
    assert isinstance(sat, NeuralSaturation)
    if args.init == "floor":
        last = sat.net[-1]
        assert isinstance(last, torch.nn.Linear)
        with torch.no_grad():
            last.weight.mul_(0.1)
            last.bias.fill_(-4.0)
    weights = build_loss_weights(cfg)
    optimizer = torch.optim.Adam(sat.parameters(), lr=args.lr)
    clip = cfg.optim.grad_clip
    best, best_it, state, history = math.inf, 0, copy.deepcopy(sat.state_dict()), []
    for it in range(args.iterations):
        optimizer.zero_grad(set_to_none=True)
        loss, true_total = surrogate_loss(setup, weights, args.membership_temperature)
        history.append(true_total)
        if true_total < best:
            best, best_it, state = true_total, it, copy.deepcopy(sat.state_dict())
        loss.backward()
        if clip is not None:
            torch.nn.utils.clip_grad_norm_(sat.parameters(), float(clip))
        optimizer.step()
    sat.load_state_dict(state)
    tanh = best_tanh(args.speed, args.scan)
    learned = score(args.speed, sat)
    out = {
        "speed_mps": args.speed,
        "init": args.init,
        "lr": args.lr,
        "iterations": args.iterations,
        "seed": args.seed,
        "membership_temperature": args.membership_temperature,
        "grad_clip": clip,
        "first_loss": history[0],
        "last_evaluated_loss": history[-1],
        "best_iterate": best_it,
        "best_iterate_training_loss": best,
        "learned": learned,
        "best_tanh": tanh["best"],
        "floor_m": tanh["floor_m"],
        "ratio": None  # an entering network is not compared
        if learned["entered"]
        else learned["loss_total"] / tanh["best"]["loss_total"],
        "tanh_scan": tanh["scan"],
        "wall_s": time.perf_counter() - start,
    }
    json.dump(out, sys.stdout)
    sys.stdout.write("\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
