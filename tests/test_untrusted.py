"""wcopt.untrusted: hostile files become one line naming the file (and line), never a traceback."""

import subprocess
import sys

import pytest

from wcopt.errors import SpecError
from wcopt.untrusted import MAX_DEPTH, load_json, load_yaml, printable, read_text

from tests.conftest import DATA, ROOT


@pytest.mark.parametrize("content,needle", [
    (bytes(range(256)) * 4, "binary data"),
    ("name: caf\xe9\n".encode("latin-1"), "not UTF-8 text"),
    (b"[" * 100000 + b"]" * 100000, "nested more than"),
    (b"a: 1\nb: 2\na: 3\n", "duplicate key 'a' (first at line 1)"),
    (b"a: [1, 2\n", "invalid YAML"),
    (b"a: !!python/object/apply:os.system ['echo hi']\n", "invalid YAML"),
])
def test_hostile_yaml_is_one_line(tmp_path, content, needle):
    p = tmp_path / "x.yaml"
    p.write_bytes(content)
    with pytest.raises(SpecError) as e:
        load_yaml(p, "campaign")
    msg = str(e.value)
    assert needle in msg and msg.startswith(str(p)) and len(msg.splitlines()) == 1


def test_duplicate_keys_name_their_line(tmp_path):
    p = tmp_path / "d.yaml"
    p.write_text("version: 2\nname: a\nmodel: m.py\nname: b\n")
    with pytest.raises(SpecError, match=r"d.yaml:4: invalid YAML: duplicate key 'name' \(first at line 2\)"):
        load_yaml(p)


def test_size_and_missing(tmp_path):
    with pytest.raises(SpecError, match="no such campaign"):
        read_text(tmp_path / "none.yaml", "campaign")
    with pytest.raises(SpecError, match="not a file"):
        read_text(tmp_path, "campaign")
    big = tmp_path / "big.yaml"
    big.write_text("a: 1\n" * 1000)
    with pytest.raises(SpecError, match="more than a campaign may hold"):
        read_text(big, "campaign", max_bytes=100)


def test_json_duplicates_and_depth(tmp_path):
    p = tmp_path / "r.json"
    p.write_text('{"quick": false, "quick": true}')
    with pytest.raises(SpecError, match="duplicate key 'quick'"):
        load_json(p)
    p.write_text("[" * (MAX_DEPTH + 1) + "]" * (MAX_DEPTH + 1))
    with pytest.raises(SpecError, match="nested more than"):
        load_json(p)


def test_printable_removes_escapes_and_bells():
    assert printable("r1\x1b[31m\x07 \u202eunit\n") == "r1?[31m? ?unit\n"


@pytest.mark.parametrize("content", [b"\xff\xfe\x00garbage", b"a: 1\na: 2\n", b"[" * 100000])
def test_cli_commands_say_one_line_and_exit_2(tmp_path, content):
    bad = tmp_path / "bad.yaml"
    bad.write_bytes(content)
    good = DATA / "thresholds_schema1.yaml"
    for argv in (["run", str(bad)], ["gate", str(bad), "--baseline", str(good)],
                 ["gate", str(good), "--baseline", str(bad)], ["migrate", str(bad)]):
        res = subprocess.run([sys.executable, "-m", "wcopt.cli", *argv], capture_output=True, text=True, cwd=ROOT)
        assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1, (argv, res.stderr)
        assert "Traceback" not in res.stderr and str(bad) in res.stderr


def test_report_never_imports_the_model_a_thresholds_file_names(tmp_path):
    """`wcopt report DIR` replays with the model of the run's campaign; a path in thresholds.yaml is data."""
    import yaml

    import wcopt
    out = tmp_path / "run"
    wcopt.run(DATA / "tiny.yaml", out=out, report=False, quick=True)
    marker = tmp_path / "pwned"
    evil = tmp_path / "evil.py"
    evil.write_text(f"open({str(marker)!r}, 'w').write('ran')\ndef build():\n    raise SystemExit(0)\n")
    doc = yaml.safe_load((out / "thresholds.yaml").read_text())
    doc["provenance"]["model"]["file"] = str(evil)
    (out / "thresholds.yaml").write_text(yaml.safe_dump(doc))
    res = subprocess.run([sys.executable, "-m", "wcopt.cli", "report", str(out)], capture_output=True, text=True,
                         cwd=ROOT)
    assert res.returncode == 0, res.stderr
    assert not marker.exists()
    html = (out / "report.html").read_text()
    assert "identical" in html and str(evil) not in html.split("<h2>Provenance</h2>")[0]


def test_witness_replay_refuses_another_model(tmp_path):
    import shutil

    import wcopt
    out = tmp_path / "run"
    wcopt.run(DATA / "tiny.yaml", out=out, report=False, quick=True)
    other = tmp_path / "m" / "paper_linear.py"
    other.parent.mkdir()
    shutil.copy(ROOT / "models" / "paper_linear.py", other)
    ref = f"{out / 'thresholds.yaml'}:r1:false"
    ok = subprocess.run([sys.executable, "-m", "wcopt.cli", "simulate", str(other), "--witness", ref],
                        capture_output=True, text=True, cwd=ROOT)
    assert ok.returncode == 0 and "identical" in ok.stdout        # a copy has the same content: same model
    other.write_text(other.read_text() + "\n# edited\n")
    res = subprocess.run([sys.executable, "-m", "wcopt.cli", "simulate", str(other), "--witness", ref],
                         capture_output=True, text=True, cwd=ROOT)
    assert res.returncode == 2 and "not the model of this witness" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize("source,needle", [
    (b"def build():\n    raise SystemExit(0)\n", "called exit(0); a model must return"),
    (b"print('hello')\ndef build():\n    return 1\n", "printed to standard output"),
    (b"def build():\n    raise ValueError('bad\\x1b[31m')\n", "failed: ValueError: bad?[31m"),
    (b"x = 'caf\xe9'\n", "not UTF-8 text"),
    (b"x = 1\n", "has no function 'build'"),
    (b"import time\ndef build():\n    while True:\n        time.sleep(0.05)\n", "took more than 1 s"),
])
def test_misbehaving_model_files_are_one_line(tmp_path, source, needle):
    import os
    m = tmp_path / "m.py"
    m.write_bytes(source)
    res = subprocess.run([sys.executable, "-m", "wcopt.cli", "simulate", str(m), "--json"], capture_output=True,
                         text=True, cwd=ROOT, timeout=600,     # the 1 s limit only where it is under test
                         env={**os.environ, "WCOPT_MODEL_TIMEOUT": "1" if "took more" in needle else "120"})
    assert res.returncode == 2 and res.stdout == "" and needle in res.stderr, res.stderr
    assert len(res.stderr.strip().splitlines()) == 1 and "\x1b" not in res.stderr


def test_out_that_is_a_file_and_a_store_row_of_the_wrong_shape(tmp_path):
    import wcopt
    f = tmp_path / "afile"
    f.write_text("x")
    res = subprocess.run([sys.executable, "-m", "wcopt.cli", "run", str(DATA / "tiny.yaml"), "--quick", "--out",
                          str(f)], capture_output=True, text=True, cwd=ROOT)
    assert res.returncode == 2 and "exists and is not a folder" in res.stderr and f.read_text() == "x"
    out = tmp_path / "run"
    wcopt.run(DATA / "tiny.yaml", out=out, report=False, quick=True)
    from wcopt.store import EvaluationStore
    with EvaluationStore.open(out / "store.sqlite", None, read_only=True) as st:
        h, first = st.campaign_hash, st.evaluations()[0]
    with EvaluationStore.open(out / "store.sqlite", h) as st:      # a well-encoded row of the wrong shape
        st.record(first.family_id, [0.123], {"sup": [1.0]}, seed=5, wall_time_s=0.0)
    res = subprocess.run([sys.executable, "-m", "wcopt.cli", "run", str(DATA / "tiny.yaml"), "--quick", "--out",
                          str(out)], capture_output=True, text=True, cwd=ROOT)
    assert res.returncode == 2 and "does not hold 7 residuals' sup, sup_t, wmin and wmin_t" in res.stderr
    assert "Traceback" not in res.stderr


def test_a_yaml_alias_bomb_is_refused_without_expanding_it(tmp_path):
    import time
    from wcopt.untrusted import load_yaml
    lines = ["a0: &a0 [x, x, x, x, x, x, x, x, x, x]"]
    lines += [f"a{i}: &a{i} [*a{i-1}, *a{i-1}, *a{i-1}, *a{i-1}, *a{i-1}, *a{i-1}, *a{i-1}, *a{i-1}, *a{i-1}, *a{i-1}]"
              for i in range(1, 9)]     # 10^9 values once expanded, 1 kB of text
    (tmp_path / "bomb.yaml").write_text("\n".join(lines) + "\n")
    t0 = time.monotonic()
    with pytest.raises(SpecError, match="more than 1,000,000 values once its aliases are expanded"):
        load_yaml(tmp_path / "bomb.yaml", "campaign")
    assert time.monotonic() - t0 < 60       # expanding 10^9 values would take far longer
    (tmp_path / "ok.yaml").write_text("base: &b {min: 1, max: 2}\nka: *b\nkb: *b\n")   # anchors are fine
    data, _ = load_yaml(tmp_path / "ok.yaml", "campaign")
    assert data["ka"] == data["kb"] == {"min": 1, "max": 2}


@pytest.mark.parametrize("content,line,field,kind", [
    (b"kind: wcopt-thresholds\nresiduals:\n  r1: {unit: !!binary bW0=}\n", 3, "residuals.r1.unit", "!!binary value"),
    (b"a:\n  - 1\n  - 2001-12-14t21:59:43.10-05:00\n", 3, "a.1", "!!timestamp value"),
    (b"a: !!omap [x: 1]\n", 1, "a", "!!omap value"),
    (b"a: !!pairs [x: 1]\n", 1, "a", "!!pairs value"),
    (b"a: {? !!set {x} : 1}\n", 1, "a", "!!set key"),
    (b"!!binary aGk=\n", 1, "(top level)", "!!binary value"),
])
def test_a_yaml_type_no_wcopt_file_holds_is_refused_by_field(tmp_path, content, line, field, kind):
    p = tmp_path / "x.yaml"
    p.write_bytes(content)
    with pytest.raises(SpecError) as e:
        load_yaml(p, "wcopt thresholds file")
    assert str(e.value).startswith(f"{p}:{line}: {field}: a {kind} ("), str(e.value)
    assert str(e.value).endswith("a wcopt thresholds file holds text, numbers, lists and mappings only")


def test_a_thresholds_file_with_bytes_is_one_line_at_the_gate(tmp_path, capsys):
    from wcopt.cli import main
    good = DATA / "thresholds_schema1.yaml"
    text = good.read_text()
    assert "  r1:\n    unit: mm\n" in text
    bad = tmp_path / "bad.yaml"
    bad.write_text(text.replace("  r1:\n    unit: mm\n", "  r1:\n    unit: !!binary bW0=\n", 1))
    for argv in (["gate", str(bad), "--baseline", str(good)], ["gate", str(good), "--baseline", str(bad)]):
        assert main(argv) == 2
        err = capsys.readouterr().err.splitlines()
        assert len(err) == 1 and err[0].startswith(f"wcopt: error: {bad}:") and "residuals.r1.unit: a !!binary" in err[0]
