"""mypy is clean on wcopt/ (configuration: ``[tool.mypy]`` in pyproject.toml), in the default test step."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_mypy_is_clean_on_wcopt():
    p = subprocess.run([sys.executable, "-m", "mypy", "wcopt"], cwd=ROOT, capture_output=True, text=True,
                       timeout=600)
    assert p.returncode == 0, p.stdout + p.stderr
