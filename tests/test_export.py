
import pytest
import yaml

from wcopt.campaign import run_campaign
from wcopt.errors import SpecError
from wcopt.evaluate import narendra
from wcopt.export import format_report, plot_margins, read_thresholds, write_thresholds
from wcopt.simulate import simulate
from wcopt.spec import load_campaign

from tests.conftest import DATA


@pytest.fixture(scope="module")
def exported(tmp_path_factory, paper_model):
    c = load_campaign(DATA / "tiny.yaml")
    ts = run_campaign(c, DATA / "tiny.yaml")
    path = write_thresholds(ts, tmp_path_factory.mktemp("out") / "thresholds.yaml")
    return ts, path


def test_roundtrip(exported):
    ts, path = exported
    back = read_thresholds(path)
    assert back.residuals == ts.residuals
    doc = yaml.safe_load(path.read_text())
    assert doc["schema_version"] == 1 and doc["kind"] == "wcopt-thresholds"
    assert len(doc["provenance"]["campaign"]["sha256"]) == 64
    assert doc["wcopt_version"]


def test_witnesses_replay_bit_for_bit(exported, paper_model):
    ts, path = exported
    back = read_thresholds(path)
    h = back.provenance["horizon"]
    ev = back.provenance["evaluation"]
    for j, res in enumerate(back.residuals):
        for w, kind in ((res.witness_false, "sup"), (res.witness_detect, "window")):
            if w is None:
                continue
            tr = simulate(paper_model, w.scenario, h["duration_s"], h["sample_time_s"])
            theta = narendra(tr.r, ev["alpha"], ev["beta"], ev["gamma"], h["sample_time_s"])[j]
            k = int(round(w.time_s / h["sample_time_s"]))
            assert theta[k] == w.value          # exact, not approximate
            if kind == "sup":
                assert theta.max() == w.value


def test_bad_thresholds_files(tmp_path):
    p = tmp_path / "x.yaml"
    p.write_text("a: 1\n")
    with pytest.raises(SpecError, match="not a wcopt thresholds file"):
        read_thresholds(p)
    p.write_text("kind: wcopt-thresholds\nschema_version: 99\n")
    with pytest.raises(SpecError, match="schema_version 99"):
        read_thresholds(p)


def test_report_and_plot(exported, tmp_path):
    ts, _ = exported
    text = format_report(ts)
    for r in ts.residuals:
        assert f"| {r.residual} |" in text
    assert "reference thresholds" in text
    png = plot_margins(ts, tmp_path / "m.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
