"""Console scripts of the ``key=value`` command lines (``[project.scripts]``).

Each calls the command's ``main(argv)`` with ``sys.argv[1:]`` and exits with its status; the
imports are deferred so that ``--help`` of one does not import the others.
"""

from __future__ import annotations

import sys

__all__ = ["export", "paper_comparison", "safety_report"]


def export() -> None:
    """``safeguard-export``: :func:`safeguard_nn.export.artifacts.main` (docs/export.md)."""
    from safeguard_nn.export.artifacts import main

    sys.exit(main(sys.argv[1:]))


def safety_report() -> None:
    """``safeguard-safety-report``: :func:`safeguard_nn.studies.safety_report.main`."""
    from safeguard_nn.studies.safety_report import main

    sys.exit(main(sys.argv[1:]))


def paper_comparison() -> None:
    """``safeguard-paper-comparison``: :func:`safeguard_nn.studies.paper_comparison.main`."""
    from safeguard_nn.studies.paper_comparison import main

    sys.exit(main(sys.argv[1:]))
