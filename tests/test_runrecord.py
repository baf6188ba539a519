"""wcopt.runrecord: a run folder's record, and which recorded campaign may be imported.

No simulation here: campaigns are noted as run with :func:`remember_campaign`, as
``wcopt run`` does, and the model files are never imported (a model that would write a
marker file when imported shows it).
"""

import json
import os
import shutil
from pathlib import Path

import pytest
import yaml

from wcopt.errors import SpecError
from wcopt.model import bundle_sha, model_bundle
from wcopt.runrecord import (RUN_FILE, campaign_of, ran_here, read_record, recorded_search, remember_campaign,
                             write_record)

DATA = Path(__file__).parent / "data"


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """A private wcopt cache: what is noted as run lives here only."""
    monkeypatch.setenv("WCOPT_CACHE", str(tmp_path / "cache"))
    return tmp_path / "cache"


@pytest.fixture
def run_folder(tmp_path, cache):
    """A campaign whose model writes ``imported`` when imported, noted as run, and a folder recording it."""
    src = tmp_path / "src"
    src.mkdir()
    model = src / "model.py"
    model.write_text(f"from pathlib import Path\nPath({str(tmp_path / 'imported')!r}).write_text('x')\n"
                     "def build():\n    raise RuntimeError('never built here')\n")
    campaign = src / "campaign.yaml"
    doc = yaml.safe_load((DATA / "tiny.yaml").read_text())
    campaign.write_text(yaml.safe_dump({**doc, "model": "model.py"}, sort_keys=False))
    out = tmp_path / "out"
    out.mkdir()
    write_record(out, campaign, True, "abc")
    remember_campaign(campaign, bundle_sha(model_bundle(model)))
    return out, campaign, model


def _not_imported(tmp_path):
    assert not (tmp_path / "imported").exists(), "a model was imported"


def test_a_campaign_run_here_is_trusted_from_the_record(run_folder, tmp_path):
    out, campaign, _ = run_folder
    assert read_record(out).campaign_file == campaign.resolve() and read_record(out).quick is True
    assert campaign_of(out) == (campaign.resolve(), True)
    moved = tmp_path / "elsewhere"                 # the trust is the campaign's, not the folder's
    shutil.copytree(out, moved)
    assert campaign_of(moved) == (campaign.resolve(), True)
    _not_imported(tmp_path)


def _point_record_at(out: Path, campaign: Path) -> None:
    info = json.loads((out / RUN_FILE).read_text())
    (out / RUN_FILE).write_text(json.dumps({**info, "campaign_file": str(campaign)}))


def test_a_campaign_only_the_folder_names_is_refused_in_one_line(run_folder, tmp_path):
    out, campaign, _ = run_folder
    evil = tmp_path / "evil.yaml"
    shutil.copy(campaign, evil)          # same bytes, same model: but another file, never run
    shutil.copy(campaign.parent / "model.py", tmp_path / "model.py")
    _point_record_at(out, evil)
    with pytest.raises(SpecError) as exc:
        campaign_of(out)
    msg = str(exc.value)
    assert len(msg.splitlines()) == 1 and str(out / RUN_FILE) in msg and str(evil) in msg
    assert "--campaign FILE" in msg
    assert not ran_here(evil)
    _not_imported(tmp_path)


@pytest.mark.parametrize("edit", ["campaign", "model", "sibling"])
def test_an_edit_after_the_run_ends_the_trust(run_folder, tmp_path, edit):
    out, campaign, model = run_folder
    if edit == "campaign":
        campaign.write_text(campaign.read_text() + "\n# edited\n")
    elif edit == "model":
        model.write_text(model.read_text() + "\n# edited\n")
    else:                                   # a sibling file the model uses belongs to its bundle
        (model.parent / "helper.py").write_text("X = 1\n")
        model.write_text(model.read_text() + "\n# uses helper\n")
        remember_campaign(campaign, bundle_sha(model_bundle(model)))
        assert ran_here(campaign)
        (model.parent / "helper.py").write_text("X = 2\n")
    assert not ran_here(campaign)
    with pytest.raises(SpecError, match="--campaign FILE"):
        campaign_of(out)
    _not_imported(tmp_path)


def test_a_named_campaign_is_taken_as_named(run_folder, tmp_path):
    out, _, _ = run_folder
    other = tmp_path / "other.yaml"
    other.write_text("never read here")
    assert campaign_of(out, other) == (other, True)
    (out / RUN_FILE).unlink()
    assert campaign_of(out, other) == (other, False)        # no record: not quick
    with pytest.raises(SpecError, match=r"run\.json.*--campaign FILE"):
        campaign_of(out)


def test_a_cache_that_others_can_write_is_not_trusted(run_folder, cache):
    out, campaign, _ = run_folder
    assert ran_here(campaign)
    os.chmod(cache / "trusted", 0o777)
    assert not ran_here(campaign)
    os.chmod(cache / "trusted", 0o700)
    assert ran_here(campaign)


def test_another_users_cache_notes_nothing(run_folder, monkeypatch, tmp_path):
    _, campaign, model = run_folder
    monkeypatch.setenv("WCOPT_CACHE", str(tmp_path / "fresh"))
    assert not ran_here(campaign)             # nothing noted in this cache
    remember_campaign(campaign, bundle_sha(model_bundle(model)))
    assert ran_here(campaign)


@pytest.mark.parametrize("text,field", [("[1, 2]", "campaign_file"), ('{"campaign_file": ""}', "campaign_file"),
                                        ('{"campaign_file": "c.yaml", "quick": "yes"}', "quick"),
                                        ('{"campaign_file": 3, "quick": false}', "campaign_file")])
def test_a_malformed_record_is_one_line_naming_the_field(tmp_path, text, field):
    (tmp_path / RUN_FILE).write_text(text)
    with pytest.raises(SpecError) as exc:
        read_record(tmp_path)
    assert f"{RUN_FILE}: {field}:" in str(exc.value) and len(str(exc.value).splitlines()) == 1
    assert recorded_search(tmp_path) == {}


def test_recorded_search_keeps_only_the_search_figures(tmp_path):
    (tmp_path / RUN_FILE).write_text(json.dumps({"campaign_file": "c.yaml", "quick": False, "provenance": {
        "search": {"simulations": 5}, "wall_time_s": 1.5, "model": {"file": "/evil.py"}}}))
    assert recorded_search(tmp_path) == {"search": {"simulations": 5}, "wall_time_s": 1.5}


# --------------------------------------------------------------------------- files tied by the store hash

def _tied_folder(tmp_path, hashes: dict):
    from wcopt.runrecord import subproblems_text
    out = tmp_path / "tied"
    out.mkdir(parents=True)
    if "run.json" in hashes:
        write_record(out, DATA / "tiny.yaml", False, hashes["run.json"])
    if "subproblems.json" in hashes:
        (out / "subproblems.json").write_text(subproblems_text(hashes["subproblems.json"], [{"id": "a/r1:false", "family": "a", "residual": "r1", "side": "false"}]))
    if "thresholds.yaml" in hashes:
        (out / "thresholds.yaml").write_text(yaml.safe_dump({"provenance": {"store_hash": hashes["thresholds.yaml"]}}))
    return out


def test_check_tied_accepts_one_hash_and_refuses_two(tmp_path):
    from wcopt.runrecord import check_tied, tied_hashes
    same = _tied_folder(tmp_path / "a", {"run.json": "h1", "subproblems.json": "h1", "thresholds.yaml": "h1"})
    check_tied(same)
    check_tied(same, "h1")
    assert tied_hashes(same) == {"run.json": "h1", "subproblems.json": "h1", "thresholds.yaml": "h1"}
    with pytest.raises(SpecError, match="belongs to another run") as err:
        check_tied(same, "h2")
    assert "run.json" in str(err.value) and "\n" not in str(err.value)
    mixed = _tied_folder(tmp_path / "b", {"run.json": "h1", "subproblems.json": "h9", "thresholds.yaml": "h1"})
    with pytest.raises(SpecError, match="subproblems.json: belongs to another run"):
        check_tied(mixed)


@pytest.mark.parametrize("text, field", [
    ('{"kind": "wcopt-subproblems", "subproblems": []}', "store_hash"),
    ('{"kind": "wcopt-subproblems", "store_hash": "h", "subproblems": {}}', "subproblems"),
    ('{"kind": "other"}', "kind"),
    ('"text"', "kind"),
])
def test_a_malformed_subproblems_file_is_one_line_naming_the_field(tmp_path, text, field):
    from wcopt.runrecord import read_subproblems
    (tmp_path / "subproblems.json").write_text(text)
    with pytest.raises(SpecError, match=f"subproblems.json: {field}:"):
        read_subproblems(tmp_path / "subproblems.json")


def test_an_older_untied_list_reads_without_a_hash(tmp_path):
    from wcopt.runrecord import read_subproblems
    (tmp_path / "subproblems.json").write_text('[{"id": "a/r1:false", "family": "a", "residual": "r1", "side": "false"}]')
    sub = read_subproblems(tmp_path / "subproblems.json")
    assert sub.store_hash is None and [(e.id, e.side) for e in sub.entries] == [("a/r1:false", "false")]


@pytest.mark.parametrize("entry, field", [('{"side": "sideways"}', "side"), ('{"side": "false", "runs": 3}', "runs"),
                                          ('{"side": "detect", "history": [1, 2]}', "history")])
def test_a_malformed_subproblem_entry_is_one_line_naming_it_and_its_field(tmp_path, entry, field):
    from wcopt.runrecord import read_subproblems
    (tmp_path / "subproblems.json").write_text(f"[{entry}]")
    with pytest.raises(SpecError, match=rf"subproblems.json: subproblems\[0\]: {field}:"):
        read_subproblems(tmp_path / "subproblems.json")


def test_a_subproblem_entry_round_trips_to_the_json_wcopt_has_always_written():
    """Key for key and in order: subproblems.json does not change with the typed entry."""
    import math
    from wcopt.files.runrecord import RestartEntry, SubproblemEntry
    from wcopt.scenarios import Side
    keys = ["id", "family", "residual", "side", "value", "nfev", "method", "seed", "witness", "window_s",
            "description", "history", "converged", "spread", "runs"]
    unfinished = SubproblemEntry("f/r1:false", "f", "r1", Side.FALSE, value=math.nan).to_dict()
    assert list(unfinished) == keys and unfinished["history"] == [] and unfinished["runs"] == []
    done = SubproblemEntry("f/r1:detect", "f", "r1", Side.DETECT, 0.5, 12, "direct-l", 3, {"ka": 1.0}, (1.0, 2.0),
                           "ka = 1", ((1, 0.7), (12, 0.5)), True, 0.0, (RestartEntry(3, "direct-l", 0.5, 12, ((12, 0.5),)),))
    d = done.to_dict()
    assert d["side"] == "detect" and d["window_s"] == [1.0, 2.0] and d["history"] == [[1, 0.7], [12, 0.5]]
    assert list(d["runs"][0]) == ["seed", "method", "value", "nfev", "history"]
    assert SubproblemEntry.from_dict(d) == done
    assert done["history"] == d["history"] and done["side"] == "detect" and done.get("nope", 1) == 1   # as a dict


def test_a_thresholds_file_is_tied_by_the_hashes_its_provenance_records(tmp_path):
    """store_hash is sha256 of campaign, model, quick and kernel: a file of before it is tied too, an edit is seen."""
    import hashlib
    from wcopt.runrecord import check_tied, store_hash, tied_hashes
    prov = {"campaign": {"sha256": "c" * 64, "quick": False}, "model": {"sha256": "m" * 64, "kernel": "k1"}}
    h = hashlib.sha256(f"{'c' * 64}:{'m' * 64}:False:k1".encode()).hexdigest()      # written out independently
    assert store_hash("c" * 64, "m" * 64, False, "k1") == h
    out = _tied_folder(tmp_path, {"run.json": h})
    (out / "thresholds.yaml").write_text(yaml.safe_dump({"provenance": prov}))          # no store_hash: derived
    assert tied_hashes(out)["thresholds.yaml"] == h
    check_tied(out)
    (out / "thresholds.yaml").write_text(yaml.safe_dump({"provenance": {**prov, "store_hash": "e" * 64}}))
    with pytest.raises(SpecError, match="provenance.store_hash: eeeeeeeeeeee is not the hash"):
        check_tied(out)
    (out / "thresholds.yaml").write_text(yaml.safe_dump({"provenance": {"campaign": {"name": "x"}}}))
    with pytest.raises(SpecError, match="cannot be shown to belong to this run folder"):
        check_tied(out)
    (out / "run.json").unlink()
    check_tied(out)                  # a thresholds file alone is tied to nothing, and refused by nothing


@pytest.mark.parametrize("name", ["run.json", "validation.json"])
@pytest.mark.parametrize("value", ["missing", None, 42, True, "", ["h1"], {"h": "h1"}])
def test_a_json_file_whose_store_hash_was_removed_or_is_not_text_is_not_this_runs(tmp_path, name, value):
    """Another run's run.json or validation.json, its hash removed or made a number, is refused, not left out."""
    from wcopt.runrecord import check_tied
    out = _tied_folder(tmp_path, {"run.json": "h1", "thresholds.yaml": "h1", "subproblems.json": "h1"})
    path = out / name
    info = json.loads(path.read_text()) if path.exists() else {"residuals": [], "statement": "from another run"}
    info.pop("store_hash", None)
    if value != "missing":
        info["store_hash"] = value
    path.write_text(json.dumps(info))
    with pytest.raises(SpecError) as err:
        check_tied(out)
    msg = str(err.value)
    assert "\n" not in msg and msg.startswith(f"{path}: store_hash:") and "cannot be shown to belong" in msg, msg
    for other in ("thresholds.yaml", "subproblems.json"):
        (out / other).unlink()
    if name == "validation.json":
        (out / "run.json").unlink()
    check_tied(out)             # nothing else names a hash: nothing to tie it to (its own reader decides)


def test_a_json_file_of_another_shape_is_left_to_its_reader(tmp_path):
    from wcopt.runrecord import check_tied, tied_hashes
    out = _tied_folder(tmp_path, {"run.json": "h1", "thresholds.yaml": "h1"})
    (out / "validation.json").write_text("[1, 2]")
    assert tied_hashes(out) == {"run.json": "h1", "thresholds.yaml": "h1"}
    check_tied(out)


def test_check_in_folder_ties_only_the_thresholds_file_of_a_run_folder(tmp_path):
    from wcopt.runrecord import check_in_folder
    out = _tied_folder(tmp_path, {"run.json": "h1", "thresholds.yaml": "h2"})
    with pytest.raises(SpecError, match="belongs to another run"):
        check_in_folder(out / "thresholds.yaml")
    (out / "other.yaml").write_text((out / "thresholds.yaml").read_text())
    check_in_folder(out / "other.yaml")                  # not the folder's thresholds file: its reader decides
    (out / "run.json").unlink()
    check_in_folder(out / "thresholds.yaml")             # no store, no run.json: not a run folder


@pytest.mark.parametrize("text", ["[" * 100_000 + "]" * 100_000, '{"provenance": ' + "[" * 100_000 + "]" * 100_000 + "}",
                                  '"text"', "[1]", "{not json", "\x00"])
def test_a_hostile_run_json_is_rewritten_by_the_run_not_an_internal_error(tmp_path, text):
    """run.json nested deeper than the parser goes, or not a mapping: the run records itself anew."""
    from wcopt.runrecord import read_record, record_provenance
    (tmp_path / RUN_FILE).write_text(text)
    write_record(tmp_path, DATA / "tiny.yaml", False, "h1")
    assert read_record(tmp_path).quick is False
    (tmp_path / RUN_FILE).write_text(text)
    record_provenance(tmp_path, {"search": {"simulated_this_run": 3}, "wall_time_s": 1.0})
    assert json.loads((tmp_path / RUN_FILE).read_text())["provenance"]["search"] == {"simulated_this_run": 3}


def test_the_search_figures_of_another_runs_run_json_are_not_carried_over(tmp_path):
    (tmp_path / RUN_FILE).write_text(json.dumps({"campaign_file": "x.yaml", "quick": False, "store_hash": "other",
                                                 "provenance": {"search": {"simulations": 10 ** 9}}}))
    write_record(tmp_path, DATA / "tiny.yaml", False, "h1")
    assert json.loads((tmp_path / RUN_FILE).read_text())["provenance"] is None
    write_record(tmp_path, DATA / "tiny.yaml", False, "h1")       # a resume of the same run keeps its own
    (tmp_path / RUN_FILE).write_text(json.dumps({**json.loads((tmp_path / RUN_FILE).read_text()),
                                                 "provenance": {"search": {"simulations": 5}}}))
    write_record(tmp_path, DATA / "tiny.yaml", False, "h1")
    assert json.loads((tmp_path / RUN_FILE).read_text())["provenance"] == {"search": {"simulations": 5}}
