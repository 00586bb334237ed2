"""The notebooks in notebooks/ execute (nbclient, the venv's python3 kernel) and are stripped."""

from __future__ import annotations

from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
pytest.importorskip("ipykernel")

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))


def test_notebooks_present() -> None:
    assert {p.name for p in NOTEBOOKS} >= {"figs_1_3.ipynb", "fig_4.ipynb", "figs_5_6.ipynb"}


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_stripped(path: Path) -> None:
    nb = nbformat.read(path, as_version=4)
    for cell in nb.cells:
        if cell.cell_type == "code":
            assert cell.outputs == [] and cell.execution_count is None, path.name


#: nbmake's default per-cell timeout: ``pytest --nbmake notebooks`` gives each cell 300 s.
CELL_TIMEOUT_S = 300

RUNS = [pytest.param(p, False, id=p.name) for p in NOTEBOOKS] + [
    pytest.param(ROOT / "notebooks" / "figs_5_6.ipynb", True, id="figs_5_6.ipynb-recompute")
]


def _outputs_text(nb: object) -> str:
    cells = nb.cells  # type: ignore[attr-defined]
    return "".join(
        str(o.get("text", "")) + str(o.get("data", {}).get("text/markdown", ""))
        for c in cells
        for o in c.get("outputs", [])
    )


@pytest.mark.timeout(600)
@pytest.mark.parametrize(("path", "recompute"), RUNS)
def test_notebook_executes(path: Path, recompute: bool, monkeypatch: pytest.MonkeyPatch) -> None:
    """Run in the repo root, each cell within nbmake's 300 s, 1 torch thread.

    As a user opens them: ``figs_5_6`` shows the committed tables and figures of docs/figures.
    SAFEGUARD_FAST=1 keeps ``fig_4`` from rewriting its committed figure. The extra run sets the
    notebook's recompute flag (SAFEGUARD_RECOMPUTE=1) with the reduced setting (FAST): the
    comparison itself runs and logs its progress.
    """
    monkeypatch.setenv("SAFEGUARD_FAST", "1")
    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    monkeypatch.setenv("MPLBACKEND", "Agg")
    if recompute:
        monkeypatch.setenv("SAFEGUARD_RECOMPUTE", "1")
    else:
        monkeypatch.delenv("SAFEGUARD_RECOMPUTE", raising=False)
    nb = nbformat.read(path, as_version=4)
    client = nbclient.NotebookClient(
        nb,
        timeout=CELL_TIMEOUT_S,
        kernel_name="python3",
        resources={"metadata": {"path": str(ROOT)}},
    )
    client.execute()
    errors = [o for c in nb.cells for o in c.get("outputs", []) if o.get("output_type") == "error"]
    assert not errors, errors
    if path.name == "figs_5_6.ipynb":
        text = _outputs_text(nb)
        assert ("(committed" in text) != recompute, "the recompute flag picks the branch"
        assert "a_min =" in text if recompute else "learned σ_φ" in text
