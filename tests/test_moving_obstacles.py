"""Moving obstacles (docs/moving_obstacles.md): the threshold of κ, the clock state, the moving
discs, Theorem 2 for moving obstacles, encounter files, random movers, the COLREG side, the
network's input spec in checkpoints and the fused engine.

Every expected value is computed here from the equations of docs/moving_obstacles.md (or from
plane geometry), never taken from the package's output:

    p_o(t) = c + t·w,   B = r − |p − p_o(t)|,   z_o = (p − p_o(t)) / |p − p_o(t)|,
    Ḃ = −z_oᵀ(ṗ − w),   q = z_oᵀw / U,   s = σ + cos(arccos q − ē) − sin ē.
"""

from __future__ import annotations

import json
import math
from pathlib import Path as FilePath
from typing import Any

import numpy as np
import pytest
import torch
from torch import Tensor
from torchdiffeq import odeint

from safeguard_nn.assembly.build import build_scenarios, build_setup
from safeguard_nn.errors import CheckpointError, ConfigError
from safeguard_nn.evaluation.evaluator import evaluate
from safeguard_nn.geometry import paths
from safeguard_nn.geometry.paths import Path
from safeguard_nn.geometry.plane import S, dot, rotate, unit
from safeguard_nn.guidance.kappa import moving_threshold, safeguard
from safeguard_nn.saturation.checkpoint import (
    FORMAT,
    load_saturation,
    saturation_spec,
    save_checkpoint,
)
from safeguard_nn.saturation.laws import NeuralSaturation, Saturation, TanhSaturation
from safeguard_nn.scenarios.encounter_set import Encounter, encounter_scenario_set
from safeguard_nn.scenarios.random import MovingDraw, random_encounter_set, random_encounters
from safeguard_nn.scenarios.sets import ScenarioSet
from safeguard_nn.scoring.existence import disjoint_discs, slower_obstacles
from safeguard_nn.sim.solve import run_setup
from safeguard_nn.vehicles.unicycle import UnicycleClosedLoop, UnicycleState
from tests.conftest import generator, uniform, unit_batch
from tests.hydra_config import compose_config

pytestmark = pytest.mark.usefixtures("single_thread")

F64 = torch.float64
DATA = FilePath(__file__).resolve().parent / "data"
#: torchdiffeq, eager: the unicycle's default rk4 step 0.02 s (conf/vehicle/unicycle.yaml).
EAGER = ["vehicle=unicycle", "checkpoint=null", "sim.compile=false", "logger.tensorboard=false"]


# --------------------------------------------------------------------------- helpers
class GroupedSaturation(Saturation):
    """Test harness: scenario block j of the batch uses the library saturation ``sats[j]``
    (σ itself is always computed by the library module; as in tests/test_unicycle.py)."""

    def __init__(self, sats: list[Saturation], sizes: list[int]) -> None:
        super().__init__()
        self.sats = torch.nn.ModuleList(sats)
        self.sizes = list(sizes)
        self.y_dim = sats[0].y_dim  # every block sees the same inputs
        assert all(s.y_dim == self.y_dim for s in sats)

    def forward(self, B: Tensor, y: Tensor | None = None, offset: float = 0.0) -> Tensor:
        assert y is not None and y.shape[-1] == self.y_dim and not offset
        parts = zip(self.sats, B.split(self.sizes, -1), y.split(self.sizes, -2), strict=True)
        return torch.cat([sat(b, yy) for sat, b, yy in parts], dim=-1)


def _speed_maps() -> tuple[Any, Any]:
    """A consistent force ↔ speed pair for unicycle sets built by hand (forces are unused)."""
    return (lambda f: f / 100.0), (lambda v: v * 100.0)


def _clearance(p: Tensor, t: Tensor, obstacles: Tensor, velocity: Tensor) -> Tensor:
    """Independent clearance (N, S) = min_k |p − (c_k + t·w_k)| − r_k of positions (N, S, 2)."""
    centres = obstacles[None, :, :, :2] + t[:, None, None, None] * velocity[None]
    d = torch.sqrt(((p[:, :, None, :] - centres) ** 2).sum(-1))
    return (d - obstacles[None, :, :, 2]).min(dim=-1).values


def _write_encounters(folder: FilePath, text: str) -> FilePath:
    path = folder / "moving.yaml"
    path.write_text(text)
    return path


# --------------------------------------------------------------------------- 1. unicycle threshold
def test_moving_threshold_unicycle_is_sigma_plus_approach_speed() -> None:
    """ē = 0: s = σ + z_oᵀw/U, feasible iff s ≤ 1, and then κ(z, z_o, s) gives
    Ḃ = −U z_oᵀκ + z_oᵀw ≤ −U σ (Theorem 2's inequality); where infeasible κ = z_o.

    Catches: a wrong sign or scale of the velocity term (the rate bound fails on the evasive
    rows), a wrong feasibility test, no clamp / a clamp other than κ = z_o when infeasible."""
    g = generator(101)
    n = 40_000
    z_o, z = unit_batch(g, n), unit_batch(g, n)
    speed = uniform(g, n, 0.3, 4.0)
    w = uniform(g, n, 0.0, 5.0)[:, None] * unit_batch(g, n)
    sigma = uniform(g, n, -0.999, 0.999)
    s, feasible = moving_threshold(sigma, z_o, w, speed)
    q = (z_o[:, 0] * w[:, 0] + z_o[:, 1] * w[:, 1]) / speed
    raw = sigma + q
    assert s.shape == feasible.shape == (n,) and feasible.dtype == torch.bool
    clear = (raw - 1.0).abs() > 1e-12  # away from the rounding tie s = 1
    assert torch.equal(feasible[clear], (raw <= 1.0)[clear])
    torch.testing.assert_close(s, raw.clamp(-1.0, 1.0), atol=1e-13, rtol=0)
    kappa = safeguard(z, z_o, s)
    torch.testing.assert_close(kappa.norm(dim=-1), torch.ones(n, dtype=F64), atol=1e-14, rtol=0)
    b_dot = -speed * dot(z_o, kappa) + dot(z_o, w)
    ok = feasible
    assert float((b_dot - (-speed * sigma))[ok].max()) <= 1e-12
    # evasive (κ ≠ κ̄) and feasible: z_oᵀκ = s exactly, so Ḃ = −Uσ (the bound is attained)
    evasive = ok & (dot(z, z_o) < s)
    torch.testing.assert_close(b_dot[evasive], -speed[evasive] * sigma[evasive], atol=1e-12, rtol=0)
    # infeasible: the course straight away from the obstacle (fastest separation)
    torch.testing.assert_close(kappa[~ok], z_o[~ok], atol=1e-15, rtol=0)
    # the sample covers every case
    for mask in (evasive, ok & ~evasive, ~ok, raw < -1.0):
        assert int(mask.sum()) > 500


# --------------------------------------------------------------------------- 2. Otter threshold
def test_moving_threshold_otter_absorbs_the_tracking_error_on_the_boundary() -> None:
    """ē = 30°, σ = sin ē (the boundary): every course χ within ē of κ has
    −U z_oᵀχ + z_oᵀw ≤ 0 where q < cos ē, the worst one attains 0 where κ is evasive, and
    w = 0 gives s == σ bit for bit.

    Catches: a threshold that ignores ē (the extreme ±ē courses then approach the obstacle),
    one that is more conservative than cos(arccos q − ē) (the bound is then never attained),
    and any change of the static Otter law (w = 0)."""
    e = math.radians(30.0)
    g = generator(102)
    n = 20_000
    z_o, z = unit_batch(g, n), unit_batch(g, n)
    speed = uniform(g, n, 0.5, 4.0)
    w = uniform(g, n, 0.0, 1.5)[:, None] * speed[:, None] * unit_batch(g, n)
    q = dot(z_o, w) / speed
    keep = q < math.cos(e) - 1e-9
    z_o, z, speed, w, q = z_o[keep], z[keep], speed[keep], w[keep], q[keep]
    m = int(keep.sum())
    sigma = torch.full((m,), math.sin(e), dtype=F64)
    s, feasible = moving_threshold(sigma, z_o, w, speed, e)
    assert bool(feasible.all())
    s_req = torch.cos(torch.arccos(q.clamp(-1.0, 1.0)) - e)  # the angle form, not the package's
    torch.testing.assert_close(s, s_req, atol=1e-12, rtol=0)
    kappa = safeguard(z, z_o, s)
    worst = torch.full((m,), -math.inf, dtype=F64)
    for frac in (-1.0, -0.75, -0.4, -0.1, 0.0, 0.2, 0.5, 0.9, 1.0):
        alpha = torch.full((m,), frac * e, dtype=F64)
        chi = rotate(kappa, unit(alpha))  # κ turned by α
        b_dot = -speed * dot(z_o, chi) + dot(z_o, w)
        assert float(b_dot.max()) <= 1e-12, frac
        worst = torch.maximum(worst, b_dot)
    evasive = dot(z, z_o) < s
    assert int(evasive.sum()) > 2000 and int((~evasive).sum()) > 2000
    assert int((q < -1.0).sum()) > 200  # obstacles faster than U moving away: q clamped
    # tight (q ≥ −1): κ sits exactly where the extreme course ±ē just stops approaching
    tight = evasive & (q >= -1.0)
    torch.testing.assert_close(worst[tight], torch.zeros_like(worst[tight]), atol=1e-9, rtol=0)
    # beyond cos ē no course within ē of κ can meet it: infeasible, κ = z_o
    fast = torch.stack((torch.ones(5, dtype=F64), torch.zeros(5, dtype=F64)), -1)
    u5 = torch.full((5,), 2.0, dtype=F64)
    s5, f5 = moving_threshold(torch.full((5,), math.sin(e), dtype=F64), fast, fast * 1.9, u5, e)
    assert not bool(f5.any())
    assert torch.equal(s5, torch.ones(5, dtype=F64))
    # a static obstacle: exactly the static threshold σ, for any σ
    sig = uniform(g, m, -0.99, 0.99)
    s0, f0 = moving_threshold(sig, z_o, torch.zeros_like(w), speed, e)
    assert torch.equal(s0, sig) and bool(f0.all())


# --------------------------------------------------------------------------- 3. static = today's
def _static_setup() -> tuple[Path, Tensor, Tensor, Tensor, Tensor]:
    """Lines and circles with a disc near the path ahead; start positions; speeds."""
    g = generator(103)
    n = 24
    heading = uniform(g, n // 2, -math.pi, math.pi)
    lines = paths.line(torch.zeros(n // 2, 2, dtype=F64), heading)
    circles = paths.circle(
        torch.zeros(n // 2, 2, dtype=F64),
        uniform(g, n // 2, 30.0, 60.0),
        torch.rand(n // 2, generator=g) < 0.5,
        uniform(g, n // 2, -math.pi, math.pi),
    )
    path = paths.concat([lines, circles])
    theta0 = torch.zeros(n, dtype=F64)
    p0, _ = path.evaluate(theta0)
    pc, tan = path.evaluate(uniform(g, n, 15.0, 25.0))
    r = uniform(g, n, 3.0, 6.0)
    centre = pc + (uniform(g, n, -0.5, 0.5) * r)[:, None] * S(tan)
    obstacles = torch.cat((centre, r[:, None]), -1)[:, None, :]
    return path, p0, theta0, obstacles, uniform(g, n, 1.0, 3.0)


@pytest.mark.parametrize("kind", ["tanh", "neural"])
def test_zero_velocity_is_the_static_law(kind: str) -> None:
    """``obstacle_velocity=zeros`` gives the positions of the static closed loop to 1e-12 over a
    torchdiffeq rk4 run; the moving loop's extra state is the clock t.

    Catches: any change the moving machinery makes to a static encounter (a different
    threshold, the discs taken at a wrong time, a clock that changes p or θ)."""
    path, p0, theta0, obstacles, v = _static_setup()
    sat: Saturation = TanhSaturation(3.0) if kind == "tanh" else NeuralSaturation(seed=4)
    static = UnicycleClosedLoop(path, v, sat, obstacles)
    zeros = torch.zeros(*obstacles.shape[:-1], 2, dtype=F64)
    moving = UnicycleClosedLoop(path, v, sat, obstacles, obstacle_velocity=zeros)
    x0s, x0m = static.initial_state(p0, theta0), moving.initial_state(p0, theta0)
    assert x0s.shape == (24, 3) and x0m.shape == (24, 4)
    assert torch.equal(x0m[:, :3], x0s) and torch.equal(x0m[:, 3], torch.zeros(24, dtype=F64))
    t = torch.linspace(0.0, 12.0, 121, dtype=F64)
    with torch.no_grad():
        xs = odeint(static, x0s, t, method="rk4", options={"step_size": 0.1})
        xm = odeint(moving, x0m, t, method="rk4", options={"step_size": 0.1})
    torch.testing.assert_close(xm[..., :2], xs[..., :2], atol=1e-12, rtol=0)
    torch.testing.assert_close(xm[..., 2], xs[..., 2], atol=1e-12, rtol=0)
    torch.testing.assert_close(xm[..., 3], t[:, None].expand(-1, 24), atol=1e-12, rtol=0)
    with torch.no_grad():
        evasive = (~static.guide(xs).nominal_active).any(dim=0)
    assert int(evasive.sum()) >= 18  # the obstacles are met


# --------------------------------------------------------------------------- 4. clock and discs
def test_clock_state_and_moving_discs_without_conflict() -> None:
    """A unicycle on a line North at 2 m/s next to discs that move but never conflict: the clock
    is t (1e-9), the path is followed exactly, ``sc.clearance`` and the metrics' discs are
    |p − (c + t w)| − r computed by hand, and the threshold is tanh(B/a) + z_oᵀw/U.

    Catches: a clock that is not integrated (ṫ ≠ 1), discs moved with the wrong sign or time,
    clearance to the t = 0 discs, a threshold without the velocity term."""
    start, speed, a = (0.0, 0.0), 2.0, 3.0
    # (centre, radius, velocity): parallel alongside, diverging East, ahead and faster North
    cases = [((0.0, 30.0), 3.0, (1.5, 0.0)), ((10.0, 15.0), 4.0, (0.3, 1.0)),
             ((25.0, -20.0), 2.0, (2.6, 0.4))]  # fmt: skip
    line = paths.line(list(start), 0.0)
    encounters = [
        Encounter(start, line, ((*c, r),), 0.0, None, speed, label=f"m{i}", obstacle_velocity=(w,))
        for i, (c, r, w) in enumerate(cases)
    ]
    sc = encounter_scenario_set(encounters, "moving", *_speed_maps(), vehicle="unicycle")
    assert sc.moving and sc.velocity_if_moving is not None
    cfg = compose_config(
        "evaluate",
        [
            *EAGER,
            "saturation=tanh",
            f"saturation.a={a}",
            "sim.horizon_s=20.0",
            "sim.samples=401",
            "sim.step_s=0.05",
        ],
    )
    setup = build_setup(cfg, scenarios=sc)
    system = setup.system
    assert isinstance(system, UnicycleClosedLoop) and system.moving
    assert setup.x0.shape == (3, 4)
    with torch.no_grad():
        traj = run_setup(setup)
    t = setup.t
    assert bool(traj.nominal.all())  # no conflict: the vehicle never evades
    torch.testing.assert_close(
        traj.x[..., UnicycleState.CLOCK], t[:, None].expand(-1, 3), atol=1e-9, rtol=0
    )
    exact_p = torch.stack((speed * t, torch.zeros_like(t)), -1)[:, None, :].expand(-1, 3, -1)
    torch.testing.assert_close(traj.p, exact_p, atol=1e-9, rtol=0)
    hand = torch.tensor(
        [
            [
                math.hypot(speed * float(tk) - (c[0] + float(tk) * w[0]), 0.0 - (c[1] + tk * w[1]))
                - r
                for c, r, w in cases
            ]
            for tk in t.tolist()
        ],
        dtype=F64,
    )
    torch.testing.assert_close(sc.clearance(traj.p, t), hand, atol=1e-9, rtol=0)
    static = torch.tensor(
        [[math.hypot(speed * tk - c[0], c[1]) - r for c, r, _ in cases] for tk in t.tolist()],
        dtype=F64,
    )
    assert float((hand - static).abs().max(dim=0).values.min()) > 1.0  # the discs did move
    # the threshold s = tanh(B/a) + z_oᵀw/U, by hand at every sample
    w = sc.obstacle_velocity[:, 0]
    centre = sc.obstacles[None, :, 0, :2] + t[:, None, None] * w[None]
    rel = exact_p - centre
    dist = rel.norm(dim=-1)
    sigma = torch.tanh((sc.obstacles[None, :, 0, 2] - dist) / a)
    q = (rel * w[None]).sum(-1) / dist / speed
    s_ref = (sigma + q).clamp(-1.0, 1.0)  # the last disc runs away faster than U: s = −1
    torch.testing.assert_close(traj.diagnostics["threshold"], s_ref, atol=1e-9, rtol=0)
    assert float((sigma + q)[:, 2].min()) < -1.5 and float((sigma + q)[:, 0].max()) > -0.9
    assert not bool(traj.diagnostics["infeasible"].any())


# --------------------------------------------------------------------------- 5. the guarantee
def _guarantee(count: int) -> None:
    """Random moving encounters (every obstacle moves, 0.3–1.3 m/s, vehicle 1.4–4 m/s), fresh
    7-input networks k = 0, 1, 2, 40 s at the unicycle's 0.02 s rk4 step, every step an output
    sample: no entry (clearance ≥ −1e-6 m) wherever (M1) and (M2) hold."""
    cfg = compose_config(
        "evaluate",
        [
            *EAGER,
            "scenario=random_encounters",
            f"scenario.count={count}",
            "scenario.moving_share=1",
            "scenario.moving_speed_mps=[0.3,1.3]",
            "sim.horizon_s=40",
            "sim.samples=2001",
            "saturation.inputs=moving",
        ],
    )
    sc = build_scenarios(cfg)
    horizon = 40.0
    assert sc.obstacle_velocity.shape == (count, 2, 2)
    speeds = sc.obstacle_velocity.norm(dim=-1)
    assert float(speeds.min()) >= 0.3 - 1e-12 and float(speeds.max()) <= 1.3 + 1e-12
    hyp = slower_obstacles(sc) & disjoint_discs(sc, horizon)
    # (M1), (M2) checked independently: speeds, and the discs' gap on a fine time grid
    assert torch.equal(slower_obstacles(sc), (speeds < sc.speed[:, None]).all(-1))
    tg = torch.linspace(0.0, horizon, 4001, dtype=F64)
    dc = sc.obstacles[:, 1, :2] - sc.obstacles[:, 0, :2]
    dw = sc.obstacle_velocity[:, 1] - sc.obstacle_velocity[:, 0]
    gap = (dc[None] + tg[:, None, None] * dw[None]).norm(dim=-1).min(dim=0).values
    gap -= sc.obstacles[:, 0, 2] + sc.obstacles[:, 1, 2]
    duplicate = (sc.obstacles[:, 0] == sc.obstacles[:, 1]).all(-1)
    assert not bool((disjoint_discs(sc, horizon) & ~duplicate & (gap <= 0)).any())
    assert not bool((~disjoint_discs(sc, horizon) & (gap > 0.01)).any())
    assert int(hyp.sum()) >= 0.75 * count  # not vacuous
    runs = sc.subset(list(range(count)) * 3)  # every encounter with every network
    nets: list[Saturation] = [NeuralSaturation(seed=j, inputs="moving") for j in range(3)]
    setup = build_setup(cfg, scenarios=runs, saturation=GroupedSaturation(nets, [count] * 3))
    assert setup.fused is None and setup.options == {"step_size": 0.02}
    assert setup.x0.shape[-1] == 4  # the clock
    with torch.no_grad():
        xs = odeint(setup.system, setup.x0, setup.t, method="rk4", options=setup.options)
    assert bool(torch.isfinite(xs).all())
    hyp_runs = hyp.repeat(3)
    clear = _clearance(xs[..., :2], setup.t, runs.obstacles, runs.obstacle_velocity)
    closest = clear.min(dim=0).values
    assert float(clear[0].min()) > 0.0  # (M3): every start is outside
    worst = float(closest[hyp_runs].min())
    print(f"\nmoving Theorem 2: min clearance {worst:.3e} m over {int(hyp_runs.sum())} runs")
    assert worst >= -1e-6
    # the encounters are real: most runs come within 1 m of a moving disc
    assert float((closest[hyp_runs] < 1.0).double().mean()) > 0.5


def test_moving_theorem2_random_encounters_stay_outside() -> None:
    """102 encounters, each with the three networks (306 runs; the default suite).

    Catches: any entry into a moving disc under the hypotheses (e.g. a threshold without the
    obstacle's velocity: the discs then run into the vehicle)."""
    _guarantee(102)


@pytest.mark.slow
def test_moving_theorem2_random_encounters_stay_outside_large() -> None:
    """1,000 encounters, each with all three networks (3,000 runs)."""
    _guarantee(1000)


# --------------------------------------------------------------------------- 6. encounter file
ENCOUNTERS = """\
encounters:
  - start: [0.0, 0.0]          # head-on: the disc comes South at 1 m/s towards the start
    speed: 2.0
    path: {type: line, origin: [0.0, 0.0], heading_deg: 0.0}
    obstacles: [{center: [45.0, 0.5], radius: 5.0, velocity: [-1.0, 0.0]}]
  - start: [0.0, 20.0]         # static
    speed: 2.0
    path: {type: line, origin: [0.0, 20.0], heading_deg: 0.0}
    obstacles: [{center: [30.0, 21.0], radius: 4.0}]
  - start: [0.0, 40.0]         # faster than the vehicle, head-on: no course avoids it
    speed: 1.5
    path: {type: line, origin: [0.0, 40.0], heading_deg: 0.0}
    obstacles: [{center: [60.0, 40.3], radius: 5.0, velocity: [-4.0, 0.0]}]
"""
FILE_VELOCITY = [[[-1.0, 0.0]], [[0.0, 0.0]], [[-4.0, 0.0]]]


def test_encounter_file_velocity_through_evaluate(tmp_path: FilePath) -> None:
    """``velocity`` in an encounter file: ``trajectories.npz`` keeps the t = 0 discs and the
    velocities, ``metrics.json``'s clearance is that to the moving discs (recomputed from the
    npz alone), ``threshold``/``infeasible``/``no_solution`` follow from σ + z_oᵀw/U.

    Catches: velocities lost or mangled by the file parser, metrics computed with the static
    discs, the npz storing discs at a time other than 0, feasibility flags not matching
    the existence condition s ≤ 1, miscounted ``no_solution``."""
    enc = _write_encounters(tmp_path, ENCOUNTERS)
    a = 3.0
    cfg = compose_config(
        "evaluate",
        [
            *EAGER,
            "saturation=tanh",
            f"saturation.a={a}",
            "scenario=file",
            f"scenario.path={enc}",
            "sim.horizon_s=24.0",
            "sim.samples=481",
            "sim.step_s=0.05",
        ],
    )
    evaluate(cfg, tmp_path / "run")
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    with np.load(tmp_path / "run" / "trajectories.npz", allow_pickle=False) as z:
        t, p, obs, w = z["t"], z["p"], z["obstacles"], z["obstacle_velocity"]
        sigma, threshold, infeasible = z["sigma"], z["threshold"], z["infeasible"]
        speed = z["speed_setpoint"]
    assert obs.shape == (3, 1, 3) and w.shape == (3, 1, 2)
    np.testing.assert_array_equal(w, np.array(FILE_VELOCITY))
    np.testing.assert_array_equal(obs[:, 0], [[45, 0.5, 5], [30, 21, 4], [60, 40.3, 5]])
    np.testing.assert_array_equal(speed, [2.0, 2.0, 1.5])
    assert threshold.shape == infeasible.shape == p.shape[:2] and infeasible.dtype == bool
    rows = metrics["scenarios"]
    dt = float(t[1] - t[0])
    static_clear = []
    for s in range(3):
        centre = obs[s, :, None, :2] + t[None, :, None] * w[s, :, None, :]  # (K, N, 2)
        d = np.hypot(p[s, None, :, 0] - centre[..., 0], p[s, None, :, 1] - centre[..., 1])
        clear = (d - obs[s, :, 2, None]).min(axis=0)
        assert rows[s]["min_clearance_m"] == pytest.approx(float(clear.min()), abs=1e-9, rel=0)
        d0 = np.hypot(p[s, :, 0] - obs[s, 0, 0], p[s, :, 1] - obs[s, 0, 1]) - obs[s, 0, 2]
        static_clear.append(float(d0.min()))
        # the threshold and its feasibility, from the npz alone (one obstacle: it is critical)
        rel = p[s] - centre[0]
        dist = np.hypot(rel[:, 0], rel[:, 1])
        raw = sigma[s] + (rel @ w[s, 0]) / dist / float(speed[s])
        np.testing.assert_allclose(threshold[s], np.clip(raw, -1.0, 1.0), atol=1e-9, rtol=0)
        tie = np.abs(raw - 1.0) < 1e-9
        np.testing.assert_array_equal(infeasible[s][~tie], (raw > 1.0)[~tie])
        assert rows[s]["no_solution"] == bool(infeasible[s].any())
        assert rows[s]["infeasible_time_s"] == pytest.approx(infeasible[s].sum() * dt, abs=1e-12)
    # slower obstacles: no entry, no infeasible sample; the fast one has no solution
    assert rows[0]["min_clearance_m"] >= -1e-6 and rows[1]["min_clearance_m"] >= -1e-6
    assert [r["no_solution"] for r in rows] == [False, False, True]
    assert metrics["summary"]["no_solution_count"] == 1
    assert rows[0]["min_clearance_m"] < 3.0  # the head-on mover was really met ...
    assert static_clear[0] > rows[0]["min_clearance_m"] + 2.0  # ... not at its t = 0 disc
    assert static_clear[1] == pytest.approx(rows[1]["min_clearance_m"], abs=1e-12)


@pytest.mark.parametrize(
    "velocity",
    ["[1.0]", "[1.0, 2.0, 3.0]", "1.0", "[1.0, north]"],
    ids=["short", "long", "scalar", "text"],
)
def test_bad_velocity_in_an_encounter_file_is_a_config_error(
    tmp_path: FilePath, velocity: str
) -> None:
    """Catches: a malformed velocity that is silently accepted, padded or truncated."""
    text = ENCOUNTERS.replace("velocity: [-1.0, 0.0]", f"velocity: {velocity}")
    assert text != ENCOUNTERS
    enc = _write_encounters(tmp_path, text)
    cfg = compose_config(
        "evaluate", [*EAGER, "saturation=tanh", "scenario=file", f"scenario.path={enc}"]
    )
    with pytest.raises(ConfigError, match=r"encounters\[0\]\.obstacles\[0\]\.velocity"):
        evaluate(cfg, tmp_path / "run")
    assert not (tmp_path / "run" / "metrics.json").exists()


# --------------------------------------------------------------------------- 7. random movers
def _assert_same_set(a: ScenarioSet, b: ScenarioSet) -> None:
    for name in ("start", "heading", "theta0", "obstacles", "obstacle_velocity", "speed"):
        assert torch.equal(getattr(a, name), getattr(b, name)), name
    for name in ("surge_force", "current"):
        assert torch.equal(getattr(a, name), getattr(b, name)) or (
            torch.isnan(getattr(a, name)).all() and torch.isnan(getattr(b, name)).all()
        ), name
    for name in ("start", "origin", "heading", "curvature"):
        assert torch.equal(getattr(a.path, name), getattr(b.path, name)), name
    assert a.labels == b.labels and a.name == b.name


def test_moving_share_zero_draws_the_static_sets_of_earlier_versions() -> None:
    """``moving_share = 0`` (with any speed range) is the set without the moving keys, and
    equals, bit for bit, the encounters that random.py drew before moving obstacles existed
    (tests/data/random_encounters_static.json, written by the committed pre-moving version).

    Catches: an extra random number drawn at share 0 (every later draw shifts)."""
    base = [
        "vehicle=unicycle",
        "scenario=random_encounters",
        "scenario.count=25",
        "scenario.seed=3",
    ]
    plain = build_scenarios(compose_config("evaluate", base))
    for extra in (
        ["scenario.moving_share=0"],
        ["scenario.moving_share=0.0", "scenario.moving_speed_mps=[0.1,9.0]"],
    ):
        _assert_same_set(plain, build_scenarios(compose_config("evaluate", [*base, *extra])))
    assert not plain.moving and plain.velocity_if_moving is None
    golden = json.loads((DATA / "random_encounters_static.json").read_text())
    for case in golden["cases"]:
        for moving in (None, MovingDraw(0.0, (0.2, 3.0))):
            drawn = random_encounters(**case["args"], moving=moving)
            assert len(drawn) == len(case["encounters"])
            for e, ref in zip(drawn, case["encounters"], strict=True):
                assert list(e.start) == ref["start"] and e.heading == ref["heading"]
                assert e.speed == ref["speed"] and list(e.current) == ref["current"]
                assert [list(o) for o in e.obstacles] == ref["obstacles"]
                assert e.obstacle_velocity == ()
                for key, values in ref["path"].items():
                    got = getattr(e.path, key).flatten().tolist()
                    assert [None if not math.isfinite(v) else v for v in got] == values, key


def test_random_movers_meet_the_vehicle() -> None:
    """Share 1: every obstacle moves at a speed in the range, and at t_m = θ_o / U (the time the
    vehicle needs to reach θ_o) its centre is where the static disc would be: within 0.5·r of
    p_r(θ_o), with θ_o in the drawn range (first obstacle θ_o ∈ [25, 50] m, each next one
    35–60 m further).

    Catches: movers placed at t = 0 where they should meet the vehicle (or moved forward
    instead of back), a wrong meeting time, speeds outside the range."""
    lo, hi = 0.4, 1.2
    sc = random_encounter_set(
        60, 9, 0.0, *_speed_maps(), vehicle="unicycle", moving=MovingDraw(1.0, (lo, hi))
    )
    assert sc.moving and sc.name.endswith("_moving1")
    speed = sc.obstacle_velocity.norm(dim=-1)
    assert float(speed.min()) >= lo - 1e-12 and float(speed.max()) <= hi + 1e-12
    headings = torch.atan2(sc.obstacle_velocity[..., 1], sc.obstacle_velocity[..., 0])
    assert float(headings.max() - headings.min()) > 5.0  # all directions are drawn
    theta = torch.arange(0.0, 200.0, 0.005, dtype=F64)
    checked = 0
    for s in range(len(sc)):
        one = Path(sc.path.start[s : s + 1], sc.path.origin[s : s + 1], sc.path.heading[s : s + 1],
                   sc.path.curvature[s : s + 1])  # fmt: skip
        p_r = one.evaluate(theta[:, None])[0][:, 0]  # (M, 2)
        lo_th, hi_th = 25.0, 50.0
        for k in range(sc.obstacles.shape[1]):
            if k and torch.equal(sc.obstacles[s, k], sc.obstacles[s, k - 1]):
                continue  # padding
            c, w, r = (
                sc.obstacles[s, k, :2],
                sc.obstacle_velocity[s, k],
                float(sc.obstacles[s, k, 2]),
            )
            window = (theta >= lo_th - 1e-9) & (theta <= hi_th + 1e-9)
            at_meeting = c + (theta[window] / sc.speed[s])[:, None] * w  # centre at t = θ / U
            gap = (at_meeting - p_r[window]).norm(dim=-1).min()
            assert float(gap) <= 0.5 * r + 0.02, (s, k)
            lo_th, hi_th = lo_th + 35.0, hi_th + 60.0
            checked += 1
    assert checked >= 80


# --------------------------------------------------------------------------- 8. COLREG side
COLREG_FILE = """\
encounters:
  - start: [0.0, 0.0]
    speed: 2.0
    path: {type: line, origin: [0.0, 0.0], heading_deg: 0.0}
    obstacles: [{center: [60.0, 0.5], radius: 5.0, velocity: [-1.0, 0.0]}]
"""


@pytest.mark.parametrize("side", ["colreg", "nominal"])
def test_colreg_side_turns_to_starboard_for_a_head_on_vessel(tmp_path: FilePath, side: str) -> None:
    """North at 2 m/s, a vessel dead ahead 60 m away coming South at 1 m/s, 0.5 m to starboard.
    The paper's sgn side evades to port (West), away from the offset; COLREG Rule 14 turns to
    starboard and passes port to port (the vehicle East of the vessel when abeam). Neither
    enters.

    Catches: the colreg sides not reaching the closed loop, a flipped side convention
    (−1 = starboard), the sgn alias not being the nominal side."""
    enc = _write_encounters(tmp_path, COLREG_FILE)
    args = [
        *EAGER,
        "saturation=tanh",
        "saturation.a=4.0",
        "scenario=file",
        f"scenario.path={enc}",
        "sim.horizon_s=36.0",
        "sim.samples=721",
        "sim.step_s=0.05",
    ]
    setup = build_setup(compose_config("evaluate", [*args, f"safeguard.side={side}"]))
    system = setup.system
    assert isinstance(system, UnicycleClosedLoop)
    if side == "colreg":
        assert system.obstacle_side is not None
        assert torch.equal(system.obstacle_side, torch.full((1, 1), -1.0, dtype=F64))  # Rule 14
    else:
        assert system.obstacle_side is None
        alias = build_setup(compose_config("evaluate", [*args, "safeguard.side=sgn"])).system
        assert isinstance(alias, UnicycleClosedLoop) and alias.params == system.params
    with torch.no_grad():
        traj = run_setup(setup)
    sc = setup.scenarios
    t, p = setup.t, traj.p[:, 0]
    clear = _clearance(traj.p, t, sc.obstacles, sc.obstacle_velocity)[:, 0]
    assert float(clear.min()) >= -1e-6
    centre_n = 60.0 - t  # the vessel's centre North [m]; East stays 0.5 m
    abeam = int((p[:, 0] - centre_n).abs().argmin())
    assert 0 < abeam < len(t) - 1 and float((p[abeam, 0] - centre_n[abeam]).abs()) < 0.2
    east = float(p[abeam, 1])
    evasive = ~traj.nominal[:, 0]
    first_east = float(p[int(evasive.nonzero()[0]) + 20, 1])  # shortly after evasion starts
    if side == "colreg":
        assert east > 0.5 + 4.0  # passes with the vessel on its port side
        assert first_east > 0.0 and float(p[:abeam, 1].min()) > -1e-9  # never turns to port
    else:
        assert east < 0.5 - 4.0  # passes with the vessel on its starboard side
        assert first_east < 0.0 and float(p[:abeam, 1].max()) < 1e-9


# --------------------------------------------------------------------------- 9. checkpoints
def _checkpoint(path: FilePath, sat: NeuralSaturation, spec: dict[str, Any]) -> None:
    """Write a checkpoint as the trainer does (safeguard_nn/training/trainer.py)."""
    opt = torch.optim.Adam(sat.parameters())
    save_checkpoint(
        path,
        {
            "format": FORMAT,
            "model": sat.state_dict(),
            "saturation": spec,
            "optimizer": opt.state_dict(),
            "iteration": 3,
            "metrics": {},
        },
    )


def test_checkpoint_records_the_network_inputs(tmp_path: FilePath) -> None:
    """A 7-input network's checkpoint names its inputs: loaded under ``inputs=paper`` it is a
    CheckpointError telling the key to set; under ``inputs=moving`` it is the same network;
    an old spec without ``inputs`` is the paper's 5-input network.

    Catches: a spec without ``inputs`` (the moving net would be rebuilt with 5 inputs), a
    missing or unhelpful mismatch error, weights not restored, old checkpoints refused."""
    sat = NeuralSaturation(seed=5, inputs="moving").to(F64)
    assert sat.y_dim == 6
    path = tmp_path / "moving.ckpt"
    spec = saturation_spec(sat)
    assert spec["inputs"] == "moving"
    _checkpoint(path, sat, spec)
    with pytest.raises(CheckpointError, match=r"saturation\.inputs=moving"):
        load_saturation(path, expect={"inputs": "paper"})
    loaded = load_saturation(path, expect={"inputs": "moving"})
    assert loaded.y_dim == 6 and loaded.inputs == "moving"
    g = generator(109)
    B, y = uniform(g, 50, -20.0, 5.0), torch.randn(50, 6, generator=g, dtype=F64)
    with torch.no_grad():
        torch.testing.assert_close(loaded(B, y), sat(B, y), atol=0, rtol=0)
    assert load_saturation(path).y_dim == 6  # no expectation: the stored spec decides
    # an old-style spec (before `inputs` existed): the paper's network
    old = NeuralSaturation(seed=6).to(F64)
    old_spec = {"kind": "neural", "a_max": old.a_max, "hidden": list(old.hidden),
                "activations": list(old.activations)}  # fmt: skip
    old_path = tmp_path / "old.ckpt"
    _checkpoint(old_path, old, old_spec)
    for expect in (None, {"inputs": "paper"}):
        net = load_saturation(old_path, expect=expect)
        assert net.inputs == "paper" and net.y_dim == 4
    with pytest.raises(CheckpointError, match=r"saturation\.inputs=paper"):
        load_saturation(old_path, expect={"inputs": "moving"})


def test_evaluate_refuses_a_checkpoint_with_the_other_inputs(tmp_path: FilePath) -> None:
    """evaluate.py passes the config's ``saturation.inputs``: a moving network under the
    default ``inputs=paper`` is refused before any simulation.

    Catches: evaluate not passing ``inputs`` in its expectation."""
    path = tmp_path / "moving.ckpt"
    sat = NeuralSaturation(seed=5, inputs="moving").to(F64)
    _checkpoint(path, sat, saturation_spec(sat))
    base = [
        "vehicle=unicycle",
        "sim.compile=false",
        "logger.tensorboard=false",
        f"checkpoint={path}",
    ]
    with pytest.raises(CheckpointError, match=r"saturation\.inputs=moving"):
        evaluate(compose_config("evaluate", base), tmp_path / "run")
    assert not (tmp_path / "run" / "metrics.json").exists()


# --------------------------------------------------------------------------- 10. fused engine
@pytest.mark.parametrize(
    "saturation",
    [
        pytest.param(["saturation=tanh"], id="tanh"),
        # the 7-input network's stages take ≈ 50 s to compile cold on 2 cores
        pytest.param(
            ["saturation.inputs=moving", "saturation.seed=2"],
            id="moving-net",
            marks=pytest.mark.slow,
        ),
    ],
)
def test_fused_engine_equals_torchdiffeq_with_moving_obstacles(saturation: list[str]) -> None:
    """The fused rk4 engine (AOT-compiled stages; ≈ 20 s to compile cold, then cached) against
    eager torchdiffeq rk4 on moving random encounters: positions (1e-9), clock and the
    threshold records (the fused trajectory reads them from the solver's records, the eager
    one recomputes them).

    Catches: a compiled stage that freezes the clock or the velocity table, or records the
    threshold/feasibility columns wrongly."""
    base = [
        "vehicle=unicycle",
        "checkpoint=null",
        "scenario=random_encounters",
        "scenario.count=6",
        "scenario.seed=4",
        "scenario.moving_share=1",
        *saturation,
        "sim.horizon_s=16.0",
        "sim.samples=17",
    ]
    fused = build_setup(compose_config("evaluate", base))
    eager = build_setup(compose_config("evaluate", [*base, "sim.compile=false"]))
    assert fused.fused is not None and eager.fused is None
    assert fused.x0.shape == eager.x0.shape == (6, 4)
    with torch.no_grad():
        a, b = run_setup(fused), run_setup(eager)
    assert float((a.p - b.p).abs().max()) < 1e-9
    torch.testing.assert_close(a.x[..., 3], fused.t[:, None].expand(-1, 6), atol=1e-9, rtol=0)
    for key in ("threshold", "infeasible"):
        torch.testing.assert_close(a.diagnostics[key], b.diagnostics[key], atol=1e-9, rtol=0)
    assert float((a.p[-1] - a.p[0]).norm(dim=-1).min()) > 10.0  # they moved
    assert bool((~a.nominal).any())  # and evaded
