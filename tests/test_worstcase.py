"""Worst-case campaigns through the one engine: decomposition, witnesses, kill and resume, backends.

The nonlinear tiny campaign (tests/data/nl_tiny.yaml) and the paper's linear campaign
(campaigns/paper_linear.yaml, with a small budget) run through the same run_worstcase: same store,
same resume, same joblib and dask backends.
"""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import yaml

from wcopt.cli import main
from wcopt.errors import SpecError
from wcopt.export import read_thresholds, write_thresholds
from wcopt.model import load_model
from wcopt.scenarios import expand
from wcopt.spec import load_campaign
from wcopt.store import EvaluationStore
from wcopt.worstcase import run_worstcase
from wcopt.runrecord import read_subproblems

from tests.conftest import DATA, ROOT

CAMPAIGN = DATA / "nl_tiny.yaml"
PAPER_LINEAR = ROOT / "campaigns" / "paper_linear.yaml"
#: Budget of the linear campaign's copy: small enough for the default test run.
LINEAR_BUDGET = 8


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    out = tmp_path_factory.mktemp("nl_full")
    ts = run_worstcase(load_campaign(CAMPAIGN), CAMPAIGN, out)
    write_thresholds(ts, out / "thresholds.yaml")
    return ts, out


def _same_thresholds(ts, ref, witnesses: bool = False) -> None:
    """Bit-identical bounds and thresholds (and witness scenarios) per residual."""
    assert [r.residual for r in ts.residuals] == [r.residual for r in ref.residuals]
    for a, b in zip(ts.residuals, ref.residuals):
        assert (a.j_false, a.j_detect, a.threshold) == (b.j_false, b.j_detect, b.threshold), a.residual
        if witnesses:
            assert repr(a.witness_false) == repr(b.witness_false), a.residual     # repr: nan == nan
            assert repr(a.witness_detect) == repr(b.witness_detect), a.residual


def _kill_when(cmd, store_path, n_rows: int, timeout_s: float = 600) -> int:
    """Start ``cmd``, SIGKILL it once the store holds ``n_rows`` evaluations; return how many it held."""
    proc = subprocess.Popen(cmd, env=dict(os.environ), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + timeout_s
    n_before = 0
    try:
        while time.time() < deadline and proc.poll() is None:
            if store_path.exists():
                try:
                    with EvaluationStore.open(store_path, None, read_only=True) as st:
                        n_before = st.count()
                except SpecError:
                    n_before = 0
                if n_before >= n_rows:
                    break
            time.sleep(0.02)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    return n_before


def test_decomposition_follows_s_bar():
    c = load_campaign(CAMPAIGN)
    model = load_model(str(ROOT / "models" / "elevator_nonlinear.py"))
    fams, subs, S = expand(c, model)
    assert [f.id for f in fams] == ["approach/m0:doublet/fault-free", "approach/m0:doublet/f0:fs2:bias:+",
                                    "approach/m0:doublet/f1:fa:runaway:+"]
    assert [f.column for f in fams] == [-1, model.faults.index("fs2"), model.faults.index("fa")]
    sides = {(s.family, model.residuals[s.residual]): s.side for s in subs}
    # fault-free: J^f for all 7; fs2 (column 1): S-bar rows with 1 -> detect, 0 -> false; fa: r7 detect
    assert all(sides[(0, r)] == "false" for r in model.residuals)
    assert [sides.get((1, f"r{j}")) for j in range(1, 8)] == ["detect", "false", "detect", "false", "detect",
                                                             "detect", "false"]
    assert sides[(2, "r7")] == "detect" and sides[(2, "r3")] == "false"
    # continuous variables: ka scale, then the doublet amplitude (onset, width fixed); the bias and the
    # runaway (current at its nominal) have none of their own
    for fam in fams:
        assert [v[0] for v in fam.variables] == ["ka_scale", "mv_amplitude_rad_s"], fam.id
        assert [v[1:3] for v in fam.variables] == [(0.75, 1.25), (0.01, 0.03)], fam.id
    # the detection window runs from the fault onset (4 s) + delay 0.5 s for 3 s; none when fault-free
    assert fams[0].onset == "" and np.isnan(fams[0].window(fams[0].parameters([1.0, 0.02]))).all()
    for fam in fams[1:]:
        params = fam.parameters([1.0, 0.02])
        assert fam.onset == "fault_onset_s" and params["fault_onset_s"] == 4.0
        assert fam.window(params) == (4.5, 7.5)
    assert dict(fams[1].fixed)["fault_amplitude"] == 2.85


def test_linear_campaign_decomposes_the_same_way():
    """paper_linear.yaml: the model's declared names, ka then the manoeuvre fields, one family per sign."""
    c = load_campaign(PAPER_LINEAR)
    model = load_model(str(ROOT / "models" / "paper_linear.py"))
    fams, subs, S = expand(c, model)
    assert S.tolist() == [list(row) for row in c.designed_matrix]
    faults = [f"f{i}:{name}:{kind}:{sign}" for i, (name, kind) in
              enumerate((("fs1", "bias"), ("fs2", "bias"), ("fs3", "bias"), ("fa", "ramp"))) for sign in "+-"]
    assert [f.id for f in fams] == [f"m{k}:{kind}/{f}" for k, kind in enumerate(("step", "doublet"))
                                    for f in ["fault-free"] + faults]
    for fam in fams:
        names = [v[0] for v in fam.variables]
        want = ["ka", "command_amplitude"] + (["command_width_s"] if ":doublet/" in fam.id else [])
        assert names == want, fam.id
        assert fam.variables[0][1:3] == (5.625, 9.375)
    # one subproblem per residual where S-bar is 0 or 1 (fault-free: every residual)
    n_expected = sum(len(model.residuals) if f.column < 0 else int((S[:, f.column] != -1).sum()) for f in fams)
    assert len(subs) == n_expected == 122
    # the fault's sign multiplies its amplitude
    minus = next(f for f in fams if f.id == "m0:step/f3:fa:ramp:-")
    assert dict(minus.fixed)["fault_amplitude"] == -31.0 and minus.window(minus.parameters([7.5, 1.0])) == (6.0, 16.0)


def test_thresholds_and_witnesses_replay_exactly(uninterrupted, capsys):
    ts, out = uninterrupted
    assert all(r.j_false < r.threshold <= r.j_detect for r in ts.residuals)
    for name, side in (("r7", "false"), ("r1", "detect"), ("r7", "detect")):
        code = main(["simulate", str(ROOT / "models" / "elevator_nonlinear.py"), "--witness",
                     f"{out / 'thresholds.yaml'}:{name}:{side}", "--json"])
        cap = capsys.readouterr()
        assert code == 0, cap.err
        d = json.loads(cap.out)
        got = d["theta_max"][name] if side == "false" else d["theta_window_min"][name]
        assert got == d["witness"]["value"]


def test_provenance_and_subproblems_json(uninterrupted):
    """Provenance names the model's class; every subproblems.json entry has its witness and window."""
    ts, out = uninterrupted
    assert ts.provenance["model_kind"] == "NonlinearModel"
    subs = read_subproblems(out / "subproblems.json").entries
    assert len(subs) == ts.provenance["search"]["subproblems"]
    for s in subs:
        assert s.witness is not None and len(s.window_s) == 2, s.id
        if s.family.endswith("/fault-free"):
            assert all(np.isnan(s.window_s)), s.id
        else:
            assert list(s.window_s) == [s.witness["fault_onset_s"] + 0.5, s.witness["fault_onset_s"] + 3.5]


def test_global_search_beats_its_own_first_point(uninterrupted):
    """The sup found is at least the theta of the centre of the box (a sanity bound that can fail)."""
    ts, out = uninterrupted
    with EvaluationStore.open(out / "store.sqlite", None, read_only=True) as st:
        recs = st.evaluations("approach/m0:doublet/fault-free")
    sups = np.array([r.values["sup"][6] for r in recs])
    assert ts.residual("r7").j_false == sups.max() and sups.max() > np.median(sups)


def test_kill_and_resume_gives_the_same_thresholds(uninterrupted, tmp_path):
    ts_ref, out_ref = uninterrupted
    out = tmp_path / "run"
    store_path = out / "store.sqlite"
    n_before = _kill_when([sys.executable, "-m", "wcopt.cli", "run", str(CAMPAIGN), "--out", str(out), "--quiet"],
                          store_path, 40)
    assert 0 < n_before
    with EvaluationStore.open(store_path, None, read_only=True) as st:
        committed = st.count()
        keys_before = {(r.family_id, r.x, r.seed) for r in st.evaluations()}
        assert len(st.done()) < ts_ref.provenance["search"]["subproblems"], "the run finished before it was killed"
    ts = run_worstcase(load_campaign(CAMPAIGN), CAMPAIGN, out)
    with EvaluationStore.open(store_path, None, read_only=True) as st:
        recs = st.evaluations()
    keys = [(r.family_id, r.x, r.seed) for r in recs]
    assert len(keys) == len(set(keys))                       # no evaluation repeated
    assert keys_before <= set(keys)                          # nothing committed was lost
    assert ts.provenance["search"]["simulated_this_run"] == len(keys) - committed
    assert len(keys) == ts_ref.provenance["search"]["simulations"]
    _same_thresholds(ts, ts_ref)


def test_store_of_another_campaign_is_refused(uninterrupted, tmp_path, capsys):
    _, out = uninterrupted
    other = tmp_path / "other.yaml"
    other.write_text(CAMPAIGN.read_text().replace("amplitude: 2.85", "amplitude: 3.0")
                     .replace("../../models/", str(ROOT / "models") + "/"))
    before = (out / "store.sqlite").read_bytes()
    code = main(["run", str(other), "--out", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2 and "campaign" in err and "Traceback" not in err
    assert (out / "store.sqlite").read_bytes() == before


@pytest.mark.parametrize("edit,needle", [
    (("noise:", "colour: red\nnoise:"), "colour: unknown field"),
    (("{min: 0.75, max: 1.25}", "{min: 1.25, max: 0.75}"), "empty range"),
    (("onset_s: 4.0}\n  - {fault: fa, kind: runaway", "onset_s: 7.9}\n  - {fault: fa, kind: runaway"),
     "faults.0.onset_s: onset 7.9 s plus detection delay 0.5 s is past the horizon 8.0 s (infeasible detection window)"),
    (("fault: fs2", "fault: fs9"), "faults.0.fault: the model has no fault 'fs9'"),
    (("ka_scale: {min: 0.75", "ka_scale: {min: 0.1"), "parameters.ka_scale: [0.1, 1.25]"),
    (("kind: doublet", "kind: loop"), "maneuvers.0.kind: the model has no manoeuvre 'loop'"),
    (("model: ../../models/elevator_nonlinear.py", "model: ../../models/nope.py"), "model file not found"),
])
def test_bad_nonlinear_campaigns(tmp_path, capsys, edit, needle):
    text = CAMPAIGN.read_text()
    assert edit[0] in text
    (tmp_path / "a" / "b").mkdir(parents=True)
    p = tmp_path / "a" / "b" / "c.yaml"
    p.write_text(text.replace(edit[0], edit[1]).replace("../../models/", str(ROOT / "models") + "/"))
    code = main(["run", str(p), "--out", str(tmp_path / "o"), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2 and needle in err and "Traceback" not in err


def test_corrupt_store_is_refused_and_left_intact(tmp_path, capsys):
    out = tmp_path / "o"
    out.mkdir()
    (out / "store.sqlite").write_bytes(b"this is not a database" * 10)
    before = (out / "store.sqlite").read_bytes()
    code = main(["run", str(CAMPAIGN), "--out", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2 and "store.sqlite" in err
    assert (out / "store.sqlite").read_bytes() == before


def test_two_workers_give_the_serial_thresholds(uninterrupted, tmp_path):
    ts_ref, _ = uninterrupted
    ts = run_worstcase(load_campaign(CAMPAIGN), CAMPAIGN, tmp_path / "w2", workers=2)
    assert ts.provenance["search"]["workers"] == 2 and ts.provenance["search"]["backend"] == "joblib"
    _same_thresholds(ts, ts_ref, witnesses=True)


def test_dask_local_cluster_gives_the_serial_thresholds(uninterrupted, tmp_path):
    pytest.importorskip("distributed")
    ts_ref, _ = uninterrupted
    ts = run_worstcase(load_campaign(CAMPAIGN), CAMPAIGN, tmp_path / "d2", workers=2, backend="dask")
    assert ts.provenance["search"]["backend"] == "dask"
    _same_thresholds(ts, ts_ref, witnesses=True)


@pytest.mark.parametrize("victims", ["one busy worker", "every worker"])
def test_dask_worker_killed_mid_run_loses_and_repeats_nothing(uninterrupted, tmp_path, victims):
    """A killed worker's families run again elsewhere; with every worker killed at once, what
    the tasks need (the search job) is recomputed, not lost with the workers that held it."""
    distributed = pytest.importorskip("distributed")
    ts_ref, _ = uninterrupted
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None)
    client = distributed.Client(cluster)
    killed = []

    def kill_a_busy_worker(msg):
        if killed:                          # once, as soon as a worker is busy with a family
            return
        busy = [w for w, tasks in client.processing().items() if tasks]
        if busy:
            chosen = busy[:1] if victims == "one busy worker" else list(client.processing())
            pids = client.run(os.getpid, workers=chosen)
            for pid in pids.values():
                os.kill(pid, signal.SIGKILL)
            killed.extend(pids.values())

    try:
        # kill as soon as the first family has come back and another is still running
        ts = run_worstcase(load_campaign(CAMPAIGN), CAMPAIGN, tmp_path / "dk", workers=2, backend="dask",
                           scheduler=cluster.scheduler_address, progress=kill_a_busy_worker)
    finally:
        client.close()
        cluster.close()
    assert killed, "no worker was busy when a progress message came"
    with EvaluationStore.open(tmp_path / "dk" / "store.sqlite", None, read_only=True) as st:
        keys = [(r.family_id, r.x, r.seed) for r in st.evaluations()]
        n_done = len(st.done())
    assert len(keys) == len(set(keys)) == ts_ref.provenance["search"]["simulations"]
    assert ts.provenance["search"]["simulated_this_run"] == len(keys)   # every row reached the store once
    assert n_done == ts.provenance["search"]["subproblems"]             # the killed family was run again
    for a, b in zip(ts.residuals, ts_ref.residuals):
        assert (a.j_false, a.j_detect, a.threshold) == (b.j_false, b.j_detect, b.threshold)


def test_workers_do_not_need_the_drivers_files(uninterrupted, tmp_path):
    """Tasks carry the campaign and the model's source: workers never read the driver's paths
    (a cluster without a shared disk). The files are deleted once the driver has read them."""
    import shutil
    pytest.importorskip("distributed")
    ts_ref, _ = uninterrupted
    work = tmp_path / "copy"
    shutil.copytree(ROOT / "models", work / "models")
    (work / "campaigns").mkdir()
    camp = work / "campaigns" / "nl_tiny.yaml"
    camp.write_text(CAMPAIGN.read_text().replace("../../models/", "../models/"))

    def delete_files(msg):
        if "families to run" in msg and (work / "models").exists():
            shutil.rmtree(work / "models")

    ts = run_worstcase(load_campaign(camp), camp, tmp_path / "out", workers=2, backend="dask",
                       progress=delete_files)
    assert not (work / "models").exists()
    for a, b in zip(ts.residuals, ts_ref.residuals):
        assert (a.j_false, a.j_detect, a.threshold) == (b.j_false, b.j_detect, b.threshold)


@pytest.mark.slow     # CI runs it in its second, bounded step (.ci/run)
def test_unreachable_scheduler_is_one_line_and_writes_nothing(tmp_path, capsys):
    pytest.importorskip("distributed")
    out = tmp_path / "o"
    for address in ("tcp://127.0.0.1:1", "not-an-address"):
        t0 = time.time()
        code = main(["run", str(CAMPAIGN), "--out", str(out), "--quiet", "--backend", "dask",
                     "--scheduler", address])
        err = capsys.readouterr().err.strip().splitlines()
        assert code == 2 and len(err) == 1 and address in err[0], err
        assert ("cannot connect" in err[0]) if address.startswith("tcp://") else \
            ("expected tcp://HOST:PORT" in err[0]), err
        assert time.time() - t0 < 300     # refused, not waiting on the address forever
        assert not out.exists()


def test_dask_missing_says_how_to_install(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "dask.distributed", None)   # import dask.distributed -> ImportError
    code = main(["run", str(CAMPAIGN), "--out", str(tmp_path / "o"), "--quiet", "--backend", "dask"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "pip install 'wcopt[dask]'" in err[0]


@pytest.mark.parametrize("argv, message", [
    (["--scheduler", "tcp://h:1", "--backend", "joblib"], "--scheduler needs --backend dask"),
    (["--workers", "0"], "need at least 1"),
])
def test_bad_execution_options_fail_before_anything_is_written(tmp_path, capsys, argv, message):
    out = tmp_path / "o"
    code = main(["run", str(CAMPAIGN), "--out", str(out), "--quiet", *argv])
    err = capsys.readouterr().err
    assert code == 2 and message in err and not out.exists()


def test_report_rebuilds_thresholds_from_the_store_alone(uninterrupted, tmp_path, capsys):
    import shutil
    import sqlite3
    from wcopt.export import read_thresholds
    ts_ref, out_ref = uninterrupted
    out = tmp_path / "copy"
    shutil.copytree(out_ref, out)
    ref_subs = read_subproblems(out / "subproblems.json").entries
    for name in ("thresholds.yaml", "subproblems.json"):
        (out / name).unlink()
    assert main(["report", str(out)]) == 0
    assert "rebuilt" in capsys.readouterr().out
    ts = read_thresholds(out / "thresholds.yaml")
    for a, b in zip(ts.residuals, ts_ref.residuals):
        assert (a.j_false, a.j_detect, a.threshold) == (b.j_false, b.j_detect, b.threshold)
        assert repr(a.witness_false.scenario) == repr(b.witness_false.scenario)   # repr: nan == nan
        assert repr(a.witness_detect) == repr(b.witness_detect)
    assert "rebuilt_from_store" in ts.provenance                      # marked, and the search figures are
    assert ts.provenance["search"] == ts_ref.provenance["search"]     # those of the run that made the store
    new_subs = read_subproblems(out / "subproblems.json").entries
    assert [(s.id, s.value) for s in new_subs] == [(s.id, s.value) for s in ref_subs]
    assert (out / "report.html").is_file()
    n_rows = EvaluationStore.open(out / "store.sqlite", None, read_only=True).count()
    assert n_rows == ts_ref.provenance["search"]["simulations"]     # nothing was simulated

    # a run that has not finished is refused, and nothing is simulated
    con = sqlite3.connect(out / "store.sqlite")
    con.execute("DELETE FROM done WHERE subproblem_id = (SELECT subproblem_id FROM done LIMIT 1)")
    con.commit()
    con.close()
    (out / "thresholds.yaml").unlink()
    n_before = EvaluationStore.open(out / "store.sqlite", None, read_only=True).count()
    assert main(["report", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "has not finished" in err[0] and "resumes it" in err[0]
    with EvaluationStore.open(out / "store.sqlite", None, read_only=True) as st:
        assert st.count() == n_before


def test_model_bundle_holds_the_siblings_the_model_uses(tmp_path):
    from wcopt.model import model_bundle
    (tmp_path / "model.py").write_text('helper = _load("helper")\n')
    (tmp_path / "helper.py").write_text("import deep\n")
    (tmp_path / "deep.py").write_text("X = 1\n")
    (tmp_path / "other.py").write_text("unrelated = True\n")
    (tmp_path / "helpers_old.py").write_text("")            # 'helper' is not the word 'helpers_old'
    bundle = model_bundle(tmp_path / "model.py")
    assert [n for n, _ in bundle] == ["deep.py", "helper.py", "model.py"]
    assert dict(bundle)["helper.py"] == "import deep\n"


# ------------------------------------------------------------------ the linear paper campaign, same engine
def _linear_campaign(folder):
    """campaigns/paper_linear.yaml with a small budget, the model named by absolute path."""
    c = yaml.safe_load(PAPER_LINEAR.read_text())
    assert c["optimizer"]["budget"] > LINEAR_BUDGET
    c["optimizer"] = {**c["optimizer"], "budget": LINEAR_BUDGET}
    c["noise"] = {**c["noise"], "coverage": {"p": 0.2, "beta": 0.05, "candidates": 1}}   # 14 fresh realizations
    c["model"] = str(ROOT / "models" / "paper_linear.py")
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "paper_linear.yaml"
    path.write_text(yaml.safe_dump(c, sort_keys=False))
    return path


@pytest.fixture(scope="module")
def linear_run(tmp_path_factory):
    """The linear campaign run by `wcopt run`, uninterrupted and serial: (campaign file, thresholds, out)."""
    root = tmp_path_factory.mktemp("paper_linear")
    camp = _linear_campaign(root / "campaign")
    out = root / "out"
    assert main(["run", str(camp), "--out", str(out), "--quiet"]) == 0
    return camp, read_thresholds(out / "thresholds.yaml"), out


def test_linear_campaign_runs_through_the_engine(linear_run):
    """Store, subproblems.json and report.html as for any campaign; every witness replays identically."""
    camp, ts, out = linear_run
    assert ts.provenance["model_kind"] == "LinearAdapter"
    search = ts.provenance["search"]
    assert search["subproblems"] == 122 and search["families"] == 18 and search["budget_per_subproblem"] == 8
    with EvaluationStore.open(out / "store.sqlite", None, read_only=True) as st:
        assert len(st.done()) == 122 and st.count() == search["simulations"] > 0
    subs = read_subproblems(out / "subproblems.json").entries
    assert len(subs) == 122 and all(s.witness is not None for s in subs)
    assert all(r.j_false < r.threshold <= r.j_detect for r in ts.residuals)
    html = (out / "report.html").read_text(encoding="utf-8")
    assert "identical" in html and "DIFFERENT" not in html and "isolation wrong" not in html
    assert 'id="family-isolation"' in html and all(f">{r.residual}<" in html for r in ts.residuals)
    for name in ("margins.png", "witness_theta.png", "convergence.png"):
        assert (out / name).read_bytes().startswith(b"\x89PNG"), name


def test_linear_kill_and_resume_gives_the_same_thresholds(linear_run, tmp_path):
    camp, ts_ref, _ = linear_run
    out = tmp_path / "run"
    store_path = out / "store.sqlite"
    n_before = _kill_when([sys.executable, "-m", "wcopt.cli", "run", str(camp), "--out", str(out), "--quiet",
                           "--no-report"], store_path, 40)
    assert 0 < n_before
    with EvaluationStore.open(store_path, None, read_only=True) as st:
        committed = st.count()
        keys_before = {(r.family_id, r.x, r.seed) for r in st.evaluations()}
        assert len(st.done()) < 122, "the run finished before it was killed"
    ts = run_worstcase(load_campaign(camp), camp, out)
    with EvaluationStore.open(store_path, None, read_only=True) as st:
        keys = [(r.family_id, r.x, r.seed) for r in st.evaluations()]
    assert len(keys) == len(set(keys)) == ts_ref.provenance["search"]["simulations"]
    assert keys_before <= set(keys)
    assert ts.provenance["search"]["simulated_this_run"] == len(keys) - committed
    _same_thresholds(ts, ts_ref, witnesses=True)


def test_linear_campaign_on_two_workers_gives_the_serial_thresholds(linear_run, tmp_path, capsys):
    """`wcopt run --workers 2` (joblib) on a linear campaign: accepted, and the serial result."""
    camp, ts_ref, _ = linear_run
    out = tmp_path / "w2"
    assert main(["run", str(camp), "--out", str(out), "--quiet", "--no-report", "--workers", "2"]) == 0, \
        capsys.readouterr().err
    ts = read_thresholds(out / "thresholds.yaml")
    assert ts.provenance["search"]["backend"] == "joblib" and ts.provenance["search"]["workers"] == 2
    _same_thresholds(ts, ts_ref, witnesses=True)


def test_linear_campaign_on_a_dask_local_cluster_gives_the_serial_thresholds(linear_run, tmp_path):
    pytest.importorskip("distributed")
    camp, ts_ref, _ = linear_run
    ts = run_worstcase(load_campaign(camp), camp, tmp_path / "d2", workers=2, backend="dask")
    assert ts.provenance["search"]["backend"] == "dask"
    _same_thresholds(ts, ts_ref, witnesses=True)


def test_linear_report_rebuilds_thresholds_from_the_store_alone(linear_run, tmp_path, capsys):
    import shutil
    _, ts_ref, out_ref = linear_run
    out = tmp_path / "copy"
    shutil.copytree(out_ref, out)
    for name in ("thresholds.yaml", "subproblems.json", "report.html"):
        (out / name).unlink()
    n_rows = ts_ref.provenance["search"]["simulations"]
    assert main(["report", str(out)]) == 0
    assert "rebuilt" in capsys.readouterr().out and (out / "report.html").is_file()
    ts = read_thresholds(out / "thresholds.yaml")
    _same_thresholds(ts, ts_ref, witnesses=True)
    with EvaluationStore.open(out / "store.sqlite", None, read_only=True) as st:
        assert st.count() == n_rows                                  # nothing was simulated


@pytest.mark.parametrize("kind", ["fifo", "deep", "not-a-bound", "folder"])
def test_a_proof_cache_file_that_is_not_a_proof_is_proved_again_not_waited_on(tmp_path, monkeypatch, kind):
    """cache_root()/proofs/KEY.json: a FIFO there never blocks, JSON nested too deep or of another shape is redone."""
    import types
    from wcopt import l1bound, worstcase
    monkeypatch.setenv("WCOPT_CACHE", str(tmp_path / "cache"))
    campaign = load_campaign(DATA / "tiny.yaml")
    model = types.SimpleNamespace(prove=lambda *a, **k: l1bound.prove_bracket(*a, **k))     # the model's proof method
    setup = types.SimpleNamespace(model_sha="m" * 64, model=model, families=None, S=None)
    proved = []
    monkeypatch.setattr(l1bound, "prove_bracket", lambda *a, **k: proved.append(1) or ())
    assert worstcase._proven(setup, campaign) == ()
    path, = (tmp_path / "cache" / "proofs").glob("*.json")
    path.unlink()
    if kind == "fifo":
        os.mkfifo(path)
    elif kind == "deep":
        path.write_text("[" * 100_000 + "]" * 100_000)
    elif kind == "folder":
        path.mkdir()
    else:
        path.write_text('["x", 1]')
    assert worstcase._proven(setup, campaign) == ()
    assert len(proved) == 2


# ------------------------------------------------------------------ the job a runner sends to its workers

def test_a_pickled_job_loads_its_model_once_and_solves_a_family_to_the_same_bits(monkeypatch):
    """A worker's copy of the job leaves the driver's live model behind, loads it from the files it
    carries (never expanding the campaign again), and gives the in-process result; given the rows the
    first solve made, it simulates nothing and still gives the same result."""
    import pickle

    from wcopt import scenarios, search
    from wcopt.search import FamilyTask, SearchJob
    from wcopt.store import EvaluationRecord
    from wcopt.worstcase import plan_campaign
    tiny = DATA / "tiny.yaml"
    campaign = load_campaign(tiny)
    job = SearchJob.of(plan_campaign(campaign, tiny, True), campaign, True)
    task = FamilyTask(1, tuple(s.id for s in job.subproblems if s.family == 1))
    here = job.solve(task)
    assert here.simulated == len(here.rows) > 0

    monkeypatch.setattr(scenarios, "expand", lambda *a: pytest.fail("a worker expanded the campaign"))
    monkeypatch.setattr(search, "_STATES", {})
    worker = pickle.loads(pickle.dumps(job))
    assert worker.live is None and worker == job
    there = worker.solve(task)
    strip = lambda rows: [(r.family_id, r.x, r.values, r.seed) for r in rows]     # all but the wall time
    assert there.results == here.results and strip(there.rows) == strip(here.rows)
    assert list(search._STATES) == [job.store_hash]     # built once, kept for the next task
    known = tuple(EvaluationRecord(r.family_id, r.x, r.values, r.seed, r.wall_time_s) for r in here.rows)
    again = worker.solve(FamilyTask(1, task.subproblem_ids, known))
    assert again.results == here.results and again.rows == () and again.simulated == 0 and again.reused > 0
