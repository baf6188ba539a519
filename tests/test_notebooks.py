"""Execute every notebook in ``notebooks/`` and check the figures it writes.

Each ``notebooks/*.ipynb`` is run top to bottom with nbclient (kernel
``python3``, working directory = the notebooks folder, as CI does); the
executed copy is kept in memory, so the committed notebooks stay without
outputs. The notebooks write their figures to ``$WCOPT_NB_OUT`` (by default
``notebooks/figures``, where the README takes them from) and their scratch
output (campaign stores, baselines) to a temporary folder inside it; the test
points ``WCOPT_NB_OUT`` at a pytest temporary folder and checks that a run
leaves ``notebooks/`` untouched. Notebooks listed in :data:`FIGURES` must
write those files there and display them inline.
"""

from __future__ import annotations

import math
import re
import shutil
import struct
import subprocess
import time
from pathlib import Path

import pytest

try:  # any ImportError, not only a missing module: a broken jupyter stack also skips
    import ipykernel  # noqa: F401  (the kernel nbclient starts)
    import nbclient
    import nbformat
    from nbclient.exceptions import CellExecutionError, CellTimeoutError, DeadKernelError
except ImportError as exc:
    pytest.skip(f"notebooks not executed: nbclient/nbformat/ipykernel not importable ({exc}); "
                "install with pip install -e '.[test]'", allow_module_level=True)

NOTEBOOKS_DIR = Path(__file__).resolve().parents[1] / "notebooks"
NOTEBOOKS = sorted(NOTEBOOKS_DIR.glob("*.ipynb"))

#: Environment variable naming the folder a notebook writes to.
OUT_ENV = "WCOPT_NB_OUT"

MIN_PNG_BYTES = 20_000          # a 7 x 5 grid of plotted curves is far larger
MIN_PNG_SIDE_PX = 400

#: Figures each notebook must write into ``$WCOPT_NB_OUT`` and display:
#: file name -> (minimum size in bytes, minimum width and height in px).
FIGURES = {
    "01_paper_linear.ipynb": {"fig3_step_responses.png": (MIN_PNG_BYTES, MIN_PNG_SIDE_PX)},
    "02_nonlinear_validation.ipynb": {"fig4_theta_approach.png": (MIN_PNG_BYTES, MIN_PNG_SIDE_PX),
                                      "fig4_theta_cruise.png": (MIN_PNG_BYTES, MIN_PNG_SIDE_PX),
                                      "fig5_isolation.png": (MIN_PNG_BYTES, MIN_PNG_SIDE_PX)},
    "03_threshold_campaign.ipynb": {"nb03_margins.png": (10_000, 300),        # small single-axes plots
                                    "nb03_convergence.png": (8_000, 300)},
}

CELL_TIMEOUT_S = 300            # any one cell
NOTEBOOK_TIMEOUT_S = 900        # all cells of one notebook together
KERNEL = "python3"
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
ANSI_ESCAPE = re.compile(r"\x1b\[[0-9;]*m")     # IPython colours the traceback


def run_notebook(path: Path):
    """Execute a notebook in its own folder; return the executed copy.

    Each cell gets at most :data:`CELL_TIMEOUT_S`, the whole notebook at most
    :data:`NOTEBOOK_TIMEOUT_S`. A failing cell fails the test with its
    traceback.
    """
    nb = nbformat.read(path, as_version=4)
    deadline = time.monotonic() + NOTEBOOK_TIMEOUT_S

    def cell_timeout(cell) -> int:
        # nbclient reads 0 or less as "no timeout": never return less than 1 s
        return max(1, min(CELL_TIMEOUT_S, math.ceil(deadline - time.monotonic())))

    client = nbclient.NotebookClient(
        nb,
        timeout=CELL_TIMEOUT_S,
        timeout_func=cell_timeout,
        kernel_name=KERNEL,
        resources={"metadata": {"path": str(path.parent)}},
    )
    try:
        client.execute()
    except CellExecutionError as exc:
        pytest.fail(f"{path.name} failed:\n{ANSI_ESCAPE.sub('', str(exc))}", pytrace=False)
    except CellTimeoutError as exc:
        pytest.fail(f"{path.name} timed out (a cell gets {CELL_TIMEOUT_S} s, the notebook "
                    f"{NOTEBOOK_TIMEOUT_S} s):\n{ANSI_ESCAPE.sub('', str(exc))}", pytrace=False)
    except DeadKernelError as exc:
        pytest.fail(f"{path.name}: the kernel died: {exc}", pytrace=False)
    return nb


def git_status(folder: Path) -> str | None:
    """``git status --porcelain -- folder``, or None when git or a checkout is missing."""
    git = shutil.which("git")
    if git is None:
        return None
    try:
        inside = subprocess.run([git, "-C", str(folder), "rev-parse", "--is-inside-work-tree"],
                                capture_output=True, text=True, timeout=60)
        if inside.returncode != 0 or inside.stdout.strip() != "true":
            return None
        status = subprocess.run([git, "-C", str(folder), "status", "--porcelain", "--", "."],
                                capture_output=True, text=True, timeout=60, check=True)
    except (OSError, subprocess.SubprocessError):
        return None
    return status.stdout


def file_stamps(folder: Path) -> dict[str, tuple[int, int]]:
    """(mtime_ns, size) of every file under ``folder``, except Python and Jupyter caches.

    Catches a notebook rewriting a tracked figure with identical bytes, which
    ``git status`` does not show.
    """
    stamps = {}
    for p in folder.rglob("*"):
        if p.is_file() and not {"__pycache__", ".ipynb_checkpoints"} & set(p.relative_to(folder).parts):
            st = p.stat()
            stamps[str(p.relative_to(folder))] = (st.st_mtime_ns, st.st_size)
    return stamps


def inline_images(nb) -> int:
    """Number of PNG images among the outputs of the executed notebook."""
    return sum("image/png" in out.get("data", {})
               for cell in nb.cells if cell.cell_type == "code" for out in cell.get("outputs", ()))


def check_png(path: Path, written_after: float, min_bytes: int, min_side_px: int) -> None:
    """Assert that ``path`` is a non-trivial PNG written after ``written_after``."""
    assert path.is_file(), f"{path} was not written"
    st = path.stat()
    assert st.st_mtime > written_after, f"{path} was not rewritten by this run (mtime {st.st_mtime} <= {written_after})"
    assert st.st_size >= min_bytes, f"{path} is only {st.st_size} bytes"
    data = path.read_bytes()
    assert data[:8] == PNG_SIGNATURE, f"{path} is not a PNG"
    assert data[12:16] == b"IHDR", f"{path}: first chunk is not IHDR"
    width, height = struct.unpack(">II", data[16:24])
    assert min(width, height) >= min_side_px, f"{path} is only {width} x {height} px"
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
def test_notebook_runs(path, tmp_path, monkeypatch):
    out_dir = tmp_path / "nb_out"
    monkeypatch.setenv(OUT_ENV, str(out_dir))       # the kernel inherits the environment
    status_before = git_status(NOTEBOOKS_DIR)
    stamps_before = file_stamps(NOTEBOOKS_DIR)
    start = time.time()
    nb = run_notebook(path)

    figures = FIGURES.get(path.name, {})
    for name, (min_bytes, min_side_px) in figures.items():
        check_png(out_dir / name, written_after=start, min_bytes=min_bytes, min_side_px=min_side_px)
    shown = inline_images(nb)
    assert shown >= len(figures), f"{path.name} displays {shown} images inline, expected at least {len(figures)}"

    stamps_after = file_stamps(NOTEBOOKS_DIR)
    touched = sorted(n for n in stamps_before.keys() | stamps_after.keys()
                     if stamps_before.get(n) != stamps_after.get(n))
    assert not touched, f"{path.name} wrote into {NOTEBOOKS_DIR} (not into ${OUT_ENV}): {touched}"
    if status_before is not None:           # git and a checkout available
        status_after = git_status(NOTEBOOKS_DIR)
        assert status_after == status_before, (
            f"{path.name} changed `git status --porcelain -- notebooks`:\n"
            f"before:\n{status_before or '(clean)'}\nafter:\n{status_after or '(clean)'}")
