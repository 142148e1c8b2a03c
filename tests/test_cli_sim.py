"""``hst sim``: help, outputs of a scenario, and bad input."""
import subprocess
import sys

import pandas as pd


def _hst(*args):
    return subprocess.run([sys.executable, "-m", "pipelines.cli", *args],
                          capture_output=True, text=True)


def test_sim_help_explains_every_option():
    out = _hst("sim", "--help")
    assert out.returncode == 0
    for opt in ("--set", "--out", "--plot", "--per-piston", "--dt", "--json", "validation"):
        assert opt in out.stdout


def test_sim_writes_signals_and_figure(tmp_path):
    pq, png = tmp_path / "start.parquet", tmp_path / "start.png"
    out = _hst("sim", "start", "--out", str(pq), "--plot", str(png), "--per-piston")
    assert out.returncode == 0, out.stderr
    sig = pd.read_parquet(pq)
    for c in ("p1_bar", "p2_bar", "omega_m_rpm", "motor_torque_nm", "pump_piston0_bar"):
        assert c in sig and sig[c].notna().all()
    assert sig["omega_m_rpm"].iloc[-1] > 100          # the motor started forward
    assert png.stat().st_size > 10_000
    assert "starting_torque_nm" in out.stdout


def test_sim_bad_input_exits_2_without_traceback():
    out = _hst("sim", "start", "--set", "line_volume=9")
    assert out.returncode == 2
    assert "line_volume" in out.stderr and "out of range" in out.stderr
    assert "Traceback" not in out.stderr
