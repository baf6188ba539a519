"""The proof at scale (issue 21, item 3): FFT window minima within their stated rounding bound, the same
brackets as the direct convolution, its progress and cost, and ``wcopt run --no-proof``.

References are independent of the FFT: long-double direct convolutions (numpy.convolve on float128), the
O(N^2) direct method the proof used before (``convolution="direct"``), and the brackets that method gave
on campaigns/paper_linear.yaml before this change.
"""

import io
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

import wcopt
from wcopt.budget import RunEstimate, check_run, proof_estimate
from wcopt.errors import CampaignError
from wcopt.files.export import read_thresholds
from wcopt.linear.l1bound import _Prover, _terms, fft_convolve, fft_error_bound, prove_bracket
from wcopt.linear.simulate import time_grid
from wcopt.scenarios import expand

ROOT = Path(__file__).resolve().parents[1]
TINY = ROOT / "tests" / "data" / "tiny.yaml"
PAPER = ROOT / "campaigns" / "paper_linear.yaml"
NO_PROOF = "not attempted (--no-proof)"

#: (J^f upper, J^d lower) per residual of campaigns/paper_linear.yaml, from the direct-convolution proof
#: before the FFT (commit 4940511, prove_bracket with its defaults).
PAPER_BEFORE = {"r1": (0.7365442813264408, 0.004240945959282049), "r2": (0.7206570098422241, 0.31235802772383725),
                "r3": (0.033599394767988636, 0.9503216683918709), "r4": (0.019920045178687822, 1.7062572586027343),
                "r5": (0.04769895398623693, 1.466025758566595), "r6": (0.033599394767988636, 0.9503216683918709),
                "r7": (21.08108110841646, None)}


def _reference(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Long-double direct convolution (first len(b) outputs) and the bound of its own rounding."""
    m = b.size
    ref = np.stack([np.convolve(row.astype(np.longdouble), b.astype(np.longdouble))[:m] for row in a])
    absconv = np.stack([np.convolve(np.abs(row), np.abs(b))[:m] for row in a])
    return ref, 2.0 * m * float(np.finfo(np.longdouble).eps) * absconv


def _cases():
    rng = np.random.default_rng(21)
    k = np.arange(30000)
    yield "random short", rng.standard_normal((3, 700)), rng.standard_normal(700)
    yield "step into a random filter", rng.standard_normal((2, 3000)) * np.exp(-k[:3000] / 500.0), np.ones(3000)
    # long, lightly damped filters (r = 0.9995, 0.99995 per frame) against a step and a ramp
    for r, w in ((0.9995, 0.01), (0.99995, 0.003)):
        h = np.stack([r ** k[:8000] * np.cos(w * k[:8000]), r ** k[:8000] * np.sin(3 * w * k[:8000])])
        yield f"lightly damped {r}, step", h, np.ones(8000)
        yield f"lightly damped {r}, ramp", h, 0.001 * k[:8000]
    h = np.stack([0.99999 ** k * np.cos(0.002 * k)])
    yield "30,000 frames, lightly damped, ramp", h, 0.001 * k


@pytest.mark.parametrize("name,a,b", list(_cases()), ids=[c[0] for c in _cases()])
def test_fft_convolution_within_its_stated_bound(name, a, b):
    z, bound = fft_convolve(a, b)
    ref, ref_err = _reference(a, b)
    err = np.abs(z - ref.astype(float))
    assert np.all(err <= bound[:, None] + ref_err), (name, float((err - bound[:, None]).max()))
    # the bound is not vacuous: far below the size of the outputs it covers
    scale = np.abs(a).sum(axis=1) * np.abs(b).max()
    assert np.all(bound <= 1e-9 * scale), (name, bound / scale)


def test_fft_error_bound_grows_with_the_norms_and_the_length():
    small, long = fft_error_bound(1024, 1.0, 1.0, 100.0, 10.0), fft_error_bound(65536, 1.0, 1.0, 100.0, 10.0)
    assert 0 < small < long
    assert fft_error_bound(1024, 2.0, 2.0, 100.0, 10.0) == pytest.approx(2 * small, rel=1e-12)


def _prover_pair(campaign_path):
    campaign = wcopt.load_campaign(campaign_path)
    model = wcopt.load_model(str((Path(campaign_path).parent / campaign.model).resolve()))
    families, _, S = expand(campaign, model)
    t = time_grid(float(campaign.duration_s), model.frame_s)
    signals: list = []
    plant = model.linear.plant()
    noise_std = np.array([float(model.linear.noise_std.get(n, 0.0)) for n in plant.inputs["n"]])
    terms = [_terms(model, f, t, signals, noise_std) for f in families]
    return [(_Prover(model, float(campaign.duration_s), signals, None, how), terms) for how in ("fft", "direct")]


def test_window_minima_equal_the_direct_ones_within_the_bound():
    (fft, terms), (direct, _) = _prover_pair(TINY)
    assert fft.signals and all(s.rows == tuple(range(fft.nr)) for s in fft.signals)
    names = tuple(n for n in ("ka",))
    for lo, hi in (((5.625,), (9.375,)), ((5.625,), (7.5,)), ((8.0,), (8.1,))):
        a, b = fft.box({}, names, lo, hi), direct.box({}, names, lo, hi)
        np.testing.assert_array_equal(a.L, b.L)       # the convolution changes the detection side only
        for s, wf, wd in zip(fft.signals, a.wmin, b.wmin):
            assert np.all(wf <= wd + 1e-12 * np.abs(wd)), (wf, wd)          # sound: below the direct one
            assert np.all(wd - wf <= 1e-9 * np.abs(wd) + 1e-12), (wf, wd)    # and tight


def test_signals_are_shared_by_families_with_the_same_unit_signal():
    (fft, terms), _ = _prover_pair(PAPER)
    used = {t.signal for t in terms if t.signal >= 0}
    fault_families = [t for t in terms if t.signal >= 0]
    assert len(fft.signals) == len(used) < len(fault_families)    # +/- signs and both manoeuvres share one


@pytest.fixture(scope="module")
def paper_bounds():
    campaign = wcopt.load_campaign(PAPER)
    model = wcopt.load_model(str(ROOT / "models" / "paper_linear.py"))
    families, _, S = expand(campaign, model)
    calls = []
    bounds = prove_bracket(model, campaign, families, S, p=campaign.noise.coverage.beta,
                           progress=lambda done, total, text: calls.append((done, total, text)))
    return bounds, calls


def test_paper_bracket_unchanged_within_its_tolerance(paper_bounds):
    bounds, _ = paper_bounds
    for b in bounds:
        up, lo = PAPER_BEFORE[b.residual]
        assert b.j_false_upper == pytest.approx(up, rel=1e-12), b.residual
        if lo is None:
            assert b.j_detect_lower is None
        else:
            assert b.j_detect_lower == pytest.approx(lo, rel=1e-6), b.residual
            assert b.j_detect_lower <= lo * (1 + 1e-12)      # the FFT's allowance only lowers it


def test_paper_bracket_contains_the_golden_search_values(paper_bounds):
    """The found J^f / J^d of the paper-linear run stay inside the proven bracket."""
    bounds, _ = paper_bounds
    model = wcopt.load_model(str(ROOT / "models" / "paper_linear.py"))
    campaign = wcopt.load_campaign(PAPER)
    sim = model.simulator()
    families, _, S = expand(campaign, model)
    for fam in families:
        grids = [np.linspace(lo, hi, 3) for _, lo, hi, _ in fam.variables]
        points = [fam.parameters(x) for x in np.array(np.meshgrid(*grids)).reshape(len(grids), -1).T]
        out = sim.run(model.parameters(points), [campaign.noise.seed] * len(points), campaign.duration_s,
                      window_s=[fam.window(p) for p in points])
        for j, b in enumerate(bounds):
            entry = 0 if fam.column < 0 else S[j, fam.column]
            if entry == 0:
                assert out.sup[:, j].max() <= b.j_false_upper, (b.residual, fam.id)
            elif entry == 1 and b.j_detect_lower is not None:
                assert out.window_min[:, j].min() >= b.j_detect_lower, (b.residual, fam.id)


def test_progress_of_the_proof(paper_bounds):
    _, calls = paper_bounds
    total = 2 * 7
    assert calls[0][:2] == (0, total) and calls[-1][:2] == (total, total)
    assert [c[0] for c in calls] == sorted(c[0] for c in calls)
    assert all(text.startswith("proof: ") for _, _, text in calls)
    assert any("r1 J^d >= " in text for _, _, text in calls)


def test_progress_lines_have_an_eta():
    from wcopt.progress import Progress
    from wcopt.worstcase import _proof_progress
    stream = io.StringIO()
    report = _proof_progress(Progress(stream=stream))
    for done in range(3):
        report(done, 4, f"proof: step {done}")
    lines = stream.getvalue().splitlines()
    assert len(lines) == 3 and all("ETA" in line for line in lines) and "[2/4]" in lines[-1]


def test_proof_cost_in_the_estimate():
    e2, e30 = proof_estimate(7, 1, 2001, 8), proof_estimate(7, 1, 30001, 8)
    assert e2.sub_boxes == e30.sub_boxes == 2 * 7 * 256
    assert e2.seconds_per_box < e30.seconds_per_box < 20 * e2.seconds_per_box
    assert "30,001 frames" in e30.text()
    big = proof_estimate(7, 1, 10**8, 8)
    with pytest.raises(CampaignError, match="--no-proof"):
        check_run(RunEstimate(10, 1, 1000, big))
    check_run(RunEstimate(10, 1, 1000, e30))
    check_run(RunEstimate(10, 1, 1000, None))


def _run(campaign, out, *flags):
    return subprocess.run([sys.executable, "-m", "wcopt.cli", "run", str(campaign), "--out", str(out), "--quick",
                           "--no-report", *flags], capture_output=True, text=True, cwd=ROOT)


@pytest.mark.parametrize("campaign", [TINY, ROOT / "tests" / "data" / "nl_tiny.yaml"], ids=["linear", "nonlinear"])
def test_run_no_proof_records_not_attempted(tmp_path, campaign):
    res = _run(campaign, tmp_path / "out", "--no-proof")
    assert res.returncode == 0, res.stderr
    assert (res.stdout + res.stderr).count("not attempted") == 1, res.stderr      # said once
    path = tmp_path / "out" / "thresholds.yaml"
    ts = read_thresholds(path)                                                     # the schema holds
    assert ts.provenance["search"]["proof"] == NO_PROOF
    for r in ts.residuals:
        for ev in (r.evidence_false, r.evidence_detect):
            if ev is not None:
                assert ev.proven is None and ev.proof == NO_PROOF
    raw = yaml.safe_load(path.read_text())
    assert raw["provenance"]["search"]["proof"] == NO_PROOF
    # a rebuild from the store keeps the choice
    rep = subprocess.run([sys.executable, "-m", "wcopt.cli", "report", str(tmp_path / "out")],
                         capture_output=True, text=True, cwd=ROOT)
    assert rep.returncode == 0, rep.stderr
    assert read_thresholds(path).provenance["search"]["proof"] == NO_PROOF


def test_api_run_without_proof_and_quick_status(tmp_path):
    ts = wcopt.run(TINY, quick=True, proof=False)
    assert ts.provenance["search"]["proof"] == NO_PROOF
    assert all(r.evidence_false.proof == NO_PROOF for r in ts.residuals)
    quick = wcopt.run(TINY, quick=True)
    assert quick.provenance["search"]["proof"] == "not attempted (quick run)"
    assert not math.isnan(quick.residuals[0].j_false)
