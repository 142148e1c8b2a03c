"""The swash's oscillation at neutral and the pump's flow at the port crossings
(``surrogate.swash_ripple``): analytic limits of the servo's impedance, and the reduced
model against the full model's resolved revolutions at a stalled neutral."""
import dataclasses
import math

import numpy as np
import pytest

from helpers import stalled_neutral_design
from highfid.params import Params
from surrogate import rom_design as RD
from surrogate import rom_neutral as RN
from surrogate import swash_ripple as SR


def one_design(prm: Params):
    p = {k: np.array([float(v)]) for k, v in prm.to_dict().items()}
    return p, RD.derived_quantities(p)


def test_the_servo_is_its_net_spring_at_rest_and_gains_its_closed_chambers_far_above():
    """At zero frequency the servo chambers drain freely: only the spring (less the
    pistons' inertia) holds. Far above 1 / tau the drain edges pass nothing and each
    chamber is a closed volume, a stiffness B a_s^2 / V; at omega tau = 1 the Maxwell
    element's real and imaginary parts are equal."""
    prm = Params.nominal()
    p, q = one_design(prm)
    k_net = prm.servo_spring_rate - RD.inertia_stiffness(p, q)[0]
    volume = prm.servo_dead_volume + prm.servo_area * prm.servo_arm * prm.pump_max_swash_angle
    b = RD.bulk_modulus_of_designs(p["case_pressure"], p["bulk_modulus"], p["air_fraction"])[0]
    k_h = b * prm.servo_area ** 2 / volume
    g = prm.control_orifice_area * prm.orifice_cd * math.sqrt(2 / prm.fluid_density) \
        / math.sqrt(prm.orifice_transition_pressure)
    tau = volume / (b * g)
    w_hi = 1e4 / tau
    z = SR.servo_impedance(p, q, np.array([[0.0, w_hi, 1.0 / tau]]))[0]
    assert z[0] == pytest.approx(k_net, rel=1e-12)
    spring_mass = k_net - prm.servo_mass * w_hi ** 2
    assert z[1].real == pytest.approx(spring_mass + 2 * k_h, rel=1e-6)
    chambers = z[2] - (k_net - prm.servo_mass / tau ** 2 + 1j * prm.servo_damping / tau)
    assert chambers.real == pytest.approx(chambers.imag, rel=1e-12)
    assert chambers.real == pytest.approx(k_h, rel=1e-12)


def test_the_crossing_deficit_scales_with_dp_and_falls_with_speed():
    """The moment's pulses are dp times the chambers' arm: the deficit is linear in dp for
    a given transition shape (the shape itself moves with dp: a few % from 1.4 to 1.9 bar).
    Faster, the same pulses come at a higher frequency that the servo's mass and damper
    filter: the deficit falls."""
    slow = Params.nominal().replace(pump_speed_rpm=700.0)
    fast = Params.nominal().replace(pump_speed_rpm=1800.0)
    p, q = one_design(slow)
    d1, d2 = (SR.crossing_deficit(p, q, np.array([dp]))[0] / dp for dp in (1.4e5, 1.9e5))
    assert d1 > 0 and abs(d2 / d1 - 1) < 0.05
    pf, qf = one_design(fast)
    assert SR.crossing_deficit(pf, qf, np.array([1.9e5]))[0] < 0.5 * d2 * 1.9e5


@pytest.mark.parametrize("speed_rpm, notch_deg, index_deg",
                         [(1800.0, 12.0, 0.75), (700.0, 8.0, 2.0)])
def test_a_stalled_pump_delivers_its_kinematic_flow_at_the_crossings(speed_rpm, notch_deg,
                                                                     index_deg):
    """Two revolutions of the full model at a stalled neutral, resolved at 1/3600 of a
    revolution. The swash's angle at the chambers' crossings of kidney B, below its mean,
    costs the pump flow; the reduced model's ``crossing_deficit`` at the full model's dp
    must give it within 0.5 % of the kinematic flow (measured at four stalled designs of
    the check set v300: 0.1-0.2 %). At 700 rpm it is more than 5 % of the kinematic
    flow (measured 9-11 %), so a reduced model without it errs. And the pump's mass
    balance closes: it delivers the kinematic flow less the crossing deficit, the
    chambers' carry-over z n V dp / B and the bore leakage of the 4.5 chambers on the
    high side, within 1.5 % of the kinematic flow. The low side rests where the charge
    relief passes the charge pump's flow (``neutral_low_side``), within 0.02 bar."""
    from highfid import layout as L
    from highfid.ctq import settled_neutral
    from highfid.piston import bore_leakage_conductance
    from highfid.simulate import extend

    prm = stalled_neutral_design(speed_rpm, notch_deg, index_deg)
    _, ok, res = settled_neutral(prm, +1, strict=False)
    rev = 60.0 / speed_rpm
    t0 = res.scenario.t_end
    sc = dataclasses.replace(res.scenario, t_end=t0 + 3 * rev, fine_span=(t0, t0 + 3 * rev),
                             output_dt=rev / 3600)
    run = extend(res, sc)
    t = run.signals.index.values
    keep = t >= t[-1] - 2 * rev - 1e-12                 # the last two whole revolutions
    t, y, sig = t[keep], run.states[keep], run.signals[keep]
    assert ok and sig["omega_m_rpm"].abs().max() < 0.01           # stalled
    span = t[-1] - t[0]
    mean = lambda v: float(np.trapezoid(v, t) / span)  # noqa: E731
    tan_a = np.tan(y[:, L.X] / prm.servo_arm)
    theta = y[:, L.THP]
    phi = prm.pump_plate_index
    at_crossings = []
    for c in range(RD.Z):                       # chamber c meets / leaves kidney B
        for edge in (0.5 * math.pi, 1.5 * math.pi):
            base = edge + phi - 2 * math.pi * c / RD.Z
            k = np.arange(math.ceil((theta[0] - base) / (2 * math.pi)),
                          math.floor((theta[-1] - base) / (2 * math.pi)) + 1)
            at_crossings.append(np.interp(base + 2 * math.pi * k, theta, tan_a))
    at_crossings = np.concatenate(at_crossings).mean()
    p, q = one_design(prm)
    n_rev = speed_rpm / 60.0
    per_tan = 2 * RD.Z * n_rev * q["a_p"][0] * prm.pump_pitch_radius * math.cos(phi)
    kinematic = per_tan * mean(tan_a)
    full_deficit = kinematic - per_tan * at_crossings
    dp = mean(y[:, L.P1] - y[:, L.P2])
    low = RN.neutral_low_side(p, q)[0]
    full_low = mean(y[:, L.P2])
    assert abs(low - full_low) < 2e3        # 0.02 bar; the relief setting alone: 0.17-0.9 bar
    qn = dict(q, p_charge=np.array([low]))
    rom_deficit = SR.crossing_deficit(p, qn, np.array([dp]))[0]
    assert abs(rom_deficit - full_deficit) < 0.005 * kinematic
    if speed_rpm < 1000:
        assert full_deficit > 0.05 * kinematic
    carry = RN.carry_over_conductance(p, qn, np.array([dp]))[0] * dp
    g_bore = bore_leakage_conductance(prm.pump_piston_diameter, prm.pump_piston_clearance,
                                      prm.pump_piston_length, prm.viscosity)
    bore = RD.Z / 2 * g_bore * mean(y[:, L.P1] - prm.case_pressure)
    delivered = mean(sig["pump_flow_lpm"].values) / 6e4
    assert abs(delivered - (kinematic - rom_deficit - carry - bore)) < 0.015 * kinematic
