"""The reduced ripple's operating point against the full model (issue 37): the motor's
speed, which sets how far the pump's pulsation slips across a motor revolution, and its
mean shaft torque, the ripple's denominator."""
import math

import numpy as np
import pytest

from highfid import scenarios as S
from highfid.ctq_runs import run_with_ripple_window
from highfid.params import Params
from highfid.smooth import SMOOTHING
from surrogate import ripple as R
from surrogate import rom as RM
from surrogate import rom_design as RD


def full_model_operating_point(prm: Params):
    """The full model's pump-over-motor speed ratio and mean motor torque [N m] over the
    ripple window of its steady loaded run."""
    sc = S.ripple(prm)
    sig = run_with_ripple_window(prm, sc).signals
    a, b = sc.meta["ripple_window"]
    w = sig[(sig.index >= a) & (sig.index <= b)]
    ratio = np.ptp(w["theta_p_rad"].to_numpy()) / np.ptp(w["theta_m_rad"].to_numpy())
    return ratio, float(w["motor_torque_nm"].mean())


def reduced_operating_point(prm: Params):
    """The reduced model's ratio and mean shaft torque [N m], and its first guess of the
    ratio (the geometric displacement less the bore leakage)."""
    p = {k: np.array([float(v)]) for k, v in prm.to_dict().items()}
    P = RM.ripple_inputs(p, RD.derived_quantities(p))
    omega_m, torque = R.operating_point(P, R.N_STEPS, SMOOTHING.vacuum_floor_pa, RD.Z)[0]
    f = dict(zip(R.RIPPLE_FIELDS, P[0]))
    return f["p_omega"] / omega_m, torque, f["p_omega"] / f["m_omega"]


@pytest.mark.parametrize("index_deg", [-2.0, 2.0])
def test_the_motor_draws_what_the_pump_delivers_after_its_compression_loss(index_deg):
    """The motor turns where it draws what the pump delivers. The pump's chambers lose
    their compression (the carry-over of the dead volume) on top of the bore leakage, and
    the plate index sets how much, so the motor's slip behind the pump is near 1 % at the
    nominal design, not the 0.08 % of the geometric displacement less the leakage. The
    slip is within 10 % of the full model's, and the mean shaft torque, the pistons' less
    the slippers' drag (paper eq 22, 24-25), within 0.5 %."""
    prm = Params.nominal().replace(pump_plate_index=math.radians(index_deg))
    ratio_full, torque_full = full_model_operating_point(prm)
    ratio, torque, guess = reduced_operating_point(prm)
    assert ratio_full - 1.0 > 0.008
    assert guess - 1.0 < 0.2 * (ratio_full - 1.0)       # what the compression loss adds
    assert ratio - 1.0 == pytest.approx(ratio_full - 1.0, rel=0.1)
    assert torque == pytest.approx(torque_full, rel=1e-2)


def test_the_plate_index_moves_the_slip_as_in_the_full_model():
    """Timing the pump's plate later in the sense of rotation pre-compresses its chambers
    before they meet the high kidney, so they lose less flow: the slip falls from -2 to
    +2 deg of index, by the full model's amount to 15 %."""
    lo, hi = (Params.nominal().replace(pump_plate_index=math.radians(d)) for d in (-2.0, 2.0))
    full = full_model_operating_point(lo)[0] - full_model_operating_point(hi)[0]
    reduced = reduced_operating_point(lo)[0] - reduced_operating_point(hi)[0]
    assert full > 0.0
    assert reduced == pytest.approx(full, rel=0.15)
