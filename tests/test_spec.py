
import numpy as np
import pytest

from wcopt.errors import SpecError
from wcopt.spec import Range, campaign_hash, load_campaign

from tests.conftest import DATA, ROOT


def write(tmp_path, text, name="c.yaml"):
    p = tmp_path / name
    p.write_text(text)
    return p


BASE = """\
name: t
model: m.py
commands:
  - kind: step
    amplitude: {min: -1, max: 1, points: 3}
faults:
  - name: fs1
    kind: bias
    amplitude: 5.0
"""


def test_paper_campaign_loads():
    c = load_campaign(ROOT / "campaigns" / "paper_linear.yaml")
    assert c.evaluation.alpha == c.evaluation.beta == c.evaluation.gamma == 0.2
    assert c.uncertainty["ka"].min == 0.75 and c.uncertainty["ka"].max == 1.25
    assert [f.name for f in c.faults] == ["fs1", "fs2", "fs3", "fa"]
    assert c.designed_matrix[6] == (0, 0, -1, 1)


def test_range_forms():
    assert Range.model_validate(2.0).grid().tolist() == [2.0]
    assert Range.model_validate([3, 1, 2]).grid().tolist() == [1.0, 2.0, 3.0]
    r = Range.model_validate({"min": 0, "max": 1, "points": 5})
    assert r.continuous and np.allclose(r.grid(), [0, 0.25, 0.5, 0.75, 1])


def test_unknown_key_names_file_line_and_field(tmp_path):
    p = write(tmp_path, BASE.replace("kind: bias", "kind: bias\n    amplitdue: 3"))
    with pytest.raises(SpecError) as e:
        load_campaign(p)
    msg = str(e.value)
    assert f"{p}:9: faults.0.amplitdue: unknown field" in msg


def test_empty_range(tmp_path):
    p = write(tmp_path, BASE.replace("amplitude: {min: -1, max: 1, points: 3}", "amplitude: {min: 2, max: 1}"))
    with pytest.raises(SpecError, match=r"c.yaml:5: commands.0.amplitude: .*empty range"):
        load_campaign(p)
    p = write(tmp_path, BASE.replace("amplitude: 5.0", "amplitude: []"))
    with pytest.raises(SpecError, match=r"faults.0.amplitude: .*empty range"):
        load_campaign(p)


def test_non_finite_values(tmp_path):
    p = write(tmp_path, BASE + "parameters: {ka: .nan}\n")
    with pytest.raises(SpecError, match=r"parameters.*not finite"):
        load_campaign(p)
    p = write(tmp_path, BASE.replace("amplitude: 5.0", "amplitude: .inf"))
    with pytest.raises(SpecError, match=r"faults.0.amplitude.*finite"):
        load_campaign(p)


def test_missing_file_and_bad_yaml(tmp_path):
    with pytest.raises(SpecError, match="cannot read campaign"):
        load_campaign(tmp_path / "nope.yaml")
    p = write(tmp_path, "name: [unclosed\n")
    with pytest.raises(SpecError, match="invalid YAML"):
        load_campaign(p)
    p = write(tmp_path, "- a list\n")
    with pytest.raises(SpecError, match="must be a YAML mapping"):
        load_campaign(p)


def test_yaml_is_loaded_safely(tmp_path):
    p = write(tmp_path, BASE + "description: !!python/object/apply:os.system ['echo hacked']\n")
    with pytest.raises(SpecError):
        load_campaign(p)


def test_hash_ignores_formatting(tmp_path):
    a = load_campaign(write(tmp_path, BASE, "a.yaml"))
    b = load_campaign(write(tmp_path, "# comment\n" + BASE.replace("amplitude: 5.0", "amplitude: 5"), "b.yaml"))
    c = load_campaign(write(tmp_path, BASE.replace("amplitude: 5.0", "amplitude: 6"), "c.yaml"))
    assert campaign_hash(a) == campaign_hash(b) != campaign_hash(c)


def test_campaign_is_frozen():
    c = load_campaign(DATA / "tiny.yaml")
    with pytest.raises(Exception):
        c.name = "x"
