"""Where the packaged configs live, and a file the configs name found from any working
directory."""

from __future__ import annotations

from pathlib import Path

__all__ = ["CONF_DIR", "resolve_conf_path"]

#: The packaged Hydra configs (``conf/`` of the repository is a link to this folder).
CONF_DIR = Path(__file__).resolve().parents[1] / "conf"


def resolve_conf_path(path: str | Path) -> Path:
    """A file the configs name (e.g. ``scenario.path=conf/encounters/bend.yaml``), from any
    working directory.

    A path that exists as given wins; otherwise a relative ``conf/<rest>`` is the packaged
    :data:`CONF_DIR`/``<rest>`` if that file exists; anything else is returned as given, so a
    missing file is reported under the name the user wrote.
    """
    p = Path(path)
    if p.exists() or p.is_absolute():
        return p
    if len(p.parts) >= 2 and p.parts[0] == "conf" and CONF_DIR.joinpath(*p.parts[1:]).is_file():
        return CONF_DIR.joinpath(*p.parts[1:])
    return p
