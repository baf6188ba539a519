"""Lane occupancy (issue 21, item 4): every simulator counts its kernel calls; a run reports them per phase."""

import contextlib
import json
import math
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from wcopt.kernel.occupancy import KernelCalls, KernelOccupancy, calls_of, lane_calls, process_calls

ROOT = Path(__file__).resolve().parents[1]
DATA = Path(__file__).resolve().parent / "data"


# ------------------------------------------------------------------ the counts of a batch, by hand

@pytest.mark.parametrize("n, full, small, blocks, padding", [
    (130, 2, 2, 1, 6),        # 130 = 2 x 64 + 2; the 2 padded to one 8-lane block
    (64, 1, 0, 0, 0),         # exactly one full block, nothing for the narrow kernel
    (32, 0, 32, 4, 0),        # a rest of 32 alone: four 8-lane blocks (on one thread, cheaper than one wide)
    (1, 0, 1, 1, 7),          # one point: one 8-lane block, seven lanes of padding
    (200, 3, 8, 1, 0),        # 200 = 3 x 64 + 8
])
def test_a_batch_is_counted_as_full_blocks_and_padded_8_lane_blocks(n, full, small, blocks, padding):
    c = lane_calls(n, 64, 8)
    assert (c.calls, c.scenarios, c.full_blocks, c.small_scenarios, c.small_blocks, c.padding_lanes) == \
        (1, n, full, small, blocks, padding)
    assert c.full_block_share == pytest.approx(64 * full / n)
    assert c.full_blocks * 64 + c.small_scenarios == n and c.partial_blocks == 0


@pytest.mark.parametrize("n, threads, padded", [
    (100, 2, True),      # one full block: the padded one runs beside it on the idle thread, for free
    (72, 2, True),
    (63, 2, False),      # no full block: eight 8-lane blocks on two threads beat one wide block on one
    (136, 2, False),     # two full blocks on two threads: a padded third block is a round of its own
    (40, 1, True),       # one thread: a wide block (4.9 narrow ones) beats five 8-lane blocks
    (32, 1, False),
])
def test_the_rest_is_padded_into_a_wide_block_where_that_is_faster(n, threads, padded):
    from wcopt.kernel.occupancy import lane_split
    full, rest = divmod(n, 64)
    c = lane_calls(n, 64, 8, threads)
    assert (lane_split(n, 64, 8, threads) == n) == padded
    if padded:
        assert (c.full_blocks, c.partial_blocks, c.partial_scenarios, c.small_scenarios) == (full, 1, rest, 0)
        assert f"{rest} in 1 padded block" in c.text()
    else:
        assert (c.full_blocks, c.partial_blocks, c.small_scenarios) == (full, 0, rest)


def test_counts_add_subtract_and_round_trip():
    a, b = lane_calls(130, 64, 8), lane_calls(2, 64, 8)
    s = a + b
    assert (s.calls, s.scenarios, s.full_blocks, s.small_scenarios, s.padding_lanes) == (2, 132, 2, 4, 12)
    assert s.per_call == 66.0 and s.full_block_share == pytest.approx(128 / 132)
    assert s - b == a
    assert KernelCalls.from_dict(json.loads(json.dumps(s.to_dict()))) == s
    occ = KernelOccupancy(a, b)
    assert occ.total == s and KernelOccupancy.from_dict(json.loads(json.dumps(occ.to_dict()))) == occ
    assert KernelCalls().per_call == 0.0 and KernelCalls().full_block_share == 0.0     # no call: no nan in JSON


def test_the_text_gives_calls_scenarios_per_call_and_the_full_block_share():
    text = lane_calls(130, 64, 8).text()
    assert text.startswith("1 call, 130 scenarios, 130.0 per call, 98.5 % in full 64-lane blocks"), text
    assert "2 on the 8-lane kernel (1 block, 6 padding lanes)" in text
    assert KernelCalls(3, 12).text() == "3 calls, 12 scenarios, 4.0 per call (no lane kernel)"


def test_a_simulator_that_does_not_count_counts_nothing():
    assert calls_of(object()) == KernelCalls()


# ------------------------------------------------------------------ the lane kernel counts what it dispatches

@pytest.fixture(scope="module")
def toy():
    pytest.importorskip("numba")
    from tests.test_lanes import transcendental_model
    from wcopt.kernel.nonlinear import BatchSimulator
    m = transcendental_model()
    return m, BatchSimulator(m, "lanes")


def _spy(sim, monkeypatch):
    """Record the scenarios each of the simulator's two lane kernels is given, per call."""
    seen: list = []
    for attr in ("_kernel", "_small"):
        real = getattr(sim, attr)

        def wrapped(*args, _real=real, _attr=attr):
            seen.append((_attr, args[0].shape[0]))
            return _real(*args)
        monkeypatch.setattr(sim, attr, wrapped)
    return seen


def test_the_lane_kernel_counts_the_blocks_it_runs(toy, monkeypatch):
    m, sim = toy
    seen = _spy(sim, monkeypatch)
    rng = np.random.default_rng(0)
    P = m.parameters([{"k": rng.uniform(2, 20), "w": rng.uniform(0.5, 6)} for _ in range(130)])
    before, process = sim.kernel_calls, process_calls()
    sim.run(P, np.arange(130) + 7, 0.5)
    sim.run(P[:1], np.arange(1), 0.5)
    got = sim.kernel_calls - before
    assert seen == [("_kernel", 128), ("_small", 2), ("_small", 1)]     # what the kernels were given
    assert (got.calls, got.scenarios, got.full_blocks, got.small_scenarios, got.small_blocks, got.padding_lanes) \
        == (2, 131, 2, 3, 2, 13)
    assert got.lanes == 64 and got.small_lanes == 8
    assert process_calls() - process == got          # the process's count too


def test_a_padded_wide_block_gives_the_narrow_kernels_bits(toy, monkeypatch):
    """A rest run as one padded 64-lane block or on the 8-lane kernel: the same bits."""
    import dataclasses
    import wcopt.kernel.occupancy as occupancy
    m, sim = toy
    seen = _spy(sim, monkeypatch)
    rng = np.random.default_rng(3)
    P = m.parameters([{"k": rng.uniform(2, 20), "w": rng.uniform(0.5, 6)} for _ in range(100)])
    window = np.tile([0.1, 0.4], (100, 1))
    monkeypatch.setattr(occupancy, "PAD", "always")
    padded = sim.run(P, np.arange(100) + 3, 0.5, window_s=window)
    monkeypatch.setattr(occupancy, "PAD", "never")
    narrow = sim.run(P, np.arange(100) + 3, 0.5, window_s=window)
    assert seen == [("_kernel", 100), ("_kernel", 64), ("_small", 36)]
    for f in dataclasses.fields(padded):
        assert np.array_equal(getattr(padded, f.name), getattr(narrow, f.name), equal_nan=True), f.name


def test_counting_leaves_the_results_bit_for_bit(toy):
    m, sim = toy
    from wcopt.kernel.nonlinear import BatchSimulator
    P = m.parameters([{"k": 3.0 + i, "w": 1.0 + 0.1 * i} for i in range(70)])
    a = sim.run(P, np.arange(70), 0.5)
    fresh = BatchSimulator(m, "lanes")       # a simulator that has counted nothing yet
    b = fresh.run(P, np.arange(70), 0.5)
    assert np.array_equal(a.sup, b.sup) and np.array_equal(a.window_min, b.window_min, equal_nan=True)
    from wcopt.kernel.nonlinear import _threads
    assert fresh.kernel_calls == lane_calls(70, 64, 8, _threads())


def test_the_numpy_engine_and_linear_models_count_calls_without_lanes(toy, paper_adapter):
    m, _ = toy
    from wcopt.kernel.nonlinear import BatchSimulator
    ref = BatchSimulator(m, "numpy")
    ref.run(m.parameters([{"k": 5.0}] * 3), np.arange(3), 0.2)
    assert ref.kernel_calls == KernelCalls(1, 3)
    lin = paper_adapter.simulator()
    P = paper_adapter.parameters([{}] * 5)
    lin.run(P, np.arange(5), 1.0)
    lin.run(P[:2], np.arange(2), 1.0)
    assert lin.kernel_calls == KernelCalls(2, 7)
    assert lin.kernel_calls.full_block_share == 0.0


# ------------------------------------------------------------------ a run reports them

def _cli_run(campaign: Path, out: Path, *extra) -> dict:
    import subprocess
    import sys
    res = subprocess.run([sys.executable, "-m", "wcopt.cli", "run", str(campaign), "--out", str(out), "--json",
                          "--no-report", *extra], capture_output=True, text=True, cwd=ROOT)
    assert res.returncode == 0, res.stderr[-2000:]
    return json.loads(res.stdout)


def _search_rows(out: Path, search_seeds) -> int:
    from wcopt.store import EvaluationStore
    with EvaluationStore.open(out / "store.sqlite", None, read_only=True) as st:
        return sum(1 for r in st.evaluations() if r.seed in set(search_seeds))


@pytest.fixture(scope="module")
def nl_run(tmp_path_factory):
    pytest.importorskip("numba")
    out = tmp_path_factory.mktemp("occ") / "nl"
    return out, _cli_run(DATA / "nl_tiny.yaml", out)


def test_run_json_gives_the_kernel_calls_per_phase_consistent_with_the_simulations(nl_run):
    out, summary = nl_run
    k = summary["kernel"]
    search = json.loads((out / "run.json").read_text())["provenance"]["search"]
    assert search["kernel"] == k                                   # run.json holds the same figures
    assert k["scenarios"] == summary["simulated_this_run"] == search["simulations"] > 0   # a fresh run
    phases = k["phases"]
    assert phases["search"]["scenarios"] + phases["confirmation"]["scenarios"] == k["scenarios"]
    assert phases["search"]["calls"] + phases["confirmation"]["calls"] == k["calls"]
    # independent tallies: the store's rows under the search seeds, and points x fresh realizations
    assert phases["search"]["scenarios"] == _search_rows(out, search["noise_seeds"])
    assert phases["confirmation"]["scenarios"] == search["confirmed_points"] * search["confirmation_realizations"]
    for p in (k, *phases.values()):
        assert p["per_call"] == pytest.approx(p["scenarios"] / p["calls"])
        assert p["full_block_share"] == pytest.approx(64 * p["full_blocks"] / p["scenarios"])
        assert 64 * p["full_blocks"] + p["small_scenarios"] == p["scenarios"]
        assert p["small_blocks"] * 8 - p["small_scenarios"] == p["padding_lanes"]
    # one point under 2 noise seeds per DIRECT-L call, the 21 searches of the 3 families in lock-step (one
    # group: 42 < 64 scenarios a round): more than 2 and at most 42 scenarios a call, none in a full block
    assert 2.0 < phases["search"]["per_call"] <= 42 and phases["search"]["full_blocks"] == 0
    # the confirmation's one batch of 10 x 14 = 140 draws: 2 full blocks, 12 on the 8-lane kernel
    assert (phases["confirmation"]["calls"], phases["confirmation"]["full_blocks"],
            phases["confirmation"]["small_scenarios"]) == (1, 2, 12)


def test_run_log_gives_the_kernel_line_per_phase_and_per_family(nl_run):
    out, summary = nl_run
    log = (out / "run.log").read_text()
    k = summary["kernel"]
    total = re.search(r"^\S+ \S+ kernel: (\d+) calls, (\d+) scenarios, ([0-9.]+) per call, ([0-9.]+) % in full 64-lane "
                      r"blocks", log, re.M)
    assert total, log[-2000:]
    assert (int(total[1]), int(total[2])) == (k["calls"], k["scenarios"])
    assert float(total[3]) == pytest.approx(k["per_call"], abs=0.05)
    assert float(total[4]) == pytest.approx(100 * k["full_block_share"], abs=0.05)
    assert "kernel (search): " in log and "kernel (confirmation): " in log
    families = re.findall(r"famil(?:y|ies) (.+?): kernel: (\d+) calls?, (\d+) scenarios?", log)
    assert len(families) == 1                 # one line per group of families searched side by side
    assert families[0][0].endswith("(3, side by side)")
    assert sum(int(n) for _, _, n in families) == k["phases"]["search"]["scenarios"]


def test_a_finished_run_run_again_counts_nothing_and_keeps_the_figures_in_run_json(nl_run, tmp_path):
    out, first = nl_run
    again_out = tmp_path / "again"
    shutil.copytree(out, again_out)
    again = _cli_run(DATA / "nl_tiny.yaml", again_out)
    assert again["simulated_this_run"] == 0
    assert again["kernel"]["calls"] == 0 and again["kernel"]["scenarios"] == 0
    assert again["kernel"]["per_call"] == 0.0 and not any(isinstance(v, float) and math.isnan(v)
                                                           for v in again["kernel"].values())
    kept = json.loads((again_out / "run.json").read_text())["provenance"]["search"]["kernel"]
    assert kept == first["kernel"]                  # the run that simulated keeps its figures


@pytest.fixture(scope="module")
def linear_run(tmp_path_factory):
    """The tiny linear campaign, run serially: (ThresholdSet, output folder)."""
    from wcopt.spec import load_campaign
    from wcopt.worstcase import run_worstcase
    out = tmp_path_factory.mktemp("occ") / "linear"
    return run_worstcase(load_campaign(DATA / "tiny.yaml"), DATA / "tiny.yaml", out), out


def test_a_resumed_run_counts_what_it_simulated_this_time(linear_run, tmp_path):
    """Half the store of a linear campaign kept: the resumed run counts only its own simulations."""
    from wcopt.spec import load_campaign
    from wcopt.worstcase import run_worstcase
    camp_path = DATA / "tiny.yaml"
    camp = load_campaign(camp_path)
    full, out = linear_run
    n_full = full.provenance["search"]["simulations"]
    assert full.provenance["search"]["kernel"]["scenarios"] == n_full
    part = tmp_path / "part"
    shutil.copytree(out, part)
    import sqlite3
    with contextlib.closing(sqlite3.connect(part / "store.sqlite")) as db:
        db.execute("DELETE FROM done")                                   # every subproblem searched again,
        db.execute("DELETE FROM evaluations WHERE id > (SELECT MAX(id) / 2 FROM evaluations)")   # half kept
        db.commit()
    resumed = run_worstcase(camp, camp_path, part)
    s = resumed.provenance["search"]
    assert 0 < s["simulated_this_run"] < n_full
    assert s["kernel"]["scenarios"] == s["simulated_this_run"]
    assert s["kernel"]["lanes"] == 0 and s["kernel"]["full_block_share"] == 0.0     # linear: no lane kernel


def test_joblib_workers_send_their_counts_back_with_each_family(linear_run, tmp_path):
    from wcopt.spec import load_campaign
    from wcopt.worstcase import run_worstcase
    camp_path = DATA / "tiny.yaml"
    camp = load_campaign(camp_path)
    serial = linear_run[0]
    workers = run_worstcase(camp, camp_path, tmp_path / "joblib", workers=2, backend="joblib")
    a, b = serial.provenance["search"]["kernel"], workers.provenance["search"]["kernel"]
    # the same scenarios, counted in the workers and summed here; more calls: a worker runs one family at a
    # time, the serial run groups families side by side
    assert b["scenarios"] == a["scenarios"] and b["calls"] >= a["calls"] > 0
