"""The Imazu benchmark (22 standard encounters) as scaled encounters.

The cases ship as package data (``safeguard_nn/scenarios/data/imazu.json``, read with
:mod:`importlib.resources`, so an installed package finds them; ``benchmarks/imazu.json`` in a
checkout is a link to the same file).

The cases are full scale (own ship ≈ 10 m/s, targets km away; NED positions relative to the own
ship's start, ``course_deg`` from North to East); our vehicles are small (Otter: steady 1.4–3.2
m/s, turning radius ≈ 10 m). :class:`ImazuScale` scales distances × ``length_scale`` (default
0.01), speeds × ``speed_scale = own_speed_mps / own ship's speed`` (default 2.0 / 10 = 0.2; one
factor for the own ship and every target, so every speed ratio is kept and, positions being
scaled about one point, every bearing, course and encounter angle) and times × ``time_scale =
length_scale / speed_scale`` (default 0.05). E.g. imazu01 (head-on): target 13,060 m ahead →
130.6 m, 10 m/s → 2 m/s, ``t_end_s`` 700 s → 35 s (the other 21 cases: 1000 s → 50 s). Each
target is a disc of radius ``target_radius_m × length_scale``, default 850 m → 8.5 m: the
obstacle radius of the paper's scenarios and, at full scale, close to the half nautical mile
(926 m) usual as a passing distance; every target of the 22 cases passes within 850 m of the
own ship if neither manoeuvres, so each one is a conflict.

Constant-velocity obstacles only: a target sails straight at speed × speed_scale along its
first waypoint leg (``target_course="waypoints"``, the default: the source's ships sail their
waypoints) or along ``course_deg`` (``"course"``). Where its waypoints turn (or, with
``"course"``, its first leg differs from its course by > 1°) one warning names the case
(shipped file: no target turns; 32 of 51 targets' ``course_deg`` differ by 3.4°–22.7° from their
legs, and sailing the legs gives the designed near-collisions, closest approaches 0–4.6 m).

Schema: ``{"cases": [{name, type, t_end_s, own_ship: SHIP, target_ships: [SHIP, ...]}]}``, SHIP
= ``{north, east, speed_mps, course_deg, waypoints: [[n, e], ...]}``; optional: ``name``
(``caseNN``), ``type`` (""), the own ship's ``north``/``east`` (0), ``course_deg`` where a
waypoint leg gives it, ``waypoints`` (none: a line along the course). Other top-level keys
(``source``, ``frame``, ...) are ignored; unknown keys of a case or ship are errors.
"""

from __future__ import annotations

import difflib
import itertools
import json
import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass
from importlib import resources
from importlib.resources.abc import Traversable
from pathlib import Path as FilePath
from typing import Any, Literal

import yaml

from safeguard_nn.errors import ConfigError
from safeguard_nn.geometry import paths
from safeguard_nn.scenarios.encounter_set import Encounter

log = logging.getLogger(__name__)

__all__ = ["ImazuCase", "ImazuScale", "ImazuShip", "imazu_encounters"]
__all__ += ["imazu_horizon_s", "load_imazu", "packaged_imazu", "parse_imazu", "scaled_t_end_s"]
__all__ += ["select_cases"]

#: Largest difference [deg] between a target's course and its first leg before a warning.
COURSE_TOLERANCE_DEG = 1.0
#: Known keys of a case and of a ship: True where required.
CASE_KEYS = {"name": False, "type": False, "t_end_s": True, "own_ship": True, "target_ships": True}
SHIP_KEYS = dict(north=True, east=True, speed_mps=True, course_deg=False, waypoints=False)
TargetCourse = Literal["course", "waypoints"]


@dataclass(frozen=True)
class ImazuScale:
    """How a full-scale case maps onto the model (module docstring): ``own_speed_mps`` [m/s]
    is the vehicle's speed for the own ship's, ``length_scale`` [-] model metres per full-scale
    metre, ``target_radius_m`` [m] each target's safety radius at full scale (850 m → 8.5 m)."""

    own_speed_mps: float = 2.0
    length_scale: float = 0.01
    target_radius_m: float = 850.0

    def __post_init__(self) -> None:
        for key in ("own_speed_mps", "length_scale", "target_radius_m"):
            _number(getattr(self, key), f"scenario.{key}", 0.0, strict=True)

    @property
    def radius_m(self) -> float:
        """Scaled radius of every target disc [m]."""
        return self.target_radius_m * self.length_scale

    def speed_scale(self, own_ship_speed_mps: float) -> float:
        """Model speed per full-scale speed [-] for a case whose own ship sails this speed."""
        return self.own_speed_mps / own_ship_speed_mps

    def time_scale(self, own_ship_speed_mps: float) -> float:
        """Model seconds per full-scale second [-]: length_scale / speed_scale."""
        return self.length_scale * own_ship_speed_mps / self.own_speed_mps


@dataclass(frozen=True)
class ImazuShip:
    """One ship at full scale: position (north, east) [m], speed [m/s], course [deg, N→E],
    waypoints ((north, east), ...) [m], possibly none."""

    north: float
    east: float
    speed_mps: float
    course_deg: float
    waypoints: tuple[tuple[float, float], ...] = ()

    def leg_course_deg(self) -> float | None:
        """Course [deg] of the first leg (position → the waypoint if only one); None: no leg."""
        w = self.waypoints
        if len(w) == 1:
            w = ((self.north, self.east), w[0])
        if len(w) < 2 or math.dist(w[0], w[1]) <= 1e-9:
            return None
        return math.degrees(math.atan2(w[1][1] - w[0][1], w[1][0] - w[0][0])) % 360.0

    def turns(self) -> bool:
        """Whether the waypoint legs change direction (by more than 0.1°)."""
        d = [math.atan2(b[1] - a[1], b[0] - a[0]) for a, b in itertools.pairwise(self.waypoints)]
        return any(abs(math.degrees(math.remainder(x - d[0], math.tau))) > 0.1 for x in d[1:])


@dataclass(frozen=True)
class ImazuCase:
    """One case at full scale: name, type (HO, CR_GW, CR_SO, OT_ing, MS, ...), horizon [s]."""

    name: str
    type: str
    t_end_s: float
    own_ship: ImazuShip
    target_ships: tuple[ImazuShip, ...]


def _number(value: Any, field: str, lo: float | None = None, strict: bool = False) -> float:
    """A finite number (≥ lo, or > lo if strict); ConfigError naming ``field`` otherwise."""
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ConfigError(f"{field} must be a finite number, got {value!r}")
    if lo is not None and (value <= lo if strict else value < lo):
        raise ConfigError(f"{field} must be {'>' if strict else '>='} {lo:g}, got {value!r}")
    return float(value)


def _mapping(value: Any, field: str, allowed: dict[str, bool]) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise ConfigError(f"{field} must be a mapping, got {value!r}")
    for key in value:
        if key not in allowed:
            close = difflib.get_close_matches(str(key), list(allowed), n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise ConfigError(f"{field}.{key} is not a known field{hint}")
    if missing := [k for k, required in allowed.items() if required and k not in value]:
        raise ConfigError(f"{field}.{missing[0]} is required")
    return value


def _ship(value: Any, field: str, own: bool) -> ImazuShip:
    d = _mapping(value, field, {**SHIP_KEYS, "north": not own, "east": not own})
    north = _number(d.get("north", 0.0), f"{field}.north")
    east = _number(d.get("east", 0.0), f"{field}.east")
    speed = _number(d["speed_mps"], f"{field}.speed_mps", 0.0, strict=own)
    raw = d.get("waypoints")
    if raw is not None and (not isinstance(raw, list) or not raw):
        raise ConfigError(f"{field}.waypoints must be a non-empty list of [north, east], got {raw}")
    pts: list[tuple[float, float]] = []
    for i, p in enumerate(raw or []):
        f = f"{field}.waypoints[{i}]"
        if not isinstance(p, list) or len(p) != 2:
            raise ConfigError(f"{f} must be [north, east] in m, got {p!r}")
        pts.append((_number(p[0], f"{f}[0]"), _number(p[1], f"{f}[1]")))
        if i and math.dist(pts[-2], pts[-1]) <= 1e-9:
            raise ConfigError(f"{f} coincides with waypoints[{i - 1}] {list(pts[-1])}")
    course = ImazuShip(north, east, speed, math.nan, tuple(pts)).leg_course_deg()
    if d.get("course_deg") is not None:
        course = _number(d["course_deg"], f"{field}.course_deg")
    elif course is None:
        raise ConfigError(f"{field}.course_deg is required (no waypoint leg gives the course)")
    return ImazuShip(north, east, speed, course, tuple(pts))


def _case(raw: Any, name: str) -> ImazuCase:
    c = _mapping(raw, "", CASE_KEYS)
    if bad := [k for k in ("name", "type") if not isinstance(c.get(k, ""), str)]:
        raise ConfigError(f".{bad[0]} must be a string, got {c[bad[0]]!r}")
    t_end = _number(c["t_end_s"], ".t_end_s", 0.0, strict=True)
    own = _ship(c["own_ship"], ".own_ship", own=True)
    targets = c["target_ships"]
    if not isinstance(targets, list) or not targets:
        raise ConfigError(f".target_ships must be a non-empty list, got {targets!r}")
    ships = tuple(_ship(t, f".target_ships[{k}]", own=False) for k, t in enumerate(targets))
    return ImazuCase(name, str(c.get("type", "")), t_end, own, ships)


def parse_imazu(data: Any, source: str = "<imazu>") -> list[ImazuCase]:
    """Validate data read from JSON/YAML (schema: module docstring) into cases.

    Raises ConfigError ``SOURCE: cases[i] (name).field ...`` for the first invalid field.
    """
    if not isinstance(data, dict) or not isinstance(data.get("cases"), list) or not data["cases"]:
        raise ConfigError(f"{source}: expected a mapping with a non-empty list `cases`")
    out: list[ImazuCase] = []
    for i, raw in enumerate(data["cases"]):
        name = raw.get("name", f"case{i + 1:02d}") if isinstance(raw, dict) else f"case{i + 1:02d}"
        where = f"{source}: cases[{i}] ({name})"
        try:
            case = _case(raw, name)
        except ConfigError as err:
            raise ConfigError(f"{where}{err}") from err
        if any(c.name == name for c in out):
            raise ConfigError(f"{where}.name: {name!r} appears twice")
        out.append(case)
    return out


def packaged_imazu() -> Traversable:
    """The 22 Imazu cases shipped with the package (package data, ``importlib.resources``)."""
    return resources.files("safeguard_nn.scenarios").joinpath("data", "imazu.json")


def load_imazu(path: str | FilePath | None = None) -> list[ImazuCase]:
    """Read (``.json``: JSON, else YAML) and validate an Imazu file (None: the packaged cases,
    :func:`packaged_imazu`); ConfigError if bad."""
    p: FilePath | Traversable = packaged_imazu() if path is None else FilePath(path)
    if not p.is_file():
        raise ConfigError(f"scenario.path: Imazu file not found: {p}")
    try:
        text = p.read_text(encoding="utf-8")
        data = json.loads(text) if p.name.lower().endswith(".json") else yaml.safe_load(text)
    except json.JSONDecodeError as err:
        raise ConfigError(f"{p}:{err.lineno}: invalid JSON: {err.msg}") from err
    except yaml.YAMLError as err:
        raise ConfigError(f"{p}: invalid YAML: {err}") from err
    return parse_imazu(data, str(p))


def select_cases(cases: Sequence[ImazuCase], names: Sequence[str] | None) -> list[ImazuCase]:
    """The cases called ``names``, in that order (None: all); ConfigError for an unknown name."""
    if names is None:
        return list(cases)
    if isinstance(names, str) or not names:
        raise ConfigError(f"scenario.cases must be a non-empty list of case names, got {names!r}")
    by_name = {c.name: c for c in cases}
    if unknown := [n for n in names if n not in by_name]:
        raise ConfigError(f"scenario.cases: unknown Imazu cases {unknown}; known: {list(by_name)}")
    return [by_name[n] for n in names]


def scaled_t_end_s(case: ImazuCase, scale: ImazuScale) -> float:
    """The case's horizon on the model [s]: ``t_end_s × time_scale``."""
    return case.t_end_s * scale.time_scale(case.own_ship.speed_mps)


def imazu_horizon_s(
    cases: Sequence[ImazuCase], scale: ImazuScale, names: Sequence[str] | None = None
) -> float:
    """One horizon for a set [s]: the largest scaled ``t_end_s`` of the selected cases."""
    return max(scaled_t_end_s(c, scale) for c in select_cases(cases, names))


def _encounter(case: ImazuCase, scale: ImazuScale, target_course: TargetCourse) -> Encounter:
    own, k = case.own_ship, scale.length_scale
    start = (own.north * k, own.east * k)
    wp = [(n * k, e * k) for n, e in own.waypoints]
    if len(wp) >= 3:
        path = paths.waypoints([list(p) for p in wp])
    elif (leg := own.leg_course_deg()) is not None:  # the straight line of the first leg
        path = paths.line(list(wp[0] if len(wp) == 2 else start), math.radians(leg))
    else:
        path = paths.line(list(start), math.radians(own.course_deg))
    gain = scale.speed_scale(own.speed_mps)
    obstacles, velocity, notes = [], [], []
    for j, t in enumerate(case.target_ships):
        centre = (t.north * k, t.east * k)
        if (d := math.dist(centre, start)) <= scale.radius_m:
            raise ConfigError(
                f"Imazu case {case.name}: target_ships[{j}] starts {d:.3g} m from the own ship, "
                f"inside its {scale.radius_m:g} m disc"
            )
        leg = t.leg_course_deg()
        if t.turns():
            notes.append(f"target_ships[{j}]'s waypoints turn")
        if (
            target_course == "course"
            and leg is not None
            and abs(math.remainder(leg - t.course_deg, 360.0)) > COURSE_TOLERANCE_DEG
        ):
            notes.append(f"target_ships[{j}] course {t.course_deg:g}° vs first leg {leg:.1f}°")
        a = math.radians(leg if target_course == "waypoints" and leg is not None else t.course_deg)
        obstacles.append((*centre, scale.radius_m))
        velocity.append((t.speed_mps * gain * math.cos(a), t.speed_mps * gain * math.sin(a)))
    if notes:
        along = "first leg" if target_course == "waypoints" else "course_deg"
        log.warning("Imazu case %s: %s; targets sail along %s", case.name, "; ".join(notes), along)
    label = f"{case.name} ({case.type})" if case.type else case.name
    obs, vel, heading = tuple(obstacles), tuple(velocity), math.radians(own.course_deg)
    u = scale.own_speed_mps
    return Encounter(start, path, obs, heading, speed=u, label=label, obstacle_velocity=vel)


def imazu_encounters(
    cases: Sequence[ImazuCase],
    scale: ImazuScale | None = None,
    names: Sequence[str] | None = None,
    target_course: TargetCourse = "waypoints",
) -> list[Encounter]:
    """The scaled encounters of the selected cases (``names``, None: all), in that order.

    The own ship starts at its scaled position, heading along its course at ``own_speed_mps``,
    its path through its scaled waypoints (a line for fewer than 3); targets are discs sailing
    from their scaled starts along ``course_deg`` ("course") or their first leg ("waypoints").
    ConfigError: an unknown name, or a target disc containing the own ship's start."""
    if target_course not in ("course", "waypoints"):
        raise ConfigError(f"scenario.target_course must be course or waypoints: {target_course!r}")
    scaled = scale or ImazuScale()
    return [_encounter(c, scaled, target_course) for c in select_cases(cases, names)]
