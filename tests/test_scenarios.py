import pytest

from wcopt.errors import SpecError
from wcopt.scenarios import designed_matrix, expand_families
from wcopt.spec import load_campaign

from tests.conftest import DATA


def test_families_and_grid(paper_model):
    c = load_campaign(DATA / "tiny.yaml")
    fams = expand_families(c, paper_model, ("fs1", "fs2", "fs3", "fa"))
    ids = [f.id for f in fams]
    assert ids == ["cmd0:step/fault-free", "cmd0:step/f0:fs2:bias:+", "cmd0:step/f0:fs2:bias:-",
                   "cmd0:step/f1:fa:ramp:+"]
    assert len(fams[0].grid()) == 3 * 3                 # ka x amplitude (onset fixed)
    assert len(fams[1].grid()) == 3 * 3 * 3             # x fault amplitude
    sc = fams[2].scenario(fams[2].grid()[0])
    assert sc.faults[0].amplitude == -2.0 and dict(sc.scales)["ka"] == 0.75


def test_unknown_fault_and_parameter(paper_model, tmp_path):
    text = (DATA / "tiny.yaml").read_text()
    p = tmp_path / "c.yaml"
    p.write_text(text.replace("name: fs2", "name: fs9"))
    with pytest.raises(SpecError, match=r"faults.0.name: the model has no fault named 'fs9'"):
        expand_families(load_campaign(p), paper_model, ("fs1", "fs2", "fs3", "fa"))
    p.write_text(text.replace("  ka: {min", "  kq: {min"))
    with pytest.raises(SpecError, match=r"uncertainty.kq: the model has no parameter"):
        expand_families(load_campaign(p), paper_model, ("fs1", "fs2", "fs3", "fa"))


def test_window_past_horizon(paper_model, tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text((DATA / "tiny.yaml").read_text().replace("onset_s: 5.0}\n  - {name: fa", "onset_s: 11.5}\n  - {name: fa"))
    with pytest.raises(SpecError, match=r"faults.0.onset_s: .*past the horizon"):
        expand_families(load_campaign(p), paper_model, ("fs1", "fs2", "fs3", "fa"))


def test_designed_matrix_shape_checked(paper_model, tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text((DATA / "tiny.yaml").read_text() + "designed_matrix: [[1, 0], [0, 1]]\n")
    with pytest.raises(SpecError, match="designed_matrix: shape"):
        designed_matrix(load_campaign(p), paper_model, 7, 4)
