"""One episode per sub-environment of a vector env under a policy: entries, clearance, returns.

Used by the PPO example (:mod:`safeguard_nn.gym.ppo`) and by the safety filter's test of a
random policy (tests/test_safety_filter.py). As a command, the measurement of docs/gym.md:

    python -m safeguard_nn.gym.rollout vehicle=unicycle episodes=1000 horizon_s=20

runs the uniformly random policy on ``episodes`` random encounters (``scenario.seed``
``--seed``) in one batch, without and with the safety filter, and writes both reports as JSON
(``out``, default: standard output). ``held=true`` adds the comparison with κ applied once per
control step and held (:mod:`safeguard_nn.gym.held`).
"""

from __future__ import annotations

import json
import logging
import math
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from safeguard_nn.common.files import atomic_write_text
from safeguard_nn.common.options import option, parse_options
from safeguard_nn.errors import ConfigError
from safeguard_nn.gym.held import held_filter
from safeguard_nn.gym.safety import VectorSafetyFilter, core_of, filter_saturation
from safeguard_nn.gym.vector import (
    EncounterVectorEnv,
    OtterEncounterVectorEnv,
    UnicycleEncounterVectorEnv,
)

__all__ = ["main", "measure", "rollout", "uniform_policy", "zero_policy"]

log = logging.getLogger(__name__)


def uniform_policy(seed: int) -> Callable[[np.ndarray], np.ndarray]:
    """The uniformly random policy: every action drawn from U(−1, 1), one generator."""
    rng = np.random.default_rng(seed)

    def policy(obs: np.ndarray) -> np.ndarray:
        return rng.uniform(-1.0, 1.0, size=(obs.shape[0], 1)).astype(np.float32)

    return policy


def rollout(
    env: EncounterVectorEnv | VectorSafetyFilter,
    policy: Callable[..., Any],
    seed: int = 0,
    with_info: bool = False,
) -> dict[str, Any]:
    """One episode on each sub-environment (encounter i in slot i) under ``policy(obs) ->
    actions`` (``policy(obs, info)`` with ``with_info``): entries
    (:func:`~safeguard_nn.geometry.obstacles.entered` on the clearance at every rk4 step, true
    radii), the smallest clearance [m], the mean return, the episodes in which the filter
    changed the command and those that came within 1 m of an obstacle."""
    n = env.num_envs
    size = core_of(env).world.size
    obs, info = env.reset(seed=seed, options={"encounters": np.arange(n) % size})
    done = np.zeros(n, dtype=bool)
    hit, acted = np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
    low, ret = np.full(n, math.inf), np.zeros(n)
    while not done.all():
        actions = policy(obs, info) if with_info else policy(obs)
        obs, reward, terminated, truncated, info = env.step(actions)
        live = ~done
        hit |= live & info["entered"]
        acted |= live & (info["filtered"] > 1e-9)
        low = np.where(live, np.minimum(low, info["clearance_m"]), low)
        ret += np.where(live, reward, 0.0)
        done |= terminated | truncated
    return {
        "episodes": n,
        "entries": int(hit.sum()),
        "min_clearance_m": float(low.min()),
        "mean_return": float(ret.mean()),
        "min_return": float(ret.min()),
        "filter_acted_episodes": int(acted.sum()),
        "within_1m_episodes": int((low < 1.0).sum()),
    }


def zero_policy(obs: np.ndarray) -> np.ndarray:
    """The zero action: the LOS course itself (offset mode)."""
    return np.zeros((obs.shape[0], 1), dtype=np.float32)


def measure(
    vehicle: str = "unicycle",
    episodes: int = 1000,
    seed: int = 1,
    policy_seed: int = 0,
    horizon_s: float = 20.0,
    a: float | None = None,
    checkpoint: str | None = None,
    max_offset_rad: float = math.pi / 2,
    policy: str = "uniform",
    overrides: Sequence[str] = (),
    held: bool = False,
) -> dict[str, Any]:
    """A policy (``"uniform"`` random or ``"zero"``) on ``episodes`` random encounters
    (``scenario.seed`` ``seed``), without and with the safety filter; with ``held`` (unicycle,
    tanh) also with κ applied once per control step and held
    (:func:`~safeguard_nn.gym.held.held_filter`), under ``"filtered_once_per_step"``."""
    cls = UnicycleEncounterVectorEnv if vehicle == "unicycle" else OtterEncounterVectorEnv
    start = time.perf_counter()

    def build(**options: Any) -> EncounterVectorEnv:
        """The batch of ``episodes`` encounters, one per slot."""
        return cls(
            num_envs=episodes,
            count=episodes,
            seed=seed,
            overrides=[f"sim.horizon_s={horizon_s}", *overrides],
            **options,
        )

    env = build(max_offset_rad=max_offset_rad)

    def make() -> Callable[[np.ndarray], np.ndarray]:
        return zero_policy if policy == "zero" else uniform_policy(policy_seed)

    unfiltered = rollout(env, make(), policy_seed)
    safe = VectorSafetyFilter(env, a=a, checkpoint=checkpoint)
    filtered = rollout(safe, make(), policy_seed)
    once: dict[str, Any] | None = None
    if held:
        if vehicle != "unicycle" or checkpoint is not None:
            raise ConfigError("held=true compares the unicycle under tanh only")
        course_env = build(action="course")
        sat = filter_saturation(core_of(course_env).world, "tanh", a)
        chooser = held_filter(make(), sat, max_offset_rad)
        once = rollout(course_env, chooser, policy_seed, with_info=True)
    described = "zero offset" if policy == "zero" else f"uniform on [-1, 1], seed {policy_seed}"
    return {
        "vehicle": vehicle,
        "encounters": f"random_encounters count={episodes} seed={seed}",
        "horizon_s": horizon_s,
        "policy": described,
        "max_offset_deg": math.degrees(max_offset_rad),
        "overrides": list(overrides),
        "saturation": checkpoint if checkpoint else f"tanh a={a if a is not None else 'config'}",
        "unfiltered": unfiltered,
        "filtered": filtered,
        **({} if once is None else {"filtered_once_per_step": once}),
        "wall_s": round(time.perf_counter() - start, 1),
    }


@dataclass
class RolloutOptions:
    """The command line's options (``key=value``; ``--help``)."""

    vehicle: str = option("unicycle", "the own ship", ("unicycle", "otter"))
    episodes: int = option(1000, "encounters")
    seed: int = option(1, "scenario.seed of the encounters")
    policy: str = option("uniform", "the offset policy", ("uniform", "zero"))
    policy_seed: int = option(0, "the policy's seed")
    horizon_s: float = option(20.0, "episode horizon [s]")
    max_offset_deg: float = option(90.0, "largest offset [deg]")
    a: float | None = option(None, "tanh's a [m] (null: 3)")
    checkpoint: str | None = option(None, "a checkpoint's sigma_phi instead")
    held: bool = option(False, "also: kappa once per control step, held")
    threads: int = option(1, "torch threads")
    out: str | None = option(None, "JSON report (null: standard output)")


def main(argv: Sequence[str] | None = None) -> int:
    """Command line of :func:`measure` (``--help``)."""
    args, overrides = parse_options(
        RolloutOptions,
        argv,
        "python -m safeguard_nn.gym.rollout",
        "The safety filter measured on random encounters (docs/gym.md).",
        "the environments' conf/train.yaml",
    )
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    torch.set_num_threads(max(1, args.threads))
    report = measure(
        args.vehicle,
        args.episodes,
        args.seed,
        args.policy_seed,
        args.horizon_s,
        args.a,
        args.checkpoint,
        math.radians(args.max_offset_deg),
        args.policy,
        overrides,
        args.held,
    )
    text = json.dumps(report, indent=2) + "\n"
    if args.out:
        atomic_write_text(args.out, text)
        log.info("report: %s", args.out)
    else:
        sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
