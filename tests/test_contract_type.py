"""The model contract as a type (issue 19): both kinds of model derive from wcopt.model.base.Model."""

import dataclasses
import inspect
import math
import re

import numpy as np
import pytest

from tests.conftest import ROOT
from tests.test_nonlinear import toy_model
from wcopt.errors import SpecError
from wcopt.kernel.nonlinear import NonlinearModel, kernel_identity
from wcopt.linear.adapter import LinearAdapter
from wcopt.model.base import Model
from wcopt.model.contract import Scenario

SHARED = ("name", "residuals", "residual_units", "thresholds", "faults", "designed", "frame_s", "param_names",
          "param_defaults", "param_units", "declaration")


@pytest.fixture(scope="module")
def toy():
    return toy_model()


def test_both_kinds_of_model_are_models_of_the_contract(paper_adapter, toy):
    assert isinstance(paper_adapter, Model) and isinstance(toy, Model)
    assert issubclass(LinearAdapter, Model) and issubclass(NonlinearModel, Model)
    with pytest.raises(TypeError):
        Model(**{n: () for n in SHARED})      # abstract: simulator and kernel_identity are a kind's own


def test_the_shared_fields_and_methods_are_declared_once_in_the_base():
    assert tuple(f.name for f in dataclasses.fields(Model)) == SHARED
    for cls in (NonlinearModel, LinearAdapter):
        names = [f.name for f in dataclasses.fields(cls)]
        assert names[:len(SHARED)] == list(SHARED)
        own = set(vars(cls).get("__annotations__", {}))
        assert not own & set(SHARED), f"{cls.__name__} declares {sorted(own & set(SHARED))} again"
        assert "parameters" not in vars(cls) and "evaluate" not in vars(cls)


def test_a_nonlinear_model_is_built_positionally_or_by_keyword_as_before(toy):
    params = list(inspect.signature(NonlinearModel).parameters)
    assert params == ["name", "init", "sample", "substep", "param_names", "param_defaults", "param_units",
                      "noise_names", "frame_s", "n_substeps", "residuals", "faults", "designed", "thresholds",
                      "residual_units", "declaration", "validate", "measured", "measured_units", "rest_note",
                      "rest_tolerance", "adaptive", "base_residuals"]      # the last two: set by wcopt.adaptive
    values = {f.name: getattr(toy, f.name) for f in dataclasses.fields(toy)}
    assert NonlinearModel(**values) == toy == dataclasses.replace(toy)
    assert NonlinearModel(*(values[n] for n in params[:17])) == toy
    with pytest.raises(TypeError, match="multiple values for argument 'name'"):
        NonlinearModel("a", name="b")
    with pytest.raises(TypeError, match="positional arguments"):
        NonlinearModel(*(values[n] for n in params[:17]), 1)


def test_evaluate_is_scenario_to_parameters_to_run(paper_adapter):
    m = paper_adapter
    sim = m.simulator()
    overrides = [{"fault_code": 1.0, "fault_amplitude": 0.5, "fault_onset_s": 1.0}, {"noise_scale": 2.0}, {}]
    windows = [(1.0, 2.5), (math.nan, math.nan), (math.nan, math.nan)]
    scs = [Scenario(tuple(sorted(o.items())), 7 + i, 4.0, w) for i, (o, w) in enumerate(zip(overrides, windows))]
    ref = sim.run(m.parameters(overrides), [7, 8, 9], 4.0, window_s=[list(w) for w in windows], traces=True)
    for out in (m.evaluate(scs, traces=True), m.evaluate(scs, traces=True, simulator=sim)):
        for f in dataclasses.fields(ref):
            np.testing.assert_array_equal(getattr(out, f.name), getattr(ref, f.name))
    with pytest.raises(SpecError, match="one batch needs one horizon"):
        m.evaluate(scs[:1] + [dataclasses.replace(scs[1], duration_s=5.0)])


def test_kernel_identity_and_prove_come_from_the_kind_of_model(paper_adapter, toy):
    from wcopt.linear.l1bound import prove_bracket
    assert paper_adapter.kernel_identity() == "linear-zoh"
    assert toy.kernel_identity("numpy") == kernel_identity(toy, "numpy")
    assert NonlinearModel.prove is None and toy.prove is None and callable(paper_adapter.prove)
    with pytest.raises(TypeError, match="needs a wcopt.adapter.LinearAdapter"):
        prove_bracket(toy, None, [], np.zeros((1, 1)))


def test_no_module_tests_linearity_by_attribute():
    pattern = re.compile(r"(getattr|hasattr)\([^)]*[\"']linear[\"']")
    hits = [f"{p.relative_to(ROOT)}:{i}" for p in (ROOT / "wcopt").rglob("*.py")
            for i, line in enumerate(p.read_text().splitlines(), 1) if pattern.search(line)]
    assert hits == []
