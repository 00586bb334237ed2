"""Issue 33, point 3: Theorem 2 in discrete time — no rk4 step of the unicycle enters a disc.

Theorem 2 is a continuous-time statement; rk4 at the default step only approximates it, and a
steep σ made steps from the boundary end up to µm inside (measured: 163 of 300 boundary starts
of a fresh network with a_max = 0.5 m, −2.2e-6 m). With ``safeguard.discrete_guarantee=true``
(the unicycle's default, ``safeguard=unicycle``; ``safeguard=paper`` is the law as published)
the safeguard acts on discs enlarged by m = 4hU + ā·atanh(3hU/r)
(:func:`~safeguard_nn.guidance.kappa.discrete_margin`, the argument in docs/safety.md): from
any point outside a true disc every rk4 step ends outside it, for any weights.

Checked on 1,000 random starts on or next to a boundary (gaps 1e-9 … 1e-3 m, random headings,
paths, radii and speeds; every rk4 node is an output sample): clearance ≥ −1e-9 m, i.e. no
sample closer than its start's gap minus 1e-9 m; and the same starts without the margin enter
(the check is not idle).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import torch

from safeguard_nn.assembly.build import build_setup, discrete_step
from safeguard_nn.guidance.kappa import discrete_margin
from safeguard_nn.sim.solve import run_setup
from tests.hydra_config import compose_config

STEP_S = 0.02  # the unicycle's default rk4 step (conf/vehicle/unicycle.yaml)


def test_margin_is_the_formula() -> None:
    """m = 4hU + ā·atanh(3hU/r) (the 3/8-rule rk4: stages up to 3hU from the start), by hand
    for h = 0.02 s, U = 2 m/s, r = 8.5 m, ā = 10 m."""
    f64 = torch.float64
    speed, radius = torch.tensor([[2.0]], dtype=f64), torch.tensor([[8.5]], dtype=f64)
    m = discrete_margin(0.02, speed, radius, torch.tensor(10.0, dtype=f64))
    assert float(m) == pytest.approx(0.16 + 10.0 * math.atanh(0.12 / 8.5), rel=1e-12)


def _boundary_starts(path: Path, count: int, seed: int) -> Path:
    rng = np.random.default_rng(seed)
    lines = ["encounters:"]
    for _ in range(count):
        r, ang, gap = (
            rng.uniform(2.0, 10.0),
            rng.uniform(-math.pi, math.pi),
            10 ** rng.uniform(-9, -3),
        )
        hd, ox, oy = rng.uniform(-180.0, 180.0), rng.uniform(-r, r), rng.uniform(-r, r)
        start = ((r + gap) * math.cos(ang), (r + gap) * math.sin(ang))
        origin = (ox - 50.0 * math.cos(math.radians(hd)), oy - 50.0 * math.sin(math.radians(hd)))
        lines += [
            f"  - start: [{start[0]:.17e}, {start[1]:.17e}]",
            f"    heading_deg: {rng.uniform(-180.0, 180.0):.6f}",
            f"    speed: {rng.uniform(1.0, 4.0):.6f}",
            f"    path: {{type: line, origin: [{origin[0]:.6f}, {origin[1]:.6f}], "
            f"heading_deg: {hd:.6f}}}",
            f"    obstacles: [{{center: [0.0, 0.0], radius: {r:.17e}}}]",
        ]
    path.write_text("\n".join(lines) + "\n")
    return path


def _worst_clearance(
    file: Path,
    saturation: list[str],
    guarantee: bool | None,
    horizon_s: float,
    compiled: bool = False,
) -> float:
    """The worst clearance over every rk4 node; ``guarantee`` None: the composed default."""
    samples = round(horizon_s / STEP_S) + 1  # every rk4 node is an output sample
    cfg = compose_config(
        "evaluate",
        [
            "vehicle=unicycle",
            "scenario=file",
            f"scenario.path={file}",
            "checkpoint=null",
            *saturation,
            f"sim.horizon_s={horizon_s}",
            f"sim.samples={samples}",
            f"sim.step_s={STEP_S}",
            f"sim.compile={str(compiled).lower()}",  # true: the fused engine
            *([] if guarantee is None else [f"safeguard.discrete_guarantee={guarantee}".lower()]),
        ],
    )
    setup = build_setup(cfg)
    assert (setup.fused is not None) == compiled
    with torch.no_grad():
        traj = run_setup(setup)
    obs = setup.scenarios.obstacles  # the true discs
    dist = torch.linalg.vector_norm(traj.p[:, :, None, :] - obs[None, :, :, :2], dim=-1)
    return float((dist - obs[None, :, :, 2]).min())


STEEP = ["saturation=neural", "saturation.seed=3", "saturation.a_max=0.5"]


@pytest.mark.parametrize(
    ("saturation", "count", "horizon_s"),
    [
        (STEEP, 1000, 2.0),  # a fresh, steep network: the worst case measured
        pytest.param(
            ["saturation=neural", "saturation.seed=0"], 1000, 10.0, marks=pytest.mark.slow
        ),
        pytest.param(["saturation=tanh", "saturation.a=0.01"], 1000, 10.0, marks=pytest.mark.slow),
    ],
    ids=["neural-a_max-0.5", "neural-seed0", "tanh-0.01"],
)
def test_no_rk4_step_enters_from_a_boundary_start(
    tmp_path: Path, saturation: list[str], count: int, horizon_s: float
) -> None:
    """Under the composed default (``vehicle=unicycle``: ``safeguard=unicycle``)."""
    file = _boundary_starts(tmp_path / "boundary.yaml", count, seed=33)
    assert _worst_clearance(file, saturation, None, horizon_s) >= -1e-9


def test_without_the_margin_the_same_starts_enter(tmp_path: Path) -> None:
    file = _boundary_starts(tmp_path / "boundary.yaml", 300, seed=33)
    assert _worst_clearance(file, STEEP, False, 2.0) < -1e-8


def test_the_margin_is_sized_for_the_step_the_law_runs_at() -> None:
    """On by default for the unicycle, sized for the configured rk4 step; under dopri5 the
    default rk4 step's (the same law, so dopri5 references the default rk4); none for moving
    discs (the proof is for static ones) or for the paper's law as published."""
    base = ["vehicle=unicycle", "checkpoint=null"]
    uni = compose_config("evaluate", base)
    assert discrete_step(uni, moving=False) == STEP_S
    assert discrete_step(uni, moving=True) is None
    coarse = compose_config("evaluate", [*base, "sim.step_s=0.05"])
    assert discrete_step(coarse, moving=False) == 0.05
    dopri = compose_config("evaluate", [*base, "solver=dopri5"])
    assert discrete_step(dopri, moving=False) == STEP_S
    paper = compose_config("evaluate", [*base, "safeguard=paper"])
    assert discrete_step(paper, moving=False) is None


def test_where_the_claim_does_not_hold_the_setup_warns(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """A disc with 3hU ≥ r (r = 0.1 m at 2 m/s, h = 0.02 s) and two discs whose enlarged
    copies overlap (0.2 m apart): the margin acts, the claim is not claimed (a warning)."""
    f = tmp_path / "tight.yaml"
    f.write_text(
        "obstacles: [{center: [30.0, 0.0], radius: 0.1}, {center: [50.0, 0.0], radius: 5.0},\n"
        "            {center: [50.0, 10.2], radius: 5.0}]\n"
        "encounters:\n  - {start: [0.0, 0.0], speed: 2.0, "
        "path: {type: line, origin: [0.0, 0.0], heading_deg: 0.0}}\n"
    )
    cfg = compose_config(
        "evaluate", ["vehicle=unicycle", "scenario=file", f"scenario.path={f}", "checkpoint=null"]
    )
    with caplog.at_level("WARNING", logger="safeguard_nn"):
        loop = build_setup(cfg).system
    assert loop.discrete_claim_failures() == (1, 1)
    assert "does not cover 1 disc(s) with 3hU >= r and 1 overlapping pair" in caplog.text


@pytest.mark.slow
def test_the_fused_engine_keeps_the_margin(tmp_path: Path) -> None:
    """The default engine (rk4 with AOT-compiled stages) traces the enlarged discs too."""
    file = _boundary_starts(tmp_path / "boundary.yaml", 200, seed=33)
    assert _worst_clearance(file, STEEP, True, 2.0, compiled=True) >= -1e-9
    assert _worst_clearance(file, STEEP, False, 2.0, compiled=True) < -1e-8
