"""Issue 33, point 1: the evasion side is well posed where the geometry is symmetric.

A vessel heading straight at an obstacle's centre is on the switching surface of the side
decision in κ (eq. 14). Each safeguard decides it by a documented rule, not by round-off: a
head-on start moved by ±1e-9 m sideways evades to the same side as the exact one, at two step
sizes. The sides are the documented ones: the paper's sgn(0) = 1 (the unicycle, the nominal
side) evades to port; the Otter safeguard's starboard band (``safeguard.starboard_band_deg``)
and COLREG's head-on rule (Rule 14) to starboard.

Before issue 33 the Otter's side came from its course over ground with a tie band of 1e-4: the
course first swings against the yaw moment (non-minimum-phase sway) by more than that, the side
flipped, and rk4 at 0.1 s and 0.005 s evaded to opposite sides (33.6 m apart).
"""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from safeguard_nn.assembly.build import build_setup
from safeguard_nn.config.safeguard_kinds import OtterSafeguardConfig
from safeguard_nn.sim.solve import run_setup
from tests.hydra_config import compose_config

#: Northbound from (1, 0) at an obstacle of radius 8.5 m at (20, 0); the start moved East by
#: the offsets (the path stays on the centre line).
OFFSETS_M = (0.0, 1e-9, -1e-9)
HORIZON_S = 8.0


def _file(tmp_path: Path, moving: bool) -> Path:
    obstacle = "{center: [20.0, 0.0], radius: 8.5"
    obstacle += ", velocity: [-0.5, 0.0]}" if moving else "}"
    lines = [f"obstacles: [{obstacle}]", "encounters:"]
    for east in OFFSETS_M:
        lines += [
            f"  - start: [1.0, {east:.1e}]",  # YAML reads 1.0e-09 as a number, 1e-09 not
            "    speed: 2.5",
            "    path: {type: line, origin: [1.0, 0.0], heading_deg: 0.0}",
        ]
    path = tmp_path / "head_on.yaml"
    path.write_text("\n".join(lines) + "\n")
    return path


def _east_at_end(overrides: list[str], step_s: float) -> list[float]:
    samples = round(HORIZON_S / step_s) + 1
    cfg = compose_config(
        "evaluate",
        [
            *overrides,
            "checkpoint=null",
            "saturation=tanh",
            "saturation.a=3.0",
            f"sim.horizon_s={HORIZON_S}",
            f"sim.samples={samples}",
            f"sim.step_s={step_s}",
            "sim.compile=false",
        ],
    )
    with torch.no_grad():
        traj = run_setup(build_setup(cfg))
    return [float(e) for e in traj.p[-1, :, 1]]


@pytest.mark.parametrize(
    ("overrides", "moving", "starboard"),
    [
        (["vehicle=otter"], False, True),  # the default safeguard: the starboard band
        (["vehicle=otter", "safeguard.side=colreg"], True, True),  # Rule 14, a moving vessel
        (["vehicle=unicycle"], False, False),  # the paper's law: sgn(0) = 1, port
    ],
    ids=["otter", "otter-colreg-moving", "unicycle"],
)
def test_a_head_on_start_evades_to_one_side_whatever_the_round_off(
    tmp_path: Path, overrides: list[str], moving: bool, starboard: bool
) -> None:
    path = _file(tmp_path, moving)
    base = [*overrides, "scenario=file", f"scenario.path={path}"]
    for step in (0.1, 0.02):
        east = _east_at_end(base, step)
        side = 1.0 if starboard else -1.0  # starboard of a northbound vessel is East
        assert all(side * e > 0.05 for e in east), (overrides, step, east)
        assert max(east) - min(east) < 1e-6, (overrides, step, east)  # one solution


def test_the_otter_default_has_the_starboard_band() -> None:
    """The band is the composed default's (``safeguard=otter``), not only a test setting."""
    g = compose_config("train").safeguard
    assert isinstance(g, OtterSafeguardConfig)
    assert g.side == "course" and g.starboard_band_deg > 0
