"""The default solver settings agree with a fine reference solution (issue 6).

The defaults (``conf/solver/rk4.yaml``: rk4, step 0.1 s, 90 s horizon, float64) are compared with
rk4 at a quarter of the step (:data:`REFERENCE_STEP_S` = 0.025 s) on a few non-head-on paper
training scenarios, for a tanh saturation (a = 6) and for the shipped network
(``pretrained/paper_otter.ckpt``). The reference is rk4 and not dopri5 at rtol = atol = 1e-9
because the latter does not finish in minutes here (it crawls on the head-on starts, see
docs/benchmarks.md), and h = 0.025 s rather than 0.0125 s keeps the test near a minute on one
core; rk4's global error scales as h⁴, so the reference's own error is (0.1 / 0.025)⁴ = 256
times smaller than the error being checked.

``sim.compile=false`` keeps the test fast: compilation does not change the arithmetic.
"""

from __future__ import annotations

from functools import cache
from pathlib import Path

import pytest
import torch
from torch import Tensor

from safeguard_nn.builders import build_scenarios, build_setup
from safeguard_nn.checkpoint import load_saturation
from safeguard_nn.saturation import Saturation, TanhSaturation
from safeguard_nn.scenarios import ScenarioSet
from safeguard_nn.training import run_setup
from tests.hydra_config import compose_config

ROOT = Path(__file__).resolve().parents[1]
CHECKPOINT = ROOT / "pretrained" / "paper_otter.ckpt"
#: Reference step [s] of rk4 (the default is 0.1 s).
REFERENCE_STEP_S = 0.025
#: Non-head-on paper training scenarios (index = 9·i_force + i_start; East = −8 + 2·i_start).
SCENARIOS = (2, 30, 50, 78)  # (100 N, −4 m), (175 N, −2 m), (225 N, +2 m), (300 N, +4 m)
#: An exactly head-on start (East = 0 m) at 200 N.
HEAD_ON = 9 * 4 + 4
TOLERANCE_M = 0.01


@cache
def _paper_set() -> ScenarioSet:
    return build_scenarios(compose_config("train"))


def positions(sat: Saturation, idx: tuple[int, ...], step_s: float | None) -> Tensor:
    """NED positions (N, S, 2) of the default config on scenarios ``idx`` (``step_s``: override)."""
    overrides = ["sim.compile=false", "logger=none"]
    if step_s is not None:
        overrides.append(f"sim.step_s={step_s}")
    cfg = compose_config("train", overrides)
    assert cfg.sim.method == "rk4" and cfg.sim.dtype == "float64"
    setup = build_setup(cfg, scenarios=_paper_set().subset(idx), saturation=sat)
    with torch.no_grad():
        return run_setup(setup).p


@cache
def default_and_reference(which: str) -> tuple[Tensor, Tensor]:
    """Positions (default, reference) on ``SCENARIOS + (HEAD_ON,)`` for one saturation."""
    sat: Saturation = TanhSaturation(6.0) if which == "tanh_a6" else load_saturation(CHECKPOINT)
    idx = (*SCENARIOS, HEAD_ON)
    return positions(sat, idx, None), positions(sat, idx, REFERENCE_STEP_S)


def test_default_horizon_and_step() -> None:
    cfg = compose_config("train")
    assert float(cfg.sim.horizon_s) == 90.0
    assert float(cfg.sim.step_s) == 0.1


@pytest.mark.parametrize("which", ["tanh_a6", "pretrained"])
def test_default_solver_within_1cm_of_reference(which: str) -> None:
    p, ref = default_and_reference(which)
    n = len(SCENARIOS)
    err = torch.linalg.vector_norm(p[:, :n] - ref[:, :n], dim=-1).max(dim=0).values
    assert bool((err <= TOLERANCE_M).all()), f"{which}: position errors {err.tolist()} m"


def test_head_on_start_is_sensitive_but_evades_to_the_same_side() -> None:
    """East = 0 m: the barrier's side choice sits on sgn's discontinuity.

    The step size changes the trajectory by more than 1 cm there, but both step sizes pass the
    obstacle on the same side (port, i.e. West, for a vessel heading North).
    """
    p_all, ref_all = default_and_reference("tanh_a6")
    p, ref = p_all[:, -1], ref_all[:, -1]
    err = float(torch.linalg.vector_norm(p - ref, dim=-1).max())
    assert err > TOLERANCE_M
    north_obstacle = 20.0
    for traj in (p, ref):
        k = int(torch.argmin((traj[:, 0] - north_obstacle).abs()))
        assert float(traj[k, 1]) < -1.0, f"East at the obstacle: {float(traj[k, 1]):.2f} m"
