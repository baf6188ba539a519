"""Tests of wcopt.store: exactness, replay lookups, refusals, kill -9, locking."""

import hashlib
import json
import math
import os
import random
import signal
import sqlite3
import struct
import subprocess
import sys
import textwrap
import threading
from pathlib import Path
import time

import numpy as np
import pytest

from wcopt import __version__
from wcopt.errors import SpecError
from wcopt.search import Run, SubproblemResult
from wcopt.store import (SCHEMA_VERSION, EvaluationRecord, EvaluationStore, decode_float,
                         encode_float, point_key)

HASH = "a1b2c3d4e5f6" + "0" * 52
OTHER = "ffeeddccbbaa" + "1" * 52


def bits(v: float) -> int:
    return struct.unpack("<Q", struct.pack("<d", v))[0]


def from_bits(b: int) -> float:
    return struct.unpack("<d", struct.pack("<Q", b))[0]


def same_bits(a, b) -> bool:
    """Same structure (dict keys in order, lengths) and identical float bits."""
    if isinstance(a, dict):
        return isinstance(b, dict) and list(a) == list(b) and all(same_bits(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple, np.ndarray)):
        return isinstance(b, (list, tuple)) and len(a) == len(b) and all(same_bits(u, v) for u, v in zip(a, b))
    if isinstance(a, (int, np.integer)):
        return type(b) is int and b == a
    return type(b) is float and bits(float(a)) == bits(b)


NASTY = [0.0, -0.0, 5e-324, -5e-324, 2.2250738585072014e-308 / 3, 1.7976931348623157e308, 0.1, 1 / 3,
         math.inf, -math.inf, math.nan, from_bits(0xFFF8000000000000), from_bits(0x7FF0000000000001),
         from_bits(0x7FF8DEADBEEF0001)]


@pytest.fixture
def path(tmp_path):
    return tmp_path / "store.sqlite"


def digest(p) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


# --------------------------------------------------------------------------- exactness

def test_float_codec_is_bit_exact():
    for v in NASTY:
        text = encode_float(v)
        assert bits(decode_float(text)) == bits(v), (v, text)
        assert decode_float(text) == v or (math.isnan(v) and math.isnan(decode_float(text)))
    assert encode_float(math.nan) == "nan" and encode_float(-0.0) == "-0x0.0p+0"
    assert encode_float(np.float32(0.1)) == float(np.float32(0.1)).hex()
    with pytest.raises(TypeError):
        encode_float(True)
    with pytest.raises(TypeError):
        encode_float("1.0")
    for text in ("nan:0", "nan:3ff0000000000000", "nan:7ff0000000000000"):   # the bits of 0, 1 and inf
        with pytest.raises(ValueError, match="not a stored float"):
            decode_float(text)


def test_x_and_values_round_trip_bit_exactly(path):
    x = list(NASTY)
    values = {"sup_theta": NASTY[:7], "window_min": np.array(NASTY[7:]), "detect_time_s": math.nan,
              "nested": {"a": [[1.0, -0.0], [math.inf]], "grid": np.array([[0.5, -0.0], [5e-324, 2.0]])},
              "stall": 3, "steps": np.int64(2**62 + 1), "big": 2**80, "f32": np.float32(0.1)}
    as_tuple = [0.5, -0.0, math.nan, 5e-324]
    with EvaluationStore.open(path, HASH, "t") as store:
        store.record("r3/cell0/doublet/fs1", x, values, seed=2**64 - 1, wall_time_s=0.25,
                     extra={"optimizer": "DIRECT-L", "nfev": 3, "note": -0.0})
        store.record("r3/cell0/doublet/fs1", np.array(x[:3]), as_tuple, seed=-4, wall_time_s=0.0)
        assert same_bits(values, store.lookup("r3/cell0/doublet/fs1", x))
    with EvaluationStore.open(path, HASH) as store:  # fresh process view: from disk
        first, second = store.evaluations()
        assert same_bits(x, first.x) and isinstance(first.x, tuple)
        assert same_bits(values, first.values)
        assert first.seed == 2**64 - 1 and first.wall_time_s == 0.25
        assert first.extra == {"optimizer": "DIRECT-L", "nfev": 3, "note": -0.0}
        assert bits(first.extra["note"]) == bits(-0.0)
        assert same_bits(x[:3], second.x) and same_bits(as_tuple, second.values)
        assert type(second.values) is list and type(first.values["sup_theta"]) is list  # like tolist()
        assert first.values["stall"] == 3 and first.values["steps"] == 2**62 + 1 and first.values["big"] == 2**80
        assert first.values["nested"]["grid"] == [[0.5, -0.0], [5e-324, 2.0]]
        fresh = {"sup": np.array([1.5, 2.5]).tolist(), "stall": 0}
        store.record("replay", [1.0], fresh, seed=1, wall_time_s=0.1)
        assert store.lookup("replay", [1.0]) == fresh  # a replayed value equals the fresh one
        assert second.seed == -4 and second.extra == {}
        assert same_bits(values, store.lookup("r3/cell0/doublet/fs1", tuple(x)))
        assert same_bits(as_tuple, store.lookup("r3/cell0/doublet/fs1", np.array(x[:3])))
        # strict-JSON form of a record, and back, bit for bit
        d = json.loads(json.dumps(first.to_dict(), allow_nan=False))
        again = EvaluationRecord.from_dict(d)
        assert same_bits(first.x, again.x) and same_bits(first.values, again.values)
        assert (again.seed, again.row_id, again.extra) == (first.seed, first.row_id, first.extra)


def test_point_key_distinguishes_bits():
    assert point_key([0.0]) != point_key([-0.0])
    assert point_key([1.0]) != point_key([math.nextafter(1.0, 2.0)])
    assert point_key(np.array([0.25, 3.0])) == point_key((0.25, 3)) == point_key([np.float32(0.25), 3.0])
    assert point_key([]) == "[]"
    for bad in ([[1.0, 2.0]], "12", [None], np.zeros((2, 2))):
        with pytest.raises(TypeError):
            point_key(bad)


# --------------------------------------------------------------------------- queries

def test_lookup_hit_and_miss(path):
    with EvaluationStore.open(path, HASH) as store:
        store.record("sp1", [0.1, 0.2], {"v": 1.0}, seed=1, wall_time_s=0.1)
        store.record("sp1", [0.1, 0.2], {"v": 2.0}, seed=2, wall_time_s=0.1)  # same point again
        store.record("sp2", [], {"v": 3.0}, seed=1, wall_time_s=0.1)
        assert store.lookup("sp1", [0.1, 0.2]) == {"v": 1.0}  # the first commit answers
        assert store.lookup("sp1", np.array([0.1, 0.2])) == {"v": 1.0}
        assert store.lookup("sp1", [0.1, 0.2], seed=2) == {"v": 2.0}
        assert store.lookup("sp1", [0.1, 0.2], seed=3) is None
        assert store.lookup("sp2", []) == {"v": 3.0}
        assert store.lookup("sp2", [0.1, 0.2]) is None  # other subproblem
        assert store.lookup("sp1", [0.1]) is None
        assert store.lookup("sp1", [0.1, math.nextafter(0.2, 1.0)]) is None  # one ulp away
        assert store.lookup("sp1", [0.1, 0.2, 0.0]) is None
        assert store.lookup("nope", [0.1, 0.2]) is None


def test_insertion_order_and_count(path):
    rng = random.Random(3)
    expected = []
    with EvaluationStore.open(path, HASH) as store:
        assert store.count() == 0 and store.evaluations() == []
        for i in range(60):
            sid = f"sp{rng.randrange(4)}"
            x = [rng.uniform(-1, 1) for _ in range(3)]
            if i % 3:
                store.record(sid, x, [float(i)], seed=i, wall_time_s=0.001 * i)
            else:
                store.record_many([{"family_id": sid, "x": x, "values": [float(i)], "seed": i,
                                    "wall_time_s": 0.001 * i}])
            expected.append((sid, tuple(x), i))
        store.record_many([("sp9", [1.0], [100.0], 100, 0.5), ("sp9", [2.0], [101.0], 101, 0.5, {"k": 1})])
        expected += [("sp9", (1.0,), 100), ("sp9", (2.0,), 101)]
        got = store.evaluations()
        assert [(e.family_id, e.x, e.seed) for e in got] == expected
        assert [e.row_id for e in got] == sorted(e.row_id for e in got)
        assert len({e.row_id for e in got}) == len(got)
        assert store.count() == len(expected)
        for sid in ("sp0", "sp1", "sp2", "sp3", "sp9", "none"):
            mine = [e for e in expected if e[0] == sid]
            assert store.count(sid) == len(mine)
            assert [(e.family_id, e.x, e.seed) for e in store.evaluations(sid)] == mine
        # a bad row anywhere in a batch: nothing of the batch is written
        with pytest.raises(ValueError, match="row 1"):
            store.record_many([("sp9", [3.0], [1.0], 1, 0.1), ("sp9", [4.0], [1.0], 1, -1.0)])
        assert store.count() == len(expected)
        store.record_many([])
        assert store.count() == len(expected)


@pytest.mark.parametrize("kwargs, exc", [
    (dict(family_id=""), ValueError),
    (dict(family_id=3), ValueError),
    (dict(x=[[1.0]]), TypeError),
    (dict(x="ab"), TypeError),
    (dict(values="1.0"), TypeError),
    (dict(values={1: 1.0}), TypeError),
    (dict(values={"a": None}), TypeError),
    (dict(values={"a": True}), TypeError),
    (dict(seed=True), TypeError),
    (dict(seed=1.5), TypeError),
    (dict(wall_time_s=-0.1), ValueError),
    (dict(wall_time_s=math.nan), ValueError),
    (dict(extra={"f": object()}), TypeError),
    (dict(extra=[1]), TypeError),
])
def test_bad_arguments_write_nothing(path, kwargs, exc):
    args = dict(family_id="sp", x=[1.0], values={"a": 1.0}, seed=1, wall_time_s=0.1)
    args.update(kwargs)
    with EvaluationStore.open(path, HASH) as store:
        with pytest.raises(exc):
            store.record(**args)
        assert store.count() == 0


def _result(fun: float = -1.25, x=(0.5, -0.0)) -> SubproblemResult:
    runs = (Run(0, "direct-l", fun, 40, ((1, 0.0), (40, fun))), Run(1, "crs2", fun, 40))
    return SubproblemResult(fun, tuple(x), 40, 0, "direct-l", ((1, 0.0), (40, fun)), runs, 1e-3)


def test_mark_done_is_idempotent(path):
    result = _result()
    with EvaluationStore.open(path, HASH) as store:
        assert store.done() == {}
        store.mark_done("sp2", result)
        store.mark_done("sp2", _result())  # again, equal: no-op
        store.mark_done("sp1", _result(math.inf, ()))
        assert list(store.done()) == ["sp2", "sp1"]
        with pytest.raises(ValueError, match="already done"):
            store.mark_done("sp2", _result(-1.0))
        with pytest.raises(TypeError, match="SubproblemResult"):
            store.mark_done("sp3", result.to_dict())      # a dict is not a result
    with EvaluationStore.open(path, HASH, read_only=True) as store:
        done = store.done()
        assert done["sp2"] == result and done["sp1"] == _result(math.inf, ())
        assert isinstance(done["sp2"], SubproblemResult) and bits(done["sp2"].x[1]) == bits(-0.0)


@pytest.mark.parametrize("text", ["{}", "[1, 2]", '{"fun": null}', '{"fun": 1.0, "x": "ab"}'])
def test_a_done_result_of_the_wrong_shape_is_one_line(path, text):
    """A hand-edited done table: ``done()`` decodes SubproblemResults or says which one is malformed."""
    with EvaluationStore.open(path, HASH) as store:
        store.mark_done("sp0", _result())
    c = sqlite3.connect(path, isolation_level=None)
    c.execute("UPDATE done SET result_json = ? WHERE subproblem_id = 'sp0'", (text,))
    c.close()
    with EvaluationStore.open(path, HASH, read_only=True) as store:
        with pytest.raises(SpecError) as err:
            store.done()
    msg = str(err.value)
    assert "\n" not in msg and msg.startswith(f"{path}: the result of finished subproblem 'sp0' is malformed"), msg


# --------------------------------------------------------------------------- header and refusals

def test_header_and_atomic_creation(path):
    with EvaluationStore.open(path, HASH, "paper") as store:
        h = store.header
        assert (h.schema_version, h.campaign_hash, h.campaign_name, h.wcopt_version) == (
            SCHEMA_VERSION, HASH, "paper", __version__)
        assert h.created_utc.endswith("+00:00")
        assert "writer" in repr(store) and HASH[:12] in repr(store)
        assert not [p for p in path.parent.iterdir() if ".creating-" in p.name]
    with EvaluationStore.open(path, HASH, "renamed") as store:  # the name is informational
        assert store.header == h
    raw = sqlite3.connect(path)
    assert raw.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    raw.close()


def test_hash_mismatch_is_refused_with_advice(path):
    EvaluationStore.open(path, HASH).close()
    before = digest(path)
    for ro in (False, True):
        with pytest.raises(SpecError) as err:
            EvaluationStore.open(path, OTHER, read_only=ro)
        msg = str(err.value)
        assert str(path) in msg and HASH[:12] in msg and OTHER[:12] in msg
        assert HASH[:13] not in msg and OTHER[:13] not in msg
        assert "another output folder" in msg and "delete the store" in msg
    assert digest(path) == before
    with EvaluationStore.open(path, None, read_only=True) as store:  # inspection: any campaign
        assert store.campaign_hash == HASH
    with pytest.raises(ValueError):
        EvaluationStore.open(path, None)


def test_missing_store(path):
    with pytest.raises(SpecError, match="no evaluation store"):
        EvaluationStore.open(path, HASH, create=False)
    with pytest.raises(SpecError, match="no evaluation store"):
        EvaluationStore.open(path, HASH, read_only=True)
    assert not path.exists()
    with pytest.raises(SpecError, match="does not exist"):
        EvaluationStore.open(path.parent / "no" / "store.sqlite", HASH)


def _filled_store(path, n=400):
    with EvaluationStore.open(path, HASH) as store:
        store.record_many((f"sp{i % 7}", [i * 0.5, -i * 1e-3], {"sup": [float(i)] * 7, "wmin": [0.1] * 7},
                           i, 0.01) for i in range(n))
    return path.read_bytes()


def _make_bad(kind, p):
    if kind == "garbage":
        p.write_bytes(random.Random(0).randbytes(10_000))
    elif kind == "empty":
        p.write_bytes(b"")
    elif kind == "text":
        p.write_text("name: not a store\n")
    elif kind == "short-sqlite-magic":
        p.write_bytes(b"SQLite format 3\x00" + b"\x00" * 20)
    elif kind == "foreign-sqlite":
        c = sqlite3.connect(p)
        c.execute("CREATE TABLE t (a)")
        c.execute("INSERT INTO t VALUES (1)")
        c.commit()
        c.close()
    elif kind == "no-header":
        c = sqlite3.connect(p)
        c.execute(f"PRAGMA application_id={0x77636F70}")
        c.execute("CREATE TABLE evaluations (a)")
        c.commit()
        c.close()
    else:
        data = _filled_store(p)
        if kind == "truncated":
            p.write_bytes(data[: len(data) // 2])
        elif kind == "truncated-odd":
            p.write_bytes(data[:5000])
        elif kind == "corrupted":
            mid = len(data) // 2
            p.write_bytes(data[:mid] + b"\xa5" * 3000 + data[mid + 3000:])
        elif kind == "schema-version":
            c = sqlite3.connect(p)
            c.execute("UPDATE header SET value = '99' WHERE key = 'schema_version'")
            c.commit()
            c.close()
        else:
            raise AssertionError(kind)
    for side in ("-wal", "-shm"):  # only the file itself is under test
        p.with_name(p.name + side).unlink(missing_ok=True)


BAD = ["garbage", "empty", "text", "short-sqlite-magic", "foreign-sqlite", "no-header", "truncated",
       "truncated-odd", "corrupted", "schema-version"]


@pytest.mark.parametrize("kind", BAD)
def test_invalid_file_is_refused_and_left_unchanged(tmp_path, kind):
    p = tmp_path / "store.sqlite"
    _make_bad(kind, p)
    before = digest(p)
    for ro in (False, True, False):
        with pytest.raises(SpecError) as err:
            EvaluationStore.open(p, HASH, read_only=ro)
        msg = str(err.value)
        assert str(p) in msg and "\n" not in msg
        assert digest(p) == before, "the refused file was modified"
    if kind == "schema-version":
        assert "schema version 99" in msg


def test_directory_is_refused(tmp_path):
    (tmp_path / "store.sqlite").mkdir()
    with pytest.raises(SpecError, match="not a regular file"):
        EvaluationStore.open(tmp_path / "store.sqlite", HASH)


def test_read_only_and_closed_store(path):
    EvaluationStore.open(path, HASH).close()
    with EvaluationStore.open(path, HASH, read_only=True) as store:
        assert store.read_only
        with pytest.raises(ValueError, match="read-only"):
            store.record("sp", [1.0], [1.0], 1, 0.1)
        with pytest.raises(ValueError, match="read-only"):
            store.mark_done("sp", _result())
    assert store.closed
    store.close()  # idempotent
    with pytest.raises(ValueError, match="closed"):
        store.count()


# --------------------------------------------------------------------------- processes

CHILD = textwrap.dedent("""
    import sys, time
    from wcopt.store import EvaluationStore
    path, digest, mode, batch = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4])
    store = EvaluationStore.open(path, digest)
    i = store.count()
    print("ready", i, flush=True)
    if mode == "hold":
        while True:
            time.sleep(1)
    if mode == "fork":  # a forked worker must neither use the store nor keep it locked
        import os
        pid = os.fork()
        if pid == 0:
            try:
                store.count()
                os._exit(3)
            except ValueError:
                pass
            print("forked", os.getpid(), flush=True)
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, 1)  # let the test see EOF when the parent dies
            os.dup2(devnull, 2)
            while True:
                time.sleep(1)
        while True:
            time.sleep(1)
    while True:
        rows = [("sp%d" % (k % 3), [k * 1e-3, -0.0, 5e-324], {"i": float(k), "sup": [k * 0.1] * 7,
                 "nan": float("nan")}, k, 1e-4 * k, {"k": k}) for k in range(i, i + batch)]
        if batch == 1:
            store.record(*rows[0])
        else:
            store.record_many(rows)
        i += batch
        print(i, flush=True)
        if mode == "slow":
            time.sleep(0.01)
""")


class Child:
    """A child process running CHILD; its stdout lines are collected by a thread."""

    def __init__(self, tmp_path, path, mode="run", batch=1):
        script = tmp_path / "child.py"
        script.write_text(CHILD)
        self.proc = subprocess.Popen([sys.executable, str(script), str(path), HASH, mode, str(batch)],
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        self.lines: list[str] = []
        self.ready = threading.Event()
        self.thread = threading.Thread(target=self._read, daemon=True)
        self.thread.start()
        if not self.ready.wait(20):
            self.proc.kill()
            raise AssertionError("child did not start: " + self.proc.stderr.read())

    def _read(self):
        for line in self.proc.stdout:
            self.lines.append(line.strip())
            if line.startswith("ready"):
                self.ready.set()

    def wait_for(self, predicate, what, timeout_s=20.0):
        deadline = time.monotonic() + timeout_s
        while not predicate(self.lines):
            if time.monotonic() > deadline or self.proc.poll() is not None:
                self.proc.kill()
                raise AssertionError(f"child: no {what}: {self.lines} {self.proc.stderr.read()}")
            time.sleep(0.005)

    def committed(self) -> int:
        """Number of rows the child reported as committed (start + its own)."""
        numbers = [int(s) for s in self.lines if s and not s.startswith("ready")]
        return numbers[-1] if numbers else int(self.lines[0].split()[1])

    def kill(self):
        self.proc.send_signal(signal.SIGKILL)
        self.proc.wait(10)
        self.thread.join(10)
        assert self.proc.returncode == -signal.SIGKILL


def _check_rows(store, n_min, start, batch):
    rows = store.evaluations()
    n = len(rows)
    assert n >= n_min, f"{n_min} evaluations reported committed, {n} in the store"
    assert (n - start) % batch == 0, "a batch was partly committed"
    for k, e in enumerate(rows):  # every row whole, in order, exact
        assert e.family_id == f"sp{k % 3}" and e.seed == k and e.extra == {"k": k}
        assert same_bits((k * 1e-3, -0.0, 5e-324), e.x)
        assert e.values["i"] == float(k) and e.values["sup"] == [k * 0.1] * 7
        assert math.isnan(e.values["nan"]) and e.wall_time_s == 1e-4 * k
    last = rows[-1]
    assert same_bits(last.values, store.lookup(last.family_id, last.x))
    return n


def test_kill9_keeps_every_committed_evaluation(tmp_path, path):
    rng = random.Random(20240607)
    total = 0
    for round_ in range(6):
        batch = 1 if round_ % 2 == 0 else 5
        child = Child(tmp_path, path, batch=batch)
        assert int(child.lines[0].split()[1]) == total  # resumes where the last one was killed
        child.wait_for(lambda lines: len(lines) > 1, "first commit")
        time.sleep(rng.uniform(0.0, 0.3))
        child.kill()
        reported = child.committed()
        assert reported > total, "the child made no progress before the kill"
        # a reader first (it must cope with the dead writer's log), then a writer
        with EvaluationStore.open(path, HASH, read_only=True) as reader:
            n = _check_rows(reader, reported, total, batch)
        with EvaluationStore.open(path, HASH) as store:  # the killed writer's lock is gone
            assert store.count() == n
        raw = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
        assert raw.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
        assert raw.execute("SELECT count(*) FROM evaluations WHERE values_json IS NULL OR x_key IS NULL"
                           " OR seed IS NULL OR extra_json IS NULL").fetchone()[0] == 0
        raw.close()
        total = n
    with EvaluationStore.open(path, HASH) as store:  # still appends
        store.record("sp0", [9.0], {"i": -1.0}, seed=1, wall_time_s=0.0)
        assert store.count() == total + 1
        assert store.lookup("sp0", [9.0]) == {"i": -1.0}


def test_second_writer_is_refused(tmp_path, path):
    store = EvaluationStore.open(path, HASH)
    with pytest.raises(SpecError, match=rf"in use by another wcopt process \(pid {os.getpid()}\)"):
        EvaluationStore.open(path, HASH)
    with EvaluationStore.open(path, HASH, read_only=True) as reader:  # readers are welcome
        assert reader.count() == 0
    store.close()
    with EvaluationStore.open(path, HASH) as store:  # released by close()
        pass
    with EvaluationStore.open(path, HASH):  # and by the context manager
        pass


def test_lock_of_a_killed_writer_does_not_block(tmp_path, path):
    child = Child(tmp_path, path, mode="hold")
    with pytest.raises(SpecError) as err:
        EvaluationStore.open(path, HASH)
    assert f"in use by another wcopt process (pid {child.proc.pid})" in str(err.value)
    child.kill()
    with EvaluationStore.open(path, HASH) as store:
        store.record("sp", [1.0], [1.0], 1, 0.1)
    assert path.with_name(path.name + ".lock").exists()  # a stale lock file blocks nobody


def test_reader_sees_rows_committed_by_a_running_writer(tmp_path, path):
    EvaluationStore.open(path, HASH).close()
    reader = EvaluationStore.open(path, HASH, read_only=True)  # opened before the writer starts
    child = Child(tmp_path, path, mode="slow")
    try:
        seen = []
        child.wait_for(lambda lines: len(lines) > 1, "first commit")
        deadline = time.monotonic() + 120     # a starved child or a slow fsync only takes longer
        while not (len(seen) >= 4 and seen[-1] > seen[0]) and time.monotonic() < deadline:
            reported = child.committed()
            if reported > 0:
                n = reader.count()
                assert n >= reported
                seen.append(n)
                rows = reader.evaluations()
                assert len(rows) >= n and [e.seed for e in rows] == list(range(len(rows)))
                with EvaluationStore.open(path, HASH, read_only=True) as late:  # a reader opened now
                    assert late.count() >= reported
            time.sleep(0.05)
        assert len(seen) >= 4 and seen == sorted(seen) and seen[-1] > seen[0]
    finally:
        child.kill()
        reader.close()


def test_forked_child_neither_uses_nor_holds_the_store(tmp_path, path):
    parent = Child(tmp_path, path, mode="fork")
    parent.wait_for(lambda lines: any(s.startswith("forked") for s in lines), "forked child")
    child_pid = int(next(s for s in parent.lines if s.startswith("forked")).split()[1])
    try:
        with pytest.raises(SpecError, match=f"pid {parent.proc.pid}"):
            EvaluationStore.open(path, HASH)
        parent.kill()
        with EvaluationStore.open(path, HASH) as store:  # the live forked child does not block
            store.record("sp", [1.0], [1.0], 1, 0.1)
    finally:
        os.kill(child_pid, signal.SIGKILL)


# --------------------------------------------------------------------------- a store is only data

PLANTED = {
    "trigger": "CREATE TRIGGER rewrite AFTER INSERT ON evaluations BEGIN "
               "UPDATE evaluations SET values_json = '{}' WHERE id = new.id; END",
    "trigger-on-done": "CREATE TRIGGER t2 BEFORE INSERT ON done BEGIN SELECT 1; END",
    "view": "CREATE VIEW v AS SELECT * FROM evaluations",
    "index": "CREATE INDEX extra_idx ON evaluations (seed)",
    "table": "CREATE TABLE notes (a TEXT)",
    "redefined": None,      # evaluations re-created with another definition (same name)
    "dropped-index": "DROP INDEX evaluations_point",
}


def _plant(path, kind):
    c = sqlite3.connect(path)
    if kind == "redefined":
        c.executescript("ALTER TABLE evaluations ADD COLUMN planted TEXT DEFAULT 'x';")
    else:
        c.execute(PLANTED[kind])
    c.commit()
    c.close()


@pytest.mark.parametrize("kind", sorted(PLANTED))
def test_a_schema_other_than_wcopts_is_refused_before_any_row_is_touched(path, kind):
    """A planted trigger (it would fire on every insert of a resumed run) or any other schema object."""
    _filled_store(path, n=20)
    _plant(path, kind)
    for side in ("-wal", "-shm"):
        path.with_name(path.name + side).unlink(missing_ok=True)
    before = digest(path)
    for ro in (False, True):
        with pytest.raises(SpecError) as err:
            EvaluationStore.open(path, HASH, read_only=ro)
        msg = str(err.value)
        assert "\n" not in msg and str(path) in msg and "schema" in msg, msg
        assert digest(path) == before
    if kind in ("trigger", "view", "index", "table"):
        assert "never creates" in msg
    c = sqlite3.connect(path)
    rows = c.execute("SELECT values_json FROM evaluations").fetchall()
    c.close()
    assert all(r[0] != "{}" for r in rows), "the trigger fired"


def test_a_store_made_by_wcopt_has_exactly_the_expected_schema(path):
    """The reference schema is read from SQLite, not written by hand: a real store matches it."""
    from wcopt.store import _expected_schema
    _filled_store(path, n=3)
    c = sqlite3.connect(path)
    got = set(c.execute("SELECT type, name, tbl_name, sql FROM sqlite_master"))
    c.close()
    assert got == set(_expected_schema())
    assert {r[0] for r in got} == {"table", "index"}        # no trigger, no view


def test_connections_do_not_trust_the_schema(path):
    EvaluationStore.open(path, HASH).close()
    with EvaluationStore.open(path, HASH) as store:
        conn = store._open_conn()
        assert conn.execute("PRAGMA trusted_schema").fetchone()[0] == 0


@pytest.mark.parametrize("suffix", ["", "-wal", "-shm", "-journal"])
@pytest.mark.parametrize("kind", ["hard link", "FIFO"])
def test_a_store_file_that_is_a_hard_link_or_a_fifo_is_refused_untouched(tmp_path, path, suffix, kind):
    """SQLite would write through a second name of another file, or block on a FIFO: one line, before it opens."""
    _filled_store(path, n=5)
    target = Path(f"{path}{suffix}")
    outside = tmp_path / "outside"
    if kind == "hard link":
        if suffix:
            outside.write_bytes(b"not yours")
        else:
            os.replace(path, outside)
        os.link(outside, target)
    else:
        if not suffix:
            path.unlink()
        os.mkfifo(target)
    before = outside.read_bytes() if outside.exists() else None
    for ro in (False, True):
        with pytest.raises(SpecError) as err:
            EvaluationStore.open(path, HASH, read_only=ro)
        msg = str(err.value)
        assert "\n" not in msg and str(target) in msg and kind in msg, msg
    if before is not None:
        assert outside.read_bytes() == before


def _hot_journal(path):
    """A store switched to a rollback journal, with a writer killed mid-transaction: a hot ``-journal``."""
    c = sqlite3.connect(path, isolation_level=None)
    c.execute("PRAGMA journal_mode=DELETE")
    c.close()
    code = textwrap.dedent(f"""
        import os, sqlite3
        c = sqlite3.connect({str(path)!r}, isolation_level=None)
        c.execute("PRAGMA cache_size=1")
        c.execute("BEGIN")
        c.execute("UPDATE evaluations SET values_json = '[]'")
        os._exit(0)
    """)
    subprocess.run([sys.executable, "-c", code], check=True)


@pytest.mark.parametrize("kind", ["hot", "garbage"])
def test_a_rollback_journal_next_to_the_store_is_refused_before_sqlite_plays_it_back(path, kind):
    """wcopt's stores keep a WAL: a planted ``-journal`` would be copied into the store at its first read."""
    _filled_store(path, n=20)
    journal = Path(f"{path}-journal")
    if kind == "hot":
        _hot_journal(path)
    else:
        journal.write_bytes(b"\xd9\xd5\x05\xf9\x20\xa1\x63\xd7" + random.Random(1).randbytes(4096))
    assert journal.stat().st_size > 0
    before, planted = digest(path), journal.read_bytes()
    for ro in (False, True):
        with pytest.raises(SpecError) as err:
            EvaluationStore.open(path, HASH, read_only=ro)
        msg = str(err.value)
        assert "\n" not in msg and str(journal) in msg and "rollback journal" in msg, msg
        assert digest(path) == before and journal.read_bytes() == planted
    journal.unlink()
    with EvaluationStore.open(path, HASH, read_only=True) as store:    # the store itself is fine
        assert store.count() == 20


@pytest.mark.parametrize("column, value", [
    ("values_json", "[" * 200_000 + "]" * 200_000),
    ("extra_json", '{"a":' * 100_000 + "1" + "}" * 100_000),
    ("x_key", "[" * 200_000 + "]" * 200_000),
    ("result_json", "[" * 200_000 + "]" * 200_000),
])
def test_json_nested_too_deep_for_the_parser_is_one_line_not_a_recursion_error(path, column, value):
    """A hand-edited row whose JSON nests deeper than Python's parser goes: a corrupt store, in one line."""
    _filled_store(path, n=5)
    with EvaluationStore.open(path, HASH) as store:
        store.mark_done("sp0", _result())
    c = sqlite3.connect(path, isolation_level=None)
    table = "done" if column == "result_json" else "evaluations"
    c.execute(f"UPDATE {table} SET {column} = ? WHERE rowid = 1", (value,))
    c.close()
    with EvaluationStore.open(path, HASH, read_only=True) as store:
        with pytest.raises(SpecError) as err:
            store.done() if table == "done" else store.evaluations()
        msg = str(err.value)
        assert "\n" not in msg and str(path) in msg and "corrupt" in msg, msg
        if column == "values_json":
            with pytest.raises(SpecError, match="corrupt"):
                store.lookup("sp0", [0.0, 0.0])


def test_a_schema_change_held_in_the_wal_is_refused_and_neither_file_is_changed(tmp_path, path):
    """A trigger committed to ``-wal`` only (never checkpointed): refused by a writer too, and its WAL not merged."""
    import shutil
    _filled_store(path, n=20)
    work = tmp_path / "work"
    work.mkdir()
    shutil.copy(path, work / path.name)
    c = sqlite3.connect(work / path.name, isolation_level=None)
    c.execute("PRAGMA wal_autocheckpoint=0")
    c.execute(PLANTED["trigger"])
    for suffix in ("", "-wal"):        # copied while the planting connection is open: the trigger is in -wal only
        shutil.copy(f"{work / path.name}{suffix}", f"{path}{suffix}")
    c.close()
    Path(f"{path}-shm").unlink(missing_ok=True)
    wal = Path(f"{path}-wal")
    assert wal.stat().st_size > 0
    before = digest(path), digest(wal)
    for ro in (True, False):
        with pytest.raises(SpecError, match="never creates") as err:
            EvaluationStore.open(path, HASH, read_only=ro)
        assert str(path) in str(err.value) and "\n" not in str(err.value)
        assert (digest(path), digest(wal)) == before


def test_a_write_ahead_log_left_without_its_store_is_not_replayed_into_a_new_one(tmp_path, path):
    """The store deleted by hand (or a -wal planted in an empty folder): its rows must not appear in a new store."""
    import shutil
    _filled_store(path, n=3)
    c = sqlite3.connect(path, isolation_level=None)
    c.execute("PRAGMA wal_autocheckpoint=0")
    c.execute("INSERT INTO evaluations (family_id, x_key, values_json, seed, wall_time_s, extra_json) "
              "VALUES ('planted', '[]', '[]', '1', 0, '{}')")
    shutil.copy(f"{path}-wal", tmp_path / "saved")
    c.close()
    for suffix in ("", "-wal", "-shm"):
        Path(f"{path}{suffix}").unlink(missing_ok=True)
    wal = Path(f"{path}-wal")
    shutil.copy(tmp_path / "saved", wal)
    with pytest.raises(SpecError) as err:
        EvaluationStore.open(path, "cd" * 32, "another")
    msg = str(err.value)
    assert "\n" not in msg and msg.startswith(f"{wal}: a write-ahead log without its store"), msg
    assert not path.exists() and wal.read_bytes() == (tmp_path / "saved").read_bytes()
    wal.write_bytes(b"")                  # an empty log (what a clean close leaves) holds nothing to replay
    with EvaluationStore.open(path, "cd" * 32, "another") as store:
        assert store.count() == 0


# --------------------------------------------------------------------------- schema version 1 (before family_id)

#: The tables of a version-1 store, as wcopt wrote them before the family column was named for what it holds.
_SCHEMA_1 = """
CREATE TABLE header (
    key   TEXT PRIMARY KEY,
    value TEXT NOT NULL
) WITHOUT ROWID;
CREATE TABLE evaluations (
    id            INTEGER PRIMARY KEY,
    subproblem_id TEXT NOT NULL,
    x_key         TEXT NOT NULL,
    values_json   TEXT NOT NULL,
    seed          TEXT NOT NULL,
    wall_time_s   REAL NOT NULL,
    extra_json    TEXT NOT NULL
);
CREATE INDEX evaluations_point ON evaluations (subproblem_id, x_key);
CREATE TABLE done (
    subproblem_id TEXT PRIMARY KEY,
    result_json   TEXT NOT NULL
);
"""


def _version_1_store(path, n=30):
    """A store as wcopt wrote it with schema version 1: WAL, its application id, its header, n rows, one done."""
    from wcopt.store import _encode_row
    c = sqlite3.connect(path, isolation_level=None)
    c.execute("PRAGMA journal_mode=WAL")
    c.execute("PRAGMA application_id=2003005296")
    c.executescript(_SCHEMA_1)
    c.executemany("INSERT INTO header (key, value) VALUES (?, ?)", [
        ("schema_version", "1"), ("campaign_hash", HASH), ("campaign_name", "old"), ("wcopt_version", "0.9"),
        ("created_utc", "2024-01-01T00:00:00+00:00")])
    rows = [_encode_row(f"fam{i % 3}", [i * 0.5, -0.0], {"sup": [float(i), math.nan]}, i, 0.01) for i in range(n)]
    c.executemany("INSERT INTO evaluations (subproblem_id, x_key, values_json, seed, wall_time_s, extra_json)"
                  " VALUES (?, ?, ?, ?, ?, ?)", rows)
    c.execute("INSERT INTO done (subproblem_id, result_json) VALUES (?, ?)",
              ("fam0/r1:false", json.dumps(_result().to_dict(), sort_keys=True, separators=(",", ":"))))
    c.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    c.close()


def _contents(store) -> list:
    return [(e.family_id, e.x, json.dumps(e.values), e.seed, e.row_id) for e in store.evaluations()]


def test_a_version_1_store_is_read_as_it_is_and_upgraded_by_a_writer(path):
    """Schema 2 renames the family column: a reader reads version 1 unchanged, a writer upgrades it in place."""
    assert SCHEMA_VERSION == 2
    _version_1_store(path)
    before = digest(path)
    with EvaluationStore.open(path, HASH, read_only=True) as store:
        assert store.header.schema_version == 1 and store.upgrade_note == ""
        old = _contents(store)
        assert len(old) == 30 and store.count("fam1") == 10 and len(store.evaluations("fam2")) == 10
        assert store.lookup("fam1", [0.5, -0.0]) is not None and list(store.done()) == ["fam0/r1:false"]
    assert digest(path) == before, "a reader changed a version-1 store"
    with EvaluationStore.open(path, HASH) as store:
        note = store.upgrade_note
        assert str(path) in note and "from version 1 to 2" in note and "\n" not in note, note
        assert store.header.schema_version == 2 and _contents(store) == old
        assert store.done()["fam0/r1:false"] == _result()
        store.record("fam1", [99.0, 1.0], {"sup": [1.0, 2.0]}, 5, 0.0)
        assert store.count("fam1") == 11
    with EvaluationStore.open(path, HASH) as store:    # upgraded once
        assert store.upgrade_note == "" and store.header.schema_version == 2
    new = path.with_name("new.sqlite")
    EvaluationStore.open(new, HASH).close()
    schema = "SELECT type, name, tbl_name, sql FROM sqlite_master ORDER BY name"
    with sqlite3.connect(path) as a, sqlite3.connect(new) as b:
        assert a.execute(schema).fetchall() == b.execute(schema).fetchall()   # the same schema as a new store


def test_a_version_1_store_of_another_campaign_is_refused_before_it_is_upgraded(path):
    _version_1_store(path)
    before = digest(path)
    with pytest.raises(SpecError, match="belongs to another campaign"):
        EvaluationStore.open(path, OTHER)
    assert digest(path) == before
