import html
import json
import math
import sys

import pytest
import yaml

from wcopt.errors import SpecError
from wcopt.export import strict_json
from wcopt.contract import Scenario as _Scenario


def Scenario(scales=()):
    """A witness scenario of the contract with the given kernel parameters."""
    return _Scenario(tuple(sorted(scales)), 1, 20.0, (5.0, 15.0))
from wcopt.thresholds import SCHEMA_VERSION, ThresholdSet, Witness, place_threshold, synthesize_thresholds


def test_place_threshold_policies():
    assert place_threshold(1.0, 3.0) == (2.0, "midpoint of (J^f, J^d]")
    th, note = place_threshold(1.0, 3.0, "safety_factor", 1.5)
    assert th == 1.5
    th, note = place_threshold(1.0, 1.1, "safety_factor", 1.5)
    assert th == 1.1 and "capped" in note
    th, note = place_threshold(2.0, 1.0)
    assert math.isnan(th) and "infeasible" in note
    th, _ = place_threshold(2.0, math.inf)
    assert th == pytest.approx(2.4)


def test_threshold_inside_the_interval_always():
    for jf, jd in ((0.1, 0.2), (0.0, 1e-6), (5.0, 5.0000001)):
        for pol in ("midpoint", "safety_factor"):
            th, _ = place_threshold(jf, jd, pol, 1.2)
            assert jf < th <= jd


def test_infeasible_residual_names_both_witnesses():
    wf = Witness("famA", Scenario(scales=(("ka", 0.75),)), 2.0, 3.0)
    wd = Witness("famB", Scenario(), 1.0, 6.0)
    ts = synthesize_thresholds(["r1"], ["mm"], [wf], [wd], ["f"], [[1]])
    r = ts.residual("r1")
    assert not r.feasible and r.margin == -1.0
    assert "famA" in r.note and "famB" in r.note and "ka" in r.note
    assert not ts.all_feasible


def small_threshold_set(names=("r1", "<r&1>", "r3"), provenance=None):
    """A feasible residual, one named like HTML, and one with no fault to detect; optionally infeasible."""
    faults = ["f1", "f2"]
    wf = [Witness("nominal", Scenario(scales=(("k", 1.25),)), 0.2, 1.5),
          Witness("nominal", Scenario(), 0.1, 2.5),
          Witness("f2-free", Scenario(), 0.05, 3.0)]
    wd = [Witness("f1", Scenario(), 1.0, 4.0), Witness("f1", Scenario(scales=(("k", 0.5),)), 2.0, 4.5), None]
    return synthesize_thresholds(list(names), ["mm", "deg<&>", "mm/s"], wf[:len(names)], wd[:len(names)], faults,
                                 [[1, 0], [1, 0], [0, 0]][:len(names)],
                                 provenance={"campaign": {"name": "demo", "sha256": "0" * 64}}
                                 if provenance is None else provenance)


def _with_infeasible(ts):
    wf = Witness("famA", Scenario(), 3.0, 1.0)
    wd = Witness("famB", Scenario(), 1.0, 5.0)
    bad = synthesize_thresholds(["bad"], ["mm"], [wf], [wd], ts.faults, [[1, 1]]).residuals
    return ThresholdSet(ts.residuals + bad, ts.faults, ts.designed + ((1, 1),), ts.provenance)


def test_to_dict_from_dict_round_trip():
    ts = small_threshold_set()
    tree = ts.to_dict()
    assert tree["kind"] == "wcopt-thresholds" and tree["schema_version"] == SCHEMA_VERSION
    assert list(tree["residuals"]) == ["r1", "<r&1>", "r3"]
    assert tree["designed_matrix"] == [[1, 0], [1, 0], [0, 0]]
    assert tree["residuals"]["r3"]["j_detect"] == math.inf and tree["residuals"]["r3"]["witness_detect"] is None
    assert ThresholdSet.from_dict(tree) == ts
    # through YAML and through strict JSON (inf as "inf") too
    assert ThresholdSet.from_dict(yaml.safe_load(yaml.safe_dump(tree, sort_keys=False))) == ts
    assert ThresholdSet.from_dict(json.loads(json.dumps(strict_json(tree), allow_nan=False))) == ts
    # the tree is a copy: editing it leaves the frozen set alone
    tree["provenance"]["campaign"]["name"] = "edited"
    assert ts.provenance["campaign"]["name"] == "demo"


def test_round_trip_with_an_infeasible_residual():
    ts = _with_infeasible(small_threshold_set())
    assert math.isnan(ts.residual("bad").threshold)   # nan != nan: compare the trees
    tree = ts.to_dict()
    assert tree["residuals"]["bad"]["threshold"] is None
    back = ThresholdSet.from_dict(tree)
    assert back.to_dict() == tree
    assert math.isnan(back.residual("bad").threshold) and not back.all_feasible


def test_from_dict_rejects_what_is_not_a_thresholds_tree():
    with pytest.raises(SpecError, match="x.yaml: not a wcopt thresholds file"):
        ThresholdSet.from_dict({"a": 1}, "x.yaml")
    tree = small_threshold_set().to_dict()
    with pytest.raises(SpecError, match="schema_version 4 is not supported"):     # 3: with adaptive thresholds
        ThresholdSet.from_dict({**tree, "schema_version": 4})
    del tree["residuals"]["r1"]["unit"]
    with pytest.raises(SpecError, match="malformed thresholds file: KeyError"):
        ThresholdSet.from_dict(tree)


def test_to_dataframe_columns_and_values():
    pd = pytest.importorskip("pandas")
    ts = _with_infeasible(small_threshold_set())
    df = ts.to_dataframe()
    assert isinstance(df, pd.DataFrame)
    assert df.index.name == "residual"
    assert list(df.index) == ["r1", "<r&1>", "r3", "bad"]
    assert list(df.columns) == ["unit", "j_false", "j_detect", "threshold", "margin", "feasible", "note"]
    for r in ts.residuals:
        row = df.loc[r.residual]
        assert row["unit"] == r.unit and row["note"] == r.note
        assert bool(row["feasible"]) is r.feasible
        for col in ("j_false", "j_detect", "threshold", "margin"):
            want = getattr(r, col)
            assert row[col] == want or (math.isnan(want) and math.isnan(row[col]))
    assert df.loc["r1", "threshold"] == pytest.approx(0.6) and df.loc["r3", "j_detect"] == math.inf
    assert df["feasible"].tolist() == [True, True, True, False]


def test_to_dataframe_without_pandas_says_how_to_get_it(monkeypatch):
    monkeypatch.setitem(sys.modules, "pandas", None)   # import pandas now raises ImportError
    with pytest.raises(ImportError, match="pip install pandas"):
        small_threshold_set().to_dataframe()


def test_repr_html_names_every_residual_and_escapes():
    ts = _with_infeasible(small_threshold_set())
    text = ts._repr_html_()
    assert text.startswith("<table") and text.endswith("</table>")
    for r in ts.residuals:
        assert f">{html.escape(r.residual)}<" in text
    assert "&lt;r&amp;1&gt;" in text and "<r&1>" not in text
    assert "deg&lt;&amp;&gt;" in text and "deg<&>" not in text
    for col in ("residual", "unit", "J^f", "J^d", "J_th", "margin", "feasible"):
        assert f">{col}</th>" in text
    assert ">0.6</td>" in text and ">inf</td>" in text and ">-</td>" in text and ">NO</span>" in text
    assert "<script" not in text and "http" not in text


def test_repr_is_short():
    ts = small_threshold_set()
    text = repr(ts)
    assert text == "<ThresholdSet 'demo': 3 residuals (r1, <r&1>, r3), 2 faults, 3/3 feasible>"
    assert repr(small_threshold_set(provenance={})).startswith("<ThresholdSet: 3 residuals")


def test_provenance_is_typed_and_reads_as_the_written_mapping():
    from wcopt.thresholds import Provenance
    tree = {"campaign": {"name": "demo"}, "search": {"method": "grid", "budget_per_subproblem": 9},
            "wall_time_s": 1.5, "rebuilt_from_store": "2026-12-15T00:00:00Z"}
    p = Provenance.from_dict(tree)
    assert p.search["method"] == "grid" and p.wall_time_s == 1.5 and p.extra == {"rebuilt_from_store": tree["rebuilt_from_store"]}
    assert dict(p) == tree and p.to_dict() == tree and p.get("model", {}) == {} and "model" not in p
    assert Provenance.from_dict(p.to_dict()) == p
    p.to_dict()["search"]["method"] = "changed"          # a copy: the frozen record is untouched
    assert p.search["method"] == "grid"
