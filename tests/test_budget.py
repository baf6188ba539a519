"""wcopt.budget: what a command would commit is refused before any work, with the figure and the limit."""

import subprocess
import sys

import pytest

from wcopt.budget import check_trace_memory, max_local_workers, run_estimate
from wcopt.errors import SpecError
from wcopt.search import Settings
from wcopt.spec import Coverage

from tests.conftest import DATA, ROOT


def _cli(*argv, **env):
    import os
    return subprocess.run([sys.executable, "-m", "wcopt.cli", *map(str, argv)], capture_output=True, text=True,
                          cwd=ROOT, env={**os.environ, **env})


def test_the_estimate_bounds_every_restart_seed_and_confirmation():
    cfg = Settings(60, 2, 4, 0.02, True, (1, 2), True)
    est = run_estimate(216, 7, cfg, Coverage())
    assert est.simulations == 216 * (60 + 60 + 120 + 240) * 2 + 2 * 7 * 2 * 688 == 226_624
    quick = Settings(12, 1, 1, 0.02, False, (1,), False)
    assert run_estimate(216, 7, quick, Coverage()).simulations == 216 * 12


def test_a_run_over_budget_is_refused_and_writes_nothing(tmp_path):
    out = tmp_path / "o"
    res = _cli("run", DATA / "tiny.yaml", "--out", out, "--max-simulations", 100)
    assert res.returncode == 2 and "more than the limit of 100" in res.stderr and not out.exists()
    res = _cli("run", DATA / "tiny.yaml", "--out", out, WCOPT_MAX_SIMULATIONS="50")
    assert res.returncode == 2 and "limit of 50" in res.stderr and not out.exists()


def test_horizons_whose_traces_do_not_fit_are_refused():
    assert check_trace_memory(20.0, 0.01, 30) == 2001
    for bad in (float("nan"), float("inf"), 0.0, -1.0):
        with pytest.raises(SpecError, match="must be a finite number > 0"):
            check_trace_memory(bad, 0.01, 30)
    with pytest.raises(SpecError, match=r"GiB of traces, more than the limit of 4 GiB"):
        check_trace_memory(1e9, 0.01, 30)
    res = _cli("simulate", ROOT / "models" / "paper_linear.py", "--duration", "1e9")
    assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1


def test_too_many_local_workers_are_refused(tmp_path):
    n = max_local_workers() + 1
    for backend in ("joblib", "dask"):
        res = _cli("run", DATA / "tiny.yaml", "--out", tmp_path / backend, "--workers", n, "--backend", backend)
        assert res.returncode == 2 and f"--workers {n}: more local processes" in res.stderr
        assert not (tmp_path / backend).exists()
