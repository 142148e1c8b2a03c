"""Design space: the shipped default, validation messages, unit-cube mapping, sampling."""
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

import highfid
from highfid.params import SPECS
from dataset.sample import latin_hypercube, plan_batch, space_filling
from dataset.space import DesignSpace, sample_id

ROOT = Path(__file__).resolve().parents[1]
SPEC = {s.name: s for s in SPECS}


def default_dict():
    return tomllib.loads((ROOT / "dataset" / "space.toml").read_text())


def test_default_space_has_ten_physical_parameters_inside_model_ranges():
    space = DesignSpace.default()
    assert space.d >= 10
    assert len(set(space.names)) == space.d
    for p in space.parameters:
        s = SPEC[p.name]
        assert s.lo <= p.lo < p.hi <= s.hi, p.name
        assert p.lo <= p.nominal <= p.hi, p.name
        assert p.unit == s.unit
        assert p.scale in ("linear", "log")
        assert p.description
    # the model accepts the corners and the centre of the space
    for u in (0.0, 0.5, 1.0):
        prm = space.params_for(dict(zip(space.names, space.from_unit(np.full(space.d, u))[0])))
        assert prm.motor_coulomb_torque <= prm.motor_breakaway_torque


def test_derived_parameters_follow_their_source():
    space = DesignSpace.default()
    values = dict(zip(space.names, space.from_unit(np.full(space.d, 0.25))[0]))
    prm = space.params_for(values)
    nominal = highfid.Params.nominal()
    ratio = nominal.motor_breakaway_torque / nominal.motor_coulomb_torque
    assert prm.motor_breakaway_torque == pytest.approx(ratio * values["motor_coulomb_torque"])
    # every field not in the space keeps the nominal value
    assert prm.servo_area == nominal.servo_area


def test_unit_cube_mapping_linear_and_log():
    space = DesignSpace.default()
    lin = space.parameter("pump_speed_rpm")
    assert float(lin.from_unit(0.5)) == pytest.approx(0.5 * (lin.lo + lin.hi))
    log = space.parameter("viscosity")
    assert log.scale == "log"
    assert float(log.from_unit(0.5)) == pytest.approx(math.sqrt(log.lo * log.hi))
    u = np.random.default_rng(0).random((5, space.d))
    assert np.allclose(space.to_unit(space.from_unit(u)), u)


def test_hash_ignores_descriptions_but_not_bounds():
    d = default_dict()
    h = DesignSpace.from_dict(d).hash
    d["parameter"][0]["description"] = "another text"
    assert DesignSpace.from_dict(d).hash == h
    d["parameter"][0]["hi"] = d["parameter"][0]["hi"] * 0.99
    assert DesignSpace.from_dict(d).hash != h


@pytest.mark.parametrize("change, words", [
    (lambda d: d["parameter"][1].update(name="pump_sped_rpm"), ["parameter[1]", "pump_sped_rpm"]),
    (lambda d: d["parameter"][2].update(lo=9e4), ["servo_spring_rate", "lo = 90000",
                                                  "below hi"]),
    (lambda d: d["parameter"][0].update(hi=5000.0), ["pump_speed_rpm", "hi = 5000",
                                                     "[300, 3600]"]),
    (lambda d: d["parameter"][0].update(scale="cubic"), ["pump_speed_rpm", "scale", "cubic"]),
    (lambda d: d["parameter"][6].update(scale="log"), ["pump_plate_index", "lo > 0"]),
    (lambda d: d["parameter"][0].update(unit="rad/s"), ["pump_speed_rpm", "rad/s", "rpm"]),
    (lambda d: d["parameter"][0].update(lo="fast"), ["pump_speed_rpm", "lo", "'fast'"]),
    (lambda d: d["parameter"].append(dict(d["parameter"][0])), ["pump_speed_rpm", "twice"]),
    (lambda d: d["derived"][0].update(source="servo_mass"), ["motor_breakaway_torque",
                                                            "servo_mass"]),
    (lambda d: d["derived"][0].update(factor=0.5), ["motor_coulomb_torque",
                                                    "must not exceed"]),
    (lambda d: d["parameter"][0].update(colour="red"), ["pump_speed_rpm", "colour"]),
])
def test_validation_names_the_bad_entry(change, words):
    d = default_dict()
    change(d)
    with pytest.raises(ValueError) as err:
        DesignSpace.from_dict(d, source="my.toml")
    msg = str(err.value)
    assert "my.toml" in msg
    for w in words:
        assert w in msg, (w, msg)


def test_load_reports_unreadable_and_invalid_files(tmp_path):
    with pytest.raises(ValueError, match="cannot read"):
        DesignSpace.load(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[[parameter]\nname = 1")
    with pytest.raises(ValueError, match="not valid TOML"):
        DesignSpace.load(bad)


def test_latin_hypercube_has_one_point_per_stratum():
    n, d = 12, 5
    u = latin_hypercube(d, n, seed=3)
    assert u.shape == (n, d)
    for j in range(d):
        assert sorted(np.floor(u[:, j] * n).astype(int)) == list(range(n))


def test_batches_are_seeded_and_do_not_repeat():
    space = DesignSpace.default()
    a = plan_batch(space, seed=7, batch=0, n=6)
    b = plan_batch(space, seed=7, batch=0, n=6)
    assert a.sample_ids == b.sample_ids and a.values == b.values
    c = plan_batch(space, seed=7, batch=1, n=6, existing_values=np.array(a.values),
                   existing_ids=set(a.sample_ids))
    assert not set(c.sample_ids) & set(a.sample_ids)
    assert plan_batch(space, seed=8, batch=0, n=6).sample_ids != a.sample_ids
    # a candidate that would repeat existing designs is rejected
    d = plan_batch(space, seed=7, batch=0, n=6, existing_ids=set(a.sample_ids))
    assert not set(d.sample_ids) & set(a.sample_ids)
    # all values inside the bounds; the id is the hash of the values
    x = np.array(c.values)
    lo = np.array([p.lo for p in space.parameters])
    hi = np.array([p.hi for p in space.parameters])
    assert np.all(x >= lo) and np.all(x <= hi)
    assert c.sample_ids[0] == sample_id(c.design(0), space.names)


def test_space_filling_figures_are_reported():
    space = DesignSpace.default()
    p = plan_batch(space, seed=1, batch=0, n=8)
    u = space.to_unit(np.array(p.values))
    dists = [np.linalg.norm(u[i] - u[j]) for i in range(8) for j in range(i)]
    assert p.figures["min_distance"] == pytest.approx(min(dists))
    assert p.figures["discrepancy_cd"] > 0
    # an optimised LHS is more uniform than i.i.d. random points on average
    rnd = [space_filling(np.random.default_rng(s).random((8, space.d)))["discrepancy_cd"]
           for s in range(20)]
    assert p.figures["discrepancy_cd"] < np.mean(rnd)


def test_default_space_is_centred_on_the_models_nominal_design():
    """Fails when highfid's nominal (or calibration) moves out of the default space:
    re-centre dataset/space.toml then."""
    nominal = highfid.Params.nominal()
    for p in DesignSpace.default().parameters:
        assert p.lo <= getattr(nominal, p.name) <= p.hi, (p.name, getattr(nominal, p.name))
