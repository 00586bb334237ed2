"""Reference paths p_r(θ): regular (|p_r'| = 1), C¹, through the waypoints, correct projection."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest
import torch
from torch import Tensor

from safeguard_nn.geometry import paths
from safeguard_nn.geometry.paths import Path
from tests.conftest import f64, generator, uniform

pytestmark = pytest.mark.usefixtures("single_thread")

WAYPOINT_SETS: list[list[list[float]]] = [
    [[0.0, 0.0], [40.0, 10.0], [60.0, 60.0], [20.0, 90.0]],  # gentle turns
    [[0.0, 0.0], [30.0, 0.0], [30.0, 30.0], [0.0, 30.0], [0.0, 5.0]],  # right angles
    [[0.0, 0.0], [50.0, 0.0], [5.0, 3.0], [60.0, 8.0]],  # two hairpins (~170° turns)
    [[10.0, -5.0], [-20.0, 15.0], [-25.0, 60.0], [15.0, 70.0], [60.0, 40.0], [70.0, -10.0]],
    [[0.0, 0.0], [20.0, 0.0], [0.0, 0.0], [20.0, 0.0]],  # exact reversals (bisector ⟂ legs)
]


def _lines() -> Path:
    return paths.line(f64([[0.0, 0.0], [10.0, -5.0], [-30.0, 7.0]]), f64([0.0, 2.0, -2.5]))


def _circles() -> Path:
    return paths.circle(
        f64([[0.0, 0.0], [50.0, -20.0], [-10.0, 30.0], [5.0, 5.0]]),
        f64([10.0, 35.0, 3.0, 80.0]),
        torch.tensor([True, False, True, False]),
        f64([0.0, 1.0, -2.0, 3.0]),
    )


def _mixed() -> Path:
    return paths.concat([_lines(), _circles(), paths.waypoints([f64(w) for w in WAYPOINT_SETS])])


def _theta_range(path: Path, pad: float = 30.0) -> tuple[Tensor, Tensor]:
    """Per path a θ interval covering every piece (a full turn of a circle) plus ``pad``."""
    finite = torch.isfinite(path.start)
    end = torch.where(finite, path.start, torch.zeros_like(path.start)).max(dim=1).values
    is_circle = (finite.sum(dim=1) == 1) & (path.curvature[:, 0] != 0)
    turn = 2 * math.pi / path.curvature[:, 0].abs().clamp(min=1e-12)
    end = torch.where(is_circle, turn, end)
    return -pad * torch.ones_like(end), end + pad


def _member(path: Path, i: int) -> Path:
    """Path i of a batch, alone (a batch of one)."""
    sl = slice(i, i + 1)
    return Path(path.start[sl], path.origin[sl], path.heading[sl], path.curvature[sl])


def _grid(path: Path, n: int, pad: float = 30.0) -> Tensor:
    """θ grid (n, S), one column per path over its :func:`_theta_range`."""
    lo, hi = _theta_range(path, pad)
    u = torch.linspace(0.0, 1.0, n, dtype=torch.float64)[:, None]
    return lo + u * (hi - lo)


def _point(path: Path, theta: float | Tensor, i: int) -> Tensor:
    """p_r(θ) of path i alone (θ scalar)."""
    return _member(path, i).evaluate(f64([float(theta)]))[0][0]


def _tangent(path: Path, theta: float | Tensor, i: int) -> Tensor:
    """p_r'(θ) of path i alone (θ scalar)."""
    return _member(path, i).evaluate(f64([float(theta)]))[1][0]


def _ternary_min(f: Callable[[float], float], lo: float, hi: float, iters: int = 80) -> float:
    for _ in range(iters):
        m1, m2 = lo + (hi - lo) / 3, hi - (hi - lo) / 3
        if f(m1) < f(m2):
            hi = m2
        else:
            lo = m1
    return 0.5 * (lo + hi)


def _closest_distance(path: Path, q: Tensor, n: int = 120001) -> Tensor:
    """Brute force: distance from q (S, 2) to each path (dense θ grid, then refinement)."""
    th = _grid(path, n, pad=300.0)
    p, _ = path.evaluate(th)
    d = (p - q).norm(dim=-1)
    best = d.argmin(dim=0)
    dist = torch.empty(path.batch_size, dtype=torch.float64)
    for i in range(path.batch_size):
        k = int(best[i])
        lo, hi = float(th[max(k - 1, 0), i]), float(th[min(k + 1, n - 1), i])

        def f(t: float, i: int = i) -> float:
            return float((_point(path, t, i) - q[i]).norm())

        dist[i] = min(f(_ternary_min(f, lo, hi)), float(d[k, i]))
    return dist


def test_shapes_dtype_and_batching() -> None:
    path = _mixed()
    assert path.batch_size == 12
    theta = uniform(generator(0), (4, 5, 12), -50, 200)
    p, dp = path.evaluate(theta)
    assert p.shape == dp.shape == (4, 5, 12, 2)
    assert p.dtype == dp.dtype == torch.float64
    flat_p, flat_dp = path.evaluate(theta.reshape(20, 12))
    torch.testing.assert_close(p.reshape(20, 12, 2), flat_p, atol=0, rtol=0)
    torch.testing.assert_close(dp.reshape(20, 12, 2), flat_dp, atol=0, rtol=0)
    torch.testing.assert_close(path.tangent(theta), dp, atol=0, rtol=0)


def test_unit_speed_everywhere() -> None:
    path = _mixed()
    theta = torch.cat((_grid(path, 20001), uniform(generator(1), (2000, 12), -1e3, 1e3)))
    _, dp = path.evaluate(theta)
    torch.testing.assert_close(
        dp.norm(dim=-1), torch.ones(theta.shape).double(), atol=1e-14, rtol=0
    )


def test_derivative_matches_central_finite_differences() -> None:
    path = _mixed()
    theta = torch.cat((_grid(path, 3001), uniform(generator(2), (1000, 12), -100, 300)))
    h = 1e-6
    p_plus, _ = path.evaluate(theta + h)
    p_minus, _ = path.evaluate(theta - h)
    _, dp = path.evaluate(theta)
    fd = (p_plus - p_minus) / (2 * h)
    assert float((fd - dp).norm(dim=-1).max()) < 2e-6


def test_c1_on_a_fine_grid() -> None:
    """No jump in p or p' anywhere: steps of δ move p by ≤ δ and p' by ≤ κ_max·δ (κ_max ≤ 1/3)."""
    path = _mixed()
    theta = _grid(path, 200001)
    step = theta[1] - theta[0]  # (S,)
    p, dp = path.evaluate(theta)
    dpos = (p[1:] - p[:-1]).norm(dim=-1) / step
    dtan = (dp[1:] - dp[:-1]).norm(dim=-1) / step
    assert float(dpos.max()) <= 1.0 + 1e-9
    assert float(dpos.min()) >= 1.0 - 1e-3  # regular: never stalls
    assert float(dtan.max()) <= 1.0 / 3.0 + 1e-6, float(dtan.max())


def test_c1_across_every_joint() -> None:
    path = _mixed()
    joints = [
        (i, float(s)) for i in range(path.batch_size) for s in path.start[i] if math.isfinite(s)
    ]
    assert len(joints) > 40
    for d in (1e-7, 1e-10):
        for i, s in joints:
            a, b = _point(path, s - d, i), _point(path, s + d, i)
            ta, tb = _tangent(path, s - d, i), _tangent(path, s + d, i)
            assert float((b - a).norm()) <= 2 * d + 1e-12, (i, s)
            assert float((tb - ta).norm()) <= 2 * d + 1e-12, (i, s)


def test_line_is_a_line() -> None:
    origin = f64([[0.0, 0.0], [10.0, -5.0], [-30.0, 7.0]])
    heading = f64([0.0, 2.0, -2.5])
    path = paths.line(origin, heading)
    theta = uniform(generator(3), (500, 3), -1e3, 1e3)
    p, dp = path.evaluate(theta)
    direction = torch.stack((torch.cos(heading), torch.sin(heading)), dim=-1)
    torch.testing.assert_close(p, origin + theta[..., None] * direction, atol=1e-11, rtol=0)
    torch.testing.assert_close(dp, direction.expand_as(dp), atol=1e-15, rtol=0)
    # heading 0 is North in NED
    p, dp = paths.line(f64([[1.0, 2.0]]), f64([0.0])).evaluate(f64([[5.0]]))
    torch.testing.assert_close(p, f64([[[6.0, 2.0]]]))
    torch.testing.assert_close(dp, f64([[[1.0, 0.0]]]))


def test_circle_points_lie_on_the_circle_and_turn_in_the_requested_direction() -> None:
    centre = f64([[0.0, 0.0], [50.0, -20.0], [-10.0, 30.0], [5.0, 5.0]])
    radius = f64([10.0, 35.0, 3.0, 80.0])
    clockwise = torch.tensor([True, False, True, False])
    start = f64([0.0, 1.0, -2.0, 3.0])
    path = paths.circle(centre, radius, clockwise, start)
    theta = torch.linspace(-200, 800, 20001, dtype=torch.float64)[:, None].expand(-1, 4)
    p, dp = path.evaluate(theta)
    rel = p - centre
    torch.testing.assert_close(rel.norm(dim=-1), radius.expand(theta.shape), atol=1e-11, rtol=0)
    # θ = 0 is at the bearing start_angle from the centre
    p0, _ = path.evaluate(torch.zeros(4, dtype=torch.float64))
    ref0 = centre + radius[:, None] * torch.stack((torch.cos(start), torch.sin(start)), -1)
    torch.testing.assert_close(p0, ref0, atol=1e-12, rtol=0)
    # direction: the bearing from the centre (atan2(east, north)) increases for a clockwise
    # circle on a north-up chart, at the rate 1/r
    bearing = np.unwrap(np.arctan2(rel[..., 1].numpy(), rel[..., 0].numpy()), axis=0)
    rate = np.diff(bearing, axis=0) / np.diff(theta.numpy(), axis=0)
    sign = np.where(clockwise.numpy(), 1.0, -1.0)
    np.testing.assert_allclose(rate, np.broadcast_to(sign / radius.numpy(), rate.shape), rtol=1e-6)
    # tangent ⟂ radius; cross(p', p'') > 0 (starboard turn) for clockwise
    torch.testing.assert_close(
        (rel * dp).sum(-1), torch.zeros(theta.shape).double(), atol=1e-10, rtol=0
    )
    h = 1e-4
    ddp = (path.evaluate(theta + h)[1] - path.evaluate(theta - h)[1]) / (2 * h)
    cross = dp[..., 0] * ddp[..., 1] - dp[..., 1] * ddp[..., 0]
    np.testing.assert_allclose(
        cross.numpy(), np.broadcast_to(sign / radius.numpy(), cross.shape), rtol=1e-6
    )
    # periodic with period 2πr
    p_next, _ = path.evaluate(theta + 2 * math.pi * radius)
    torch.testing.assert_close(p_next, p, atol=1e-9, rtol=0)


def test_circle_hand_checked_tangents() -> None:
    cw = paths.circle(f64([[0.0, 0.0]]), f64([10.0]), True)
    ccw = paths.circle(f64([[0.0, 0.0]]), f64([10.0]), False)
    for path, east in ((cw, 1.0), (ccw, -1.0)):
        p, dp = path.evaluate(torch.zeros(1, dtype=torch.float64))
        torch.testing.assert_close(p, f64([[10.0, 0.0]]))  # due North of the centre
        torch.testing.assert_close(dp, f64([[0.0, east]]), atol=1e-15, rtol=0)  # E (cw) / W (ccw)
        quarter, _ = path.evaluate(f64([5.0 * math.pi]))  # a quarter turn later
        torch.testing.assert_close(quarter, f64([[0.0, 10.0 * east]]), atol=1e-12, rtol=0)


def _waypoint_passes(path: Path, i: int, pts: Tensor) -> list[tuple[float, float]]:
    """(θ, distance) of the path's successive closest approaches to the waypoints, in order.

    Searched over θ: on a fine grid the first pass within 0.05 m after the previous waypoint's
    pass (paths may revisit a point), refined by ternary search.
    """
    single = _member(path, i)
    lo, hi = (float(x[0]) for x in _theta_range(single))
    theta = torch.linspace(lo, hi, 200001, dtype=torch.float64)
    p = single.evaluate(theta[:, None])[0][:, 0]
    out = []
    prev = -math.inf
    for w in pts:
        d = (p - w).norm(dim=-1)
        near = (d < 0.05) & (theta > prev)
        if not bool(near.any()):
            out.append((math.nan, float(d[theta > prev].min())))
            continue
        k0 = int(torch.nonzero(near)[0])
        k1 = k0
        while k1 + 1 < len(theta) and bool(near[k1 + 1]):
            k1 += 1
        k = k0 + int(d[k0 : k1 + 1].argmin())

        def dist(t: float, w: Tensor = w) -> float:
            return float((_point(single, t, 0) - w).norm())

        t_star = _ternary_min(
            dist,
            float(theta[max(k - 1, 0)]),
            float(theta[min(k + 1, len(theta) - 1)]),
        )
        out.append((t_star, dist(t_star)))
        prev = float(theta[k1]) + 1e-3
    return out


@pytest.mark.parametrize("k", range(len(WAYPOINT_SETS)))
def test_waypoint_path_passes_through_every_waypoint_in_order(k: int) -> None:
    pts = f64(WAYPOINT_SETS[k])
    path = paths.waypoints(pts)
    passes = _waypoint_passes(path, 0, pts)
    thetas = [t for t, _ in passes]
    assert max(d for _, d in passes) < 1e-9, passes
    assert thetas == sorted(thetas)
    assert abs(thetas[0]) < 1e-6  # θ = 0 at the first waypoint
    # straight extensions along the first and last legs
    d0 = (pts[1] - pts[0]) / (pts[1] - pts[0]).norm()
    d1 = (pts[-1] - pts[-2]) / (pts[-1] - pts[-2]).norm()
    back = -uniform(generator(k), 50, 0.0, 100.0)
    p, dp = path.evaluate(back[:, None])
    torch.testing.assert_close(p[:, 0], pts[0] + back[:, None] * d0, atol=1e-10, rtol=0)
    torch.testing.assert_close(dp[:, 0], d0.expand(50, 2), atol=1e-12, rtol=0)
    fwd = thetas[-1] + uniform(generator(k + 10), 50, 0.0, 100.0)
    p, dp = path.evaluate(fwd[:, None])
    torch.testing.assert_close(
        p[:, 0], pts[-1] + (fwd - thetas[-1])[:, None] * d1, atol=1e-8, rtol=0
    )
    torch.testing.assert_close(dp[:, 0], d1.expand(50, 2), atol=1e-12, rtol=0)


def test_random_waypoint_paths_pass_through_their_waypoints() -> None:
    g = generator(20)
    sets = []
    for j in range(12):
        w = 2 + j % 5
        sets.append(torch.cumsum(torch.randn(w, 2, generator=g, dtype=torch.float64) * 30, 0))
    path = paths.waypoints(sets)
    for i, pts in enumerate(sets):
        passes = _waypoint_passes(path, i, pts)
        assert max(d for _, d in passes) < 1e-9, (i, passes)


def test_interior_tangent_bisects_the_legs() -> None:
    pts = f64(WAYPOINT_SETS[0])
    path = paths.waypoints(pts)
    for (t, _), j in zip(_waypoint_passes(path, 0, pts)[1:-1], range(1, len(pts) - 1), strict=True):
        a = (pts[j] - pts[j - 1]) / (pts[j] - pts[j - 1]).norm()
        b = (pts[j + 1] - pts[j]) / (pts[j + 1] - pts[j]).norm()
        bis = (a + b) / (a + b).norm()
        tangent = _tangent(path, t, 0)
        torch.testing.assert_close(tangent, bis, atol=1e-7, rtol=0)


def test_project_matches_brute_force_search() -> None:
    path = _mixed()
    g = generator(30)
    lo, hi = _theta_range(path)
    for _ in range(3):
        anchor, _ = path.evaluate(lo + (hi - lo) * torch.rand(12, generator=g, dtype=torch.float64))
        q = anchor + torch.randn(12, 2, generator=g, dtype=torch.float64) * 15
        theta = path.project(q)
        assert theta.shape == (12,)
        d_proj = (path.evaluate(theta)[0] - q).norm(dim=-1)
        d_best = _closest_distance(path, q)
        torch.testing.assert_close(d_proj, d_best, atol=1e-7, rtol=0)
    # a point on the path projects onto itself
    theta_true = lo + (hi - lo) * torch.rand(12, generator=g, dtype=torch.float64)
    on, _ = path.evaluate(theta_true)
    d = (path.evaluate(path.project(on))[0] - on).norm(dim=-1)
    assert float(d.max()) < 1e-8


def test_project_circle_closed_form() -> None:
    path = _circles()
    centre = f64([[0.0, 0.0], [50.0, -20.0], [-10.0, 30.0], [5.0, 5.0]])
    radius = f64([10.0, 35.0, 3.0, 80.0])
    q = centre + torch.randn(4, 2, generator=generator(31), dtype=torch.float64) * 40
    p = path.evaluate(path.project(q))[0]
    ref = centre + radius[:, None] * (q - centre) / (q - centre).norm(dim=-1, keepdim=True)
    torch.testing.assert_close(p, ref, atol=1e-10, rtol=0)


@pytest.mark.parametrize(
    "pts",
    [
        [[0.0, 0.0], [-9.0, -8.0]],
        [[-5.111358351344596, 13.808563134384931], [-46.74962854492801, 6.702812671653955]],
        [[0.0, 0.0], [-9.0, -8.0], [-18.0, -16.0], [-27.0, -24.0]],
    ],
)
def test_project_on_straight_waypoint_legs(pts: list[list[float]]) -> None:
    """Projection onto straight legs (two waypoints, or collinear waypoints).

    Known bug (reported): the biarc of a straight leg gets a curvature of ~1e-17 instead of 0
    from rounding in ``_arc_to``; ``project`` then treats it as an arc of radius ~1e17 m whose
    angular projection is meaningless, and returns a far-from-closest θ. For
    ``waypoints([[0, 0], [-9, -8]]).project([[-1.25, -3.0]])`` it returns θ = 4.531 (distance
    2.137 m) instead of θ = 2.927 (distance 1.412 m).
    """
    w = f64(pts)
    path = paths.waypoints(w)
    d = (w[-1] - w[0]) / (w[-1] - w[0]).norm()
    normal = torch.stack((-d[1], d[0]))
    along = torch.linspace(-0.2, 1.2, 15, dtype=torch.float64) * (w[-1] - w[0]).norm()
    q = w[0] + along[:, None] * d + 1.5 * normal
    theta = paths.concat([path] * 15).project(q)
    torch.testing.assert_close(theta, along, atol=1e-9, rtol=0)


def test_concat_mixed_batch_evaluates_each_member_like_alone() -> None:
    members = [
        _lines(),
        _circles(),
        paths.waypoints([f64(w) for w in WAYPOINT_SETS[:2]]),
        paths.waypoints(WAYPOINT_SETS[3]),
    ]
    mixed = paths.concat(members)
    assert mixed.batch_size == sum(m.batch_size for m in members)
    g = generator(40)
    theta = uniform(g, (7, mixed.batch_size), -50, 300)
    q = torch.randn(mixed.batch_size, 2, generator=g, dtype=torch.float64) * 40
    p, dp = mixed.evaluate(theta)
    proj = mixed.project(q)
    col = 0
    for m in members:
        sl = slice(col, col + m.batch_size)
        pm, dpm = m.evaluate(theta[:, sl])
        torch.testing.assert_close(p[:, sl], pm, atol=0, rtol=0)
        torch.testing.assert_close(dp[:, sl], dpm, atol=0, rtol=0)
        torch.testing.assert_close(proj[sl], m.project(q[sl]), atol=0, rtol=0)
        col += m.batch_size


def test_waypoints_input_forms_agree() -> None:
    pts = WAYPOINT_SETS[0]
    a = paths.waypoints(pts)  # one path as nested lists
    b = paths.waypoints(f64(pts))  # one (W, 2) tensor
    c = paths.waypoints(f64([pts, pts]))  # (S, W, 2) tensor
    d = paths.waypoints([f64(pts), f64(WAYPOINT_SETS[1])])  # list of tensors, different W
    # nested lists, one (W, 2) list per path (documented; not covered by the type hint)
    e = paths.waypoints([pts, WAYPOINT_SETS[1]])  # type: ignore[arg-type]
    assert (a.batch_size, b.batch_size, c.batch_size, d.batch_size, e.batch_size) == (1, 1, 2, 2, 2)
    theta = uniform(generator(41), (100, 1), -20, 150)
    ref = a.evaluate(theta)[0]
    torch.testing.assert_close(b.evaluate(theta)[0], ref, atol=0, rtol=0)
    torch.testing.assert_close(c.evaluate(theta.expand(-1, 2))[0][:, 1:], ref, atol=0, rtol=0)
    torch.testing.assert_close(d.evaluate(theta.expand(-1, 2))[0][:, :1], ref, atol=0, rtol=0)
    th2 = theta.expand(-1, 2)
    torch.testing.assert_close(e.evaluate(th2)[0], d.evaluate(th2)[0], atol=0, rtol=0)


@pytest.mark.parametrize(
    "pts",
    [
        [[0.0, 0.0], [0.0, 0.0]],
        [[0.0, 0.0], [10.0, 5.0], [10.0, 5.0], [20.0, 0.0]],
        [[1.0, 1.0]],
        [[0.0, 0.0], [math.nan, 1.0]],
        [[0.0, 0.0], [math.inf, 1.0]],
    ],
)
def test_waypoints_reject_invalid_input(pts: list[list[float]]) -> None:
    with pytest.raises(ValueError):
        paths.waypoints(f64(pts))


@pytest.mark.parametrize("radius", [0.0, -1.0, math.inf, math.nan])
def test_circle_rejects_bad_radius(radius: float) -> None:
    with pytest.raises(ValueError):
        paths.circle(f64([[0.0, 0.0]]), f64([radius]))
    with pytest.raises(ValueError):
        paths.circle(f64([[0.0, 0.0], [1.0, 1.0]]), f64([5.0, radius]))


def test_line_rejects_non_finite() -> None:
    with pytest.raises(ValueError):
        paths.line(f64([[0.0, math.nan]]), f64([0.0]))
    with pytest.raises(ValueError):
        paths.line(f64([[0.0, 0.0]]), f64([math.inf]))


def test_concat_rejects_empty() -> None:
    with pytest.raises(ValueError):
        paths.concat([])


def _piece_index_reference(path: Path, theta: Tensor) -> Tensor:
    """Brute force, per scenario and θ: the last piece whose start is ≤ θ (piece 0 below all)."""
    idx = torch.zeros(theta.shape, dtype=torch.long)
    for n in range(theta.shape[0]):
        for i in range(theta.shape[1]):
            for k in range(path.start.shape[1]):
                if float(path.start[i, k]) <= float(theta[n, i]):
                    idx[n, i] = k
    return idx


@pytest.mark.parametrize("unroll", [True, False])
def test_piece_selection_is_the_last_piece_started(
    unroll: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Both piece searches (the where chain up to UNROLL_PIECES pieces, searchsorted above)
    select the brute-force piece, exactly at the joints too, and so give the same p_r, p_r'."""
    path = _mixed()
    monkeypatch.setattr(paths, "UNROLL_PIECES", 64 if unroll else 0)
    th = _grid(path, 61)
    finite = torch.where(torch.isfinite(path.start), path.start, torch.zeros_like(path.start))
    th = torch.cat((th, finite.T), dim=0)  # θ exactly at every joint: the later piece
    s0, p0, psi0, k = path._piece(th)
    idx = _piece_index_reference(path, th)
    rows = torch.arange(path.batch_size).expand_as(idx)
    start = torch.where(torch.isfinite(path.start), path.start, torch.zeros_like(path.start))
    assert torch.equal(s0, start[rows, idx])
    assert torch.equal(psi0, path.heading[rows, idx])
    assert torch.equal(k, path.curvature[rows, idx])
    assert torch.equal(p0, path.origin[rows, idx])
    p, dp = path.evaluate(th)
    monkeypatch.setattr(paths, "UNROLL_PIECES", 0 if unroll else 64)
    p2, dp2 = path.evaluate(th)
    assert torch.equal(p, p2) and torch.equal(dp, dp2)


@pytest.mark.parametrize("unroll", [True, False])
def test_piece_selection_with_infinite_and_repeated_starts(
    unroll: bool, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A hand-built table: first start −∞, a repeated start (an empty piece) and +∞ padding."""
    monkeypatch.setattr(paths, "UNROLL_PIECES", 64 if unroll else 0)
    inf = math.inf
    path = Path(
        start=f64([[-inf, 0.0, 5.0, 5.0, inf]]),
        origin=f64([[[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [3.0, 0.0], [4.0, 0.0]]]),
        heading=f64([[0.1, 0.2, 0.3, 0.4, 0.5]]),
        curvature=f64([[0.0, 0.01, 0.02, 0.03, 0.04]]),
    )
    th = f64([[-1e9], [-10.0], [-1e-300], [0.0], [4.999999], [5.0], [7.0], [1e12]])
    s0, p0, psi0, k = path._piece(th)
    piece = [0, 0, 0, 1, 1, 3, 3, 3]  # the last start ≤ θ; −∞ reads as 0
    assert s0[:, 0].tolist() == [0.0, 0.0, 0.0, 0.0, 0.0, 5.0, 5.0, 5.0]
    assert psi0[:, 0].tolist() == [0.1 * (i + 1) for i in piece]
    assert k[:, 0].tolist() == [0.01 * i for i in piece]
    assert p0[:, 0, 0].tolist() == [float(i) for i in piece]
