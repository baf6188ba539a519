"""The gate on worst-case detection times (wcopt.checks.times), through compare_thresholds and ``wcopt gate``."""

import json
import math

import pytest
import yaml

from tests.conftest import ROOT
from wcopt.checks.gate import compare_thresholds
from wcopt.cli import main
from wcopt.thresholds import ThresholdSet

GOLDEN = ROOT / "tests" / "regression" / "paper_thresholds.yaml"


def _tree(times):
    tree = yaml.safe_load(GOLDEN.read_text())
    w = next(iter(tree["residuals"].values()))["witness_false"]
    tree["detection_time"] = [
        {"fault": f, "residual": r, "time_s": t, "detected": math.isfinite(t), "threshold": 1.0,
         "covers": "test", "evidence": {"method": "direct-l", "families": 1, "evaluations": 10, "converged": True,
                                        "spread": 0.0, "fired_before_onset": 0}, "witness": w}
        for f, r, t in times]
    return tree


def _ts(times):
    return ThresholdSet.from_dict(_tree(times))


OLD = [("fs1", "r1", 0.24), ("fs1", "isolation", 0.42), ("fa", "r7", 0.68)]


def test_same_times_pass_longer_ones_fail_beyond_the_tolerance():
    assert compare_thresholds(_ts(OLD), _ts(OLD)).passed
    longer = [("fs1", "r1", 0.25), ("fs1", "isolation", 0.42), ("fa", "r7", 0.68)]
    rep = compare_thresholds(_ts(longer), _ts(OLD))
    assert not rep.passed and rep.regressed == ("fs1 by r1",)
    assert compare_thresholds(_ts(longer), _ts(OLD), time_tolerance=0.02).passed
    shorter = [("fs1", "r1", 0.1), ("fs1", "isolation", 0.3), ("fa", "r7", 0.5)]
    assert compare_thresholds(_ts(shorter), _ts(OLD)).passed


def test_a_fault_no_longer_detected_or_a_missing_time_fails():
    lost = [("fs1", "r1", math.inf), ("fs1", "isolation", 0.42)]
    rep = compare_thresholds(_ts(lost), _ts(OLD), time_tolerance=10.0)
    assert set(rep.regressed) == {"fs1 by r1", "fa by r7"}
    assert {t.status for t in rep.times} == {"REGRESSED", "ok", "missing"}


def test_no_times_in_new_compares_none():
    rep = compare_thresholds(_ts([]), _ts(OLD))
    assert rep.times == () and rep.passed


def test_gate_cli_text_json_junit_and_bad_tolerance(tmp_path, capsys):
    old, new = tmp_path / "old.yaml", tmp_path / "new.yaml"
    old.write_text(yaml.safe_dump(_tree(OLD)))
    new.write_text(yaml.safe_dump(_tree([("fs1", "r1", 0.3), ("fs1", "isolation", 0.42), ("fa", "r7", 0.68)])))
    junit = tmp_path / "g.xml"
    assert main(["gate", str(new), "--baseline", str(old), "--junit", str(junit)]) == 1
    out = capsys.readouterr().out
    assert "fs1 by r1" in out and "REGRESSED" in out and "worst-case detection times" in out
    assert 'name="time.fs1 by r1"' in junit.read_text() and "wcopt.TimeRegression" in junit.read_text()
    assert main(["gate", str(new), "--baseline", str(old), "--json", "--time-tolerance", "0.1"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["passed"] and [t["status"] for t in d["detection_times"]] == ["ok", "ok", "ok"]
    code = main(["gate", str(new), "--baseline", str(old), "--time-tolerance", "-1"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and "--time-tolerance" in err
