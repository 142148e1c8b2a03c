"""The checks of MODEL.md section 6 on full piston-resolved runs, plus sign conventions."""
import dataclasses
import glob
import math
import os

import numpy as np
import pytest

import highfid
from highfid import Params, SimulationError, SolverSettings, scenarios as S, simulate
from highfid.ctq import whole_revolutions
from highfid.fluid import bulk_modulus
from highfid.params import RPM
from highfid.profiles import Inputs, Profile
from highfid.scenarios import Scenario
from highfid.smooth import SMOOTHING

Z = 9
KINEMATIC_RIPPLE = math.pi / (2 * Z) * math.tan(math.pi / (4 * Z))   # 1.527 %


def _start(prm, direction=1, t_end=0.35):
    i = Profile.points((0.0, 0.0), (0.02, 0.0), (0.03, prm.stroke_current))
    zero = Profile.constant(0.0)
    inp = Inputs(forward_current=i if direction > 0 else zero,
                 reverse_current=i if direction < 0 else zero,
                 pump_speed_rpm=Profile.constant(prm.pump_speed_rpm))
    return Scenario("start", inp, t_end=t_end, output_dt=1e-4)


REQUIRED = ("p1_bar", "p2_bar", "pc_bar", "alpha_deg", "omega_m_rpm", "motor_torque_nm",
            "pump_flow_lpm", "ipor1_flow_lpm", "ipor2_flow_lpm", "charge_relief_flow_lpm",
            "check1_flow_lpm", "check2_flow_lpm", "flush1_flow_lpm", "flush2_flow_lpm")


@pytest.mark.parametrize("direction", [1, -1])
def test_sign_conventions_forward_and_reverse(direction):
    """MODEL.md 1: alpha > 0 -> port B delivers into side 1, side 1 high, motor turns +."""
    prm = Params.nominal()
    sig = simulate(prm, _start(prm, direction)).signals
    for c in REQUIRED:
        assert c in sig and np.isfinite(sig[c]).all(), c
    end = sig.iloc[-200:]
    assert np.sign(end.alpha_deg.mean()) == direction
    assert np.sign(end.pump_flow_lpm.mean()) == direction
    assert np.sign((end.p1_bar - end.p2_bar).mean()) == direction
    assert np.sign(end.omega_m_rpm.mean()) == direction
    assert np.sign(end.motor_torque_nm.mean()) == direction
    # the charge pump feeds the low side through its check valve
    low_check = end.check2_flow_lpm if direction > 0 else end.check1_flow_lpm
    high_check = end.check1_flow_lpm if direction > 0 else end.check2_flow_lpm
    assert low_check.mean() > 0.1 and abs(high_check).max() < 1e-6


def _steady(prm, t_end=0.5):
    sc = S.ripple(prm)
    return dataclasses.replace(sc, t_end=t_end)


@pytest.fixture(scope="module")
def stiff_run():
    """Stiff fluid, no air, tight clearances, light load: the kinematic limit."""
    prm = Params.nominal().replace(bulk_modulus=3e9, air_fraction=1e-6,
                                   pump_piston_clearance=4e-6, motor_piston_clearance=4e-6,
                                   load_pressure_psi=150.0)
    return prm, simulate(prm, _steady(prm)).signals


def _window(sig, t0, angle="theta_p_rad"):
    return whole_revolutions(sig.index.values, sig[angle].values, t0, sig.index[-1])


def test_mean_pump_flow_is_the_displacement_law(stiff_run):
    prm, sig = stiff_run
    m = _window(sig, 0.3)
    alpha = np.deg2rad(sig.alpha_deg[m].mean())
    a_p = math.pi * prm.pump_piston_diameter ** 2 / 4
    law = Z * a_p * 2 * prm.pump_pitch_radius * math.tan(alpha) * prm.pump_speed_rpm / 60
    assert sig.pump_flow_lpm[m].mean() / 60000 == pytest.approx(law, rel=5e-3)


def _order_amplitudes(sig, m, column, angle):
    """Amplitudes of the shaft orders of ``column`` resampled on whole revolutions."""
    th = np.abs(sig[angle].values[m] - sig[angle].values[m][0])
    n_rev = int(round(th[-1] / (2 * np.pi)))
    grid = np.linspace(0, n_rev * 2 * np.pi, n_rev * 720, endpoint=False)
    x = np.interp(grid, th, sig[column].values[m])
    spec = np.abs(np.fft.rfft(x - x.mean())) * 2 / x.size
    return lambda order: spec[order * n_rev], x


def test_flow_ripple_is_at_order_2z_in_the_stiff_limit(stiff_run):
    """The kinematic law itself (1.527 %) is checked on the piston kinematics in
    test_highfid_components; here the full run's delivery ripples at order 2z."""
    prm, sig = stiff_run
    m = _window(sig, 0.3)
    amp, x = _order_amplitudes(sig, m, "pump_flow_lpm", "theta_p_rad")
    orders = [amp(k) for k in range(1, 4 * Z + 1)]
    assert int(np.argmax(orders)) + 1 == 2 * Z
    assert amp(2 * Z) > 3 * amp(Z)
    assert (x.max() - x.min()) / x.mean() > KINEMATIC_RIPPLE      # never below kinematics


def test_order_z_appears_with_compressibility_and_load(stiff_run):
    prm, sig = stiff_run
    amp_s, _ = _order_amplitudes(sig, _window(sig, 0.3), "pump_flow_lpm", "theta_p_rad")
    nom = Params.nominal()
    sig_n = simulate(nom, _steady(nom)).signals
    amp_n, _ = _order_amplitudes(sig_n, _window(sig_n, 0.3), "pump_flow_lpm", "theta_p_rad")
    assert amp_n(Z) / amp_n(2 * Z) > 3 * amp_s(Z) / amp_s(2 * Z)


def test_motor_mean_torque_without_friction_is_d_dp_over_2pi():
    """With the pressure transitions close to the dead centres (short, wide notches and a
    stiff fluid: the compression lag costs torque otherwise)."""
    prm = Params.nominal().replace(motor_coulomb_torque=0.0, motor_breakaway_torque=0.0,
                                   motor_viscous_friction=0.0, notch_length=np.deg2rad(2.0),
                                   notch_area=20e-6, bulk_modulus=3e9, air_fraction=1e-6)
    sig = simulate(prm, _steady(prm)).signals
    m = _window(sig, 0.3, "theta_m_rad")
    dp = (sig.p1_bar[m] - sig.p2_bar[m]).mean() * 1e5
    w = sig.omega_m_rpm[m].mean() * RPM
    from highfid.motor import slipper_drag_force
    _, k = slipper_drag_force(prm.viscosity, 1.0, prm.motor_pitch_radius,
                              prm.slipper_outer_radius, prm.slipper_inner_radius,
                              prm.slipper_film)
    expected = prm.motor_displacement * dp / (2 * math.pi) - Z * prm.motor_pitch_radius * k * w
    assert sig.motor_torque_nm[m].mean() == pytest.approx(expected, rel=5e-3)


def test_blocked_motor_drives_the_high_side_to_the_relief_setting():
    prm = Params.nominal().replace(motor_inertia=10.0)
    sig = simulate(prm, _start(prm, 1, t_end=0.3)).signals
    end = sig.iloc[-100:]
    relief_bar = prm.ipor_pressure / 1e5
    q_relief = (end.pump_flow_lpm - end.motor_flow_lpm).mean() / 60000
    over_bar = q_relief / prm.ipor_gradient / 1e5
    assert relief_bar <= end.p1_bar.mean() <= relief_bar + over_bar + 2.0
    assert end.ipor1_flow_lpm.mean() == pytest.approx(
        (end.pump_flow_lpm - end.motor_flow_lpm).mean(), rel=0.05)


@pytest.fixture(scope="module")
def neutral_run():
    prm = Params.nominal()
    sc = S.forward_to_neutral(prm)
    return prm, sc, simulate(prm, sc).signals


def test_at_neutral_the_low_side_sits_near_charge_pressure(neutral_run):
    prm, sc, sig = neutral_run
    a, b = sc.meta["neutral_window"]
    w = sig[(sig.index >= a) & (sig.index <= b)]
    low = np.minimum(w.p1_bar, w.p2_bar)
    assert np.all(np.abs(low - w.pc_bar) < 1.0)
    assert abs(w.alpha_deg).max() < 0.05 * np.rad2deg(prm.pump_max_swash_angle)


def test_side_volume_compression_matches_the_net_flow_into_it(neutral_run):
    """Mass conservation over a run: V1 * integral(dp1 / B(p1)) = integral(net flow)."""
    prm, sc, sig = neutral_run
    s = sig[sig.index <= 2.5]
    t = s.index.values
    p = s.p1_bar.values * 1e5 + prm.case_pressure
    b = np.array([bulk_modulus(0.5 * (x + y), prm.bulk_modulus, prm.air_fraction,
                               SMOOTHING.vacuum_floor_pa)[0]
                  for x, y in zip(p[:-1], p[1:])])
    stored = prm.line_volume * np.sum(np.diff(p) / b)
    net = (s.pump_flow_lpm - s.motor_flow_lpm + s.check1_flow_lpm - s.ipor1_flow_lpm
           + s.ipor2_flow_lpm - s.flush1_flow_lpm).values / 60000
    inflow = np.trapezoid(net, t)
    moved = np.trapezoid(np.abs(s.pump_flow_lpm.values) / 60000, t)
    assert stored == pytest.approx(inflow, abs=1e-4 * moved)


@pytest.mark.slow   # 21 s; the friction's solve_ivp check and the step halving stay in make test
def test_agrees_with_radau_on_a_loaded_reversing_run():
    """Issue 2: within 0.5% of solve_ivp(Radau, rtol=1e-8) on the same equations."""
    from highfid.reference import reference_states
    from highfid.simulate import signals_from_states
    prm = Params.nominal()
    sc = S.reversal(prm)
    sig = simulate(prm, sc).signals
    t, y, _ = reference_states(prm, sc, method="Radau", rtol=1e-8)
    ref = signals_from_states(prm, sc.inputs.table(), t, y)
    assert sig.p2_bar.max() > 150 and sig.p1_bar.iloc[0] > 50      # it does reverse
    for c in ("p1_bar", "p2_bar", "omega_m_rpm", "motor_torque_nm"):
        err = np.max(np.abs(sig[c].values - ref[c].values)) / np.max(np.abs(ref[c].values))
        assert err < 5e-3, (c, err)


def test_halving_the_step_moves_every_ctq_well_under_one_percent():
    """MODEL.md 6, and issue 7: the step and every tolerance halved move a neutral
    pressure by at most 0.2 psi."""
    prm = Params.nominal()
    a = highfid.evaluate_ctqs(prm)
    s = SolverSettings()
    half = dataclasses.replace(s, **{f.name: getattr(s, f.name) / 2
                                     for f in dataclasses.fields(s)
                                     if f.name == "dt" or f.name.startswith("lte_")})
    b = highfid.evaluate_ctqs(prm, half)
    for k in highfid.CTQ_NAMES:
        assert b[k] == pytest.approx(a[k], rel=5e-3), k
        if k.startswith("neutral"):
            assert abs(b[k] - a[k]) <= 0.2, k


def test_a_failed_run_raises_with_time_and_state():
    prm = Params.nominal()
    with pytest.raises(SimulationError) as exc:
        simulate(prm, _start(prm, 1, t_end=0.05), SolverSettings(max_iter=1, dt_min=1e-5))
    assert exc.value.t is not None and 0 <= exc.value.t <= 0.05
    assert all(math.isfinite(v) for v in exc.value.state.values())
    assert "t = " in str(exc.value)


def test_compiled_kernels_are_cached_on_disk():
    from highfid import _numba_cache
    simulate(Params.nominal(), _start(Params.nominal(), 1, t_end=0.01))
    assert glob.glob(os.path.join(_numba_cache.CACHE_DIR, "**", "*.nbi"), recursive=True)


def test_input_profiles_interpolate_as_np_interp_and_hold_outside():
    """``integrator.inputs_at`` (a linear search, once per step) is ``np.interp``: linear
    between the profile points, held at the first and last value outside them."""
    from highfid.integrator import inputs_at
    prm = Params.nominal()
    for sc in (S.forward_to_neutral(prm), S.start_from_rest(prm), S.validation(prm)):
        tab = sc.inputs.table()
        u = np.zeros(tab.shape[0] - 1)
        for t in np.concatenate([np.linspace(-1.0, sc.t_end + 1.0, 997), tab[0]]):
            inputs_at(tab, t, u)
            np.testing.assert_allclose(u, [np.interp(t, tab[0], row) for row in tab[1:]],
                                       rtol=0, atol=1e-12 * (1 + np.abs(tab[1:]).max()))


def test_output_grid_does_not_change_the_integration():
    """A fine output span (``Scenario.fine_span``) only changes where the states are
    written: the states at the common times are the same run's (linear interpolation
    within the same steps) and the grid covers the run from 0 to t_end."""
    prm = Params.nominal()
    sc = dataclasses.replace(S.ripple(prm), t_end=0.06, fine_span=None, output_dt=5e-5)
    sub = dataclasses.replace(sc, fine_span=(0.02, 0.04), coarse_dt=1e-3)
    t = sub.output_times()
    assert t[0] == 0.0 and t[-1] == pytest.approx(0.06)
    inside = (t > 0.02 + 1e-9) & (t < 0.04 - 1e-9)
    assert np.diff(t)[inside[1:]].max() == pytest.approx(5e-5, rel=1e-6)
    assert np.diff(t).max() == pytest.approx(1e-3, rel=1e-6)
    a = simulate(prm, sc).signals
    b = simulate(prm, sub).signals
    common = np.intersect1d(np.round(a.index.values, 9), np.round(b.index.values, 9))
    assert common.size > 40
    for col in ("p1_bar", "motor_torque_nm", "alpha_deg"):
        np.testing.assert_allclose(a[col].values[np.isin(np.round(a.index.values, 9), common)],
                                   b[col].values[np.isin(np.round(b.index.values, 9), common)],
                                   rtol=1e-12, atol=1e-9)


def test_step_limit_follows_the_faster_shaft():
    """``integrator.step_limit``: h_max, or the time to turn through step_angle at the
    faster of the two shaft speeds; off at step_angle = 0 or shafts at rest."""
    from highfid.integrator import step_limit
    assert step_limit(5e-4, 0.01, 100.0, -250.0) == pytest.approx(0.01 / 250.0)
    assert step_limit(1e-5, 0.01, 100.0, 0.0) == 1e-5
    assert step_limit(5e-4, 0.0, 100.0, 0.0) == 5e-4
    assert step_limit(5e-4, 0.01, 0.0, 0.0) == 5e-4


@pytest.mark.parametrize("sliver", [0.0, 0.5, 0.9])
def test_a_run_ending_a_sliver_after_a_step_is_not_a_failure(sliver):
    """A run (or a chunk of ``simulate.extend``: the start runs in 0.1 s chunks) whose
    end falls a fraction of ``dt_min`` after a step boundary must end normally. Its last
    step was accepted; only a rejected step may fail a run. A 1000-design data set lost
    one design to this (its start, at the end of the second chunk)."""
    from highfid.simulate import initial_state, run_states

    prm = Params.nominal()
    st = SolverSettings()
    table = Inputs(pump_speed_rpm=Profile.constant(0.0)).table()
    # at rest the step grows 0.25 h, 0.5 h, then h per step: t_end lands on a boundary
    t_end = 0.75 * st.dt + 20 * st.dt + sliver * st.dt_min
    y, stats = run_states(prm, table, t_end, np.array([t_end]), initial_state(prm), st)
    assert stats["rejected_steps"] == 0 and stats["error_rejected_steps"] == 0
    assert np.all(np.isfinite(y))
