"""The shipped JSON Schemas are current, and thresholds files are validated into typed models on read."""

import json

import pytest
import yaml

from wcopt.errors import SpecError
from wcopt.export import read_thresholds
from wcopt.schemas import json_schemas

from tests.conftest import DATA, ROOT

GOLDEN = ROOT / "tests" / "regression" / "paper_thresholds.yaml"


def test_shipped_schemas_are_generated_from_the_models():
    for name, schema in json_schemas().items():
        shipped = json.loads((ROOT / "schemas" / name).read_text())
        assert shipped == schema, f"schemas/{name} is stale: python -m wcopt.files.schemas schemas"


def test_shipped_files_fit_their_schemas():
    """The JSON Schema accepts the files wcopt writes and refuses what the typed models refuse."""
    import jsonschema      # a dependency of nbformat, in the test extra
    schemas = json_schemas()
    validator = jsonschema.Draft202012Validator(schemas["thresholds.schema.json"])
    campaign = jsonschema.Draft202012Validator(schemas["campaign.schema.json"])
    for path in (GOLDEN, DATA / "thresholds_schema1.yaml"):
        doc = yaml.safe_load(path.read_text())
        assert list(validator.iter_errors(doc)) == [], path
        doc["residuals"]["r1"]["feasible"] = "false"
        assert [e.validator for e in validator.iter_errors(doc)] == ["type"]
    for path in (ROOT / "campaigns" / "paper.yaml", ROOT / "campaigns" / "ema.yaml"):
        doc = yaml.safe_load(path.read_text())
        assert list(campaign.iter_errors(doc)) == [], path
        doc["colour"] = "red"
        assert [e.validator for e in campaign.iter_errors(doc)] == ["additionalProperties"]


@pytest.mark.parametrize("edit,needle", [
    (lambda d: d["residuals"]["r1"].update(feasible="false"), "residuals.r1.feasible: Input should be a valid boolean"),
    (lambda d: d["residuals"]["r1"].update(colour="red"), "residuals.r1.colour: Extra inputs are not permitted"),
    (lambda d: d["residuals"]["r1"]["witness_false"]["scenario"].update(seed=1.5), "scenario.seed"),
    (lambda d: d["residuals"]["r1"]["witness_false"]["scenario"]["parameters"].update(ka_scale=float("inf")),
     "scenario.parameters.ka_scale: Input should be a finite number"),
    (lambda d: d.update(designed_matrix=[[2]]), "designed_matrix.0.0"),
])
def test_bad_thresholds_files_name_the_field(tmp_path, edit, needle):
    d = yaml.safe_load(GOLDEN.read_text())
    edit(d)
    p = tmp_path / "t.yaml"
    p.write_text(yaml.safe_dump(d))
    with pytest.raises(SpecError) as e:
        read_thresholds(p)
    assert needle in str(e.value) and str(e.value).startswith(str(p)) and len(str(e.value).splitlines()) == 1
