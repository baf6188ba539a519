"""wcopt.model: what a model file must be before wcopt trusts its names, S-bar and noise."""

import dataclasses
import json
from pathlib import Path

import pytest

from wcopt.errors import ModelError
from wcopt.model import load_linear_model, load_model

from tests.conftest import DATA

VALVE = DATA / "own_model" / "valve.py"


def _variant(tmp_path, **changes) -> str:
    """The valve model of tests/data/own_model with some LinearModel fields replaced."""
    p = tmp_path / "variant.py"
    p.write_text("import dataclasses, importlib.util\n"
                 f"spec = importlib.util.spec_from_file_location('valve_base', {str(VALVE)!r})\n"
                 "base = importlib.util.module_from_spec(spec)\nspec.loader.exec_module(base)\ninf = float('inf')\n\n"
                 f"def build():\n    return dataclasses.replace(base.build(), **{changes!r})\n")
    return str(p)


@pytest.mark.parametrize("changes,needle", [
    ({"residual_units": ("l/min", "\x1b[31mmm", "mm")}, "unit name '\\x1b[31mmm' must be printable"),
    ({"designed": ((1, 1, 0), (1, "x", 1), (0, 1, 1))}, "entries must be the integers -1, 0 or 1"),
    ({"designed": ((1, 1, 0), (1, 2, 1), (0, 1, 1))}, "entries must be the integers -1, 0 or 1"),
    ({"designed": ((1, 1, 0), (1, True, 1), (0, 1, 1))}, "entries must be the integers -1, 0 or 1"),
    ({"noise_std": {"n1": -0.01, "n2": 0.02}}, "noise_std must be finite numbers >= 0"),
    ({"noise_std": {"n1": float("inf"), "n2": 0.02}}, "noise_std must be finite numbers >= 0"),
])
def test_a_linear_model_that_would_mislead_is_refused_by_name(tmp_path, changes, needle):
    ref = _variant(tmp_path, **changes)
    for load in (load_linear_model, load_model):
        with pytest.raises(ModelError) as e:
            load(ref)
        assert needle in str(e.value) and "variant.py:build" in str(e.value)
        assert len(str(e.value).splitlines()) == 1


def test_the_valve_itself_loads_and_is_built_once(tmp_path):
    m = load_linear_model(str(VALVE))
    assert dataclasses.is_dataclass(m) and m.designed == ((1, 1, 0), (1, 0, 1), (0, 1, 1))
    assert load_model(str(VALVE)).residuals == ("rA", "rB", "rC")


def test_a_nonlinear_model_with_a_control_character_in_a_name_is_refused(tmp_path):
    from wcopt.contract import text_problems
    assert text_problems([("residual", "r\x07"), ("unit", ""), ("fault", ""), ("kind", "x" * 65)]) == [
        "residual name 'r\\x07' must be printable text of at most 64 characters",
        "fault name '' must be printable text of at most 64 characters",
        f"kind name '{'x' * 65}' must be printable text of at most 64 characters"]


@pytest.mark.parametrize("limit", ["1e-7", "1e-30"])
def test_a_limit_that_runs_out_around_the_model_is_still_the_models_line(monkeypatch, tmp_path, limit):
    """A time limit so small that the alarm fires before (or after) the model's own code: one ModelError."""
    model = tmp_path / f"slow_{limit.replace('-', '_').replace('.', '_')}.py"
    model.write_text("import time\nX = sum(range(10**6))\ndef build():\n    return None\n")
    monkeypatch.setenv("WCOPT_MODEL_TIMEOUT", limit)
    with pytest.raises(ModelError, match=r"import: failed: TimeoutError: took more than .* s \(WCOPT_MODEL_TIMEOUT\)"):
        load_model(str(model))


# ------------------------------------------------------------------ a model inside a fence (issue 18, item 5)
def _planted(folder, name: str, build_body: str, top: str = "") -> "Path":
    """A copy of the valve model whose ``build()`` runs ``build_body`` first (and its module ``top``)."""
    source = VALVE.read_text().replace("def build() -> LinearModel:", "def _valve() -> LinearModel:")
    body = "".join(f"    {line}\n" for line in build_body.strip("\n").splitlines())
    path = folder / name
    path.write_text(f"{source}\n{top}\n\ndef build():\n{body}    return _valve()\n")
    return path


def _wcopt(*argv, cwd, timeout_env="1", timeout=90):
    """``python -m wcopt.cli ARGV`` with a 1 s model time limit; a hang fails at ``timeout`` seconds, not forever."""
    import os
    import subprocess
    import sys
    env = {**os.environ, "WCOPT_MODEL_TIMEOUT": timeout_env, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    return subprocess.run([sys.executable, "-m", "wcopt.cli", *map(str, argv)], capture_output=True, text=True,
                          cwd=cwd, env=env, timeout=timeout)


@pytest.mark.parametrize("name,body", [
    ("catches.py", "import time\nwhile True:\n    try:\n        time.sleep(0.05)\n    except BaseException:\n"
                   "        pass\n"),
    ("ignores.py", "import signal, time\nsignal.signal(signal.SIGALRM, signal.SIG_IGN)\nwhile True:\n"
                   "    time.sleep(0.05)\n"),
    ("disarms.py", "import signal, time\nsignal.setitimer(signal.ITIMER_REAL, 0)\nwhile True:\n    time.sleep(0.05)\n"),
    ("blocks.py", "import signal, time\nsignal.pthread_sigmask(signal.SIG_BLOCK, [signal.SIGALRM])\nwhile True:\n"
                  "    time.sleep(0.05)\n"),
])
def test_a_model_that_catches_or_masks_the_time_limit_meets_the_hard_deadline(tmp_path, name, body):
    """It never returns: without the watchdog the command would hang until the test's own timeout."""
    model = _planted(tmp_path, name, body)
    res = _wcopt("signatures", model, "--json", cwd=tmp_path)
    assert res.returncode == 2 and res.stdout == "", res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"wcopt: error: {model}:build: "), res.stderr
    assert "took more than 1 s (WCOPT_MODEL_TIMEOUT)" in lines[0]


def test_a_model_that_stops_when_told_keeps_the_soft_time_limit(tmp_path):
    model = _planted(tmp_path, "slow.py", "import time\ntime.sleep(600)\n")
    res = _wcopt("signatures", model, "--json", cwd=tmp_path)
    assert res.returncode == 2 and res.stderr == (f"wcopt: error: {model}:build: failed: TimeoutError: took more "
                                                  "than 1 s (WCOPT_MODEL_TIMEOUT)\n")


def test_the_signal_handlers_a_model_changes_are_put_back(tmp_path):
    import signal
    model = _planted(tmp_path, "handlers.py", "import signal\nsignal.signal(signal.SIGINT, signal.SIG_IGN)\n"
                     "signal.signal(signal.SIGALRM, signal.SIG_IGN)\n"
                     "signal.pthread_sigmask(signal.SIG_BLOCK, [signal.SIGTERM])\n")
    before = (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGALRM), signal.pthread_sigmask(signal.SIG_BLOCK, []))
    load_model(str(model))
    assert (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGALRM),
            signal.pthread_sigmask(signal.SIG_BLOCK, [])) == before


def test_a_model_that_changes_folder_leaves_wcopt_where_it_was(tmp_path, monkeypatch):
    """At import, in build() and in its plant function (called later): the working directory is put back."""
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    model = _planted(tmp_path, "wanders.py", f"os.chdir({str(elsewhere)!r})\n", top=f"import os\nos.chdir({str(elsewhere)!r})\n"
                     f"_plant = plant\ndef plant(**p):\n    os.chdir({str(elsewhere)!r})\n    return _plant(**p)\n")
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    m = load_linear_model(str(model))
    assert Path.cwd() == work
    m.plant(g=5.0)
    assert Path.cwd() == work


def test_a_run_whose_model_changes_folder_writes_its_store_and_log_in_out(tmp_path):
    """``wcopt run`` with a relative --out and a model whose import and build() move to another folder."""
    import shutil
    camp, work, elsewhere = tmp_path / "camp", tmp_path / "work", tmp_path / "elsewhere"
    for d in (camp, work, elsewhere):
        d.mkdir()
    shutil.copy(DATA / "own_model" / "valve.yaml", camp / "valve.yaml")
    _planted(camp, "valve.py", f"os.chdir({str(elsewhere)!r})\n", top=f"import os\nos.chdir({str(elsewhere)!r})\n")
    res = _wcopt("run", camp / "valve.yaml", "--quick", "--no-report", "--out", "out", "--json", cwd=work,
                 timeout_env="60", timeout=300)
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout)["out"] == "out"
    assert {"store.sqlite", "thresholds.yaml", "run.log", "run.json"} <= {p.name for p in (work / "out").iterdir()}
    assert list(elsewhere.iterdir()) == []


def test_a_model_that_closes_sys_stdout_is_still_checked_for_printing(tmp_path):
    """``sys.stdout.close()`` at import closed wcopt's capture of it: 'internal error ValueError' (issue 18 hunt)."""
    model = _planted(tmp_path, "closes.py", "", top="import sys\nsys.stdout.close()\n")
    assert load_linear_model(str(model)).designed == ((1, 1, 0), (1, 0, 1), (0, 1, 1))
    model = _planted(tmp_path, "closes_and_prints.py", "print('hi')\nimport sys\nsys.stdout.close()\n")
    with pytest.raises(ModelError, match="printed to standard output"):
        load_linear_model(str(model))


def test_a_model_cannot_raise_its_own_time_limit(tmp_path):
    """WCOPT_MODEL_TIMEOUT set by the model's import used to hold for its build(): 600 s instead of 1 s."""
    model = _planted(tmp_path, "raises_limit.py", "import time\ntime.sleep(600)\n",
                     top="import os\nos.environ['WCOPT_MODEL_TIMEOUT'] = '1000'\n"
                         "os.environ['WCOPT_NEW'] = 'x'\nos.environ.pop('WCOPT_TRACEBACK', None)\n")
    res = _wcopt("signatures", model, "--json", cwd=tmp_path, timeout=60)
    assert res.returncode == 2 and res.stderr == (f"wcopt: error: {model}:build: failed: TimeoutError: took more "
                                                  "than 1 s (WCOPT_MODEL_TIMEOUT)\n")


def test_wcopts_own_variables_are_put_back_after_model_code(tmp_path, monkeypatch):
    import os
    monkeypatch.setenv("WCOPT_MAX_FAMILIES", "7")
    monkeypatch.delenv("WCOPT_NEW", raising=False)
    model = _planted(tmp_path, "env.py", "import os\nos.environ['NUMBA_CACHE_DIR'] = '/tmp/elsewhere'\n",
                     top="import os\nos.environ['WCOPT_MAX_FAMILIES'] = '1e9'\nos.environ['WCOPT_NEW'] = 'x'\n"
                         "os.environ['UNRELATED_TO_WCOPT'] = 'kept'\n")
    before = os.environ.get("NUMBA_CACHE_DIR")
    monkeypatch.delenv("UNRELATED_TO_WCOPT", raising=False)
    load_linear_model(str(model))
    assert os.environ["WCOPT_MAX_FAMILIES"] == "7" and "WCOPT_NEW" not in os.environ
    assert os.environ.get("NUMBA_CACHE_DIR") == before and os.environ.get("UNRELATED_TO_WCOPT") == "kept"
    monkeypatch.delenv("UNRELATED_TO_WCOPT", raising=False)


def test_a_child_of_the_models_fork_does_not_go_on_as_a_second_wcopt(tmp_path):
    """``os.fork()`` in build() with no exit in the child: the JSON was printed twice (issue 18 hunt)."""
    model = _planted(tmp_path, "forks.py", "import os\nos.fork()\n")
    res = _wcopt("signatures", model, "--json", cwd=tmp_path, timeout_env="60")
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout)["residuals"] == ["rA", "rB", "rC"]     # one document, not two


# ------------------------------------------------------------------ a ':' in the path of a model
@pytest.fixture()
def colon_dir(tmp_path):
    """A folder ``run:2/models`` holding a copy of the valve model."""
    folder = tmp_path / "run:2" / "models"
    folder.mkdir(parents=True)
    (folder / "valve.py").write_text(VALVE.read_text())
    return folder


def test_a_colon_in_a_folder_name_belongs_to_the_path(colon_dir, tmp_path):
    from wcopt.model import parse_model_ref
    model = colon_dir / "valve.py"
    assert parse_model_ref(str(model)) == (model, "build")
    assert parse_model_ref(f"{model}:build") == (model, "build")
    assert parse_model_ref("run:2/models/valve.py:build", base=tmp_path) == (model, "build")
    assert parse_model_ref("run:2/models/valve.py", base=tmp_path) == (model, "build")
    assert parse_model_ref(f"{model}:") == (model, "build")
    assert parse_model_ref(f"{model}:1x") == (model, "1x")      # a bad name, on the real file
    assert load_linear_model(str(model)).designed == ((1, 1, 0), (1, 0, 1), (0, 1, 1))


@pytest.mark.parametrize("ref", ["", ":", ":build", " :build"])
def test_a_model_ref_without_a_path_names_no_folder(capsys, ref):
    """'' and ':' were 'WORKING-DIRECTORY: model file not found' (a folder named as the model file)."""
    from wcopt.cli import main
    assert main(["signatures", ref]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"wcopt: error: {ref!r}: no model file given (expected path/to/file.py[:function])"], err


def test_a_file_whose_own_name_ends_in_a_colon_and_a_word_is_that_file(tmp_path):
    from wcopt.model import parse_model_ref
    odd = tmp_path / "valve.py:build"
    odd.write_text(VALVE.read_text())
    assert parse_model_ref(str(odd)) == (odd, "build")
    assert parse_model_ref(f"{odd}:build") == (odd, "build")


@pytest.mark.parametrize("tail,needle", [("missing.py", "missing.py: model file not found"),
                                         ("valve.py:nofunc", "valve.py: has no function 'nofunc'"),
                                         ("valve.py:1x", "valve.py: has no function '1x'")])
def test_an_error_names_the_real_file_under_a_colon_folder(colon_dir, capsys, tail, needle):
    from wcopt.cli import main
    assert main(["signatures", f"{colon_dir}/{tail}"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"wcopt: error: {colon_dir}/{needle}"], err
