"""A motor stalled at neutral (``highfid.stalled``): the loop holds one of two levels, set
by how many pistons face the high-pressure kidney, and the label is their mean, whatever
angle the motor stopped at."""
import math

import pytest

from highfid import ctq, stalled

P = math.pi / 9                      # the motor's piston pitch

# design c4197e35cd46c666 of a 1000-design set of the default space: 700 rpm, null offset
# at its lower bound, pump plate index near its upper one; its motor stalls at neutral
STALLED = {
    'pump_speed_rpm': 700.0, 'load_pressure_psi': 1405.7320194271742,
    'servo_spring_rate': 50000.0, 'servo_null_offset': 5.5e-05,
    'servo_damping': 2429.515422838372, 'notch_length': 0.12217304763960307,
    'pump_plate_index': 0.029525468321603528, 'pump_piston_clearance': 1.5e-05,
    'motor_coulomb_torque': 0.851037250994557, 'line_volume': 0.00042755992239732686,
    'bulk_modulus': 1.2e9, 'viscosity': 0.02575623121204215}


@pytest.fixture(scope="module")
def design():
    from dataset.space import DesignSpace
    return DesignSpace.default().params_for(STALLED)


def _level(prm, res, theta):
    run = stalled.level_run(res, theta)
    a, b = stalled.level_window(run)
    assert ctq.neutral_regime(run.signals, 2 * a - b, b)[0] == "stalled"
    return ctq.neutral_pressure_psi(run.signals, a, b)


def test_the_level_of_a_stalled_motor_repeats_with_the_piston_spacing(design):
    """Turned by one piston spacing (2 pi / z: the same pistons on each kidney) the loop
    settles to the same level; turned by half of it (pi / z: a piston crosses a dead
    centre, 4 pistons face the high kidney instead of 5 or the other way) to the other."""
    info = {}
    value, ok, res = ctq.settled_neutral(design, 1, info=info)
    assert ok and info["method"] == ctq.STALLED_METHOD
    a, b = stalled.level_angles(float(res.signals["theta_m_rad"].values[-1]),
                                design.motor_plate_index)
    assert b - a == pytest.approx(P)
    la, la2, lb = _level(design, res, a), _level(design, res, a + 2 * P), _level(design, res, b)
    assert abs(la - la2) < 0.005, (la, la2)
    assert abs(la - lb) > 0.1, (la, lb)                 # two distinct levels
    assert value == pytest.approx(0.5 * (la + lb), abs=0.005)


def test_a_stalled_neutral_pressure_forgets_where_the_motor_stopped(design):
    """A unique equilibrium forgets its history (MODEL.md 6): loaded to 600 psi instead of
    the design's 1406 psi before the destroke, or brought to neutral from reverse, the
    motor stops at other angles, and the neutral pressure stays within 0.01 psi."""
    fn, ok1, r1 = ctq.settled_neutral(design, 1)
    fn600, ok2, r2 = ctq.settled_neutral(design.replace(load_pressure_psi=600.0), 1)
    rn, ok3, r3 = ctq.settled_neutral(design, -1)
    assert ok1 and ok2 and ok3
    stops = {round((float(r.signals["theta_m_rad"].values[-1]) / P) % 2.0, 2)
             for r in (r1, r2, r3)}
    assert len(stops) > 1                               # it did stop elsewhere
    assert max(fn, fn600, rn) - min(fn, fn600, rn) < 0.01, (fn, fn600, rn)


# design 628d2a448fa8b5fe of the issue-37 data set (--n 500 --seed 21): 1691 rpm; after the
# forward run (the ripple window's load) its motor creeps by less than a pitch in the
# doubled window and comes to rest in the longest one, 30 s
CAME_TO_REST = {
    'pump_speed_rpm': 1691.3537709253765, 'load_pressure_psi': 1144.0397428299896,
    'servo_spring_rate': 52217.1294265689, 'servo_null_offset': 6.109447012505173e-05,
    'servo_damping': 1807.0598837939058, 'notch_length': 0.15374827196196333,
    'pump_plate_index': 0.01981370752762243, 'pump_piston_clearance': 1.1656838111763845e-05,
    'motor_coulomb_torque': 1.0621215801414952, 'line_volume': 0.0004044990556988692,
    'bulk_modulus': 1340094485.592316, 'viscosity': 0.023567304509099853}


def test_a_motor_that_comes_to_rest_in_the_longest_window_gets_the_stalled_label():
    """A motor at rest in the longest neutral window is stalled, however slowly it got
    there: its label is the mean of its two levels, the same after the forward run as after
    the reverse one (within 0.01 psi). Its value at the stop angle had been the label:
    33.18 psi forward, 32.78 reverse."""
    from dataset.space import DesignSpace
    prm = DesignSpace.default().params_for(CAME_TO_REST)
    info_f, info_r = {}, {}
    fn, ok_f, _ = ctq.settled_neutral(prm, 1, ripple=True, info=info_f)
    rn, ok_r, _ = ctq.settled_neutral(prm, -1, info=info_r)
    assert ok_f and ok_r
    assert info_f["method"] == info_r["method"] == ctq.STALLED_METHOD
    assert abs(fn - rn) < 0.01, (fn, rn)
