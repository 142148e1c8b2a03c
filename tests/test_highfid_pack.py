"""The packed parameter array and its index, the equation table, and the shared chamber
loop: each parameter is declared once and everything else is generated from it."""
import math
from dataclasses import fields

import numpy as np
import pytest

from highfid import Params, circuit as C, layout as L
from highfid import pack as PK
from highfid.params import DEG, _check_consistency
from highfid.smooth import SMOOTHING, SmoothingScales
from highfid.specs import EQUATIONS, NAMES, SPECS
from highfid.valve_plate import kidney_half_span


def test_the_packed_layout_holds_every_field_and_scale_exactly_once():
    scales = [PK.SMOOTH_PREFIX + f.name for f in fields(SmoothingScales)]
    for name in NAMES + tuple(scales):
        assert PK.PACKED.count(name) == 1, name
    extra = [n for n in PK.PACKED if n not in NAMES and n not in scales]
    assert sorted(extra) == sorted(n for n in PK.DERIVED if n not in NAMES)
    assert len(set(PK.PACKED)) == len(PK.PACKED)


def test_the_index_constants_are_consecutive_and_name_their_entries():
    index = {n: i for n, i in vars(PK.K).items() if not n.startswith("__")}
    assert sorted(index.values()) == list(range(len(PK.PACKED)))
    for i, name in enumerate(PK.PACKED):
        assert getattr(PK.K, name.upper()) == i


def test_each_entry_holds_its_field_its_formula_or_its_scale():
    prm = Params.nominal().replace(motor_breakaway_torque=0.0, motor_coulomb_torque=0.0,
                                   plate_lap=1.0 * DEG)
    smoothing = SMOOTHING.scaled(2.0)
    P = PK.pack(prm, smoothing)
    assert P.shape == (len(PK.PACKED),) and P.dtype == np.float64
    for name in NAMES:
        if name not in PK.DERIVED:
            assert P[getattr(PK.K, name.upper())] == getattr(prm, name), name
    for f in fields(SmoothingScales):
        assert P[getattr(PK.K, (PK.SMOOTH_PREFIX + f.name).upper())] == \
            getattr(smoothing, f.name)
    # a derived entry named as a field replaces it: the breakaway torque, floored
    assert P[PK.K.MOTOR_BREAKAWAY_TORQUE] == PK.MIN_BREAKAWAY_TORQUE
    assert P[PK.K.KIDNEY_HALF_SPAN] == kidney_half_span(
        0.5 * prm.cylinder_port_width, prm.notch_length, prm.plate_lap)
    assert P[PK.K.PORT_HALF_WIDTH] == 0.5 * prm.cylinder_port_width
    assert P[PK.K.PUMP_PISTON_AREA] == pytest.approx(math.pi * prm.pump_piston_diameter ** 2 / 4)


def test_every_field_names_where_it_enters_the_model_in_its_own_spec():
    assert list(EQUATIONS) == list(NAMES)
    for s in SPECS:
        assert s.equation and EQUATIONS[s.name] == s.equation, s.name


def test_the_valve_plate_check_uses_the_kidney_half_span_of_valve_plate():
    """A port wider than the kidney's full opening leaves no sealed span: the message
    gives the half-span ``valve_plate.kidney_half_span`` computes."""
    values = Params.nominal().to_dict()
    values.update(cylinder_port_width=100.0 * DEG, notch_length=10.0 * DEG, plate_lap=0.0)
    h = kidney_half_span(50.0 * DEG, 10.0 * DEG, 0.0)
    with pytest.raises(ValueError, match=f"half-span of {h / DEG:.1f} deg"):
        _check_consistency(values)


def test_pump_and_motor_chambers_of_one_geometry_see_the_same_pressure_rates():
    """Both units run the same chamber loop: with equal geometry, the pump at full stroke
    (standing still, no pivot offset) and the motor at the same shaft angle and speed,
    each chamber's pressure rate is the same once the sides are swapped (pump port A is
    side 2, motor port A side 1)."""
    prm = Params.nominal()
    for a, b in (("pump_piston_diameter", "motor_piston_diameter"),
                 ("pump_pitch_radius", "motor_pitch_radius"),
                 ("pump_max_swash_angle", "motor_swash_angle"),
                 ("pump_dead_volume", "motor_dead_volume"),
                 ("pump_piston_clearance", "motor_piston_clearance"),
                 ("pump_piston_length", "motor_piston_length"),
                 ("pump_piston_mass", "motor_piston_mass"),
                 ("pump_plate_index", "motor_plate_index")):
        prm = prm.replace(**{b: getattr(prm, a)})
    prm = prm.replace(pump_pivot_offset=0.0)
    P = PK.pack(prm)
    rng = np.random.default_rng(11)
    for _ in range(20):
        y = np.zeros(L.N_STATE)
        y[L.PP0:L.PP0 + L.Z] = y[L.PM0:L.PM0 + L.Z] = rng.uniform(1e5, 3e7, L.Z)
        y[L.P1], y[L.P2] = rng.uniform(1e5, 3e7, 2)
        y[L.PC] = y[L.PS1] = y[L.PS2] = 2e6
        y[L.X] = prm.servo_arm * prm.pump_max_swash_angle
        y[L.WM] = rng.uniform(-150.0, 150.0)
        y[L.THP] = y[L.THM] = rng.uniform(0.0, 2.0 * np.pi)
        u = np.array([0.0, 0.0, 0.0, y[L.WM], 0.0])
        f = C.rhs(y, u, P)
        y[L.P1], y[L.P2] = y[L.P2], y[L.P1]
        g = C.rhs(y, u, P)
        pump = f[L.PP0:L.PP0 + L.Z]
        motor = g[L.PM0:L.PM0 + L.Z]
        np.testing.assert_allclose(pump, motor, rtol=1e-9, atol=1e-9 * np.abs(pump).max())
