"""``wcopt tune`` (wcopt.tuning.tune): bad input in one line, and a front whose chosen point reruns exactly."""

import json
import math

import pytest
import yaml

from tests.conftest import DATA
from wcopt.cli import main


def _campaign(tmp_path, tuning: str, name="t.yaml"):
    text = (DATA / "tune_tiny.yaml").read_text().replace("../../models", str(DATA.parents[1] / "models"))
    text = text[:text.index("tuning:")] + tuning + "\n"
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.mark.parametrize("tuning, words", [
    ("tuning: {beta: {min: 1.0, max: 0.5}}", "tuning.beta: empty range: min 1.0 > max 0.5"),
    ("tuning: {gamma: {min: 0.0, max: 1.0}}", "gamma: min 0 must be > 0"),
    ("tuning: {gamma: {min: -1.0, max: 1.0}}", "gamma: min -1 must be > 0"),
    ("tuning: {beta: {min: 0.1, max: 1.0}, objectives: [normalized_margin, speed]}", "tuning.objectives.1"),
    ("tuning: {beta: {min: 0.1, max: 1.0}, objectives: [detection_time]}", "normalized_margin and one of"),
    ("tuning: {beta: 0.3}", "nothing to tune"),
    ("tuning: {beta: [0.1, 0.2]}", "a range {min, max} or a number, not a list"),
    ("tuning: {bogus: 1}", "tuning.bogus: unknown field"),
    ("tuning: {alpha: {min: 0.0, max: 1.0e+300}}", "alpha: max 1e+300 must be <= 1e+06 (as evaluation.alpha)"),
    ("tuning: {gamma: {min: 1.0e-9, max: .inf}}", "tuning.gamma: values must be finite"),
    ("tuning: {beta: {min: .nan, max: 1.0}}", "tuning.beta: values must be finite"),
    ("tuning: {delay_s: {min: 0.3, max: 4000.0}}", "delay_s: max 4000 must be <= 3600"),
    ("tuning: {beta: {min: 0.1, max: 1.0}, points: 100000}", "tuning.points: Input should be less than or equal"),
    ("tuning: {beta: {min: 0.1, max: 1.0}, population: 1000000000}", "tuning.population: Input should be less"),
])
def test_bad_tuning_input_is_one_line_exit_2(tmp_path, capsys, tuning, words):
    path = _campaign(tmp_path, tuning)
    code = main(["tune", str(path), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1 and words in err, err
    assert f"{path}:" in err                    # the file and its line
    assert not (tmp_path / "out").exists()      # refused before anything is written


@pytest.mark.parametrize("tuning, words", [
    # onset 5 s + delay 7 s >= the 12 s horizon: refused before the baseline runs, not at the first such point
    ("tuning: {delay_s: {min: 0.3, max: 7.0}}", "tuning.delay_s: max 7 s leaves no detection window (faults.0.onset_s"),
    ("designed_matrix: " + str([[0] * 4] * 7) + "\ntuning: {beta: {min: 0.1, max: 1.0}}",
     "tuning: no residual must detect a fault of the campaign"),
])
def test_a_tuning_no_point_could_run_or_score_is_refused_before_the_baseline(tmp_path, capsys, tuning, words):
    path = _campaign(tmp_path, tuning)
    code = main(["tune", str(path), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and words in err, err
    assert f"{path}:" in err and not (tmp_path / "out").exists()


def test_a_campaign_without_tuning_section_is_one_line_exit_2(tmp_path, capsys):
    path = _campaign(tmp_path, "")
    code = main(["tune", str(path), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and "no tuning section" in err, err


@pytest.fixture(scope="module")
def tuned(tmp_path_factory):
    out = tmp_path_factory.mktemp("tune") / "out"
    code = main(["tune", str(DATA / "tune_tiny.yaml"), "--out", str(out), "--quiet"])
    assert code == 0
    return out, json.loads((out / "tuning.json").read_text())


def _bounds(path):
    d = yaml.safe_load(path.read_text())
    return {k: (r["j_false"], r["j_detect"], r["threshold"]) for k, r in d["residuals"].items()}


@pytest.mark.slow
def test_tuning_writes_a_verified_front_and_the_chosen_point_improves_on_the_baseline(tuned):
    out, doc = tuned
    pts = doc["points"]
    assert len(pts) == 5 and pts[0]["alpha"] == 0.2 and pts[0]["gamma"] == 0.2 and pts[0]["delay_s"] == 1.0
    for p in pts:                                   # each point's objectives are those of its own run
        d = yaml.safe_load((out / p["folder"] / "thresholds.yaml").read_text())
        margins = [(r["j_detect"] - r["j_false"]) / r["j_detect"] for r in d["residuals"].values()
                   if math.isfinite(r["j_detect"])]
        assert p["smallest_margin"] == pytest.approx(min(margins), rel=1e-12)
        times = [t["time_s"] for t in d["detection_time"] if t["residual"] != "isolation"]
        assert p["worst_time_s"] == max(times)
        assert d["provenance"]["evaluation"]["gamma"] == p["gamma"]
    c = pts[doc["chosen"]]
    assert c["smallest_margin"] > pts[0]["smallest_margin"] and c["worst_time_s"] <= pts[0]["worst_time_s"]
    front = set(doc["front"])
    for i, p in enumerate(pts):                     # nothing on the front is dominated by a verified point
        if i in front:
            assert not any(q["smallest_margin"] >= p["smallest_margin"] and q["worst_time_s"] <= p["worst_time_s"]
                           and (q["smallest_margin"] > p["smallest_margin"] or q["worst_time_s"] < p["worst_time_s"])
                           for q in pts)
    for f in ("tuning.png", "tuning_residuals.png", "report.html", "tuned.yaml"):
        assert (out / f).stat().st_size > 0
    assert "baseline p00" in (out / "report.html").read_text()


@pytest.mark.slow
def test_the_chosen_points_campaign_reruns_to_the_same_bounds(tuned, tmp_path):
    out, doc = tuned
    code = main(["run", str(out / "tuned.yaml"), "--out", str(tmp_path / "again"), "--quiet", "--no-report"])
    assert code == 0
    assert _bounds(tmp_path / "again" / "thresholds.yaml") == _bounds(out / doc["points"][doc["chosen"]]["folder"]
                                                                       / "thresholds.yaml")


@pytest.mark.slow
def test_a_second_tune_resumes_every_point_and_simulates_nothing_new(tuned, capsys):
    out, doc = tuned
    assert main(["tune", str(DATA / "tune_tiny.yaml"), "--out", str(out), "--json"]) == 0
    again = json.loads(capsys.readouterr().out)
    assert [p["smallest_margin"] for p in again["points"]] == [p["smallest_margin"] for p in doc["points"]]
    for p in again["points"]:
        d = yaml.safe_load((out / p["folder"] / "thresholds.yaml").read_text())
        assert d["provenance"]["search"]["simulated_this_run"] == 0


def _fifo(folder):
    import os
    folder.mkdir(parents=True)
    os.mkfifo(folder / "campaign.yaml")


def _file_as_folder(folder):
    folder.parent.mkdir(parents=True)
    folder.write_text("hi\n")


def _linked_points(folder):
    (folder.parents[2] / "elsewhere").mkdir()
    folder.parents[1].mkdir()
    folder.parent.symlink_to(folder.parents[2] / "elsewhere")


@pytest.mark.parametrize("tamper, words", [
    (_fifo, "is a FIFO, not a regular file"),                  # was read: `wcopt tune` hung on it
    (_file_as_folder, "p03: is not a folder; wcopt keeps a run there"),   # was "File exists"
    (_linked_points, "points: a tuning folder is a symbolic link"),  # was written through, into another folder
])
def test_a_tampered_point_folder_is_one_line_not_a_hang_or_a_write_elsewhere(tmp_path, tamper, words):
    from wcopt.errors import SpecError
    from wcopt.spec import DetectionSearch
    from wcopt.tuning.tune import point_campaign_file
    folder = tmp_path / "out" / "points" / "p03"
    tamper(folder)
    with pytest.raises(SpecError, match=words):
        point_campaign_file(DATA / "tune_tiny.yaml", (0.2, 0.3, 0.4, 1.0), folder, DetectionSearch())
    assert not (tmp_path / "elsewhere" / "p03").exists()


def test_an_edited_point_campaign_is_rewritten_and_an_unchanged_one_left_alone(tmp_path):
    from wcopt.spec import DetectionSearch, load_campaign
    from wcopt.tuning.tune import point_campaign_file
    folder = tmp_path / "points" / "p03"
    path = point_campaign_file(DATA / "tune_tiny.yaml", (0.2, 0.3, 0.4, 1.0), folder, DetectionSearch()).path
    first, stamp = path.read_text(), path.stat().st_mtime_ns
    assert point_campaign_file(DATA / "tune_tiny.yaml", (0.2, 0.3, 0.4, 1.0), folder, DetectionSearch()).path == path
    assert path.stat().st_mtime_ns == stamp                       # unchanged: not rewritten
    path.write_text(first.replace("gamma: 0.4", "gamma: 5.0"))     # edited by hand
    point_campaign_file(DATA / "tune_tiny.yaml", (0.2, 0.3, 0.4, 1.0), folder, DetectionSearch())
    assert path.read_text() == first and load_campaign(path).evaluation.gamma == 0.4


@pytest.mark.parametrize("held, words", [
    ({"thresholds.yaml": "x: 1\n", "store.sqlite": ""}, "holds a `wcopt run` (thresholds.yaml, store.sqlite)"),
    ({"tuning.json": '{"kind": "wcopt-tuning", "campaign": "paper"}'}, "holds the tuning of campaign 'paper', not"),
])
def test_out_holding_a_run_or_another_campaigns_tuning_is_refused_and_left_as_it_was(tmp_path, capsys, held, words):
    out = tmp_path / "out"
    out.mkdir()
    for name, text in held.items():
        (out / name).write_text(text)
    (out / "report.html").write_text("the run's own report")
    code = main(["tune", str(DATA / "tune_tiny.yaml"), "--out", str(out)])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and words in err, err
    assert (out / "report.html").read_text() == "the run's own report" and not (out / "points").exists()


def test_a_point_folder_of_other_settings_is_moved_aside_not_an_error(tmp_path):
    from wcopt.spec import DetectionSearch
    from wcopt.store import EvaluationStore
    from wcopt.tuning.tune import point_campaign_file
    from wcopt.worstcase import plan_campaign
    folder = tmp_path / "points" / "p01"
    d = point_campaign_file(DATA / "tune_tiny.yaml", (0.2, 0.3, 0.4, 1.0), folder, DetectionSearch())
    own = plan_campaign(d.campaign, d.path, False).store_hash
    assert d.plan.store_hash == own
    EvaluationStore.open(folder / "store.sqlite", own, "tune_tiny").close()
    said = []
    point_campaign_file(DATA / "tune_tiny.yaml", (0.2, 0.3, 0.4, 1.0), folder, DetectionSearch(), False, said.append)
    assert (folder / "store.sqlite").is_file() and not said                 # its own store: resumed
    point_campaign_file(DATA / "tune_tiny.yaml", (0.2, 0.3, 0.5, 1.0), folder, DetectionSearch(), False,
                        said.append)                                        # other ranges
    assert not (folder / "store.sqlite").exists() and (folder / "campaign.yaml").is_file()
    assert (tmp_path / "points" / f"p01.{own[:12]}" / "store.sqlite").is_file()
    assert len(said) == 1 and "moved to" in said[-1]


def test_tune_help_says_what_it_writes_and_that_it_resumes(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["tune", "--help"])
    out = " ".join(capsys.readouterr().out.split())
    assert exc.value.code == 0
    for words in ("isolation: tuning.objectives", "OUT/points/pNN", "OUT/tuned.yaml", "resumes a stopped tuning"):
        assert words in out
