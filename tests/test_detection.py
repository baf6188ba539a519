"""Worst-case detection and isolation times (wcopt.tuning.detection), against brute-force scans of theta traces."""

import itertools
import math

import numpy as np
import pytest

from tests.conftest import DATA
from wcopt.model.contract import Scenario
from wcopt.model.evaluate import isolate
from wcopt.thresholds import ISOLATION, DetectionTime, ThresholdSet
from wcopt.tuning.detection import isolation_time, scenario_times

S = np.array([[1, 1, 0], [1, 0, 1], [0, 1, -1]])
FAULTS = ("a", "b", "c")


def _isolation_by_frames(ff, column, dt=0.01, n=2000):
    """Brute force: eq. (19) at every frame on the latched fired set; the first frame naming the fault."""
    ff = np.asarray(ff, dtype=float)
    for k in range(n):
        if isolate(ff <= k * dt + 1e-12, S, FAULTS) == FAULTS[column]:
            return k * dt
    return math.inf


@pytest.mark.parametrize("ff", [(0.5, 0.7, np.nan), (0.5, 0.9, 0.7), (np.nan, 0.3, 0.2), (0.2, 0.2, 0.2),
                                (1.0, np.nan, np.nan), (0.1, 0.4, 5.0)])
@pytest.mark.parametrize("column", [0, 1, 2])
def test_isolation_time_equals_a_frame_by_frame_replay_of_eq_19(ff, column):
    want = _isolation_by_frames(ff, column)
    got = isolation_time(ff, column, S, FAULTS)
    assert (math.isinf(want) and math.isinf(got)) or abs(got - want) < 1e-9, (ff, column, got, want)


def test_scenario_times_from_the_onset_never_negative_and_inf_when_silent():
    t, early = scenario_times([4.0, 6.5, np.nan], 5.0, [0, 1], 0, S, FAULTS)
    assert t[0] == 0.0 and early == 1           # fired before the onset: detected at the onset, counted
    assert t[1] == pytest.approx(1.5)
    assert np.isnan(t[2])                        # r3 need not detect fault a
    assert t[3] == pytest.approx(1.5)            # isolated when r2 fires (r1 already had)
    t, _ = scenario_times([np.nan, 6.0, np.nan], 5.0, [0, 1], 0, S, FAULTS)
    assert math.isinf(t[0]) and math.isinf(t[3])


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    from wcopt.spec import load_campaign
    from wcopt.worstcase import plan_campaign, run_worstcase
    path = DATA / "tune_tiny.yaml"
    campaign = load_campaign(path)
    out = tmp_path_factory.mktemp("det")
    ts = run_worstcase(campaign, path, out)
    return campaign, plan_campaign(campaign, path, False), ts


def _scan_times(campaign, plan, fam_index, thr, n=6):
    """Brute force over a grid of one family: theta traces from the model, the crossings found by numpy."""
    fam = plan.families[fam_index]
    grids = [np.linspace(lo, hi, n) for _, lo, hi, _ in fam.variables]
    scen = []
    for x in itertools.product(*grids):
        p = fam.parameters(np.array(x))
        scen.append(Scenario(tuple(sorted(p.items())), 1, campaign.duration_s, tuple(fam.window(p))))
    out = plan.model.evaluate(scen, traces=True)
    onset = dict(scen[0].parameters)[fam.onset]
    t = out.t
    times = {}
    fired_at = np.where((out.theta >= np.asarray(thr)[None, :, None]), t[None, None, :], np.inf)
    first = np.min(fired_at, axis=2)                                   # (n, nr): first crossing in the run
    after = np.min(np.where(t[None, None, :] >= onset - 1e-9, fired_at, np.inf), axis=2)
    for j in range(len(thr)):
        if plan.S[j][fam.column] == 1:
            times[j] = float(np.max(after[:, j] - onset))
    iso = [_iso(first[k], fam.column, plan) - onset for k in range(len(scen))]
    return times, max(iso)


def _iso(first, column, plan):
    for tk in sorted(set(first[np.isfinite(first)])):
        if isolate(first <= tk, np.asarray(plan.S), plan.model.faults) == plan.model.faults[column]:
            return tk
    return math.inf


@pytest.mark.slow
def test_worst_case_times_are_at_least_a_dense_scan_of_each_family(tiny_run):
    campaign, plan, ts = tiny_run
    thr = ts.thresholds
    got = {(d.fault, d.residual): d for d in ts.detection}
    assert got, "no detection times"
    for f, fam in enumerate(plan.families):
        if fam.column < 0:
            continue
        fault = plan.model.faults[fam.column]
        times, iso = _scan_times(campaign, plan, f, thr)
        for j, t in times.items():
            d = got[(fault, plan.model.residuals[j])]
            assert d.detected and d.time_s >= t - 1e-9, (fam.id, j, d.time_s, t)
        assert got[(fault, ISOLATION)].time_s >= iso - 1e-9


@pytest.mark.slow
def test_a_detection_time_witness_replays_to_its_time(tiny_run):
    campaign, plan, ts = tiny_run
    for d in ts.detection:
        if d.residual == ISOLATION:
            continue
        j = plan.model.residuals.index(d.residual)
        out = plan.model.evaluate([d.witness.scenario], thresholds=ts.thresholds, traces=True)
        onset = d.witness.time_s - d.time_s
        k = np.flatnonzero((out.theta[0, j] >= ts.thresholds[j]) & (out.t >= onset - 1e-9))
        assert k.size and out.t[k[0]] - onset == pytest.approx(d.time_s, abs=1e-9)


@pytest.mark.slow
def test_detection_times_round_trip_through_thresholds_yaml(tiny_run, tmp_path):
    from wcopt.files.export import read_thresholds, write_thresholds
    _, _, ts = tiny_run
    path = write_thresholds(ts, tmp_path / "thresholds.yaml")
    back = read_thresholds(path)
    assert repr(back.detection) == repr(ts.detection)     # nan thresholds of the isolation entries compare unequal
    assert all(isinstance(d, DetectionTime) for d in back.detection)


def test_an_undetected_fault_is_inf_and_said_so():
    from wcopt.thresholds import Witness
    w = Witness("f", Scenario((), 1, 10.0, (6.0, 10.0)), math.inf, math.nan, "a scenario")
    d = DetectionTime("fs1", "r1", math.inf, 0.3, w, 1, 10, True, 0.0, 0, "direct-l")
    assert not d.detected and "NOT within the horizon" in d.words()
    tree = ThresholdSet((), ("fs1",), ((1,),), detection=(d,)).to_dict()
    assert tree["detection_time"][0]["detected"] is False and math.isinf(tree["detection_time"][0]["time_s"])
    assert DetectionTime.from_dict(tree["detection_time"][0]) == d


def test_detection_time_and_tuning_sections_leave_the_store_identity_unchanged():
    from wcopt.spec import campaign_hash, load_campaign
    c = load_campaign(DATA / "tune_tiny.yaml")
    bare = c.model_copy(update={"detection_time": None, "tuning": None})
    assert c.tuning is not None and campaign_hash(c) == campaign_hash(bare)
    assert campaign_hash(c) != campaign_hash(c.model_copy(update={"duration_s": 11.0}))


@pytest.mark.slow
def test_a_rerun_reads_the_times_back_and_a_damaged_file_is_searched_again(tmp_path, capsys):
    from wcopt.cli import main
    out = tmp_path / "o"
    argv = ["run", str(DATA / "tune_tiny.yaml"), "--out", str(out), "--no-report", "--json"]
    assert main(argv) == 0
    first = capsys.readouterr()
    assert main(argv) == 0
    second = capsys.readouterr()
    assert "read back from detection_time.yaml" in (out / "run.log").read_text()
    assert json_times(first.out) == json_times(second.out)
    kept = (out / "detection_time.yaml").read_text()
    key = next(line for line in kept.splitlines() if line.startswith("key:"))
    (out / "detection_time.yaml").write_text(f"kind: wcopt-detection-times\n{key}\ntimes: [1, {{time_s: x}}]\n")
    assert main(argv) == 0
    third = capsys.readouterr()
    assert (out / "run.log").read_text().count("read back") == 1          # searched again this time
    assert json_times(third.out) == json_times(first.out)


def json_times(text):
    import json
    return json.loads(text)["detection_time"]


def test_isolation_note_names_the_residuals_without_a_threshold():
    from types import SimpleNamespace
    from wcopt.tuning.detection import _isolation_note
    plan = SimpleNamespace(S=S, model=SimpleNamespace(residuals=("r1", "r2", "r3"), faults=FAULTS))
    assert _isolation_note(0, [0.1, math.nan, 0.3], plan) == "r2 has no threshold: eq. (19) cannot name a"
    assert _isolation_note(0, [0.1, 0.2, math.nan], plan) == ""          # r3 is not in a's signature
    assert "r1, r2 have" in _isolation_note(0, [math.nan, math.nan, 0.3], plan)


def _kept_times():
    from wcopt.thresholds import Witness
    sc = Scenario((("fault_amplitude", 3.0),), 1, 12.0, (6.0, 11.0))
    return (DetectionTime("fs2", "r1", 0.25, 0.5, Witness("f", sc, 0.25, 5.25, "a scenario"), 1, 10, True, 0.0, 0, "m"),
            DetectionTime("fs2", ISOLATION, math.inf, math.nan, Witness("f", sc, math.inf, math.nan, "a scenario"),
                          1, 10, True, 0.0, 0, "m"))


@pytest.mark.parametrize("tamper", [
    lambda d: d["times"].__setitem__(0, {**d["times"][0], "fault": "zz"}),                  # another fault
    lambda d: d["times"].__setitem__(0, {**d["times"][0], "residual": "../../etc/passwd"}),  # a path
    lambda d: d["times"].__setitem__(0, {**d["times"][0], "threshold": math.nan}),          # not this J_th
    lambda d: d["times"].__setitem__(0, {**d["times"][0], "time_s": 0.0}),                  # not its witness's
    lambda d: d.__setitem__("times", []),                                                   # none
    lambda d: d.__setitem__("times", d["times"] * 2),                                       # twice
    lambda d: d.__setitem__("times", d["times"][::-1]),                                     # out of order
])
def test_times_kept_under_the_right_key_but_not_those_expected_are_searched_again(tmp_path, tamper):
    import yaml
    from wcopt.tuning.detection import read_times, write_times
    path = tmp_path / "detection_time.yaml"
    times = _kept_times()
    expected = tuple((t.fault, t.residual, t.threshold) for t in times)
    write_times(path, "k", times)
    assert repr(read_times(path, "k", expected)) == repr(times)     # as written: read back
    doc = yaml.safe_load(path.read_text())
    tamper(doc)
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    assert read_times(path, "k", expected) is None


@pytest.mark.parametrize("value, diverged", [(math.inf, True), (-math.inf, True), (math.inf, False)])
def test_a_time_whose_every_searched_scenario_diverged_says_so(value, diverged):
    """Every row diverged: the search's best is |fun| = inf, and was said "NOT within the horizon" with a diverged
    witness and nothing more; a value outside [0, horizon] is never written (time_s >= 0 in the schema)."""
    from types import SimpleNamespace as NS
    from wcopt.files.schemas import DetectionTimeDoc
    from wcopt.scenarios import Side, Subproblem
    from wcopt.search import Evaluation
    from wcopt.tuning.detection import _gathered
    fam = NS(column=0, id="m0/f0", onset="fault_onset_s", parameters=lambda x: {"fault_onset_s": 1.0, "p": x[0]},
             window=lambda p: (1.1, 1.6), describe=lambda x: f"p {x[0]:g}")
    plan = NS(families=[fam], model=NS(residuals=("r1",), faults=("fy",)), S=[[1]])
    campaign = NS(duration_s=2.0, optimizer=NS(method="grid"))
    row = Evaluation((3.0, 3.0), (math.nan,) * 2, (math.nan,) * 2, (math.nan,) * 2, 0, diverged)
    ev = NS(memo={(0, (1.5,), 1): row}, early={(0, (1.5,), 1): 0})
    res = NS(value=value, x=(1.5,), evaluations=9, converged=True, spread=math.nan)
    subs = [Subproblem("m0/f0/r1:time", 0, 0, Side.FALSE), Subproblem("m0/f0/isolation:time", 0, 1, Side.FALSE)]
    for t in _gathered(subs, [res, res], ev, np.array([0.5]), campaign, plan, NS(seeds=(1,))):
        assert t.time_s == math.inf and not t.detected and "NOT within the horizon" in t.words()
        assert ("every scenario searched diverged" in t.words()) == diverged
        DetectionTimeDoc.model_validate(t.to_dict())              # reads back
