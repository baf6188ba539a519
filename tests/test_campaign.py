"""Linear campaigns through the one engine: closed-form bounds, replay, store and resume, workers.

tests/data/tiny.yaml (paper_linear, no noise, one step family, fs2 biases of 2-4 deg both signs,
an fa ramp) runs through ``wcopt.run`` and ``run_worstcase``; its bounds are checked against
closed forms of the paper's transfer functions. tests/data/interior.yaml has its inf of J^d strictly
inside the box, found here by brute force with the simulator.
"""

import json
import math

import numpy as np
import pytest

import wcopt
from wcopt.adapter import summarize
from wcopt.contract import BatchOutput, parameter_matrix, window_frames
from wcopt.spec import load_campaign
from wcopt.worstcase import run_worstcase
from wcopt.runrecord import read_subproblems

from tests.conftest import DATA

# paper_linear nominal: filter pole a [1/s], servo gain kp [mA/mm], actuator gain ka [mm/s/mA]
A, KP, KA_NOMINAL = 5.0, 2.0, 7.5
AL, BE, GA = 0.2, 0.2, 0.2
TINY = DATA / "tiny.yaml"
INTERIOR = DATA / "interior.yaml"


def theta_closed_form(t, c1, p1, p2):
    """theta for |r| = c1 (e^-p1 t - e^-p2 t), continuous-time Narendra integral."""
    def conv(p):  # int_0^t e^-GA (t-tau) e^-p tau dtau
        return (np.exp(-p * t) - np.exp(-GA * t)) / (GA - p)
    r = c1 * (np.exp(-p1 * t) - np.exp(-p2 * t))
    return AL * np.abs(r) + BE * abs(c1) * np.abs(conv(p1) - conv(p2))  # the bracket keeps one sign


def residual_dicts(ts):
    return [r.to_dict() for r in ts.residuals]


@pytest.fixture(scope="module")
def tiny_result():
    return wcopt.run(TINY)


@pytest.fixture(scope="module")
def tiny_stored(tmp_path_factory):
    """tiny.yaml by run_worstcase into a folder (serial), and that folder."""
    out = tmp_path_factory.mktemp("tiny")
    return run_worstcase(load_campaign(TINY), TINY, out), out


# ------------------------------------------------------------------ known answers
def test_thresholds_are_feasible(tiny_result):
    assert tiny_result.all_feasible
    assert [r.residual for r in tiny_result.residuals] == [f"r{j}" for j in range(1, 8)]
    for r in tiny_result.residuals:
        assert r.feasible and r.j_false < r.threshold <= r.j_detect
        assert r.margin == r.j_detect - r.j_false
        if math.isfinite(r.j_detect):
            assert r.threshold == pytest.approx((r.j_false + r.j_detect) / 2)      # midpoint policy
    assert tiny_result.provenance["model_kind"] == "LinearAdapter"


def test_r1_false_bound_matches_closed_form(tiny_result):
    """r1 fault-free: only the u step through the ka mismatch, r1 = U a (kn-kt)/kn (e^-kt t - e^-a t)/(a-kt)."""
    t = np.linspace(0, 11, 110001)
    best = 0.0
    kn = KP * KA_NOMINAL
    for ka in np.linspace(5.625, 9.375, 201):         # the campaign's ka range [mm/s/mA]
        kt = KP * ka
        if abs(kt - kn) < 1e-12:
            continue
        c1 = 5.0 * A * (kn - kt) / kn / (A - kt)       # |U| = 5 mm, the largest step
        best = max(best, theta_closed_form(t, c1, kt, A).max())
    # r1 has S-bar 1 for fs2 and fa: only the fault-free family bounds its J^f
    r1 = tiny_result.residual("r1")
    assert r1.witness_false.family == "m0:step/fault-free"
    assert r1.j_false == pytest.approx(best, rel=1e-2)


def test_r3_detect_bound_matches_closed_form(tiny_result):
    """r3 = -a/(s+a) fs2 exactly (no ka or u dependence): theta at window start for the smallest bias."""
    d = 1.0   # detection delay
    amp = 2.0
    th = AL * amp * (1 - math.exp(-A * d)) + BE * amp * (
        (1 - math.exp(-GA * d)) / GA - (math.exp(-A * d) - math.exp(-GA * d)) / (GA - A))
    got = tiny_result.residual("r3").j_detect
    # zero-order hold of |r| in the integral differs from the continuous one by O(T)
    assert got == pytest.approx(th, rel=1e-2)


def test_dont_care_and_decoupled_residuals(tiny_result):
    r4 = tiny_result.residual("r4")   # S-bar row [1 0 1 0]: fs2 and fa must not fire it, nothing to detect here
    assert math.isinf(r4.j_detect) and r4.witness_detect is None and r4.feasible
    assert r4.j_false < 1e-9          # exactly decoupled from u (any ka), fs2 and fa
    r7 = tiny_result.residual("r7")
    assert r7.witness_detect.family == "m0:step/f1:fa:ramp:+"
    p = dict(r7.witness_detect.scenario.parameters)
    assert p["fault_input"] == 3.0 and p["fault_code"] == 3.0 and p["fault_amplitude"] == 31.0
    # the fs2 detect witnesses of r1 and r3 are fs2 families
    for name in ("r1", "r3", "r5", "r6"):
        assert ":fs2:bias:" in tiny_result.residual(name).witness_detect.family


def test_witnesses_replay_bit_for_bit(tiny_result, paper_adapter):
    sim = paper_adapter.simulator()
    n = 0
    for j, res in enumerate(tiny_result.residuals):
        for w, side in ((res.witness_false, "false"), (res.witness_detect, "detect")):
            if w is None:
                continue
            sc = w.scenario
            assert sc.duration_s == 12.0 and sc.seed == 1
            P = parameter_matrix(paper_adapter, [dict(sc.parameters)])
            out = sim.run(P, [sc.seed], sc.duration_s, window_s=[sc.window_s], traces=True)
            k = int(round(w.time_s / paper_adapter.frame_s))
            assert out.theta[0, j, k] == w.value          # exact, not approximate
            if side == "false":
                assert out.sup[0, j] == w.value and out.sup_time_s[0, j] == w.time_s
                assert out.theta[0, j].max() == w.value
                assert all(math.isnan(x) for x in sc.window_s) == (w.family == "m0:step/fault-free")
            else:
                assert out.window_min[0, j] == w.value and out.window_min_time_s[0, j] == w.time_s
                assert sc.window_s == (6.0, 11.0) and 6.0 <= w.time_s <= 11.0
            n += 1
    assert n == 13                                          # 7 J^f and 6 J^d witnesses


def test_window_minimum_rules():
    """The window rules of every model's summaries (what the old ``measure`` checked)."""
    t = np.arange(0, 10.001, 1.0)
    theta = np.tile(t, (2, 1, 1)).astype(float)   # theta = t, two scenarios, one residual
    k0, k1 = window_frames(np.array([[3.0, 6.0], [np.nan, np.nan]]), 1.0, t.size, 10.0)
    s = summarize(theta, k0, k1, np.full((2, 1), 4.5))
    m = BatchOutput.from_frames(s["sup"], s["sup_k"], s["wmin"], s["wmin_k"], s["wend"], s["first_k"],
                                np.zeros(2, dtype=np.int64), s["diverged"], np.zeros((0, 0, 0)),
                                np.zeros((0, 0, 0)), 1.0, t.size)
    assert m.window_min[0, 0] == 3.0 and m.window_min_time_s[0, 0] == 3.0 and m.window_end[0, 0] == 6.0
    assert math.isnan(m.window_min[1, 0]) and math.isnan(m.window_min_time_s[1, 0])
    assert m.sup[0, 0] == 10.0 and m.sup_time_s[0, 0] == 10.0
    assert m.first_fire_s[0, 0] == 5.0 and m.detection_time_s[0] == 5.0


# ------------------------------------------------------------------ the Python API and the engine
def test_run_writes_nothing_without_out(tmp_path, monkeypatch, tiny_result):
    monkeypatch.chdir(tmp_path)
    c = load_campaign(TINY)
    ts = wcopt.run(c, campaign_path=TINY)            # a Campaign object, its file for the model path
    assert list(tmp_path.iterdir()) == []
    assert residual_dicts(ts) == residual_dicts(tiny_result)


def test_run_worstcase_equals_the_api_and_writes_a_store(tiny_result, tiny_stored):
    ts, out = tiny_stored
    assert residual_dicts(ts) == residual_dicts(tiny_result)
    assert (out / "store.sqlite").is_file() and (out / "subproblems.json").is_file()
    search = ts.provenance["search"]
    assert search["subproblems"] == 28 and search["families"] == 4 and search["backend"] == "serial"
    assert search["simulated_this_run"] == search["simulations"] > 0
    subs = read_subproblems(out / "subproblems.json").entries
    assert len(subs) == 28 and all(s.nfev <= 45 for s in subs)
    # J^f and J^d are the extremes over every subproblem of their side
    for r in ts.residuals:
        false = [s.value for s in subs if s.residual == r.residual and s.side == "false"]
        detect = [s.value for s in subs if s.residual == r.residual and s.side == "detect"]
        assert r.j_false >= max(false)
        assert r.j_detect <= min(detect, default=math.inf)


def test_second_run_resumes_with_no_simulation(tiny_stored):
    first, out = tiny_stored
    again = run_worstcase(load_campaign(TINY), TINY, out)
    assert again.provenance["search"]["simulated_this_run"] == 0
    assert again.provenance["search"]["simulations"] == first.provenance["search"]["simulations"]
    assert residual_dicts(again) == residual_dicts(first)


class _Stop(Exception):
    pass


def test_interrupted_run_resumes_to_the_same_result(tiny_stored, tmp_path, monkeypatch):
    full, _ = tiny_stored
    from wcopt.store import EvaluationStore
    commit, calls = EvaluationStore.record_many, []

    def stop_after_five(self, rows):    # killed mid-search: five batches committed, the searches still running
        commit(self, rows)
        calls.append(len(rows))
        if len(calls) == 5:
            raise _Stop

    monkeypatch.setattr(EvaluationStore, "record_many", stop_after_five)
    with pytest.raises(_Stop):
        run_worstcase(load_campaign(TINY), TINY, tmp_path)
    monkeypatch.setattr(EvaluationStore, "record_many", commit)
    resumed = run_worstcase(load_campaign(TINY), TINY, tmp_path)
    search = resumed.provenance["search"]
    assert 0 < search["simulated_this_run"] < full.provenance["search"]["simulations"]
    assert search["reused_from_store"] > 0
    assert search["simulations"] == full.provenance["search"]["simulations"]
    assert residual_dicts(resumed) == residual_dicts(full)


def test_two_joblib_workers_equal_serial(tiny_stored, tmp_path):
    serial, _ = tiny_stored
    par = run_worstcase(load_campaign(TINY), TINY, tmp_path, workers=2, backend="joblib")
    assert par.provenance["search"]["backend"] == "joblib" and par.provenance["search"]["workers"] == 2
    assert par.provenance["search"]["simulations"] == serial.provenance["search"]["simulations"]
    assert residual_dicts(par) == residual_dicts(serial)


def test_restarts_never_lose_to_one_run():
    # a second restart of the deterministic DIRECT-L is seeded dual annealing (it was a NameError once)
    c = load_campaign(INTERIOR)
    two = c.model_copy(update={"optimizer": c.optimizer.model_copy(update={"restarts": 2, "budget": 12})})
    one = c.model_copy(update={"optimizer": c.optimizer.model_copy(update={"restarts": 1, "budget": 12})})
    a, b = wcopt.run(two, campaign_path=INTERIOR), wcopt.run(one, campaign_path=INTERIOR)
    for ra, rb in zip(a.residuals, b.residuals):
        assert ra.j_false >= rb.j_false and ra.j_detect <= rb.j_detect


# ------------------------------------------------------------------ an interior optimum
DETECT_FS2 = (0, 2, 4, 5)       # r1, r3, r5, r6: S-bar 1 for fs2


@pytest.fixture(scope="module")
def brute_force(paper_adapter):
    """Window minimum of theta over a fine grid of the step amplitude, simulated independently."""
    u = np.linspace(-13.7, 4.1, 1781)             # 0.01 mm apart
    base = dict(kf=1.5, command_code=1.0, command_onset_s=1.0, fault_input=1.0, fault_code=1.0,
                fault_amplitude=2.0, fault_onset_s=5.0, alpha=AL, beta=BE, gamma=GA, noise_scale=0.0)
    P = parameter_matrix(paper_adapter, [{**base, "command_amplitude": float(x)} for x in u])
    out = paper_adapter.simulator().run(P, np.ones(u.size, dtype=np.int64), 10.0,
                                      window_s=np.tile([6.0, 9.0], (u.size, 1)))
    return u, out.window_min


def test_interior_optimum_is_found(brute_force):
    u, wmin = brute_force
    ts = wcopt.run(INTERIOR)
    width = u[-1] - u[0]
    for j in DETECT_FS2:
        k = int(np.argmin(wmin[:, j]))
        best = wmin[k, j]
        # the inf is strictly inside the box, far from its ends, and much lower than at them
        assert u[0] + 0.1 * width < u[k] < u[-1] - 0.1 * width
        assert wmin[0, j] > 2 * best and wmin[-1, j] > 2 * best
        r = ts.residuals[j]
        assert r.j_detect == pytest.approx(best, rel=1e-2), r.residual
        assert r.witness_detect.family == "m0:step/f0:fs2:bias:+"
        assert abs(dict(r.witness_detect.scenario.parameters)["command_amplitude"] - u[k]) < 0.05
    for j in (1, 3, 6):                           # r2, r4, r7 do not see fs2: nothing to detect
        assert math.isinf(ts.residuals[j].j_detect)


def test_a_coarse_grid_overestimates_the_interior_optimum(brute_force):
    u, wmin = brute_force
    c = load_campaign(INTERIOR)
    grid = c.model_copy(update={"optimizer": c.optimizer.model_copy(update={
        "method": "grid", "budget": 9, "polish": False, "restarts": 1, "max_restarts": 1})})
    ts = wcopt.run(grid, campaign_path=INTERIOR)
    assert ts.provenance["search"]["method"] == "grid"
    for j in DETECT_FS2:
        assert ts.residuals[j].j_detect > 1.05 * wmin[:, j].min()
        # one run of a coarse grid cannot show convergence, and says so
        conv = ts.residuals[j].evidence_detect.convergence
        assert not conv.converged and "one restart only" in conv.reason
