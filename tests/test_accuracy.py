"""The default solver settings agree with the reference solution of issue 6.

The defaults (``conf/solver/rk4.yaml``: rk4, step 0.1 s, 90 s horizon, float64) are compared at
every output time with torchdiffeq dopri5 at rtol = atol = 1e-9 (float64), the reference the
issue names, on four paper training scenarios — two of them exactly head-on (East = 0 m) — for
the composed defaults (``safeguard=otter`` with the shipped ``pretrained/otter.ckpt``, issue 33)
and for the paper's law (``safeguard=paper`` with ``pretrained/paper_otter.ckpt``, and a tanh
a = 6 m under it: the slow tier, each its own compiled stage; the suite's budget, issue 28).

The head-on starts are the hard case: the evasion side is decided on sgn's switching surface.
With the paper's sgn (``guidance.side_tolerance=0``) integrator-stage noise of ~1e-6 flips the
side inside the first steps, the solution is only first-order in h there (0.1 m error at
h = 0.1 s) and the adaptive reference stalls; the tie band δ = 1e-4 removes that for the
nominal side. The Otter safeguard takes the side from the vessel's course over ground, which
first swings against a yaw moment (non-minimum-phase sway): with δ = 1e-4 that swing flipped
the side, the rk4 and a fine rk4 evaded to opposite sides (33.6 m apart) and dopri5 did not
finish in 600 s; the starboard band (``safeguard.starboard_band_deg=1``, issue 33) decides the
side once (docs/decisions.md and docs/benchmarks.md).

The defaults run the fused integrator (``sim.engine=fused``: rk4 with AOTInductor-compiled
stages); the reference runs torchdiffeq, uncompiled (compiling dopri5 would not pay off here).
"""

from __future__ import annotations

from functools import cache
from pathlib import Path

import pytest
import torch
from torch import Tensor

from safeguard_nn.assembly.build import build_scenarios, build_setup
from safeguard_nn.saturation.checkpoint import load_saturation
from safeguard_nn.saturation.laws import Saturation, TanhSaturation
from safeguard_nn.scenarios.sets import ScenarioSet
from safeguard_nn.sim.solve import run_setup
from tests.hydra_config import compose_config

ROOT = Path(__file__).resolve().parents[1]
#: The shipped model of each safeguard.
CHECKPOINTS = {
    "otter": ROOT / "pretrained" / "otter.ckpt",
    "paper": ROOT / "pretrained" / "paper_otter.ckpt",
}
#: Paper training scenarios (index = 9·i_force + i_start; East = −8 + 2·i_start):
#: (100 N, −4 m), (200 N, 0 m: head-on), (275 N, 0 m: head-on), (300 N, +4 m).
SCENARIOS = (2, 40, 67, 78)
#: dopri5 tolerances of the reference (issue 6).
REFERENCE_TOL = 1e-9
TOLERANCE_M = 0.01


@cache
def _paper_set() -> ScenarioSet:
    return build_scenarios(compose_config("train"))


def positions(sat: Saturation, idx: tuple[int, ...], reference: bool, safeguard: str) -> Tensor:
    """NED positions (N, S, 2) on scenarios ``idx``: the defaults, or the dopri5 reference."""
    overrides = ["logger=none", f"safeguard={safeguard}"]
    if reference:
        tol = f"{REFERENCE_TOL:g}"
        overrides += ["solver=dopri5", f"sim.rtol={tol}", f"sim.atol={tol}", "sim.compile=false"]
    cfg = compose_config("train", overrides)
    assert cfg.sim.dtype == "float64"
    assert cfg.sim.method == ("dopri5" if reference else "rk4")
    setup = build_setup(cfg, scenarios=_paper_set().subset(idx), saturation=sat)
    assert (setup.fused is None) == reference  # the defaults run the fused integrator
    with torch.no_grad():
        return run_setup(setup).p


@cache
def default_and_reference(which: str) -> tuple[Tensor, Tensor]:
    """Positions (default, reference) on :data:`SCENARIOS` for one law: ``otter`` (the
    composed defaults), ``paper`` or ``tanh_a6`` (the paper's safeguard)."""
    safeguard = "otter" if which == "otter" else "paper"
    sat: Saturation = (
        TanhSaturation(6.0) if which == "tanh_a6" else load_saturation(CHECKPOINTS[which])
    )
    if which == "otter":
        assert compose_config("train").safeguard.side == "course"  # the composed defaults
    return (
        positions(sat, SCENARIOS, False, safeguard),
        positions(sat, SCENARIOS, True, safeguard),
    )


def test_default_horizon_and_step() -> None:
    cfg = compose_config("train")
    assert float(cfg.sim.horizon_s) == 90.0
    assert float(cfg.sim.step_s) == 0.1


@pytest.mark.parametrize(
    "which",
    [
        pytest.param("tanh_a6", marks=pytest.mark.slow),  # a second law, its own compiled stage
        "otter",  # the composed defaults
        pytest.param("paper", marks=pytest.mark.slow),  # issue 6's problem, its own stage
    ],
)
def test_default_solver_within_1cm_of_reference(which: str) -> None:
    p, ref = default_and_reference(which)
    err = torch.linalg.vector_norm(p - ref, dim=-1).max(dim=0).values
    assert bool((err <= TOLERANCE_M).all()), f"{which}: position errors {err.tolist()} m"


@pytest.mark.parametrize(
    ("which", "sign"), [pytest.param("paper", -1.0, marks=pytest.mark.slow), ("otter", 1.0)]
)
def test_head_on_starts_evade_to_the_documented_side(which: str, sign: float) -> None:
    """Both solutions of the head-on starts pass the obstacle on the side their law documents
    for a tie: the paper's sgn(0) = 1 to port (West, heading North), the Otter safeguard's
    starboard band to starboard (East)."""
    p_all, ref_all = default_and_reference(which)
    north_obstacle = 20.0
    for j in (1, 2):
        for traj in (p_all[:, j], ref_all[:, j]):
            k = int(torch.argmin((traj[:, 0] - north_obstacle).abs()))
            east = float(traj[k, 1])
            assert sign * east > 1.0, f"{which}: East at the obstacle: {east:.2f} m"
