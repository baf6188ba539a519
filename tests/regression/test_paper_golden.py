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


@pytest.mark.slow     # CI runs it in its second, bounded step (.ci/run)
def test_paper_campaign_equals_golden_to_the_last_bit(tmp_path):
    out = tmp_path / "paper"
    res = subprocess.run([sys.executable, "-m", "wcopt.cli", "run", str(ROOT / "campaigns" / "paper.yaml"),
                          "--out", str(out), "--quiet", "--no-report", "--workers", "2"], capture_output=True, text=True, cwd=ROOT)
    assert res.returncode == 0, res.stderr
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
