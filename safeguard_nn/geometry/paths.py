"""Batched, regular, C¹ reference paths p_r(θ) with their derivative p_r'(θ) (paper §2).

Every path is stored in one representation: a sequence of *pieces of constant curvature*
(straight segments have curvature 0, arcs have curvature ±1/radius), parametrised by arc length.
Hence θ is in metres and |p_r'(θ)| = 1 for every θ, so every path is regular everywhere, and the
tangent is continuous at the joints (C¹). The first piece extends backwards to θ → −∞ and the last
piece forwards to θ → +∞, so p_r is defined on all of ℝ as the paper requires.

One :class:`Path` holds a batch of S paths (one per scenario); the paths of a batch may be of
different kinds (line, circle, waypoints) and have different numbers of pieces: shorter tables
are padded with pieces that start at θ = +∞ and are therefore never selected.

Conventions: positions are NED (north, east) in metres, headings/courses are in radians from North
towards East; a *clockwise* circle (as seen on a north-up chart) has positive curvature, i.e. the
course angle increases along it (a starboard turn).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import torch
from torch import Tensor

from safeguard_nn.geometry.plane import S, dot, unit, where_chain

__all__ = ["UNROLL_PIECES", "Path", "circle", "concat", "line", "waypoints"]

#: Longest piece table searched by a ``torch.where`` chain instead of ``searchsorted``
#: (:meth:`Path._piece`).
UNROLL_PIECES = 16


@dataclass(frozen=True)
class Path:
    """A batch of S piecewise-constant-curvature paths parametrised by arc length.

    Attributes:
        start: (S, K) arc length θ [m] at which each piece starts (ascending; +∞ for padding).
        origin: (S, K, 2) NED position [m] of each piece's start.
        heading: (S, K) course angle [rad] of the tangent at each piece's start.
        curvature: (S, K) signed curvature [1/m]; > 0 turns clockwise on the chart (starboard).
    """

    start: Tensor
    origin: Tensor
    heading: Tensor
    curvature: Tensor

    @property
    def batch_size(self) -> int:
        """Number of paths S in the batch."""
        return int(self.start.shape[0])

    def to(self, dtype: torch.dtype | None = None, device: torch.device | None = None) -> Path:
        """Copy of the path with its tables converted to ``dtype``/``device``."""
        return Path(
            self.start.to(dtype=dtype, device=device),
            self.origin.to(dtype=dtype, device=device),
            self.heading.to(dtype=dtype, device=device),
            self.curvature.to(dtype=dtype, device=device),
        )

    def _piece(self, theta: Tensor) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        """Gather the piece tables at the piece containing θ; θ has shape (..., S).

        The piece is the last one whose start is ≤ θ [m] (the first one for θ below every
        start), as ``searchsorted(start, θ, right=True) − 1`` clamped at 0 gives it. A batch
        of single-piece paths (lines, circles) reads the table directly; up to
        :data:`UNROLL_PIECES` pieces the search is a chain of ``torch.where`` over the pieces,
        which keeps the compiled right-hand side free of indirect indexing (and vectorisable
        across scenarios, docs/benchmarks.md step 19); longer tables, and every trace for
        TorchScript or ``torch.export`` (whose piece count stays a free dimension), use
        ``searchsorted`` and ``gather`` (:func:`~safeguard_nn.geometry.plane.where_chain`). Same
        values either way; no gradient flows through the selection.
        """
        shape = theta.shape
        n = self.start.shape[-1]
        if n == 1:
            s_1 = self.start[..., 0]
            s0 = torch.where(torch.isfinite(s_1), s_1, torch.zeros_like(s_1)).expand(shape)
            psi0 = self.heading[..., 0].expand(shape)
            k = self.curvature[..., 0].expand(shape)
            p0 = self.origin[..., 0, :].expand(*shape, 2)
            return s0, p0, psi0, k
        if where_chain(n, UNROLL_PIECES):
            th = theta.detach()
            s0 = self.start[..., 0].expand(shape)
            psi0 = self.heading[..., 0].expand(shape)
            k = self.curvature[..., 0].expand(shape)
            p0 = self.origin[..., 0, :].expand(*shape, 2)
            for j in range(1, n):
                sj = self.start[..., j]
                take = th >= sj
                s0 = torch.where(take, sj, s0)
                psi0 = torch.where(take, self.heading[..., j], psi0)
                k = torch.where(take, self.curvature[..., j], k)
                p0 = torch.where(take.unsqueeze(-1), self.origin[..., j, :], p0)
            s0 = torch.where(torch.isfinite(s0), s0, torch.zeros_like(s0))
            return s0, p0, psi0, k
        start = self.start.expand(*shape, n).contiguous()
        idx = torch.searchsorted(start, theta.detach().unsqueeze(-1).contiguous(), right=True)
        idx = (idx - 1).clamp(min=0)
        s0 = torch.gather(start, -1, idx).squeeze(-1)
        s0 = torch.where(torch.isfinite(s0), s0, torch.zeros_like(s0))
        psi0 = torch.gather(self.heading.expand_as(start), -1, idx).squeeze(-1)
        k = torch.gather(self.curvature.expand_as(start), -1, idx).squeeze(-1)
        org = self.origin.expand(*shape, *self.origin.shape[-2:])
        p0 = torch.gather(org, -2, idx.unsqueeze(-1).expand(*shape, 1, 2)).squeeze(-2)
        return s0, p0, psi0, k

    def evaluate(self, theta: Tensor) -> tuple[Tensor, Tensor]:
        """Evaluate ``p_r(θ)`` and ``p_r'(θ)``.

        Args:
            theta: path parameter [m], shape (..., S) (trailing dim = this batch).

        Returns:
            ``(p_r, dp_r)``, each of shape (..., S, 2): position [m] and derivative (unit vector).
        """
        s0, p0, psi0, k = self._piece(theta)
        ds = theta - s0
        half = 0.5 * k * ds
        # ∫₀^ds (cos, sin)(ψ0 + k u) du = ds · sinc(k ds / 2) · (cos, sin)(ψ0 + k ds / 2)
        chord = ds * torch.sinc(half / math.pi)
        p = p0 + chord.unsqueeze(-1) * unit(psi0 + half)
        dp = unit(psi0 + k * ds)
        return p, dp

    def tangent(self, theta: Tensor) -> Tensor:
        """Unit tangent τ(θ) = p_r'/|p_r'| (eq. 2), shape (..., S, 2)."""
        _, dp = self.evaluate(theta)
        return dp

    def project(self, p: Tensor) -> Tensor:
        """Path parameter θ [m] of the point of the path closest to ``p`` (S, 2).

        Computed per piece in closed form (segment or arc, the first/last pieces unbounded) and
        minimised over the pieces; returns shape (S,). Used to start scenarios on the path.
        """
        start, org, psi0, k = self.start, self.origin, self.heading, self.curvature
        finite = torch.isfinite(start)
        s_lo = torch.where(finite, start, torch.zeros_like(start))
        nxt = torch.cat((start[:, 1:], torch.full_like(start[:, :1], math.inf)), dim=1)
        length = torch.where(torch.isfinite(nxt), nxt - s_lo, torch.full_like(s_lo, math.inf))
        lo = torch.zeros_like(s_lo)
        lo[:, 0] = -math.inf
        hi = length
        pe = p.unsqueeze(1)
        d = pe - org
        t0 = unit(psi0)
        # straight pieces: orthogonal projection onto the line, clamped to the piece
        u_line = dot(d, t0).clamp(lo, hi)
        # arcs: centre c = o + (1/k) S t0; arc length to the angular projection, clamped
        safe_k = torch.where(k == 0, torch.ones_like(k), k)
        centre = org + S(t0) / safe_k.unsqueeze(-1)
        a0 = torch.atan2(*(org - centre).unbind(-1)[::-1])
        a1 = torch.atan2(*(pe - centre).unbind(-1)[::-1])
        turn = torch.sign(safe_k)
        dphi = torch.remainder(turn * (a1 - a0), 2 * math.pi)  # angle travelled along the arc
        u_arc = dphi / safe_k.abs()
        full = 2 * math.pi / safe_k.abs()
        # a point "behind" the arc start may be nearer to the start than to the end
        u_arc = torch.where((u_arc > hi) & (full - u_arc < u_arc - hi), lo.clamp(min=0), u_arc)
        u_arc = torch.minimum(u_arc, torch.where(torch.isfinite(hi), hi, u_arc))
        u = torch.where(k == 0, u_line, u_arc)
        u = torch.where(torch.isfinite(u), u, torch.zeros_like(u))
        theta = s_lo + u
        theta = torch.where(finite, theta, torch.zeros_like(theta))
        q, _ = self.evaluate(theta.transpose(0, 1))
        dist = (q.transpose(0, 1) - pe).norm(dim=-1)
        dist = torch.where(finite, dist, torch.full_like(dist, math.inf))
        best = dist.argmin(dim=1, keepdim=True)
        return torch.gather(theta, 1, best).squeeze(1)


def _as_batch(x: Tensor | Sequence[float] | float, dims: int) -> Tensor:
    t = torch.as_tensor(x, dtype=torch.float64)
    while t.dim() < dims:
        t = t.unsqueeze(0)
    return t


def _check_finite(name: str, t: Tensor) -> None:
    if not bool(torch.isfinite(t).all()):
        raise ValueError(f"path {name} must be finite, got {t.tolist()}")


def _check_points(name: str, t: Tensor) -> None:
    """A batch of S ≥ 1 finite NED points, shape (S, 2)."""
    if t.dim() != 2 or t.shape[-1] != 2 or t.shape[0] < 1:
        raise ValueError(f"path {name} must have shape (S >= 1, 2), got {tuple(t.shape)}")
    _check_finite(name, t)


def line(origin: Tensor | Sequence[float], heading: Tensor | float) -> Path:
    """Straight lines through ``origin`` (S, 2) [m] with course ``heading`` (S,) [rad].

    θ = 0 at the origin; the line is unbounded in both directions.
    """
    o = _as_batch(origin, 2)
    _check_points("origin", o)
    h = _as_batch(heading, 1).expand(o.shape[0])
    _check_finite("heading", h)
    zeros = torch.zeros_like(h)
    return Path(zeros[:, None], o[:, None, :].clone(), h[:, None].clone(), zeros[:, None])


def circle(
    center: Tensor | Sequence[float],
    radius: Tensor | float,
    clockwise: Tensor | bool = True,
    start_angle: Tensor | float = 0.0,
) -> Path:
    """Circles around ``center`` (S, 2) [m] with ``radius`` (S,) [m] > 0.

    Args:
        center: NED centre [m].
        radius: radius [m], must be positive.
        clockwise: direction of travel as seen on a north-up chart (True: starboard turn).
        start_angle: bearing [rad] from the centre of the point where θ = 0 (0: due North).
    """
    c = _as_batch(center, 2)
    _check_points("center", c)
    n = c.shape[0]
    r = _as_batch(radius, 1).expand(n)
    cw = torch.as_tensor(clockwise, dtype=torch.bool).reshape(-1).expand(n)
    a = _as_batch(start_angle, 1).expand(n)
    _check_finite("start_angle", a)
    if not bool((r > 0).all()) or not bool(torch.isfinite(r).all()):
        raise ValueError(f"circle radius must be positive and finite, got {r.tolist()}")
    sign = torch.where(cw, 1.0, -1.0).to(torch.float64)
    o = c + r[:, None] * unit(a)
    h = a + sign * (math.pi / 2)
    zeros = torch.zeros_like(r)
    return Path(zeros[:, None], o[:, None, :], h[:, None], (sign / r)[:, None])


def _arc_to(a: Tensor, t: Tensor, b: Tensor) -> tuple[float, float]:
    """Arc from point ``a`` with unit tangent ``t`` through ``b``: (curvature, arc length)."""
    c = b - a
    chord = float(c.norm())
    cross = float(t[0] * c[1] - t[1] * c[0])  # > 0: b lies to starboard of the tangent
    phi = math.atan2(cross, float(dot(t, c)))  # half the turning angle
    if abs(phi) < 1e-12:  # straight: exactly zero curvature (projection relies on k == 0)
        return 0.0, chord
    length = chord * phi / math.sin(phi)
    return 2.0 * phi / length, length


def waypoints(
    points: Tensor
    | Sequence[Sequence[float]]
    | Sequence[Sequence[Sequence[float]]]
    | Sequence[Tensor],
) -> Path:
    """C¹ paths through waypoints, built from biarcs (two tangent circular arcs per leg).

    The path passes *through* every waypoint. The tangent at an interior waypoint bisects the
    directions of its two legs; at the end points it points along the first/last leg. Each leg is
    the equal-parameter biarc between its end points and tangents (straight if they are aligned).
    Before the first and after the last waypoint the path continues as a straight line along the
    end tangent, so θ ∈ ℝ, with θ = 0 at the first waypoint.

    Args:
        points: one (W, 2) tensor/sequence (W ≥ 2) per path, or a (S, W, 2) tensor; NED [m].
            Consecutive waypoints must be distinct.
    """
    if isinstance(points, Tensor) and points.dim() == 3:
        batch = list(points.to(torch.float64).unbind(0))
    elif isinstance(points, Tensor):
        batch = [points.to(torch.float64)]
    else:
        first = points[0]
        nested = isinstance(first, Tensor) and first.dim() == 2
        nested = nested or (not isinstance(first, Tensor) and isinstance(first[0], Sequence))
        raw = list(points) if nested else [points]
        batch = [torch.as_tensor(w, dtype=torch.float64) for w in raw]
    return concat([_waypoint_path(w) for w in batch])


def _waypoint_path(w: Tensor) -> Path:
    if w.dim() != 2 or w.shape[-1] != 2 or w.shape[0] < 2:
        raise ValueError(f"waypoints need shape (W >= 2, 2), got {tuple(w.shape)}")
    _check_finite("waypoints", w)
    legs = w[1:] - w[:-1]
    lengths = legs.norm(dim=-1)
    if bool((lengths <= 1e-9).any()):
        i = int(torch.nonzero(lengths <= 1e-9)[0])
        raise ValueError(f"waypoints {i} and {i + 1} coincide: {w[i].tolist()}")
    dirs = legs / lengths[:, None]
    tangents = [dirs[0]]
    for i in range(1, w.shape[0] - 1):
        bis = dirs[i - 1] + dirs[i]
        tangents.append(S(dirs[i - 1]) if float(bis.norm()) < 1e-9 else bis / bis.norm())
    tangents.append(dirs[-1])

    def heading_of(t: Tensor) -> float:
        return math.atan2(float(t[1]), float(t[0]))

    # piece 0: zero-length straight piece at θ = 0 that carries the backward extension (θ < 0)
    starts, origins = [0.0], [w[0]]
    headings, curv = [heading_of(tangents[0])], [0.0]
    s = 0.0
    for i in range(w.shape[0] - 1):
        p0, t0, p1, t1 = w[i], tangents[i], w[i + 1], tangents[i + 1]
        v = p1 - p0
        denom = 2.0 * (1.0 - float(dot(t0, t1)))
        if denom < 1e-12:  # parallel end tangents
            d = float(dot(v, v)) / (4.0 * float(dot(v, t1)))
        else:
            vt = float(dot(v, t0 + t1))
            d = (-vt + math.sqrt(vt * vt + denom * float(dot(v, v)))) / denom
        pm = 0.5 * (p0 + d * t0 + p1 - d * t1)  # join point of the equal-parameter biarc
        k1, l1 = _arc_to(p0, t0, pm)
        starts.append(s)
        origins.append(p0)
        headings.append(heading_of(t0))
        curv.append(k1)
        s += l1
        # second arc: built backwards from p1 (tangent -t1) through pm, then traversed forwards,
        # so that it ends exactly with tangent t1 at the waypoint.
        kb, lb = _arc_to(p1, -t1, pm)
        starts.append(s)
        origins.append(pm)
        headings.append(heading_of(t1) + kb * lb)
        curv.append(-kb)
        s += lb
    starts.append(s)  # straight extension after the last waypoint
    origins.append(w[-1])
    headings.append(heading_of(tangents[-1]))
    curv.append(0.0)
    f64 = torch.float64
    return Path(
        torch.tensor([starts], dtype=f64),
        torch.stack(origins)[None],
        torch.tensor([headings], dtype=f64),
        torch.tensor([curv], dtype=f64),
    )


def concat(paths: Sequence[Path], pieces: int = 0) -> Path:
    """Concatenate path batches (of any kinds) into one batch, padding the piece tables to the
    longest one, or to ``pieces`` if that is more (fixed shapes across batches)."""
    if not paths:
        raise ValueError("concat needs at least one path")
    k = max(pieces, *(p.start.shape[1] for p in paths))
    parts: list[tuple[Tensor, Tensor, Tensor, Tensor]] = []
    for p in paths:
        pad = k - p.start.shape[1]
        n = p.start.shape[0]
        dt = p.start.dtype
        parts.append(
            (
                torch.cat((p.start, torch.full((n, pad), math.inf, dtype=dt)), 1),
                torch.cat((p.origin, p.origin[:, -1:, :].expand(n, pad, 2)), 1),
                torch.cat((p.heading, p.heading[:, -1:].expand(n, pad)), 1),
                torch.cat((p.curvature, torch.zeros((n, pad), dtype=dt)), 1),
            )
        )
    return Path(*(torch.cat(cols, 0) for cols in zip(*parts, strict=True)))
