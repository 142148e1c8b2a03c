"""Params: nominal design of MODEL.md section 3 and input validation."""
import math

import pytest

from highfid import Params, published
from highfid.params import CC, DEG, SPECS, Z_PISTONS, displacement
from highfid.published import circuit_parameter


def test_nominal_units_are_49cc():
    p = Params.nominal()
    # the paper's 49 cc units (table 3 and section 1, as the package ships them)
    assert p.pump_displacement / CC == pytest.approx(
        circuit_parameter("main_pump_displacement", "cc/rev"), abs=0.1)
    assert p.motor_displacement / CC == pytest.approx(
        circuit_parameter("motor_displacement", "cc/rev"), abs=0.1)
    assert Z_PISTONS == circuit_parameter("pistons_per_unit", "-")
    # MODEL.md 3: z (pi d^2 / 4) 2 R tan(18 deg) = 49.0 cc/rev
    assert displacement(17.74e-3, 33.9e-3, 18 * DEG) / CC == pytest.approx(49.0, abs=0.05)


def test_table3_values():
    """The packaged table 3 holds the paper's numbers, and the nominal is built from it."""
    assert [circuit_parameter(n, u) for n, u in (
        ("charge_pump_displacement", "cc/rev"), ("charge_relief_cracking_pressure", "bar"),
        ("ipor_relief_cracking_pressure", "bar"),
        ("shuttle_valve_cracking_pressure", "bar"))] == [13.8, 16.0, 320.0, 10.0]
    assert "table 3" in published.source(published.CIRCUIT_PARAMETERS)
    p = Params.nominal()
    assert p.charge_displacement / CC == pytest.approx(13.8)
    assert p.charge_relief_pressure == pytest.approx(16e5)
    assert p.ipor_pressure == pytest.approx(320e5)
    assert p.shuttle_shift_pressure == pytest.approx(10e5)


def test_every_nominal_inside_its_range():
    for s in SPECS:
        assert s.lo <= s.nominal <= s.hi, s.name
        assert s.unit and s.doc


@pytest.mark.parametrize("name,value,fragment", [
    ("pump_speed_rpm", 99999.0, "out of range"),
    ("bulk_modulus", float("nan"), "not finite"),
    ("viscosity", float("inf"), "not finite"),
    ("no_such_parameter", 1.0, "unknown parameter"),
    ("line_volume", "big", "not a number"),
])
def test_bad_input_names_parameter_value_and_range(name, value, fragment):
    with pytest.raises(ValueError) as exc:
        Params.nominal().replace(**{name: value})
    msg = str(exc.value)
    assert fragment in msg and name in msg


def test_out_of_range_message_gives_the_range():
    with pytest.raises(ValueError) as exc:
        Params.nominal().replace(pump_speed_rpm=5000)
    assert "[300, 3600]" in str(exc.value) and "5000" in str(exc.value)


def test_replace_is_a_validated_copy():
    p = Params.nominal()
    q = p.replace(pump_speed_rpm=710)
    assert q.pump_speed_rpm == 710 and p.pump_speed_rpm != 710
    assert Params(q.to_dict()) == q
    with pytest.raises(AttributeError):
        p.pump_speed_rpm = 1.0


def test_breakaway_below_coulomb_is_rejected():
    with pytest.raises(ValueError, match="motor_coulomb_torque"):
        Params.nominal().replace(motor_coulomb_torque=10.0, motor_breakaway_torque=5.0)
    assert math.isfinite(Params.nominal().replace(plate_lap=2 * DEG).plate_lap)


def test_a_design_survives_pickling_with_every_value():
    """A design pickled (a worker's result, a cached run) loads back as the same design;
    unpickling once recursed in attribute lookup."""
    import pickle

    from highfid.params import Params
    prm = Params.nominal().replace(pump_speed_rpm=700.0)
    back = pickle.loads(pickle.dumps(prm))
    assert back.to_dict() == prm.to_dict()
