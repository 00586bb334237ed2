"""Run ``train.py`` / ``evaluate.py`` in-process (as ``__main__``) or as a subprocess, for tests.

The in-process runner executes the entry point exactly as ``python train.py ARGS`` would (Hydra's
argument parsing, config composition, ``run_cli``'s error handling) in about a second instead of
the 3–5 s of a fresh interpreter; it restores ``sys.argv`` and the logging configuration that
Hydra changes.
"""

from __future__ import annotations

import contextlib
import io
import logging
import os
import runpy
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

from tests.hydra_config import ROOT, SHRINK

#: SHRINK without TensorBoard: the fastest run that still exercises every stage.
FAST = [*SHRINK, "logger.tensorboard=false"]


@dataclass
class Outcome:
    """Exit status and the console output of one entry-point run."""

    returncode: int
    output: str  # stdout and stderr together (Hydra logs to stdout, run_cli writes to stderr)


def _code(exit_code: object) -> int:
    if exit_code is None:
        return 0
    return exit_code if isinstance(exit_code, int) else 1


def run_inprocess(entry: str, args: list[str], run_dir: Path) -> Outcome:
    """Run ``<entry>.py ARGS hydra.run.dir=RUN_DIR`` in this process; never raises SystemExit.

    An exception that escapes the entry point (a bug: the CLI must turn every expected error
    into a message) is reported as exit status 1 with its traceback in ``output``.
    """
    root = logging.getLogger()
    handlers, level = list(root.handlers), root.level
    argv = sys.argv
    buf = io.StringIO()
    code = 0
    full_error = os.environ.get("HYDRA_FULL_ERROR")
    os.environ["HYDRA_FULL_ERROR"] = "0"
    sys.argv = [f"{entry}.py", *args, f"hydra.run.dir={run_dir}"]
    try:
        with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(buf):
            try:
                runpy.run_path(str(ROOT / f"{entry}.py"), run_name="__main__")
            except SystemExit as exc:
                code = _code(exc.code)
            except Exception:  # reported like the interpreter would
                import traceback

                buf.write(traceback.format_exc())
                code = 1
    finally:
        sys.argv = argv
        if full_error is None:
            del os.environ["HYDRA_FULL_ERROR"]
        else:
            os.environ["HYDRA_FULL_ERROR"] = full_error
        for h in list(root.handlers):
            if h not in handlers:
                root.removeHandler(h)
                h.close()
        for h in handlers:
            if h not in root.handlers:
                root.addHandler(h)
        root.setLevel(level)
    return Outcome(code, buf.getvalue())


def run_subprocess(
    entry: str, args: list[str], run_dir: Path, full_error: bool = False
) -> subprocess.CompletedProcess[str]:
    """Run ``python <entry>.py ARGS hydra.run.dir=RUN_DIR`` in a fresh interpreter."""
    env = {**os.environ, "HYDRA_FULL_ERROR": "1" if full_error else "0", "OMP_NUM_THREADS": "1"}
    return subprocess.run(
        [sys.executable, f"{entry}.py", *args, f"hydra.run.dir={run_dir}"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
    )
