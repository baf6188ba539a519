"""Tests of wcopt.l1bound: proven J^f upper / J^d lower bounds of linear models."""

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

import wcopt
from wcopt.evaluate import narendra
from wcopt.l1bound import ProvenBound, certify_l1, impulse_response, noise_quantile, prove_bracket, theta_gain
from wcopt.scenarios import expand
from wcopt.simulate import Command, Scenario, Simulator, time_grid

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "models" / "paper_linear.py"
VALVE = ROOT / "tests" / "data" / "own_model" / "valve.py"


def _campaign(tmp_path, **changes):
    """campaigns/paper_linear.yaml with some top-level fields changed, written to tmp_path."""
    data = yaml.safe_load((ROOT / "campaigns" / "paper_linear.yaml").read_text())
    data["model"] = str(PAPER)
    for key, value in changes.items():
        data[key] = {**data[key], **value} if isinstance(value, dict) and key != "parameters" else value
    path = tmp_path / "campaign.yaml"
    path.write_text(yaml.safe_dump(data))
    return wcopt.load_campaign(path)


@pytest.fixture(scope="module")
def paper():
    return wcopt.load_model(str(PAPER))


def test_theta_gain_and_quantile():
    assert theta_gain(0.2, 0.2, 0.2, 0.01, 2001) == pytest.approx(0.2 + (1 - math.exp(-4.0)), rel=1e-12)
    # theta of a constant |r| = 1 reaches the gain at the last frame
    assert narendra([[1.0] * 2001], 0.2, 0.2, 0.2, 0.01)[0, -1] == pytest.approx(theta_gain(0.2, 0.2, 0.2, 0.01, 2001))
    z = noise_quantile(1e-3, 2001)
    from scipy.stats import norm
    assert 2 * 2001 * norm.sf(z) == pytest.approx(1e-3, rel=1e-9)


def test_worst_case_input_attains_the_bound(paper, tmp_path):
    """u_k = A sign(h_(N-k)) attains A sum|h| at the last frame; its theta stays under the proven bound."""
    ka, A = 9.375, 5.0
    campaign = _campaign(tmp_path, parameters={"ka": ka}, noise={"scale": 0.0})
    t = time_grid(campaign.duration_s, paper.frame_s)
    h = impulse_response(paper, {"ka": ka}, t.size)
    families, _, S = expand(campaign, paper)
    bounds = prove_bracket(paper, campaign, families, S)
    sim = Simulator(paper.linear, paper.frame_s)
    K = theta_gain(0.2, 0.2, 0.2, paper.frame_s, t.size)
    for j in (0, 1, 6):                              # r1, r2, r7: the command reaches them off nominal
        hu = h[j, 0]
        u = A * np.sign(hu[::-1])
        sc = Scenario(command=Command("samples", 1.0, samples=tuple(u)), parameters=(("ka", ka),))
        r, _ = sim.run([sc], t)
        gain = np.abs(hu).sum()
        assert r[0, j, -1] == pytest.approx(A * gain, rel=1e-9)   # the simulator agrees with h
        theta = narendra(r[0, j], 0.2, 0.2, 0.2, paper.frame_s)
        b = bounds[j]
        assert theta.max() <= b.j_false_upper
        # zero-width box: the command part is exactly K A sum|h| (up to the rounding allowance)
        fam = next(f for f in families if f.id == b.j_false_family)
        assert dict(fam.variables and [(v[0], v[2]) for v in fam.variables])["command_amplitude"] == A
        assert b.j_false_parts[0] == pytest.approx(K * A * gain, rel=1e-9)


def _found(model, campaign, families, S, kas):
    """Found J^f and J^d per residual from a grid of scenarios (the campaign's seeds)."""
    sim = model.simulator()
    nr = len(model.residuals)
    jf, jd = np.zeros(nr), np.full(nr, np.inf)
    for fam in families:
        grids = [[ka for ka in kas] if name == "ka" else sorted({lo, hi}) for name, lo, hi, _ in fam.variables]
        points = [fam.parameters(x) for x in np.array(np.meshgrid(*grids)).reshape(len(grids), -1).T]
        for seed in campaign.noise.search_seeds:
            out = sim.run(model.parameters(points), [seed] * len(points), campaign.duration_s,
                          window_s=[fam.window(p) for p in points])
            for j in range(nr):
                entry = 0 if fam.column < 0 else S[j, fam.column]
                if entry == 0:
                    jf[j] = max(jf[j], out.sup[:, j].max())
                elif entry == 1:
                    jd[j] = min(jd[j], out.window_min[:, j].min())
    return jf, jd


@pytest.mark.parametrize("scale", [0.0, 1.0])
def test_found_values_lie_in_the_bracket(paper, tmp_path, scale):
    campaign = _campaign(tmp_path, parameters={"ka": {"min": 7.0, "max": 8.0}}, noise={"scale": scale})
    families, _, S = expand(campaign, paper)
    bounds = prove_bracket(paper, campaign, families, S, max_boxes=24)
    jf, jd = _found(paper, campaign, families, S, (7.0, 7.5, 8.0))
    for j, b in enumerate(bounds):
        assert isinstance(b, ProvenBound) and b.unit == paper.residual_units[j]
        assert b.j_false_upper is not None, b.j_false_reason
        lo, hi, width = b.bracket(jf[j])
        assert lo <= hi, (b.residual, lo, hi)
        assert width >= 0 or (lo == hi == 0.0)
        if b.j_detect_lower is not None:
            assert b.j_detect_lower <= jd[j], (b.residual, b.j_detect_lower, jd[j])
        else:
            assert b.j_detect_reason.startswith("not proven")
        assert ProvenBound.from_dict(b.to_dict()) == b
    if scale == 0.0:
        assert bounds[2].probability == 0.0
        # r3, r4, r6 are decoupled from the command and from their ignored faults at every ka
        for j in (2, 3, 5):
            assert bounds[j].j_false_upper == 0.0 and jf[j] <= 1e-9
    else:
        assert bounds[2].probability == pytest.approx(1e-3)


def test_certified_max_covers_dense_sampling():
    model = wcopt.load_model(str(VALVE))
    t = time_grid(10.0, model.frame_s)
    cert = certify_l1(model, {"g": (3.0, 5.0)}, 1, "u", 10.0, rtol=1e-3, max_boxes=128)
    dense = max(np.abs(impulse_response(model, {"g": g}, t.size)[1, 0]).sum() for g in np.linspace(3.0, 5.0, 201))
    assert cert.converged
    assert cert.upper >= dense
    assert cert.upper <= dense * (1 + 1.1e-3)


def test_closed_form_first_order_channel():
    """valve: rA = k_nom a/(s + a) f1 for every plant g, so sum|h| = k (1 - exp(-a N T)) exactly."""
    model = wcopt.load_model(str(VALVE))
    k, a, T, N = 2.0, 10.0, model.frame_s, 1000
    exact = k * -math.expm1(-a * N * T)
    cert = certify_l1(model, {"g": (1.0, 10.0)}, 0, "f1", N * T)
    assert cert.best == pytest.approx(exact, rel=1e-9)
    assert exact <= cert.upper <= exact * (1 + 1e-3)
