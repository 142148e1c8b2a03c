"""Mean-value reduced model: physical facts (MODEL.md 6) and the coefficient fit."""
import math
import pathlib
import time

import numpy as np
import pandas as pd
import pytest

from helpers import stalled_neutral_design
from highfid.params import Params
from surrogate import chamber_cycle as CC
from surrogate import ripple as R
from surrogate import rom as RM
from surrogate import rom_design as RD
from surrogate import rom_neutral as RN
from surrogate import rom_start as RS
from surrogate import transition_lag as TL
from surrogate.data import CTQS
from surrogate.space import InputSpace, Dim

SPACE = InputSpace((
    Dim("pump_speed_rpm", 700.0, 1800.0), Dim("load_pressure_psi", 600.0, 1500.0),
    Dim("servo_null_offset", 55e-6, 115e-6), Dim("servo_spring_rate", 5e4, 7.5e4),
    Dim("motor_coulomb_torque", 1.05, 1.95), Dim("line_volume", 0.35e-3, 0.65e-3),
    Dim("notch_length", math.radians(7), math.radians(13))),
    derived=({"name": "motor_breakaway_torque", "source": "motor_coulomb_torque",
              "factor": 1.67, "floor": 2.5},))


def nominal_rom():
    """The reduced model on ``SPACE`` with its physical coefficients, nothing fitted."""
    m = RM.MeanValueROM(fit_coefficients=False)
    m.space_ = SPACE
    m.coef_ = RM.default_coefficients()
    m.base_ = Params.nominal().to_dict()
    return m


def designs(n, seed=0):
    rng = np.random.default_rng(seed)
    return pd.DataFrame({d.name: rng.uniform(d.lo, d.hi, n) for d in SPACE.dims})


def test_kinematic_ripple_of_nine_pistons_is_1p527_percent():
    assert R.ideal_ripple_ratio(9) * 100 == pytest.approx(1.527, abs=5e-4)
    # independent check: nine half-wave-rectified cosines, numerically
    phi = np.linspace(0, 2 * np.pi / 9, 20001)[:, None] + 2 * np.pi * np.arange(9) / 9
    t = np.maximum(np.cos(phi), 0).sum(axis=1)
    assert np.ptp(t) / t.mean() == pytest.approx(R.ideal_ripple_ratio(9), rel=1e-5)


def ripple_rows(**changes):
    """``rom.ripple_inputs`` of the nominal design with ``changes`` to the packed row."""
    X = designs(1, 0)
    p = RD.params_of_designs(SPACE.names, X.to_numpy())
    P = RM.ripple_inputs(p, RD.derived_quantities(p))
    for k, v in changes.items():
        P[:, R.RIPPLE_FIELDS.index(k)] = v
    col = lambda k: P[:, R.RIPPLE_FIELDS.index(k)]  # noqa: E731
    P[:, R.RIPPLE_FIELDS.index("half_span")] = np.pi / 2 - col("half_port") - col("notch_length")
    return P


def motor_cycle(P, n=3600):
    """The motor chamber's pressure over a revolution and the summed torque of the
    rotating group [N m] over one pitch, from ``ripple.chamber_cycle``."""
    f = dict(zip(R.RIPPLE_FIELDS, P[0]))
    pr, qa, qb = np.empty(n), np.empty(n), np.empty(n)
    CC.chamber_cycle(n, f["m_omega"], f["m_vd"], f["m_area"], f["m_r"], f["m_tan"], f["m_idx"],
                    f["p_low"] + f["dp"], f["p_low"], f["p_case"], f["m_gl"], f["b_liquid"],
                    f["air_fraction"], 10.0, f["cq"], f["dp_t"], f["a_kidney"], f["half_port"],
                    f["half_span"], f["a_notch"], f["notch_length"], f["edge"], pr, qa, qb)
    th = f["m_idx"] + 2 * np.pi * (np.arange(n) + 1) / n
    t = f["m_area"] * (pr - f["p_case"]) * f["m_r"] * f["m_tan"] * np.cos(th)
    out = np.empty(n // 9)
    CC.ring_sum(t, 9, n // 9, out)
    return out, f


def test_stiff_fluid_torque_has_kinematic_ripple_and_mean_d_dp_over_2pi():
    """With a stiff liquid, no leakage and wide notches the chamber switches at the dead
    centres: the rotating group's torque has mean D dp / 2 pi and the kinematic ripple."""
    P = ripple_rows(b_liquid=1e13, air_fraction=0.0, m_gl=0.0, a_notch=1e-4, notch_length=0.02)
    t, f = motor_cycle(P)
    d_m = 9 * f["m_area"] * 2 * f["m_r"] * f["m_tan"]
    assert t.mean() == pytest.approx(d_m * f["dp"] / (2 * math.pi), rel=2e-3)
    assert np.ptp(t) / t.mean() == pytest.approx(R.ideal_ripple_ratio(9), rel=0.03)


def test_softer_oil_lags_the_transitions_and_raises_the_motor_ripple():
    """The compression of a chamber takes V dp / B from the kidney through the notch: the
    softer the oil, the later the chamber reaches the kidney pressure and the deeper the
    torque dips (MODEL.md 6)."""
    def own(b):
        t, _ = motor_cycle(ripple_rows(b_liquid=b))
        return np.ptp(t) / t.mean()
    soft, oil, stiff = own(1.0e9), own(1.5e9), own(1e13)
    assert soft > oil > stiff


def test_chamber_returns_to_its_kidney_pressure_after_a_revolution():
    """The cycle starts in the middle of kidney A; one revolution later, back over the full
    opening, the transitions are complete: the chamber sits below the kidney's pressure by
    the drop that passes the piston's displacement rate and its leakage through the open
    port (the simulator's own laws, eq 3 and 8), and mid kidney B holds B's pressure."""
    from highfid.orifice import orifice_flow
    from highfid.piston import chamber_volume_rate
    from highfid.valve_plate import kidney_area
    from scipy.optimize import brentq
    P = ripple_rows()
    f = dict(zip(R.RIPPLE_FIELDS, P[0]))
    n = 720
    pr, qa, qb = np.empty(n), np.empty(n), np.empty(n)
    CC.chamber_cycle(n, f["p_omega"], f["p_vd"], f["p_area"], f["p_r"], f["p_tan"], f["p_idx"],
                    f["p_low"], f["p_low"] + f["dp"], f["p_case"], f["p_gl"], f["b_liquid"],
                    f["air_fraction"], 10.0, f["cq"], f["dp_t"], f["a_kidney"], f["half_port"],
                    f["half_span"], f["a_notch"], f["notch_length"], f["edge"], pr, qa, qb)
    th = f["p_idx"]                                  # mid kidney A, a revolution on
    rate = chamber_volume_rate(f["p_area"], f["p_r"], 0.0, f["p_tan"], 1 + f["p_tan"] ** 2,
                               0.0, math.sin(th), math.cos(th), f["p_omega"])
    port = kidney_area(0.0, f["a_kidney"], f["half_port"], f["half_span"], f["a_notch"],
                       f["notch_length"], f["edge"])[0]
    drop = brentq(lambda d: orifice_flow(port, d, f["cq"], f["dp_t"])[0] - rate
                  - f["p_gl"] * (f["p_low"] - d - f["p_case"]), 0.0, f["dp"])
    assert f["p_low"] - pr[-1] == pytest.approx(drop, rel=1e-3)
    assert abs(pr[n // 2 - 1] - f["p_low"] - f["dp"]) < 1e-2 * f["dp"]     # mid kidney B


def test_line_pulsation_falls_with_the_line_volume():
    m = nominal_rom()
    X = designs(1, 3)
    small, big = X.copy(), X.copy()
    small["line_volume"], big["line_volume"] = 0.35e-3, 0.65e-3
    a = m.predict(small)["torque_ripple_pct"].iloc[0]
    b = m.predict(big)["torque_ripple_pct"].iloc[0]
    assert a > b + 0.1


def test_ripple_parts_bound_the_ripple_and_the_lines_part_falls_with_the_line_volume():
    """The parts of the reduced ripple (``ripple_beat.RIPPLE_PARTS``): the torque is the motor's
    own part plus the lines' part over the mean, so its peak-to-peak is at most the sum of
    theirs (triangle inequality) and at least their difference; the lines' part is the
    line pulsation, which a larger line volume softens (B / V); the motor's own part does
    not see the line volume, and the solve with parts gives the same ripple as without."""
    m = nominal_rom()
    X = designs(6, 5)
    small, big = X.copy(), X.copy()
    small["line_volume"], big["line_volume"] = 0.35e-3, 0.65e-3
    y_s, parts_s = m.predict_parts(small.to_numpy(float), parts=True)
    y_b, parts_b = m.predict_parts(big.to_numpy(float), parts=True)
    rip = y_s[:, CTQS.index("torque_ripple_pct")]
    motor, lines = parts_s[:, 0], parts_s[:, 1]
    assert np.all(rip <= motor + lines + 1e-9)
    assert np.all(rip >= np.abs(motor - lines) - 1e-9)
    assert np.all(parts_b[:, 1] < 0.8 * lines)
    np.testing.assert_allclose(parts_b[:, 0], motor, rtol=1e-9)
    np.testing.assert_array_equal(rip, m.predict(small)["torque_ripple_pct"].to_numpy())


def test_neutral_torque_balance_without_coulomb_friction_is_d_dp_over_2pi():
    """With only viscous shaft friction the creeping motor's torque D dp / 2 pi must
    equal b omega + slipper drag at the creep speed the residual flow sets."""
    X = designs(20, 1)
    p = RD.params_of_designs(SPACE.names, X.to_numpy(), SPACE.derived)
    p["motor_coulomb_torque"][:] = 0.0
    p["motor_breakaway_torque"][:] = 0.0
    p["motor_viscous_friction"][:] = 0.05
    q = RD.derived_quantities(p)
    out = RN.neutral_balance(p, q, +1, RM.default_coefficients())
    assert (out["omega_m"] > 0).all()
    torque = Params.nominal().motor_displacement * out["dp"] / (2 * math.pi)
    np.testing.assert_allclose(torque, (0.05 + q["c_slip"]) * out["omega_m"], rtol=1e-4)


def test_neutral_pressure_rises_with_motor_coulomb_friction():
    X = designs(1, 2)
    lo, hi = X.copy(), X.copy()
    lo["motor_coulomb_torque"], hi["motor_coulomb_torque"] = 1.1, 1.9
    m = nominal_rom()
    a, b = m.predict(lo), m.predict(hi)
    assert b["neutral_pressure_fn_psi"].iloc[0] > a["neutral_pressure_fn_psi"].iloc[0] + 5


def test_mean_lag_of_a_notch_transition_is_8_15_of_its_completion_angle():
    """Within a notch whose area grows linearly, sqrt(u) falls as theta^2, so the
    unfinished fraction is (1 - s^2)^2 with s = theta / theta*: its integral is 8/15."""
    k, dp = np.array([1e10, 3e10]), np.array([1.5e5, 3e5])
    args = (3e-6, 0.25, 1e-4, 0.1)
    th = TL.transition_lag(k, dp, *args)
    assert np.all(np.sqrt(dp) * 2 / k <= 3e-6 * 0.25 / 2)        # both inside the notch
    np.testing.assert_allclose(TL.transition_mean_lag(k, dp, *args) / th, 8 / 15, rtol=1e-9)
    # a step that completes past the notch spent the notch barely started: a larger
    # share of its angle is unfinished (and never more than all of it)
    k_slow = np.array([2e8])
    assert np.sqrt(dp[0]) * 2 / k_slow[0] > 3e-6 * 0.25 / 2        # past the notch
    slow = TL.transition_mean_lag(k_slow, dp[:1], *args) / TL.transition_lag(k_slow, dp[:1], *args)
    assert 8 / 15 < slow[0] < 1.0


@pytest.mark.parametrize("speed_rpm, notch_deg, index_deg",
                         [(1800.0, 12.0, 0.75), (700.0, 8.0, 2.0)])
def test_swivel_moment_at_a_stalled_neutral_matches_the_full_model(speed_rpm, notch_deg,
                                                                    index_deg):
    """At a stalled neutral (swash within 0.01 deg of zero, no stroke) the spring holds
    only the swivel moment of the port transitions. The reduced model's moment, unfitted
    (k_swivel = 1) at the full model's loop pressure and angle, must match the full
    model's: measured +4.9 % and +1.5 % here. Shifting the arc by the angle at which a
    transition completes instead of its mean lag gave +65 % and +23 %. (The pump's flow
    balance at the same two designs: ``test_swash_ripple``.)"""
    from highfid.ctq import settled_neutral

    prm = stalled_neutral_design(speed_rpm, notch_deg, index_deg)
    _, ok, res = settled_neutral(prm, +1, strict=False)
    a, b = res.scenario.meta["neutral_window"]
    w = res.signals[(res.signals.index >= a) & (res.signals.index <= b)]
    assert ok and w["omega_m_rpm"].abs().max() < 0.01           # stalled
    dp = float(((w["p1_bar"] - w["p2_bar"]) * 1e5).mean())
    tan_a = math.tan(math.radians(float(w["alpha_deg"].mean())))
    p = {k: np.array([float(v)]) for k, v in prm.to_dict().items()}
    rom = RD.swivel_moment(p, RD.derived_quantities(p), np.array([dp]), np.array([tan_a]))[0]
    full = -float(w["swash_moment_nm"].mean())
    assert rom == pytest.approx(full, rel=0.10)


def test_starting_torque_is_capped_by_the_ipor_relief():
    X = designs(10, 3)
    p = RD.params_of_designs(SPACE.names, X.to_numpy(), SPACE.derived)
    p["motor_inertia"][:] = 5.0          # a heavy flywheel drives the high side to relief
    q = RD.derived_quantities(p)
    t = RS.starting_torque(p, q, RM.default_coefficients())
    cap = q["d_m"] * p["ipor_pressure"]
    assert (t > 0.9 * cap).all() and (t < 1.1 * cap).all()


def test_a_start_no_relief_holds_rises_past_the_cap_and_is_unchanged_below_it():
    """``relief=False`` (a residual learner's ``free_start_nm``): the IPOR relief only
    takes flow from the high side, so without it the start reaches at least the torque
    it reaches with it; a heavy flywheel drives the loop past the relief's setting, so
    the free start ends above the cap d_m p_IPOR, and a light one never reaches the
    setting, so the relief does not act and the two are the same."""
    X = designs(10, 3)
    coef = RM.default_coefficients()
    for inertia, held in ((5.0, True), (0.01, False)):
        p = RD.params_of_designs(SPACE.names, X.to_numpy(), SPACE.derived)
        p["motor_inertia"][:] = inertia
        q = RD.derived_quantities(p)
        with_relief = RS.starting_torque(p, q, coef)
        free = RS.starting_torque(p, q, coef, relief=False)
        cap = q["d_m"] * p["ipor_pressure"]
        assert (free >= with_relief - 1e-9).all()
        if held:
            assert (free > 1.2 * cap).all()
        else:
            assert (with_relief < 0.9 * cap).all()
            np.testing.assert_allclose(free, with_relief, rtol=1e-9)


@pytest.mark.parametrize("speed_rpm", [1700.0, 1800.0])
def test_relief_capped_starting_torque_matches_the_full_model(speed_rpm):
    """Above about 1600 rpm the start is held by the IPOR relief, which cracks against
    case (the low side stays at charge pressure): the reduced model's peak, unfitted, is
    the full model's within 1 % (measured 0.4 % and 0.03 %; cracking on the loop's
    dp instead put it 4.7 % high)."""
    from highfid.ctq import run_start, starting_torque_nm

    prm = Params.nominal().replace(pump_speed_rpm=speed_rpm)
    full = starting_torque_nm(run_start(prm).signals)
    p = {k: np.array([float(v)]) for k, v in prm.to_dict().items()}
    rom = RS.starting_torque(p, RD.derived_quantities(p), RM.default_coefficients())[0]
    assert rom == pytest.approx(full, rel=0.01)


def test_least_squares_recovers_known_coefficients():
    """Targets made by the ROM itself with other coefficients: the fit finds them."""
    X = designs(80, 4)
    truth = dict(RM.default_coefficients(), k_null=0.6, k_swivel=2.0, k_leak=1.5, k_servo=0.7,
                 k_cap=1.5, k_line=0.6, k_motor=1.3)
    gen = RM.MeanValueROM(fit_coefficients=False, coefficients=truth).fit(
        X, pd.DataFrame(np.ones((80, 4)), columns=list(CTQS)), space=SPACE)
    Y = gen.predict(X)
    fit = RM.MeanValueROM().fit(X, Y, space=SPACE)
    for k in ("k_servo", "k_line", "k_motor"):
        assert fit.coef_[k] == pytest.approx(truth[k], rel=0.05), k
    # the neutral balance sees the null, the swivel moment and the leakage through the
    # residual flow, K k_null x_null - k_swivel M dp / arm against k_leak g dp: on these
    # designs (no clearance or viscosity varied) only the ratios to k_null are identified
    for k in ("k_swivel", "k_leak"):
        assert fit.coef_[k] / fit.coef_["k_null"] == pytest.approx(
            truth[k] / truth["k_null"], rel=0.05), k
    for g in fit.fit_report_.values():
        assert g["rms_scaled_residual_fitted"] < 0.1 * g["rms_scaled_residual_unfitted"]


def test_rom_is_over_1000_times_faster_than_two_seconds_per_design():
    X = designs(200, 5)
    m = RM.MeanValueROM(fit_coefficients=False).fit(
        X, pd.DataFrame(np.ones((200, 4)), columns=list(CTQS)), space=SPACE)
    m.predict(X.iloc[:2])
    t0 = time.perf_counter()
    m.predict(X)
    assert (time.perf_counter() - t0) / 200 < 2e-3


def test_surrogate_does_not_import_the_simulator():
    """The surrogates know data frames, not the simulator (STYLE.md): they may import the
    simulator's parameters, component laws and constants (issue 8: the reduced model uses
    the same laws, imported, not copied), never the model that runs them."""
    import ast
    allowed = {"highfid.params": None, "highfid.fluid": {"bulk_modulus"},
               "highfid.version": {"package_version"},
               "highfid.smooth": {"SMOOTHING"},
               "highfid.orifice": {"orifice_flow"},
               "highfid.check_valve": {"check_valve_flow"},
               "highfid.flushing": {"flushing_flow"},
               "highfid.relief": {"relief_flow"},
               "highfid": {"_numba_cache"},      # the compiled code's cache folder
               "highfid.piston": {"chamber_volume", "chamber_volume_rate",
                                  "bore_leakage_conductance"},
               "highfid.valve_plate": {"kidney_area", "kidney_half_span", "wrap_pi"},
               "highfid.scenarios": {"START_RUN_S", "STROKE_STEP_S"},
               "highfid.ctq": {"CTQ_NAMES", "NEUTRAL_CTQS"}}   # the CTQs' names only
    src = pathlib.Path(RM.__file__).parent
    for f in src.glob("*.py"):
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.Import):
                for a in node.names:
                    assert not a.name.startswith("highfid") or a.name == "highfid.params", \
                        f"{f.name} imports {a.name}"
            elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith("highfid"):
                names = {a.name for a in node.names}
                assert node.module in allowed, f"{f.name} imports from {node.module}"
                ok = allowed[node.module] is None or names <= allowed[node.module]
                assert ok, f"{f.name} imports {names} from {node.module}"


def test_the_rom_shares_the_simulators_constants_and_laws_not_copies():
    """What the reduced model takes from the simulator is the simulator's own object:
    a change there reaches the ROM, no copy can drift (issue 14)."""
    import highfid.fluid
    import highfid.orifice
    import highfid.params
    import highfid.piston
    import highfid.scenarios
    import highfid.smooth
    import highfid.valve_plate
    assert RM.Z == RD.Z == R.Z == highfid.params.Z_PISTONS
    assert RS.START_RUN_S is highfid.scenarios.START_RUN_S
    assert RS.STROKE_STEP_S is highfid.scenarios.STROKE_STEP_S
    assert RM.SMOOTHING is RD.SMOOTHING is RS.SMOOTHING is highfid.smooth.SMOOTHING
    assert RD.fluid_bulk_modulus is RS.fluid_bulk_modulus is highfid.fluid.bulk_modulus
    assert CC.bulk_modulus is highfid.fluid.bulk_modulus
    assert CC.orifice_flow is highfid.orifice.orifice_flow
    assert CC.kidney_area is highfid.valve_plate.kidney_area
    assert CC.chamber_volume is highfid.piston.chamber_volume
    assert RM.bore_leakage_conductance is highfid.piston.bore_leakage_conductance
    assert not any(hasattr(m, "P_ATM") or hasattr(m, "PRELOAD_EPS") for m in (RM, RD, RN, RS))
