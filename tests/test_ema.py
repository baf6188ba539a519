"""The electromechanical actuator of models/ema.py, checked against independent derivations.

The numbers below are typed from the model's docstring, and every expected
value is derived here by hand (torque balance, closed loop at DC), not taken
from the module. The model is loaded through the contract
(:func:`wcopt.model.load_model`) and simulated with its batched kernel.
"""

import json
import math
import subprocess
import sys
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
import sympy as sp

from wcopt.errors import SpecError
from wcopt.filters import internal_form
from wcopt.lti import s
from wcopt.model import import_model_file, load_linear_model, load_model
from wcopt.signatures import analyze, structure_matrix
from wcopt.simulate import Fault, Scenario, simulate

ROOT = Path(__file__).resolve().parents[1]
MODEL = ROOT / "models" / "ema.py"
CAMPAIGN = ROOT / "campaigns" / "ema.yaml"

# nominal numbers (models/ema.py docstring)
C = 5.0 / (2 * math.pi * 8.0)          # rod mm per motor rad: lead 5 mm, gear ratio 8
KT, J, B, TC = 0.5, 6e-4, 2e-4, 0.1    # N m/A, kg m^2, N m s/rad, N m
K_TH = 4000.0 * C ** 2 / 1000.0        # hinge spring at the motor [N m/rad]: F x' = T omega
KW, KPOS = 0.1, 20.0                   # A s/rad, 1/s
LOOP = KT * KW * KPOS                  # position-loop stiffness at the motor, K_t K_w (kpos/c) c [N m/rad]
T0 = LOOP / (LOOP + K_TH)              # closed loop u -> rod at DC
DROOP = C / (LOOP + K_TH)              # rod droop per N m of shaft torque [mm/(N m)]

# DC gain fault -> residual, by hand (loop at DC: LOOP (u - c theta - f_x) = K_TH theta + f_tau):
#   r1 = y_x - c y_theta:  f_theta -c, f_x +1 (the rod moves, the kinematics hold)
#   r2 = y_i - replica:    f_i +1, f_theta only through s y_theta (0 at DC), f_x, f_tau cancel
#   r3 = K_t y_i - (J s^2 + b s + k) y_theta:  f_i K_t, f_theta -K_TH, f_tau +1 (balance holds for f_x)
#   r4 = c y_theta - T u:  f_theta c, f_x -T0 (rod moved by -T0 f_x), f_tau -DROOP
DC = {"f_i": [0.0, 1.0, KT, 0.0], "f_theta": [-C, 0.0, -K_TH, C], "f_x": [1.0, 0.0, 0.0, -T0],
      "f_tau": [0.0, 0.0, 1.0, -DROOP]}
STRUCTURE = [[0, 1, 1, 0], [1, -1, 0, 0], [1, 1, 0, 1], [0, 1, 1, 1]]   # 1 where DC != 0 above
FAULTS = ("f_i", "f_theta", "f_x", "f_tau")
# the campaign's fault sizes: 2 A, one resolver revolution, 0.5 mm, 1 N m
SIZES = {"f_i": ("bias", 2.0), "f_theta": ("bias", 2 * math.pi), "f_x": ("bias", 0.5), "f_tau": ("offset", 1.0)}
# fault-free bound for a residual that must not move: noise and friction transients [r units]
QUIET = np.array([0.01, 0.02, 0.02, 0.02])
LINEAR_LIMIT = {"friction_scale": 0.0, "rate_max_mm_s": 1e6, "noise_scale": 0.0}


@pytest.fixture(scope="module")
def ema():
    return import_model_file(MODEL)


@pytest.fixture(scope="module")
def model():
    return load_model(str(MODEL))


@pytest.fixture(scope="module")
def sim(model):
    return model.simulator()


@pytest.fixture(scope="module")
def linear():
    return load_linear_model(f"{MODEL}:build_linear")


# ------------------------------------------------------------------ contract and linear analysis
def test_contract_and_declaration(model, linear):
    assert model.residuals == ("r1", "r2", "r3", "r4") and model.faults == FAULTS
    assert [list(r) for r in model.designed] == STRUCTURE == [list(r) for r in linear.designed]
    decl = model.declaration
    assert [p.name for p in decl.parameters] == ["kt_scale", "friction_scale", "load_scale", "trim_mm"]
    assert all("onset_s" in [p.name for p in k.parameters] for k in decl.fault_kinds)
    assert decl.fault("f_tau").kinds == ("offset", "torque_loss", "jam")
    for n in ("alpha", "beta", "gamma", "noise_scale"):
        assert n in model.param_names


def test_bank_realization_is_q(linear):
    """The block realization simulated (one minimal block per residual) equals Q(s) exactly."""
    bank = linear.filter_bank()
    ss = bank.ss
    assert ss.n_states == 1 + 1 + 2 + 3 and ss.is_stable()
    for sv in (sp.Rational(1, 3), 2 * sp.I, 17 * sp.I, sp.Integer(40), 300 * sp.I):
        exact = np.array(bank.Q.subs(s, sv).evalf(30), dtype=complex)
        z = complex(sv)
        num = ss.C @ np.linalg.solve(z * np.eye(ss.n_states) - ss.A, ss.B) + ss.D
        assert np.abs(num - exact).max() <= 1e-12 * max(1.0, np.abs(exact).max())



def test_minimal_realization_of_the_bank_is_q(linear):
    """tf_to_ss(Q) (the 14-state stacked forms, reduced) keeps every pole: 6 states, equal to Q(s)."""
    from wcopt.lti import tf_to_ss
    bank = linear.filter_bank()
    ss = tf_to_ss(bank.Q)
    assert ss.n_states == 6 and ss.is_stable()   # one fewer than the block form: a pole shared by residuals
    rng = np.random.default_rng(334)
    for w in np.concatenate([[0.0], 10 ** rng.uniform(-2, 4, 20)]):
        exact = np.array(bank.Q.subs(s, sp.I * sp.Float(w, 30)).evalf(30), dtype=complex)
        num = ss.C @ np.linalg.solve(1j * w * np.eye(ss.n_states) - ss.A, ss.B) + ss.D
        assert np.linalg.norm(num - exact, 2) <= 1e-8 * np.linalg.norm(exact, 2)

def test_linear_structure_and_dc_gains_are_derived_ones(linear):
    plant, bank = linear.plant(), linear.filter_bank()
    form = internal_form(plant, bank)
    assert structure_matrix(form).tolist() == STRUCTURE
    assert all(sp.cancel(e) == 0 for e in form.R["u"])                    # u decoupled exactly
    for i, f in enumerate(FAULTS):
        got = [float(sp.cancel(form.Rf[j, i]).subs(s, 0)) for j in range(4)]
        np.testing.assert_allclose(got, DC[f], rtol=1e-12, atol=1e-15, err_msg=f)
    # r2 sees f_theta through K_w h(s) s: 0 at DC, K_w a = 1 A/rad at high frequency (the -1 entry)
    assert sp.limit(form.Rf[1, 1], s, sp.oo) == 1


def test_signatures_report_agrees_with_designed(linear):
    """wcopt.signatures (as tests/test_signatures.py uses it): exact, numeric and designed S-bar agree."""
    rep = analyze(linear, pole=10.0)
    assert [list(r) for r in rep.structure_matrix] == STRUCTURE
    assert rep.structure_matrix_numeric == rep.structure_matrix
    assert rep.u_decoupled and rep.matches_designed
    bank_vs_afsm = rep.comparisons[0]
    assert [e.status for e in bank_vs_afsm.entries] == ["strongest"] * 4    # every row certified strongest


# ------------------------------------------------------------------ plant physics
def _roll(ema, model, overrides, u_mm, duration_s):
    """Integrate the model's own RK4 substep with the command held at u (no FDI, no noise)."""
    _, _, substep, _ = ema.build_functions()
    n = int(round(duration_s / (model.frame_s / model.n_substeps)))
    p = model.parameters([overrides])[0]
    roll = substep.mapaccum("roll", n)
    hold = ca.DM([u_mm, u_mm, 0.0, 0.0])
    xs, stall = roll(ca.DM.zeros(2), ca.repmat(hold, 1, n), ca.repmat(ca.DM(p), 1, n), ca.DM.zeros(1, n))
    return np.array(xs), np.array(stall).ravel()


def test_constant_current_steady_speed_from_torque_balance(ema, model):
    """Current held at its limit, no hinge load: K_t i = T_c tanh(w/w_s) + b w, so w = (K_t i - T_c)/b."""
    free = {"load_scale": 0.0, "i_max_A": 0.5, "omega_max_rad_s": 1e5, "rod_min_mm": -1e6, "rod_max_mm": 1e6}
    for fr in (1.0, 0.0):
        xs, stall = _roll(ema, model, {**free, "friction_scale": fr}, 1e5, 30.0)
        omega = xs[1, -1]
        expected = (KT * 0.5 - fr * TC) / B             # tanh(750 rad/s / 1 rad/s) = 1 in floating point
        assert omega == pytest.approx(expected * (1 - math.exp(-B / J * 30.0)), rel=2e-4)   # J/b = 3 s
        assert stall.all()                                # the current limit is active throughout


def test_constant_current_stalls_against_the_hinge_spring(ema, model):
    """Current held at 0.5 A against the hinge: at rest K_t i = k_theta theta (friction is 0 at rest)."""
    xs, _ = _roll(ema, model, {"i_max_A": 0.5, "omega_max_rad_s": 1e5}, 1e5, 40.0)
    theta = xs[0, -1]
    assert C * theta == pytest.approx(C * KT * 0.5 / K_TH, rel=1e-3)        # 0.63 mm of rod
    assert abs(xs[1, -1]) < 1e-3


def test_trim_equilibrium_and_quiet_start(model, sim, ema):
    """At a 5 mm trim the loop holds theta = LOOP u / (c (LOOP + k)) and every residual starts at 0."""
    assert ema.equilibrium(dict(model.param_defaults), 5.0) * C == pytest.approx(5.0 * T0, rel=1e-12)
    out = sim.run(model.parameters([{"trim_mm": 5.0, "noise_scale": 0.0}]), [1], 2.0, traces=True)
    assert np.abs(out.r[0]).max() < 1e-9 and not out.stall_count.any()


def test_nominal_residuals_stay_near_zero(model, sim, ema):
    """Fault-free, nominal plant, noise on: r1, r2, r4 at noise level; r3 only sees the unmodelled friction."""
    mvs = [ema.maneuver_parameters("doublet", amplitude_mm=2.0, onset_s=1.0, width_s=1.0),
           ema.maneuver_parameters("sine", amplitude_mm=2.0, onset_s=1.0, frequency_hz=1.0),
           ema.maneuver_parameters("step", amplitude_mm=-2.0, onset_s=1.0)]
    rows = [{**mv, "trim_mm": tr, "friction_scale": fr} for mv in mvs for tr in (-2.0, 2.0) for fr in (1.0, 0.0)]
    out = sim.run(model.parameters(rows), [1] * len(rows), 10.0, traces=True)
    assert not out.stall_count.any() and not out.diverged.any()
    peak = np.abs(out.r).max(axis=2)
    assert np.all(peak[:, [0, 1, 3]] < QUIET[[0, 1, 3]]), peak
    with_friction = np.array([r["friction_scale"] == 1.0 for r in rows])
    assert np.all(peak[with_friction, 2] <= 1.05 * TC)       # Coulomb torque while moving, filtered
    assert np.all(peak[~with_friction, 2] < QUIET[2])
    assert not np.isfinite(out.first_fire_s).any()            # no false alarm at the reference J_th


def test_linear_limit_matches_build_linear(model, sim, ema, linear):
    """Small amplitudes, friction off, no rate limit: the kernel's residuals are the linear model's.

    Tolerance, relative to each residual's largest response: right after a sensor step
    the monitor cannot tell where inside the 2 ms frame it happened (first-order hold of
    the samples, exact for ramps): up to 3 % (measured 1.9 %); from 0.5 s later within
    0.5 % (measured 0.17 %).
    """
    cases = [(ema.fault_parameters("bias", "f_i", amplitude=0.1, onset_s=1.0), Fault("f_i", "bias", 0.1, 1.0)),
             (ema.fault_parameters("bias", "f_theta", amplitude=0.5, onset_s=1.0), Fault("f_theta", "bias", 0.5, 1.0)),
             (ema.fault_parameters("bias", "f_x", amplitude=0.05, onset_s=1.0), Fault("f_x", "bias", 0.05, 1.0)),
             (ema.fault_parameters("offset", "f_tau", amplitude=0.1, onset_s=1.0), Fault("f_tau", "bias", 0.1, 1.0))]
    step = ema.maneuver_parameters("step", amplitude_mm=0.05, onset_s=1.0)
    P = model.parameters([{**LINEAR_LIMIT, **step}] + [{**LINEAR_LIMIT, **c} for c, _ in cases])
    out = sim.run(P, [1] * len(P), 4.0, traces=True)
    assert not out.stall_count.any()
    refs = [simulate(linear, Scenario(faults=(f,)), 4.0, model.frame_s).r for _, f in cases]
    scale = np.max([np.abs(r).max(axis=1) for r in refs], axis=0)
    # the command is decoupled: a 0.05 mm step (1 A of current demand) leaks below 0.1 %
    assert np.all(np.abs(out.r[0]).max(axis=1) <= 1e-3 * np.array([0.05, 1.0, KT * 1.0, 0.05]))
    late = out.t >= 1.5
    for k, ref in enumerate(refs, start=1):
        err = np.abs(out.r[k] - ref)
        assert np.all(err.max(axis=1) <= 0.03 * scale), (k, err.max(axis=1) / scale)
        assert np.all(err[:, late].max(axis=1) <= 0.005 * scale), (k, err[:, late].max(axis=1) / scale)


# ------------------------------------------------------------------ fault signatures in the nonlinear model
def test_each_fault_moves_the_residuals_of_its_column(model, sim, ema):
    """Campaign-size faults at a 2 mm trim: 1 entries settle at the hand DC gain, 0 entries stay at
    noise level, the -1 entry (r2, f_theta) is a transient that dies out.

    Coulomb friction is off, so that "noise level" means noise: with it, the rod's move after
    a rod-sensor bias costs r3 a filtered friction pulse of ~0.02 N m (unmodelled torque).
    """
    rows = [{"trim_mm": 2.0, "friction_scale": 0.0, **ema.fault_parameters(kind, f, amplitude=a, onset_s=4.0)}
            for f, (kind, a) in SIZES.items()]
    out = sim.run(model.parameters(rows), [1] * len(rows), 14.0, traces=True)
    late = out.t >= 10.0
    for b, f in enumerate(SIZES):
        amp = SIZES[f][1]
        for j in range(4):
            r = out.r[b, j]
            if STRUCTURE[j][FAULTS.index(f)] == 1:
                assert np.mean(r[late]) == pytest.approx(DC[f][j] * amp, rel=0.03, abs=0.5 * QUIET[j]), (f, j)
            elif STRUCTURE[j][FAULTS.index(f)] == 0:
                assert np.abs(r).max() < QUIET[j], (f, j, np.abs(r).max())
            else:
                assert np.abs(r).max() > 10 * QUIET[j] and np.abs(r[late]).max() < QUIET[j], (f, j)


def test_jam_and_torque_loss(model, sim, ema):
    """A jam while the surface moves fires r2, r3, r4 (the drive hits its current limit); half the
    torque constant lost at a 5 mm trim leaves r3 = k theta L/(1-L) = k theta."""
    sine = ema.maneuver_parameters("sine", amplitude_mm=2.0, onset_s=1.0, frequency_hz=0.5)
    rows = [{**sine, **ema.fault_parameters("jam", onset_s=4.0)},
            {"trim_mm": 5.0, "noise_scale": 0.0, **ema.fault_parameters("torque_loss", onset_s=2.0, loss=0.5)}]
    out = sim.run(model.parameters(rows), [1, 1], 12.0, traces=True)
    assert out.stall_count[0] > 0 and np.isfinite(out.first_fire_s[0, [1, 2, 3]]).all()
    assert 4.0 < np.nanmin(out.first_fire_s[0]) < 5.0
    gain = KT * 0.5 * KW * KPOS / C                                        # loop with half the torque
    theta = gain * 5.0 / (gain * C + K_TH)
    assert out.r[1, 2, -1] == pytest.approx(K_TH * theta, rel=1e-3)
    assert abs(out.r[1, 1, -1]) < 1e-6 and abs(out.r[1, 0, -1]) < 1e-9   # replica and kinematics unaffected


def test_bad_scenarios_name_the_scenario(model, sim, ema):
    with pytest.raises(SpecError, match=r"scenario 1: fault_onset_s = 30: fault onset is at or after the horizon"):
        sim.run(model.parameters([{}, ema.fault_parameters("bias", "f_x", amplitude=1.0, onset_s=30.0)]), [1, 1], 5.0)
    with pytest.raises(SpecError, match=r"scenario 0: fault_code = 9: unknown fault code"):
        sim.run(model.parameters([{"fault_code": 9.0}]), [1], 1.0)
    with pytest.raises(SpecError, match=r"scenario 0: fault_loss = 1.5: loss must be in \[0, 1\]"):
        sim.run(model.parameters([{"fault_loss": 1.5}]), [1], 1.0)


# ------------------------------------------------------------------ the campaign, end to end
def _cli(*argv):
    return subprocess.run([sys.executable, "-m", "wcopt.cli", *argv], capture_output=True, text=True, cwd=ROOT,
                          timeout=300)


def test_campaign_runs_gates_and_replays(tmp_path):
    """wcopt run campaigns/ema.yaml, gate against itself, replay the r1 J^f witness bit for bit.

    The confirmation asks for fewer fresh realizations than the shipped file (14, not 688): the test
    is about the model going through the engine, and tests/test_confirm.py about the confirmation.
    """
    import yaml

    from wcopt.export import read_thresholds
    c = yaml.safe_load(CAMPAIGN.read_text())
    c["model"] = str(MODEL)
    c["noise"] = {**c["noise"], "coverage": {"p": 0.2, "beta": 0.05, "candidates": 1}}
    camp = tmp_path / "ema.yaml"
    camp.write_text(yaml.safe_dump(c, sort_keys=False))
    out = tmp_path / "ema"
    res = _cli("run", str(camp), "--out", str(out), "--quiet", "--no-report")
    assert res.returncode == 0, res.stderr
    ts = read_thresholds(out / "thresholds.yaml")
    assert ts.all_feasible
    for r in ts.residuals:
        assert r.j_false < r.threshold <= r.j_detect and r.margin > 0, r.residual
    res = _cli("gate", str(out / "thresholds.yaml"), "--baseline", str(out / "thresholds.yaml"))
    assert res.returncode == 0 and "PASSED" in res.stdout, res.stdout + res.stderr
    res = _cli("simulate", str(MODEL), "--witness", f"{out / 'thresholds.yaml'}:r1:false")
    assert res.returncode == 0 and "identical" in res.stdout, res.stdout + res.stderr
    res = _cli("simulate", str(MODEL), "--witness", f"{out / 'thresholds.yaml'}:r3:detect", "--json")
    assert res.returncode == 0 and json.loads(res.stdout)["witness"]["identical"], res.stdout + res.stderr


def test_signatures_cli_on_the_linearization():
    """wcopt signatures on build_linear: the exact structure (derived in the model docstring) and the model's S-bar."""
    res = _cli("signatures", f"{MODEL}:build_linear", "--json")
    assert res.returncode == 0, res.stderr
    report = json.loads(res.stdout)
    assert report["structure_matrix"] == [[0, 1, 1, 0], [1, "t", 0, 0], [1, 1, 0, 1], [0, 1, 1, 1]]
    assert report["numeric_agrees"] and report["u_decoupled"] and report["matches_model_designed"]
    res = _cli("signatures", str(MODEL))
    assert res.returncode == 2 and "needs a linear model" in res.stderr
