"""CTQs (MODEL.md 4): definitions, settling guard, table 4, physical directions."""
import dataclasses
import json
import math
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

import highfid
from highfid import Params, ctq, scenarios as S, simulate
from highfid.calibration import load_tests, strict_neutral_pressures

MAX_TORQUE_320BAR = 49e-6 * 320e5 / (2 * math.pi)     # 249.6 N m (paper table 3)


def test_guard_rejects_a_window_that_has_not_settled():
    prm = Params.nominal()
    sc = S.to_neutral(prm, 1, window_s=0.05)        # windows right after the destroke
    sc = dataclasses.replace(sc, t_end=sc.meta["neutral_start"] + 0.1,
                             meta=dict(sc.meta, neutral_window=(sc.meta["neutral_start"] + 0.05,
                                                                sc.meta["neutral_start"] + 0.1)))
    sig = simulate(prm, sc).signals
    a, b = sc.meta["neutral_window"]
    with pytest.raises(ctq.NotSettledError):
        ctq.settled_value(ctq.neutral_pressure_psi, sig, a, b, "neutral", strict=True)


def test_guard_accepts_a_steady_signal_and_counts_whole_revolutions():
    t = np.linspace(0, 2, 20001)
    theta = 2 * np.pi * 10 * t                        # 10 rev/s
    sig = pd.DataFrame({"p1_bar": 20 + 0.1 * np.sin(2 * np.pi * 90 * t), "p2_bar": 18.0,
                        "theta_p_rad": theta, "theta_m_rad": 0.0}, index=t)
    v, ok = ctq.settled_value(ctq.neutral_pressure_psi, sig, 1.5, 2.0, "n", strict=True)
    assert ok and v == pytest.approx(2e5 / 6894.757, rel=1e-3)
    m = ctq.whole_revolutions(t, theta, 1.43, 2.0)
    assert (theta[m][-1] - theta[m][0]) / (2 * np.pi) == pytest.approx(5.0, abs=1e-3)


def test_neutral_mean_of_a_creeping_motor_is_over_whole_pitches():
    """A motor creeping at 0.4 rad/s whose loop pressure repeats with its pitch (pi / z of
    shaft angle) and hunts at an unrelated 4.37 Hz: the CTQ is the mean over whole
    cycles (2 bar), not the partial-cycle mean of a fixed 2 s window."""
    t = np.linspace(0, 6, 60001)
    thm = 0.4 * t
    dp = 2.0 + 0.05 * np.sin(2 * np.pi * thm / ctq.MOTOR_PITCH_RAD) \
        + 0.3 * np.sin(2 * np.pi * 4.37 * t)
    sig = pd.DataFrame({"p1_bar": 18.0 + dp, "p2_bar": 18.0, "theta_p_rad": 160.0 * t,
                        "theta_m_rad": thm}, index=t)
    regime, speed = ctq.neutral_regime(sig, 4.0, 6.0)
    assert regime == "creeping" and speed == pytest.approx(0.4)
    plain = float(np.mean(dp[t >= 4.0])) * 1e5 / 6894.757
    exact = 2e5 / 6894.757
    assert abs(plain - exact) > 0.01                  # a fixed window is off
    assert ctq.neutral_pressure_psi(sig, 4.0, 6.0) == pytest.approx(exact, abs=0.005)
    # a motor that creeps but turns by less than a pitch asks for a longer window
    slow = sig.assign(theta_m_rad=0.02 * t)
    with pytest.raises(ctq.CreepTooSlowError) as err:
        ctq.neutral_pressure_psi(slow, 4.0, 6.0)
    assert err.value.needed_s == pytest.approx(1.1 * ctq.MOTOR_PITCH_RAD / 0.02)


def test_calibrated_nominal_reproduces_table_4():
    """Issue 7: every case of table 4 within 3 %, each speed's mean within 2 %, and the
    neutral pressure falls from 710 to 1525 rpm as in the test."""
    means = []
    for tc in load_tests():
        prm = Params.nominal().replace(pump_speed_rpm=tc.pump_speed_rpm,
                                       load_pressure_psi=tc.load_pressure_psi)
        fn, rn = strict_neutral_pressures(prm)
        assert 0.5 * (fn + rn) == pytest.approx(tc.test_avg_psi, rel=0.02)
        assert fn == pytest.approx(tc.test_avg_psi, rel=0.03)
        assert rn == pytest.approx(tc.test_avg_psi, rel=0.03)
        means.append((tc.pump_speed_rpm, 0.5 * (fn + rn)))
    means.sort()
    assert means[0][1] > means[-1][1]


def test_forward_and_reverse_settle_in_the_same_equilibrium():
    """The neutral state is a property of the design (MODEL.md 2.3): from full forward and
    from full reverse the loop settles at the same pressure, on the same side."""
    prm = Params.nominal()
    fn, ok_f, res_f = ctq.settled_neutral(prm, 1)
    rn, ok_r, res_r = ctq.settled_neutral(prm, -1)
    assert fn == pytest.approx(rn, abs=0.05)
    a, b = res_f.scenario.meta["neutral_window"]
    side_f = np.sign((res_f.signals.p1_bar - res_f.signals.p2_bar).loc[a:b].mean())
    a, b = res_r.scenario.meta["neutral_window"]
    side_r = np.sign((res_r.signals.p1_bar - res_r.signals.p2_bar).loc[a:b].mean())
    assert side_f == side_r == np.sign(prm.servo_null_offset)


def _start_torque(prm):
    return ctq.starting_torque_nm(simulate(prm, S.start_from_rest(prm)).signals)


def test_starting_torque_rises_with_line_stiffness_and_stroke_rate_below_relief():
    base = Params.nominal()
    t0 = _start_torque(base)
    stiff = _start_torque(base.replace(line_volume=0.25e-3))
    fast = _start_torque(base.replace(control_orifice_area=9e-6))
    assert stiff > t0 and fast > t0
    for t in (t0, stiff, fast):
        assert 0 < t <= MAX_TORQUE_320BAR


def test_more_motor_breakaway_torque_raises_neutral_pressure():
    base = Params.nominal()
    more = base.replace(motor_breakaway_torque=base.motor_breakaway_torque * 1.3)
    assert ctq.neutral_pressure_fn_psi(more) > ctq.neutral_pressure_fn_psi(base)


def test_evaluate_ctqs_at_nominal_is_finite_and_physical():
    r = highfid.evaluate_ctqs(Params.nominal())
    assert set(highfid.CTQ_NAMES) <= set(r)
    assert 0 < r["neutral_pressure_fn_psi"] < 200 and 0 < r["neutral_pressure_rn_psi"] < 200
    assert 0 < r["starting_torque_nm"] <= MAX_TORQUE_320BAR
    # at least the kinematic ripple of 9 pistons, 1.527 %
    assert 1.527 < r["torque_ripple_pct"] < 50
    assert r["wall_s"] > 0


def test_hst_ctq_json_and_bad_input():
    out = subprocess.run([sys.executable, "-m", "pipelines.cli", "ctq", "--json", "--set",
                          "pump_speed_rpm=1525"], capture_output=True, text=True, check=True)
    d = json.loads(out.stdout)
    assert set(highfid.CTQ_NAMES) <= set(d) and "params" in d and "wall_s" in d
    bad = subprocess.run([sys.executable, "-m", "pipelines.cli", "ctq", "--set",
                          "pump_speed_rpm=12"], capture_output=True, text=True)
    assert bad.returncode == 2 and "pump_speed_rpm" in bad.stderr and "Traceback" not in bad.stderr


@pytest.mark.parametrize("corner", ["lo", "hi"])
def test_ctqs_finite_and_physical_at_the_corners_of_the_design_space(corner):
    """Issue 3: every parameter of the shipped design space at its lower (upper) bound."""
    from dataset.space import DesignSpace
    space = DesignSpace.default()
    values = {n: getattr(space.parameter(n), corner) for n in space.names}
    r = highfid.evaluate_ctqs(space.params_for(values), strict=False)
    assert all(math.isfinite(r[k]) for k in highfid.CTQ_NAMES)
    assert 0 < r["neutral_pressure_fn_psi"] < 300 and 0 < r["neutral_pressure_rn_psi"] < 300
    assert 0 < r["starting_torque_nm"] <= MAX_TORQUE_320BAR
    assert 1.527 < r["torque_ripple_pct"] < 50


def test_no_ctq_moves_with_the_smoothing_scales():
    """MODEL.md 6 / issue 7: halving or doubling every smoothing scale moves no CTQ by more
    than 0.1 psi or 0.5 % (the scales are numerical, ``smooth.SmoothingScales``)."""
    prm = Params.nominal()
    ref = highfid.evaluate_ctqs(prm)
    for factor in (0.5, 2.0):
        r = highfid.evaluate_ctqs(prm, highfid.SolverSettings(smoothing=factor))
        for k in highfid.CTQ_NAMES:
            tol = 0.1 if k.startswith("neutral") else 5e-3 * abs(ref[k])
            assert abs(r[k] - ref[k]) <= tol, (factor, k, ref[k], r[k])


@pytest.mark.parametrize("speed_rpm", [710.0, 1525.0])
def test_the_neutral_pressure_forgets_the_loaded_phase(speed_rpm):
    """A unique equilibrium forgets where it came from: 600 or 1500 psi before the
    destroke give the same neutral pressure within 0.2 psi (issue 7)."""
    prm = Params.nominal().replace(pump_speed_rpm=speed_rpm)
    values = [ctq.neutral_pressure_fn_psi(prm.replace(load_pressure_psi=load))
              for load in (600.0, 1500.0)]
    assert abs(values[0] - values[1]) <= 0.2, values


@pytest.mark.slow
def test_calibration_cross_validates_within_five_percent():
    """Issue 7: the friction level calibrated on one speed of table 4 alone (the null
    offset at its prior) predicts the other speed within 5 %. (Two calibrations, 54 s:
    in `make test-slow`; the calibrated nominal's table 4 stays in `make test`.)"""
    from highfid.calibration import cross_validate
    rows = cross_validate(load_tests())
    assert len(rows) == 2
    for r in rows:
        assert abs(r["error_mean_pct"]) < 5.0, r


@pytest.mark.parametrize("slip", [0.005, 0.01])
def test_ripple_averages_whole_beats_of_the_pump_and_motor_ripple(slip):
    """A motor torque with its own order-2z ripple and the pump's order-z and 2z
    pulsation, the pump faster than the motor by a leakage slip (about 1 % in the
    default space): single revolutions' peak-to-peak swing with the beat, so a mean over
    the whole revolutions of a fixed window (the CTQ's 2 s) moves with where the window
    ends; over whole beats (BEAT_PERIOD_RAD of the angle the pump gains) it moves by at
    most half of that."""
    t = np.linspace(0.0, 6.0, 600001)
    thm = 2 * np.pi * 25.0 * t
    thp = thm * (1.0 + slip)
    tq = (50.0 + 0.4 * np.sin(18 * thm) + 0.3 * np.sin(18 * thp + 0.7)
          + 0.15 * np.sin(9 * thp + 0.2))
    sig = pd.DataFrame({"motor_torque_nm": tq, "theta_m_rad": thm, "theta_p_rad": thp},
                       index=t)
    w = S.RIPPLE_WINDOW_S
    ends = np.linspace(5.0, 6.0, 21)
    beat = [ctq.torque_ripple_pct(sig, e - w, e) for e in ends]

    def by_revolutions(e):
        m = ctq.whole_revolutions(t, thm, e - w, e)
        rev = np.floor((thm[m] - thm[m][0]) / (2 * np.pi) + 1e-9).astype(int)
        pp = [np.ptp(tq[m][rev == k]) for k in range(int(rev.max()))]
        return 100 * np.mean(pp) / tq[m].mean()

    plain = [by_revolutions(e) for e in ends]
    assert np.ptp(plain) / np.mean(plain) > 0.004
    assert np.ptp(beat) < np.ptp(plain) / 2


def test_the_start_ends_after_its_peak_with_the_peak_of_the_full_run():
    """``ctq.run_start`` stops once the torque has rung down below its peak; the start's
    peak is the one of the full START_RUN_S run (it never comes back)."""
    for kw in ({}, {"pump_speed_rpm": 700.0}):
        prm = Params.nominal().replace(**kw)
        short = ctq.run_start(prm)
        full = simulate(prm, S.start_from_rest(prm))
        assert short.scenario.t_end < 0.6 * full.scenario.t_end
        assert ctq.starting_torque_nm(short.signals) == pytest.approx(
            ctq.starting_torque_nm(full.signals), rel=1e-4)
