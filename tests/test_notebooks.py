"""Every notebook in notebooks/ runs from top to bottom without an error and prints its key numbers.

Each notebook has one code cell tagged ``key-number`` (cell metadata ``tags``) that prints lines
``name = value [unit]``; ``KEY_NUMBERS`` holds the values they must show. The executed notebooks
are written to ``build/notebooks/``, where the documentation site takes them from (docs/hooks.py),
so that building the site does not execute them again.
"""

from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))
EXECUTED_NOTEBOOKS = ROOT / "build" / "notebooks"  # read by docs/hooks.py
KEY_TAG = "key-number"

# notebook -> {name: (value, rtol)}, what the cell tagged KEY_TAG prints.
KEY_NUMBERS = {
    # The default scenario in float32, as the notebook runs it. The float64 run gives 0.33740 m and
    # 0.031928 deg (tests/test_paper_scenario.py); the tolerances cover both precisions.
    "paper_reproduction.ipynb": {
        "position RMS, final 10 s": (0.33741, 1e-4),
        "attitude RMS, final 10 s": (0.031997, 3e-3),
    },
    # 64 samples of the default scenario's dispersions in float32 (printed to 6 digits).
    "monte_carlo.ipynb": {"pos_rms_window_mean": (0.323577, 1e-5), "diverged_count": (0, 0.0)},
    # 4 Adam iterations on eta (4 samples x 5 s), then 8 held-out samples, float32.
    "gain_tuning.ipynb": {
        "final_training_loss": (0.959374, 1e-5),
        "held_out_pos_rms_window_default": (1.05501, 1e-5),
        "held_out_pos_rms_window_tuned": (1.00851, 1e-5),
        "held_out_diverged": (0, 0.0),
    },
}


def key_cell(notebook, name: str):
    """The one code cell tagged KEY_TAG of the notebook called name."""
    cells = [c for c in notebook.cells if c.cell_type == "code" and KEY_TAG in c.metadata.get("tags", [])]
    assert len(cells) == 1, f"{name}: expected one code cell tagged {KEY_TAG!r} (metadata 'tags'), found {len(cells)}"
    return cells[0]


def printed_numbers(cell) -> dict:
    """The ``name = value [unit]`` lines of a cell's printed output, as {name: value string}."""
    text = "".join(o.get("text", "") for o in cell.outputs if o.output_type == "stream")
    pairs = (line.partition(" = ") for line in text.splitlines())
    return {name.strip(): value.split()[0] for name, sep, value in pairs if sep and value.split()}


def test_there_are_notebooks():
    assert NOTEBOOKS


def test_printed_numbers_are_parsed():
    cell = nbformat.v4.new_code_cell()
    cell.outputs = [nbformat.v4.new_output("stream", text="a, b = 0.5 m\nnot a pair\nflag = True\nc = 2e-3\n")]
    assert printed_numbers(cell) == {"a, b": "0.5", "flag": "True", "c": "2e-3"}


def test_every_notebook_is_run_and_checked():
    assert (
        {p.name for p in NOTEBOOKS}
        == set(KEY_NUMBERS)
        == {c.notebook for c in (TestPaperReproduction, TestMonteCarlo, TestGainTuning)}
    )


def run_and_check(name: str, monkeypatch):
    """Execute notebooks/``name``, store the executed copy for the site and check its key numbers."""
    path = ROOT / "notebooks" / name
    notebook = nbformat.read(path, as_version=4)
    monkeypatch.setenv("PYTHONPATH", str(ROOT))  # the kernel imports this checkout's jaxquad
    NotebookClient(
        notebook, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(path.parent)}}
    ).execute()  # raises on the first cell that fails
    EXECUTED_NOTEBOOKS.mkdir(parents=True, exist_ok=True)
    nbformat.write(notebook, EXECUTED_NOTEBOOKS / path.name)

    printed = printed_numbers(key_cell(notebook, path.name))
    assert path.name in KEY_NUMBERS, f"{path.name} has no row in KEY_NUMBERS of {Path(__file__).name}: {printed}"
    for name, (expected, rtol) in KEY_NUMBERS[path.name].items():
        assert name in printed, f"{path.name}: the {KEY_TAG!r} cell prints no {name!r} = ... (it prints {printed})"
        assert float(printed[name]) == pytest.approx(expected, rel=rtol), f"{path.name}: {name}"


# One class per notebook: pytest-xdist's loadscope distribution runs them on different workers.
class TestPaperReproduction:
    notebook = "paper_reproduction.ipynb"

    def test_runs_and_prints_its_key_numbers(self, monkeypatch):
        run_and_check(self.notebook, monkeypatch)


class TestMonteCarlo:
    notebook = "monte_carlo.ipynb"

    def test_runs_and_prints_its_key_numbers(self, monkeypatch):
        run_and_check(self.notebook, monkeypatch)


class TestGainTuning:
    notebook = "gain_tuning.ipynb"

    def test_runs_and_prints_its_key_numbers(self, monkeypatch):
        run_and_check(self.notebook, monkeypatch)
