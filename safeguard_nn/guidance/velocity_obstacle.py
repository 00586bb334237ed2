"""The velocity-obstacle filter: a course that clears every moving target for good.

For a target disc (centre c, radius R) moving at a constant velocity w and the vehicle at p
moving at the constant velocity V = v·u(χ), the separation is q(t) = c − p − (V − w)t. The
course χ is **clear** of the target when that straight-line motion never brings the vehicle
inside the disc, for all t ≥ 0:

    min_{t ≥ 0} |q − v_rel t| ≥ R,   v_rel = V − w   (the complement of the collision cone),

i.e. |q| ≥ R now, and, where the vehicle closes on the target (qᵀv_rel > 0), the closest
approach of the straight lines |q|² − (qᵀv_rel)²/|v_rel|² ≥ R². The filter keeps the course κ
of the safeguard (eq. 14, with σ_φ: the network still shapes the manoeuvre) where it is clear
of *every* moving target of the encounter at once, and otherwise takes the clear course
nearest to it from a 1° grid of turns from κ (the smaller turn first, starboard first on a
tie); where no grid course is clear of all, the one with the largest worst clearance margin
(the best effort, flagged infeasible).

**Recursive feasibility** (docs/moving_obstacles.md, "The velocity-obstacle filter"): a course
that is clear at time t is clear again at every later time when it is held — the straight
lines are the same, only later — so once one clear course exists, the filter always finds one
(itself or a nearer one), for any σ network and with any number of targets, including discs
that converge on each other. For a vehicle whose course is its command (the unicycle) at
constant speed and targets at constant velocities, the vehicle therefore never enters a target
disc from any state with a clear course (the grid's courses included). Where no clear course
exists at the start, nothing is guaranteed (a target that outruns every escape).

**A vehicle that turns at a bounded rate** (the Otter, :class:`TurnModel`): a course is clear
when the *manoeuvre* that reaches it from the current course over ground is — straight for a
delay, a constant-rate turn the shorter way, then the course's straight line — on discs
enlarged by the model's margin. Nothing is proved there (each evaluation restarts the delay);
what it does is measured (docs/moving_obstacles.md, "The Otter"). With ``starboard`` (a rule
of the road asks a starboard turn) the search takes every starboard turn before the port ones.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor

from safeguard_nn.geometry.plane import rotate, rotate_T, safe_norm, unit

__all__ = ["ARC_SAMPLES", "GRID_DEG", "STEP_MARGIN_M", "TurnModel", "clear_margin"]
__all__ += ["velocity_obstacle_filter"]

#: The filter's grid of turns from κ's course [deg]: 0, 1, −1, 2, −2, …, 179, −179, 180.
GRID_DEG = 1.0
#: Added to every target's radius in the filter [m]: within an integrator step the course is
#: re-chosen at every stage, so the step leaves the straight line the filter cleared by a few
#: µm (measured −1.8e-5 m at rk4 h = 0.1 s without it); the claim is for the true discs.
STEP_MARGIN_M = 0.01
#: Samples of each curved or delayed leg of a manoeuvre under a :class:`TurnModel`.
ARC_SAMPLES = 8
#: Candidates whose sampled arcs are checked first under a :class:`TurnModel` (the rest only
#: where none of these is clear).
SHORTLIST = 8
#: Rank bounds of the chunks the turn model's search goes through, in order (the rest last):
#: most blocked states find a clear manoeuvre within the first 60 candidates (turns up to ±30°
#: in the default order, up to 59° to starboard in the starboard-first one).
CHUNKS = (60, 180)


def _turns(dtype: torch.dtype, device: torch.device) -> Tensor:
    """The turns [rad] in order of preference: smaller first, starboard (positive) first."""
    n = round(180.0 / GRID_DEG)
    steps = [0.0]
    for i in range(1, n):
        steps += [i * GRID_DEG, -i * GRID_DEG]
    steps.append(180.0)
    return torch.tensor([math.radians(s) for s in steps], dtype=dtype, device=device)


def _dot(a: Tensor, b: Tensor) -> Tensor:
    """aᵀb over the last dimension (of size 2) by components: the filter's tensors are large
    (states × courses × samples × targets), where this is ~8× faster than a sum over it."""
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1]


def clear_margin(q: Tensor, v_rel: Tensor, radius: Tensor) -> Tensor:
    """min_{t ≥ 0} |q − v_rel t|² − R² (≥ 0: the straight-line motion stays out of the disc).

    Args:
        q: centre minus vehicle position (..., 2) [m].
        v_rel: vehicle velocity minus target velocity (..., 2) [m/s].
        radius: the disc's radius R (...) [m].
    """
    closing = _dot(q, v_rel)
    speed2 = _dot(v_rel, v_rel)
    cpa2 = _dot(q, q) - torch.where(closing > 0, closing.square() / speed2.clamp(min=1e-18), 0.0)
    return cpa2 - radius.square()


@dataclass(frozen=True)
class TurnModel:
    """How the filter assumes the vehicle reaches a course: straight on its current course for
    ``delay_s``, then a turn at the constant course rate ``rate_rad_s`` (the shorter way), then
    straight. ``rate_rad_s`` 0: the course is the command (the unicycle), reached at once."""

    rate_rad_s: float = 0.0
    delay_s: float = 0.0
    margin_m: float = 0.0
    samples: int = ARC_SAMPLES


@dataclass(frozen=True)
class _Targets:
    """The moving targets of R states: centres (R, 1, K, 2), radii with the filter's margins
    (R, 1, K), velocities (R, 1, K, 2), speeds (R, 1, K), which act (R, 1, K)."""

    c: Tensor
    radius: Tensor
    w: Tensor
    speed: Tensor
    moving: Tensor

    @staticmethod
    def of(discs: Tensor, w: Tensor, moving: Tensor, turn: TurnModel) -> _Targets:
        radius = discs[..., 2] + STEP_MARGIN_M + turn.margin_m
        wk = w.unsqueeze(-3)
        return _Targets(
            discs[..., :2].unsqueeze(-3), radius.unsqueeze(-2), wk, safe_norm(wk), moving[:, None]
        )

    def points_margin(self, pts: Tensor, times: Tensor, slack: Tensor) -> Tensor:
        """Worst |pts − c(t)|² − (R + slack)² over the samples and targets: pts (R, C, M, 2)
        at times (R, C, M), slack (R, C, M, K) → (R, C)."""
        gap = (
            pts.unsqueeze(-2) - self.c.unsqueeze(-3) - times[..., None, None] * self.w.unsqueeze(-3)
        )
        margin = _dot(gap, gap) - (self.radius.unsqueeze(-2) + slack).square()
        big = torch.finfo(pts.dtype).max
        return torch.where(self.moving.unsqueeze(-2), margin, big).amin((-1, -2))

    def line_margin(self, start: Tensor, t0: Tensor, velocity: Tensor) -> Tensor:
        """Worst :func:`clear_margin` of the straight lines from ``start`` (R, C, 2) at time
        ``t0`` (R, C) with ``velocity`` (R, C, 2) → (R, C)."""
        q = self.c + t0[..., None, None] * self.w - start.unsqueeze(-2)
        margin = clear_margin(q, velocity.unsqueeze(-2) - self.w, self.radius)
        return torch.where(self.moving, margin, torch.finfo(q.dtype).max).amin(dim=-1)


def _straight(cand: Tensor, p: Tensor, speed: Tensor, tg: _Targets) -> Tensor:
    """Each candidate's straight line from p now: cand (R, C, 2) → (R, C)."""
    zero = torch.zeros_like(cand[..., 0])
    return tg.line_margin(p[:, None].expand_as(cand), zero, speed[:, None, None] * cand)


class _Manoeuvre:
    """The manoeuvres of R states to candidate courses under a :class:`TurnModel`: the delay
    leg on the current course ``own`` (R, 2), the arc, the last straight leg."""

    def __init__(self, p: Tensor, speed: Tensor, own: Tensor, turn: TurnModel) -> None:
        self.p, self.v, self.u0, self.turn = p, speed[:, None, None], own[:, None], turn
        m = turn.samples
        # M + 1 samples per leg, its start included: every point of the leg is within half a
        # sample gap (in time) of a sample
        self.frac = torch.arange(0, m + 1, dtype=p.dtype, device=p.device) / m  # (M + 1,)
        self.p1 = p[:, None] + (self.v * turn.delay_s) * self.u0  # (R, 1, 2)

    def _delay(self, tg: _Targets) -> tuple[Tensor, Tensor, Tensor]:
        """The delay leg's samples (R, 1, M + 1, 2) (the first: the position now), their times
        (R, 1, M + 1), slacks (R, 1, M + 1, K)."""
        d = self.turn.delay_s
        tick = self.frac[:, None] * (self.v[..., 0] * d)[..., None, None]  # (R, 1, M, 1)
        pts = self.p[:, None, None] + tick * self.u0.unsqueeze(-2)
        times = (d * self.frac).expand(*pts.shape[:-1])
        slack = self._slack(torch.full_like(times[..., :1], d / self.turn.samples), tg)
        return pts, times, slack.expand(*times.shape, -1)

    def _slack(self, gap_s: Tensor, tg: _Targets) -> Tensor:
        """Half the relative distance travelled in ``gap_s`` (..., 1) [s] between two samples,
        per target (..., K): |d(p − c)/dt| ≤ v + |w|, so a sample clear by R + slack keeps the
        path within half a gap of it out of the disc."""
        return 0.5 * gap_s.unsqueeze(-1) * (self.v.unsqueeze(-1) + tg.speed.unsqueeze(-2))

    def turn_of(self, cand: Tensor) -> tuple[Tensor, Tensor]:
        """The turn δ (R, C) [rad] (starboard positive, the shorter way) and its duration [s]."""
        rel = rotate_T(self.u0, cand)
        delta = torch.atan2(rel[..., 1], rel[..., 0])
        return delta, delta.abs() / self.turn.rate_rad_s

    def _end(self, cand: Tensor) -> tuple[Tensor, Tensor]:
        """Where (R, C, 2) and when (R, C) [s] the arc ends and the last leg starts."""
        delta, duration = self.turn_of(cand)
        chord = self.v[..., 0] * duration * torch.sinc(delta / (2 * math.pi))
        end = self.p1 + chord[..., None] * rotate(self.u0, unit(delta / 2))
        return end, self.turn.delay_s + duration

    def _arc(self, cand: Tensor, tg: _Targets) -> tuple[Tensor, Tensor, Tensor]:
        """The arc's samples: after turning δf the chord is v·s·sinc(δf/2) along the
        mid-angle course, s = |δ|f / rate; every sample's disc enlarged by half the relative
        distance travelled between two samples, so the samples bound the model's continuous
        path. Points (R, C, M + 1, 2), times (R, C, M + 1), slacks (R, C, M + 1, K)."""
        delta, duration = self.turn_of(cand)
        turned = delta.unsqueeze(-1) * self.frac  # (R, C, M)
        s = duration.unsqueeze(-1) * self.frac
        chord = self.v * s * torch.sinc(turned / (2 * math.pi))
        pts = self.p1.unsqueeze(-2) + chord.unsqueeze(-1) * rotate(
            self.u0.unsqueeze(-2), unit(turned / 2)
        )
        slack = self._slack((duration / self.turn.samples)[..., None], tg)  # (R, C, 1, K)
        return pts, self.turn.delay_s + s, slack.expand(*s.shape, -1)

    def delay_margin(self, tg: _Targets) -> Tensor:
        """The delay leg (the same for every candidate), sampled: (R, 1)."""
        return tg.points_margin(*self._delay(tg))

    def final_margin(self, cand: Tensor, tg: _Targets) -> Tensor:
        """The last straight leg, from the arc's end, exact: (R, C)."""
        return tg.line_margin(*self._end(cand), self.v * cand)

    def arc_margin(self, cand: Tensor, tg: _Targets) -> Tensor:
        """The arc, sampled (:meth:`_arc`): (R, C)."""
        return tg.points_margin(*self._arc(cand, tg))

    def margin(self, cand: Tensor, tg: _Targets) -> Tensor:
        """The whole manoeuvre to each candidate, worst: (R, C)."""
        worst = torch.minimum(self.final_margin(cand, tg), self.arc_margin(cand, tg))
        return torch.minimum(worst, self.delay_margin(tg))


@dataclass(frozen=True)
class _States:
    """R flattened states: position (R, 2), speed (R,), discs (R, K, 3), target velocities
    (R, K, 2), which targets act (R, K), the current course (R, 2) or None (no turn model)."""

    p: Tensor
    speed: Tensor
    discs: Tensor
    w: Tensor
    moving: Tensor
    own: Tensor | None
    turn: TurnModel

    def rows(self, idx: Tensor) -> _States:
        """The states ``idx`` (T,) of these."""
        own = None if self.own is None else self.own[idx]
        p, v, d, w, m = (t[idx] for t in (self.p, self.speed, self.discs, self.w, self.moving))
        return _States(p, v, d, w, m, own, self.turn)

    def _parts(self) -> tuple[_Targets, _Manoeuvre | None]:
        """The targets, and the manoeuvres where there is a turn model."""
        tg = _Targets.of(self.discs, self.w, self.moving, self.turn)
        if self.own is None:
            return tg, None
        return tg, _Manoeuvre(self.p, self.speed, self.own, self.turn)

    def margin(self, cand: Tensor) -> Tensor:
        """The worst margin of each candidate (R, C, 2) → (R, C): its straight line, or with
        the turn model its whole manoeuvre."""
        tg, man = self._parts()
        return _straight(cand, self.p, self.speed, tg) if man is None else man.margin(cand, tg)

    def pick(self, cand: Tensor, rank: Tensor, side: Tensor) -> tuple[Tensor, Tensor]:
        """The index of the clear candidate of lowest ``rank`` (R, C) in each row (the order
        of preference), else of the largest worst margin among the candidates ``side`` (R, C)
        allows (with the turn model: of the turn and the last leg; the delay leg, the same for
        every candidate, would tie them all); and whether one was clear.

        With the turn model the candidates are searched in rank order in :data:`CHUNKS`
        (the rows still unresolved only), and in each chunk the arcs are sampled only for a
        shortlist: the :data:`SHORTLIST` candidates of lowest rank whose delay leg and last
        leg are clear (exact and cheap), then, if none of those is clear, for the whole chunk.
        """
        tg, man = self._parts()
        if man is None:
            worst = _straight(cand, self.p, self.speed, tg)
            return self._first(worst, rank, torch.where(side, worst, -torch.inf))
        order = torch.argsort(rank, dim=-1)  # candidates by preference, per row
        rows = len(cand)
        pick = torch.zeros(rows, dtype=torch.long, device=cand.device)
        found = torch.zeros(rows, dtype=torch.bool, device=cand.device)
        lo = 0
        for hi in (*CHUNKS, cand.shape[1]):
            hi = min(hi, cand.shape[1])
            todo = (~found).nonzero().squeeze(-1)
            if hi <= lo or not len(todo):
                break
            idx = order[todo, lo:hi]  # (T, n) candidate indices, lowest rank first
            sub = cand[todo].gather(1, idx.unsqueeze(-1).expand(-1, -1, 2))
            part = self.rows(todo)
            tg_t, man_t = part._parts()
            assert man_t is not None
            base = torch.minimum(man_t.final_margin(sub, tg_t), man_t.delay_margin(tg_t))
            score = torch.where(
                base >= 0, -torch.arange(hi - lo, device=cand.device).to(cand.dtype), -torch.inf
            )
            short = score.topk(min(SHORTLIST, hi - lo), dim=-1).indices  # (T, N)
            first, ok = part._clear_first(sub, base, short, tg_t, man_t)
            rest = (~ok & (base >= 0).any(dim=-1)).nonzero().squeeze(-1)
            if len(rest):  # beyond the shortlist: the whole chunk
                whole = torch.arange(hi - lo, device=cand.device).expand(len(rest), -1)
                sub_r, base_r = sub[rest], base[rest]
                part_r = part.rows(rest)
                tg_r, man_r = part_r._parts()
                assert man_r is not None
                first[rest], ok[rest] = part_r._clear_first(sub_r, base_r, whole, tg_r, man_r)
            hit = todo[ok]
            pick[hit] = idx[ok].gather(1, first[ok][:, None]).squeeze(-1)
            found[hit] = True
            lo = hi
        rest = (~found).nonzero().squeeze(-1)
        if len(rest):  # nothing clear: the largest worst margin of the turn and the last leg
            part = self.rows(rest)  # (the delay leg, the same for every candidate, left out)
            tg_r, man_r = part._parts()
            assert man_r is not None
            c_r = cand[rest]
            after = torch.minimum(man_r.final_margin(c_r, tg_r), man_r.arc_margin(c_r, tg_r))
            pick[rest] = torch.where(side[rest], after, -torch.inf).argmax(dim=-1)
        return pick, found

    @staticmethod
    def _clear_first(
        sub: Tensor, base: Tensor, short: Tensor, tg: _Targets, man: _Manoeuvre
    ) -> tuple[Tensor, Tensor]:
        """Among the columns ``short`` (T, N) of ``sub`` (T, n, 2), in that order, the first
        whose whole manoeuvre is clear (its column in ``sub``) and whether there was one."""
        cands = sub.gather(1, short.unsqueeze(-1).expand(-1, -1, 2))
        clear = torch.minimum(base.gather(1, short), man.arc_margin(cands, tg)) >= 0
        ok = clear.any(dim=-1)
        at = torch.argmax(clear.to(torch.int8), -1, keepdim=True)
        return short.gather(1, at).squeeze(-1), ok

    @staticmethod
    def _first(worst: Tensor, rank: Tensor, effort: Tensor) -> tuple[Tensor, Tensor]:
        """The clear column (worst ≥ 0) of lowest rank, else the largest ``effort``; whether
        one was clear."""
        clear = worst >= 0
        ok = clear.any(dim=-1)
        first = torch.argmin(torch.where(clear, rank, rank.shape[-1]), -1)
        return torch.where(ok, first, torch.argmax(effort, -1)), ok


def velocity_obstacle_filter(
    course: Tensor,
    p: Tensor,
    speed: Tensor,
    discs: Tensor,
    velocity: Tensor,
    moving: Tensor,
    own: Tensor | None = None,
    turn: TurnModel | None = None,
    starboard: Tensor | None = None,
) -> tuple[Tensor, Tensor]:
    """κ's course where it is clear of every moving target, else the nearest clear one.

    The grid is searched only for the states where κ's course is not clear.

    Args:
        course: the safeguard's unit course κ (..., S, 2).
        p: the vehicle's position (..., S, 2) [m].
        speed: its speed v (..., S) [m/s].
        discs: the targets' discs now, (north, east, radius) (..., S, K, 3) [m].
        velocity: their velocities (S, K, 2) [m/s].
        moving: (S, K) bool, the targets the filter acts on (a static disc is κ's alone).
        own: the vehicle's current course over ground, unit (..., S, 2); with ``turn``'s rate
            > 0 a course is clear when the manoeuvre that reaches it from there is.
        turn: how a course is reached (:class:`TurnModel`; default: at once).
        starboard: (..., S) bool, states whose search prefers turns to starboard of κ (all of
            them first, smallest first, then the port ones): where a rule of the road asks a
            starboard turn (``safeguard.side=colreg``); a clear port course still beats none.

    Returns:
        ``(course, feasible)``: the filtered unit course (..., S, 2) and whether it is clear of
        every moving target (..., S).
    """
    lead = course.shape[:-1]
    k = discs.shape[-2]
    flat = (
        course.reshape(-1, 2),
        p.expand(*lead, 2).reshape(-1, 2),
        speed.expand(lead).reshape(-1),
        discs.expand(*lead, k, 3).reshape(-1, k, 3),
        velocity.to(course.dtype).expand(*lead, k, 2).reshape(-1, k, 2),
        moving.expand(*lead, k).reshape(-1, k),
    )
    turn = turn or TurnModel()
    u0 = None if own is None or turn.rate_rad_s <= 0 else own.expand(*lead, 2).reshape(-1, 2)
    states = _States(*flat[1:], u0, turn)
    now = states.margin(flat[0].unsqueeze(-2)).squeeze(-1) >= 0  # κ's course clear
    out, feasible = flat[0].clone(), now.clone()
    rows = (~now).nonzero().squeeze(-1)
    if len(rows):
        turns = _turns(course.dtype, course.device)
        cand = rotate(unit(turns), flat[0][rows].unsqueeze(-2))
        rank = torch.arange(len(turns), device=course.device).expand(len(rows), -1)
        if starboard is not None:  # starboard turns 0°, 1°, …, 180° first, then −1°, …, −179°
            deg = torch.round(torch.rad2deg(turns)).long()
            sb = torch.where(deg >= 0, deg, 180 - deg)
            first = starboard.expand(lead).reshape(-1)[rows]
            rank = torch.where(first[:, None], sb, rank)
            side = ~first[:, None] | (deg >= 0)  # nothing clear: the best effort on the rule's side
        else:
            side = torch.ones_like(rank, dtype=torch.bool)
        pick, ok = states.rows(rows).pick(cand, rank, side)
        out[rows] = cand[torch.arange(len(rows), device=cand.device), pick]
        feasible[rows] = ok
    return out.reshape(course.shape), feasible.reshape(lead)
