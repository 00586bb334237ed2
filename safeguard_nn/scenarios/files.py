"""User-defined encounters: a YAML/JSON encounter file → a :class:`ScenarioSet` (``scenario=file``).

The schema is documented in ``docs/encounters.md``; an example is ``conf/encounters/example.yaml``::

    obstacles: [{center: [20.0, 0.0], radius: 8.5}]   # default for every encounter
    encounters:
      - start: [1.0, -8.0]            # NED position, m
        heading_deg: 0.0              # optional; default: the path's direction at the start
        surge_force: 200.0            # Otter, N; or `speed` in m/s (either vehicle)
        path: {type: line, origin: [1.0, -8.0], heading_deg: 0.0}
        obstacles: [...]              # optional, replaces the default; each obstacle may
                                      # move: {center, radius, velocity: [v_n, v_e]} (m/s)
        current: {speed: 0.3, direction_deg: 90.0}   # optional, Otter only

Every problem raises :class:`~safeguard_nn.errors.ConfigError` with a message that starts with
``FILE:LINE:`` (the line of the offending field; YAML and JSON alike) and names the field, e.g.
``encounters[2].path.radius must be > 0, got -1``. Degrees exist only in this file format (keys
named ``_deg``); everything built from it is in radians.
"""

from __future__ import annotations

import difflib
import json
import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path as FilePath
from typing import Any

import yaml

from safeguard_nn.errors import ConfigError
from safeguard_nn.geometry import paths
from safeguard_nn.geometry.paths import Path
from safeguard_nn.scenarios.encounter_set import Encounter

log = logging.getLogger(__name__)

__all__ = ["load_encounters", "parse_encounters"]

TOP_KEYS = {"obstacles": False, "encounters": True}
ENCOUNTER_KEYS = {
    "start": True,
    "heading_deg": False,
    "surge_force": False,
    "speed": False,
    "path": True,
    "obstacles": False,
    "current": False,
}
OBSTACLE_KEYS = {"center": True, "radius": True, "velocity": False}
CURRENT_KEYS = {"speed": True, "direction_deg": True}
PATH_KEYS = {
    "line": {"type": True, "origin": True, "heading_deg": True},
    "circle": {"type": True, "center": True, "radius": True, "clockwise": False},
    "waypoints": {"type": True, "points": True},
}


@dataclass
class _Source:
    """The file being validated and the line number of every field path in it."""

    name: str
    lines: dict[str, int]

    def line_of(self, field: str) -> int | None:
        """Line of ``field`` or of its closest enclosing field that has one."""
        while field:
            if field in self.lines:
                return self.lines[field]
            cut = max(field.rfind("."), field.rfind("["))
            field = field[:cut] if cut > 0 else ""
        return None

    def error(self, field: str, message: str) -> ConfigError:
        line = self.line_of(field)
        where = f"{self.name}:{line}" if line is not None else self.name
        return ConfigError(f"{where}: {field} {message}" if field else f"{where}: {message}")


def _line_map(node: yaml.Node | None, prefix: str, out: dict[str, int], src: str) -> None:
    """Record the 1-based line of every mapping key and list item below ``node``."""
    if isinstance(node, yaml.MappingNode):
        seen: set[str] = set()
        for key, value in node.value:
            name = str(key.value)
            field = f"{prefix}.{name}" if prefix else name
            if name in seen:
                raise ConfigError(f"{src}:{key.start_mark.line + 1}: {field} appears twice")
            seen.add(name)
            out[field] = key.start_mark.line + 1
            _line_map(value, field, out, src)
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            field = f"{prefix}[{i}]"
            out[field] = item.start_mark.line + 1
            _line_map(item, field, out, src)


def _read(path: FilePath) -> tuple[Any, _Source]:
    if not path.is_file():
        raise ConfigError(f"scenario.path: encounter file not found: {path}")
    text = path.read_text(encoding="utf-8")
    lines: dict[str, int] = {}
    if path.suffix.lower() == ".json":
        try:
            data = json.loads(text)
        except json.JSONDecodeError as err:
            raise ConfigError(f"{path}:{err.lineno}: invalid JSON: {err.msg}") from err
        try:  # JSON is (almost always) YAML: line numbers for the field checks, best effort
            _line_map(yaml.compose(text, Loader=yaml.SafeLoader), "", lines, str(path))
        except (yaml.YAMLError, ConfigError):
            lines = {}
    else:
        try:
            node = yaml.compose(text, Loader=yaml.SafeLoader)
            data = yaml.safe_load(text)
        except yaml.MarkedYAMLError as err:
            mark = err.problem_mark or err.context_mark
            line = f":{mark.line + 1}" if mark is not None else ""
            raise ConfigError(f"{path}{line}: invalid YAML: {err.problem or err}") from err
        except yaml.YAMLError as err:
            raise ConfigError(f"{path}: invalid YAML: {err}") from err
        _line_map(node, "", lines, str(path))
    return data, _Source(str(path), lines)


def _fields(src: _Source, value: Any, field: str, allowed: dict[str, bool]) -> dict[str, Any]:
    """Check that ``value`` is a mapping with only known keys and all required ones."""
    if not isinstance(value, dict):
        raise src.error(field, f"must be a mapping, got {value!r}")
    for key in value:
        if key not in allowed:
            close = difflib.get_close_matches(str(key), list(allowed), n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            name = f"{field}.{key}" if field else str(key)
            raise src.error(
                name, f"is not a known field{hint}; allowed: {', '.join(sorted(allowed))}"
            )
    for key, required in allowed.items():
        if required and key not in value:
            raise src.error(f"{field}.{key}" if field else key, "is required")
    return value


def _number(src: _Source, value: Any, field: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise src.error(field, f"must be a number, got {value!r}")
    if not math.isfinite(float(value)):
        raise src.error(field, f"must be finite, got {value!r}")
    return float(value)


def _positive(src: _Source, value: Any, field: str) -> float:
    x = _number(src, value, field)
    if x <= 0:
        raise src.error(field, f"must be > 0, got {value!r}")
    return x


def _point(src: _Source, value: Any, field: str) -> tuple[float, float]:
    if not isinstance(value, list) or len(value) != 2:
        raise src.error(field, f"must be an NED position [north, east] in m, got {value!r}")
    return _number(src, value[0], f"{field}[0]"), _number(src, value[1], f"{field}[1]")


_Obstacles = tuple[list[tuple[float, float, float]], list[tuple[float, float]]]


def _obstacles(src: _Source, value: Any, field: str) -> _Obstacles:
    """The discs (north, east, radius) at t = 0 and their velocities (v_north, v_east) [m/s]."""
    if not isinstance(value, list) or not value:
        raise src.error(field, f"must be a non-empty list of {{center, radius}}, got {value!r}")
    out, velocity = [], []
    for i, item in enumerate(value):
        f = f"{field}[{i}]"
        _fields(src, item, f, OBSTACLE_KEYS)
        n, e = _point(src, item["center"], f"{f}.center")
        out.append((n, e, _positive(src, item["radius"], f"{f}.radius")))
        w = item.get("velocity", [0.0, 0.0])
        if not isinstance(w, list) or len(w) != 2:
            raise src.error(f"{f}.velocity", f"must be [v_north, v_east] in m/s, got {w!r}")
        velocity.append(
            (_number(src, w[0], f"{f}.velocity[0]"), _number(src, w[1], f"{f}.velocity[1]"))
        )
    return out, velocity


def _path(src: _Source, value: Any, field: str) -> Path:
    if not isinstance(value, dict):
        raise src.error(field, f"must be a mapping with a `type`, got {value!r}")
    kind = value.get("type")
    if kind not in PATH_KEYS:
        raise src.error(f"{field}.type", f"must be one of {', '.join(PATH_KEYS)}, got {kind!r}")
    _fields(src, value, field, PATH_KEYS[kind])
    if kind == "line":
        origin = _point(src, value["origin"], f"{field}.origin")
        heading = math.radians(_number(src, value["heading_deg"], f"{field}.heading_deg"))
        return paths.line(list(origin), heading)
    if kind == "circle":
        center = _point(src, value["center"], f"{field}.center")
        radius = _positive(src, value["radius"], f"{field}.radius")
        clockwise = value.get("clockwise", True)
        if not isinstance(clockwise, bool):
            raise src.error(f"{field}.clockwise", f"must be true or false, got {clockwise!r}")
        return paths.circle(list(center), radius, clockwise)
    points = value["points"]
    if not isinstance(points, list) or len(points) < 2:
        raise src.error(f"{field}.points", f"must be a list of >= 2 [north, east], got {points!r}")
    pts = [_point(src, p, f"{field}.points[{i}]") for i, p in enumerate(points)]
    for i in range(len(pts) - 1):
        if math.dist(pts[i], pts[i + 1]) <= 1e-9:
            raise src.error(
                f"{field}.points[{i + 1}]", f"coincides with points[{i}] {list(pts[i])}"
            )
    return paths.waypoints([list(p) for p in pts])


def _encounter(src: _Source, value: Any, i: int, default_obstacles: _Obstacles | None) -> Encounter:
    f = f"encounters[{i}]"
    _fields(src, value, f, ENCOUNTER_KEYS)
    start = _point(src, value["start"], f"{f}.start")
    heading = None
    if "heading_deg" in value:
        heading = math.radians(_number(src, value["heading_deg"], f"{f}.heading_deg"))
    has_force, has_speed = "surge_force" in value, "speed" in value
    if has_force == has_speed:
        raise src.error(
            f,
            "needs exactly one of surge_force (N, Otter) and speed (m/s)"
            + (", got both" if has_force else ""),
        )
    force = _positive(src, value["surge_force"], f"{f}.surge_force") if has_force else None
    speed = _positive(src, value["speed"], f"{f}.speed") if has_speed else None
    path = _path(src, value["path"], f"{f}.path")
    if "obstacles" in value:
        obstacles, velocity = _obstacles(src, value["obstacles"], f"{f}.obstacles")
    elif default_obstacles is not None:
        obstacles, velocity = default_obstacles
    else:
        raise src.error(f, "has no obstacles: give `obstacles` here or at the top of the file")
    for k, (n, e, r) in enumerate(obstacles):
        if math.dist(start, (n, e)) <= r:
            raise src.error(
                f"{f}.start",
                f"{list(start)} lies inside obstacle {k} (center [{n:g}, {e:g}], radius {r:g})",
            )
    current = (0.0, 0.0)
    if "current" in value:
        cur = _fields(src, value["current"], f"{f}.current", CURRENT_KEYS)
        cspeed = _number(src, cur["speed"], f"{f}.current.speed")
        if cspeed < 0:
            raise src.error(f"{f}.current.speed", f"must be >= 0, got {cur['speed']!r}")
        direction = math.radians(_number(src, cur["direction_deg"], f"{f}.current.direction_deg"))
        current = (cspeed * math.cos(direction), cspeed * math.sin(direction))
    label = f"{FilePath(src.name).stem}[{i}]"
    moving = tuple(velocity) if any(w != (0.0, 0.0) for w in velocity) else ()
    return Encounter(start, path, tuple(obstacles), heading, force, speed, current, label, moving)


def parse_encounters(
    data: Any, source: str = "<encounters>", lines: dict[str, int] | None = None
) -> list[Encounter]:
    """Validate already-parsed encounter data (a dict as read from YAML/JSON).

    Args:
        data: the file's content.
        source: name used in error messages.
        lines: optional map from field paths (``encounters[2].path.radius``) to line numbers.

    Raises:
        ConfigError: naming the first invalid field (and its line where known).
    """
    src = _Source(source, lines or {})
    if data is None:
        raise src.error("", "the file is empty; expected a mapping with `encounters`")
    _fields(src, data, "", TOP_KEYS)
    default = _obstacles(src, data["obstacles"], "obstacles") if "obstacles" in data else None
    encs = data["encounters"]
    if not isinstance(encs, list) or not encs:
        raise src.error("encounters", f"must be a non-empty list, got {encs!r}")
    out = [_encounter(src, e, i, default) for i, e in enumerate(encs)]
    _warn_overlaps(out)
    return out


def load_encounters(path: str | FilePath) -> list[Encounter]:
    """Read and validate an encounter file (``.json``: JSON; anything else: YAML).

    Raises:
        ConfigError: unreadable file, syntax error (with its line) or an invalid field.
    """
    data, src = _read(FilePath(path))
    return parse_encounters(data, src.name, src.lines)


def _warn_overlaps(encounters: Sequence[Encounter]) -> None:
    for i, enc in enumerate(encounters):
        obs = enc.obstacles
        for a in range(len(obs)):
            for b in range(a + 1, len(obs)):
                if math.dist(obs[a][:2], obs[b][:2]) <= obs[a][2] + obs[b][2]:
                    log.warning(
                        "encounters[%d]: obstacles %d and %d overlap at t = 0; Theorem 2 assumes "
                        "disjoint obstacles (merge them into one disc)",
                        i,
                        a,
                        b,
                    )
