"""Shared test settings: a deterministic hypothesis profile and small float64 helpers.

Import the helpers with ``from tests.conftest import f64, uniform, unit_batch`` (the project root
is on ``sys.path`` through ``pythonpath = ["."]`` in pyproject.toml).
"""

from __future__ import annotations

import json
import math
import os
import signal
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import torch
from hypothesis import HealthCheck, settings
from torch import Tensor

# CI must be deterministic: derandomize every hypothesis test, no example database, no deadline
# (first calls into torch are slow and would trip hypothesis' timing checks).
settings.register_profile(
    "safeguard",
    derandomize=True,
    database=None,
    deadline=None,
    print_blob=True,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.load_profile("safeguard")

F64 = torch.float64

# One intra-op thread for the whole suite: the tests use many small and mid-sized tensors, for
# which torch's 2-thread kernels were measured up to 20x slower on the 2-core CI machine.
torch.set_num_threads(1)


@pytest.fixture(scope="module")
def single_thread() -> Iterator[None]:
    """One intra-op thread for a module (``pytestmark = pytest.mark.usefixtures(...)``).

    The tests use many mid-sized tensors (10⁴–10⁶ elements); on a 2-core machine shared with other
    processes torch's 2-thread kernels on those were measured 20× slower than 1 thread.
    """
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def default_sigint() -> None:
    """``preexec_fn`` for subprocesses that a test interrupts with SIGINT.

    A child inherits an *ignored* SIGINT from its parent (and Python then keeps it ignored), and
    some library that the suite loads leaves SIGINT ignored in the pytest process: without this
    the child runs to completion and the Ctrl-C tests fail only when run with the whole suite.
    """
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def f64(x: object) -> Tensor:
    """``torch.as_tensor(x, dtype=float64)``."""
    return torch.as_tensor(x, dtype=F64)


def generator(seed: int) -> torch.Generator:
    """A CPU generator seeded with ``seed``, independent of the global RNG."""
    return torch.Generator().manual_seed(seed)


def uniform(g: torch.Generator, shape: int | tuple[int, ...], lo: float, hi: float) -> Tensor:
    """float64 samples uniform in [lo, hi)."""
    size = (shape,) if isinstance(shape, int) else shape
    return lo + (hi - lo) * torch.rand(size, generator=g, dtype=F64)


def unit_batch(g: torch.Generator, shape: int | tuple[int, ...]) -> Tensor:
    """Uniformly random float64 unit vectors of shape (*shape, 2)."""
    a = uniform(g, shape, -math.pi, math.pi)
    return torch.stack((torch.cos(a), torch.sin(a)), dim=-1)


#: The pinned Otter parameter file (tests only; the package never reads ../shared).
OTTER_PARAMETERS_FILE = (
    Path(__file__).resolve().parents[1].parent / "shared" / "reference" / "otter_parameters.json"
)


def otter_reference_parameters() -> dict[str, Any]:
    """The pinned Otter parameters (``$SAFEGUARD_OTTER_PARAMETERS`` overrides the path).

    A missing file fails the calling test (it is never skipped).
    """
    path = Path(os.environ.get("SAFEGUARD_OTTER_PARAMETERS", str(OTTER_PARAMETERS_FILE)))
    if not path.is_file():
        pytest.fail(f"Otter reference parameters not found: {path}", pytrace=False)
    with path.open() as fh:
        data: dict[str, Any] = json.load(fh)
    return data


#: Test files that take longest on a cold machine (AOTInductor compiles, dopri5 references,
#: torchrun): under ``-n 2 --dist loadfile`` (.ci/test.sh) they are handed out first, so that no
#: long file starts last and runs alone (longest-processing-time-first; measured with
#: benchmarks/suite_durations.py, docs/benchmarks.md). The order does not change any result.
LONGEST_FIRST = (
    "test_fused_rk4.py",
    "test_propellers.py",
    "test_distributed.py",
    "test_moving_obstacles.py",
    "test_unicycle.py",
    "test_torch_internals.py",
    "test_accuracy.py",
    "test_closed_loop.py",
    "test_train.py",
    "test_sweep_engines.py",
)


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Move the files of :data:`LONGEST_FIRST` to the front, in that order (stable otherwise)."""
    rank = {name: i for i, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))
