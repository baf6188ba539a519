"""campaigns/paper.yaml against its golden thresholds, to the last bit.

``paper_thresholds.yaml`` was written by ``wcopt run campaigns/paper.yaml``
on this platform (x86_64, Python 3.11, numba 0.68), re-baselined when the
search began to evaluate every point under two noise realizations, restart
until its runs agree, and confirm the bounds with 688 fresh realizations
(issue 10), and again when the SIMD lane kernel became the default engine
(issue 11: values moved by at most 5.2e-13 relative), and again when wcopt, not the model, began to
apply eq. (16) (issue 20: the integral weight is -expm1(-gamma T)/gamma instead of the model's
(1 - exp(-gamma T))/gamma; bounds moved by at most 3.7e-15 relative, 34 fewer evaluations). Re-baseline
it only on purpose, in a commit that says why the stored values change. It is bit-exact on the CPU it
was baselined on (the kernel's CPU name in its provenance, now znver5); another CPU (rocketlake, or an
AVX2 AMD EPYC, znver3) moves the last bits
through its vector width, so there the bounds must agree to 1e-9 relative and the gate must pass. The run uses two joblib workers: the
thresholds do not depend on the backend (tests/test_worstcase.py), and it
halves the wall time.
"""

import math
import subprocess
import sys

import pytest
import yaml

from tests.conftest import ROOT

GOLDEN = ROOT / "tests" / "regression" / "paper_thresholds.yaml"


def _bounds(path):
    d = yaml.safe_load(path.read_text())
    out = {}
    for name, r in d["residuals"].items():
        row = [r["j_false"], r["j_detect"], r["threshold"], r["margin"], r["feasible"]]
        for side in ("witness_false", "witness_detect"):
            w = r[side]
            row += [w["value"], w["time_s"]] if w else [None, None]
        out[name] = row
    return out


def _same(a, b, rel: float = 0.0):
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    if rel and isinstance(a, float) and isinstance(b, float) and math.isfinite(a) and math.isfinite(b):
        return abs(a - b) <= rel * max(abs(a), abs(b))
    return a == b


def _cpu(path) -> str:
    """The CPU the kernel was tuned for (the 4th word of provenance.model.kernel, e.g. rocketlake)."""
    d = yaml.safe_load(path.read_text())
    kernel = str(((d.get("provenance") or {}).get("model") or {}).get("kernel", ""))
    words = kernel.split()
    return words[3] if len(words) > 3 else ""


#: Agreement asked of another CPU: its vector width and instruction choice move the last bits
#: (issue 11 measured 5.2e-13 between kernels); far below any margin the gate compares.
OTHER_CPU_REL = 1e-9


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("golden") / "paper"
    res = subprocess.run([sys.executable, "-m", "wcopt.cli", "run", str(ROOT / "campaigns" / "paper.yaml"),
                          "--out", str(out), "--quiet", "--no-report", "--workers", "2"], capture_output=True, text=True, cwd=ROOT)
    assert res.returncode == 0, res.stderr
    return out


@pytest.mark.slow     # CI runs it in its second, bounded step (.ci/run)
def test_paper_campaign_equals_golden_to_the_last_bit(paper_run):
    out = paper_run
    got, want = _bounds(out / "thresholds.yaml"), _bounds(GOLDEN)
    assert list(got) == list(want)
    same_cpu = _cpu(out / "thresholds.yaml") == _cpu(GOLDEN)     # bit for bit only where it was baselined
    rel = 0.0 if same_cpu else OTHER_CPU_REL
    print(f"golden CPU {_cpu(GOLDEN)}, this CPU {_cpu(out / 'thresholds.yaml')}: relative tolerance {rel:g}")
    for name in want:
        assert all(_same(a, b, rel) for a, b in zip(got[name], want[name])), (name, got[name], want[name])
    tolerance = [] if same_cpu else ["--relative", "--tolerance", str(OTHER_CPU_REL)]
    gate = subprocess.run([sys.executable, "-m", "wcopt.cli", "gate", str(out / "thresholds.yaml"),
                           "--baseline", str(GOLDEN), *tolerance], capture_output=True, text=True, cwd=ROOT)
    assert gate.returncode == 0, gate.stdout + gate.stderr


@pytest.mark.slow
def test_paper_detection_times_are_at_least_a_dense_scan_of_one_family(paper_run):
    """fs1 (+) at approach under doublets: 4**4 points x the 2 search seeds, crossings found from theta traces."""
    import itertools
    import numpy as np
    from wcopt.model.contract import Scenario
    from wcopt.spec import load_campaign
    from wcopt.worstcase import plan_campaign
    d = yaml.safe_load((paper_run / "thresholds.yaml").read_text())
    times = {(t["fault"], t["residual"]): t for t in d["detection_time"]}
    assert {f for f, _ in times} == {"fs1", "fs2", "fs3", "fa"}
    assert all(t["detected"] and 0 <= t["time_s"] <= 1.0 for t in times.values())     # by the delay, at J_th <= J^d
    path = ROOT / "campaigns" / "paper.yaml"
    plan = plan_campaign(load_campaign(path), path, False)
    fam = next(f for f in plan.families if f.id.startswith("approach/") and "doublet" in f.id and "fs1:bias:+" in f.id)
    thr = np.array([r["threshold"] for r in d["residuals"].values()])
    scen = []
    for x in itertools.product(*[np.linspace(lo, hi, 4) for _, lo, hi, _ in fam.variables]):
        p = fam.parameters(np.array(x))
        scen += [Scenario(tuple(sorted(p.items())), seed, 20.0, tuple(fam.window(p))) for seed in (1, 2)]
    out = plan.model.evaluate(scen, thresholds=thr, traces=True)
    onset = dict(scen[0].parameters)[fam.onset]
    fired = np.where(out.theta >= thr[None, :, None], out.t[None, None, :], np.inf)
    after = np.min(np.where(out.t[None, None, :] >= onset - 1e-9, fired, np.inf), axis=2) - onset
    for j, name in enumerate(plan.model.residuals):
        if plan.S[j][fam.column] == 1:
            scan = float(np.max(after[:, j]))
            assert math.isfinite(scan) and times[("fs1", name)]["time_s"] >= scan - 1e-9, (name, scan)
