"""Campaign runner on the tiny campaign, against closed-form bounds."""

import math

import numpy as np
import pytest

from wcopt.campaign import measure, run_campaign
from wcopt.spec import load_campaign

from tests.conftest import DATA

KN, A, AL, BE, GA = 15.0, 5.0, 0.2, 0.2, 0.2


def theta_closed_form(t, c1, p1, p2):
    """theta for |r| = c1 (e^-p1 t - e^-p2 t), continuous-time Narendra integral."""
    def conv(p):  # int_0^t e^-GA (t-tau) e^-p tau dtau
        return (np.exp(-p * t) - np.exp(-GA * t)) / (GA - p)
    r = c1 * (np.exp(-p1 * t) - np.exp(-p2 * t))
    return AL * np.abs(r) + BE * abs(c1) * np.abs(conv(p1) - conv(p2))  # the bracket keeps one sign


@pytest.fixture(scope="module")
def tiny_result():
    c = load_campaign(DATA / "tiny.yaml")
    return run_campaign(c, DATA / "tiny.yaml")


def test_r1_false_bound_matches_closed_form(tiny_result):
    """r1 fault-free: only the u step through the ka mismatch, r1 = U a (kn-kt)/kn (e^-kt t - e^-a t)/(a-kt)."""
    t = np.linspace(0, 11, 110001)
    best = 0.0
    for scale in np.linspace(0.75, 1.25, 201):
        kt = KN * scale
        if abs(kt - KN) < 1e-12:
            continue
        c1 = 5.0 * A * (KN - kt) / KN / (A - kt)
        best = max(best, theta_closed_form(t, c1, kt, A).max())
    # the fault-free sup is larger than faulty ones with S=0 for r1? r1 has S=1 for fs2 and fa: only fault-free counts
    got = tiny_result.residual("r1").j_false
    assert got == pytest.approx(best, rel=1e-2)


def test_r3_detect_bound_matches_closed_form(tiny_result):
    """r3 = -a/(s+a) fs2 exactly (no ka dependence): theta at window start for the smallest bias."""
    d = 1.0   # detection delay
    Amp = 2.0
    th = AL * Amp * (1 - math.exp(-A * d)) + BE * Amp * (
        (1 - math.exp(-GA * d)) / GA - (math.exp(-A * d) - math.exp(-GA * d)) / (GA - A))
    got = tiny_result.residual("r3").j_detect
    # zero-order hold of |r| in the integral differs from the continuous one by O(T)
    assert got == pytest.approx(th, rel=1e-2)


def test_dont_care_and_decoupled_residuals(tiny_result):
    r4 = tiny_result.residual("r4")   # S-bar row [1 0 1 0]: fs2 and fa must not fire it, nothing to detect here
    assert math.isinf(r4.j_detect) and r4.witness_detect is None and r4.feasible
    assert r4.j_false < 1e-9          # exactly decoupled from u (any ka), fs2 and fa
    r7 = tiny_result.residual("r7")
    assert r7.witness_detect.scenario.faults[0].name == "fa"
    assert all(r.j_false < r.threshold <= r.j_detect for r in tiny_result.residuals)


def test_refinement_never_loses_to_the_grid(tiny_result):
    c = load_campaign(DATA / "tiny.yaml").model_copy(update={"search": {"refine": False}})
    from wcopt.spec import Search
    c = c.model_copy(update={"search": Search(refine=False)})
    grid_only = run_campaign(c, DATA / "tiny.yaml")
    for a, b in zip(tiny_result.residuals, grid_only.residuals):
        assert a.j_false >= b.j_false
        assert a.j_detect <= b.j_detect


def test_measure_window():
    t = np.arange(0, 10.001, 1.0)
    theta = np.tile(t, (2, 1, 1)).astype(float)   # theta = t
    m = measure(theta, t, np.array([2.0, np.nan]), delay_s=1.0, length_s=3.0)
    assert m.window_min[0, 0] == 3.0 and m.window_min_time_s[0, 0] == 3.0
    assert math.isnan(m.window_min[1, 0])
    assert m.sup[0, 0] == 10.0
