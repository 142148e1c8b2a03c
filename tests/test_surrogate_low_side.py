"""The low side of the reduced ripple (``surrogate.low_side``): the line that the charge
node holds through a check valve, under the machines' flow ripple."""
import math

import numpy as np
import pytest

from highfid.check_valve import check_valve_flow
from highfid.flushing import flushing_flow
from highfid.params import Params
from highfid.relief import relief_flow
from highfid.smooth import SMOOTHING
from surrogate import chamber_cycle as CC
from surrogate import ripple as R
from surrogate import rom as RM
from surrogate import rom_design as RD
from surrogate.low_side import low_side_pulsation, steady_low_side

M = 40                      # samples of one pitch at 1 degree


def nominal_row() -> dict:
    """The nominal design's ripple inputs (``rom.ripple_inputs``), by field."""
    p = RD.params_of_designs((), np.empty((1, 0)), base=Params.nominal().to_dict())
    P = RM.ripple_inputs(p, RD.derived_quantities(p))
    return dict(zip(R.RIPPLE_FIELDS, P[0]))


def valve_args(f: dict) -> tuple:
    return (f["cv_crack"], f["cv_band"], f["cv_area"], f["cv_w"], f["fl_shift"],
            f["fl_band"], f["fl_area"], f["fl_w"], f["cr_set"], f["cr_grad"], f["rl_w"],
            f["cq"], f["dp_t"])


def pulsation_of(flow: np.ndarray, f: dict, **changes) -> np.ndarray:
    """The low side's pulsation [Pa] under ``flow`` [m^3/s] over one pitch."""
    f = {**f, **changes}
    out = np.empty(flow.size)
    dt = 2 * math.pi / 360 / f["m_omega"]
    low_side_pulsation(flow, np.zeros(flow.size), dt, f["v_side"], f["v_charge"],
                       f["b_liquid"],
                       f["air_fraction"], SMOOTHING.vacuum_floor_pa, f["p_low"] + f["dp"],
                       f["p_low"], f["p_case"], f["q_charge"], *valve_args(f), out)
    return out


def capacitive(flow: np.ndarray, f: dict) -> np.ndarray:
    """The same flow into the side alone, B / V times its integral (``ripple.pulsation``)."""
    from surrogate.rom_design import bulk_modulus_of_designs
    b = float(bulk_modulus_of_designs(np.array([f["p_low"]]), np.array([f["b_liquid"]]),
                                      np.array([f["air_fraction"]]))[0])
    out = np.empty(flow.size)
    CC.pulsation(flow, 2 * math.pi / 360, f["m_omega"], b / f["v_side"], out)
    return out


def pitch_wave(amplitude_lpm: float) -> np.ndarray:
    """A flow of one sine per pitch [m^3/s], zero mean."""
    return amplitude_lpm / 6e4 * np.sin(2 * math.pi * np.arange(M) / M)


def test_at_rest_the_check_valve_passes_what_the_flushing_drains():
    """Mass balance at rest: check valve 2 feeds the flushing flow, the charge relief
    takes the rest of the charge pump's flow (MODEL.md 2.5, 2.7)."""
    f = nominal_row()
    p_high = f["p_low"] + f["dp"]
    p2, pc = steady_low_side(p_high, f["p_low"], f["p_case"], f["q_charge"], *valve_args(f))
    q_cv = check_valve_flow(pc, p2, f["cv_crack"], f["cv_band"], f["cv_area"], f["cq"],
                            f["dp_t"], f["cv_w"])[0]
    q_f = flushing_flow(p_high, p2, f["p_case"], f["fl_shift"], f["fl_band"], f["fl_area"],
                        f["cq"], f["dp_t"], f["fl_w"])[0]
    q_r = relief_flow(pc - f["p_case"], f["cr_set"], f["cr_grad"], f["rl_w"])[0]
    assert q_f > 0.0 and q_cv == pytest.approx(q_f, rel=1e-6)
    assert q_r == pytest.approx(f["q_charge"] - q_f, rel=1e-6)
    assert pc > p2                       # the valve feeds the side


def test_no_flow_ripple_leaves_the_low_side_still():
    f = nominal_row()
    assert np.abs(pulsation_of(np.zeros(M), f)).max() < 1.0        # [Pa]


def test_the_check_valve_holds_small_swings_and_lets_large_rises_through():
    """A passive valve and node in parallel with the line's compliance only ever lower
    its pulsation. The valve only feeds the side: a small swing keeps it open, and the
    stiff charge node behind it holds the side (far below a bare volume's swing); a large
    swing shuts it on every rise, which then goes through as into a bare volume, so the
    share of the bare swing grows with the amplitude, and the rises exceed the dips."""
    f = nominal_row()
    share, lift = [], []
    for amplitude_lpm in (2.0, 8.0, 30.0, 60.0):
        q = pitch_wave(amplitude_lpm)
        low, bare = pulsation_of(q, f), capacitive(q, f)
        assert -bare.min() == pytest.approx(bare.max(), rel=0.02)     # a sine: symmetric
        share.append(np.ptp(low) / np.ptp(bare))
        lift.append(low.max() / -low.min())
    assert share[0] < 0.5 and share == sorted(share) and share[-1] < 1.0
    assert min(lift) > 1.0


def test_a_large_line_pulses_like_a_bare_volume():
    """The larger the line, the smaller its swing and the less the valve moves: the
    pulsation tends to the bare volume's (B / V times the integral of the flow)."""
    f = nominal_row()
    q = pitch_wave(8.0)
    ratios = []
    for v in (0.5e-3, 5e-3, 50e-3):
        g = {**f, "v_side": v}
        ratios.append(np.ptp(pulsation_of(q, g)) / np.ptp(capacitive(q, g)))
    assert ratios[0] < ratios[1] < ratios[2]
    assert ratios[2] > 0.9
