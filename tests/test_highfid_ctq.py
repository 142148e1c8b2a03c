"""CTQs (MODEL.md 4): definitions, settling guard, table 4, physical directions."""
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
    sc = S.to_neutral(prm, 1, settle_s=0.05)        # window right after the destroke
    sig = simulate(prm, sc).signals
    a, b = sc.meta["neutral_window"]
    with pytest.raises(ctq.NotSettledError, match="not settled"):
        ctq.settled_value(ctq.neutral_pressure_psi, sig, a, b, "neutral", strict=True)
    v, ok = ctq.settled_value(ctq.neutral_pressure_psi, sig, a, b, "neutral", strict=False)
    assert not ok and math.isfinite(v)


def test_guard_accepts_a_steady_signal_and_counts_whole_revolutions():
    t = np.linspace(0, 2, 20001)
    theta = 2 * np.pi * 10 * t                        # 10 rev/s
    sig = pd.DataFrame({"p1_bar": 20 + 0.1 * np.sin(2 * np.pi * 90 * t), "p2_bar": 18.0,
                        "theta_p_rad": theta}, index=t)
    v, ok = ctq.settled_value(ctq.neutral_pressure_psi, sig, 1.5, 2.0, "n", strict=True)
    assert ok and v == pytest.approx(2e5 / 6894.757, rel=1e-3)
    m = ctq.whole_revolutions(t, theta, 1.43, 2.0)
    assert (theta[m][-1] - theta[m][0]) / (2 * np.pi) == pytest.approx(5.0, abs=1e-3)


def test_calibrated_nominal_reproduces_table_4():
    """Issue 3: the mean of F-to-N and R-to-N within 2% of the test average, each within 5%."""
    for tc in load_tests():
        prm = Params.nominal().replace(pump_speed_rpm=tc.pump_speed_rpm,
                                       load_pressure_psi=tc.load_pressure_psi)
        fn, rn = strict_neutral_pressures(prm)
        assert 0.5 * (fn + rn) == pytest.approx(tc.test_avg_psi, rel=0.02)
        assert fn == pytest.approx(tc.test_avg_psi, rel=0.05)
        assert rn == pytest.approx(tc.test_avg_psi, rel=0.05)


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
