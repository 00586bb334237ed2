"""One command-line style for every entry point: Hydra-style ``key=value`` overrides.

``train.py`` and ``evaluate.py`` are Hydra applications; the other commands (the studies, the
Gymnasium examples, ``safeguard-export``) declare their own options as a dataclass and read
them with :func:`parse_options`:

* ``key=value`` sets the command's option ``key`` (a field of the dataclass; the value in
  Hydra's override grammar as OmegaConf reads it: ``3``, ``0.5``, ``true``, ``null``,
  ``[a,b]``), type-checked against the field;
* every other argument (``vehicle=unicycle``, ``sim.step_s=0.05``, ``+key=v``, ``~key``) is an
  override of the command's run configuration, passed on as given (composed and validated
  there, with the same errors as ``evaluate.py``);
* ``--help`` / ``-h`` prints the options with their defaults and exits 0; an argument that is
  not ``key=value`` or a value of the wrong type prints ``ERROR: ...`` and exits 2 (as argparse
  does, through ``SystemExit``).

A field's help is its ``metadata["help"]`` (:func:`option`).
"""

from __future__ import annotations

import dataclasses
import sys
from collections.abc import Sequence
from typing import Any, NoReturn, TypeVar

from omegaconf import OmegaConf
from omegaconf.errors import OmegaConfBaseException

__all__ = ["option", "options_help", "parse_options", "required"]

T = TypeVar("T")


def _metadata(help: str, choices: Sequence[str] | None) -> dict[str, Any]:
    return {"help": help, "choices": tuple(choices) if choices else None}


def option(default: Any, help: str, choices: Sequence[str] | None = None) -> Any:
    """A dataclass field with ``default`` (a list default is copied per instance), its help and,
    for a string (or a list of strings), the values it may take."""
    meta = _metadata(help, choices)
    if isinstance(default, list):
        return dataclasses.field(default_factory=lambda: list(default), metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def required(help: str, choices: Sequence[str] | None = None) -> Any:
    """A dataclass field without a default: the command line must give it."""
    return dataclasses.field(metadata=_metadata(help, choices))


def _type_name(tp: Any) -> str:
    return str(tp).replace("typing.", "") if not isinstance(tp, type) else tp.__name__


def _shown(value: Any) -> str:
    """``value`` as it is written on the command line (``null``, ``true``, ``[a,b]``)."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, list | tuple):
        return "[" + ",".join(_shown(v) for v in value) + "]"
    return str(value)


def options_help(options: type[Any], prog: str, description: str, overrides_of: str) -> str:
    """The ``--help`` text: usage, ``description``, every option with type, default and help."""
    lines = [f"usage: {prog} [key=value ...]", "", description, "", "options (key=value):"]
    for f in dataclasses.fields(options):
        if f.default_factory is not dataclasses.MISSING:
            shown = _shown(f.default_factory())
        else:
            shown = "(required)" if f.default is dataclasses.MISSING else _shown(f.default)
        choices = f.metadata.get("choices")
        kind = " | ".join(choices) if choices else _type_name(f.type)
        lines.append(f"  {f.name}={shown}  ({kind})")
        if f.metadata.get("help"):
            lines.append(f"      {f.metadata['help']}")
    lines += [
        "",
        f"Any other key=value (e.g. sim.step_s=0.05) is an override of {overrides_of}",
        "(Hydra's override grammar; docs/configuration.md lists every key).",
    ]
    return "\n".join(lines)


def parse_options(
    options: type[T],
    argv: Sequence[str] | None,
    prog: str,
    description: str,
    overrides_of: str = "conf/evaluate.yaml",
) -> tuple[T, list[str]]:
    """``(options, overrides)`` of ``argv`` (``sys.argv[1:]`` when None).

    Raises:
        SystemExit: 0 after printing the help (``--help``, ``-h``); 2 after printing the error
            (an argument that is not ``key=value``, a value of the wrong type).
    """
    args = list(sys.argv[1:] if argv is None else argv)
    if "--help" in args or "-h" in args:
        sys.stdout.write(options_help(options, prog, description, overrides_of) + "\n")
        raise SystemExit(0)
    names = {f.name for f in dataclasses.fields(options)}  # type: ignore[arg-type]
    own: list[str] = []
    overrides: list[str] = []
    for arg in args:
        key, eq, _ = arg.partition("=")
        if not eq and not arg.startswith("~"):
            _fail(f"{prog}: expected key=value, got {arg!r} (see {prog} --help)")
        (own if key in names else overrides).append(arg)
    try:
        merged = OmegaConf.merge(OmegaConf.structured(options), OmegaConf.from_dotlist(own))
        parsed = OmegaConf.to_object(merged)
    except OmegaConfBaseException as err:
        failed = getattr(err, "full_key", None)
        where = f"{failed}: " if failed else ""
        _fail(f"{prog}: {where}{str(err).splitlines()[0]} (see {prog} --help)")
    for f in dataclasses.fields(options):  # type: ignore[arg-type]
        allowed = f.metadata.get("choices")
        value = getattr(parsed, f.name)
        given = value if isinstance(value, list) else [value]
        if allowed and any(v is not None and v not in allowed for v in given):
            _fail(f"{prog}: {f.name} must be one of {', '.join(allowed)}, got {value!r}")
    return parsed, overrides  # type: ignore[return-value]


def _fail(message: str) -> NoReturn:
    sys.stderr.write(f"ERROR: {message}\n")
    raise SystemExit(2)
