"""A motor that creeps by less than a pitch in the longest neutral window (MODEL.md 4):
the sub-pitch estimate (``highfid.pitch_fit``) and where ``ctq`` uses it."""
import math

import numpy as np
import pandas as pd
import pytest

import highfid
from highfid import ctq, friction, pitch_fit
from highfid.params import PSI

P = math.pi / 9                      # the motor's piston pitch
Z = 9


def _high_side_arm(theta, index):
    """Sum of cos(theta_i) over the pistons on kidney A (centred on ``index``), straight
    from the geometry of MODEL.md 1: piston i at theta + 2 pi i / z."""
    th = theta + 2 * np.pi * np.arange(Z) / Z
    on_a = np.cos(th - index) > 0
    return float(np.sum(np.cos(th[on_a])))


@pytest.mark.parametrize("index", [0.0, 0.05, -0.08])
def test_kinematic_ripple_is_the_torque_arm_of_the_pistons_on_one_kidney(index):
    """dp times the arm of the pistons on the high kidney is the motor's hydraulic torque;
    for 9 pistons that arm is M cos(index + phi), the same M with 4 or 5 pistons on the
    kidney, and it has its cusps where a piston crosses a dead centre."""
    m = 1.0 / (2.0 * math.sin(math.pi / (2 * Z)))
    rng = np.random.default_rng(1)
    for theta in rng.uniform(-4.0, 4.0, 200):
        phi = pitch_fit.pitch_offset(theta, index)
        if abs(abs(phi) - P / 2) < 1e-6:
            continue
        assert _high_side_arm(theta, index) == pytest.approx(
            m * pitch_fit.kinematic_ripple(theta, index), rel=1e-12)
    # +-0.76 % about the mean: the kinematic ripple of MODEL.md 6, 1.527 % peak to peak
    k = pitch_fit.kinematic_ripple(np.linspace(0, P, 10001))
    assert (k.max() - k.min()) / k.mean() == pytest.approx(0.01527, abs=2e-5)


@pytest.mark.parametrize("index", [0.0, 0.05])
def test_mean_inverse_ripple_is_the_pitch_mean_of_one_over_k(index):
    th = index + (np.arange(200000) + 0.5) / 200000 * P
    assert pitch_fit.mean_inverse_ripple(index) == pytest.approx(
        float(np.mean(1.0 / pitch_fit.kinematic_ripple(th, index))), rel=1e-9)


def _creep(level, a, kappa, t_end, theta0=0.0, dt=2e-3, pump_rev_s=25.0):
    """Signals of a motor held at dp = level / k(theta) (its sliding friction), creeping at
    omega = a - kappa dp (the residual pump flow less the leakage, which grows with dp),
    plus a pump ripple: theta(t) from t(theta) = integral of dtheta / omega."""
    th = theta0 + np.linspace(0.0, 6 * P, 600001)
    omega = a - kappa * level / pitch_fit.kinematic_ripple(th)
    reach = np.concatenate([[0.0], np.cumsum(np.diff(th) / np.maximum(omega[1:], 1e-12))])
    t = np.arange(0.0, t_end, dt)
    theta = np.interp(t, reach, th)
    thp = 2 * np.pi * pump_rev_s * t
    dp = level / pitch_fit.kinematic_ripple(theta) + 0.3 * np.sin(9 * thp)
    return t, thp, theta, dp


def _whole_pitch_time_mean(t, theta, dp, t_end, pitches):
    """Plain time mean of dp over the last ``pitches`` whole pitches before ``t_end``."""
    th_end = np.interp(t_end, t, theta)
    t0 = np.interp(th_end - pitches * P, theta, t)
    m = (t >= t0) & (t <= t_end)
    return float(np.mean(dp[m]))


def test_sub_pitch_estimate_of_a_creep_slowed_by_leakage_matches_its_whole_pitch_mean():
    """Half a pitch of a motor that slows where dp is high: the estimate from it is the time
    mean over whole pitches (which lies above the pitch-angle mean: the motor dwells where
    dp is high), within its own bound, and the bound is a small fraction of a psi; the
    plain mean of the half pitch is further off than the bound."""
    level, kappa = 30.0, 0.0073                      # kappa as measured (pitch_fit)
    a = 0.010 + kappa * level * pitch_fit.mean_inverse_ripple()   # about 0.01 rad/s
    t, thp, theta, dp = _creep(level, a, kappa, 200.0)
    t_end = float(np.interp(theta[0] + 4.3 * P, theta, t))
    truth = _whole_pitch_time_mean(t, theta, dp, t_end, 3)
    angle_mean = level * pitch_fit.mean_inverse_ripple()
    assert truth - angle_mean > 0.01                 # the time weighting is not negligible
    for end_pitch in (4.3, 4.6, 4.9):
        t_end = float(np.interp(theta[0] + end_pitch * P, theta, t))
        t_start = float(np.interp(theta[0] + (end_pitch - 0.5) * P, theta, t))
        e = pitch_fit.sub_pitch_neutral(t, thp, theta, dp, t_start, t_end)
        assert e.pitches == pytest.approx(0.5, abs=0.01) and not e.stalls
        assert abs(e.value_psi - truth) <= e.bound_psi < 0.05, (end_pitch, e, truth)
        assert e.kappa_rad_s_psi == pytest.approx(kappa, rel=0.05)
        plain = float(np.mean(dp[(t >= t_start) & (t <= t_end)]))
        assert abs(plain - truth) > e.bound_psi


def test_sub_pitch_estimate_of_a_motor_slowing_to_a_stop_is_the_pressure_it_stops_at():
    """A creep speed that vanishes within the pitch (the flow balance reaches zero at
    dp_s below the pitch's largest dp): the motor stops where dp = dp_s and the loop holds
    dp_s; the window of its approach gives dp_s within the bound, flagged ``stalls``."""
    level, kappa = 29.72, 0.0097                     # kappa as measured (pitch_fit)
    dp_s = 30.08                                     # below the cusp, level / cos(pi/18)
    t, thp, theta, dp = _creep(level, kappa * dp_s, kappa, 120.0)
    e = pitch_fit.sub_pitch_neutral(t, thp, theta, dp, 10.0, 40.0)
    assert e.stalls and e.pitches < 0.5
    assert abs(e.value_psi - dp_s) <= e.bound_psi < 0.2
    assert abs(float(np.mean(dp[(t >= 10.0) & (t <= 40.0)])) - dp_s) > e.bound_psi


def _signals(t, theta_m, dp_bar, theta_p=None):
    return pd.DataFrame({"p1_bar": 18.0 + dp_bar, "p2_bar": 18.0, "theta_m_rad": theta_m,
                         "theta_p_rad": 160.0 * t if theta_p is None else theta_p}, index=t)


def test_neutral_pressure_psi_uses_the_sub_pitch_estimate_only_for_a_too_slow_creep():
    t = np.linspace(0.0, 6.0, 60001)
    dp = 2.0 + 0.05 * np.sin(2 * np.pi * 4.37 * t)
    for thm in (0.4 * t, 1e-4 * t):                  # creeping whole pitches; stalled
        sig = _signals(t, thm, dp)
        assert ctq.neutral_pressure_psi(sig, 4.0, 6.0, sub_pitch=True) == \
            ctq.neutral_pressure_psi(sig, 4.0, 6.0)
    thm = 0.02 * t                                   # 0.11 pitch in the window
    level = 2.0 * 1e5 / PSI
    sig = _signals(t, thm, level / pitch_fit.kinematic_ripple(thm) * PSI / 1e5)
    with pytest.raises(ctq.CreepTooSlowError):
        ctq.neutral_pressure_psi(sig, 4.0, 6.0)
    assert ctq.neutral_pressure_psi(sig, 4.0, 6.0, sub_pitch=True) == pytest.approx(
        level * pitch_fit.mean_inverse_ripple(), abs=1e-3)


# fd074b5c05e4575a of the default space (it creeps 0.7 pitch in 30 s) with a larger null
# offset of its spring: a larger residual flow, so the motor turns 1.1-1.3 pitches in the
# default window, slowly (about 0.05 rad/s), and the window is lengthened to two
SLOW_CREEP = {"pump_speed_rpm": 903.433, "load_pressure_psi": 1369.56,
              "servo_spring_rate": 57869.6, "servo_damping": 2092.63,
              "notch_length": 0.197588, "pump_plate_index": 0.0315293,
              "pump_piston_clearance": 1.14059e-05, "motor_coulomb_torque": 0.995241,
              "line_volume": 0.000524224, "bulk_modulus": 1312510000.0,
              "viscosity": 0.0288531}


@pytest.mark.parametrize("null_offset", [7.5e-5, 7.0e-5])
def test_sub_pitch_estimate_agrees_with_the_whole_pitch_mean_of_a_slow_creep(null_offset):
    """Where both exist: the estimate from the last half pitch of a slowly creeping run
    matches the run's whole-pitch CTQ and the Hann mean over the doubled window (more
    than two pitches) within its own bound, and that bound is a small fraction of a psi."""
    from dataset.space import DesignSpace
    prm = DesignSpace.default().params_for({**SLOW_CREEP, "servo_null_offset": null_offset})
    info = {}
    # at the reference formulation's step: with the fast formulation's doubled neutral
    # step the whole-pitch mean of this run moves by 0.004 psi (the estimate by 0.001),
    # too close to the estimate's bound (0.0055 psi) to test the bound against it
    value, ok, res = ctq.settled_neutral(
        prm, 1, highfid.SolverSettings(formulation="reference"), info=info)
    assert ok and info["method"] == "whole cycles"
    sig, (a, b) = res.signals, res.scenario.meta["neutral_window"]
    t, th = sig.index.values, sig["theta_m_rad"].values
    # the window is lengthened to hold ctq.HANN_PITCHES whole pitches, up to the longest
    pitches = (np.interp(b, t, th) - np.interp(a, t, th)) / P
    assert 1.0 <= pitches < 3.0
    assert pitches >= ctq.HANN_PITCHES or b - a >= ctq.MAX_NEUTRAL_WINDOW_S - 1e-9
    assert (np.interp(b, t, th) - np.interp(2 * a - b, t, th)) / P >= 2.0
    hann = ctq.neutral_pressure_psi(sig, 2 * a - b, b)
    t_half = float(np.interp(np.interp(b, t, th) - 0.5 * P, th, t))
    e = pitch_fit.sub_pitch_neutral_of(sig, t_half, b, prm.motor_plate_index)
    assert e.pitches == pytest.approx(0.5, abs=0.02)
    assert e.bound_psi < 0.05
    assert abs(e.value_psi - value) <= e.bound_psi, (e, value)
    assert abs(e.value_psi - hann) <= e.bound_psi, (e, hann)


# designs of the default space whose forward run failed with "the motor creeps ... less
# than 1 pitches (longest window 30 s)" before the sub-pitch estimate (a 400-design set)
SUB_PITCH_DESIGNS = {
    "fd074b5c05e4575a": {
        'pump_speed_rpm': 903.4333299544255, 'load_pressure_psi': 1369.5559803858312,
        'servo_spring_rate': 57869.58809120753, 'servo_null_offset': 6.659125170166945e-05,
        'servo_damping': 2092.628164868589, 'notch_length': 0.19758758710118624,
        'pump_plate_index': 0.031529284096388076,
        'pump_piston_clearance': 1.1405853364944511e-05,
        'motor_coulomb_torque': 0.9952408905217952, 'line_volume': 0.000524224122532622,
        'bulk_modulus': 1312506889.6401076, 'viscosity': 0.028853088099659845},
    "6fd2eeba18786d5f": {
        'pump_speed_rpm': 1367.2718749319806, 'load_pressure_psi': 892.7480845617334,
        'servo_spring_rate': 61401.887478481316, 'servo_null_offset': 5.90824761230853e-05,
        'servo_damping': 2040.5511947148018, 'notch_length': 0.2049989630549126,
        'pump_plate_index': 0.03259165925262184,
        'pump_piston_clearance': 1.4238769137637918e-05,
        'motor_coulomb_torque': 0.8784113438743768, 'line_volume': 0.0005926949812080841,
        'bulk_modulus': 1508715369.0470483, 'viscosity': 0.020145301147395232},
    "56fd6f294dfb214f": {
        'pump_speed_rpm': 1265.9035497560599, 'load_pressure_psi': 960.8813980478792,
        'servo_spring_rate': 51629.40653745661, 'servo_null_offset': 5.615567484974726e-05,
        'servo_damping': 1744.579341053046, 'notch_length': 0.17672413757269773,
        'pump_plate_index': 0.021750724327834134,
        'pump_piston_clearance': 1.0122372579876584e-05,
        'motor_coulomb_torque': 0.9629183375347407, 'line_volume': 0.00038582348624558973,
        'bulk_modulus': 1510566766.866673, 'viscosity': 0.021476638475999472},
    "3af60341914fe85d": {
        'pump_speed_rpm': 1087.0747358911187, 'load_pressure_psi': 1226.139336343349,
        'servo_spring_rate': 59410.78400615794, 'servo_null_offset': 6.553998509363047e-05,
        'servo_damping': 1711.6409915489783, 'notch_length': 0.14795875295933725,
        'pump_plate_index': 0.02555975758592205,
        'pump_piston_clearance': 1.3838430105549545e-05,
        'motor_coulomb_torque': 1.1278867190893773, 'line_volume': 0.000564889068081789,
        'bulk_modulus': 1495404202.3369899, 'viscosity': 0.023598041350312057},
}


@pytest.mark.slow
@pytest.mark.parametrize("sample_id", list(SUB_PITCH_DESIGNS))
def test_a_design_creeping_less_than_a_pitch_in_the_longest_window_labels(sample_id):
    """MODEL.md 4: no design goes unlabelled for want of a pitch. The forward neutral
    pressure comes from the sub-pitch estimate with a bound under 0.2 psi. A neutral
    pressure of a motor that creeps lies where its sliding friction puts it: at or above
    2 pi T_s / D_m (the pitch-angle mean; the time mean weights the slow, high-dp part of
    the pitch more) and at most the dp at the cusp of the kinematic ripple. These designs
    sit at the border of stalling, so the reverse run may stall instead (the forward
    run's loaded phase sets the motor going; 6fd2eeba18786d5f's reverse run stalls at
    27.11 psi, where its forward one creeps at 27.31). A stalled motor is held by its
    breakaway friction: at most 2 pi T_s / D_m."""
    from dataset.space import DesignSpace
    from highfid.settling import STALLED_METHOD, settled_neutral
    prm = DesignSpace.default().params_for(SUB_PITCH_DESIGNS[sample_id])
    r = highfid.evaluate_ctqs(prm, strict=False)
    reverse = {}          # the reverse run again, for how its label was made
    rn, _, _ = settled_neutral(prm, -1, None, False, info=reverse)
    assert rn == r["neutral_pressure_rn_psi"]
    stalled = {"neutral_pressure_fn_psi": False,
               "neutral_pressure_rn_psi": reverse["method"] == STALLED_METHOD}
    # every CTQ settled, so strict mode returns the same numbers (it raises only where a
    # flag is False)
    assert all(r[f"{k}_settled"] for k in highfid.CTQ_NAMES), r
    assert all(math.isfinite(r[k]) for k in highfid.CTQ_NAMES)
    assert 0.0 < r["neutral_pressure_fn_psi_error_bound_psi"] < 0.2    # sub-pitch estimate
    sliding = prm.motor_breakaway_torque + friction.G_FLOOR
    angle_mean = 2 * math.pi * sliding / prm.motor_displacement / PSI
    cusp = angle_mean * (math.sin(P / 2) / (P / 2)) / math.cos(P / 2)
    for k in ("neutral_pressure_fn_psi", "neutral_pressure_rn_psi"):
        if stalled[k]:
            assert r[k] <= angle_mean * 1.005, (k, r[k], angle_mean)
        else:
            assert angle_mean * 0.999 <= r[k] <= cusp * 1.005, (k, r[k], angle_mean, cusp)
