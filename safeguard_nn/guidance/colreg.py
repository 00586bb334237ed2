"""COLREG encounter classification and compliance for moving disc obstacles (other vessels).

Conventions are the package's (:mod:`safeguard_nn.geometry.plane`): NED plane, vectors
(north, east) [m]; angles [rad] from North towards East, so a course χ points along
(cos χ, sin χ) and an *increasing* course is a turn to starboard. Obstacles are discs with rows
(north, east, radius) at t = 0 moving at a constant velocity (north, east) [m/s]: the centre at
time t is ``centre + t · velocity``.

Side convention of the safeguard κ = sζ + side·√(1 − s²)·Sζ, eq. (14), with ζ = z_o the unit
vector from the obstacle centre to the vessel: ``side = -1`` (:data:`STARBOARD`) turns to
starboard and keeps the obstacle on the vessel's port side, since (Sκ)ᵀ(−ζ) = side·√(1 − s²).

Rules cited are the COLREGs (IMO 1972, as amended): Rule 7 (risk of collision), Rule 13
(overtaking), Rule 14 (head-on), Rule 15 (crossing), Rule 16 (give-way vessel) and Rule 17
(stand-on vessel).
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

from safeguard_nn.geometry.plane import S, angle, dot, safe_norm, ssa, unit

__all__ = [
    "BEAM_SECTOR_RAD",
    "CROSSING_GIVE_WAY",
    "CROSSING_STAND_ON",
    "HEAD_ON",
    "HEAD_ON_BEARING_RAD",
    "HEAD_ON_COURSE_RAD",
    "OVERTAKEN",
    "OVERTAKING",
    "PORT",
    "PORT_ALTERATION_RAD",
    "RISK_FACTOR",
    "RULES",
    "SAFE",
    "SITUATIONS",
    "STARBOARD",
    "STATIC",
    "STATIC_SPEED_MPS",
    "classify",
    "compliance",
    "required_side",
]

#: ``side`` of κ, eq. (14), that turns to starboard (obstacle kept on the vessel's port side).
STARBOARD = -1
#: ``side`` of κ that turns to port.
PORT = 1

# Situation codes, from own ship's point of view (index into SITUATIONS and RULES).
SAFE = 0  #: no risk of collision (diverging, or CPA beyond risk_factor · radius)
STATIC = 1  #: obstacle slower than STATIC_SPEED_MPS: no vessel to apply the rules to
HEAD_ON = 2  #: Rule 14: both alter course to starboard, pass port to port
CROSSING_GIVE_WAY = 3  #: Rule 15/16: target on own starboard side, own ship keeps out of the way
CROSSING_STAND_ON = 4  #: Rule 15/17: target on own port side, own ship stands on
OVERTAKING = 5  #: Rule 13: own ship overtakes the target and keeps out of its way
OVERTAKEN = 6  #: Rule 13/17: the target overtakes own ship, own ship stands on

SITUATIONS = (
    "SAFE",
    "STATIC",
    "HEAD_ON",
    "CROSSING_GIVE_WAY",
    "CROSSING_STAND_ON",
    "OVERTAKING",
    "OVERTAKEN",
)
RULES = ("-", "-", "Rule 14", "Rule 15", "Rule 15/17", "Rule 13", "Rule 13/17")

#: Speed [m/s] below which an obstacle counts as static (≈ 0.1 kn, below any current drift).
STATIC_SPEED_MPS = 0.05
#: A pair has risk of collision (Rule 7) when the straight-line CPA is ahead in time and its
#: distance is at most RISK_FACTOR · radius (the disc radius already holds the safety margin).
RISK_FACTOR = 2.0
#: Relative bearing [rad] of the beam + 22.5°: a vessel seen at |bearing| > 112.5° is "more than
#: 22.5° abaft the beam", in the stern sector of ±67.5° (Rule 13(b), the sternlight's arc).
BEAM_SECTOR_RAD = math.radians(112.5)
#: Head-on tolerance on |course difference − 180°| [rad] ("reciprocal or nearly reciprocal",
#: Rule 14(a)). 15° is wider than the 1°–3° sidelight overlap of Annex I 9(a)(i), since
#: Rule 14(c) says a vessel in doubt shall assume head-on, and narrow enough that fine-bow
#: crossings stay Rule 15 (a common choice in COLREG-aware collision avoidance).
HEAD_ON_COURSE_RAD = math.radians(15.0)
#: Head-on tolerance on each vessel's relative bearing of the other [rad] ("ahead or nearly
#: ahead", Rule 14(b)); required of both vessels, so the head-on test is symmetric.
HEAD_ON_BEARING_RAD = math.radians(15.0)
#: Largest port alteration [rad] from the initial course that a stand-on vessel may make and
#: still comply with Rule 17(c) (absorbs course-keeping noise of ≈ a few degrees).
PORT_ALTERATION_RAD = math.radians(10.0)


def _direction(v: Tensor, speed: Tensor) -> Tensor:
    """``v / speed`` where speed > 0, else 0 (no NaN): unit direction of a velocity."""
    pos = speed > 0
    return torch.where(pos.unsqueeze(-1), v / torch.where(pos, speed, 1.0).unsqueeze(-1), 0.0)


def classify(
    own_position: Tensor,
    own_course: Tensor,
    own_speed: Tensor,
    obstacles: Tensor,
    velocity: Tensor,
    risk_factor: float = RISK_FACTOR,
    static_speed: float = STATIC_SPEED_MPS,
) -> Tensor:
    """COLREG situation of each (own ship, target) pair at t = 0.

    With β the bearing of the target from own ship, χ_o own course and χ_t = angle(velocity):
    α_o = ssa(β − χ_o) is the relative bearing of the target (positive to starboard) and
    α_t = ssa(β + π − χ_t) the target's relative bearing of own ship. In order of precedence:

    1. STATIC: target speed < ``static_speed``.
    2. SAFE: no risk of collision (Rule 7) for straight-line motion (own ship at own_speed along
       own_course, target at its velocity): time to CPA ≤ 0 (diverging or no relative motion),
       or CPA distance > ``risk_factor`` · radius.
    3. OVERTAKING (Rule 13(a), which takes precedence over Rules 14–15): own ship is more than
       22.5° abaft the target's beam, |α_t| > :data:`BEAM_SECTOR_RAD` (Rule 13(b)), and faster
       along the target's course: v_oᵀu_t > |v_t|. OVERTAKEN: the same with the roles swapped,
       |α_o| > BEAM_SECTOR_RAD and v_tᵀu_o > own_speed. The two exclude each other.
    4. HEAD_ON (Rule 14): |ssa(χ_t − χ_o − π)| ≤ :data:`HEAD_ON_COURSE_RAD` and both
       |α_o|, |α_t| ≤ :data:`HEAD_ON_BEARING_RAD`.
    5. Crossing (Rule 15): CROSSING_GIVE_WAY if α_o ∈ (0, BEAM_SECTOR_RAD] (target on own
       starboard side), else CROSSING_STAND_ON. A target abaft the beam that is not faster along
       own course lands here as stand-on: it is the one coming up from astern (Rule 13(c)).

    Args:
        own_position: own ship's NED position [m], (S, 2).
        own_course: own course χ_o [rad], (S,).
        own_speed: own speed [m/s], (S,).
        obstacles: target discs (north, east, radius) [m] at t = 0, (S, K, 3).
        velocity: target velocities (north, east) [m/s], (S, K, 2).
        risk_factor: CPA distance, in radii, beyond which a pair is SAFE [-].
        static_speed: speed [m/s] below which a target is STATIC.

    Returns:
        Situation codes (S, K), dtype long.
    """
    centre, radius = obstacles[..., :2], obstacles[..., 2]
    u_o = unit(own_course).unsqueeze(-2)  # (S, 1, 2)
    v_o = own_speed[..., None, None] * u_o
    d = centre - own_position.unsqueeze(-2)  # own ship -> target, (S, K, 2)
    speed_t = safe_norm(velocity)
    u_t = _direction(velocity, speed_t)
    chi_o = own_course.unsqueeze(-1)
    chi_t = angle(velocity)
    bearing = angle(d)
    alpha_o = ssa(bearing - chi_o)
    alpha_t = ssa(bearing + math.pi - chi_t)

    w = velocity - v_o  # target velocity relative to own ship
    w2 = dot(w, w)
    moving_rel = w2 > 0
    t_cpa = torch.where(moving_rel, -dot(d, w) / torch.where(moving_rel, w2, 1.0), 0.0)
    d_cpa = safe_norm(d + t_cpa.unsqueeze(-1) * w)
    risk = (t_cpa > 0) & (d_cpa <= risk_factor * radius)

    own_overtakes = (alpha_t.abs() > BEAM_SECTOR_RAD) & (dot(v_o, u_t) > speed_t)
    target_overtakes = (alpha_o.abs() > BEAM_SECTOR_RAD) & (
        dot(velocity, u_o) > own_speed[..., None]
    )
    head_on = (
        (ssa(chi_t - chi_o - math.pi).abs() <= HEAD_ON_COURSE_RAD)
        & (alpha_o.abs() <= HEAD_ON_BEARING_RAD)
        & (alpha_t.abs() <= HEAD_ON_BEARING_RAD)
    )
    give_way = (alpha_o > 0) & (alpha_o <= BEAM_SECTOR_RAD)

    code = torch.where(give_way, CROSSING_GIVE_WAY, CROSSING_STAND_ON)
    code = torch.where(head_on, HEAD_ON, code)
    code = torch.where(target_overtakes, OVERTAKEN, code)
    code = torch.where(own_overtakes, OVERTAKING, code)
    code = torch.where(risk, code, SAFE)
    code = torch.where(speed_t < static_speed, STATIC, code)
    return code.to(torch.long)


def required_side(situation: Tensor, dtype: torch.dtype | None = None) -> Tensor:
    """Evasion side of κ, eq. (14), that the rules require, per pair; float (S, K).

    :data:`STARBOARD` (−1) for HEAD_ON (Rule 14(a)), CROSSING_GIVE_WAY (Rule 15: avoid crossing
    ahead, so turn to starboard and pass astern) and CROSSING_STAND_ON (Rule 17(c): a stand-on
    vessel that must act shall not turn to port for a vessel on her own port side). 0 ("either
    side", the law keeps its default sgn side) for OVERTAKING, OVERTAKEN (Rule 13 leaves the
    side free), SAFE and STATIC.

    Args:
        situation: codes from :func:`classify`, (S, K) long.
        dtype: float dtype of the result; None is torch's default dtype.
    """
    dtype = torch.get_default_dtype() if dtype is None else dtype
    starboard = (
        (situation == HEAD_ON) | (situation == CROSSING_GIVE_WAY) | (situation == CROSSING_STAND_ON)
    )
    one = torch.full(situation.shape, float(STARBOARD), dtype=dtype, device=situation.device)
    return torch.where(starboard, one, torch.zeros_like(one))


def _at(x: Tensor, index: Tensor) -> Tensor:
    """``x[index[s, k], s, k, ...]`` for x (N, S, K, ...) and index (S, K)."""
    idx = index.unsqueeze(0)
    for _ in range(x.dim() - 3):
        idx = idx.unsqueeze(-1)
    return torch.gather(x, 0, idx.expand(1, *x.shape[1:])).squeeze(0)


def compliance(
    t: Tensor,
    p: Tensor,
    course: Tensor,
    obstacles: Tensor,
    velocity: Tensor,
    situation: Tensor,
) -> Tensor:
    """Whether a simulated trajectory complies with the rule of each pair's situation.

    The CPA sample n* of a pair is the sample (first on ties) with the smallest distance
    |p(t_n) − centre(t_n)| of own ship to the moving target centre. Tests, per situation:

    * HEAD_ON (Rule 14): at n* the target is on own PORT side: the cross product
      h × d = h_n d_e − h_e d_n = (S h)ᵀd < 0, with h = unit(course) and d the vector from own
      ship to the target centre (S h points to starboard).
    * CROSSING_GIVE_WAY (Rules 15, 16): the HEAD_ON test *and* own ship never crossed ahead of
      the target. In the target's frame (along-track a = rᵀu_t, cross-track b = rᵀS u_t of own
      ship's position r relative to the target centre, u_t the target's course) own ship crosses
      the target's track where b changes sign between two samples; it crossed ahead when a,
      linearly interpolated at that crossing, is > 0. Passing astern or turning away complies.
    * CROSSING_STAND_ON (Rule 17(c)): own ship never altered course to port by more than
      :data:`PORT_ALTERATION_RAD`, ssa(course(t_n) − course(t_0)) ≥ −PORT_ALTERATION_RAD, for
      every n ≤ n* (up to the CPA time).
    * OVERTAKING, OVERTAKEN (Rules 13, 17): own ship kept clear, the clearance
      |p − centre(t)| − r ≥ 0 at every sample.
    * SAFE, STATIC: NaN, no rule applies.

    Args:
        t: sample times [s], (N,), increasing.
        p: own ship's positions [m], (N, S, 2).
        course: own ship's course [rad] at the samples, (N, S).
        obstacles: target discs (north, east, radius) [m] at t = 0, (S, K, 3).
        velocity: target velocities (north, east) [m/s], (S, K, 2).
        situation: codes from :func:`classify`, (S, K) long.

    Returns:
        (S, K) in p's dtype: 1.0 complied, 0.0 not complied, NaN where no rule applies.
    """
    if not t.shape[0] == p.shape[0] == course.shape[0]:
        raise ValueError(
            f"t, p and course need the same sample count, got {t.shape}, {p.shape}, {course.shape}"
        )
    radius = obstacles[..., 2]
    centre = obstacles[..., :2] + t[:, None, None, None] * velocity  # (N, S, K, 2)
    d = centre - p.unsqueeze(-2)  # own ship -> target
    dist = safe_norm(d)  # (N, S, K)
    n_cpa = dist.argmin(dim=0)  # (S, K)

    h = unit(course).unsqueeze(-2).expand_as(d)
    port = dot(S(_at(h, n_cpa)), _at(d, n_cpa)) < 0

    u_t = _direction(velocity, safe_norm(velocity))
    r = -d
    a, b = dot(r, u_t), dot(r, S(u_t))
    neg = b < 0
    flip = neg[1:] != neg[:-1]
    lam = b[:-1] / torch.where(flip, b[:-1] - b[1:], 1.0)
    a_cross = a[:-1] + lam * (a[1:] - a[:-1])
    crossed_ahead = (flip & (a_cross > 0)).any(dim=0)

    alteration = ssa(course - course[:1]).unsqueeze(-1)  # (N, S, 1)
    step = torch.arange(t.shape[0], device=t.device)[:, None, None]
    turned_port = ((alteration < -PORT_ALTERATION_RAD) & (step <= n_cpa)).any(dim=0)

    kept_clear = dist.min(dim=0).values - radius >= 0

    nan = torch.full(situation.shape, math.nan, dtype=p.dtype, device=p.device)
    out = nan
    for code, ok in (
        (HEAD_ON, port),
        (CROSSING_GIVE_WAY, port & ~crossed_ahead),
        (CROSSING_STAND_ON, ~turned_port),
        (OVERTAKING, kept_clear),
        (OVERTAKEN, kept_clear),
    ):
        out = torch.where(situation == code, ok.to(p.dtype), out)
    return out
