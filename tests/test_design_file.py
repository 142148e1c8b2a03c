"""Design files (issue 16): a designer's own unit as TOML of Params fields, its catalogue,
and the same design whether it comes from a file or from --set flags."""
import json
import math

import pytest

import highfid
from highfid import design_file
from highfid.catalogue import EQUATIONS, rows
from highfid.params import BAR, DEG, NAMES, PSI, spec

from helpers import ROOT, load_local, run_hst


def test_nominal_file_reads_back_to_the_identical_design(tmp_path):
    nominal = highfid.Params.nominal()
    path = tmp_path / "nominal.toml"
    nominal.to_toml(path)
    assert highfid.Params.from_toml(path) == nominal
    text = path.read_text()
    assert all(f"\n{n} = " in text for n in NAMES), "every field is written"


def test_write_edit_show_round_trip(tmp_path):
    path = tmp_path / "my_pump.toml"
    assert run_hst(["params", "write", str(path)])[0] == 0
    text = path.read_text().replace("\nnotch_length = ", "\n# was: notch_length = ")
    text = text.replace("[valve_plate]\n", "[valve_plate]\nnotch_length_deg = 12.5\n")
    path.write_text(text)
    rc, out, err = run_hst(["params", "show", "--design", str(path), "--json"])
    assert rc == 0, err
    shown = json.loads(out)
    assert shown["changed"] == ["notch_length"]
    row = next(r for r in shown["params"] if r["name"] == "notch_length")
    assert row["value"] == pytest.approx(12.5 * DEG, rel=1e-15)
    assert row["unit"] == "rad" and row["lo"] == spec("notch_length").lo


def test_units_convert_to_the_fields_own_unit(tmp_path):
    path = tmp_path / "units.toml"
    path.write_text('ipor_pressure = { value = 300, unit = "bar" }\n'
                    "[fluid]\nviscosity_cP = 32\n"
                    "[pump]\npump_piston_clearance_um = 15\n"
                    'charge_displacement = { value = 16, unit = "cc/rev" }\n')
    prm = highfid.Params.from_toml(path)
    assert prm.ipor_pressure == pytest.approx(300 * BAR, rel=1e-15)
    assert prm.viscosity == pytest.approx(0.032, rel=1e-15)
    assert prm.pump_piston_clearance == pytest.approx(15e-6, rel=1e-15)
    assert prm.charge_displacement == pytest.approx(16e-6, rel=1e-15)
    assert prm.pump_speed_rpm == highfid.Params.nominal().pump_speed_rpm, "left out: nominal"


def test_catalogue_covers_every_field_with_an_equation():
    table = rows()
    assert [r["name"] for r in table] == list(NAMES)
    assert set(EQUATIONS) == set(NAMES) and all(EQUATIONS.values())
    for r in table:
        assert r["lo"] <= r["value"] <= r["hi"], r["name"]


def test_design_file_and_set_flags_give_identical_ctqs(tmp_path):
    changes = {"pump_speed_rpm": 1300.0, "notch_length": 0.19, "servo_spring_rate": 7.0e4}
    path = tmp_path / "changes.toml"
    path.write_text("".join(f"{k} = {v!r}\n" for k, v in changes.items()))
    rc1, out1, err1 = run_hst(["ctq", "--design", str(path), "--json"])
    rc2, out2, err2 = run_hst(["ctq", *sum((["--set", f"{k}={v!r}"] for k, v in
                                             changes.items()), []), "--json"])
    assert rc1 == 0 and rc2 == 0, err1 + err2
    a, b = json.loads(out1), json.loads(out2)
    assert a["params"] == b["params"]
    for c in highfid.CTQ_NAMES:
        assert a[c] == b[c], c        # the same design: bit-identical CTQs


def test_set_applies_on_top_of_the_design_file(tmp_path):
    path = tmp_path / "d.toml"
    path.write_text("pump_speed_rpm = 1300.0\nload_pressure_psi = 800.0\n")
    from pipelines.cli.options import design_params
    from types import SimpleNamespace
    prm = design_params(SimpleNamespace(design=str(path), set=["pump_speed_rpm=1400"]))
    assert prm.pump_speed_rpm == 1400.0 and prm.load_pressure_psi == 800.0


BAD_FILES = {
    "unknown field": ("notch_lenght = 0.2\n", "unknown field 'notch_lenght'", 1),
    "unknown suffix unit": ("notch_length_kg = 3\n", "unit suffix 'kg'", 1),
    "table of another unit": ('ipor_pressure = { value = 300, unit = "kg" }\n',
                              "unit 'kg' is not a unit of this field", 1),
    "table without unit": ("ipor_pressure = { value = 300 }\n", "needs exactly", 1),
    "table with extra key": ('ipor_pressure = { value = 3, unit = "bar", tol = 1 }\n',
                             "needs exactly", 1),
    "suffix and table": ('ipor_pressure_bar = { value = 3, unit = "bar" }\n',
                         "a unit suffix and a table value", 1),
    "given twice": ("ipor_pressure = 3.0e7\n[charge_and_valves]\nipor_pressure_bar = 300\n",
                    "ipor_pressure is given twice (also on line 1)", 3),
    "text value": ("[valve_plate]\nnotch_length = \"wide\"\n", "is not a number", 2),
    "bool value": ("notch_length = true\n", "is not a number", 1),
    "nan": ("notch_length = nan\n", "is not finite", 1),
    "above range": ("pump_speed_rpm = 9000\n", "pump_speed_rpm = 9000 is out of range", 1),
    "below range in another unit": ("ipor_pressure_bar = 50\n",
                                    "ipor_pressure = 50 bar (= 5e+06 Pa) is out of range", 1),
    "coulomb above breakaway": ("motor_coulomb_torque = 3.0\nmotor_breakaway_torque = 2.0\n",
                                "motor_coulomb_torque = 3 must not exceed "
                                "motor_breakaway_torque = 2", "1, 2"),
    "unknown section": ("[pumps]\npump_speed_rpm = 1500\n", "unknown section [pumps]", 1),
    "bad metadata": ("[design]\nauthor = 'me'\n", "[design] holds only", None),
    "not TOML": ("pump_speed_rpm = = 1\n", "not valid TOML", None),
    "array value": ("pump_speed_rpm = [1500, 1600]\n", "is not a number", 1),
    "slipper radii crossed": ("slipper_inner_radius_mm = 12\nslipper_outer_radius_mm = 10\n",
                              "slipper_inner_radius", "1, 2"),
}


@pytest.mark.parametrize("case", sorted(BAD_FILES))
def test_bad_design_file_is_named_with_exit_2(tmp_path, case):
    text, message, line = BAD_FILES[case]
    path = tmp_path / "bad.toml"
    path.write_text(text)
    for argv in (["params", "show", "--design", str(path)],
                 ["ctq", "--design", str(path)]):
        rc, out, err = run_hst(argv)
        assert rc == 2, (case, argv, out, err)
        assert "Traceback" not in err
        assert err.startswith(f"hst: error: design file {path}"), err
        assert message in err, err
        if line is not None:
            assert f"{path}, line {line}:" in err, err


def test_missing_design_file_is_named(tmp_path):
    rc, _, err = run_hst(["sim", "start", "--design", str(tmp_path / "nope.toml")])
    assert rc == 2 and "nope.toml: cannot read it" in err


def test_write_refuses_to_overwrite_without_force(tmp_path):
    path = tmp_path / "d.toml"
    path.write_text("# mine\n")
    rc, _, err = run_hst(["params", "write", str(path)])
    assert rc == 2 and "--force" in err and path.read_text() == "# mine\n"


def test_calibrate_with_a_design_needs_an_output(tmp_path):
    path = tmp_path / "d.toml"
    path.write_text("pump_speed_rpm = 1500.0\n")
    rc, _, err = run_hst(["calibrate", "--design", str(path)])
    assert rc == 2 and "--out" in err


def test_surrogate_refuses_a_design_of_another_base(job, tmp_path):
    from pipelines.design.queries import values_of_design
    model = load_local(job, "rom")
    nominal = highfid.Params.nominal()
    same = values_of_design(model, nominal.replace(pump_speed_rpm=1400.0))
    assert same["pump_speed_rpm"] == 1400.0
    other = tmp_path / "other.toml"
    other.write_text("fluid_density = 900.0\n")
    rc, _, err = run_hst(["query", "--model", str(job["models"] / "rom"), "--design",
                          str(other)])
    assert rc == 2 and "fluid_density = 900 (the model's base: 870)" in err, err
    assert not math.isclose(nominal.fluid_density, 900.0)


def test_psi_field_takes_bar(tmp_path):
    path = tmp_path / "d.toml"
    path.write_text("load_pressure_psi = { value = 50, unit = \"bar\" }\n")
    assert highfid.Params.from_toml(path).load_pressure_psi == pytest.approx(50 * BAR / PSI)


class BaseRecorder:
    """Stand-in evaluator that keeps the base design each label was made on."""

    def __init__(self):
        self.bases = []

    def __call__(self, changes, base, settings):
        self.bases.append(dict(base))
        return {"status": "ok", "error": "", "neutral_pressure_fn_psi": 30.0,
                "neutral_pressure_rn_psi": 31.0 + changes["pump_speed_rpm"] / 1e3,
                "starting_torque_nm": changes["pump_speed_rpm"] / 10.0,
                "torque_ripple_pct": 2.5, "wall_s": 0.01}


def test_data_set_around_a_base_design_records_it_and_its_surrogate_refuses_others(tmp_path):
    from dataset.generate import generate
    from dataset.space import DesignSpace
    pump = tmp_path / "my_pump.toml"
    pump.write_text('[design]\nname = "my pump"\n[fluid]\nfluid_density = 880.0\n'
                    "[pump]\npump_dead_volume_cc = 3.0\n")
    space_file = tmp_path / "space.toml"
    space_file.write_text('base = "my_pump.toml"\n' +
                          (ROOT / "dataset" / "space.toml").read_text())
    space = DesignSpace.load(space_file)
    rec = BaseRecorder()
    generate(tmp_path / "ds", 12, space=space, batch_size=12, inline=True, evaluator=rec)
    m = json.loads((tmp_path / "ds" / "_manifest.json").read_text())
    mine = highfid.Params.from_toml(pump)
    assert m["base_design"]["name"] == "my pump"
    assert m["base_design"]["source"] == str(pump.resolve())
    assert m["base_design"]["sha256"] == design_file.digest(mine.to_dict())
    assert m["base_params"]["fluid_density"] == 880.0
    assert m["base_params"]["pump_dead_volume"] == pytest.approx(3e-6, rel=1e-15)
    assert len(rec.bases) == 12 and all(b == m["base_params"] for b in rec.bases), \
        "every design is labelled on the base design"
    # the space read back from the manifest keeps the base
    assert DesignSpace.from_manifest(m).base_params() == highfid.Params(m["base_params"])

    # the same directory with a space around another base: refused (it keeps its base)
    (tmp_path / "other_pump.toml").write_text("fluid_density = 900.0\n")
    (tmp_path / "other.toml").write_text(space_file.read_text().replace(
        "my_pump.toml", "other_pump.toml"))
    rc, _, err = run_hst(["dataset", "generate", "--dir", str(tmp_path / "ds"), "--n", "4",
                          "--space", str(tmp_path / "other.toml")])
    assert rc == 2 and "differs from the base design" in err, err

    rc, out, err = run_hst(["train", "--dataset", str(tmp_path / "ds"), "--model", "rom",
                            "--out", str(tmp_path / "models"), "--no-tracking"])
    assert rc == 0, err
    model_dir = str(tmp_path / "models" / "rom")
    rc, out, err = run_hst(["query", "--model", model_dir, "--design", str(pump), "--json"])
    assert rc == 0, err
    rc, _, err = run_hst(["query", "--model", model_dir, "--design",
                          str(tmp_path / "other_pump.toml")])
    assert rc == 2 and "fluid_density = 900 (the model's base: 880)" in err, err
    assert "pump_dead_volume" in err, "the base's own change is named too"


def test_sim_and_sweep_take_the_design_file(tmp_path):
    path = tmp_path / "d.toml"
    path.write_text("[operating_point]\nload_pressure_psi = 1200.0\n")
    rc1, out1, err1 = run_hst(["sim", "start", "--design", str(path), "--json"])
    rc2, out2, err2 = run_hst(["sim", "start", "--set", "load_pressure_psi=1200", "--json"])
    assert rc1 == 0 and rc2 == 0, err1 + err2
    a, b = json.loads(out1), json.loads(out2)
    assert a["starting_torque_nm"] == b["starting_torque_nm"]
    assert a["steps"] == b["steps"]
    rc, out, err = run_hst(["sweep", "--param", "load_pressure_psi", "--points", "3",
                            "--design", str(path), "--set", "load_pressure_psi=900",
                            "--json"])
    assert rc == 2 and "conflicts with --param" in err, "the swept field may not be --set"
