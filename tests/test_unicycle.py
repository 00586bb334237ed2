"""The unicycle closed loop (17): right-hand side, Theorem 1, Theorem 2, head-on starts, gradients.

Theorem 2 is a statement about the exact flow. The fixed-step rk4 solution leaves the safe set by
a local truncation error that shrinks like h⁴ (``test_barrier_excursions_are_rk4_error``); the
random-encounter tests therefore use a step that resolves the fastest time scale of the barrier
dynamics Ḃ = −v σ(B), v·h/a ≲ 0.1 (a: slope parameter of σ, a_φ for σ_φ).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest
import torch
from torch import Tensor
from torchdiffeq import odeint

from safeguard_nn.geometry import paths
from safeguard_nn.geometry.paths import Path, concat
from safeguard_nn.geometry.plane import S, dot, rotate_T, unit
from safeguard_nn.guidance import GuidanceParameters, safeguard
from safeguard_nn.saturation.laws import NeuralSaturation, Saturation, TanhSaturation
from safeguard_nn.sim.solve import simulate
from safeguard_nn.vehicles.unicycle import UnicycleClosedLoop, UnicycleState
from tests.conftest import f64, generator, uniform

pytestmark = pytest.mark.usefixtures("single_thread")

F64 = torch.float64


# --------------------------------------------------------------------------- helpers
class GroupedSaturation(Saturation):
    """Test harness: scenario block j of the batch uses the library saturation ``sats[j]``.

    Lets one simulation cover several TanhSaturation slopes a / NeuralSaturation seeds (each a
    library module with a scalar parameter); σ itself is always computed by the library module.
    """

    def __init__(self, sats: list[Saturation], sizes: list[int]) -> None:
        super().__init__()
        self.sats = torch.nn.ModuleList(sats)
        self.sizes = list(sizes)

    def forward(self, B: Tensor, y: Tensor | None = None) -> Tensor:
        assert y is not None
        parts = zip(self.sats, B.split(self.sizes, -1), y.split(self.sizes, -2), strict=True)
        return torch.cat([sat(b, yy) for sat, b, yy in parts], dim=-1)


class RecordingSaturation(Saturation):
    """Wraps a saturation and records the (B, y) it is called with."""

    def __init__(self, inner: Saturation) -> None:
        super().__init__()
        self.inner = inner
        self.calls: list[tuple[Tensor, Tensor]] = []

    def forward(self, B: Tensor, y: Tensor | None = None) -> Tensor:
        assert y is not None
        self.calls.append((B.detach().clone(), y.detach().clone()))
        return self.inner(B, y)


def _random_waypoints(g: torch.Generator, n: int) -> list[Tensor]:
    out = []
    for i in range(n):
        w = 3 + i % 3
        heading = uniform(g, 1, -math.pi, math.pi) + torch.cumsum(uniform(g, w - 1, -1.5, 1.5), 0)
        legs = uniform(g, w - 1, 20.0, 80.0)[:, None] * unit(heading)
        start = torch.randn(1, 2, generator=g, dtype=F64) * 50
        out.append(torch.cat((start, start + torch.cumsum(legs, 0)), 0))
    return out


def _mixed_paths(g: torch.Generator, n: int) -> Path:
    """n paths: a third lines, a third circles (both directions), a third waypoint paths."""
    nl, nc = (n + 2) // 3, (n + 1) // 3
    nw = n - nl - nc
    lines = paths.line(
        torch.randn(nl, 2, generator=g, dtype=F64) * 50, uniform(g, nl, -math.pi, math.pi)
    )
    circles = paths.circle(
        torch.randn(nc, 2, generator=g, dtype=F64) * 50,
        uniform(g, nc, 15.0, 120.0),
        torch.rand(nc, generator=g) < 0.5,
        uniform(g, nc, -math.pi, math.pi),
    )
    return paths.concat([lines, circles, paths.waypoints(_random_waypoints(g, nw))])


HEAD_ON, ON_BOUNDARY = 4, 3


@dataclass(frozen=True)
class Encounters:
    """A batch of S encounter scenarios, one disc obstacle each."""

    path: Path
    v: Tensor  # (S,) speed [m/s]
    obstacles: Tensor  # (S, 1, 3) rows (north, east, radius) [m]
    p0: Tensor  # (S, 2) start [m]
    theta0: Tensor  # (S,) start path parameter
    mode: Tensor  # (S,) generator mode (0–2 generic, ON_BOUNDARY, HEAD_ON)


def _encounters(n: int, seed: int) -> Encounters:
    """n random encounters with one disc obstacle each, on mixed paths.

    Modes (cycled over the batch, every path kind gets every mode):
      0–2 obstacle centre on the path ahead with a lateral offset up to ±r, start up to 10 m off
          the path (moved onto the boundary if it fell inside the obstacle);
      3   start exactly on the boundary, at a random bearing from the centre;
      4   head-on: centre on the path, start on the path (θ₀ = the start's path parameter).
    The centre is r + v·(2…12 s) of arc length ahead, so the encounter happens within ~15 s.
    """
    g = generator(seed)
    path = _mixed_paths(g, n)
    mode = torch.arange(n) % 5
    v = uniform(g, n, 0.5, 5.0)
    r = uniform(g, n, 2.0, 20.0)
    th_s = uniform(g, n, -5.0, 30.0)
    th_c = th_s + r + v * uniform(g, n, 2.0, 12.0)
    p_c, dp_c = path.evaluate(th_c)
    lateral = torch.where(mode == HEAD_ON, torch.zeros(n, dtype=F64), uniform(g, n, -1.0, 1.0) * r)
    centre = p_c + lateral[:, None] * S(dp_c)
    p_s, _ = path.evaluate(th_s)
    offset = uniform(g, n, 0.0, 10.0)[:, None] * unit(uniform(g, n, -math.pi, math.pi))
    p0 = torch.where((mode == HEAD_ON)[:, None], p_s, p_s + offset)
    boundary = centre + r[:, None] * unit(uniform(g, n, -math.pi, math.pi))
    p0 = torch.where((mode == ON_BOUNDARY)[:, None], boundary, p0)
    d = (p0 - centre).norm(dim=-1)
    inside = d < r
    p0 = torch.where(inside[:, None], centre + r[:, None] * (p0 - centre) / d[:, None], p0)
    theta0 = torch.where((mode == HEAD_ON) & ~inside, th_s, path.project(p0))
    obstacles = torch.cat((centre, r[:, None]), -1)[:, None, :]
    return Encounters(path, v, obstacles, p0, theta0, mode)


def _barrier(xs: Tensor, obstacles: Tensor) -> Tensor:
    """Independent B(p) = r − |p − p_o| of states (N, S, 3) for each obstacle: (N, S, K)."""
    p = xs[..., None, :2]
    return obstacles[..., 2] - torch.linalg.vector_norm(p - obstacles[..., :2], dim=-1)


# --------------------------------------------------------------------------- right-hand side
def _repeat(path: Path, k: int) -> Path:
    """The batch repeated k times (k·S paths)."""
    return concat([path] * k)


def _random_states(n: int, seed: int) -> tuple[Path, Tensor, Tensor, Tensor]:
    """n random states (p, θ) near 30 mixed paths (repeated), obstacles near p, speeds."""
    g = generator(seed)
    assert n % 30 == 0
    path = _repeat(_mixed_paths(g, 30), n // 30)
    theta = uniform(g, n, -10.0, 100.0)
    p = path.evaluate(theta)[0] + torch.randn(n, 2, generator=g, dtype=F64) * 20
    obstacles = torch.cat(
        (p + torch.randn(n, 2, generator=g, dtype=F64) * 15, uniform(g, (n, 1), 1.0, 20.0)), -1
    )[:, None, :]
    return path, UnicycleState.pack(p, theta), obstacles, uniform(g, n, 0.5, 5.0)


@pytest.mark.parametrize("sat", [TanhSaturation(2.5), NeuralSaturation(a_max=6.0, seed=3)])
def test_rhs_is_the_closed_loop_17(sat: Saturation) -> None:
    path, x, obstacles, v = _random_states(300, seed=0)
    params = GuidanceParameters(lookahead_m=7.0, mu=0.8)
    system = UnicycleClosedLoop(path, v, sat, obstacles, params)
    dx = system(torch.zeros(()), x)
    assert dx.shape == x.shape and bool(torch.isfinite(dx).all())
    # independent composition of (5)–(9), (12), (14), (16) and σ(B, y)
    p, theta = x[:, :2], x[:, 2]
    p_r, dp_r = path.evaluate(theta)
    eps2 = dot(S(dp_r), p - p_r)
    z_delta = (
        torch.stack((torch.full_like(eps2, 7.0), -eps2), -1) / torch.sqrt(49.0 + eps2**2)[:, None]
    )
    kbar = z_delta[:, :1] * dp_r + z_delta[:, 1:] * S(dp_r)
    rel = p - obstacles[:, 0, :2]
    B = obstacles[:, 0, 2] - rel.norm(dim=-1)
    z_o = rel / rel.norm(dim=-1, keepdim=True)
    y = torch.cat((rotate_T(kbar, z_o), torch.stack((v, torch.zeros_like(v)), -1)), -1)
    sigma = sat(B, y)
    course = safeguard(kbar, z_o, sigma)
    theta_dot = z_delta[:, 0] * v + 0.8 * dot(p - p_r, dp_r)
    torch.testing.assert_close(dx[:, :2], v[:, None] * course, atol=1e-12, rtol=0)
    torch.testing.assert_close(dx[:, 2], theta_dot, atol=1e-12, rtol=0)
    torch.testing.assert_close(dx[:, :2].norm(dim=-1), v, atol=1e-12, rtol=0)  # |ṗ| = v
    # without obstacles the loop is the nominal one (11)
    free = UnicycleClosedLoop(path, v, sat, None, params)
    torch.testing.assert_close(
        free(torch.zeros(()), x)[:, :2], v[:, None] * kbar, atol=1e-12, rtol=0
    )


def test_saturation_input_is_body_frame_obstacle_direction_and_velocity() -> None:
    path, x, obstacles, v = _random_states(60, seed=1)
    rec = RecordingSaturation(TanhSaturation(3.0))
    system = UnicycleClosedLoop(path, v, rec, obstacles)
    g = system.guide(x)
    B, y = rec.calls[-1]
    assert y.shape == (60, 4)
    torch.testing.assert_close(B, g.B, atol=0, rtol=0)
    # body frame of the unicycle = the (nominal) course frame; (ν₁, ν₂) = (v, 0)
    torch.testing.assert_close(y[:, :2], rotate_T(g.nominal.course, g.z_o), atol=1e-15, rtol=0)
    torch.testing.assert_close(y[:, 2], v, atol=0, rtol=0)
    assert torch.equal(y[:, 3], torch.zeros(60, dtype=F64))


def test_barrier_rate_along_the_flow_theorem2_proof() -> None:
    """The proof's step: Ḃ = ∇B·ṗ = −z_oᵀṗ equals −vσ(B) outside 𝒩 and is ≤ −vσ(B) inside,
    for every state and any saturation; hence B > 0 ⇒ Ḃ < 0."""
    path, x, obstacles, v = _random_states(30_000, seed=2)
    sats: list[Saturation] = [TanhSaturation(0.3), TanhSaturation(8.0)]
    sats += [NeuralSaturation(a_max=a, seed=s) for s, a in ((0, 1.0), (1, 10.0), (2, 40.0))]
    for sat in sats:
        system = UnicycleClosedLoop(path, v, sat, obstacles)
        with torch.no_grad():
            g = system.guide(x)
            dx = system(torch.zeros(()), x)
        rel = x[:, :2] - obstacles[:, 0, :2]
        b_dot = -dot(rel / rel.norm(dim=-1, keepdim=True), dx[:, :2])
        bound = -v * g.sigma
        out = ~g.nominal_active
        assert int(out.sum()) > 1000 and int((~out).sum()) > 1000
        torch.testing.assert_close(b_dot[out], bound[out], atol=1e-12, rtol=0)
        assert float((b_dot - bound).max()) <= 1e-12
        assert bool((b_dot[g.B > 0] < 0).all())


# --------------------------------------------------------------------------- Theorem 1
def test_theorem1_path_following_from_random_starts() -> None:
    """No obstacle: from starts up to 50 m off (and θ₀ off the projection) on lines, circles and
    waypoint paths in one batch, |ε| → 0 and θ̇ → v_s = v (|p_r'| = 1)."""
    g = generator(10)
    n = 30
    path = _mixed_paths(g, n)
    theta_start = uniform(g, n, -10.0, 30.0)
    p0 = path.evaluate(theta_start)[0] + uniform(g, n, 0.0, 50.0)[:, None] * unit(
        uniform(g, n, -math.pi, math.pi)
    )
    theta0 = path.project(p0) + uniform(g, n, -15.0, 15.0)
    v = uniform(g, n, 1.0, 3.0)
    system = UnicycleClosedLoop(path, v, guidance=GuidanceParameters(lookahead_m=5.0, mu=0.5))
    x0 = system.initial_state(p0, theta0)
    t = torch.linspace(0.0, 200.0, 401, dtype=F64)
    with torch.no_grad():
        traj = simulate(system, x0, t, method="rk4", options={"step_size": 0.1})
    assert bool(torch.isfinite(traj.x).all())
    assert float(traj.eps[0].norm(dim=-1).max()) > 30.0  # the starts really are far off
    err = traj.eps[-1].norm(dim=-1)
    assert float(err.max()) < 1e-3, err.tolist()
    assert float(traj.eps[-40:].norm(dim=-1).max()) < 1e-2  # and it stays converged
    theta_dot = traj.diagnostics["theta_dot"][-1]
    assert float((theta_dot - v).abs().max()) < 1e-3
    fd_rate = (traj.theta[-1] - traj.theta[-2]) / (t[-1] - t[-2])
    assert float((fd_rate - v).abs().max()) < 1e-3
    # |p − p_r(θ)| → 0 measured independently of the library's ε
    p_r, _ = path.evaluate(traj.theta[-1])
    assert float((traj.p[-1] - p_r).norm(dim=-1).max()) < 1e-3
    # the waypoint paths are followed through all their pieces to the final straight extension
    finite = torch.where(torch.isfinite(path.start), path.start, torch.zeros_like(path.start))
    end = finite.max(dim=1).values
    wp = torch.isfinite(path.start).sum(1) > 1
    assert int(wp.sum()) == 10
    assert bool((traj.theta[-1][wp] > end[wp]).all())


# --------------------------------------------------------------------------- Theorem 2
_TANH_A_RANGE, _NEURAL_A_MAX_RANGE = (1.0, 10.0), (2.0, 20.0)
_STEP, _HORIZON = 0.02, 40.0


def _log_uniform(g: torch.Generator, k: int, lo: float, hi: float) -> list[float]:
    return torch.exp(uniform(g, k, math.log(lo), math.log(hi))).tolist()


def _run_encounters(
    kind: str, n: int, seed: int
) -> tuple[UnicycleClosedLoop, Encounters, Tensor, Tensor]:
    enc = _encounters(n, seed)
    g = generator(seed + 1)
    sats: list[Saturation]
    if kind == "tanh":
        groups = 8
        sats = [TanhSaturation(a) for a in _log_uniform(g, groups, *_TANH_A_RANGE)]
    else:
        groups = 6
        a_max = _log_uniform(g, groups, *_NEURAL_A_MAX_RANGE)
        sats = [NeuralSaturation(a_max=a, seed=100 + j) for j, a in enumerate(a_max)]
    sat = GroupedSaturation(sats, [n // groups] * groups)
    # two lookahead distances: Δ = 10 m (tanh) and the package default (neural)
    params = GuidanceParameters(lookahead_m=10.0, mu=0.5) if kind == "tanh" else None
    system = UnicycleClosedLoop(enc.path, enc.v, sat, enc.obstacles, params)
    x0 = system.initial_state(enc.p0, enc.theta0)
    t = torch.arange(0.0, _HORIZON + _STEP / 2, _STEP, dtype=F64)
    with torch.no_grad():
        xs = odeint(system, x0, t, method="rk4")  # every solver step is an output sample
    return system, enc, t, xs


@pytest.mark.parametrize(
    "n", [pytest.param(240, id="240"), pytest.param(1200, id="1200", marks=pytest.mark.slow)]
)
@pytest.mark.parametrize("kind", ["tanh", "neural"])
def test_theorem2_random_encounters_stay_outside(kind: str, n: int) -> None:
    """n random encounters per saturation kind (240 in the default suite, 1,200 in the slow
    tier): lines, circles and waypoint paths; obstacle radius 2–20 m; speed 0.5–5 m/s; starts
    outside, on the boundary (a fifth) and head-on (a fifth); TanhSaturation with 8 random slopes
    a ∈ [1, 10] m, NeuralSaturation with 6 random untrained weight seeds and a_max ∈ [2, 20] m.
    max B over all scenarios and all 2,001 rk4 steps must be ≤ 1e-6 m. n is a multiple of both
    group counts, so every slope and every network gets n/8 or n/6 encounters."""
    system, enc, t, xs = _run_encounters(kind, n, seed=20 if kind == "tanh" else 21)
    assert bool(torch.isfinite(xs).all())
    B = _barrier(xs, enc.obstacles)[..., 0]  # (N, S), independent of the library's B
    assert float(B[0].max()) <= 1e-12  # every start is outside or on the boundary
    assert int((B[0].abs() < 1e-12).sum()) >= n // 5  # boundary starts
    max_b = float(B.max())
    print(f"\nTheorem 2 [{kind}]: max B = {max_b:.3e} m over {n} encounters x {len(t)} samples")
    assert max_b <= 1e-6
    # the encounters are real: evasive action is taken and vehicles come close to the boundary
    sub = slice(None, None, 10)
    with torch.no_grad():
        traj = system.trajectory(t[sub], xs[sub])
    torch.testing.assert_close(traj.B, B[sub], atol=1e-12, rtol=0)
    assert bool(torch.isfinite(traj.course_cmd).all())
    evasive = (~traj.nominal).any(dim=0)
    assert float(evasive.double().mean()) > 0.85
    closest = B.max(dim=0).values
    assert float(closest.median()) > -0.5
    assert float((closest > -1.0).double().mean()) > 0.75
    head_on = enc.mode == HEAD_ON
    assert int(head_on.sum()) == n // 5
    assert bool(evasive[head_on].all())
    assert float((closest[head_on] > -1.0).double().mean()) > 0.75


def test_theorem2_with_several_disjoint_obstacles() -> None:
    """K = 3 disjoint obstacles per scenario (the most critical one drives κ): all B ≤ 1e-6."""
    g = generator(30)
    n = 240
    enc = _encounters(n, seed=31)
    # two more obstacles further along the path, disjoint from each other and the first
    others = []
    for k in range(2):
        c, dp = enc.path.evaluate(enc.theta0 + 60.0 + 45.0 * k)
        r = uniform(g, n, 2.0, 10.0)
        c = c + uniform(g, n, -1.0, 1.0)[:, None] * r[:, None] * S(dp)
        others.append(torch.cat((c, r[:, None]), -1)[:, None, :])
    obstacles = torch.cat([enc.obstacles, *others], dim=1)
    gaps = (obstacles[:, :, None, :2] - obstacles[:, None, :, :2]).norm(dim=-1)
    radii = obstacles[:, :, None, 2] + obstacles[:, None, :, 2]
    off_diag = ~torch.eye(3, dtype=torch.bool)
    keep = ((gaps - radii)[:, off_diag] > 0.5).all(dim=1)
    keep &= ~(_barrier(enc.p0[None], obstacles)[0] > 1e-12).any(dim=1)
    assert int(keep.sum()) > 150
    path = enc.path
    sub_path = Path(path.start[keep], path.origin[keep], path.heading[keep], path.curvature[keep])
    system = UnicycleClosedLoop(sub_path, enc.v[keep], TanhSaturation(2.0), obstacles[keep])
    t = torch.arange(0.0, 50.0 + _STEP / 2, _STEP, dtype=F64)
    with torch.no_grad():
        xs = odeint(system, system.initial_state(enc.p0[keep], enc.theta0[keep]), t, method="rk4")
    B = _barrier(xs, obstacles[keep])
    assert bool(torch.isfinite(B).all())
    assert float(B.max()) <= 1e-6, float(B.max())
    assert int((B[..., 1:].max(dim=0).values > -1.0).sum()) > 50  # later obstacles are met too


def test_barrier_excursions_are_rk4_error() -> None:
    """Outside the step-size rule (v h / a up to 0.4: steep σ, fast vehicle, boundary starts)
    rk4 overshoots B = 0 slightly; the overshoot converges to 0 like h⁴ (not a defect of the
    law)."""
    g = generator(40)
    n = 60
    heading = uniform(g, n, -math.pi, math.pi)
    path = paths.line(torch.zeros(n, 2, dtype=F64), heading)
    centre = torch.randn(n, 2, generator=g, dtype=F64) * 3
    r = torch.full((n,), 2.0, dtype=F64)
    p0 = centre + r[:, None] * unit(uniform(g, n, -math.pi, math.pi))
    obstacles = torch.cat((centre, r[:, None]), -1)[:, None, :]
    system = UnicycleClosedLoop(path, 5.0, TanhSaturation(0.5), obstacles)
    x0 = system.initial_state(p0)
    peaks = []
    for h in (0.04, 0.02, 0.01):
        t = torch.arange(0.0, 6.0 + h / 2, h, dtype=F64)
        with torch.no_grad():
            xs = odeint(system, x0, t, method="rk4")
        peaks.append(float(_barrier(xs, obstacles).max()))
    assert peaks[0] > 1e-6  # the coarse step does overshoot ...
    assert peaks[0] / peaks[1] > 10 and peaks[1] / peaks[2] > 10  # ... by O(h⁴)
    assert peaks[2] < 1e-6


def test_exactly_head_on_start() -> None:
    """z_oᵀκ̄ = −1 exactly at t = 0 (outside Lemma 3's continuity set): documented behaviour.

    Path due North through the centres of obstacles r + 12 m ahead; the vehicle starts on the path,
    heading straight at the centre. At t = 0, zᵀSζ = 0 and sgn(0) = 1 select the side +Sζ: the
    commanded course is σζ + √(1−σ²)Sζ, i.e. −Sκ̄ side, to port (West). Afterwards κ is
    evaluated on the discontinuity surface of (14) and the commanded side chatters (a sliding mode
    along the path line); the vehicle always stays outside (B ≤ 0), and
      * r < Δ: it breaks away to one side, passes the obstacle and returns to the path;
      * r > Δ: the LOS vector points back at the path more steeply than the obstacle direction
        turns, so the sliding mode persists up to the boundary: the vehicle comes to rest at
        p = p_o − r·τ facing the centre (a deadlock — safe, but it never passes).
    """
    lookahead = 10.0
    radii = [5.0, 15.0]
    n = len(radii)
    path = paths.line(torch.zeros(n, 2, dtype=F64), torch.zeros(n, dtype=F64))
    centre = f64([[r + 12.0, 0.0] for r in radii])
    obstacles = torch.cat((centre, f64(radii)[:, None]), -1)[:, None, :]
    for sat in (TanhSaturation(3.0), NeuralSaturation(a_max=5.0, seed=0)):
        system = UnicycleClosedLoop(path, 2.0, sat, obstacles, GuidanceParameters(lookahead, 0.5))
        x0 = system.initial_state(torch.zeros(n, 2, dtype=F64), torch.zeros(n, dtype=F64))
        g0 = system.guide(x0)
        assert torch.equal(dot(g0.z_o, g0.nominal.course), torch.full((n,), -1.0, dtype=F64))
        assert torch.equal(dot(g0.nominal.course, S(g0.z_o)), torch.zeros(n, dtype=F64))
        sigma = g0.sigma
        expected = sigma[:, None] * g0.z_o + torch.sqrt(1 - sigma**2)[:, None] * S(g0.z_o)
        torch.testing.assert_close(g0.course, expected, atol=1e-15, rtol=0)
        assert bool((sigma > -1).all())  # evasive from the start
        assert bool((g0.course[:, 1] < 0).all())  # +Sζ = West = port of a north-going vessel
        assert bool(torch.isfinite(g0.course).all())
        t = torch.arange(0.0, 45.0 + 0.01, 0.05, dtype=F64)
        with torch.no_grad():
            traj = simulate(system, x0, t, method="rk4")
        assert bool(torch.isfinite(traj.x).all()) and bool(torch.isfinite(traj.course_cmd).all())
        assert float(_barrier(traj.x, obstacles).max()) <= 1e-6
        # r < Δ: passes and returns to the path
        assert float(traj.p[-1, 0, 0]) > float(centre[0, 0]) + radii[0]
        assert float(traj.eps[-1, 0, 1].abs()) < 1e-2
        assert float(traj.p[:, 0, 1].abs().max()) > 0.8 * radii[0]  # it went around
        # r > Δ: deadlock on the boundary, straight in front of the centre
        assert radii[1] > lookahead
        torch.testing.assert_close(traj.p[-1, 1], f64([12.0, 0.0]), atol=0.05, rtol=0)
        assert float(traj.p[-200:, 1, 0].max() - traj.p[-200:, 1, 0].min()) < 0.05  # at rest
        assert -0.05 < float(traj.B[-1, 1]) <= 1e-6


# --------------------------------------------------------------------------- simulate / Trajectory
def test_simulate_returns_a_consistent_trajectory() -> None:
    enc = _encounters(10, seed=50)
    path = enc.path
    system = UnicycleClosedLoop(path, enc.v, TanhSaturation(3.0), enc.obstacles)
    x0 = system.initial_state(enc.p0)
    t = torch.linspace(0.0, 10.0, 51, dtype=F64)
    traj = simulate(system, x0, t, method="rk4", options={"step_size": 0.05})
    assert traj.t is t and traj.num_scenarios == 10
    assert (
        traj.x.shape == (51, 10, 3) and traj.p.shape == (51, 10, 2) and traj.theta.shape == (51, 10)
    )
    for field in ("B", "sigma", "nominal", "course", "heading", "turn_rate", "speed"):
        assert getattr(traj, field).shape == (51, 10), field
    assert traj.course_cmd.shape == traj.nominal_course.shape == traj.eps.shape == (51, 10, 2)
    torch.testing.assert_close(traj.x[0], x0, atol=0, rtol=0)
    torch.testing.assert_close(
        traj.course, torch.atan2(traj.course_cmd[..., 1], traj.course_cmd[..., 0])
    )
    torch.testing.assert_close(traj.speed, enc.v.expand(51, 10))
    torch.testing.assert_close(traj.B, _barrier(traj.x, enc.obstacles)[..., 0], atol=1e-12, rtol=0)
    # the path speed actually travelled matches v|course| = ṗ: finite differences of p
    vel = (traj.p[1:] - traj.p[:-1]) / 0.2
    assert float((vel.norm(dim=-1) - traj.speed[1:]).max()) <= 1e-9
    # x0 default θ is the projection
    torch.testing.assert_close(x0[:, 2], path.project(enc.p0))
    # an adaptive solver agrees with rk4
    ref = simulate(system, x0, t, method="dopri5", rtol=1e-9, atol=1e-9)
    assert float((ref.p - traj.p).norm(dim=-1).max()) < 1e-2
    det = traj.detach()
    assert not det.x.requires_grad


# --------------------------------------------------------------------------- gradients
def _gradient_setup(
    dtype: torch.dtype,
) -> tuple[UnicycleClosedLoop, NeuralSaturation, Tensor, Tensor]:
    starts = f64([[0.0, -3.0], [0.0, 0.0], [0.0, 4.0]])
    path = paths.line(starts, torch.zeros(3, dtype=F64))
    obstacles = f64([[[12.0, 0.5, 6.0]]] * 3)
    sat = NeuralSaturation(a_max=5.0, seed=0).to(dtype)
    system = UnicycleClosedLoop(path, 2.0, sat, obstacles)
    return system, sat, system.initial_state(starts), torch.linspace(0.0, 15.0, 31, dtype=F64)


def _loss(system: UnicycleClosedLoop, x0: Tensor, t: Tensor, adjoint: bool = False) -> Tensor:
    """Eq. (26): Σ ε₂² over the samples outside 𝒩."""
    traj = simulate(system, x0, t, method="rk4", options={"step_size": 0.1}, adjoint=adjoint)
    return ((~traj.nominal) * traj.eps[..., 1] ** 2).sum()


def test_gradient_of_trajectory_loss_wrt_network_weights() -> None:
    """Finite, non-zero dL/dφ through odeint (rk4), equal to the adjoint method's and to a
    central finite difference along a random direction (float64 weights)."""
    system, sat, x0, t = _gradient_setup(torch.float64)
    params = list(sat.parameters())
    loss = _loss(system, x0, t)
    assert float(loss.detach()) > 1.0  # the obstacle forces evasive action
    grads = torch.autograd.grad(loss, params)
    for p, gr in zip(params, grads, strict=True):
        assert gr.shape == p.shape and bool(torch.isfinite(gr).all())
        assert float(gr.abs().sum()) > 0  # every layer's weights and biases get a gradient
    adj = torch.autograd.grad(_loss(system, x0, t, adjoint=True), params)
    flat = torch.cat([gr.flatten() for gr in grads])
    flat_adj = torch.cat([gr.flatten() for gr in adj])
    assert bool(torch.isfinite(flat_adj).all()) and float(flat_adj.norm()) > 0
    assert float((flat - flat_adj).norm() / flat.norm()) < 1e-4
    direction = [torch.randn(p.shape, generator=generator(60), dtype=F64) for p in params]
    h = 1e-5
    with torch.no_grad():
        vals = []
        for sign in (1.0, -1.0):
            for p, d in zip(params, direction, strict=True):
                p.add_(sign * h * d)
            vals.append(float(_loss(system, x0, t)))
            for p, d in zip(params, direction, strict=True):
                p.sub_(sign * h * d)
    fd = (vals[0] - vals[1]) / (2 * h)
    analytic = float(sum((gr * d).sum() for gr, d in zip(grads, direction, strict=True)))
    assert abs(fd - analytic) <= 1e-3 * abs(analytic) + 1e-6, (fd, analytic)


def test_gradient_with_default_float32_network() -> None:
    """The default (float32) network inside the float64 loop: finite non-zero gradients of Σ B,
    direct and adjoint."""
    system, sat, x0, t = _gradient_setup(torch.float32)
    params = list(sat.parameters())
    for adjoint in (False, True):
        traj = simulate(system, x0, t, method="rk4", options={"step_size": 0.1}, adjoint=adjoint)
        grads = torch.autograd.grad(traj.B.sum(), params)
        flat = torch.cat([gr.flatten() for gr in grads])
        assert flat.dtype == torch.float32
        assert bool(torch.isfinite(flat).all()) and float(flat.abs().sum()) > 0
    assert np.isfinite(float(traj.B.detach().max()))


def test_trajectory_guidance_in_blocks_equals_one_call() -> None:
    # the trajectory evaluates the guidance over blocks of output times (no gradient): the
    # same numbers as one call, field by field; with a gradient recorded it is one call
    from dataclasses import fields

    from safeguard_nn.guidance.law import SafeGuidance, guide_in_blocks

    path, x, obstacles, v = _random_states(30, seed=7)
    sat = NeuralSaturation(a_max=6.0, seed=2).double()  # float32 products round by batch size
    system = UnicycleClosedLoop(path, v, sat, obstacles)
    g = torch.Generator().manual_seed(8)
    xs = x + torch.randn(9, *x.shape, generator=g, dtype=F64) * 3  # (N = 9, S = 30, 3)

    def flat(guidance: object) -> dict[str, Tensor]:
        out: dict[str, Tensor] = {}
        for f in fields(guidance):  # type: ignore[arg-type]
            val = getattr(guidance, f.name)
            if isinstance(val, Tensor):
                out[f.name] = val
            else:  # the nested NominalGuidance
                out.update({f"{f.name}.{k}": t for k, t in flat(val).items()})
        return out

    with torch.no_grad():
        whole = flat(system.guide(xs))
        blocked = flat(guide_in_blocks(system.guide, xs, rows=60))  # blocks of 2 output times
        traj = system.trajectory(torch.arange(9.0, dtype=F64), xs)
    assert whole.keys() == blocked.keys() and len(whole) == 13
    for k, t in whole.items():
        assert blocked[k].shape == t.shape, k
        torch.testing.assert_close(blocked[k], t, atol=1e-13, rtol=0, msg=k)
    torch.testing.assert_close(traj.sigma, whole["sigma"], atol=1e-13, rtol=0)
    calls: list[int] = []

    def counted(x: Tensor) -> SafeGuidance:
        calls.append(x.shape[0])
        return system.guide(x)

    with torch.no_grad():
        guide_in_blocks(counted, xs, rows=60)
    assert calls == [2, 2, 2, 2, 1]
    calls.clear()
    xs_g = xs.clone().requires_grad_(True)
    rec = guide_in_blocks(counted, xs_g, rows=60)
    assert calls == [9]  # a recorded graph: one call
    (grad,) = torch.autograd.grad(rec.sigma.sum(), xs_g)
    assert grad.shape == xs.shape and bool(grad.abs().sum() > 0)
