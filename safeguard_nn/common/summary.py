"""The closing block of every command: where its outputs went and how to look at them.

:func:`run_summary` / :func:`log_run_summary` for a train / evaluate run (logged, so Hydra sends
it to the console and to ``<run dir>/<job>.log``, at the end of a successful single run; a
multirun job stays quiet: its folder is ``<sweep dir>/<job number>``), :func:`files_summary`
for the commands that write a set of files (safety report, paper comparison, export).
"""

from __future__ import annotations

import logging
import shlex
import sys
from collections.abc import Sequence
from pathlib import Path

log = logging.getLogger("safeguard_nn")

__all__ = ["files_summary", "log_run_summary", "run_summary"]


def _command(name: str) -> str:
    """How to call the entry point ``name`` the way this process was called: ``python
    train.py`` from the root scripts, else the console script (``safeguard-train``)."""
    if Path(sys.argv[0]).name in ("train.py", "evaluate.py"):
        return f"python {name}.py"
    return f"safeguard-{name}"


def _entries(run_dir: Path) -> str:
    names = sorted(p.name + ("/" if p.is_dir() else "") for p in run_dir.iterdir())
    return ", ".join(names) if names else "(nothing)"


def run_summary(run_dir: str | Path, kind: str) -> list[str]:
    """The lines of the closing block for a ``kind`` (``"train"`` or ``"evaluate"``) run."""
    root = Path(run_dir).absolute()
    q = shlex.quote
    lines = [f"Run directory: {root}", f"  wrote: {_entries(root)}"]
    if kind == "evaluate":
        for label, name in (("metrics", "metrics.json"), ("figure", "trajectories.png")):
            if (root / name).is_file():
                lines.append(f"  {label}: {root / name}")
    if (root / "tensorboard").is_dir():
        lines.append(f"  look at it: tensorboard --logdir {q(str(root / 'tensorboard'))}")
    if kind == "train":
        best = root / "best.ckpt"
        if best.is_file():
            lines.append(f"  evaluate it: {_command('evaluate')} checkpoint={q(str(best))}")
    return lines


def log_run_summary(run_dir: str | Path, kind: str) -> None:
    """Log :func:`run_summary` line by line at INFO."""
    for line in run_summary(run_dir, kind):
        log.info("%s", line)


def files_summary(files: Sequence[str | Path], look: str) -> str:
    """The closing block of a command that wrote ``files``: their folder (absolute), their
    names, and ``look``, one line on how to look at them; ends with a newline."""
    paths = [Path(f).absolute() for f in files]
    folders = sorted({str(p.parent) for p in paths})
    lines = [f"Output folder: {', '.join(folders)}"]
    lines.append(f"  wrote: {', '.join(p.name for p in paths)}")
    lines.append(f"  look at it: {look}")
    return "\n".join(lines) + "\n"
