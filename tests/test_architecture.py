"""The import graph of safeguard_nn: no cycles, no upward imports, short modules.

The layers and what each package may import are defined once, in the table between the
``<!-- layers:begin -->`` / ``<!-- layers:end -->`` markers of docs/architecture.md; this test
reads that table. Every ``safeguard_nn/**/*.py`` is parsed with :mod:`ast` (nothing is
imported) and every import of a ``safeguard_nn`` module counts: module level, inside functions
and inside ``if TYPE_CHECKING:`` blocks. A type-only import is a dependency all the same (a
cycle through one means the type belongs in a lower module), so it counts for cycles and for
layers alike. Importing ``a.b.c`` from outside ``a.b`` also runs ``a/b/__init__.py``; that
implicit import counts for cycles only (its layer is the one of the explicit import).

Rules (docs/architecture.md explains them):

* no cycle between modules (each one is reported with the file and line of every import);
* an import into another unit must be listed in the importing unit's "may import" column;
  what is listed there lies in a lower layer (or the same layer, one way only);
* modules and packages whose name has a ``_private`` part are imported only from inside the
  package that holds them (``sim._fused`` only from ``sim``);
* every module belongs to a unit of the table, every unit of the table exists;
* every imported ``safeguard_nn`` module exists;
* modules have at most MAX_LINES lines (LINE_ALLOWANCE: today's exceptions, which may not grow).
"""

from __future__ import annotations

import ast
import fnmatch
import functools
import itertools
import re
from collections import deque
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = "safeguard_nn"
DOC = ROOT / "docs" / "architecture.md"

#: The most lines a module may have.
MAX_LINES = 400
#: Modules over MAX_LINES today, with their line counts then: they may shrink, not grow.
LINE_ALLOWANCE: dict[str, int] = {}

ANY_LOWER = "any lower layer"


# --- the module graph -----------------------------------------------------------------------


@dataclass(frozen=True)
class Edge:
    """One import: ``importer`` imports ``target`` at ``where`` (file:line and context)."""

    importer: str
    target: str
    where: str
    implicit: bool = False  # the package __init__ that an import of a submodule runs


def discover(package_dir: Path) -> dict[str, tuple[Path, bool]]:
    """Dotted module name -> (file, is a package ``__init__``) for every .py under package_dir."""
    modules: dict[str, tuple[Path, bool]] = {}
    for path in sorted(package_dir.rglob("*.py")):
        parts = list(path.relative_to(package_dir.parent).with_suffix("").parts)
        is_pkg = parts[-1] == "__init__"
        if is_pkg:
            parts = parts[:-1]
        modules[".".join(parts)] = (path, is_pkg)
    return modules


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


class _Imports(ast.NodeVisitor):
    """Collects (dotted target candidates, line, context) of every import in one module."""

    def __init__(self, module: str, is_pkg: bool, root: str) -> None:
        self.package = module if is_pkg else module.rpartition(".")[0]
        self.root = root
        self.context: list[str] = []
        self.found: list[tuple[str, str | None, int, str]] = []  # (module, name, line, context)

    def _ctx(self) -> str:
        return self.context[-1] if self.context else "module level"

    def visit_If(self, node: ast.If) -> None:
        if _is_type_checking(node.test):
            self.context.append("TYPE_CHECKING")
            for child in node.body:
                self.visit(child)
            self.context.pop()
            for child in node.orelse:
                self.visit(child)
        else:
            self.generic_visit(node)

    def _function(self, node: ast.FunctionDef | ast.AsyncFunctionDef) -> None:
        self.context.append(f"in {node.name}()")
        self.generic_visit(node)
        self.context.pop()

    def visit_FunctionDef(self, node: ast.FunctionDef) -> None:
        self._function(node)

    def visit_AsyncFunctionDef(self, node: ast.AsyncFunctionDef) -> None:
        self._function(node)

    def visit_Import(self, node: ast.Import) -> None:
        for alias in node.names:
            if alias.name == self.root or alias.name.startswith(self.root + "."):
                self.found.append((alias.name, None, node.lineno, self._ctx()))

    def visit_ImportFrom(self, node: ast.ImportFrom) -> None:
        if node.level:
            base = self.package.split(".")
            base = base[: len(base) - (node.level - 1)]
            source = ".".join(base + ([node.module] if node.module else []))
        else:
            source = node.module or ""
        if source != self.root and not source.startswith(self.root + "."):
            return
        for alias in node.names:
            name = None if alias.name == "*" else alias.name
            self.found.append((source, name, node.lineno, self._ctx()))


def module_edges(
    module: str, path: Path, is_pkg: bool, modules: Iterable[str], root: str, rel_to: Path
) -> tuple[list[Edge], list[str]]:
    """The import edges of one module, and the imports that name no existing module."""
    known = set(modules)
    visitor = _Imports(module, is_pkg, root)
    visitor.visit(ast.parse(path.read_text(encoding="utf-8"), filename=str(path)))
    edges: list[Edge] = []
    unresolved: list[str] = []
    for source, name, line, ctx in visitor.found:
        where = f"{path.relative_to(rel_to).as_posix()}:{line} ({ctx})"
        if name is not None and f"{source}.{name}" in known:
            target = f"{source}.{name}"  # from package import submodule
        elif source in known:
            target = source
        else:
            unresolved.append(f"{where}: {source}" + (f".{name}" if name else ""))
            continue
        if target == module:
            continue
        edges.append(Edge(module, target, where))
        parts = target.split(".")
        for i in range(2, len(parts)):
            pkg = ".".join(parts[:i])
            if module != pkg and not module.startswith(pkg + "."):
                edges.append(Edge(module, pkg, f"{where}, runs {pkg}/__init__", implicit=True))
    return list(dict.fromkeys(edges)), unresolved  # one edge per import line


def build_graph(package_dir: Path) -> tuple[dict[str, list[Edge]], list[str]]:
    """Every module -> its import edges, and the unresolvable imports, for one package."""
    modules = discover(package_dir)
    root = package_dir.name
    graph: dict[str, list[Edge]] = {}
    unresolved: list[str] = []
    for name, (path, is_pkg) in modules.items():
        edges, missing = module_edges(name, path, is_pkg, modules, root, package_dir.parent)
        graph[name] = edges
        unresolved += missing
    return graph, unresolved


@functools.cache
def package_graph() -> tuple[dict[str, list[Edge]], list[str]]:
    return build_graph(ROOT / PACKAGE)


# --- cycles -----------------------------------------------------------------------------------


def strongly_connected(adjacency: Mapping[str, Iterable[str]]) -> list[list[str]]:
    """Tarjan's strongly connected components (iterative), each sorted, of size > 1."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on_stack: set[str] = set()
    stack: list[str] = []
    components: list[list[str]] = []
    nodes = sorted(set(adjacency) | {t for ts in adjacency.values() for t in ts})
    for start in nodes:
        if start in index:
            continue
        work = [(start, iter(sorted(adjacency.get(start, ()))))]
        index[start] = low[start] = len(index)
        stack.append(start)
        on_stack.add(start)
        while work:
            node, successors = work[-1]
            advanced = False
            for succ in successors:
                if succ not in index:
                    index[succ] = low[succ] = len(index)
                    stack.append(succ)
                    on_stack.add(succ)
                    work.append((succ, iter(sorted(adjacency.get(succ, ())))))
                    advanced = True
                    break
                if succ in on_stack:
                    low[node] = min(low[node], index[succ])
            if advanced:
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                component = []
                while True:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.append(member)
                    if member == node:
                        break
                if len(component) > 1:
                    components.append(sorted(component))
    return sorted(components)


def find_cycles(adjacency: Mapping[str, Iterable[str]]) -> list[list[str]]:
    """For every edge on a cycle the shortest cycle through it, [a, b, ..., a], deduplicated."""
    cycles: dict[tuple[str, ...], list[str]] = {}
    for component in strongly_connected(adjacency):
        members = set(component)
        for u in component:
            for v in sorted(set(adjacency.get(u, ())) & members):
                # shortest path v -> u inside the component closes the cycle u -> v -> ... -> u
                previous: dict[str, str | None] = {v: None}
                queue = deque([v])
                while queue and u not in previous:
                    node = queue.popleft()
                    for succ in sorted(set(adjacency.get(node, ())) & members):
                        if succ not in previous:
                            previous[succ] = node
                            queue.append(succ)
                ring = [u]  # u, then back from u to v along the shortest path: reversed
                step = previous[u]
                while step is not None:
                    ring.append(step)
                    step = previous[step]
                ring = [u, *reversed(ring[1:])]  # u -> v -> ... (the cycle without its end)
                k = ring.index(min(ring))
                canonical = tuple(ring[k:] + ring[:k])
                cycles.setdefault(canonical, [*canonical, canonical[0]])
    return sorted(cycles.values())


def describe_cycle(cycle: list[str], graph: Mapping[str, list[Edge]]) -> str:
    lines = [" -> ".join(cycle)]
    for a, b in itertools.pairwise(cycle):
        where = next(e.where for e in graph.get(a, []) if e.target == b)
        lines.append(f"    {a} -> {b}: {where}")
    return "\n".join(lines)


def cycle_report(graph: Mapping[str, list[Edge]]) -> list[str]:
    adjacency = {m: {e.target for e in edges} for m, edges in graph.items()}
    return [describe_cycle(c, graph) for c in find_cycles(adjacency)]


# --- layers -----------------------------------------------------------------------------------


@dataclass(frozen=True)
class Unit:
    """One row of the layer table: a package, a module or a pattern, relative to the root."""

    name: str
    layer: int
    may_import: frozenset[str] | None  # None: anything in a lower layer


_ROW = re.compile(r"^\|\s*(\d+)\s*\|\s*`([^`]+)`\s*\|([^|]*)\|")


def parse_layers(text: str) -> dict[str, Unit]:
    """The table between ``<!-- layers:begin -->`` and ``<!-- layers:end -->``.

    Rows ``| layer | `unit` | may import | ... |``; names relative to the package root
    (``safeguard_nn`` itself is the root ``__init__.py``); "may import" lists backticked units,
    ``—`` for none, or "any lower layer".
    """
    match = re.search(r"<!-- layers:begin -->(.*?)<!-- layers:end -->", text, re.S)
    assert match, "docs/architecture.md has no <!-- layers:begin --> ... <!-- layers:end --> table"
    units: dict[str, Unit] = {}
    for line in match.group(1).splitlines():
        row = _ROW.match(line.strip())
        if not row:
            continue
        layer, name, allowed = int(row.group(1)), row.group(2), row.group(3)
        assert name not in units, f"unit {name!r} listed twice in the layer table"
        may = None if ANY_LOWER in allowed else frozenset(re.findall(r"`([^`]+)`", allowed))
        units[name] = Unit(name, layer, may)
    assert units, "the layer table of docs/architecture.md has no rows"
    return units


@functools.cache
def doc_units() -> dict[str, Unit]:
    return parse_layers(DOC.read_text(encoding="utf-8"))


def unit_of(module: str, units: Mapping[str, Unit], root: str = PACKAGE) -> str | None:
    """The unit of a module: exact name, else a ``*`` pattern, else the longest package prefix."""
    if module == root:
        return root if root in units else None
    rel = module[len(root) + 1 :]
    if rel in units:
        return rel
    patterns = [u for u in units if "*" in u and fnmatch.fnmatchcase(rel, u)]
    if patterns:
        return max(patterns, key=len)
    prefixes = [u for u in units if "*" not in u and u != root and rel.startswith(u + ".")]
    return max(prefixes, key=len) if prefixes else None


def layer_violations(
    graph: Mapping[str, list[Edge]], units: Mapping[str, Unit], root: str = PACKAGE
) -> list[str]:
    """Explicit imports into another unit that the importing unit's row does not allow."""
    found: list[str] = []
    for module, edges in sorted(graph.items()):
        own = unit_of(module, units, root)
        if own is None:
            continue  # reported by test_every_module_has_a_layer
        for edge in edges:
            if edge.implicit:
                continue
            other = unit_of(edge.target, units, root)
            if other is None or other == own:
                continue
            mine, theirs = units[own], units[other]
            allowed = mine.may_import
            if not (theirs.layer < mine.layer if allowed is None else other in allowed):
                found.append(
                    f"{module} [{own}, layer {mine.layer}] imports {edge.target} "
                    f"[{other}, layer {theirs.layer}]: {edge.where}"
                )
    return found


def table_problems(units: Mapping[str, Unit]) -> list[str]:
    """The table contradicts itself: listed imports above a row, or a cycle of allowances."""
    problems: list[str] = []
    for unit in units.values():
        for other in sorted(unit.may_import or ()):
            if other not in units:
                problems.append(f"{unit.name} may import {other!r}, which is no unit of the table")
            elif units[other].layer > unit.layer:
                problems.append(
                    f"{unit.name} (layer {unit.layer}) may import {other} "
                    f"(layer {units[other].layer}, above it)"
                )
    allowed = {u.name: set(u.may_import or ()) & set(units) for u in units.values()}
    problems += [f"allowances form a cycle: {' -> '.join(c)}" for c in find_cycles(allowed)]
    return problems


def private_violations(graph: Mapping[str, list[Edge]]) -> list[str]:
    """Imports of a ``_private`` module or package from outside the package that holds it."""
    found: list[str] = []
    for module, edges in sorted(graph.items()):
        for edge in edges:
            if edge.implicit:
                continue
            parts = edge.target.split(".")
            for i, part in enumerate(parts):
                if part.startswith("_") and not part.startswith("__"):
                    owner = ".".join(parts[:i])
                    if module != owner and not module.startswith(owner + "."):
                        found.append(
                            f"{module} imports {edge.target}, private to {owner}: {edge.where}"
                        )
                    break
    return found


# --- self-tests: the checker catches what it is meant to catch ---------------------------------

_FAKE_DOC = """
<!-- layers:begin -->
| layer | unit | may import |
| ---: | --- | --- |
| 0 | `low` | — |
| 1 | `mid` | `low` |
| 1 | `side` | `low`, `mid` |
| 2 | `*.__main__` | any lower layer |
| 3 | `pkg` | any lower layer |
<!-- layers:end -->
"""


def _fake_graph(pairs: Iterable[tuple[str, str]]) -> dict[str, list[Edge]]:
    graph: dict[str, list[Edge]] = {}
    for a, b in pairs:
        graph.setdefault(f"pkg.{a}", []).append(Edge(f"pkg.{a}", f"pkg.{b}", "fake.py:1"))
        graph.setdefault(f"pkg.{b}", [])
    return graph


def test_checker_catches_a_synthetic_cycle() -> None:
    graph = _fake_graph(
        [("low.a", "low.b"), ("low.b", "low.c"), ("low.c", "low.a"), ("mid", "low.a")]
    )
    cycles = cycle_report(graph)
    assert len(cycles) == 1
    assert cycles[0].splitlines()[0] == "pkg.low.a -> pkg.low.b -> pkg.low.c -> pkg.low.a"
    assert find_cycles({"a": ["b"], "b": ["a", "c"], "c": ["b"], "d": ["a"]}) == [
        ["a", "b", "a"],
        ["b", "c", "b"],
    ]
    assert cycle_report(_fake_graph([("mid", "low.a"), ("low.a", "low.b")])) == []


def test_checker_catches_a_synthetic_upward_import() -> None:
    units = parse_layers(_FAKE_DOC)
    assert units["side"].may_import == {"low", "mid"} and units["pkg"].may_import is None
    assert unit_of("pkg", units, "pkg") == "pkg"
    assert unit_of("pkg.mid.deep.x", units, "pkg") == "mid"
    assert unit_of("pkg.low.__main__", units, "pkg") == "*.__main__"
    assert unit_of("pkg.elsewhere", units, "pkg") is None
    fine = _fake_graph(
        [("mid.a", "low.b"), ("side", "mid.a"), ("low.b", "low.c"), ("mid.__main__", "side")]
    )
    assert layer_violations(fine, units, "pkg") == []
    upward = _fake_graph([("low.b", "mid.a")])
    assert layer_violations(upward, units, "pkg") == [
        "pkg.low.b [low, layer 0] imports pkg.mid.a [mid, layer 1]: fake.py:1"
    ]
    sideways = _fake_graph([("mid", "side")])  # same layer, not listed
    assert len(layer_violations(sideways, units, "pkg")) == 1
    assert len(layer_violations(_fake_graph([("low.__main__", "pkg")]), units, "pkg")) == 1
    bad_table = parse_layers(_FAKE_DOC.replace("| 1 | `mid` | `low` |", "| 1 | `mid` | `side` |"))
    assert table_problems(bad_table) == ["allowances form a cycle: mid -> side -> mid"]
    assert table_problems(units) == []
    private = _fake_graph([("low", "mid._engine.core"), ("mid.x", "mid._engine.core")])
    assert private_violations(private) == [
        "pkg.low imports pkg.mid._engine.core, private to pkg.mid: fake.py:1"
    ]


def test_resolver_reads_every_import_form(tmp_path: Path) -> None:
    files = {
        "__init__.py": "from pkg.b import thing\n",
        "a/__init__.py": "from . import x\n",
        "a/x.py": "import pkg.b.y as y\nfrom ..b import y as also\n",
        "a/z.py": (
            "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from pkg.a import x\n"
            "def f():\n    from pkg.b.y import name\n    from pkg import gone\n"
        ),
        "b/__init__.py": "thing = 1\n",
        "b/y.py": "import os\nfrom .. import a\n",
    }
    for rel, text in files.items():
        (tmp_path / "pkg" / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / "pkg" / rel).write_text(text)
    graph, unresolved = build_graph(tmp_path / "pkg")
    explicit = {m: sorted(e.target for e in es if not e.implicit) for m, es in graph.items()}
    assert explicit == {
        "pkg": ["pkg.b"],
        "pkg.a": ["pkg.a.x"],
        "pkg.a.x": ["pkg.b.y", "pkg.b.y"],
        "pkg.a.z": ["pkg", "pkg.a.x", "pkg.b.y"],
        "pkg.b": [],
        "pkg.b.y": ["pkg.a"],
    }
    contexts = {e.where.split(" ", 1)[1] for e in graph["pkg.a.z"]}
    assert contexts >= {"(TYPE_CHECKING)", "(in f())"}
    implicit = {(m, e.target) for m, es in graph.items() for e in es if e.implicit}
    assert implicit == {("pkg.a.x", "pkg.b"), ("pkg.a.z", "pkg.b")}
    assert unresolved == []
    assert cycle_report(graph)[0].startswith("pkg.a -> pkg.a.x -> pkg.b.y -> pkg.a")
    (tmp_path / "pkg" / "a" / "z.py").write_text("from pkg.missing import q\n")
    assert build_graph(tmp_path / "pkg")[1] == ["pkg/a/z.py:1 (module level): pkg.missing.q"]


# --- the package ------------------------------------------------------------------------------


def test_layer_table_is_consistent() -> None:
    units = doc_units()
    problems = table_problems(units)
    modules = set(package_graph()[0])
    for name in units:
        if "*" in name:
            continue
        full = PACKAGE if name == PACKAGE else f"{PACKAGE}.{name}"
        if full not in modules:
            problems.append(f"unit {name!r} of the layer table is no module or package")
    if problems:
        pytest.fail("docs/architecture.md layer table:\n" + "\n".join(problems), pytrace=False)


def test_every_module_has_a_layer() -> None:
    units = doc_units()
    unlisted = [m for m in package_graph()[0] if unit_of(m, units) is None]
    if unlisted:
        pytest.fail(
            "modules in no layer of docs/architecture.md:\n" + "\n".join(unlisted), pytrace=False
        )


def test_every_import_resolves() -> None:
    unresolved = package_graph()[1]
    if unresolved:
        pytest.fail("imports of missing modules:\n" + "\n".join(unresolved), pytrace=False)


def test_no_import_cycles() -> None:
    cycles = cycle_report(package_graph()[0])
    if cycles:
        pytest.fail(f"{len(cycles)} import cycle(s):\n" + "\n".join(cycles), pytrace=False)


def test_imports_follow_the_layers() -> None:
    found = layer_violations(package_graph()[0], doc_units())
    if found:
        head = f"{len(found)} import(s) not allowed by docs/architecture.md:\n"
        pytest.fail(head + "\n".join(found), pytrace=False)


def test_private_modules_stay_private() -> None:
    found = private_violations(package_graph()[0])
    if found:
        pytest.fail("private modules imported from outside:\n" + "\n".join(found), pytrace=False)


def test_modules_are_short() -> None:
    counts = {
        path.relative_to(ROOT).as_posix(): len(path.read_text(encoding="utf-8").splitlines())
        for path, _ in discover(ROOT / PACKAGE).values()
    }
    problems = []
    for rel, n in sorted(counts.items()):
        limit = LINE_ALLOWANCE.get(rel, MAX_LINES)
        if n > limit:
            problems.append(f"{rel}: {n} lines (limit {limit})")
    for rel, n in sorted(LINE_ALLOWANCE.items()):
        if counts.get(rel, 0) <= MAX_LINES:
            problems.append(f"{rel}: in LINE_ALLOWANCE ({n}) but now within {MAX_LINES}: drop it")
    if problems:
        pytest.fail("modules over the line limit:\n" + "\n".join(problems), pytrace=False)


def outside_private_imports(paths: Iterable[Path]) -> list[str]:
    """Imports of a ``_private`` part of the package from scripts outside it (benchmarks)."""
    found = []
    for path in paths:
        visitor = _Imports(path.stem, False, PACKAGE)
        visitor.visit(ast.parse(path.read_text(encoding="utf-8"), filename=str(path)))
        for source, name, line, _ in visitor.found:
            dotted = source.split(".") + ([name] if name else [])
            if any(p.startswith("_") and not p.startswith("__") for p in dotted):
                found.append(f"{path.name}:{line}: {'.'.join(dotted)}")
    return found


def test_benchmarks_use_the_public_api(tmp_path: Path) -> None:
    bad = tmp_path / "bad.py"
    bad.write_text("import safeguard_nn.sim._fused.rk4 as m\nfrom safeguard_nn.sim import _x\n")
    assert len(outside_private_imports([bad])) == 2  # the checker sees both forms
    found = outside_private_imports(sorted((ROOT / "benchmarks").glob("*.py")))
    if found:
        pytest.fail("benchmarks import private modules:\n" + "\n".join(found), pytrace=False)


def tree_entries(text: str) -> set[str]:
    """Paths (relative to safeguard_nn/) that the folder tree of docs/architecture.md lists."""
    lines = text.splitlines()
    start = lines.index("safeguard_nn/")
    listed: set[str] = set()
    stack: list[str] = []
    for line in itertools.takewhile(lambda s: not s.startswith("```"), lines[start + 1 :]):
        m = re.search(r"(?:├── |└── )(\S+)", line)
        if m:
            stack = [*stack[: m.start(1) // 4 - 1], m.group(1).rstrip("/")]
            listed.add("/".join(stack))
    return listed


def test_the_folder_tree_lists_every_module() -> None:
    sample = "safeguard_nn/\n├── a/\n│   └── b.py   x\n└── c.py\n```"
    assert tree_entries(sample) == {"a", "a/b.py", "c.py"}  # nesting read from the indent
    listed = tree_entries(DOC.read_text(encoding="utf-8"))
    modules = {
        path.relative_to(ROOT / PACKAGE).as_posix()
        for path, is_pkg in discover(ROOT / PACKAGE).values()
        if not is_pkg
    }
    assert not modules - listed, f"modules missing from the tree: {sorted(modules - listed)}"
    files = {p.relative_to(ROOT / PACKAGE).as_posix() for p in (ROOT / PACKAGE).rglob("*.py")}
    stale = {e for e in listed if e.endswith(".py")} - files
    assert not stale, f"the tree lists modules that do not exist: {sorted(stale)}"
