"""The locked environment (.ci/requirements-lock.txt) agrees with pyproject.toml.

pyproject.toml keeps the ranges a library user gets; the lock pins every package that the README's
two commands install. They must not drift apart:

- every requirement of pyproject.toml (the runtime dependencies, every extra, the build system) is
  in the lock, at a version inside its declared range;
- every package in the lock is needed: it is in the dependency closure of pyproject.toml's
  requirements (walked through the installed distributions' metadata), or one of the installer's
  own tools;
- under ``bash .ci/test.sh`` (``SAFEGUARD_LOCKED=1``) the environment the suite runs in is exactly
  the lock.
"""

from __future__ import annotations

import importlib.metadata as md
import os
import sys
import sysconfig
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
from packaging.version import Version

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    tomllib = pytest.importorskip("tomli")

ROOT = Path(__file__).resolve().parents[1]
LOCK = ROOT / ".ci" / "requirements-lock.txt"
PROJECT = "safeguard-nn"
INSTALLER_TOOLS = {"pip"}  # what installs the lock, not what the project needs


def parse_lock(text: str) -> dict[str, Version]:
    """``name==version`` lines (comments and blank lines skipped) → canonical name: version."""
    pins: dict[str, Version] = {}
    for raw in text.splitlines():
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        name, sep, version = line.partition("==")
        assert sep and version, f"not an exact pin: {raw!r}"
        key = canonicalize_name(name)
        assert key not in pins, f"pinned twice: {name}"
        pins[key] = Version(version)
    return pins


def project_requirements(pyproject: dict) -> list[tuple[Requirement, str]]:
    """Every requirement pyproject.toml declares, with where it is declared."""
    project = pyproject["project"]
    out = [(Requirement(r), "dependencies") for r in project["dependencies"]]
    for extra, reqs in project.get("optional-dependencies", {}).items():
        out += [(Requirement(r), f"extra {extra}") for r in reqs]
    out += [(Requirement(r), "build-system") for r in pyproject["build-system"]["requires"]]
    return out


def lock_disagreements(pyproject: dict, pins: dict[str, Version]) -> list[str]:
    """The requirements of pyproject.toml missing from the lock or pinned outside their range."""
    problems = []
    for req, where in project_requirements(pyproject):
        if canonicalize_name(req.name) == PROJECT:
            continue  # the dev extra's self-reference: its extras are checked on their own
        if req.marker is not None and not req.marker.evaluate({"extra": ""}):
            continue
        pinned = pins.get(canonicalize_name(req.name))
        if pinned is None:
            problems.append(f"{req} ({where}) is not in the lock")
        elif not req.specifier.contains(pinned, prereleases=True):
            problems.append(f"{req} ({where}): the lock pins {pinned}")
    return problems


def closure(roots: list[tuple[Requirement, str]]) -> set[str]:
    """Canonical names of the distributions the roots need, through the installed metadata."""
    needed: set[str] = set()
    todo: list[tuple[str, frozenset[str]]] = []
    for req, _ in roots:
        todo.append((req.name, frozenset(req.extras)))
    seen: set[tuple[str, frozenset[str]]] = set()
    while todo:
        name, extras = todo.pop()
        key = canonicalize_name(name)
        if (key, extras) in seen:
            continue
        seen.add((key, extras))
        needed.add(key)
        try:
            dist = md.distribution(name)
        except md.PackageNotFoundError:
            continue  # reported by the exact-environment test, not here
        for text in dist.requires or []:
            req = Requirement(text)
            envs = [{"extra": e} for e in extras] or [{"extra": ""}]
            if req.marker is None or any(req.marker.evaluate(env) for env in envs):
                todo.append((req.name, frozenset(req.extras)))
    return needed


@pytest.fixture(scope="module")
def pyproject() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())


@pytest.fixture(scope="module")
def pins() -> dict[str, Version]:
    return parse_lock(LOCK.read_text())


def test_every_declared_requirement_is_locked_inside_its_range(
    pyproject: dict, pins: dict[str, Version]
) -> None:
    assert lock_disagreements(pyproject, pins) == []


def test_the_check_catches_a_missing_package_and_a_pin_outside_the_range(
    pyproject: dict, pins: dict[str, Version]
) -> None:
    """The check itself can fail: drop torch from the lock, pin numpy below the declared range."""
    broken = dict(pins)
    del broken["torch"]
    broken["numpy"] = Version("1.0")
    problems = lock_disagreements(pyproject, broken)
    assert any(p.startswith("torch") and "not in the lock" in p for p in problems), problems
    assert any(p.startswith("numpy") and "pins 1.0" in p for p in problems), problems


def test_every_locked_package_is_needed(pyproject: dict, pins: dict[str, Version]) -> None:
    needed = closure(project_requirements(pyproject)) | INSTALLER_TOOLS
    assert sorted(set(pins) - needed) == [], "in the lock but needed by nothing in pyproject.toml"


@pytest.mark.skipif(
    os.environ.get("SAFEGUARD_LOCKED") != "1",
    reason="not run through bash .ci/test.sh (SAFEGUARD_LOCKED=1): the environment may be any",
)
def test_the_suite_runs_in_the_locked_environment(pins: dict[str, Version]) -> None:
    site = {Path(sysconfig.get_paths()[k]).resolve() for k in ("purelib", "platlib")}
    installed = {  # what pip installed: not the copies setuptools vendors (setuptools/_vendor)
        canonicalize_name(d.metadata["Name"]): Version(d.version)
        for d in md.distributions()
        if Path(str(d.locate_file(""))).resolve() in site
    }
    installed.pop(PROJECT, None)
    differ = {
        name: (str(pins.get(name)), str(installed.get(name)))
        for name in set(pins) | set(installed)
        if (v := installed.get(name)) is None or pins.get(name) != Version(v.public)
    }
    assert differ == {}, "lock vs installed"
