"""SB-MPC (``guidance=sbmpc``): the cost of Johansen, Perez & Cristofaro (2016) against the paper's
formulas written out by hand, the head-on it must take to starboard, the tie-break, the config.

Every encounter here is set up by hand in the documented encounter-file schema
(docs/encounters.md); the expected manoeuvre follows from COLREG Rule 14 and the geometry, not
from a run of the code.
"""

from __future__ import annotations

import math
from pathlib import Path as FilePath
from typing import Any

import pytest
import torch
from hydra_config import compose_config

from safeguard_nn.assembly.build import build_setup
from safeguard_nn.errors import ConfigError
from safeguard_nn.geometry.obstacles import clearance
from safeguard_nn.guidance.colreg import HEAD_ON, SAFE
from safeguard_nn.guidance.sbmpc import SbMpcParameters, behaviour_cost, behaviours
from safeguard_nn.sim.sbmpc import Decision, decide
from safeguard_nn.sim.setup import SimulationSetup
from safeguard_nn.sim.solve import integrate, run_setup

F64 = torch.float64
EAGER = ["checkpoint=null", "sim.compile=false", "logger.tensorboard=false", "guidance=sbmpc"]


def _encounters(folder: FilePath, obstacle: str) -> FilePath:
    """One encounter: North along the line through the origin at 2 m/s, the given obstacle."""
    text = f"""\
encounters:
  - start: [0.0, 0.0]
    speed: 2.0
    path: {{type: line, origin: [0.0, 0.0], heading_deg: 0.0}}
    obstacles: [{obstacle}]
"""
    path = folder / "encounters.yaml"
    path.write_text(text)
    return path


def _first_decision(setup: SimulationSetup) -> Decision:
    """SB-MPC's decision at t = 0 of a one-encounter setup (nominal behaviour before it)."""
    assert setup.controller is not None
    zero = torch.zeros(1, dtype=setup.x0.dtype)
    loop: Any = setup.system
    return decide(loop, setup.controller, setup.x0, 0.0, zero, zero + 1, integrate)


def test_cost_is_the_papers_formula_on_a_hand_case() -> None:
    """One behaviour, one target, three prediction samples, every term by hand (to 1e-9: the
    package's norm is smoothed at 0):
    H = max_τ [K|v − w|² τ^−p (d_safe/d)^q + κ μ] + k_P (1 − P) + k_χ χ² + k_ΔP |ΔP| + k_Δχ Δχ².

    Own ship at (0, 0), (1, 0), (2, 0) heading North at 1 m/s; the target (radius 1) at
    (3, 1), (3, 0.5), (3, 0.2) moving at w = (0, −0.5) m/s; d is the clearance to its disc,
    d_safe = 3 m, d_close = 15 m. The target is East, on the starboard side, in a head-on:
    μ = 1 at every sample.
    Catches: a wrong exponent, the time weight, the side test, the sign of the change cost.
    """
    params = SbMpcParameters(k_dchi_port=1.7)
    tau = torch.tensor([1.0, 2.0, 3.0], dtype=F64)
    pos = torch.tensor([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]], dtype=F64).view(3, 1, 1, 2)
    vel = torch.tensor([1.0, 0.0], dtype=F64).expand(3, 1, 1, 2)
    centres = torch.tensor([[3.0, 1.0], [3.0, 0.5], [3.0, 0.2]], dtype=F64)
    discs = torch.cat((centres, torch.full((3, 1), 1.0, dtype=F64)), -1).view(3, 1, 1, 3)
    w = torch.tensor([[[0.0, -0.5]]], dtype=F64)
    chi, factor = math.radians(-15.0), 0.5
    got = behaviour_cost(
        params,
        tau,
        pos,
        vel,
        discs,
        w,
        torch.tensor([[HEAD_ON]]),
        torch.tensor([chi], dtype=F64),
        torch.tensor([factor], dtype=F64),
        torch.tensor([math.radians(15.0)], dtype=F64),
        torch.tensor([1.0], dtype=F64),
    )
    closing = 0.5 * (1.0**2 + 0.5**2)  # K_coll |v − w|², v − w = (1, 0.5)
    hazards = []
    for k, (pn, cn, ce) in enumerate([(0.0, 3.0, 1.0), (1.0, 3.0, 0.5), (2.0, 3.0, 0.2)]):
        d = math.hypot(cn - pn, ce) - 1.0  # clearance to the disc of radius 1
        risk = (1.0 / (k + 1.0)) * (3.0 / d) ** 4 if d <= 3.0 else 0.0
        hazards.append(closing * risk + 3.0 * 1.0)  # κ μ, μ = 1 (starboard, head-on, close)
    deviation = 2.5 * (1 - factor) + 1.3 * chi**2
    change = 2.0 * abs(factor - 1.0) + 1.7 * (chi - math.radians(15.0)) ** 2  # a port change
    assert got.shape == (1, 1)
    assert float(got) == pytest.approx(max(hazards) + deviation + change, rel=1e-9)
    safe = behaviour_cost(
        params,
        tau,
        pos,
        vel,
        discs,
        w,
        torch.tensor([[SAFE]]),
        *(torch.tensor([v], dtype=F64) for v in (chi, factor, math.radians(15.0), 1.0)),
    )
    no_rule = [h - 3.0 for h in hazards]  # a situation without Rules 14-15: μ = 0
    assert float(safe) == pytest.approx(max(no_rule) + deviation + change, rel=1e-9)


def test_behaviours_list_the_preferred_first() -> None:
    """Ties go to the first listed: full speed, then the smaller offset, starboard first."""
    offsets, index = behaviours(SbMpcParameters())
    assert len(offsets) == 13 * 3
    first = [round(math.degrees(float(c))) for c in offsets[:5]]
    assert first == [0, 15, -15, 30, -30] and int(index[0]) == 0  # speed factor 1.0 first


def test_head_on_unicycle_turns_to_starboard_and_passes_port_to_port(tmp_path: FilePath) -> None:
    """North at 2 m/s; a vessel dead ahead 60 m away coming South at 2 m/s (Rule 14: both turn
    to starboard). SB-MPC's first evasive offset is to starboard, the vessel is on its port side
    when abeam (own ship East of it), and there is no entry.

    Catches: a flipped side convention in the offset or the COLREG term, a collision."""
    enc = _encounters(tmp_path, "{center: [60.0, 0.0], radius: 5.0, velocity: [-2.0, 0.0]}")
    args = [*EAGER, "vehicle=unicycle", "scenario=file", f"scenario.path={enc}"]
    args += ["sim.horizon_s=24.0", "sim.samples=241", "sim.step_s=0.1"]
    setup = build_setup(compose_config("evaluate", args))
    with torch.no_grad():
        traj = run_setup(setup)
    sc = setup.scenarios
    clear = clearance(traj.p, sc.obstacles, sc.obstacle_velocity, setup.t)[:, 0]
    assert float(clear.min()) > 0.0
    offset = traj.diagnostics["course_offset"][:, 0]
    turned = offset[offset != 0]
    assert len(turned) > 0 and float(turned[0]) > 0  # the first offset is to starboard
    centre_n = 60.0 - 2.0 * setup.t
    abeam = int((traj.p[:, 0, 0] - centre_n).abs().argmin())
    assert 0 < abeam < len(setup.t) - 1
    assert float(traj.p[abeam, 0, 1]) > 5.0  # East of the vessel: it passes on own port side


def test_head_on_otter_decides_starboard(tmp_path: FilePath) -> None:
    """The same head-on for the Otter (6-DOF model, autopilot): the first decision, whose
    prediction runs every behaviour on the Otter's own closed loop, is a starboard offset at
    full or reduced speed. Catches: a prediction that ignores the behaviour, a port choice."""
    enc = _encounters(tmp_path, "{center: [40.0, 0.0], radius: 5.0, velocity: [-2.0, 0.0]}")
    args = [*EAGER, "vehicle=otter", "scenario=file", f"scenario.path={enc}"]
    args += ["sim.horizon_s=10.0", "sim.samples=101", "sim.step_s=0.1"]
    assert float(_first_decision(build_setup(compose_config("evaluate", args))).offset[0]) > 0.0


def test_symmetric_static_obstacle_ties_go_to_starboard(tmp_path: FilePath) -> None:
    """A static disc dead ahead on the path: port and starboard cost the same up to round-off.
    The documented tie-break takes starboard, also with the disc moved ±1e-9 m sideways."""
    sides = []
    for east in (0.0, 1e-9, -1e-9):
        enc = _encounters(tmp_path, f"{{center: [20.0, {east:.1e}], radius: 5.0}}")
        args = [*EAGER, "vehicle=unicycle", "scenario=file", f"scenario.path={enc}"]
        args += ["sim.horizon_s=2.0", "sim.samples=21", "sim.step_s=0.1"]
        sides.append(
            float(_first_decision(build_setup(compose_config("evaluate", args))).offset[0])
        )
    assert sides[0] > 0 and sides == [sides[0]] * 3


def test_sbmpc_config_checks() -> None:
    """guidance=sbmpc composes with its own keys, rejects a bad value when composed, and is
    not trainable (nothing to learn)."""
    cfg = compose_config("evaluate", ["guidance=sbmpc"])
    assert cfg.guidance.parameters().horizon_s == 30.0
    with pytest.raises(ConfigError, match="speed factors"):
        compose_config("evaluate", ["guidance=sbmpc", "guidance.speed_factors=[1.5]"])
    with pytest.raises(ConfigError, match="nothing to train"):
        compose_config("train", ["guidance=sbmpc"])
    with pytest.raises(Exception, match="horizon_s"):
        compose_config("evaluate", ["guidance.horizon_s=3.0"])  # not a key of guidance=default
