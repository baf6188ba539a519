"""Errors by kind: a store, a full disk, a scheduler and a campaign error are classes of their own under
WcoptError; each is still a SpecError (what wcopt raised for all of them before), with the same one line."""

import errno
import os
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest

from wcopt.errors import (CampaignError, DiskError, ModelError, SchedulerError, SimulationError, SpecError,
                          StoreError, WcoptError)

HASH = "a1b2c3d4e5f6" + "0" * 52
OTHER = "ffeeddccbbaa" + "1" * 52
KINDS = (CampaignError, StoreError, DiskError, SchedulerError)
DATA = Path(__file__).parent / "data"


def test_the_kinds_are_distinct_classes_under_wcopt_error_and_spec_error():
    for kind in KINDS:
        assert issubclass(kind, SpecError) and issubclass(kind, WcoptError) and issubclass(kind, ValueError)
        assert [k for k in KINDS if issubclass(kind, k)] == [kind]       # no kind is another's
    assert not issubclass(ModelError, SpecError) and not issubclass(SimulationError, SpecError)
    from wcopt import errors
    assert set(errors.__all__) == {c.__name__ for c in (WcoptError, SpecError, ModelError, SimulationError,
                                                        *KINDS)}


# --------------------------------------------------------------------------- store

def test_a_corrupt_store_is_a_store_error(tmp_path):
    from wcopt.store import EvaluationStore
    path = tmp_path / "store.sqlite"
    path.write_bytes(b"name: not a store\n")
    for ro in (False, True):
        with pytest.raises(StoreError, match="is not a wcopt evaluation store"):
            EvaluationStore.open(path, HASH, read_only=ro)
    path.unlink()
    with EvaluationStore.open(path, HASH) as store:
        store.record("sp0", [0.5], {"sup": [1.0]}, 1, 0.01)
    conn = sqlite3.connect(path)
    conn.execute("UPDATE evaluations SET values_json = '{not json'")
    conn.commit()
    conn.close()
    with EvaluationStore.open(path, HASH, read_only=True) as store:
        with pytest.raises(StoreError, match="is corrupt"):
            store.evaluations()


def test_another_campaigns_store_and_a_locked_one_are_store_errors(tmp_path):
    from wcopt.store import EvaluationStore
    path = tmp_path / "store.sqlite"
    EvaluationStore.open(path, HASH).close()
    with pytest.raises(StoreError, match="belongs to another campaign"):
        EvaluationStore.open(path, OTHER)
    with EvaluationStore.open(path, HASH):
        with pytest.raises(StoreError, match="in use by another wcopt process"):
            EvaluationStore.open(path, HASH)
    with pytest.raises(StoreError, match="no evaluation store"):
        EvaluationStore.open(tmp_path / "none.sqlite", HASH, create=False)


def test_files_of_two_runs_in_one_folder_are_a_store_error(tmp_path):
    import json

    from wcopt.files.runrecord import check_tied
    from wcopt.store import EvaluationStore
    EvaluationStore.open(tmp_path / "store.sqlite", HASH).close()
    (tmp_path / "run.json").write_text(json.dumps({"campaign_file": "c.yaml", "quick": False, "store_hash": OTHER}))
    with pytest.raises(StoreError, match="belongs to another run"):
        check_tied(tmp_path)


def test_sqlite_says_which_kind_an_open_failure_is(tmp_path):
    from wcopt.store import _unusable
    path = tmp_path / "store.sqlite"
    full = _unusable(path, sqlite3.OperationalError("database or disk is full"))
    bad = _unusable(path, sqlite3.DatabaseError("file is not a database"))
    assert type(full) is DiskError and "not known to be damaged" in str(full)
    assert type(bad) is StoreError and "is not a valid wcopt evaluation store" in str(bad)


# --------------------------------------------------------------------------- disk

@pytest.fixture
def full_disk(monkeypatch):
    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")
    monkeypatch.setattr(os, "fsync", full)


def test_a_full_disk_is_a_disk_error_with_the_same_line(tmp_path, full_disk):
    from wcopt.files.outdir import write_text_atomic
    path = tmp_path / "thresholds.yaml"
    with pytest.raises(DiskError) as err:
        write_text_atomic(path, "never lands\n")
    assert str(err.value) == f"{path}: cannot write: No space left on device (the previous file, if any, is intact)"


def test_a_full_disk_while_the_outputs_are_written_stays_a_disk_error(tmp_path, full_disk):
    """write_outputs adds that the store holds the run; the kind is kept."""
    from wcopt.api import write_outputs
    from wcopt.files.export import read_thresholds
    ts = read_thresholds(DATA / "thresholds_schema1.yaml")
    (tmp_path / "store.sqlite").write_bytes(b"")
    with pytest.raises(DiskError, match="cannot write: No space left on device.*the store holds the finished run"):
        write_outputs(ts, tmp_path, report=False)


def test_a_full_disk_while_the_store_is_created_is_a_disk_error(tmp_path, full_disk):
    from wcopt.store import EvaluationStore
    with pytest.raises(DiskError, match="cannot create evaluation store"):
        EvaluationStore.open(tmp_path / "store.sqlite", HASH)
    assert not (tmp_path / "store.sqlite").exists()


def test_a_folder_that_cannot_be_written_is_a_disk_error(tmp_path):
    from wcopt.files.outdir import prepare
    if hasattr(os, "geteuid") and os.geteuid() == 0:
        pytest.skip("root writes anywhere")
    (tmp_path / "ro").mkdir(mode=0o500)
    try:
        with pytest.raises(DiskError, match="cannot write there"):
            prepare(tmp_path / "ro" / "out")
    finally:
        (tmp_path / "ro").chmod(0o700)


# --------------------------------------------------------------------------- scheduler

@pytest.mark.parametrize("address", ["tcp://host", "tcp://host:99999", "tcp://:80"])
def test_a_bad_scheduler_address_is_a_scheduler_error(address):
    from wcopt.runner import probe_scheduler
    with pytest.raises(SchedulerError, match="expected tcp://HOST:PORT"):
        probe_scheduler(address, 1)


def test_no_scheduler_at_the_address_is_a_scheduler_error():
    import socket

    from wcopt.runner import probe_scheduler
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    with pytest.raises(SchedulerError, match="cannot connect to a dask scheduler"):
        probe_scheduler(f"tcp://127.0.0.1:{port}", 2)


def test_a_bad_backend_flag_stays_a_plain_spec_error():
    from wcopt.runner import check_backend
    for args in ((1, "joblib", "tcp://127.0.0.1:1"), (1, "spark", None), (0, None, None)):
        with pytest.raises(SpecError) as err:
            check_backend(*args)
        assert type(err.value) is SpecError


# --------------------------------------------------------------------------- campaign

@pytest.mark.parametrize("text, match", [("- a list\n", "must be a YAML mapping"),
                                         ("version: 2\nname: x\nno_such_key: 1\n", "no_such_key")])
def test_an_invalid_campaign_is_a_campaign_error(tmp_path, text, match):
    from wcopt.spec import load_campaign
    path = tmp_path / "c.yaml"
    path.write_text(text)
    with pytest.raises(CampaignError, match=match):
        load_campaign(path)


def test_an_unreadable_campaign_file_is_a_plain_spec_error(tmp_path):
    from wcopt.spec import load_campaign
    with pytest.raises(SpecError, match="no such campaign") as err:
        load_campaign(tmp_path / "missing.yaml")
    assert type(err.value) is SpecError


def test_a_campaign_beyond_the_simulation_limit_is_a_campaign_error():
    from wcopt.budget import RunEstimate, check_families, check_run
    with pytest.raises(CampaignError, match="more than the limit of 10"):
        check_run(RunEstimate(11, 1, 0), max_simulations=10)
    with pytest.raises(CampaignError, match="families"):
        check_families(10**12)
    with pytest.raises(SpecError) as err:      # a bad flag stays a SpecError
        check_run(RunEstimate(11, 1, 0), max_simulations=-1)
    assert type(err.value) is SpecError


# --------------------------------------------------------------------------- the CLI

def test_the_cli_gives_a_store_error_as_one_line_and_exit_2(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "store.sqlite").write_text("name: not a store\n")
    p = subprocess.run([sys.executable, "-m", "wcopt.cli", "run", str(DATA / "tiny.yaml"), "--out", str(out),
                        "--quick", "--quiet", "--no-report"], capture_output=True, text=True, timeout=300)
    assert p.returncode == 2, p.stderr
    assert p.stderr.count("\n") == 1 and p.stderr.startswith("wcopt: error: ")
    assert "is not a wcopt evaluation store (not an SQLite database)" in p.stderr
