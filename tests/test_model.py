"""wcopt.model: what a model file must be before wcopt trusts its names, S-bar and noise."""

import dataclasses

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
