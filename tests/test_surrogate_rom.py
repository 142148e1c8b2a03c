"""Mean-value reduced model: physical facts (MODEL.md 6) and the coefficient fit."""
import math
import pathlib
import time

import numpy as np
import pandas as pd
import pytest

from highfid.params import PSI, Params
from surrogate import ripple as R
from surrogate import rom as RM
from surrogate.data import CTQS, DesignSpace, Dim

SPACE = DesignSpace((
    Dim("pump_speed_rpm", 700.0, 1800.0), Dim("load_pressure_psi", 600.0, 1500.0),
    Dim("servo_null_offset", 55e-6, 115e-6), Dim("servo_spring_rate", 5e4, 7.5e4),
    Dim("motor_coulomb_torque", 1.05, 1.95), Dim("line_volume", 0.35e-3, 0.65e-3),
    Dim("notch_length", math.radians(7), math.radians(13))),
    derived=({"name": "motor_breakaway_torque", "source": "motor_coulomb_torque",
              "factor": 1.67, "floor": 2.5},))


def designs(n, seed=0):
    rng = np.random.default_rng(seed)
    return pd.DataFrame({d.name: rng.uniform(d.lo, d.hi, n) for d in SPACE.dims})


def test_kinematic_ripple_of_nine_pistons_is_1p527_percent():
    assert R.kinematic_ripple(9) * 100 == pytest.approx(1.527, abs=5e-4)
    # independent check: nine half-wave-rectified cosines, numerically
    phi = np.linspace(0, 2 * np.pi / 9, 20001)[:, None] + 2 * np.pi * np.arange(9) / 9
    t = np.maximum(np.cos(phi), 0).sum(axis=1)
    assert np.ptp(t) / t.mean() == pytest.approx(R.kinematic_ripple(9), rel=1e-5)


def test_stiff_fluid_torque_has_kinematic_ripple_and_mean_d_dp_over_2pi():
    prm = Params.nominal()
    a_m = math.pi * prm.motor_piston_diameter ** 2 / 4
    dp = 1e7
    t = R.motor_torque_waveform(np.array([dp]), 1e30, 1e30, 0.0, 4e-6, 0.17, 1.19e-4, 0.26,
                                a_m, prm.motor_pitch_radius, math.tan(prm.motor_swash_angle),
                                n_grid=2000)[0]
    assert t.mean() == pytest.approx(prm.motor_displacement * dp / (2 * math.pi), rel=1e-4)
    assert np.ptp(t) / t.mean() == pytest.approx(0.01527, abs=2e-5)


def test_compressibility_lag_makes_ripple_exceed_the_kinematic_value():
    args = (np.array([1e7]), 1e9, 1e8, 0.0, 4e-6, 0.17, 1.19e-4, 0.26)
    assert R.motor_torque_ripple(*args)[0] > 1.2 * R.kinematic_ripple(9)


def test_neutral_torque_balance_without_coulomb_friction_is_d_dp_over_2pi():
    """With only viscous shaft friction the creeping motor's torque D dp / 2 pi must
    equal b omega + slipper drag at the creep speed the residual flow sets."""
    X = designs(20, 1)
    p = RM.design_params(SPACE.names, X.to_numpy(), SPACE.derived)
    p["motor_coulomb_torque"][:] = 0.0
    p["motor_breakaway_torque"][:] = 0.0
    p["motor_viscous_friction"][:] = 0.05
    q = RM.derived_quantities(p)
    out = RM.neutral_balance(p, q, +1, RM.default_coefficients())
    assert (out["omega_m"] > 0).all()
    torque = Params.nominal().motor_displacement * out["dp"] / (2 * math.pi)
    np.testing.assert_allclose(torque, (0.05 + q["c_slip"]) * out["omega_m"], rtol=1e-4)


def test_neutral_pressure_rises_with_motor_coulomb_friction():
    X = designs(1, 2)
    lo, hi = X.copy(), X.copy()
    lo["motor_coulomb_torque"], hi["motor_coulomb_torque"] = 1.1, 1.9
    m = RM.MeanValueROM(fit_coefficients=False)
    m.space_ = SPACE
    m.coef_ = RM.default_coefficients()
    m.base_ = Params.nominal().to_dict()
    a, b = m.predict(lo), m.predict(hi)
    assert b["neutral_pressure_fn_psi"].iloc[0] > a["neutral_pressure_fn_psi"].iloc[0] + 5


def test_starting_torque_is_capped_by_the_ipor_relief():
    X = designs(10, 3)
    p = RM.design_params(SPACE.names, X.to_numpy(), SPACE.derived)
    p["motor_inertia"][:] = 5.0          # a heavy flywheel drives the high side to relief
    q = RM.derived_quantities(p)
    t = RM.starting_torque(p, q, RM.default_coefficients())
    cap = q["d_m"] * p["ipor_pressure"]
    assert (t > 0.9 * cap).all() and (t < 1.1 * cap).all()


def test_least_squares_recovers_known_coefficients():
    """Targets made by the ROM itself with other coefficients: the fit finds them."""
    X = designs(80, 4)
    truth = dict(RM.default_coefficients(), k_null=0.6, k_swivel=2.0, k_servo=0.7,
                 k_cap=1.5, k_lag=0.5, k_line=0.6)
    gen = RM.MeanValueROM(fit_coefficients=False, coefficients=truth).fit(
        X, pd.DataFrame(np.ones((80, 4)), columns=list(CTQS)), space=SPACE)
    Y = gen.predict(X)
    fit = RM.MeanValueROM().fit(X, Y, space=SPACE)
    for k in ("k_null", "k_servo", "k_lag", "k_line"):
        assert fit.coef_[k] == pytest.approx(truth[k], rel=0.05), k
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
               "highfid.smooth": {"SMOOTHING"},
               "highfid.scenarios": {"START_RUN_S", "STROKE_STEP_S"},
               "highfid.ctq": {"CTQ_NAMES"}}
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
