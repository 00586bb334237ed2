"""The test suite's budget guard: its slowest tests and its total, from a pytest JUnit report.

The default suite's budget is 12 minutes of pytest on the 2-core CI machine (docs/benchmarks.md,
"The test suite's budget"). Before submitting, run the suite with a JUnit report and read it::

    bash .ci/test.sh --junitxml=outputs/suite.xml
    python benchmarks/suite_durations.py outputs/suite.xml            # slowest 30 and the total
    python benchmarks/suite_durations.py outputs/suite.xml --top 50 --budget-s 720

Each test's time is pytest's JUnit ``time``: setup + call + teardown. With parallel workers
(pytest-xdist) the sum of test times is larger than the wall time; both are printed (the wall
time is the report's own ``time`` attribute). The exit status is 1 when the wall time is over
``--budget-s`` (default 720 s), so the guard can run in a script; it asserts nothing in the suite.
"""

from __future__ import annotations

import argparse
import sys
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class TestTime:
    """One test case of a JUnit report: its node id and seconds (setup + call + teardown)."""

    node: str
    seconds: float
    outcome: str


@dataclass(frozen=True)
class SuiteTimes:
    """A JUnit report's test times and the run's wall time [s]."""

    tests: list[TestTime]
    wall_s: float

    @property
    def total_s(self) -> float:
        return sum(t.seconds for t in self.tests)


def read_report(path: Path) -> SuiteTimes:
    """Parse a pytest ``--junitxml`` report (one or several ``testsuite`` elements)."""
    root = ET.parse(path).getroot()
    suites = [root] if root.tag == "testsuite" else list(root.iter("testsuite"))
    tests: list[TestTime] = []
    wall = 0.0
    for suite in suites:
        wall += float(suite.get("time", 0.0))
        for case in suite.iter("testcase"):
            cls, name = case.get("classname", ""), case.get("name", "")
            module = cls.replace(".", "/") + ".py" if cls else ""
            outcome = "passed"
            for tag in ("failure", "error", "skipped"):
                if case.find(tag) is not None:
                    outcome = tag
            tests.append(TestTime(f"{module}::{name}", float(case.get("time", 0.0)), outcome))
    return SuiteTimes(tests, wall)


def report_lines(times: SuiteTimes, top: int, budget_s: float) -> list[str]:
    """The printed report: the ``top`` slowest tests, then the counts and totals."""
    slow = sorted(times.tests, key=lambda t: t.seconds, reverse=True)[:top]
    lines = [f"slowest {len(slow)} of {len(times.tests)} tests [s]:"]
    lines += [
        f"{t.seconds:9.2f}  {t.node}" + ("" if t.outcome == "passed" else f"  ({t.outcome})")
        for t in slow
    ]
    share = sum(t.seconds for t in slow)
    lines += [
        f"those {len(slow)}: {share:.1f} s of {times.total_s:.1f} s summed over tests",
        f"wall time of the pytest run: {times.wall_s:.1f} s (budget {budget_s:.0f} s: "
        + ("within" if times.wall_s <= budget_s else "OVER")
        + ")",
    ]
    return lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("report", type=Path, help="a pytest --junitxml file")
    parser.add_argument("--top", type=int, default=30, help="how many slowest tests (30)")
    parser.add_argument("--budget-s", type=float, default=720.0, help="wall-time budget (720 s)")
    args = parser.parse_args(argv)
    times = read_report(args.report)
    print("\n".join(report_lines(times, args.top, args.budget_s)))
    return 0 if times.wall_s <= args.budget_s else 1


if __name__ == "__main__":
    sys.exit(main())
