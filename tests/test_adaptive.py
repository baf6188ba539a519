"""Adaptive thresholds (issue 22): adapted columns, the choice of the gain, the bounds, the file.

The toy (tests/data/nl_adaptive.py) has r = kappa s + f + noise, kappa in [-0.5, 0.5], s the
measured servo error of a step command: no constant threshold, and theta_r - 0.5 theta_s <= 0
without a fault (so J^f(0.5) = 0 exactly: eq. 16 is linear and positive, theta = 0 at t = 0).
The references here are an independent numpy recursion of the toy and a brute-force grid.
"""

import math
from pathlib import Path

import numpy as np
import pytest

from wcopt.adaptive.model import Adaptation, adapted, column_name
from wcopt.errors import SpecError
from wcopt.model.evaluate import narendra
from wcopt.model.loader import load_model

DATA = Path(__file__).resolve().parent / "data"
TOY = DATA / "nl_adaptive.py"
CAMPAIGN = DATA / "adaptive.yaml"
T, AL, BE, GA = 0.01, 0.2, 0.2, 0.2


@pytest.fixture(scope="module")
def toy():
    return load_model(f"{TOY}:build")


def replay(kappa, amp, fault=0.0, onset=1e300, duration=10.0, leak=1.0):
    """r, s, u of the toy by an independent numpy recursion (no noise)."""
    t = np.arange(int(round(duration / T)) + 1) * T
    u = np.where(t >= 1.0 - 1e-9, amp, 0.0)
    xh, w = np.zeros(t.size), math.exp(-8.0 * T)
    for k in range(t.size - 1):
        xh[k + 1] = w * xh[k] + (1 - w) * u[k]
    s = u - xh
    r = leak * kappa * s + np.where(t >= onset - 1e-9, fault, 0.0)
    return t, r, s, u


def column(kappa, amp, c, fault=0.0, onset=1e300, signal="s"):
    """theta_r - c theta_signal over time."""
    t, r, s, u = replay(kappa, amp, fault, onset)
    rho = s if signal == "s" else u
    return t, narendra(r, AL, BE, GA, T) - c * narendra(rho, AL, BE, GA, T)


# ------------------------------------------------------------------ the adapted model

@pytest.mark.parametrize("engine", ["numpy", pytest.param("lanes", marks=pytest.mark.slow)])
def test_an_adapted_column_is_theta_minus_c_theta_rho(toy, engine):
    m = adapted(toy, [Adaptation("r", "s_mm", 0.5), Adaptation("r", "u_mm", 0.1)])
    assert m.residuals == ("r~s_mm", "r~u_mm") and m.base_residuals == ("r",)
    assert m.param_units["adapt_c_1"] == "mm/mm"
    rows = [dict(kappa=0.5, u_mm=5.0, noise_scale=0.0),
            dict(kappa=-0.3, u_mm=-4.0, fault_mm=0.3, fault_onset_s=5.0, noise_scale=0.0)]
    out = m.simulator(engine).run(m.parameters(rows), [1, 2], 10.0, traces=True)
    for b, row in enumerate(rows):
        args = (row["kappa"], row["u_mm"], row.get("fault_mm", 0.0), row.get("fault_onset_s", 1e300))
        _, ref_s = column(*args[:2], 0.5, *args[2:])
        _, ref_u = column(*args[:2], 0.1, *args[2:], signal="u")
        np.testing.assert_allclose(out.theta[b, 0], ref_s, rtol=0, atol=1e-13)
        np.testing.assert_allclose(out.theta[b, 1], ref_u, rtol=0, atol=1e-13)
        np.testing.assert_allclose(out.sup[b], [ref_s.max(), ref_u.max()], rtol=0, atol=1e-13)


def test_without_adaptation_the_kernel_is_the_constant_one(toy):
    """No adaptive column asked: the same model, the same kernel text (the golden campaign stays bit for bit)."""
    assert adapted(toy, []) is toy
    from wcopt.kernel.nonlinear import kernel_identity
    one = adapted(toy, [Adaptation("r", "s_mm", 0.5)])
    assert kernel_identity(one, "numpy") != kernel_identity(toy, "numpy")
    assert toy.kernel_functions.sample.size1_out(3) == one.kernel_functions.sample.size1_out(3) == 1


@pytest.mark.parametrize("asks, words", [
    ([Adaptation("r", "nope", 0.5)], "'nope' is not a measured signal of model 'adaptive-servo'"),
    ([Adaptation("q", "s_mm", 0.5)], "'q' is not a residual"),
    ([Adaptation("r", "s_mm", -1.0)], "must be finite and >= 0"),
    ([Adaptation("r", "s_mm", math.nan)], "must be finite and >= 0"),
    ([Adaptation("r", "s_mm", 1.0), Adaptation("r", "s_mm", 2.0)], "names must be new and distinct"),
])
def test_bad_adaptations_are_one_line(toy, asks, words):
    with pytest.raises(SpecError, match=words):
        adapted(toy, asks)


def test_a_model_without_measured_signals_cannot_be_adapted():
    plain = load_model(f"{DATA / 'nl_mistakes.py'}:build")
    with pytest.raises(SpecError, match="declares no measured signals"):
        adapted(plain, [Adaptation("r", "u", 1.0)])


def test_the_margin_is_concave_in_the_gain():
    """J^f(c) is a sup of functions affine in c (convex), J^d(c) an inf (concave): checked on a scenario grid."""
    cs = np.linspace(0.0, 1.0, 11)
    free = [column(k, a, 0.0)[1] for k in (-0.5, 0.0, 0.5) for a in (-5.0, 2.0, 5.0)]
    fault = [column(k, a, 0.0, 0.3, 5.0)[1][600:901] for k in (-0.5, 0.5) for a in (-5.0, 0.0, 5.0)]
    s_free = [narendra(replay(k, a)[2], AL, BE, GA, T) for k in (-0.5, 0.0, 0.5) for a in (-5.0, 2.0, 5.0)]
    s_fault = [narendra(replay(k, a, 0.3, 5.0)[2], AL, BE, GA, T)[600:901] for k in (-0.5, 0.5)
               for a in (-5.0, 0.0, 5.0)]
    jf = np.array([max(np.max(th - c * s) for th, s in zip(free, s_free)) for c in cs])
    jd = np.array([min(np.min(th - c * s) for th, s in zip(fault, s_fault)) for c in cs])
    margin = jd - jf
    assert np.all(np.diff(margin, 2) <= 1e-12)          # concave: no local trap for the grid
    assert margin[0] < 0 < margin[5]                    # infeasible at c = 0, feasible at 0.5


# ------------------------------------------------------------------ the whole run

@pytest.fixture(scope="module")
def adaptive_run(tmp_path_factory):
    from wcopt.spec import load_campaign
    from wcopt.worstcase import run_worstcase
    out = tmp_path_factory.mktemp("adaptive")
    return run_worstcase(load_campaign(CAMPAIGN), CAMPAIGN, out), out


def brute_force(c, signal):
    """J^f(c), J^d(c) over a 41 x 41 grid of (kappa, amplitude), window [6, 9] s."""
    kappas, amps = np.linspace(-0.5, 0.5, 41), np.linspace(-5.0, 5.0, 41)
    jf = max(np.max(column(k, a, c, signal=signal)[1]) for k in kappas for a in amps)
    jd = min(np.min(column(k, a, c, f, 5.0, signal=signal)[1][600:901]) for k in kappas for a in amps
             for f in (0.3, -0.3))
    return jf, jd


@pytest.mark.slow     # compiles two lane kernels of the toy (about 1 min in a fresh environment)
def test_the_signal_that_separates_is_found_and_bounded(adaptive_run):
    ts, _ = adaptive_run
    r = ts.residual("r")
    assert not r.feasible and not ts.all_feasible
    by_signal = {a.signal: a for a in ts.adaptive}
    s, u = by_signal["s_mm"], by_signal["u_mm"]
    assert s.feasible and ts.all_covered and not u.feasible
    assert s.c == pytest.approx(0.5, rel=1e-12)          # c_ref: theta_r / theta_s at the J^f witness's peak
    jf, jd = brute_force(s.c, "s")
    assert abs(s.bounds.j_false - jf) <= 1e-12 and jf == pytest.approx(0.0, abs=1e-12)
    assert s.bounds.j_detect == pytest.approx(jd, rel=2e-3)     # the search and the grid, within 0.2 %
    assert s.bounds.j_false < s.bounds.threshold <= s.bounds.j_detect
    text = ts.verdict("r")
    assert "adaptive on s_mm: J_th(t) = 0.04" in text and text.endswith("restored by adaptation"), text


@pytest.mark.slow
def test_the_adaptive_witness_replays_to_its_bound(adaptive_run, toy):
    ts, _ = adaptive_run
    a = next(a for a in ts.adaptive if a.signal == "s_mm")
    w = a.bounds.witness_detect
    m = adapted(toy, [Adaptation("r", "s_mm", a.c)])
    out = m.evaluate([w.scenario])
    assert out.window_min[0, 0] == w.value == a.bounds.j_detect


@pytest.mark.slow
def test_the_file_has_schema_3_round_trips_and_resumes(adaptive_run):
    import yaml
    from wcopt.files.export import read_thresholds
    from wcopt.files.schemas import check_thresholds_doc
    from wcopt.spec import load_campaign
    from wcopt.worstcase import run_worstcase
    from wcopt.files.export import write_thresholds
    ts, out = adaptive_run
    path = write_thresholds(ts, out / "thresholds.yaml")
    doc = yaml.safe_load(path.read_text())
    assert doc["schema_version"] == 3 and [a["signal"] for a in doc["adaptive"]] == ["s_mm", "u_mm"]
    check_thresholds_doc(doc, str(path))
    back = read_thresholds(path)
    assert back.adaptive == ts.adaptive
    again = run_worstcase(load_campaign(CAMPAIGN), CAMPAIGN, out)       # resumes: nothing simulated
    assert again.adaptive == ts.adaptive
    assert (out / "adaptive" / "store.sqlite").exists()


def test_a_constant_file_keeps_schema_2(tmp_path):
    from tests.test_thresholds import small_threshold_set
    assert small_threshold_set().to_dict()["schema_version"] == 2
    assert "adaptive" not in small_threshold_set().to_dict()


@pytest.mark.parametrize("edit, words", [
    ("signals: [s_mm, nope]", "adaptive.signals.1: 'nope' is not a measured signal"),
    ("signals: [s_mm], residuals: [q]", "adaptive.residuals.0: 'q' is not a residual"),
    ("signals: [s_mm], gains: [{residual: r, signal: s_mm, c: -1.0}]", "adaptive.gains.0.c: Input should be greater"),
    ("signals: []", "adaptive.signals: "),
])
def test_bad_adaptive_sections_are_one_line_with_file_line_and_field(tmp_path, capsys, edit, words):
    from wcopt.cli.process import main
    text = CAMPAIGN.read_text().replace("model: nl_adaptive.py", f"model: {TOY}")
    camp = tmp_path / "c.yaml"
    camp.write_text(text.replace("signals: [s_mm, u_mm]", edit))
    code = main(["run", str(camp), "--out", str(tmp_path / "o")])
    out, err = capsys.readouterr()
    line = next(i for i, l in enumerate(camp.read_text().splitlines(), 1) if l.startswith("adaptive:"))
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert f"c.yaml:{line}: " in err and words in err, err
    assert not (tmp_path / "o" / "store.sqlite").exists()


# ------------------------------------------------------------------ scheduled thresholds

SCHEDULED = """
operating_points:
  - {name: low, leak: 0.2}
  - {name: mid, leak: 0.2}
  - {name: high, leak: 1.0}
schedule: {over: [leak]}
"""


@pytest.fixture(scope="module")
def scheduled_run(tmp_path_factory):
    from wcopt.spec import load_campaign
    from wcopt.worstcase import run_worstcase
    out = tmp_path_factory.mktemp("scheduled")
    text = CAMPAIGN.read_text().replace("model: nl_adaptive.py", f"model: {TOY}")
    text = text.replace("adaptive: {signals: [s_mm, u_mm]}", SCHEDULED)
    camp = out / "c.yaml"
    camp.write_text(text)
    return run_worstcase(load_campaign(camp), camp, out / "o")


@pytest.mark.slow
def test_a_schedule_bounds_each_group_of_cells_as_a_brute_force_does(scheduled_run):
    ts = scheduled_run
    (sched,) = ts.scheduled
    assert [dict(e.key) for e in sched.entries] == [{"leak": 0.2}, {"leak": 1.0}]
    assert [e.cells for e in sched.entries] == [("low", "mid"), ("high",)]
    kappas, amps = np.linspace(-0.5, 0.5, 41), np.linspace(-5.0, 5.0, 41)
    for e in sched.entries:
        leak = dict(e.key)["leak"]
        jf = max(narendra(replay(k, a, leak=leak)[1], AL, BE, GA, T).max() for k in kappas for a in amps)
        jd = min(narendra(replay(k, a, f, 5.0, leak=leak)[1], AL, BE, GA, T)[600:901].min() for k in kappas
                 for a in amps for f in (0.3, -0.3))
        assert e.bounds.j_false == pytest.approx(jf, rel=2e-3) and e.bounds.j_detect == pytest.approx(jd, rel=2e-3)
    r = ts.residual("r")        # the campaign-wide bounds are the extremes over the entries, exactly
    assert r.j_false == max(e.bounds.j_false for e in sched.entries)
    assert r.j_detect == min(e.bounds.j_detect for e in sched.entries)
    low, high = sched.entries
    assert low.bounds.feasible and not high.bounds.feasible and not r.feasible and not sched.feasible
    assert "scheduled over leak: no threshold at 1.0" in ts.verdict("r") and "neither restores it" in ts.verdict("r")


@pytest.mark.parametrize("schedule, words", [
    ("schedule: {over: [speed]}", "schedule.over.0: 'speed' is not given in every operating point"),
    ("schedule: {over: [leak]}\noperating_points: [{name: a, leak: 1.0}, {name: b, leak: 1.0}]",
     "schedule.over.0: 'leak' is 1.0 in every cell: the campaign does not vary it"),
    ("schedule: {over: [leak]}", "schedule.over: a schedule needs operating_points with at least two cells"),
])
def test_a_schedule_over_what_the_cells_do_not_vary_is_one_line(tmp_path, capsys, schedule, words):
    from wcopt.cli.process import main
    text = CAMPAIGN.read_text().replace("model: nl_adaptive.py", f"model: {TOY}")
    if "speed" in schedule:
        schedule += "\noperating_points: [{name: a, leak: 1.0}, {name: b, leak: 0.5}]"
    camp = tmp_path / "c.yaml"
    camp.write_text(text.replace("adaptive: {signals: [s_mm, u_mm]}", schedule))
    code = main(["run", str(camp), "--out", str(tmp_path / "o")])
    out, err = capsys.readouterr()
    assert code == 2 and len(err.strip().splitlines()) == 1 and words in err, err
    line = next(i for i, l in enumerate(camp.read_text().splitlines(), 1) if l.startswith("schedule:"))
    assert f"c.yaml:{line}: " in err, err


# ------------------------------------------------------------------ flying them: decision, isolation, gate, report

@pytest.mark.slow
def test_the_flight_thresholds_are_constant_where_possible_else_adaptive(adaptive_run, toy):
    from wcopt.adaptive.decide import decide, flight_thresholds
    ts, _ = adaptive_run
    (f,) = flight_thresholds(ts)
    a = next(a for a in ts.adaptive if a.signal == "s_mm")
    assert (f.kind, f.signal, f.c, f.j0) == ("adaptive", "s_mm", a.c, a.bounds.threshold)
    # the constant J^f witness (fires any constant threshold below J^f) and the adaptive J^d witness (a fault)
    scenarios = [ts.residual("r").witness_false.scenario, a.bounds.witness_detect.scenario]
    got = decide(ts, toy, scenarios)
    for d, sc in zip(got, scenarios):
        p = dict(sc.parameters)
        t, th = column(p["kappa"], p["u_mm"], a.c, p.get("fault_mm", 0.0), p.get("fault_onset_s", 1e300))
        fires = th >= f.j0                                  # theta_r >= J_0 + c theta_s, by the numpy recursion
        assert (d.fired == ("r",)) == bool(fires.any())
        if fires.any():
            assert d.first_fire_s[0] == pytest.approx(t[np.argmax(fires)], abs=1e-9)
    assert got[0].isolated == "none" and got[1].isolated == "fy"


@pytest.mark.slow
def test_the_gate_compares_each_adaptive_threshold(adaptive_run):
    import dataclasses
    from wcopt.checks.gate import compare_thresholds
    ts, _ = adaptive_run
    same = compare_thresholds(ts, ts)
    assert same.passed and "r~s_mm" in {e.name for e in same.entries}
    a = next(a for a in ts.adaptive if a.signal == "s_mm")
    worse = dataclasses.replace(a, bounds=dataclasses.replace(a.bounds, j_detect=a.bounds.j_detect * 0.5,
                                                              margin=a.bounds.margin - 0.5 * a.bounds.j_detect))
    new = dataclasses.replace(ts, adaptive=tuple(worse if x is a else x for x in ts.adaptive))
    report = compare_thresholds(new, ts)
    assert not report.passed and report.entry("r~s_mm").status == "REGRESSED"


@pytest.mark.slow
def test_the_report_draws_theta_against_j_th_of_t(adaptive_run):
    from wcopt.files.export import write_thresholds
    from wcopt.report.html import write_report_html
    ts, out = adaptive_run
    write_thresholds(ts, out / "thresholds.yaml")
    html = write_report_html(out, campaign=CAMPAIGN).read_text()
    assert "Where no constant threshold exists" in html and "restored by adaptation" in html
    assert (out / "adaptive_theta.png").stat().st_size > 1000 and (out / "adaptive_isolation.png").is_file()
    assert "adaptive witness replays differ" not in html and "replay skipped" not in html


def test_wcopt_migrate_writes_a_schema_2_file_in_schema_3(tmp_path, capsys):
    from wcopt.cli.process import main
    from wcopt.files.export import read_thresholds
    old = Path(__file__).resolve().parent / "regression" / "paper_thresholds.yaml"
    out = tmp_path / "t3.yaml"
    assert main(["migrate", str(old), "--out", str(out)]) == 0
    assert out.read_text().startswith("schema_version: 3\n")
    assert read_thresholds(out).residuals == read_thresholds(old).residuals
    capsys.readouterr()
    assert main(["migrate", str(out)]) == 2
    assert "already schema 3" in capsys.readouterr().err


@pytest.mark.slow
def test_an_adapted_run_of_other_gains_is_moved_aside_not_resumed(adaptive_run, tmp_path):
    import shutil
    from wcopt.worstcase import set_aside_other_run
    _, out = adaptive_run
    folder = tmp_path / "adaptive"
    shutil.copytree(out / "adaptive", folder)
    said = []
    from wcopt.store import EvaluationStore
    with EvaluationStore.open(folder / "store.sqlite", None, read_only=True) as st:
        mine = st.header.campaign_hash
    set_aside_other_run(folder, mine, said.append)          # its own run: left to resume
    assert folder.is_dir() and not said
    set_aside_other_run(folder, "0" * 64, said.append)      # another choice of gains
    assert not folder.exists() and (tmp_path / f"adaptive.{mine[:12]}" / "store.sqlite").is_file()
    assert len(said) == 1 and "moved to" in said[0]


def test_a_stored_adapted_column_may_be_negative_a_residual_may_not():
    """theta_j - c theta_rho < 0 is a value (resume reads it back); a negative theta_j is a corrupt store."""
    from types import SimpleNamespace
    from wcopt.worstcase import _row_problem
    row = SimpleNamespace(values={"sup": [-0.25], "sup_t": [1.0], "wmin": [-0.5], "wmin_t": [6.0], "stall": 0},
                          seed=1, x=(0.0,))
    assert _row_problem(row, 1, signed=True) == ""
    assert "not a finite number >= 0" in _row_problem(row, 1)


@pytest.mark.slow
def test_validate_checks_the_adaptive_thresholds_and_names_those_without_one(adaptive_run):
    from wcopt.checks.validate import validate
    _, out = adaptive_run
    v = validate(out / "adaptive", epsilon=0.05, beta=0.05)
    by = {r.residual: r for r in v.residuals}
    assert v.crossings == 0 and by["r~s_mm"].false_alarms == 0 and by["r~s_mm"].missed == 0
    assert "r~u_mm has no threshold, so no draw can cross it: not validated" in v.statement
