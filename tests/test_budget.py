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


def test_a_run_whose_rows_do_not_fit_in_memory_is_refused(tmp_path):
    out = tmp_path / "o"
    res = _cli("run", DATA / "tiny.yaml", "--out", out, WCOPT_MAX_MEMORY_GIB="0.0001")
    assert res.returncode == 2 and "GiB of memory when its bounds are computed" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1 and not out.exists()


def test_the_row_estimate_bounds_the_rows_a_run_reads_back(tmp_path):
    import tracemalloc
    from wcopt.budget import row_bytes
    from wcopt.store import EvaluationStore
    out = tmp_path / "o"
    assert _cli("run", DATA / "tiny.yaml", "--out", out, "--quick", "--no-report").returncode == 0
    with EvaluationStore.open(out / "store.sqlite", None, read_only=True) as st:
        n = st.count()
        tracemalloc.start()
        rows = st.evaluations()
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
    n_residuals = len(rows[0].values["sup"]) if isinstance(rows[0].values, dict) else None
    assert n > 20 and n_residuals
    assert peak / n <= row_bytes(n_residuals) <= 2 * peak / n     # an upper bound, not a wild one


def test_a_campaign_that_multiplies_into_too_many_families_is_refused_before_listing_them(tmp_path):
    import time
    import yaml
    c = yaml.safe_load((DATA / "tiny.yaml").read_text())
    c["model"] = str(ROOT / "models" / "paper_linear.py")
    c["parameters"] = {"ka": [5.625 + 0.001 * i for i in range(3000)]}
    c["maneuvers"][0]["amplitude"] = [0.001 * i for i in range(1, 3001)]
    (tmp_path / "c.yaml").write_text(yaml.safe_dump(c))
    t0 = time.monotonic()
    res = _cli("run", tmp_path / "c.yaml", "--out", tmp_path / "o")
    assert res.returncode == 2 and "expands into 36,000,000 families" in res.stderr, res.stderr
    assert time.monotonic() - t0 < 300 and not (tmp_path / "o").exists()   # listing 36e6 families takes hours
    res = _cli("run", tmp_path / "c.yaml", "--out", tmp_path / "o", WCOPT_MAX_FAMILIES="abc")
    assert res.returncode == 2 and "WCOPT_MAX_FAMILIES='abc': expected a number" in res.stderr
