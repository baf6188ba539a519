"""Execute every notebook in ``notebooks/`` and check the figures it writes.

Each ``notebooks/*.ipynb`` is run top to bottom with nbclient (kernel
``python3``, working directory = the notebooks folder, as CI does); the
executed copy is kept in memory, so the committed notebooks stay without
outputs. Notebooks listed in :data:`FIGURES` must (re)write those files
during the run.
"""

from __future__ import annotations

import re
import struct
import time
from pathlib import Path

import pytest

try:  # any ImportError, not only a missing module: a broken jupyter stack also skips
    import nbclient
    import nbformat
    from nbclient.exceptions import CellExecutionError
except ImportError as exc:
    pytest.skip(f"notebooks not executed: nbclient/nbformat not importable ({exc}); "
                "install with pip install -e '.[test]'", allow_module_level=True)

NOTEBOOKS_DIR = Path(__file__).resolve().parents[1] / "notebooks"
NOTEBOOKS = sorted(NOTEBOOKS_DIR.glob("*.ipynb"))

#: Files each notebook must write, relative to the notebooks folder.
FIGURES = {
    "01_paper_linear.ipynb": ("figures/fig3_step_responses.png",),
    "02_nonlinear_validation.ipynb": ("figures/fig4_theta_approach.png", "figures/fig4_theta_cruise.png",
                                      "figures/fig5_isolation.png"),
}

CELL_TIMEOUT_S = 300
KERNEL = "python3"
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
MIN_PNG_BYTES = 20_000          # a 7 x 5 grid of plotted curves is far larger
MIN_PNG_SIDE_PX = 400


def run_notebook(path: Path):
    """Execute a notebook in its own folder; return the executed copy."""
    nb = nbformat.read(path, as_version=4)
    client = nbclient.NotebookClient(
        nb,
        timeout=CELL_TIMEOUT_S,
        kernel_name=KERNEL,
        resources={"metadata": {"path": str(path.parent)}},
    )
    try:
        client.execute()
    except CellExecutionError as exc:
        plain = re.sub(r"\x1b\[[0-9;]*m", "", str(exc))     # IPython colours the traceback
        pytest.fail(f"{path.name} failed:\n{plain}", pytrace=False)
    return nb


def check_png(path: Path, written_after: float) -> None:
    """Assert that ``path`` is a non-trivial PNG written after ``written_after``."""
    assert path.is_file(), f"{path} was not written"
    st = path.stat()
    assert st.st_mtime > written_after, f"{path} was not rewritten by this run (mtime {st.st_mtime} <= {written_after})"
    assert st.st_size >= MIN_PNG_BYTES, f"{path} is only {st.st_size} bytes"
    data = path.read_bytes()
    assert data[:8] == PNG_SIGNATURE, f"{path} is not a PNG"
    assert data[12:16] == b"IHDR", f"{path}: first chunk is not IHDR"
    width, height = struct.unpack(">II", data[16:24])
    assert min(width, height) >= MIN_PNG_SIDE_PX, f"{path} is only {width} x {height} px"
    assert data[-8:-4] == b"IEND", f"{path} is truncated (no IEND chunk)"


def test_figure_table_names_existing_notebooks():
    missing = sorted(set(FIGURES) - {p.name for p in NOTEBOOKS})
    assert not missing, f"FIGURES lists notebooks that do not exist: {missing}"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_notebook_is_saved_without_outputs(path):
    nb = nbformat.read(path, as_version=4)
    dirty = [i for i, c in enumerate(nb.cells)
             if c.cell_type == "code" and (c.get("outputs") or c.get("execution_count") is not None)]
    assert not dirty, f"{path.name}: clear the outputs of cells {dirty} before saving"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.name for p in NOTEBOOKS])
def test_notebook_runs(path):
    start = time.time()
    run_notebook(path)
    for rel in FIGURES.get(path.name, ()):
        check_png(NOTEBOOKS_DIR / rel, written_after=start)
