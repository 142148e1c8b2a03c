"""`hst sweep`: one-at-a-time CTQ curves of the full model, and the continuity check."""
import json
import math
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

import highfid
from dataset.space import DesignSpace
from pipelines.design import sweep as SW


def _frame(y):
    x = np.linspace(0.0, 1.0, len(y))
    return pd.DataFrame({"p": x, **{c: y for c in highfid.CTQ_NAMES}})


def test_jumps_flags_a_step_and_passes_smooth_and_flat_curves():
    smooth = 20.0 + 5.0 * np.linspace(0, 1, 21) ** 2
    assert SW.jumps(_frame(smooth), "p") == []
    flat = 25.0 + 0.01 * np.random.default_rng(0).standard_normal(21)   # below the floor
    assert SW.jumps(_frame(flat), "p") == []
    step = smooth.copy()
    step[11:] += 3.0
    found = SW.jumps(_frame(step), "p")
    assert {j["ctq"] for j in found} == set(highfid.CTQ_NAMES)
    assert all(j["between"] == pytest.approx((0.5, 0.55)) for j in found)


def test_sweep_range_from_the_space_the_base_or_the_user():
    base = highfid.Params.nominal()
    space = DesignSpace.default()
    p = space.parameter("servo_damping")
    assert SW.sweep_range("servo_damping", base, space) == (p.lo, p.hi)
    lo, hi = SW.sweep_range("servo_mass", base, space)
    assert (lo, hi) == pytest.approx((0.8 * base.servo_mass, 1.2 * base.servo_mass))
    with pytest.raises(ValueError, match="give lo and hi"):
        SW.sweep_range("pump_pivot_offset", base, space)
    with pytest.raises(ValueError, match=r"out of its allowed range \[300, 3600\]"):
        SW.sweep_range("pump_speed_rpm", base, space, lo=100.0, hi=900.0)


def test_hst_sweep_of_the_motor_friction_raises_the_neutral_pressure(tmp_path):
    """Three points of the motor Coulomb torque over the design space (breakaway at its
    ratio, the space's derived rule): the neutral pressure a creeping motor holds rises
    with its friction, the curves are written and drawn."""
    png, csv = tmp_path / "sweep.png", tmp_path / "sweep.csv"
    out = subprocess.run([sys.executable, "-m", "pipelines.cli", "sweep", "--param",
                          "motor_coulomb_torque", "--points", "3", "--json", "--workers", "2",
                          "--plot", str(png), "--out", str(csv)],
                         capture_output=True, text=True, check=True)
    d = json.loads(out.stdout)
    p = DesignSpace.default().parameter("motor_coulomb_torque")
    x = [r["motor_coulomb_torque"] for r in d["rows"]]
    assert x == pytest.approx([p.lo, 0.5 * (p.lo + p.hi), p.hi])
    fn = [r["neutral_pressure_fn_psi"] for r in d["rows"]]
    assert all(math.isfinite(v) for v in fn) and fn[0] < fn[1] < fn[2]
    assert png.stat().st_size > 10_000 and len(pd.read_csv(csv)) == 3


@pytest.mark.parametrize("argv, words", [
    (["--param", "pump_sped_rpm"], ["pump_sped_rpm", "unknown parameter"]),
    (["--param", "servo_damping", "--points", "1"], ["--points = 1", "[3, 201]"]),
    (["--param", "servo_damping", "--lo", "5e4"], ["--lo = 50000", "allowed range"]),
    (["--param", "servo_damping", "--lo", "2400", "--hi", "2000"], ["must be below"]),
    (["--param", "pump_pivot_offset"], ["give --lo and --hi"]),
])
def test_hst_sweep_bad_input_exits_2_without_traceback(argv, words):
    r = subprocess.run([sys.executable, "-m", "pipelines.cli", "sweep", *argv],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert all(w in r.stderr for w in words), r.stderr
